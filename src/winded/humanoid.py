"""Find the canonical humanoid bones in a skeleton, whatever its naming convention.

Canonical names are VRM's humanoid bone names (camelCase; Unity's HumanBodyBones are the same
in PascalCase).  Supported conventions (tests/test_humanoid.py builds a skeleton in each):
the three CMU conversions in the shared data (MotionBuilder-friendly, 3dsMax-friendly,
Character Creator), Mixamo (`mixamorig:`, `mixamorig1:` and mangled `mixamorig_` forms),
Unity / VRM, VRoid (`J_Bip_`), SMPL / SMPL-X, UE mannequin (UE4 and UE5), 3ds Max Biped
(`Bip001 L Thigh`), Rokoko, Rigify (`DEF-upper_arm.L`), Character Creator (`CC_Base_`), MotionBuilder
HumanIK (`Character1_`), DAZ / Poser (`lShldr`, Genesis `lShldrBend`), Xsens MVN (`Pelvis`, `L5`..`T8`,
`RightUpperArm`; its BVH export's `RightCollar`/`RightShoulder`), MakeHuman (`spine05`..`spine01`,
`upperarm01.L`).  A skeleton that carries its own humanoid map (`Skeleton.humanoid`: VRM and
VRMA files name their bones in the `VRMC_vrm` / `VRM` / `VRMC_vrm_animation` extension) is mapped
exactly by it, with no name rule applied.

How (written by hand: no library maps humanoid rigs outside a game engine):
1. Each name is normalized: namespace and rig prefixes stripped, split into words (camelCase,
   `_`, `.`, `-`, spaces), a side word (Left/L/l/Right/R/r, `.L`, `_l`) taken out, digits
   dropped.  Words such as Twist, ShareBone, Roll, Nub, End mark helper bones, never mapped.
2. Limbs are found from the hand (foot) up: the hand is the most proximal bone named
   hand/wrist on that side; the lower arm is its nearest ancestor named forearm/lowerarm/elbow;
   the upper arm the next ancestor named upperarm/arm/shoulder/shldr; the clavicle the next
   named clavicle/collar/shoulder (clavicle/collar first when both are there, as MakeHuman's
   clavicle.L -> shoulder01.L).  That is how "Shoulder" is resolved by the hierarchy: it is
   the upper arm when it is the nearest upper-arm-like ancestor of the elbow (CMU 3dsMax,
   SMPL), and the clavicle when another upper arm (LeftArm, UpperArm) sits below it (Mixamo,
   Unity, CMU MotionBuilder).  A run of bones with the same name (Rigify's `.001` segments)
   maps to its most proximal bone.  Toes are the nearest descendant of the foot named toe/ball
   (or foot, as SMPL names its toes).
3. The hips are the lowest common ancestor of the two upper legs and the head (or the nearest
   ancestor of it named hips/pelvis, as in Biped where the legs hang from the spine).  The
   bones between the hips and the head are the spine chain: those before the first bone
   named neck are spine, chest, upper chest (first, middle, last), the first neck bone is
   the neck.
"""
from __future__ import annotations

import re
from functools import lru_cache
from dataclasses import dataclass, field
from pathlib import Path
from typing import NamedTuple

import numpy as np

from winded import dsp  # np.median / np.percentile import numpy.ma (0.1-0.4 s)
from winded.errors import InputError
from winded.motion.types import Skeleton

SIDES = ("left", "right")
_LIMB = ("Shoulder", "UpperArm", "LowerArm", "Hand", "UpperLeg", "LowerLeg", "Foot", "Toes")

CANONICAL_BONES: tuple[str, ...] = (
    "hips", "spine", "chest", "upperChest", "neck", "head",
    *(f"{s}{b}" for s in SIDES for b in _LIMB),
)
"""VRM humanoid bone names; `leftShoulder` is the clavicle."""

REQUIRED_BONES: tuple[str, ...] = (
    "hips", "spine", "head",
    *(f"{s}{b}" for s in SIDES for b in ("UpperArm", "LowerArm", "Hand", "UpperLeg", "LowerLeg", "Foot")),
)
"""Bones without which the segment model cannot be built (VRM 1.0's required set).
`spine` is whichever trunk bone is lowest: a rig with a single trunk bone named Chest maps it
to `spine`."""

