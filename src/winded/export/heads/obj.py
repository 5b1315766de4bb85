"""Heads from a folder of OBJ shapes sharing the neutral mesh's vertex order (the ICT FaceKit layout).

Why by hand: the OBJ reader is a dozen numpy lines for the ``v``/``f``/``usemtl`` subset that shape
folders use (trimesh would reorder or merge vertices, which breaks the shared vertex order the
shapes rely on).
"""
from __future__ import annotations

import gzip
from pathlib import Path

import numpy as np

from winded.errors import InputError
from winded.export.heads.types import (MAX_HEAD_FILE_BYTES, _MOUTH_IN, _PUPIL, _SCLERA, _SKIN, _TEETH, Head, _unit_scale,
                                       check_head_arrays, check_head_file, match_arkit_names, vertex_normals)

# ---------------------------------------------------------------- OBJ folders (ICT FaceKit layout)

NEUTRAL_NAMES = ("generic_neutral_mesh", "neutral", "base", "basis")
# ICT FaceKit parts drawn with transparency in its own viewer (eye-wetness and shadow shells);
# opaque in a single-material export they would hide the eyes, so they are dropped by default.
OVERLAY_MATERIALS = ("M_EyeOcclusion", "M_LacrimalFluid", "M_EyeBlend")
# ICT FaceKit topology (ICT-FaceKit README, "Face Model Topology" table): 26,719 vertices,
# geometry #2 "Mouth socket" = vertex indices [11248:13293] inclusive
ICT_VERTEX_COUNT = 26719
ICT_MOUTH_SOCKET = (11248, 13293)
# display colours of the ICT FaceKit parts (linear RGB); other materials get skin
_MATERIAL_COLORS = {
    "face": _SKIN, "backhead": _SKIN, "gums": np.array([0.55, 0.25, 0.27]),
    "teeth": _TEETH, "sclera": _SCLERA, "iris": np.array([0.25, 0.16, 0.09]),
    "eyelashes": np.array([0.30, 0.22, 0.18]),
}


def _obj_stem(path: Path) -> str:
    name = path.name
    for suffix in (".obj.gz", ".obj"):
        if name.lower().endswith(suffix):
            return name[: -len(suffix)]
    return path.stem


def _read_text(path: Path) -> str:
    """The text of an OBJ or .obj.gz shape file: a regular file of sane size (a FIFO would
    block, /dev/zero fill the memory), and at most MAX_HEAD_FILE_BYTES once decompressed."""
    import zlib
    check_head_file(path)
    try:
        if path.name.lower().endswith(".gz"):
            with gzip.open(path, "rb") as f:
                data = f.read(MAX_HEAD_FILE_BYTES + 1)
            if len(data) > MAX_HEAD_FILE_BYTES:
                raise InputError(f"{path}: decompresses to more than {MAX_HEAD_FILE_BYTES >> 20} MiB; expected an OBJ shape")
        else:
            data = path.read_bytes()
    except (OSError, EOFError, zlib.error) as e:  # gzip.BadGzipFile is an OSError
        raise InputError(f"{path}: cannot read: {getattr(e, 'strerror', None) or e}") from None
    return data.decode("utf-8", errors="replace")


def read_obj_vertices(path: Path) -> np.ndarray:
    """(V, 3) float64 of the ``v`` lines of an OBJ (optionally gzip'd)."""
    text = _read_text(path)
    lines = [ln for ln in text.splitlines() if ln.startswith("v ")]
    if not lines:
        raise InputError(f"{path}: no 'v' vertex lines; expected an OBJ mesh")
    try:
        vals = np.array(" ".join(ln[2:] for ln in lines).split(), dtype=np.float64)
        if vals.size % len(lines) == 0 and vals.size // len(lines) >= 3:
            return vals.reshape(len(lines), -1)[:, :3]
        return _slow_vertices(path, lines)
    except ValueError:
        return _slow_vertices(path, lines)


def _slow_vertices(path, lines):
    out = []
    for ln in lines:
        parts = ln.split()
        try:
            out.append([float(x) for x in parts[1:4]])
        except ValueError:
            raise InputError(f"{path}: vertex line {ln[:60]!r}; expected 'v x y z' numbers") from None
        if len(parts) < 4:
            raise InputError(f"{path}: vertex line {ln[:60]!r}; expected 'v x y z'")
    return np.array(out)


