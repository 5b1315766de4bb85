"""Heads: winded's procedural head (its morph targets do what their names say) and the loaders
(the real ICT FaceKit folder, glTF/GLB with ARKit names, bad folders)."""
from __future__ import annotations

import gzip
import os

import numpy as np
import pygltflib
import pytest
from scipy.spatial import cKDTree

from conftest import ICT_HEAD
from winded.errors import InputError
from winded.export.gltf import glb_bytes
from winded.export.heads import (PROCEDURAL_TARGETS, Head, load_head, procedural_head, read_obj_vertices,
                                 vertex_normals)


@pytest.fixture(scope="module")
def head():
    return procedural_head()


@pytest.fixture(scope="module")
def ict():
    return load_head(ICT_HEAD)


def _moved(head, name, frac=0.3):
    d = head.targets[name].astype(np.float64)
    mag = np.linalg.norm(d, axis=1)
    sel = mag > frac * mag.max()
    return sel, d


def test_procedural_head_is_a_clean_outward_mesh(head):
    assert set(PROCEDURAL_TARGETS) <= set(head.targets)
    assert 5_000 < len(head.positions) < 60_000
    p = head.positions.astype(np.float64)
    assert np.all(np.isfinite(p))
    size = np.ptp(p, axis=0)
    assert 0.13 < size[0] < 0.20 and 0.18 < size[1] < 0.26 and 0.17 < size[2] < 0.25  # a human head, m
    tri = head.indices.astype(np.int64)
    fn = np.cross(p[tri[:, 1]] - p[tri[:, 0]], p[tri[:, 2]] - p[tri[:, 0]])
    out = p[tri].mean(1) - p.mean(0)
    facing_out = np.einsum("ij,ij->i", fn, out) > 0
    assert facing_out.mean() > 0.9  # the inner parts (mouth cavity, eyes) are small
    # every ARKit target is a real deformation of a few mm or more, and folds no triangle over
    # (mouthClose acts over an open jaw, as ARKit defines it; slivers under 0.05 mm2 on the eye
    # openings' snapped rims are left out: they have no visible area to fold)
    real = np.linalg.norm(fn, axis=1) / 2 > 0.05e-6
    for name in PROCEDURAL_TARGETS:
        assert 0.002 < np.abs(head.targets[name]).max() < 0.06, name
        q = p + head.targets[name] + (head.targets["jawOpen"] if name == "mouthClose" else 0.0)
        fq = np.cross(q[tri[:, 1]] - q[tri[:, 0]], q[tri[:, 2]] - q[tri[:, 0]])
        assert np.sum((np.einsum("ij,ij->i", fn, fq) < 0) & real) == 0, name


def test_left_targets_mirror_right_targets(head):
    p = head.positions.astype(np.float64)
    mirror = p * np.array([-1, 1, 1])
    dist, j = cKDTree(p).query(mirror, k=2)
    # the mouth line has two coincident vertices (upper and lower lip): leave those out
    ok = (dist[:, 0] < 1e-6) & (dist[:, 1] > 1e-6)
    j = j[:, 0]
    assert ok.mean() > 0.95
    for base in ("mouthStretch", "mouthUpperUp", "eyeSquint", "eyeBlink", "cheekSquint", "browDown", "mouthPress"):
        left, right = head.targets[base + "Left"].astype(np.float64), head.targets[base + "Right"].astype(np.float64)
        np.testing.assert_allclose(right[j[ok]] * np.array([-1, 1, 1]), left[ok], atol=2e-4, err_msg=base)
        # Left acts on the character's left (+X)
        mag = np.linalg.norm(left, axis=1)
        assert mag[p[:, 0] > 0].sum() > 3 * mag[p[:, 0] < 0].sum(), base


