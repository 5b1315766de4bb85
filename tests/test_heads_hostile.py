"""Hostile heads (issue #12): malformed GLB/glTF files and broken OBJ folders get one clear
InputError naming the file, never a traceback, a hang or a memory blow-up."""
from __future__ import annotations

import gzip
import os
import struct

import numpy as np
import pygltflib
import pytest

from conftest import ICT_HEAD
from winded.errors import InputError
from winded.export.gltf import glb_bytes
from winded.export.heads import Head, load_head

TETRA = np.array([[0, 0, 0], [0.1, 0, 0], [0, 0.1, 0], [0, 0, 0.1]], dtype=np.float32)
TRIS = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])


def _tetra_glb(path):
    d = np.zeros_like(TETRA)
    d[:, 1] = -0.01
    head = Head(positions=TETRA, normals=TETRA, indices=TRIS, targets={"jawOpen": d})
    path.write_bytes(glb_bytes(head, ["jawOpen"], np.array([0.0, 1.0]), np.zeros((2, 1))))
    return path


def _mutated(tmp_path, mutate, name="bad.glb"):
    base = _tetra_glb(tmp_path / "base.glb")
    g = pygltflib.GLTF2().load(str(base))
    blob = bytearray(g.binary_blob())
    mutate(g, blob)
    g.set_binary_blob(bytes(blob))
    out = tmp_path / name
    g.save(str(out))
    return out


def _set_vertex(g, blob, value):
    acc = g.accessors[g.meshes[0].primitives[0].attributes.POSITION]
    bv = g.bufferViews[acc.bufferView]
    struct.pack_into("<f", blob, (bv.byteOffset or 0) + (acc.byteOffset or 0), value)


def _set_index(g, blob, value):
    acc = g.accessors[g.meshes[0].primitives[0].indices]
    bv = g.bufferViews[acc.bufferView]
    fmt = {5121: "<B", 5123: "<H", 5125: "<I"}[acc.componentType]
    struct.pack_into(fmt, blob, (bv.byteOffset or 0) + (acc.byteOffset or 0), value)


def _position(g):
    return g.accessors[g.meshes[0].primitives[0].attributes.POSITION]


def test_the_tetrahedron_itself_loads(tmp_path):
    h = load_head(_tetra_glb(tmp_path / "t.glb"))
    assert h.target_names == ["jawOpen"] and len(h.positions) == 4