def read_obj(path: Path):
    """Positions (V, 3), triangles (T, 3) (polygons fan-triangulated) and per-triangle material
    names of an OBJ.  Indices follow OBJ's 1-based and negative conventions.

    Vectorised: lines are classified once, numbers parsed by numpy, polygons fanned with index
    arithmetic; a file that does not parse goes through the line-by-line reader, which names
    the line at fault."""
    text = _read_text(path)
    lines = text.splitlines()
    kinds = np.array([ln[:2] for ln in lines])
    is_v, is_f = kinds == "v ", kinds == "f "
    is_m = np.array([ln.startswith("usemtl") for ln in lines]) if lines else np.zeros(0, bool)
    try:
        v_lines = [lines[i] for i in np.flatnonzero(is_v)]
        verts = np.array(" ".join(ln[2:] for ln in v_lines).split(), dtype=np.float64).reshape(len(v_lines), 3)
        f_pos = np.flatnonzero(is_f)
        tokens = np.array(" f ".join(lines[i][2:] for i in f_pos).split() + ["f"])
        tokens = np.char.partition(tokens, "/")[:, 0]  # 'v/vt/vn' -> 'v'
        marks = np.flatnonzero(tokens == "f")
        if len(marks) != len(f_pos):  # an 'f' token inside a face line: let the line reader name it
            return _read_obj_lines(path, text)
        counts = np.diff(np.concatenate([[-1], marks])) - 1
        idx = tokens[tokens != "f"].astype(np.int64)
    except (ValueError, OverflowError):
        return _read_obj_lines(path, text)
    if not len(v_lines):
        raise InputError(f"{path}: no 'v' vertex lines; expected an OBJ mesh")
    if not len(f_pos):
        raise InputError(f"{path}: no 'f' face lines; the neutral mesh needs faces")
    if np.any(counts < 3):
        return _read_obj_lines(path, text)
    # negative indices count back from the vertices defined before the face's line
    nv_before = np.cumsum(is_v)[f_pos]
    poly = np.repeat(np.arange(len(f_pos)), counts)
    idx = np.where(idx > 0, idx - 1, nv_before[poly] + idx)
    start = np.concatenate([[0], np.cumsum(counts)[:-1]])
    n_tri = counts - 2
    tri_poly = np.repeat(np.arange(len(f_pos)), n_tri)
    k = np.arange(n_tri.sum()) - np.repeat(np.concatenate([[0], np.cumsum(n_tri)[:-1]]), n_tri) + 1
    base = start[tri_poly]
    tris = np.stack([idx[base], idx[base + k], idx[base + k + 1]], axis=1)
    if tris.min() < 0 or tris.max() >= len(verts):
        raise InputError(f"{path}: a face refers to a vertex outside 1..{len(verts)}")
    # material of each face: the last usemtl line before it
    m_pos = np.flatnonzero(is_m)
    names = np.array([""] + [lines[i][6:].strip() for i in m_pos], dtype=object)
    which = np.searchsorted(m_pos, f_pos)  # number of usemtl lines before each face
    return verts, tris, names[which][tri_poly]


def _read_obj_lines(path: Path, text: str):
    verts, tris, mats = [], [], []
    material = ""
    nv = 0
    for lineno, ln in enumerate(text.splitlines(), 1):
        if ln.startswith("v "):
            parts = ln.split()
            try:
                verts.append((float(parts[1]), float(parts[2]), float(parts[3])))
            except (ValueError, IndexError):
                raise InputError(f"{path}:{lineno}: vertex {ln[:60]!r}; expected 'v x y z' numbers") from None
            nv += 1
        elif ln.startswith("f "):
            try:
                idx = [int(tok.split("/", 1)[0]) for tok in ln.split()[1:]]
            except ValueError:
                raise InputError(f"{path}:{lineno}: face {ln[:60]!r}; expected 'f i j k ...' vertex indices") from None
            if len(idx) < 3:
                raise InputError(f"{path}:{lineno}: face with {len(idx)} vertices; expected 3 or more")
            idx = [i - 1 if i > 0 else nv + i for i in idx]
            for k in range(1, len(idx) - 1):
                tris.append((idx[0], idx[k], idx[k + 1]))
                mats.append(material)
        elif ln.startswith("usemtl"):
            material = ln[6:].strip()
    if not verts:
        raise InputError(f"{path}: no 'v' vertex lines; expected an OBJ mesh")
    if not tris:
        raise InputError(f"{path}: no 'f' face lines; the neutral mesh needs faces")
    if min(min(t) for t in tris) < 0 or max(max(t) for t in tris) >= len(verts):
        raise InputError(f"{path}: a face refers to a vertex outside 1..{len(verts)}")
    return np.array(verts), np.array(tris, dtype=np.int64), np.array(mats, dtype=object)



