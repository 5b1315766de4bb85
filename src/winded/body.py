"""Body stage: segment masses, centres of mass and inertia (de Leva 1996), carried loads.

A `BodyModel` places de Leva's segments (head+neck, trunk or upper/middle/lower trunk, upper
arms, forearms, hands, thighs, shanks, feet) on a skeleton found by `winded.humanoid`:

* every segment end point ("landmark") is a fixed linear combination of joint positions,
  plus at most one vector rigidly attached to the segment's own joint frame (for end points
  that no joint marks, such as the vertex of a skeleton without a head End Site);
* the segment's centre of mass lies on the line between its two end points at de Leva's
  fraction, its mass is de Leva's fraction of the body mass, its principal moments of inertia
  are m (r L)^2 with de Leva's radii of gyration r and the segment length L measured on the
  skeleton (frame 0 of the motion that built the body);
* carried loads are point masses (zero inertia) that move with the hands (at the hand's
  centre of mass) and with the upper back.  They are extra "segments" flagged by `is_load`.

Everything is packed into small index/weight arrays so that `segment_state` is a handful of
vectorized gathers over frames; the offline mechanics and the live streaming mechanics both
call it.  Written by hand because no maintained library maps de Leva's model onto arbitrary
BVH skeletons (OpenSim needs its own model files).  docs/mechanics.md lists the end points.
"""
from __future__ import annotations

import re
from dataclasses import dataclass, field

import numpy as np

from winded.errors import InputError, ParameterError, check_range
from winded.physiology.person import MASS_KG_RANGE

LOAD_KG_RANGE = (0, 200)  # carried masses (validation only)

G_M_S2 = 9.80665  # standard gravity (CGPM 1901), m/s^2


@dataclass(frozen=True)
class Loads:
    """Carried masses, kg: one in each hand, one on the back (point masses moving with their segment)."""

    left_hand_kg: float = 0.0
    right_hand_kg: float = 0.0
    back_kg: float = 0.0

    def __post_init__(self):
        check_range("load in the left hand", self.left_hand_kg, *LOAD_KG_RANGE, unit="kg")
        check_range("load in the right hand", self.right_hand_kg, *LOAD_KG_RANGE, unit="kg")
        check_range("load on the back", self.back_kg, *LOAD_KG_RANGE, unit="kg")

    @property
    def total_kg(self) -> float:
        return self.left_hand_kg + self.right_hand_kg + self.back_kg


# ---------------------------------------------------------------------------------------
# de Leva P. (1996) Adjustments to Zatsiorsky-Seluyanov's segment inertia parameters.
# J Biomech 29(9):1223-1230, Table 4 (as reproduced in ../shared/DESIGN.md section 4).
# Per segment: mass fraction of body mass, CoM fraction of segment length from the FIRST end
# point, radii of gyration (sagittal, transverse, longitudinal) as fractions of length.
# "Sagittal" is the radius about the sagittal (antero-posterior) axis, "transverse" about the
# medio-lateral axis, "longitudinal" about the segment's long axis.
DE_LEVA = {
    "female": {
        "head": (0.0668, 0.4841, (0.271, 0.295, 0.261)),
        "trunk": (0.4257, 0.4964, (0.307, 0.292, 0.147)),
        "upper_trunk": (0.1545, 0.2077, (0.746, 0.502, 0.718)),
        "middle_trunk": (0.1465, 0.4512, (0.433, 0.354, 0.415)),
        "lower_trunk": (0.1247, 0.4920, (0.433, 0.402, 0.444)),
        "upper_arm": (0.0255, 0.5754, (0.278, 0.260, 0.148)),
        "forearm": (0.0138, 0.4559, (0.261, 0.257, 0.094)),
        # DESIGN.md notes sources disagree on the female hand's sagittal Rg (.531 or .631);
        # we take .531, the value printed in DESIGN's table.
        "hand": (0.0056, 0.7474, (0.531, 0.454, 0.335)),
        "thigh": (0.1478, 0.3612, (0.369, 0.364, 0.162)),
        "shank": (0.0481, 0.4352, (0.267, 0.263, 0.092)),
        "foot": (0.0129, 0.4014, (0.299, 0.279, 0.139)),
    },
    "male": {
        "head": (0.0694, 0.5002, (0.303, 0.315, 0.261)),
        "trunk": (0.4346, 0.5138, (0.328, 0.306, 0.169)),
        "upper_trunk": (0.1596, 0.2999, (0.716, 0.454, 0.659)),
        "middle_trunk": (0.1633, 0.4502, (0.482, 0.383, 0.468)),
        "lower_trunk": (0.1117, 0.6115, (0.615, 0.551, 0.587)),
        "upper_arm": (0.0271, 0.5772, (0.285, 0.269, 0.158)),
        "forearm": (0.0162, 0.4574, (0.276, 0.265, 0.121)),
        "hand": (0.0061, 0.7900, (0.628, 0.513, 0.401)),
        "thigh": (0.1416, 0.4095, (0.329, 0.329, 0.149)),
        "shank": (0.0433, 0.4395, (0.251, 0.246, 0.102)),
        "foot": (0.0137, 0.4415, (0.257, 0.245, 0.124)),
    },
}

