"""Facial landmark regions on a head, and what a morph target or a set of weights does to them:
the measurements behind "the procedural head's targets move the face like the ICT FaceKit's"
and "the face at effort does not smile" (tests/test_face_semantics.py, docs/expression.md).

Landmarks follow the 68-point iBUG 300-W layout (Sagonas et al. 2013; dlib's shape predictor):
0-16 jaw line (8 = chin), 17-21 / 22-26 the character's right / left brow (21, 22 inner),
30 nose tip, 31 / 35 the nostrils, 36-41 / 42-47 right / left eye (37, 38 upper lid; 40, 41 lower
lid), 48 / 54 mouth corners, 51 / 57 upper / lower lip midpoints (vermilion border), 62 / 66 the
inner lip midpoints.  The ICT FaceKit folder names its 68 vertices in vertex_indices.json
(`idx_to_landmark_verts`); the procedural head names its own in `info["landmarks"]`.  A cheek
point is not among the 68: it is derived the same way on both heads (below the outer half of
the lower lid, level with the nose between the lid and the nostril).

A region is the skin around a landmark: the vertices within a radius (a fraction of the
interocular distance) on the landmark's own connected part of the mesh whose normal faces the
landmark's own (so no eyeball, teeth or socket behind it).
Its displacement is the mean displacement of its vertices.

Why by hand: a few numpy lines on the loaders' `Head`; the similarity alignment is
`scipy.linalg.orthogonal_procrustes` plus a scale.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from scipy.linalg import orthogonal_procrustes
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from winded.errors import InputError

# region name -> iBUG landmark indices whose mean is the region's centre ("cheek*" are derived)
REGIONS = {
    "mouthCornerL": (54,), "mouthCornerR": (48,),
    "upperLip": (51,), "lowerLip": (57,), "chin": (8,),
    "upperLidL": (43, 44), "upperLidR": (37, 38), "lowerLidL": (46, 47), "lowerLidR": (40, 41),
    "browInnerL": (22,), "browInnerR": (21,), "browOuterL": (25,), "browOuterR": (18,),
    "cheekL": (), "cheekR": (),
    "nostrilL": (35,), "nostrilR": (31,),
}
# landmarks for the similarity alignment: stable points (eye corners, nose, mouth corners, chin)
ALIGN = (36, 39, 42, 45, 30, 33, 48, 54, 8, 21, 22)
# region radius in interocular distances (outer eye corners 36-45, about 90 mm on an adult):
# 0.045 is about 4 mm, less than half the lip height and the eye opening, so lip regions do not
# reach across the lip line nor lid regions across the eye
REGION_RADIUS = 0.045
# lid regions: the lid margin (about 2 mm), not the lashes and the lid skin above
LID_RADIUS = 0.02


def landmark_vertices(head) -> dict[int, int]:
    """{iBUG index: vertex} for a head that names its landmarks: `info["landmarks"]` (vertex per
    index) or an ICT-layout folder's vertex_indices.json."""
    lm = head.info.get("landmarks")
    if lm is None:
        path = Path(head.source) / "vertex_indices.json" if head.source else None
        if path is None or not path.is_file():
            raise InputError(f"{head.name}: no landmarks; expected info['landmarks'] or {path or 'vertex_indices.json'} "
                             "with 'idx_to_landmark_verts' (68 iBUG points)")
        try:
            idx = json.loads(path.read_text())["idx_to_landmark_verts"]
        except (OSError, ValueError, KeyError, TypeError) as e:
            raise InputError(f"{path}: cannot read 'idx_to_landmark_verts': {e}") from None
        if len(idx) != 68 or not all(isinstance(i, int) and 0 <= i < len(head.positions) for i in idx):
            raise InputError(f"{path}: 'idx_to_landmark_verts' must be 68 vertex indices below {len(head.positions)}")
        lm = dict(enumerate(idx))
    return {int(k): int(v) for k, v in lm.items()}


def landmark_points(head) -> dict[int, np.ndarray]:
    """{iBUG index: (3,) position (m) on the neutral}."""
    return {k: head.positions[v].astype(np.float64) for k, v in landmark_vertices(head).items()}


def _interocular(points) -> float:
    return float(np.linalg.norm(points[45] - points[36]))


def region_seeds(head) -> dict[str, list[int]]:
    """{region name: the landmark vertices it grows from} (the cheek's: derived, see module doc)."""
    lm = landmark_vertices(head)
    pts = {k: head.positions[v].astype(np.float64) for k, v in lm.items()}
    out = {name: [lm[i] for i in idx] for name, idx in REGIONS.items() if idx}
    used = np.zeros(len(head.positions), bool)
    used[head.indices.ravel()] = True
    skin = np.where(used[:, None], head.positions.astype(np.float64), np.nan)
    for side, lid, corner, nostril in (("L", (46, 47), 45, 35), ("R", (40, 41), 36, 31)):
        # below the outer half of the lower lid, at the height halfway between the lid and the
        # nostril; the most forward skin vertex there (the cheek's surface, not the skull behind)
        x = 0.5 * (np.mean([pts[i][0] for i in lid]) + pts[corner][0])
        y = 0.5 * (np.mean([pts[i][1] for i in lid]) + pts[nostril][1])
        near = np.hypot(skin[:, 0] - x, skin[:, 1] - y) < 0.05 * _interocular(pts)
        out["cheek" + side] = [int(np.flatnonzero(near)[np.argmax(skin[near, 2])])]
    return out


