"""Heads from a glTF 2.0 / GLB file with ARKit-named morph targets (`mesh.extras.targetNames` or
primitive extras); accessors are read with pygltflib plus numpy views.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from winded.errors import InputError
from winded.export.heads.types import Head, _unit_scale, match_arkit_names, vertex_normals

# ---------------------------------------------------------------- glTF / GLB

_COMPONENT = {5120: np.int8, 5121: np.uint8, 5122: np.int16, 5123: np.uint16, 5125: np.uint32, 5126: np.float32}
_NCOMP = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT4": 16}


def _accessor(gltf, blob: bytes, index: int, path) -> np.ndarray:
    """Read accessor `index` as a (count, n) float64 array (byteStride and sparse handled)."""
    try:
        acc = gltf.accessors[index]
    except (IndexError, TypeError):
        raise InputError(f"{path}: accessor {index} does not exist") from None
    dtype = np.dtype(_COMPONENT[acc.componentType])
    n = _NCOMP[acc.type]
    if acc.bufferView is None:
        out = np.zeros((acc.count, n))
    else:
        bv = gltf.bufferViews[acc.bufferView]
        start = (bv.byteOffset or 0) + (acc.byteOffset or 0)
        stride = bv.byteStride or dtype.itemsize * n
        need = start + stride * (acc.count - 1) + dtype.itemsize * n
        if need > len(blob):
            raise InputError(f"{path}: accessor {index} reaches byte {need} past the end of the buffer ({len(blob)} bytes)")
        raw = np.frombuffer(blob, dtype=np.uint8, count=need - start, offset=start)
        if stride == dtype.itemsize * n:
            out = raw.view(dtype).reshape(acc.count, n).astype(np.float64)
        else:
            rows = np.lib.stride_tricks.as_strided(raw, shape=(acc.count, dtype.itemsize * n), strides=(stride, 1))
            out = np.ascontiguousarray(rows).view(dtype).reshape(acc.count, n).astype(np.float64)
    if acc.normalized and dtype.kind in "iu":
        out = out / np.iinfo(dtype).max
    if acc.sparse is not None:
        sp = acc.sparse
        ibv, vbv = gltf.bufferViews[sp.indices.bufferView], gltf.bufferViews[sp.values.bufferView]
        idt = np.dtype(_COMPONENT[sp.indices.componentType])
        io = (ibv.byteOffset or 0) + (sp.indices.byteOffset or 0)
        vo = (vbv.byteOffset or 0) + (sp.values.byteOffset or 0)
        ii = np.frombuffer(blob, dtype=idt, count=sp.count, offset=io).astype(np.int64)
        vv = np.frombuffer(blob, dtype=dtype, count=sp.count * n, offset=vo).reshape(sp.count, n)
        out = out.copy()
        out[ii] = vv
    return out


def _gltf_blob(gltf, path: Path) -> bytes:
    if not gltf.buffers:
        return b""
    blob = gltf.binary_blob()
    if blob is not None:
        return bytes(blob)
    uri = gltf.buffers[0].uri or ""
    if uri.startswith("data:"):
        import base64
        return base64.b64decode(uri.split(",", 1)[1])
    try:
        return (path.parent / uri).read_bytes()
    except OSError as e:
        raise InputError(f"{path}: cannot read its buffer {uri!r}: {e.strerror or e}") from None


def read_gltf(path: Path):
    """pygltflib.GLTF2 of a .glb/.gltf; InputError for anything but a readable glTF 2.0 file."""
    import struct
    import warnings

    import pygltflib
    path = Path(path)
    try:
        with open(path, "rb") as f:
            head = f.read(12)
    except OSError as e:
        raise InputError(f"{path}: cannot read: {e.strerror or e}") from None
    if path.suffix.lower() == ".glb":
        if len(head) < 12 or head[:4] != b"glTF":
            raise InputError(f"{path}: not a GLB file (no 'glTF' magic); expected a glTF 2.0 binary")
        version = struct.unpack("<I", head[4:8])[0]
        if version != 2:
            raise InputError(f"{path}: GLB container version {version}; expected 2 (glTF 2.0)")
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            gltf = pygltflib.GLTF2().load(str(path))
    except Exception as e:  # pygltflib raises assorted errors on broken files
        raise InputError(f"{path}: not a readable glTF/GLB ({type(e).__name__}: {e})") from None
    if gltf is None:
        raise InputError(f"{path}: not a readable glTF/GLB")
    return gltf


def _load_gltf(path: Path, *, scale=None) -> Head:
    gltf = read_gltf(path)
    if not gltf.meshes:
        raise InputError(f"{path}: no meshes; expected a head mesh with ARKit-named morph targets")
    blob = _gltf_blob(gltf, path)
    mesh = None
    names = None
    for m in gltf.meshes:
        prims = [p for p in m.primitives if p.targets]
        if not prims:
            continue
        cand = (m.extras or {}).get("targetNames") if isinstance(m.extras, dict) else None
        if not cand:
            for p in prims:
                if isinstance(p.extras, dict) and p.extras.get("targetNames"):
                    cand = p.extras["targetNames"]
                    break
        if cand:
            mesh, names = m, list(cand)
            break
    if mesh is None:
        raise InputError(f"{path}: no mesh with named morph targets; expected targets named in mesh.extras.targetNames")
    matches = match_arkit_names(names)
    if not matches:
        raise InputError(f"{path}: morph targets {', '.join(map(str, names[:8]))} are not ARKit names; "
                         "expected names like jawOpen, mouthStretchLeft")
    pos_parts, nrm_parts, idx_parts, col_parts = [], [], [], []
    target_parts: dict[int, list] = {k: [] for k in range(len(names))}
    offset = 0
    for prim in mesh.primitives:
        if prim.mode not in (None, 4):
            continue  # points/lines carry no face
        a = prim.attributes
        if a.POSITION is None:
            continue
        p = _accessor(gltf, blob, a.POSITION, path)
        if len(prim.targets or []) != len(names):
            raise InputError(f"{path}: a primitive has {len(prim.targets or [])} morph targets; expected {len(names)} "
                             "(one per name in targetNames)")
        idx = (_accessor(gltf, blob, prim.indices, path).astype(np.int64).reshape(-1, 3)
               if prim.indices is not None else np.arange(len(p)).reshape(-1, 3))
        pos_parts.append(p)
        idx_parts.append(idx + offset)
        nrm_parts.append(_accessor(gltf, blob, a.NORMAL, path) if a.NORMAL is not None else None)
        col_parts.append(_accessor(gltf, blob, a.COLOR_0, path)[:, :3] if a.COLOR_0 is not None else None)
        for k, t in enumerate(prim.targets):
            ti = t.get("POSITION") if isinstance(t, dict) else getattr(t, "POSITION", None)
            target_parts[k].append(_accessor(gltf, blob, ti, path) if ti is not None else np.zeros_like(p))
        offset += len(p)
    if not pos_parts:
        raise InputError(f"{path}: the morph-target mesh has no triangle primitive with POSITION")
    P = np.concatenate(pos_parts)
    I = np.concatenate(idx_parts)
    s = _unit_scale(P, scale) if scale is not None else 1.0  # glTF is metres by the standard
    # the scene places the mesh through its node's world transform (an exporter's unit scale or
    # axis change often sits there): bake it in, as winded writes the head on an identity node
    world = _mesh_world_matrix(gltf, gltf.meshes.index(mesh))
    lin = world[:3, :3] * s
    P = P @ lin.T + world[:3, 3] * s
    if all(n is not None for n in nrm_parts):
        normals = np.concatenate(nrm_parts) @ np.linalg.inv(lin)
        normals /= np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-12)
    else:
        normals = vertex_normals(P, I)
    if np.linalg.det(lin) < 0:  # a mirroring transform flips the winding
        I = I[:, ::-1]
    colors = np.concatenate(col_parts) if all(c is not None for c in col_parts) else None
    targets: dict[str, np.ndarray] = {}
    for k, n in enumerate(names):
        if n in matches:
            d = np.concatenate(target_parts[k]) @ lin.T
            c = matches[n]
            targets[c] = targets[c] + d if c in targets else d
    return Head(positions=P, normals=normals, indices=I, targets=targets, name=mesh.name or path.stem,
                source=str(path), colors=colors,
                info={"units_scale_m": s, "node_transform": world.tolist(),
                      "ignored_targets": [n for n in names if n not in matches]})


def _node_matrix(node) -> np.ndarray:
    if node.matrix is not None and len(node.matrix) == 16:
        return np.array(node.matrix, dtype=np.float64).reshape(4, 4).T  # glTF stores column-major
    from scipy.spatial.transform import Rotation
    m = np.eye(4)
    r = node.rotation if node.rotation is not None else [0, 0, 0, 1]
    sc = node.scale if node.scale is not None else [1, 1, 1]
    m[:3, :3] = Rotation.from_quat(r).as_matrix() * np.asarray(sc, dtype=np.float64)
    m[:3, 3] = node.translation if node.translation is not None else [0, 0, 0]
    return m


def _mesh_world_matrix(gltf, mesh_index: int) -> np.ndarray:
    """World matrix (4x4) of the first node that instances `mesh_index` (identity if none)."""
    nodes = gltf.nodes or []
    parent = {}
    for i, nd in enumerate(nodes):
        for c in nd.children or []:
            parent[c] = i
    for i, nd in enumerate(nodes):
        if nd.mesh == mesh_index:
            m = _node_matrix(nd)
            j = parent.get(i)
            seen = {i}
            while j is not None and j not in seen:
                seen.add(j)
                m = _node_matrix(nodes[j]) @ m
                j = parent.get(j)
            return m
    return np.eye(4)