# de Leva 1996 Table 1, mean segment lengths, mm (female / male): head+neck VERT-CERV
# 243.7 / 242.9; trunk CERV-MIDH 529.3 / 603.3; upper trunk SUPR-XYPH 142.5 / 170.7;
# middle trunk XYPH-OMPH 205.3 / 215.5; lower trunk OMPH-MIDH 181.5 / 145.7;
# forearm 264.3 / 268.9; hand (wrist-MET3) 78.0 / 86.2; shank 432.3 / 434.0; foot 228.3 / 258.1.
DE_LEVA_LENGTH_MM = {
    "female": {"head": 243.7, "trunk": 529.3, "upper_trunk": 142.5, "middle_trunk": 205.3,
               "lower_trunk": 181.5, "forearm": 264.3, "hand": 78.0, "shank": 432.3, "foot": 228.3},
    "male": {"head": 242.9, "trunk": 603.3, "upper_trunk": 170.7, "middle_trunk": 215.5,
             "lower_trunk": 145.7, "forearm": 268.9, "hand": 86.2, "shank": 434.0, "foot": 258.1},
}

SEXES = ("female", "male", "unspecified")
REGIONS = ("head", "trunk", "arms", "legs")
TRUNK_MODES = ("whole", "split")


def _params(sex: str, kind: str) -> tuple[float, float, np.ndarray]:
    """(mass fraction, CoM fraction, radii (sag, trv, lon)); 'unspecified' = mean of both tables."""
    if sex == "unspecified":
        f, m = DE_LEVA["female"][kind], DE_LEVA["male"][kind]
        return (0.5 * (f[0] + m[0]), 0.5 * (f[1] + m[1]), 0.5 * (np.array(f[2]) + np.array(m[2])))
    p = DE_LEVA[sex][kind]
    return p[0], p[1], np.array(p[2], dtype=float)


def _length_mm(sex: str, kind: str) -> float:
    if sex == "unspecified":
        return 0.5 * (DE_LEVA_LENGTH_MM["female"][kind] + DE_LEVA_LENGTH_MM["male"][kind])
    return DE_LEVA_LENGTH_MM[sex][kind]