def test_targets_move_the_way_their_names_say(head):
    p = head.positions.astype(np.float64)
    T = {k: v.astype(np.float64) for k, v in head.targets.items()}
    mouth_y = p[np.argmax(T["jawOpen"][:, 1] * -1)][1]

    sel, d = _moved(head, "jawOpen")
    assert d[sel, 1].mean() < -0.01                      # the jaw drops (metres)
    assert p[sel, 1].max() < p[:, 1].min() + 0.5 * np.ptp(p[:, 1])  # only the lower face
    lowest = np.argmin(T["jawOpen"][:, 1])
    assert T["jawOpen"][lowest, 1] < -0.02               # lips part by more than 2 cm

    for side, s in (("Left", 1), ("Right", -1)):
        sel, d = _moved(head, "mouthStretch" + side)
        assert s * d[sel, 0].mean() > 0.003              # the corner goes outward
        assert abs(p[sel, 1].mean() - mouth_y) < 0.02    # at the mouth
        sel, d = _moved(head, "mouthUpperUp" + side)
        assert d[sel, 1].mean() > 0.002                  # upper lip rises
        sel, d = _moved(head, "eyeSquint" + side)
        assert d[sel, 1].mean() > 0.0005 and p[sel, 1].mean() > mouth_y + 0.04  # lower lid up, at the eyes
        sel, d = _moved(head, "cheekSquint" + side)
        assert d[sel, 1].mean() > 0.001
        sel, d = _moved(head, "browDown" + side)
        assert d[sel, 1].mean() < -0.002 and p[sel, 1].mean() > 0.02  # brows (above the eyes) go down
        sel, d = _moved(head, "mouthPress" + side)
        assert np.mean(np.abs(p[sel, 1] + d[sel, 1] - mouth_y)) < np.mean(np.abs(p[sel, 1] - mouth_y))  # lips thin

    sel, d = _moved(head, "browInnerUp")
    assert d[sel, 1].mean() > 0.002 and np.abs(p[sel, 0]).mean() < 0.03  # inner brows rise
    sel, d = _moved(head, "cheekPuff")
    assert np.einsum("ij,ij->i", d[sel], head.normals[sel]).mean() > 0.005  # cheeks bulge outward
    sel, d = _moved(head, "mouthPucker")
    assert d[sel, 2].mean() > 0.004                                         # lips forward
    assert np.mean(d[sel, 0] * np.sign(p[sel, 0])) < -0.001                 # corners together
    # the funnel's lips go forward (the jaw drops a little with it, as on the ICT FaceKit head)
    from winded.export.heads.landmarks import region_motion
    m = region_motion(head, head.targets["mouthFunnel"])
    assert m["upperLip"][2] > 0.004 and m["lowerLip"][2] > 0.004
    sel, d = _moved(head, "mouthRollLower")
    assert d[sel, 2].mean() < -0.001                                         # lower lip rolls in
    # mouthClose closes the lips over an open jaw: the lip gap shrinks
    gap_open = np.linalg.norm(T["jawOpen"][lowest])
    gap_closed = np.linalg.norm(T["jawOpen"][lowest] + T["mouthClose"][lowest])
    assert gap_closed < 0.4 * gap_open


def test_vertex_normals_of_a_tetrahedron():
    p = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], float)
    tri = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])
    n = vertex_normals(p, tri)
    np.testing.assert_allclose(np.linalg.norm(n, axis=1), 1, atol=1e-6)
    assert np.all(np.einsum("ij,ij->i", n, p - p.mean(0)) > 0)


# ---------------------------------------------------------------- ICT FaceKit (real files)

def test_ict_facekit_head_loads_with_arkit_targets(ict):
    assert ict.positions.shape == (26719, 3)
    assert ict.info["units_scale_m"] == 0.01               # the files are in centimetres
    size = np.ptp(ict.positions, axis=0)
    assert 0.2 < size[0] < 0.3                             # metres now
    for name in ("jawOpen", "mouthStretchLeft", "mouthStretchRight", "eyeSquintLeft", "browDownLeft",
                 "browInnerUp", "cheekPuff", "mouthFunnel", "mouthPressLeft", "mouthClose", "mouthRollLower"):
        assert name in ict.targets, name
    # ICT's quads were triangulated and its transparent eye shells dropped
    assert ict.indices.shape[1] == 3 and len(ict.indices) > 40_000
    assert set(ict.info["dropped_materials"]) == {"M_EyeOcclusion", "M_LacrimalFluid", "M_EyeBlend"}
    # _L is the character's left, +X, as in ARKit and in winded's head
    sel, _ = _moved(ict, "browDownLeft")
    assert ict.positions[sel, 0].mean() > 0.01
    sel, d = _moved(ict, "jawOpen")
    assert d[sel, 1].mean() < -0.005