_CANON_LOWER = {b.lower(): b for b in CANONICAL_BONES}

# ---- name normalization ---------------------------------------------------------------

_PREFIXES = [
    re.compile(p, re.I) for p in (
        r"^mixamorig\d*[_]?",          # mangled "mixamorig:" (":" replaced or dropped)
        r"^bip\d*[ _]",                # 3ds Max Biped "Bip001 L Thigh"
        r"^(def|org|mch)[-_.]",        # Rigify deform / original / mechanism bones
        r"^cc_base_",                  # Character Creator / iClone
        r"^j_bip_",                    # VRoid "J_Bip_L_UpperArm"
        r"^character\d*_",             # MotionBuilder HumanIK "Character1_LeftArm"
        r"^(b_|bone_)",
    )
]
_HELPER_WORDS = {"twist", "share", "roll", "helper", "ik", "pole", "target", "nub", "end", "ctrl",
                 "control", "jiggle", "corrective", "adjust", "aux", "dummy", "mch", "sharebone",
                 "prop", "weapon", "root", "ref", "ik_", "offset", "tip", "top"}
_WORD_RE = re.compile(r"[A-Z]+(?![a-z])|[A-Z]?[a-z]+|\d+")
# a vertebra label (Xsens MVN: Pelvis, L5, L3, T12, T8, Neck): cervical, thoracic, lumbar, sacral
_VERTEBRA_RE = re.compile(r"^[CTLS](\d{1,2})$")

HAND_WORDS = {"hand", "wrist"}
LOWER_ARM_WORDS = {"forearm", "lowerarm", "elbow", "forearmbend", "lowarm"}
UPPER_ARM_WORDS = {"upperarm", "arm", "shoulder", "shldr", "shldrbend", "uparm", "humerus"}
CLAVICLE_WORDS = {"clavicle", "collar", "shoulder", "clav"}
# words that name only a clavicle: preferred over "shoulder" when both are ancestors of the upper
# arm (MakeHuman: clavicle.L -> shoulder01.L -> upperarm01.L)
STRICT_CLAVICLE_WORDS = {"clavicle", "collar", "clav"}
FOOT_WORDS = {"foot", "ankle"}
LOWER_LEG_WORDS = {"lowerleg", "leg", "calf", "shin", "knee", "lowleg", "shank"}
UPPER_LEG_WORDS = {"upperleg", "upleg", "thigh", "hip", "thighbend", "femur"}
TOE_WORDS = {"toe", "toes", "toebase", "ball", "foot", "forefoot"}
HEAD_WORDS = {"head"}
HIPS_WORDS = {"hips", "hip", "pelvis"}
_ALL_LIMB_WORDS = (HAND_WORDS | LOWER_ARM_WORDS | UPPER_ARM_WORDS | CLAVICLE_WORDS | FOOT_WORDS
                   | LOWER_LEG_WORDS | UPPER_LEG_WORDS | TOE_WORDS)


class BoneName(NamedTuple):
    """A normalized joint name: side ("L", "R" or "C"), core word (lower case, no digits),
    number suffix (-1 if none), whether it is a helper bone."""

    side: str
    core: str
    number: int
    helper: bool


@lru_cache(maxsize=4096)
def normalize_name(name: str) -> BoneName:
    """Split a joint name into side, core word and number (see the module docstring)."""
    s = name.strip()
    s = re.split(r"[:|]", s)[-1]  # namespaces: "mixamorig:Hips", "Armature|Hips"
    v = _VERTEBRA_RE.match(s)
    if v:  # Xsens MVN's trunk: "L5", "L3", "T12", "T8" are vertebrae, not a left-side bone "5"
        return BoneName(side="C", core="vertebra", number=int(v.group(1)), helper=False)
    changed = True
    while changed:
        changed = False
        for p in _PREFIXES:
            t = p.sub("", s, count=1)
            if t != s and t:
                s, changed = t, True
    words: list[str] = []
    for part in re.split(r"[\s_.\-]+", s):
        words.extend(_WORD_RE.findall(part))
    low = [w.lower() for w in words]
    if len(low) > 1 and low[0] in ("c", "m"):  # VRoid "J_Bip_C_Hips": C = centre
        low = low[1:]
    side = "C"
    for i, w in enumerate(low):
        if w in ("left", "l", "right", "r"):
            # "R" alone could be a word only in names like "Bip001 R Thigh", where it is the side
            side = "L" if w[0] == "l" else "R"
            del low[i]
            break
    else:
        for i, w in enumerate(low):  # glued lower-case sides: "lhand", "lefthand", "rshldr"
            for pre, sd in (("left", "L"), ("right", "R"), ("l", "L"), ("r", "R")):
                rest = w[len(pre):]
                if w.startswith(pre) and rest and (rest in _ALL_LIMB_WORDS or rest in _HELPER_WORDS
                                                    or rest in {"fingers", "thumb", "finger"}):
                    side = sd
                    low[i] = rest
                    break
            if side != "C":
                break
    digits = [w for w in low if w.isdigit()]
    letters = [w for w in low if not w.isdigit()]
    helper = any(w in _HELPER_WORDS for w in letters)
    return BoneName(side=side, core="".join(letters), number=int(digits[-1]) if digits else -1, helper=helper)