def _paint_eyes(pos, tris, mats, colors) -> None:
    """Paint an iris and a pupil on each sclera mesh (ICT FaceKit's eyeballs are textured, and
    their iris sits under a cornea drawn transparent): vertices near the forward (+Z) pole."""
    for m in sorted(set(mats)):
        if "sclera" not in str(m).lower():
            continue
        v = np.unique(tris[mats == m].ravel())
        p = pos[v]
        c = 0.5 * (p.min(0) + p.max(0))
        d = p - c
        fwd = d[:, 2] / np.maximum(np.linalg.norm(d, axis=1), 1e-12)
        colors[v[fwd > 0.88]] = _MATERIAL_COLORS["iris"]
        colors[v[fwd > 0.965]] = _PUPIL


def _load_obj_folder(folder: Path, *, scale=None, drop_overlays=True) -> Head:
    files = sorted(p for p in folder.iterdir() if p.name.lower().endswith((".obj", ".obj.gz")))
    if not files:
        raise InputError(f"{folder}: no .obj or .obj.gz files; expected a neutral mesh and shapes sharing its vertex order")
    stems = {_obj_stem(p): p for p in files}
    neutral = next((stems[s] for n in NEUTRAL_NAMES for s in stems if s.lower() == n), None)
    if neutral is None:
        raise InputError(f"{folder}: no neutral mesh; expected one named {', '.join(n + '.obj' for n in NEUTRAL_NAMES)} "
                         f"(found {', '.join(sorted(stems)[:6])}{'...' if len(stems) > 6 else ''})")
    pos, tris, mats = read_obj(neutral)
    matches = match_arkit_names([s for s in stems if stems[s] != neutral])
    ignored = sorted(s for s in stems if stems[s] != neutral and s not in matches)
    if not matches:
        raise InputError(f"{folder}: no shape file has an ARKit blend-shape name (found {', '.join(ignored[:8])}); "
                         "expected names like jawOpen.obj, browDown_L.obj, eyeSquintLeft.obj")
    targets: dict[str, np.ndarray] = {}
    for stem, canon in matches.items():
        v = read_obj_vertices(stems[stem])
        if v.shape[0] != pos.shape[0]:
            raise InputError(f"{stems[stem]}: {v.shape[0]} vertices; expected {pos.shape[0]} like the neutral mesh "
                             f"{neutral.name} (shapes must share the neutral's vertex order)")
        delta = v - pos
        targets[canon] = targets[canon] + delta if canon in targets else delta
    check_head_arrays(neutral, pos, tris, {})
    for canon, d in targets.items():
        if not np.all(np.isfinite(d)):
            bad = sorted(stems[k].name for k in matches if matches[k] == canon)
            raise InputError(f"{folder / bad[0]}: vertex positions contain NaN or infinity")
    s = _unit_scale(pos, scale)
    dropped = []
    if drop_overlays:
        overlay = np.isin(mats, OVERLAY_MATERIALS)
        dropped = sorted(set(mats[overlay]))
        tris, mats = tris[~overlay], mats[~overlay]
    colors = np.tile(_SKIN, (len(pos), 1))
    for key, c in _MATERIAL_COLORS.items():
        sel = np.array([key in str(m).lower() for m in mats])
        if sel.any():
            colors[tris[sel].ravel()] = c
    _paint_eyes(pos, tris, mats, colors)
    if len(pos) == ICT_VERTEX_COUNT:
        # the mouth socket is part of M_Face: give it the dark of a mouth's inside, or an open
        # jaw shows a skin-coloured cavity that reads like a tongue
        colors[ICT_MOUTH_SOCKET[0]:ICT_MOUTH_SOCKET[1] + 1] = _MOUTH_IN
    from winded.retarget import ARKIT_NAMES
    order = [n for n in ARKIT_NAMES if n in targets]
    P = pos * s
    return Head(positions=P, normals=vertex_normals(P, tris), indices=tris,
                targets={n: targets[n] * s for n in order}, name=folder.name, source=str(folder), colors=colors,
                info={"units_scale_m": s, "neutral": neutral.name, "dropped_materials": dropped,
                      "ignored_files": ignored,
                      "shape_files": {c: sorted(stems[k].name for k in matches if matches[k] == c) for c in order}})