def test_ict_unsided_shape_is_the_sum_of_its_halves(ict):
    n = read_obj_vertices(ICT_HEAD / "generic_neutral_mesh.obj.gz")
    left = read_obj_vertices(ICT_HEAD / "browInnerUp_L.obj.gz") - n
    right = read_obj_vertices(ICT_HEAD / "browInnerUp_R.obj.gz") - n
    np.testing.assert_allclose(ict.targets["browInnerUp"], (left + right) * 0.01, atol=1e-6)
    assert sorted(ict.info["shape_files"]["browInnerUp"]) == ["browInnerUp_L.obj.gz", "browInnerUp_R.obj.gz"]


def _tiny_obj(path, verts, faces=True):
    lines = [f"v {x} {y} {z}" for x, y, z in verts]
    if faces:
        lines += ["usemtl skin", "f 1/1 2/2 3/3 4/4", "f 1 2 3"]
    data = ("\n".join(lines) + "\n").encode()
    path.write_bytes(gzip.compress(data) if path.name.endswith(".gz") else data)


def test_obj_folder_errors(tmp_path):
    quad = [(0, 0, 0), (0.1, 0, 0), (0.1, 0.1, 0), (0, 0.1, 0)]
    # vertex-count mismatch against the real ICT neutral
    bad = tmp_path / "mismatch"
    bad.mkdir()
    os.symlink(ICT_HEAD / "generic_neutral_mesh.obj.gz", bad / "generic_neutral_mesh.obj.gz")
    _tiny_obj(bad / "jawOpen.obj.gz", quad, faces=False)
    with pytest.raises(InputError, match=r"jawOpen\.obj\.gz: 4 vertices; expected 26719 like the neutral mesh"):
        load_head(bad)

    nn = tmp_path / "no_neutral"
    nn.mkdir()
    _tiny_obj(nn / "jawOpen.obj", quad)
    with pytest.raises(InputError, match="no neutral mesh"):
        load_head(nn)

    nt = tmp_path / "no_targets"
    nt.mkdir()
    _tiny_obj(nt / "neutral.obj", quad)
    _tiny_obj(nt / "smile_big.obj", quad)
    with pytest.raises(InputError, match="no shape file has an ARKit blend-shape name"):
        load_head(nt)

    ok = tmp_path / "ok"
    ok.mkdir()
    _tiny_obj(ok / "neutral.obj", quad)
    _tiny_obj(ok / "JawOpen.obj", [(x, y - 0.01, z) for x, y, z in quad])
    _tiny_obj(ok / "eyeSquint_R.obj", quad)
    h = load_head(ok)
    assert h.target_names == ["eyeSquintRight", "jawOpen"]       # ARKit order
    np.testing.assert_allclose(h.targets["jawOpen"][:, 1], -0.01, atol=1e-7)
    assert h.indices.tolist() == [[0, 1, 2], [0, 2, 3], [0, 1, 2]]  # quad fan + triangle

    with pytest.raises(InputError, match="no such file or folder"):
        load_head(tmp_path / "absent")
    with pytest.raises(InputError, match="unknown head type"):
        load_head(ok / "neutral.obj")


def test_glb_head_round_trip_and_primitive_extras(tmp_path, head):
    names = head.target_names
    data = glb_bytes(head, names, np.array([0.0, 1.0]), np.zeros((2, len(names))))
    path = tmp_path / "head.glb"
    path.write_bytes(data)
    back = load_head(path)
    assert back.target_names == names
    np.testing.assert_allclose(back.positions, head.positions, atol=1e-7)
    for n in names:
        np.testing.assert_allclose(back.targets[n], head.targets[n], atol=1e-7)
    np.testing.assert_array_equal(back.indices, head.indices)

    # names on the primitive instead of the mesh, in another ARKit spelling
    g = pygltflib.GLTF2().load(str(path))
    spelled = [n[0].upper() + n[1:] for n in names]
    g.meshes[0].extras = {}
    g.meshes[0].primitives[0].extras = {"targetNames": spelled}
    p2 = tmp_path / "prim.glb"
    g.save(str(p2))
    assert load_head(p2).target_names == names

    g.meshes[0].primitives[0].extras = {"targetNames": ["a%d" % i for i in range(len(names))]}
    g.save(str(p2))
    with pytest.raises(InputError, match="are not ARKit names"):
        load_head(p2)
    p2.write_bytes(b"glTF garbage")
    with pytest.raises(InputError, match="GLB container version"):
        load_head(p2)
    p2.write_bytes(b"PK\x03\x04 a zip file")
    with pytest.raises(InputError, match="not a GLB file"):
        load_head(p2)
    p3 = tmp_path / "broken.gltf"
    p3.write_text("{ not json")
    with pytest.raises(InputError, match="not a readable glTF"):
        load_head(p3)