def regions(head) -> dict[str, np.ndarray]:
    """{region name: vertex indices} of the skin around each landmark."""
    seeds = region_seeds(head)
    iod = _interocular(landmark_points(head))
    p = head.positions.astype(np.float64)
    n = head.normals.astype(np.float64)
    tree = cKDTree(p)
    # connected parts of the mesh: a region stays on its landmark's part (not the eyeball or the
    # teeth right behind a lid or a lip)
    tri = head.indices.astype(np.int64)
    adj = coo_matrix((np.ones(tri.size), (tri.ravel(), np.roll(tri, 1, axis=1).ravel())), shape=(len(p), len(p)))
    part = connected_components(adj, directed=False)[1]
    out = {}
    for name, vs in seeds.items():
        r = (LID_RADIUS if "Lid" in name else REGION_RADIUS) * iod
        found = []
        for v in vs:
            idx = np.array(tree.query_ball_point(p[v], r), dtype=np.int64)
            found.append(idx[(n[idx] @ n[v] > 0.5) & (part[idx] == part[v])])
        out[name] = np.unique(np.concatenate(found))
    return out


def alignment(src_head, dst_head):
    """(scale, R) such that scale * R @ v in src_head's frame is v in dst_head's frame (least squares
    similarity over the ALIGN landmarks)."""
    a, b = landmark_points(src_head), landmark_points(dst_head)
    A = np.array([a[i] for i in ALIGN])
    B = np.array([b[i] for i in ALIGN])
    A0, B0 = A - A.mean(0), B - B.mean(0)
    R, _ = orthogonal_procrustes(A0, B0)   # A0 @ R ~ B0
    scale = float(np.sum((A0 @ R) * B0) / np.sum(A0 * A0))
    return scale, R.T


def region_motion(head, delta, regs=None) -> dict[str, np.ndarray]:
    """{region: (3,) mean displacement (m)} of a (V, 3) delta."""
    regs = regions(head) if regs is None else regs
    d = np.asarray(delta, dtype=np.float64)
    return {k: d[v].mean(0) for k, v in regs.items()}


def compare_targets(head, ref, names=None, *, moving=1 / 3):
    """Per target and region, the displacement of `head` (aligned to `ref`'s frame and scale)
    against `ref`'s.  A region moves when its displacement is more than `moving` x the largest
    region displacement of that target on that head.  Returns {target: {region: row}} with
    row = {"ref_mm", "head_mm", "cos", "ref_moves", "head_moves"} (mm in ref's scale)."""
    scale, R = alignment(head, ref)
    rh, rr = regions(head), regions(ref)
    names = [n for n in (names or head.targets) if n in head.targets and n in ref.targets]
    out = {}
    for name in names:
        mh = {k: scale * (R @ v) for k, v in region_motion(head, head.targets[name], rh).items()}
        mr = region_motion(ref, ref.targets[name], rr)
        top_h = max(np.linalg.norm(v) for v in mh.values())
        top_r = max(np.linalg.norm(v) for v in mr.values())
        rows = {}
        for k in mr:
            a, b = mh[k], mr[k]
            na, nb = np.linalg.norm(a), np.linalg.norm(b)
            rows[k] = {"ref_mm": 1000 * nb, "head_mm": 1000 * na,
                       "cos": float(a @ b / (na * nb)) if na > 0 and nb > 0 else 0.0,
                       "ref_moves": bool(nb > moving * top_r), "head_moves": bool(na > moving * top_h)}
        out[name] = rows
    return out


def face_measures(head, positions, regs=None, lms=None) -> dict[str, float]:
    """Distances (m) on a deformed mesh (V, 3) that say what a face shows:
    corner_rise_{L,R}: mouth corner height minus the upper-lip midpoint's (a smile raises it);
    lip_aperture: inner lip midpoints apart; eye_aperture_{L,R}: upper minus lower lid margin height
    (landmark vertices 37, 38 - 41, 40 and 43, 44 - 47, 46);
    brow_{L,R}: mean height of the inner and outer brow regions; cheek_{L,R}: cheek height;
    mouth_width: the corners apart (stretched lips widen it)."""
    regs = regions(head) if regs is None else regs
    lm = landmark_vertices(head) if lms is None else lms
    p = np.asarray(positions, dtype=np.float64)
    y = {k: p[v, 1].mean() for k, v in regs.items()}
    c = {k: p[v].mean(0) for k, v in regs.items() if k.startswith("mouthCorner")}
    out = {"lip_aperture": float(np.linalg.norm(p[lm[62]] - p[lm[66]])),
           "mouth_width": float(np.linalg.norm(c["mouthCornerL"] - c["mouthCornerR"]))}
    for s, lids in (("L", (43, 44, 47, 46)), ("R", (38, 37, 40, 41))):
        out["corner_rise_" + s] = float(y["mouthCorner" + s] - y["upperLip"])
        out["eye_aperture_" + s] = float(np.mean([p[lm[i], 1] for i in lids[:2]]) - np.mean([p[lm[i], 1] for i in lids[2:]]))
        out["brow_" + s] = float(0.5 * (y["browInner" + s] + y["browOuter" + s]))
        out["cheek_" + s] = float(y["cheek" + s])
    return out

