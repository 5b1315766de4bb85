"""Heads from a glTF 2.0 / GLB file with ARKit-named morph targets (`mesh.extras.targetNames` or
primitive extras); accessors are read with pygltflib plus numpy views.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from winded.errors import InputError
from winded.export.heads.types import Head, _unit_scale, check_head_arrays, match_arkit_names, vertex_normals

# ---------------------------------------------------------------- glTF / GLB

_COMPONENT = {5120: np.int8, 5121: np.uint8, 5122: np.int16, 5123: np.uint16, 5125: np.uint32, 5126: np.float32}
_NCOMP = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT4": 16}
# the most elements one accessor may hold: 16 M vertices x 3 (ten times a film-quality head);
# an accessor without a buffer view is zeros of its declared count, which must not be 10^12
MAX_ACCESSOR_ELEMENTS = 48_000_000


def _int(value, what: str, path, low: int = 0, high: int | None = None) -> int:
    """A non-negative integer field of the glTF document (not a bool, a float or a string)."""
    if isinstance(value, bool) or not isinstance(value, int) or value < low or (high is not None and value > high):
        rng = f"{low}..{high}" if high is not None else f">= {low}"
        raise InputError(f"{path}: {what} is {value!r}; expected an integer {rng}")
    return value


def _view(gltf, index, what, path):
    views = gltf.bufferViews or []
    bv = views[_int(index, f"{what} bufferView", path, 0, len(views) - 1)] if views else None
    if bv is None:
        raise InputError(f"{path}: {what} refers to bufferView {index!r}, but the file has none")
    if _int(bv.buffer if bv.buffer is not None else 0, f"{what} bufferView buffer", path) != 0:
        raise InputError(f"{path}: {what} lies in buffer {bv.buffer}; expected everything in the first buffer (as GLB files have)")
    offset = _int(bv.byteOffset or 0, f"{what} bufferView byteOffset", path)
    length = _int(bv.byteLength if bv.byteLength is not None else 0, f"{what} bufferView byteLength", path)
    return bv, offset, length


def _accessor(gltf, blob: bytes, index: int, path) -> np.ndarray:
    """Read accessor `index` as a (count, n) float64 array (byteStride and sparse handled); every
    count, offset and stride is checked against the buffer first."""
    accessors = gltf.accessors or []
    if isinstance(index, bool) or not isinstance(index, int) or not 0 <= index < len(accessors):
        raise InputError(f"{path}: accessor {index!r} does not exist (the file has {len(accessors)})")
    acc = accessors[index]
    what = f"accessor {index}"
    if acc.componentType not in _COMPONENT:
        raise InputError(f"{path}: {what} has componentType {acc.componentType!r}; expected one of {sorted(_COMPONENT)}")
    if acc.type not in _NCOMP:
        raise InputError(f"{path}: {what} has type {acc.type!r}; expected one of {', '.join(_NCOMP)}")
    dtype = np.dtype(_COMPONENT[acc.componentType])
    n = _NCOMP[acc.type]
    count = _int(acc.count, f"{what} count", path, 1, MAX_ACCESSOR_ELEMENTS // n)
    if acc.bufferView is None:
        out = np.zeros((count, n))
    else:
        bv, bv_offset, bv_length = _view(gltf, acc.bufferView, what, path)
        start = bv_offset + _int(acc.byteOffset or 0, f"{what} byteOffset", path)
        elem = dtype.itemsize * n
        stride = _int(bv.byteStride, f"{what} byteStride", path, elem, 252) if bv.byteStride else elem
        need = start + stride * (count - 1) + elem
        if need > len(blob) or need > bv_offset + bv_length:
            raise InputError(f"{path}: {what} reaches byte {need} past the end of its buffer view or buffer "
                             f"({min(len(blob), bv_offset + bv_length)} bytes)")
        raw = np.frombuffer(blob, dtype=np.uint8, count=need - start, offset=start)
        if stride == elem:
            out = raw.view(dtype).reshape(count, n).astype(np.float64)
        else:
            rows = np.lib.stride_tricks.as_strided(raw, shape=(count, elem), strides=(stride, 1))
            out = np.ascontiguousarray(rows).view(dtype).reshape(count, n).astype(np.float64)
    if acc.normalized and dtype.kind in "iu":
        out = out / np.iinfo(dtype).max
    if acc.sparse is not None:
        sp = acc.sparse
        k = _int(sp.count, f"{what} sparse count", path, 1, count)
        if sp.indices is None or sp.values is None:
            raise InputError(f"{path}: {what} sparse lacks indices or values")
        if sp.indices.componentType not in (5121, 5123, 5125):
            raise InputError(f"{path}: {what} sparse indices componentType {sp.indices.componentType!r}; expected 5121, 5123 or 5125")
        idt = np.dtype(_COMPONENT[sp.indices.componentType])
        _, io, il = _view(gltf, sp.indices.bufferView, f"{what} sparse indices", path)
        _, vo, vl = _view(gltf, sp.values.bufferView, f"{what} sparse values", path)
        io2 = io + _int(sp.indices.byteOffset or 0, f"{what} sparse indices byteOffset", path)
        vo2 = vo + _int(sp.values.byteOffset or 0, f"{what} sparse values byteOffset", path)
        if io2 + k * idt.itemsize > min(len(blob), io + il) or vo2 + k * n * dtype.itemsize > min(len(blob), vo + vl):
            raise InputError(f"{path}: {what} sparse data reaches past the end of its buffer view")
        ii = np.frombuffer(blob, dtype=idt, count=k, offset=io2).astype(np.int64)
        if ii.max() >= count:
            raise InputError(f"{path}: {what} sparse index {int(ii.max())} is past its count {count}")
        vv = np.frombuffer(blob, dtype=dtype, count=k * n, offset=vo2).reshape(k, n)
        out = out.copy()
        out[ii] = vv
    return out


def _gltf_blob(gltf, path: Path) -> bytes:
    if not gltf.buffers:
        return b""
    blob = gltf.binary_blob()
    if blob is not None:
        return bytes(blob)
    uri = gltf.buffers[0].uri
    if not isinstance(uri, str) or not uri:
        raise InputError(f"{path}: buffer 0 has no uri (and the file is not a GLB with a binary chunk)")
    if uri.startswith("data:"):
        import base64
        import binascii
        head, sep, data = uri.partition(",")
        if not sep or not head.endswith(";base64"):
            raise InputError(f"{path}: buffer 0 data URI {uri[:40]!r}...; expected 'data:...;base64,<data>'")
        try:
            return base64.b64decode(data, validate=True)
        except (binascii.Error, ValueError) as e:
            raise InputError(f"{path}: buffer 0 data URI is not valid base64 ({e})") from None
    from winded.export.heads.types import check_head_file
    target = path.parent / uri
    try:
        check_head_file(target)
    except InputError as e:
        raise InputError(f"{path}: its buffer {uri!r}: {str(e).split(': ', 1)[-1]}") from None
    try:
        return target.read_bytes()
    except OSError as e:
        raise InputError(f"{path}: cannot read its buffer {uri!r}: {e.strerror or e}") from None


def read_gltf(path: Path):
    """pygltflib.GLTF2 of a .glb/.gltf; InputError for anything but a readable glTF 2.0 file."""
    import struct
    import warnings

    import pygltflib
    from winded.export.heads.types import check_head_file
    path = Path(path)
    check_head_file(path)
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


def _accessor_of(gltf, blob, index, path, what: str, widths: tuple, *, count: int | None = None,
                 integer: bool = False) -> np.ndarray:
    """`_accessor` with the shape its use needs: `widths` components per element, `count`
    elements (the primitive's vertex count), integer component types for indices."""
    out = _accessor(gltf, blob, index, path)
    if out.shape[1] not in widths:
        raise InputError(f"{path}: {what} accessor {index} has {out.shape[1]} components; expected {' or '.join(map(str, widths))}")
    if count is not None and out.shape[0] != count:
        raise InputError(f"{path}: {what} accessor {index} has {out.shape[0]} elements; expected {count} (one per vertex)")
    if integer and gltf.accessors[index].componentType not in (5121, 5123, 5125):
        raise InputError(f"{path}: {what} accessor {index} has componentType {gltf.accessors[index].componentType}; "
                         "expected unsigned integers (5121, 5123, 5125)")
    return out


def _load_gltf(path: Path, *, scale=None) -> Head:
    gltf = read_gltf(path)
    if not gltf.meshes:
        raise InputError(f"{path}: no meshes; expected a head mesh with ARKit-named morph targets")
    blob = _gltf_blob(gltf, path)
    mesh = None
    names = None
    for m in gltf.meshes:
        if not isinstance(m.primitives, list):
            raise InputError(f"{path}: mesh {m.name!r} has no list of primitives")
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
            if not isinstance(cand, list) or not all(isinstance(n, str) for n in cand):
                raise InputError(f"{path}: targetNames of mesh {m.name!r} must be a list of strings, got {str(cand)[:60]}")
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
        p = _accessor_of(gltf, blob, a.POSITION, path, "POSITION", (3,))
        if not isinstance(prim.targets or [], list) or len(prim.targets or []) != len(names):
            raise InputError(f"{path}: a primitive has {len(prim.targets or [])} morph targets; expected {len(names)} "
                             "(one per name in targetNames)")
        if prim.indices is not None:
            flat = _accessor_of(gltf, blob, prim.indices, path, "indices", (1,), integer=True).ravel()
        else:
            flat = np.arange(len(p))
        if flat.size % 3:
            raise InputError(f"{path}: {flat.size} triangle indices; expected a multiple of 3 (triangles)")
        idx = flat.astype(np.int64).reshape(-1, 3)
        if idx.size and (idx.min() < 0 or idx.max() >= len(p)):
            raise InputError(f"{path}: a triangle refers to vertex {int(idx.max())}; the primitive has vertices 0..{len(p) - 1}")
        pos_parts.append(p)
        idx_parts.append(idx + offset)
        nv = len(p)
        nrm_parts.append(_accessor_of(gltf, blob, a.NORMAL, path, "NORMAL", (3,), count=nv) if a.NORMAL is not None else None)
        col_parts.append(_accessor_of(gltf, blob, a.COLOR_0, path, "COLOR_0", (3, 4), count=nv)[:, :3]
                         if a.COLOR_0 is not None else None)
        for k, t in enumerate(prim.targets):
            ti = t.get("POSITION") if isinstance(t, dict) else getattr(t, "POSITION", None)
            target_parts[k].append(_accessor_of(gltf, blob, ti, path, f"morph target {names[k]!r} POSITION", (3,), count=nv)
                                   if ti is not None else np.zeros_like(p))
        offset += len(p)
    if not pos_parts:
        raise InputError(f"{path}: the morph-target mesh has no triangle primitive with POSITION")
    P = np.concatenate(pos_parts)
    I = np.concatenate(idx_parts)
    if not np.all(np.isfinite(P)):
        raise InputError(f"{path}: vertex positions contain NaN or infinity")
    s = _unit_scale(P, scale) if scale is not None else 1.0  # glTF is metres by the standard
    # the scene places the mesh through its node's world transform (an exporter's unit scale or
    # axis change often sits there): bake it in, as winded writes the head on an identity node
    world = _mesh_world_matrix(gltf, gltf.meshes.index(mesh), path)
    lin = world[:3, :3] * s
    det = np.linalg.det(lin)
    if not (np.all(np.isfinite(world)) and abs(det) > 1e-12 * max(float(np.abs(lin).max()), 1e-300) ** 3):
        raise InputError(f"{path}: the head's node transform is singular or not finite (a zero scale?); "
                         "expected an invertible transform")
    P = P @ lin.T + world[:3, 3] * s
    if all(n is not None for n in nrm_parts):
        normals = np.concatenate(nrm_parts) @ np.linalg.inv(lin)
        normals /= np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-12)
    else:
        normals = vertex_normals(P, I)
    if det < 0:  # a mirroring transform flips the winding
        I = I[:, ::-1]
    colors = np.concatenate(col_parts) if all(c is not None for c in col_parts) else None
    targets: dict[str, np.ndarray] = {}
    for k, n in enumerate(names):
        if n in matches:
            d = np.concatenate(target_parts[k]) @ lin.T
            c = matches[n]
            targets[c] = targets[c] + d if c in targets else d
    check_head_arrays(path, P, I, targets, normals)
    return Head(positions=P, normals=normals, indices=I, targets=targets, name=str(mesh.name or path.stem),
                source=str(path), colors=colors,
                info={"units_scale_m": s, "node_transform": world.tolist(),
                      "ignored_targets": [n for n in names if n not in matches]})