def test_gltf_with_external_and_embedded_buffers(tmp_path, head):
    names = head.target_names
    glb = tmp_path / "head.glb"
    glb.write_bytes(glb_bytes(head, names, np.array([0.0, 1.0]), np.zeros((2, len(names)))))
    for fmt, fname in ((pygltflib.BufferFormat.BINFILE, "ext.gltf"), (pygltflib.BufferFormat.DATAURI, "uri.gltf")):
        g = pygltflib.GLTF2().load(str(glb))
        g.convert_buffers(fmt)
        out = tmp_path / fname
        g.save(str(out))
        back = load_head(out)
        assert back.target_names == names, fname
        np.testing.assert_allclose(back.targets["jawOpen"], head.targets["jawOpen"], atol=1e-7)
    assert any(p.suffix == ".bin" for p in tmp_path.iterdir())   # the external buffer was really used


def test_gltf_node_transforms_are_baked_in(tmp_path, head):
    # an exporter that stores centimetres and puts the 0.01 scale, a turn and an offset on nodes
    names = head.target_names
    glb = tmp_path / "head.glb"
    glb.write_bytes(glb_bytes(head, names, np.array([0.0, 1.0]), np.zeros((2, len(names)))))
    g = pygltflib.GLTF2().load(str(glb))
    blob = bytearray(g.binary_blob())
    prim = g.meshes[0].primitives[0]
    for acc_i in [prim.attributes.POSITION] + [t["POSITION"] for t in prim.targets]:
        acc = g.accessors[acc_i]
        bv = g.bufferViews[acc.bufferView]
        arr = np.frombuffer(bytes(blob[bv.byteOffset:bv.byteOffset + bv.byteLength]), np.float32) * 100.0
        blob[bv.byteOffset:bv.byteOffset + bv.byteLength] = arr.astype(np.float32).tobytes()
        acc.min = [x * 100 for x in acc.min] if acc.min else None
        acc.max = [x * 100 for x in acc.max] if acc.max else None
    g.set_binary_blob(bytes(blob))
    # child node holds the mesh with scale 0.01; its parent turns 90 degrees about Y and moves up 1 m
    s45 = float(np.sin(np.pi / 4))
    g.nodes = [pygltflib.Node(name="root", children=[1], rotation=[0, s45, 0, s45], translation=[0, 1.0, 0]),
               pygltflib.Node(name="head", mesh=0, scale=[0.01, 0.01, 0.01])]
    g.scenes[0].nodes = [0]
    g.animations = []
    out = tmp_path / "cm.glb"
    g.save(str(out))
    back = load_head(out)
    # +90 degrees about Y: (x, y, z) -> (z, y, -x), then +1 m in y
    want = np.stack([head.positions[:, 2], head.positions[:, 1] + 1.0, -head.positions[:, 0]], axis=1)
    np.testing.assert_allclose(back.positions, want, atol=2e-6)
    d = head.targets["jawOpen"]
    np.testing.assert_allclose(back.targets["jawOpen"], np.stack([d[:, 2], d[:, 1], -d[:, 0]], 1), atol=2e-6)
    n = head.normals
    np.testing.assert_allclose(back.normals, np.stack([n[:, 2], n[:, 1], -n[:, 0]], 1), atol=1e-4)


def test_head_validation():
    p = np.zeros((3, 3))
    with pytest.raises(ValueError, match="indices"):
        Head(p, p, np.array([[0, 1, 5]]), {})
    with pytest.raises(ValueError, match="target 'x'"):
        Head(p, p, np.array([[0, 1, 2]]), {"x": np.zeros((2, 3))})


def test_ict_mouth_socket_is_dark_inside():
    """The ICT mouth socket (vertices 11248-13293, ICT-FaceKit topology table) is coloured as the
    inside of a mouth, the face around it as skin."""
    from winded.export.heads import ICT_MOUTH_SOCKET, load_head

    from conftest import ICT_HEAD

    head = load_head(ICT_HEAD)
    lo, hi = ICT_MOUTH_SOCKET
    socket = head.colors[lo:hi + 1]
    face = head.colors[:9409]
    assert socket.mean(axis=0)[0] < 0.5 * np.median(face[:, 0])
    assert np.allclose(socket, socket[0])
