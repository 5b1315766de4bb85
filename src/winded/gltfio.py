"""glTF 2.0 / GLB documents read with pygltflib plus numpy views of their accessors: shared by
the head reader (`winded.export.heads.gltf`), the glb weights reader and the motion reader
(`winded.motion.gltf`).  Every count, offset and stride is checked against the buffer before a
view is made, and every error is one line naming the file (winded.errors.InputError).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from winded.errors import InputError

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
    target = path.parent / uri
    try:
        check_file(target)
    except InputError as e:
        raise InputError(f"{path}: its buffer {uri!r}: {str(e).split(': ', 1)[-1]}") from None
    try:
        return target.read_bytes()
    except OSError as e:
        raise InputError(f"{path}: cannot read its buffer {uri!r}: {e.strerror or e}") from None


def read_gltf(path: Path, *, what: str = "head file"):
    """pygltflib.GLTF2 of a .glb/.gltf; InputError for anything but a readable glTF 2.0 file."""
    import struct
    import warnings

    import pygltflib
    path = Path(path)
    check_file(path, what=what)
    try:
        with open(path, "rb") as f:
            head = f.read(12)
    except OSError as e:
        raise InputError(f"{path}: cannot read: {e.strerror or e}") from None
    binary = head[:4] == b"glTF"  # GLB container (.glb, .vrm, .vrma), else JSON (.gltf)
    if path.suffix.lower() in (".glb", ".vrm", ".vrma") or binary:
        if len(head) < 12 or head[:4] != b"glTF":
            raise InputError(f"{path}: not a GLB file (no 'glTF' magic); expected a glTF 2.0 binary")
        version = struct.unpack("<I", head[4:8])[0]
        if version != 2:
            raise InputError(f"{path}: GLB container version {version}; expected 2 (glTF 2.0)")
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            gltf = (pygltflib.GLTF2().load_binary(str(path)) if binary else pygltflib.GLTF2().load_json(str(path)))
    except Exception as e:  # pygltflib raises assorted errors on broken files
        raise InputError(f"{path}: not a readable glTF/GLB ({type(e).__name__}: {e})") from None
    if gltf is None:
        raise InputError(f"{path}: not a readable glTF/GLB")
    return gltf


# the largest glTF file read: a GLB of 26,719 vertices with all 52 ARKit targets is ~17 MB, a
# 10-minute 120 fps animation of a 100-bone rig ~0.3 GB of floats would be beyond any exporter's
# habit; 256 MiB is ten times a dense production head and still far below the machines' memory
MAX_GLTF_FILE_BYTES = 256 << 20


def check_file(path, *, max_bytes: int = MAX_GLTF_FILE_BYTES, what: str = "head file") -> int:
    """The size of `path` if it is a regular file of at most `max_bytes`, else InputError (a FIFO
    would block the reader for ever, /dev/zero would fill the memory)."""
    import os
    import stat

    try:
        st = os.stat(path)
    except OSError as e:
        raise InputError(f"{path}: cannot read: {e.strerror or e}") from None
    if not stat.S_ISREG(st.st_mode):
        raise InputError(f"{path}: not a regular file; expected a {what}")
    if st.st_size > max_bytes:
        raise InputError(f"{path}: {st.st_size} bytes; a {what} of at most {max_bytes >> 20} MiB is expected")
    return st.st_size


def _node_matrix(node, path, i) -> np.ndarray:
    from winded.textfile import json_numbers

    def vec(v, name, n):
        a = json_numbers(v, f"{path}: node {i} {name}", max_abs=1e12)
        if a.shape != (n,):
            raise InputError(f"{path}: node {i} {name} has {a.size} numbers; expected {n}")
        return a
    if node.matrix is not None:
        return vec(node.matrix, "matrix", 16).reshape(4, 4).T  # glTF stores column-major
    from winded.dsp import quat_to_matrix  # scipy.spatial's import costs more than the file
    m = np.eye(4)
    r = vec(node.rotation, "rotation", 4) if node.rotation is not None else np.array([0.0, 0, 0, 1])
    if not np.linalg.norm(r) > 1e-12:
        raise InputError(f"{path}: node {i} rotation is a zero quaternion; expected a unit quaternion")
    sc = vec(node.scale, "scale", 3) if node.scale is not None else np.ones(3)
    m[:3, :3] = quat_to_matrix(r) * sc
    m[:3, 3] = vec(node.translation, "translation", 3) if node.translation is not None else 0.0
    return m