# ---------------------------------------------------------------------------------------
@dataclass(frozen=True)
class BodyModel:
    """Segments (and carried loads) placed on one skeleton.

    segment_names : tuple[str] [shape=(S,)]   e.g. "head", "trunk", "left_upper_arm", ...,
                                              then "load_left_hand", "load_right_hand",
                                              "load_back" for non-zero loads
    mass_kg : np.ndarray [shape=(S,)]         segment (or load) mass, kg
    region : np.ndarray[str] [shape=(S,)]     one of head, trunk, arms, legs (hand loads: arms,
                                              back load: trunk)
    proximal_joint, distal_joint : np.ndarray[int] [shape=(S,)]
                                              joint marking the first / second end point
                                              (-1: a computed point, e.g. mid-hip or an
                                              estimated vertex; see `endpoints`)
    endpoints : tuple[tuple[str, str]]        human-readable end points actually used
    com_fraction : np.ndarray [shape=(S,)]    CoM position from the first end point, 0..1
    length_m : np.ndarray [shape=(S,)]        segment length measured on the skeleton, m
    inertia_kg_m2 : np.ndarray [shape=(S, 3)] principal moments about the segment frame's
                                              x (medio-lateral), y (longitudinal),
                                              z (antero-posterior) axes, kg m^2 (0 for loads)
    is_load : np.ndarray[bool] [shape=(S,)]
    body_mass_kg : float                      the person's mass (without loads)
    total_mass_kg : float                     body + loads (the displaced mass)
    """

    segment_names: tuple[str, ...]
    mass_kg: np.ndarray
    region: np.ndarray
    proximal_joint: np.ndarray
    distal_joint: np.ndarray
    endpoints: tuple[tuple[str, str], ...]
    com_fraction: np.ndarray
    length_m: np.ndarray
    inertia_kg_m2: np.ndarray
    is_load: np.ndarray
    body_mass_kg: float
    total_mass_kg: float
    sex: str
    trunk: str
    loads: Loads
    n_joints: int
    # packed CoM formula: com_s = sum_k w[s,k] pos[idx[s,k]] + R[attach[s]] @ offset[s]
    com_joint_idx: np.ndarray = field(repr=False)
    com_joint_w: np.ndarray = field(repr=False)
    attach_joint: np.ndarray = field(repr=False)
    com_offset_local: np.ndarray = field(repr=False)
    # principal frame of each segment relative to its attach joint's frame (x, y, z, w)
    frame_local_xyzw: np.ndarray = field(repr=False)
    info: dict = field(default_factory=dict)

    @property
    def n_segments(self) -> int:
        return len(self.segment_names)

    def region_mask(self, region: str) -> np.ndarray:
        """Boolean mask (S,) of the segments of one region."""
        return self.region == region


# ---------------------------------------------------------------------------------------
# points: {joint: weight} plus an optional vector attached to one joint's frame
@dataclass
class _Point:
    w: dict
    attach: int = -1
    v: np.ndarray = field(default_factory=lambda: np.zeros(3))
    label: str = ""

    def position(self, pos0: np.ndarray, rot0_m: np.ndarray) -> np.ndarray:
        p = sum(wt * pos0[j] for j, wt in self.w.items())
        if self.attach >= 0:
            p = p + rot0_m[self.attach] @ self.v
        return np.asarray(p, dtype=float)


def _joint(j: int, label: str) -> _Point:
    return _Point({j: 1.0}, label=label)


def _lerp(a: _Point, b: _Point, t: float, label: str = "") -> _Point:
    w: dict = {}
    for j, x in a.w.items():
        w[j] = w.get(j, 0.0) + (1 - t) * x
    for j, x in b.w.items():
        w[j] = w.get(j, 0.0) + t * x
    if a.attach >= 0 and b.attach >= 0 and a.attach != b.attach:
        raise ValueError("cannot combine points attached to two different joints")
    attach = a.attach if a.attach >= 0 else b.attach
    v = (1 - t) * (a.v if a.attach >= 0 else 0) + t * (b.v if b.attach >= 0 else 0)
    return _Point(w, attach, np.asarray(v, dtype=float) * np.ones(3), label)


def _quat_to_matrix(q: np.ndarray) -> np.ndarray:
    from winded.dsp import quat_to_matrix

    return quat_to_matrix(q)


def _index_of(humanoid_map) -> dict:
    """Accept a HumanoidMap (with .index) or a plain {canonical: joint index} dict."""
    idx = getattr(humanoid_map, "index", humanoid_map)
    if not isinstance(idx, dict):
        raise ParameterError("humanoid_map must be a winded.humanoid.HumanoidMap or a {canonical bone: joint index} dict")
    return {k: int(v) for k, v in idx.items() if v is not None}


def _descendants(parents: np.ndarray, j: int) -> list[int]:
    out, frontier = [], [j]
    while frontier:
        kids = [int(c) for c in np.flatnonzero(np.isin(parents, frontier))]
        out.extend(kids)
        frontier = kids
    return out


# the middle finger's first joint (= 3rd metacarpal head): CC "..._Mid1", Mixamo "...HandMiddle1",
# Unity/VRM "LeftMiddleProximal"
_MIDDLE_FINGER = re.compile(r"(mid|middle)[_ .]?0?1$|middle_?proximal$")
_THUMB = re.compile(r"thumb")
_MIN_SEGMENT_M = 0.01