# ---- the map ----------------------------------------------------------------------------

@dataclass(frozen=True)
class HumanoidMap:
    """Canonical bone -> joint index of one skeleton.

    index : dict[str, int]        canonical name -> joint index (found bones only)
    source_names : tuple[str]     the skeleton's joint names (index into it)
    missing : tuple[str]          canonical bones not found (all optional if the map exists)
    source : str                  file the skeleton came from, for messages
    """

    index: dict[str, int]
    source_names: tuple[str, ...]
    missing: tuple[str, ...] = ()
    source: str = ""
    by_user: tuple[str, ...] = field(default=())

    def name(self, canonical: str) -> str:
        """Source joint name of a canonical bone (KeyError naming the bone if not found)."""
        if canonical not in self.index:
            raise KeyError(f"humanoid bone {canonical!r} not found in {self.source or 'the skeleton'}")
        return self.source_names[self.index[canonical]]

    def get(self, canonical: str, default=None):
        return self.index.get(canonical, default)

    def __contains__(self, canonical: str) -> bool:
        return canonical in self.index

    def as_dict(self) -> dict[str, str]:
        """{canonical: source joint name} for the bones found, in CANONICAL_BONES order."""
        return {b: self.source_names[self.index[b]] for b in CANONICAL_BONES if b in self.index}


class BoneMap(dict):
    """A user's {canonical: source name} mapping, remembering the file it came from."""

    path: str = "bone map"


def _canonical_key(key: str) -> str | None:
    return _CANON_LOWER.get(key.strip().lower().replace("_", ""))


def load_bone_map(path) -> BoneMap:
    """Read a JSON bone map {"canonical": "source name", ...}.

    Keys are canonical bones (case-insensitive, Unity PascalCase accepted: "LeftUpperArm").
    Raises InputError naming the file and the unknown keys or bad values.
    """
    from winded.textfile import read_json_file

    p = str(path)
    data = read_json_file(path, what='bone map (a JSON object {"canonical bone": "joint name", ...})')
    if not isinstance(data, dict):
        raise InputError(f"{p}:1: bone map is a JSON {type(data).__name__}; expected an object "
                         '{"canonical bone": "joint name", ...}')
    out = BoneMap()
    out.path = p
    unknown = []
    for k, v in data.items():
        ck = _canonical_key(str(k))
        if ck is None:
            unknown.append(k)
            continue
        if not isinstance(v, str) or not v:
            raise InputError(f"{p}: bone map value for {k!r} is {v!r}; expected a joint name (string)")
        out[ck] = v
    if unknown:
        raise InputError(f"{p}: unknown canonical bone(s) {', '.join(map(repr, unknown))}; expected keys among "
                         f"{', '.join(CANONICAL_BONES)}")
    return out


def _depths(parents: np.ndarray) -> np.ndarray:
    d = np.zeros(parents.size, dtype=np.int64)
    for j, p in enumerate(parents.tolist()):
        d[j] = 0 if p < 0 else d[p] + 1
    return d