CASES = {  # the classes of issue #12 that crashed with a traceback
    "unknown accessor type": (lambda g, b: setattr(_position(g), "type", "VEC7"), "type 'VEC7'"),
    "unknown component type": (lambda g, b: setattr(_position(g), "componentType", 9999), "componentType 9999"),
    "out-of-range index": (lambda g, b: _set_index(g, b, 200), "triangle refers to vertex 200"),
    "negative accessor offset": (lambda g, b: setattr(_position(g), "byteOffset", -8), "byteOffset is -8"),
    "missing buffer view": (lambda g, b: setattr(_position(g), "bufferView", 99), "bufferView is 99"),
    "huge count without a view": (lambda g, b: (setattr(_position(g), "bufferView", None), setattr(_position(g), "count", 10**12)),
                                  "count is 1000000000000"),
    "count past the buffer": (lambda g, b: setattr(_position(g), "count", 4000), "past the end"),
    "NaN position": (lambda g, b: _set_vertex(g, b, float("nan")), "NaN or infinity"),
    "inf position": (lambda g, b: _set_vertex(g, b, float("inf")), "NaN or infinity"),
    "zero scale node": (lambda g, b: setattr(g.nodes[0], "scale", [0.0, 0.0, 0.0]), "singular"),
    "zero quaternion": (lambda g, b: setattr(g.nodes[0], "rotation", [0.0, 0.0, 0.0, 0.0]), "zero quaternion"),
    "short matrix": (lambda g, b: setattr(g.nodes[0], "matrix", [1.0, 0.0]), "matrix has 2 numbers"),
    "string matrix": (lambda g, b: setattr(g.nodes[0], "matrix", ["a"] * 16), "not a readable glTF"),
    "number target names": (lambda g, b: g.meshes[0].extras.__setitem__("targetNames", [1]), "must be a list of strings"),
    "child out of range": (lambda g, b: setattr(g.nodes[0], "children", [7]), "child is 7"),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_malformed_glb_is_one_clear_error(tmp_path, case):
    mutate, words = CASES[case]
    path = _mutated(tmp_path, mutate)
    with pytest.raises(InputError) as e:
        load_head(path)
    msg = str(e.value)
    assert str(path) in msg and words in msg and "\n" not in msg, msg


def _json_mutated(tmp_path, mutate):
    """The tetrahedron as a .gltf (data-URI buffer) whose JSON `mutate` edits directly, below
    pygltflib's own conversions."""
    import json
    base = _tetra_glb(tmp_path / "base.glb")
    g = pygltflib.GLTF2().load(str(base))
    g.convert_buffers(pygltflib.BufferFormat.DATAURI)
    doc = json.loads(g.to_json())
    mutate(doc)
    out = tmp_path / "bad.gltf"
    out.write_text(json.dumps(doc))
    return out


@pytest.mark.parametrize("mutate, words", [
    (lambda d: d["bufferViews"][0].__setitem__("byteOffset", -4), "byteOffset is -4"),
    (lambda d: d["bufferViews"][0].__setitem__("byteStride", 2), "byteStride is 2"),
    (lambda d: d["nodes"][0].__setitem__("matrix", [True] * 16), "singular"),  # pygltflib reads true as 1.0
    (lambda d: d["meshes"][0]["primitives"][0].__setitem__("indices", 1), "indices accessor 1 has 3 components"),
], ids=["negative view offset", "stride below element", "boolean matrix", "normals as indices"])
def test_malformed_gltf_json_is_one_clear_error(tmp_path, mutate, words):
    path = _json_mutated(tmp_path, mutate)
    with pytest.raises(InputError) as e:
        load_head(path)
    msg = str(e.value)
    assert str(path) in msg and words in msg and "\n" not in msg, msg


@pytest.mark.parametrize("uri, words", [
    ("data:application/octet-stream;base64,@@@@", "not valid base64"),
    ("data:application/octet-stream,plain", "expected 'data:...;base64,<data>'"),
    ("data:nocomma", "expected 'data:...;base64,<data>'"),
    ("/dev/zero", "not a regular file"),
])
def test_bad_buffer_uris(tmp_path, uri, words):
    base = _tetra_glb(tmp_path / "base.glb")
    g = pygltflib.GLTF2().load(str(base))
    g.convert_buffers(pygltflib.BufferFormat.DATAURI)
    g.buffers[0].uri = uri
    out = tmp_path / "bad.gltf"
    g.save(str(out))
    with pytest.raises(InputError) as e:
        load_head(out)
    assert str(out) in str(e.value) and words in str(e.value), str(e.value)


def _quad_folder(folder, shape_text=None):
    folder.mkdir()
    (folder / "neutral.obj").write_text("v 0 0 0\nv 0.1 0 0\nv 0.1 0.1 0\nv 0 0.1 0\nf 1 2 3 4\n")
    if shape_text is not None:
        (folder / "jawOpen.obj").write_text(shape_text)
    return folder


def test_fifo_in_an_obj_folder_is_refused_not_waited_on(tmp_path):
    f = _quad_folder(tmp_path / "fifo")
    os.mkfifo(f / "jawOpen.obj")
    with pytest.raises(InputError, match=r"jawOpen\.obj: not a regular file"):
        load_head(f)


def test_dev_zero_as_a_shape_file_is_refused(tmp_path):
    f = _quad_folder(tmp_path / "zero")
    os.symlink("/dev/zero", f / "jawOpen.obj")
    with pytest.raises(InputError, match=r"jawOpen\.obj: not a regular file"):
        load_head(f)


@pytest.mark.parametrize("data, words", [
    (b"\x1f\x8b\x08\x00garbage-after-a-gzip-magic", "cannot read"),
    (gzip.compress(b"v 0 0 0\n" * 50)[:-12] + b"\x00" * 4, "cannot read"),   # truncated stream
    (gzip.compress(b"v 0 0 0\n")[:10] + b"\xff" * 30, "cannot read"),         # corrupt deflate data (zlib.error)
])
def test_broken_obj_gz_streams(tmp_path, data, words):
    f = _quad_folder(tmp_path / "gz")
    (f / "jawOpen.obj.gz").write_bytes(data)
    with pytest.raises(InputError) as e:
        load_head(f)
    assert "jawOpen.obj.gz" in str(e.value) and words in str(e.value), str(e.value)


@pytest.mark.parametrize("shape, words", [
    ("v 0 0\nv 0 0\nv 0 0\nv 0 0\n", "expected 'v x y z'"),
    ("v nan 0 0\nv 0 0 0\nv 0 0 0\nv 0 0 0\n", "NaN or infinity"),
    ("v 1e999 0 0\nv 0 0 0\nv 0 0 0\nv 0 0 0\n", "NaN or infinity"),
])
def test_bad_shape_vertices(tmp_path, shape, words):
    f = _quad_folder(tmp_path / "shape", shape)
    with pytest.raises(InputError) as e:
        load_head(f)
    assert words in str(e.value), str(e.value)


@pytest.mark.parametrize("neutral, words", [
    ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 99999999999999999999999\n", "outside"),
    ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 0\n", "outside"),
    ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 -9\n", "outside"),
    ("v nan 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n", "NaN or infinity"),
])
def test_bad_neutral_meshes(tmp_path, neutral, words):
    f = tmp_path / "n"
    f.mkdir()
    (f / "neutral.obj").write_text(neutral)
    (f / "jawOpen.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\n")
    with pytest.raises(InputError) as e:
        load_head(f)
    assert "neutral.obj" in str(e.value) and words in str(e.value), str(e.value)


def test_the_real_ict_folder_still_loads():
    assert len(load_head(ICT_HEAD).targets) >= 20  # the shared folder holds 23 ARKit shapes


def test_an_f_token_inside_a_face_line(tmp_path):
    # found by bench/fuzz.py: 'f 1 2 3 f 2 3 4' on one line broke the vectorized face reader
    f = tmp_path / "f"
    f.mkdir()
    (f / "neutral.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 1 0\nf 1 2 3 f 2 3 4\nf 1 2 3\n")
    (f / "jawOpen.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 1 0\n")
    with pytest.raises(InputError, match=r"neutral\.obj:5: face 'f 1 2 3 f 2 3 4'; expected 'f i j k \.\.\.'"):
        load_head(f)