def build_body(motion, humanoid_map, *, mass_kg: float, sex: str = "unspecified",
               loads: Loads = Loads(), trunk: str = "whole") -> BodyModel:
    """Place de Leva's segments on the skeleton of `motion`.

    motion : winded.motion.Motion          frame 0 fixes the rigid attachment of computed end
                                           points and the segment principal frames
    humanoid_map : HumanoidMap | dict      canonical bone -> joint index (winded.humanoid)
    mass_kg : float in [20, 300]           body mass without loads
    sex : "female" | "male" | "unspecified" (mean of de Leva's two tables)
    loads : Loads                          point masses in the hands and on the back
    trunk : "whole" | "split"              one trunk segment, or upper/middle/lower trunk
    """
    mass_kg = check_range("body mass", mass_kg, *MASS_KG_RANGE, unit="kg")
    if sex not in SEXES:
        raise ParameterError(f"sex must be one of {', '.join(SEXES)}, got {sex!r}")
    if trunk not in TRUNK_MODES:
        raise ParameterError(f"trunk must be 'whole' or 'split', got {trunk!r}")
    if not isinstance(loads, Loads):
        raise ParameterError("loads must be a winded.body.Loads")
    sk = motion.skeleton
    names = sk.names
    parents = np.asarray(sk.parents)
    idx = _index_of(humanoid_map)
    src = getattr(motion, "source", "<motion>")

    required = ["hips", "head"] + [f"{s}{b}" for s in ("left", "right") for b in
                                   ("UpperArm", "LowerArm", "Hand", "UpperLeg", "LowerLeg", "Foot")]
    missing = [b for b in required if b not in idx]
    if missing:
        raise InputError(f"{src}: the body model needs the bones {', '.join(missing)}, which the humanoid map lacks; "
                         f"map them with --bone-map")
    if motion.n_frames < 1:
        raise InputError(f"{src}: the motion has no frames")

    pos0 = np.asarray(motion.positions_m[0], dtype=float)
    rot0 = _quat_to_matrix(np.asarray(motion.rotations_xyzw[0], dtype=float))
    J = len(names)

    def jp(b):
        return _joint(idx[b], names[idx[b]])

    lat = pos0[idx["leftUpperLeg"]] - pos0[idx["rightUpperLeg"]]
    midhip = _lerp(jp("leftUpperLeg"), jp("rightUpperLeg"), 0.5, "mid-hip (between the hip joints)")
    cerv = jp("neck") if "neck" in idx else jp("head")
    if "neck" not in idx:
        cerv.label = f"{names[idx['head']]} (no neck bone: cervicale taken at the head joint)"
    up = cerv.position(pos0, rot0) - midhip.position(pos0, rot0)
    lat = lat / max(np.linalg.norm(lat), 1e-9)
    up = up / max(np.linalg.norm(up), 1e-9)
    fwd = np.cross(lat, up)
    fwd /= max(np.linalg.norm(fwd), 1e-9)
    trunk_len = float(np.linalg.norm(cerv.position(pos0, rot0) - midhip.position(pos0, rot0)))

    def attached_point(joint: int, world_vec: np.ndarray, label: str) -> _Point:
        """A point at pos[joint] + world_vec in frame 0, moving rigidly with the joint."""
        return _Point({joint: 1.0}, joint, rot0[joint].T @ world_vec, label)

    # --- vertex: an End Site under the head, else estimated --------------------------------
    head_j = idx["head"]
    ends = [c for c in sk.children(head_j) if bool(sk.is_end_site[c])]
    cerv_p = cerv.position(pos0, rot0)
    head_vec = pos0[head_j] - cerv_p
    vertex = None
    for c in ends:
        if np.linalg.norm(pos0[c] - pos0[head_j]) >= 0.03 and np.dot(pos0[c] - pos0[head_j], up) > 0:
            vertex = _joint(c, names[c])
    if vertex is None:
        # no head End Site: the vertex lies along cervicale->head, de Leva's head+neck length
        # scaled by the measured trunk length (head/trunk length ratio of de Leva Table 1)
        hn_len = trunk_len * _length_mm(sex, "head") / _length_mm(sex, "trunk")
        d = head_vec if np.linalg.norm(head_vec) > 1e-6 else up
        d = d / np.linalg.norm(d)
        vertex = attached_point(head_j, cerv_p + d * hn_len - pos0[head_j],
                                f"estimated vertex ({hn_len:.3f} m from the cervicale along {cerv.label}->{names[head_j]})")

    # --- hand distal point (3rd metacarpal head) --------------------------------------------
    def hand_tip(side: str) -> _Point:
        h = idx[f"{side}Hand"]
        desc = _descendants(parents, h)
        mids = [d for d in desc if _MIDDLE_FINGER.search(names[d].lower()) and not sk.is_end_site[d]]
        if mids:
            d = min(mids, key=lambda k: np.linalg.norm(pos0[k] - pos0[h]))
            if np.linalg.norm(pos0[d] - pos0[h]) >= _MIN_SEGMENT_M:
                return _joint(d, names[d])
        cands = [d for d in desc if not _THUMB.search(names[d].lower())]
        if cands:
            d = max(cands, key=lambda k: np.linalg.norm(pos0[k] - pos0[h]))
            if np.linalg.norm(pos0[d] - pos0[h]) >= _MIN_SEGMENT_M:
                return _joint(d, names[d])
        # no finger bones: extend the forearm direction by de Leva's hand/forearm length ratio
        e = idx[f"{side}LowerArm"]
        fa = pos0[h] - pos0[e]
        v = fa * _length_mm(sex, "hand") / _length_mm(sex, "forearm")
        return attached_point(h, v, f"estimated 3rd metacarpal ({names[h]} + forearm x {_length_mm(sex, 'hand') / _length_mm(sex, 'forearm'):.2f})")

    # --- toe tip: the farthest point under the foot -----------------------------------------
    def toe_tip(side: str) -> _Point:
        f = idx[f"{side}Foot"]
        desc = _descendants(parents, f)
        if desc:
            d = max(desc, key=lambda k: np.linalg.norm(pos0[k] - pos0[f]))
            if np.linalg.norm(pos0[d] - pos0[f]) >= _MIN_SEGMENT_M:
                return _joint(d, names[d])
        k = idx[f"{side}LowerLeg"]
        shank = np.linalg.norm(pos0[f] - pos0[k])
        v = fwd * shank * _length_mm(sex, "foot") / _length_mm(sex, "shank")
        return attached_point(f, v, f"estimated toe tip ({names[f]} + forward x shank x {_length_mm(sex, 'foot') / _length_mm(sex, 'shank'):.2f})")

    # --- segment list: (name, kind, region, first point, second point, attach joint) --------
    def pick(*bones):
        for b in bones:
            if b in idx:
                return idx[b]
        return idx["hips"]

    segs = [("head", "head", "head", vertex, cerv, head_j)]
    if trunk == "whole":
        segs.append(("trunk", "trunk", "trunk", cerv, midhip, pick("chest", "spine", "upperChest", "hips")))
    else:
        # split points along the spine polyline cervicale -> upperChest -> chest -> spine -> mid-hip,
        # at de Leva's length proportions (suprasternale sits below the cervicale by the trunk
        # length minus the three sub-trunk lengths)
        chain = [cerv] + [jp(b) for b in ("upperChest", "chest", "spine") if b in idx] + [midhip]
        cps = [c.position(pos0, rot0) for c in chain]
        seg_len = np.array([np.linalg.norm(cps[i + 1] - cps[i]) for i in range(len(cps) - 1)])
        arc = np.concatenate([[0.0], np.cumsum(seg_len)])
        total = arc[-1]

        def at(frac, label):
            s = frac * total
            i = int(np.clip(np.searchsorted(arc, s, side="right") - 1, 0, len(seg_len) - 1))
            t = (s - arc[i]) / seg_len[i] if seg_len[i] > 0 else 0.0
            return _lerp(chain[i], chain[i + 1], float(np.clip(t, 0, 1)), label)

        def fracs(sx):
            L = _length_mm(sx, "trunk")
            u, m, lo = (_length_mm(sx, k) for k in ("upper_trunk", "middle_trunk", "lower_trunk"))
            s0 = max(L - (u + m + lo), 0.0) / L
            return np.array([s0, s0 + u / L, s0 + (u + m) / L])

        fr = 0.5 * (fracs("female") + fracs("male")) if sex == "unspecified" else fracs(sex)
        supr = at(fr[0], "suprasternale (on the spine polyline)")
        xyph = at(fr[1], "xiphoid (on the spine polyline)")
        omph = at(fr[2], "omphalion (on the spine polyline)")
        segs += [("upper_trunk", "upper_trunk", "trunk", supr, xyph, pick("upperChest", "chest", "spine", "hips")),
                 ("middle_trunk", "middle_trunk", "trunk", xyph, omph, pick("chest", "spine", "upperChest", "hips")),
                 ("lower_trunk", "lower_trunk", "trunk", omph, midhip, pick("hips"))]
    for side in ("left", "right"):
        segs += [
            (f"{side}_upper_arm", "upper_arm", "arms", jp(f"{side}UpperArm"), jp(f"{side}LowerArm"), idx[f"{side}UpperArm"]),
            (f"{side}_forearm", "forearm", "arms", jp(f"{side}LowerArm"), jp(f"{side}Hand"), idx[f"{side}LowerArm"]),
            (f"{side}_hand", "hand", "arms", jp(f"{side}Hand"), hand_tip(side), idx[f"{side}Hand"]),
            (f"{side}_thigh", "thigh", "legs", jp(f"{side}UpperLeg"), jp(f"{side}LowerLeg"), idx[f"{side}UpperLeg"]),
            (f"{side}_shank", "shank", "legs", jp(f"{side}LowerLeg"), jp(f"{side}Foot"), idx[f"{side}LowerLeg"]),
            # de Leva's foot runs heel -> toe tip; we start it at the ankle joint (no joint marks the heel)
            (f"{side}_foot", "foot", "legs", jp(f"{side}Foot"), toe_tip(side), idx[f"{side}Foot"]),
        ]

    seg_names, masses, regions, prox, dist, eps, fcom, lengths, inertia, attach = ([] for _ in range(10))
    com_points, frames = [], []
    for name, kind, region, a, b, att in segs:
        mfrac, cfrac, rg = _params(sex, kind)
        pa, pb = a.position(pos0, rot0), b.position(pos0, rot0)
        L = float(np.linalg.norm(pb - pa))
        if L < _MIN_SEGMENT_M:
            raise InputError(f"{src}: segment {name} has zero length on this skeleton ({a.label} -> {b.label}); "
                             f"a helper bone was probably mapped; fix the mapping with --bone-map")
        m = mass_kg * mfrac
        seg_names.append(name)
        masses.append(m)
        regions.append(region)
        prox.append(next(iter(a.w)) if len(a.w) == 1 and a.attach < 0 else -1)
        dist.append(next(iter(b.w)) if len(b.w) == 1 and b.attach < 0 else -1)
        eps.append((a.label, b.label))
        fcom.append(cfrac)
        lengths.append(L)
        # principal axes: x medio-lateral, y longitudinal (first -> second end point), z forward
        y = (pb - pa) / L
        if abs(np.dot(y, lat)) < 0.9:
            x = lat - np.dot(lat, y) * y
            x /= np.linalg.norm(x)
            z = np.cross(x, y)
        else:  # segment along the lateral axis (arms in a T-pose): build from the forward axis
            z = fwd - np.dot(fwd, y) * y
            z /= np.linalg.norm(z)
            x = np.cross(y, z)
        # inertia about x (medio-lateral: transverse Rg), y (longitudinal Rg), z (AP: sagittal Rg)
        inertia.append(m * (np.array([rg[1], rg[2], rg[0]]) * L) ** 2)
        attach.append(att)
        frames.append(rot0[att].T @ np.column_stack([x, y, z]))
        com_points.append(_lerp(a, b, cfrac, f"{name} CoM"))

    # --- loads: point masses ------------------------------------------------------------------
    load_specs = []
    hand_rows = {s: seg_names.index(f"{s}_hand") for s in ("left", "right")}
    if loads.left_hand_kg > 0:
        load_specs.append(("load_left_hand", loads.left_hand_kg, "arms", com_points[hand_rows["left"]], attach[hand_rows["left"]]))
    if loads.right_hand_kg > 0:
        load_specs.append(("load_right_hand", loads.right_hand_kg, "arms", com_points[hand_rows["right"]], attach[hand_rows["right"]]))
    if loads.back_kg > 0:
        # a backpack's centre of mass: 30 % of the way from the cervicale to the mid-hip
        # (about the level of the shoulder blades), on the trunk line
        back = _lerp(cerv, midhip, 0.3, "upper back (30 % cervicale -> mid-hip)")
        load_specs.append(("load_back", loads.back_kg, "trunk", back, pick("upperChest", "chest", "spine", "hips")))
    is_load = [False] * len(seg_names)
    for name, m, region, pt, att in load_specs:
        seg_names.append(name)
        masses.append(m)
        regions.append(region)
        prox.append(-1)
        dist.append(-1)
        eps.append((pt.label, pt.label))
        fcom.append(0.0)
        lengths.append(0.0)
        inertia.append(np.zeros(3))
        attach.append(att if pt.attach < 0 else pt.attach)
        frames.append(np.eye(3))
        com_points.append(pt)
        is_load.append(True)

    # pack the CoM formulas
    S = len(seg_names)
    K = max(len(p.w) for p in com_points)
    cidx = np.zeros((S, K), dtype=np.int64)
    cw = np.zeros((S, K))
    off = np.zeros((S, 3))
    att_arr = np.asarray(attach, dtype=np.int64)
    for s, p in enumerate(com_points):
        for k, (j, wt) in enumerate(p.w.items()):
            cidx[s, k], cw[s, k] = j, wt
        if p.attach >= 0:
            if p.attach != att_arr[s]:
                # re-express the vector in the segment's own attach frame (frame 0)
                off[s] = rot0[att_arr[s]].T @ (rot0[p.attach] @ p.v)
            else:
                off[s] = p.v
    from winded.dsp import matrix_to_quat

    frame_q = matrix_to_quat(np.asarray(frames))
    total = mass_kg + loads.total_kg
    info = {
        "de_leva_table": sex if sex != "unspecified" else "mean of female and male",
        "reference_frame": 0,
        "body_mass_fraction_modelled": float(sum(m for m, l in zip(masses, is_load) if not l) / mass_kg),
    }
    return BodyModel(
        segment_names=tuple(seg_names), mass_kg=np.asarray(masses, dtype=float), region=np.asarray(regions),
        proximal_joint=np.asarray(prox, dtype=np.int64), distal_joint=np.asarray(dist, dtype=np.int64),
        endpoints=tuple(eps), com_fraction=np.asarray(fcom, dtype=float), length_m=np.asarray(lengths, dtype=float),
        inertia_kg_m2=np.asarray(inertia, dtype=float), is_load=np.asarray(is_load, dtype=bool),
        body_mass_kg=mass_kg, total_mass_kg=float(total), sex=sex, trunk=trunk, loads=loads, n_joints=J,
        com_joint_idx=cidx, com_joint_w=cw, attach_joint=att_arr, com_offset_local=off,
        frame_local_xyzw=frame_q, info=info,
    )