class _Finder:
    def __init__(self, skeleton: Skeleton):
        self.sk = skeleton
        self.parents = np.asarray(skeleton.parents).tolist()
        self.depth = _depths(np.asarray(skeleton.parents))
        self.norm = [normalize_name(n) for n in skeleton.names]
        self.usable = [not (bool(e) or nm.helper) for e, nm in zip(skeleton.is_end_site, self.norm)]

    def matches(self, j: int, words: set[str], side: str) -> bool:
        nm = self.norm[j]
        return self.usable[j] and nm.side == side and nm.core in words

    def most_proximal(self, words: set[str], side: str) -> int | None:
        c = [j for j in range(len(self.norm)) if self.matches(j, words, side)]
        return min(c, key=lambda j: (self.depth[j], j)) if c else None

    def ancestors(self, j: int):
        p = self.parents[j]
        while p >= 0:
            yield p
            p = self.parents[p]

    def nearest_ancestor(self, j: int, words: set[str], side: str) -> int | None:
        for a in self.ancestors(j):
            if self.norm[a].side == "C" and self.usable[a] and side != "C":
                return None  # reached the trunk
            if self.matches(a, words, side):
                return self.top_of_run(a)
        return None

    def top_of_run(self, j: int) -> int:
        """Most proximal bone of a run of same-named parents (Rigify "forearm.L.001" -> "forearm.L")."""
        core, side = self.norm[j].core, self.norm[j].side
        p = self.parents[j]
        while p >= 0 and self.usable[p] and self.norm[p].core == core and self.norm[p].side == side:
            j, p = p, self.parents[p]
        return j

    def nearest_descendant(self, j: int, words: set[str], side: str) -> int | None:
        frontier = [c for c in range(len(self.parents)) if self.parents[c] == j]
        while frontier:
            hits = [c for c in frontier if self.matches(c, words, side)]
            if hits:
                return min(hits)
            frontier = [c for c in range(len(self.parents)) if self.parents[c] in frontier]
        return None

    def lca(self, joints: list[int]) -> int | None:
        paths = []
        for j in joints:
            chain = [j, *self.ancestors(j)]
            paths.append(chain[::-1])
        common = None
        for level in zip(*paths):
            if all(x == level[0] for x in level):
                common = level[0]
            else:
                break
        return common


def _limbs(f: _Finder, found: dict[str, int]) -> None:
    for side_name, side in (("left", "L"), ("right", "R")):
        prev = None
        for bone, words in (("Hand", HAND_WORDS), ("LowerArm", LOWER_ARM_WORDS),
                            ("UpperArm", UPPER_ARM_WORDS), ("Shoulder", CLAVICLE_WORDS)):
            j = f.most_proximal(words, side) if prev is None else f.nearest_ancestor(prev, words, side)
            if bone == "Shoulder" and prev is not None:
                strict = f.nearest_ancestor(prev, STRICT_CLAVICLE_WORDS, side)
                j = strict if strict is not None else j
            if j is not None:
                found[f"{side_name}{bone}"] = j
                prev = j
        prev = None
        for bone, words in (("Foot", FOOT_WORDS), ("LowerLeg", LOWER_LEG_WORDS), ("UpperLeg", UPPER_LEG_WORDS)):
            j = f.most_proximal(words, side) if prev is None else f.nearest_ancestor(prev, words, side)
            if j is not None:
                found[f"{side_name}{bone}"] = j
                prev = j
        foot = found.get(f"{side_name}Foot")
        if foot is not None:
            t = f.nearest_descendant(foot, TOE_WORDS, side)
            if t is not None:
                found[f"{side_name}Toes"] = t


_RIGIFY_SPINE = {0: "hips", 1: "spine", 2: "chest", 3: "upperChest", 4: "neck", 6: "head"}