def _node_matrix(node, path, i) -> np.ndarray:
    from winded.textfile import json_numbers

    def vec(v, name, n):
        a = json_numbers(v, f"{path}: node {i} {name}", max_abs=1e12)
        if a.shape != (n,):
            raise InputError(f"{path}: node {i} {name} has {a.size} numbers; expected {n}")
        return a
    if node.matrix is not None:
        return vec(node.matrix, "matrix", 16).reshape(4, 4).T  # glTF stores column-major
    from scipy.spatial.transform import Rotation
    m = np.eye(4)
    r = vec(node.rotation, "rotation", 4) if node.rotation is not None else np.array([0.0, 0, 0, 1])
    if not np.linalg.norm(r) > 1e-12:
        raise InputError(f"{path}: node {i} rotation is a zero quaternion; expected a unit quaternion")
    sc = vec(node.scale, "scale", 3) if node.scale is not None else np.ones(3)
    m[:3, :3] = Rotation.from_quat(r).as_matrix() * sc
    m[:3, 3] = vec(node.translation, "translation", 3) if node.translation is not None else 0.0
    return m


def _mesh_world_matrix(gltf, mesh_index: int, path) -> np.ndarray:
    """World matrix (4x4) of the first node that instances `mesh_index` (identity if none)."""
    nodes = gltf.nodes or []
    parent = {}
    for i, nd in enumerate(nodes):
        if not isinstance(nd.children or [], list):
            raise InputError(f"{path}: node {i} children must be a list of node indices")
        for c in nd.children or []:
            parent[_int(c, f"node {i} child", path, 0, len(nodes) - 1)] = i
    for i, nd in enumerate(nodes):
        if nd.mesh == mesh_index:
            m = _node_matrix(nd, path, i)
            j = parent.get(i)
            seen = {i}
            while j is not None and j not in seen:
                seen.add(j)
                m = _node_matrix(nodes[j], path, j) @ m
                j = parent.get(j)
            return m
    return np.eye(4)