def segment_state(body: BodyModel, positions_m: np.ndarray, rotations_xyzw: np.ndarray
                  ) -> tuple[np.ndarray, np.ndarray]:
    """Centres of mass and principal-frame orientations of every segment.

    positions_m : np.ndarray [shape=(F, J, 3)]     world joint positions, m
    rotations_xyzw : np.ndarray [shape=(F, J, 4)]  world joint orientations (x, y, z, w)
    returns (com_m [shape=(F, S, 3)], rot_xyzw [shape=(F, S, 4)]) where rot maps the segment
    frame (x medio-lateral, y longitudinal, z forward) to world.
    """
    from winded.motion.fk import quat_multiply

    pos = np.asarray(positions_m, dtype=float)
    rot = np.asarray(rotations_xyzw, dtype=float)
    if pos.ndim != 3 or pos.shape[1] != body.n_joints or pos.shape[2] != 3 or rot.shape != pos.shape[:2] + (4,):
        raise ParameterError(f"segment_state: expected positions (F,{body.n_joints},3) and rotations (F,{body.n_joints},4), "
                             f"got {pos.shape} and {rot.shape}")
    com = np.einsum("fskc,sk->fsc", pos[:, body.com_joint_idx], body.com_joint_w)
    ra = rot[:, body.attach_joint]  # (F, S, 4)
    com += _quat_rotate(ra, body.com_offset_local[None])
    seg_rot = quat_multiply(ra, body.frame_local_xyzw[None])
    return com, seg_rot


def _quat_rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Rotate v (..., 3) by unit quaternions q (..., 4); the cross products written out, which
    for the live path's one-frame arrays is ~5x cheaper than np.cross (same result)."""
    x, y, z, w = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    vx, vy, vz = v[..., 0], v[..., 1], v[..., 2]
    tx = 2.0 * (y * vz - z * vy)
    ty = 2.0 * (z * vx - x * vz)
    tz = 2.0 * (x * vy - y * vx)
    return np.stack([vx + w * tx + (y * tz - z * ty),
                     vy + w * ty + (z * tx - x * tz),
                     vz + w * tz + (x * ty - y * tx)], axis=-1)