def _trunk(f: _Finder, found: dict[str, int]) -> None:
    n = len(f.norm)
    center = [j for j in range(n) if f.usable[j] and f.norm[j].side == "C"]
    head = f.most_proximal(HEAD_WORDS, "C")
    if head is None:
        # Rigify: DEF-spine (hips), spine.001 .. spine.006 (head); the number is Rigify's segment
        spine_run = {f.norm[j].number if f.norm[j].number >= 0 else 0: j
                     for j in center if f.norm[j].core == "spine"}
        if 6 in spine_run and 0 in spine_run:
            for num, bone in _RIGIFY_SPINE.items():
                if num in spine_run:
                    found[bone] = spine_run[num]
        return
    found["head"] = head
    legs = [found[k] for k in ("leftUpperLeg", "rightUpperLeg") if k in found]
    hips = None
    if legs:
        hips = f.lca(legs + [head])
        if hips is not None and f.norm[hips].core not in HIPS_WORDS:
            for a in f.ancestors(hips):
                if f.usable[a] and f.norm[a].side == "C" and f.norm[a].core in HIPS_WORDS:
                    hips = a
                    break
    if hips is None or hips == head:
        hips = f.most_proximal(HIPS_WORDS, "C")
    if hips is None:
        return
    found["hips"] = hips
    path = []
    for a in f.ancestors(head):
        if a == hips:
            break
        path.append(a)
    else:
        return  # head is not below the hips
    path = [j for j in path[::-1] if f.usable[j] or "neck" in f.norm[j].core]
    neck_at = next((i for i, j in enumerate(path) if "neck" in f.norm[j].core), None)
    trunk = path if neck_at is None else path[:neck_at]
    if neck_at is not None:
        found["neck"] = path[neck_at]
    if trunk:
        found["spine"] = trunk[0]
    if len(trunk) == 2:
        found["chest"] = trunk[1]
    elif len(trunk) >= 3:
        found["chest"] = trunk[(len(trunk) - 1) // 2] if len(trunk) > 3 else trunk[1]
        found["upperChest"] = trunk[-1]


def map_humanoid(skeleton: Skeleton, *, bone_map=None, source: str = "") -> HumanoidMap:
    """Find the canonical humanoid bones of `skeleton`.

    bone_map : None, a dict {canonical: joint name} (e.g. from `load_bone_map`), or a path to a
               JSON bone map; its entries override the automatic mapping
    source : file name for error messages
    Raises InputError listing the missing required bones and the names seen.
    """
    if isinstance(bone_map, (str, Path)):
        bone_map = load_bone_map(bone_map)
    found: dict[str, int] = {}
    file_map = skeleton.humanoid
    if file_map:  # the file names its humanoid bones (VRM, VRMA): exactly those, no guessing
        at = {n: j for j, n in enumerate(skeleton.names)}
        for k, v in file_map.items():
            ck = _canonical_key(str(k))
            if ck is not None and v in at:
                found[ck] = at[v]
    else:
        f = _Finder(skeleton)
        _limbs(f, found)
        _trunk(f, found)
    by_user: list[str] = []
    if bone_map:
        where = getattr(bone_map, "path", "bone map")
        unknown_keys = [k for k in bone_map if _canonical_key(str(k)) is None]
        if unknown_keys:
            raise InputError(f"{where}: unknown canonical bone(s) {', '.join(map(repr, unknown_keys))}; "
                             f"expected keys among {', '.join(CANONICAL_BONES)}")
        names = list(skeleton.names)
        bad = [v for v in bone_map.values() if v not in names]
        if bad:
            raise InputError(f"{where}: joint name(s) {', '.join(map(repr, bad))} not in the skeleton of "
                             f"{source or 'the motion'}; names seen: {_names_seen(skeleton)}")
        for k, v in bone_map.items():
            ck = _canonical_key(str(k))
            found[ck] = names.index(v)
            by_user.append(ck)
    missing_required = [b for b in REQUIRED_BONES if b not in found]
    if missing_required:
        hint = " (check the bone map)" if bone_map else ""
        if file_map:
            raise InputError(f"{source or 'skeleton'}: the file's own humanoid bone map lacks the required bone(s) "
                             f"{', '.join(missing_required)}; expected a VRM humanoid with all of "
                             f"{', '.join(REQUIRED_BONES)}, or pass --bone-map FILE.json for the missing ones")
        raise InputError(
            f"{source or 'skeleton'}: humanoid bones not found{hint}: {', '.join(missing_required)}; "
            f"names seen: {_names_seen(skeleton)}; expected Mixamo, Unity/VRM, CMU, SMPL, UE, Biped, Rokoko, "
            "Rigify or Character Creator names, or pass --bone-map FILE.json mapping canonical bones to "
            'joint names, e.g. {"leftHand": "L_Wrist"}')
    ordered = {b: int(found[b]) for b in CANONICAL_BONES if b in found}
    missing = tuple(b for b in CANONICAL_BONES if b not in found)
    return HumanoidMap(index=ordered, source_names=tuple(skeleton.names), missing=missing,
                       source=source, by_user=tuple(by_user))


def _names_seen(skeleton: Skeleton, limit: int = 60) -> str:
    names = [n for n, e in zip(skeleton.names, skeleton.is_end_site) if not e]
    more = f" ... (+{len(names) - limit} more)" if len(names) > limit else ""
    return ", ".join(names[:limit]) + more


# Head joint -> vertex as a fraction of stature, used when the skeleton has no head-top joint
# (Character Creator, SMPL, UE).  Measured on the three shared CMU clips, whose head End Site
# is the vertex: 0.092/1.447, 0.092/1.434 and 0.101/1.572 m, all 0.064 (docs/motion.md).
HEAD_TO_VERTEX_FRACTION = 0.064


def _subtree(skeleton: Skeleton, j: int) -> list[int]:
    parents = np.asarray(skeleton.parents)
    inside = np.zeros(parents.size, dtype=bool)
    inside[j] = True
    for c in range(j + 1, parents.size):  # parents[c] < c
        if parents[c] >= 0 and inside[parents[c]]:
            inside[c] = True
    return np.flatnonzero(inside).tolist()


def estimate_standing_height(positions_m: np.ndarray, skeleton: Skeleton,
                             humanoid_map: HumanoidMap | None = None, *,
                             map_if_none: bool = True) -> tuple[float, str]:
    """Stature (sole to vertex, standing upright) of a moving skeleton, metres.

    positions_m : np.ndarray [shape=(F, J, 3)] world joint positions (any length unit works)
    humanoid_map : the skeleton's map; found here if None (unless map_if_none is False, which
                   means "not a humanoid": use the extent)
    returns (height, method) with method "bones" or "extent".

    "bones": ankle height + shank + thigh + hip-joint-centre-to-head + head-to-vertex, where
    shank and thigh are median bone lengths (pose-independent), hip-to-head is the 95th
    percentile over frames of the straight distance from the midpoint of the upper-leg joints
    to the head joint (the most upright frames), ankle height is the median height of the
    foot joint over the lowest point of the lower foot's subtree, and head-to-vertex is the
    head's End Site or HEAD_TO_VERTEX_FRACTION of the result.  On the 11 Character Creator
    clips of one actor it varies by 1.5 % from clip to clip where the vertical extent varies
    by 36 % (arms overhead, crouches).
    "extent" (no humanoid map): 95th percentile over frames of the vertical extent of all joints.
    """
    P = np.asarray(positions_m)
    if humanoid_map is None and map_if_none:
        try:
            humanoid_map = map_humanoid(skeleton)
        except InputError:
            humanoid_map = None
    if humanoid_map is None:
        y = P[..., 1]
        return float(dsp.percentile(y.max(axis=1) - y.min(axis=1), 95)), "extent"
    ix = humanoid_map.index

    def length(a: str, b: str) -> float:
        return float(dsp.median(np.linalg.norm(P[:, ix[a]] - P[:, ix[b]], axis=1)))

    legs = 0.5 * (length("leftUpperLeg", "leftLowerLeg") + length("leftLowerLeg", "leftFoot")
                  + length("rightUpperLeg", "rightLowerLeg") + length("rightLowerLeg", "rightFoot"))
    mid_hip = 0.5 * (P[:, ix["leftUpperLeg"]] + P[:, ix["rightUpperLeg"]])
    hip_to_head = float(dsp.percentile(np.linalg.norm(P[:, ix["head"]] - mid_hip, axis=1), 95))
    lows, feet = [], []
    for side in SIDES:
        f = ix[f"{side}Foot"]
        lows.append(P[:, _subtree(skeleton, f), 1].min(axis=1))
        feet.append(P[:, f, 1])
    lower = lows[0] <= lows[1]
    ankle = float(dsp.median(np.where(lower, feet[0] - lows[0], feet[1] - lows[1])))
    base = ankle + legs + hip_to_head
    head = ix["head"]
    ends = [c for c in skeleton.children(head) if skeleton.is_end_site[c]
            or normalize_name(skeleton.names[c]).core in ("headtop", "headend", "headnub", "top", "end", "nub")]
    if len(ends) == 1:
        return base + float(dsp.median(np.linalg.norm(P[:, ends[0]] - P[:, head], axis=1))), "bones"
    return base / (1.0 - HEAD_TO_VERTEX_FRACTION), "bones"
