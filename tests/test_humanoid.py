"""Humanoid mapping: every supported naming convention, "Shoulder" by hierarchy, bone maps."""
from __future__ import annotations

import json

import numpy as np
import pytest

from conftest import ALL_CLIPS, CLIP_PER_CONVENTION
from winded.errors import InputError
from winded.humanoid import (CANONICAL_BONES, REQUIRED_BONES, load_bone_map, map_humanoid,
                             normalize_name)
from winded.motion import load_bvh
from winded.motion.types import Skeleton


def build(bones: list[tuple[str, str | None]], end_sites: tuple[str, ...] = ()) -> Skeleton:
    """Skeleton from (name, parent name) pairs in parent-first order; `end_sites` get End Sites."""
    names, parents = [], []
    for name, parent in bones:
        names.append(name)
        parents.append(-1 if parent is None else names.index(parent))
    for parent in end_sites:
        names.append(f"{parent}_End")
        parents.append(names.index(parent))
    n = len(names)
    return Skeleton(names=tuple(names), parents=np.array(parents), offsets_m=np.full((n, 3), 0.1),
                    is_end_site=np.array([nm.endswith("_End") and i >= len(bones) for i, nm in enumerate(names)]))


def sided(side_tokens: dict[str, str], rows):
    """Expand rows of (name, parent, canonical) with {S} (side token) and {side} (left/right)."""
    out = []
    for side, tok in side_tokens.items():
        for name, parent, canon in rows:
            out.append((name.format(S=tok), None if parent is None else parent.format(S=tok),
                        None if canon is None else canon.format(side=side)))
    return out


def convention(center, side_tokens, limb_rows, end_sites=()):
    rows = list(center) + sided(side_tokens, limb_rows)
    sk = build([(n, p) for n, p, _ in rows], tuple(e for e in end_sites))
    expected = {c: n for n, _, c in rows if c is not None}
    return sk, expected


LR = {"left": "Left", "right": "Right"}

MIXAMO_LIMBS = [
    ("{S}Shoulder", "Spine2", "{side}Shoulder"), ("{S}Arm", "{S}Shoulder", "{side}UpperArm"),
    ("{S}ForeArm", "{S}Arm", "{side}LowerArm"), ("{S}Hand", "{S}ForeArm", "{side}Hand"),
    ("{S}HandIndex1", "{S}Hand", None), ("{S}HandThumb1", "{S}Hand", None),
    ("{S}UpLeg", "Hips", "{side}UpperLeg"), ("{S}Leg", "{S}UpLeg", "{side}LowerLeg"),
    ("{S}Foot", "{S}Leg", "{side}Foot"), ("{S}ToeBase", "{S}Foot", "{side}Toes"), ("{S}Toe_End", "{S}ToeBase", None),
]
MIXAMO_CENTER = [("Hips", None, "hips"), ("Spine", "Hips", "spine"), ("Spine1", "Spine", "chest"),
                 ("Spine2", "Spine1", "upperChest"), ("Neck", "Spine2", "neck"), ("Head", "Neck", "head"),
                 ("HeadTop_End", "Head", None)]


def prefixed(prefix, center, limbs):
    def pf(x):
        return None if x is None else prefix + x
    return ([(pf(n), pf(p), c) for n, p, c in center], [(pf(n), pf(p), c) for n, p, c in limbs])


CONVENTIONS = {}
for _name, _prefix in (("mixamo", "mixamorig:"), ("mixamo1", "mixamorig1:"), ("mixamo_mangled", "mixamorig_"),
                       ("mixamo1_mangled", "mixamorig1_"), ("humanik", "Character1_"), ("plain", "")):
    _c, _l = prefixed(_prefix, MIXAMO_CENTER, MIXAMO_LIMBS)
    CONVENTIONS[_name] = convention(_c, LR, _l)

CONVENTIONS["unity"] = convention(
    [("Hips", None, "hips"), ("Spine", "Hips", "spine"), ("Chest", "Spine", "chest"),
     ("UpperChest", "Chest", "upperChest"), ("Neck", "UpperChest", "neck"), ("Head", "Neck", "head")],
    LR,
    [("{S}Shoulder", "UpperChest", "{side}Shoulder"), ("{S}UpperArm", "{S}Shoulder", "{side}UpperArm"),
     ("{S}LowerArm", "{S}UpperArm", "{side}LowerArm"), ("{S}Hand", "{S}LowerArm", "{side}Hand"),
     ("{S}UpperLeg", "Hips", "{side}UpperLeg"), ("{S}LowerLeg", "{S}UpperLeg", "{side}LowerLeg"),
     ("{S}Foot", "{S}LowerLeg", "{side}Foot"), ("{S}Toes", "{S}Foot", "{side}Toes")])

CONVENTIONS["vroid"] = convention(
    [("J_Bip_C_Hips", None, "hips"), ("J_Bip_C_Spine", "J_Bip_C_Hips", "spine"),
     ("J_Bip_C_Chest", "J_Bip_C_Spine", "chest"), ("J_Bip_C_UpperChest", "J_Bip_C_Chest", "upperChest"),
     ("J_Bip_C_Neck", "J_Bip_C_UpperChest", "neck"), ("J_Bip_C_Head", "J_Bip_C_Neck", "head")],
    {"left": "L", "right": "R"},
    [("J_Bip_{S}_Shoulder", "J_Bip_C_UpperChest", "{side}Shoulder"),
     ("J_Bip_{S}_UpperArm", "J_Bip_{S}_Shoulder", "{side}UpperArm"),
     ("J_Bip_{S}_LowerArm", "J_Bip_{S}_UpperArm", "{side}LowerArm"),
     ("J_Bip_{S}_Hand", "J_Bip_{S}_LowerArm", "{side}Hand"),
     ("J_Bip_{S}_UpperLeg", "J_Bip_C_Hips", "{side}UpperLeg"),
     ("J_Bip_{S}_LowerLeg", "J_Bip_{S}_UpperLeg", "{side}LowerLeg"),
     ("J_Bip_{S}_Foot", "J_Bip_{S}_LowerLeg", "{side}Foot"), ("J_Bip_{S}_ToeBase", "J_Bip_{S}_Foot", "{side}Toes")])

# SMPL: "shoulder" is the upper arm (collar is the clavicle), wrist the hand, hand the fingers,
# ankle the foot and foot the toes.
CONVENTIONS["smpl"] = convention(
    [("pelvis", None, "hips"), ("spine1", "pelvis", "spine"), ("spine2", "spine1", "chest"),
     ("spine3", "spine2", "upperChest"), ("neck", "spine3", "neck"), ("head", "neck", "head"), ("jaw", "head", None)],
    {"left": "left", "right": "right"},
    [("{S}_hip", "pelvis", "{side}UpperLeg"), ("{S}_knee", "{S}_hip", "{side}LowerLeg"),
     ("{S}_ankle", "{S}_knee", "{side}Foot"), ("{S}_foot", "{S}_ankle", "{side}Toes"),
     ("{S}_collar", "spine3", "{side}Shoulder"), ("{S}_shoulder", "{S}_collar", "{side}UpperArm"),
     ("{S}_elbow", "{S}_shoulder", "{side}LowerArm"), ("{S}_wrist", "{S}_elbow", "{side}Hand"),
     ("{S}_hand", "{S}_wrist", None), ("{S}_index1", "{S}_wrist", None)])
CONVENTIONS["smpl_caps"] = convention(
    [("Pelvis", None, "hips"), ("Spine1", "Pelvis", "spine"), ("Spine2", "Spine1", "chest"),
     ("Spine3", "Spine2", "upperChest"), ("Neck", "Spine3", "neck"), ("Head", "Neck", "head")],
    {"left": "L", "right": "R"},
    [("{S}_Hip", "Pelvis", "{side}UpperLeg"), ("{S}_Knee", "{S}_Hip", "{side}LowerLeg"),
     ("{S}_Ankle", "{S}_Knee", "{side}Foot"), ("{S}_Foot", "{S}_Ankle", "{side}Toes"),
     ("{S}_Collar", "Spine3", "{side}Shoulder"), ("{S}_Shoulder", "{S}_Collar", "{side}UpperArm"),
     ("{S}_Elbow", "{S}_Shoulder", "{side}LowerArm"), ("{S}_Wrist", "{S}_Elbow", "{side}Hand"),
     ("{S}_Hand", "{S}_Wrist", None)])

_UE_LIMBS = [
    ("clavicle_{S}", "spine_03", "{side}Shoulder"), ("upperarm_{S}", "clavicle_{S}", "{side}UpperArm"),
    ("upperarm_twist_01_{S}", "upperarm_{S}", None), ("lowerarm_{S}", "upperarm_{S}", "{side}LowerArm"),
    ("lowerarm_twist_01_{S}", "lowerarm_{S}", None), ("hand_{S}", "lowerarm_{S}", "{side}Hand"),
    ("index_01_{S}", "hand_{S}", None), ("ik_hand_{S}", "ik_hand_root", None),
    ("thigh_{S}", "pelvis", "{side}UpperLeg"), ("thigh_twist_01_{S}", "thigh_{S}", None),
    ("calf_{S}", "thigh_{S}", "{side}LowerLeg"), ("calf_twist_01_{S}", "calf_{S}", None),
    ("foot_{S}", "calf_{S}", "{side}Foot"), ("ball_{S}", "foot_{S}", "{side}Toes"),
    ("ik_foot_{S}", "ik_foot_root", None),
]
CONVENTIONS["ue4_mannequin"] = convention(
    [("root", None, None), ("pelvis", "root", "hips"), ("spine_01", "pelvis", "spine"),
     ("spine_02", "spine_01", "chest"), ("spine_03", "spine_02", "upperChest"), ("neck_01", "spine_03", "neck"),
     ("head", "neck_01", "head"), ("ik_foot_root", "root", None), ("ik_hand_root", "root", None)],
    {"left": "l", "right": "r"}, _UE_LIMBS)
# UE5 Manny: five spine bones, two neck bones -> spine, chest (middle), upper chest (last)
CONVENTIONS["ue5_manny"] = convention(
    [("root", None, None), ("pelvis", "root", "hips"), ("spine_01", "pelvis", "spine"),
     ("spine_02", "spine_01", None), ("spine_03", "spine_02", "chest"), ("spine_04", "spine_03", None),
     ("spine_05", "spine_04", "upperChest"), ("neck_01", "spine_05", "neck"), ("neck_02", "neck_01", None),
     ("head", "neck_02", "head"), ("ik_foot_root", "root", None), ("ik_hand_root", "root", None)],
    {"left": "l", "right": "r"},
    [(n, "spine_05" if p == "spine_03" else p, c) for n, p, c in _UE_LIMBS])

# 3ds Max Biped, with the legs hanging from the spine as in many Biped exports
CONVENTIONS["biped"] = convention(
    [("Bip001", None, None), ("Bip001 Pelvis", "Bip001", "hips"), ("Bip001 Spine", "Bip001 Pelvis", "spine"),
     ("Bip001 Spine1", "Bip001 Spine", "chest"), ("Bip001 Spine2", "Bip001 Spine1", "upperChest"),
     ("Bip001 Neck", "Bip001 Spine2", "neck"), ("Bip001 Head", "Bip001 Neck", "head"),
     ("Bip001 HeadNub", "Bip001 Head", None)],
    {"left": "L", "right": "R"},
    [("Bip001 {S} Thigh", "Bip001 Spine", "{side}UpperLeg"), ("Bip001 {S} Calf", "Bip001 {S} Thigh", "{side}LowerLeg"),
     ("Bip001 {S} Foot", "Bip001 {S} Calf", "{side}Foot"), ("Bip001 {S} Toe0", "Bip001 {S} Foot", "{side}Toes"),
     ("Bip001 {S} Toe0Nub", "Bip001 {S} Toe0", None),
     ("Bip001 {S} Clavicle", "Bip001 Neck", "{side}Shoulder"),
     ("Bip001 {S} UpperArm", "Bip001 {S} Clavicle", "{side}UpperArm"),
     ("Bip001 {S} Forearm", "Bip001 {S} UpperArm", "{side}LowerArm"),
     ("Bip001 {S} Hand", "Bip001 {S} Forearm", "{side}Hand"), ("Bip001 {S} Finger0", "Bip001 {S} Hand", None)])

CONVENTIONS["rokoko"] = convention(
    [("Hips", None, "hips"), ("Spine1", "Hips", "spine"), ("Spine2", "Spine1", "chest"),
     ("Spine3", "Spine2", None), ("Spine4", "Spine3", "upperChest"), ("Neck", "Spine4", "neck"),
     ("Head", "Neck", "head")],
    LR,
    [("{S}Thigh", "Hips", "{side}UpperLeg"), ("{S}Shin", "{S}Thigh", "{side}LowerLeg"),
     ("{S}Foot", "{S}Shin", "{side}Foot"), ("{S}Toe", "{S}Foot", "{side}Toes"), ("{S}ToeEnd", "{S}Toe", None),
     ("{S}Shoulder", "Spine4", "{side}Shoulder"), ("{S}Arm", "{S}Shoulder", "{side}UpperArm"),
     ("{S}ForeArm", "{S}Arm", "{side}LowerArm"), ("{S}Hand", "{S}ForeArm", "{side}Hand"),
     ("{S}FingerIndex1", "{S}Hand", None)])

# Rigify deform bones: spine.NNN numbering, bendy-bone segments ".001"
CONVENTIONS["rigify"] = convention(
    [("DEF-spine", None, "hips"), ("DEF-spine.001", "DEF-spine", "spine"), ("DEF-spine.002", "DEF-spine.001", "chest"),
     ("DEF-spine.003", "DEF-spine.002", "upperChest"), ("DEF-spine.004", "DEF-spine.003", "neck"),
     ("DEF-spine.005", "DEF-spine.004", None), ("DEF-spine.006", "DEF-spine.005", "head")],
    {"left": "L", "right": "R"},
    [("DEF-pelvis.{S}", "DEF-spine", None), ("DEF-thigh.{S}", "DEF-spine", "{side}UpperLeg"),
     ("DEF-thigh.{S}.001", "DEF-thigh.{S}", None), ("DEF-shin.{S}", "DEF-thigh.{S}.001", "{side}LowerLeg"),
     ("DEF-shin.{S}.001", "DEF-shin.{S}", None), ("DEF-foot.{S}", "DEF-shin.{S}.001", "{side}Foot"),
     ("DEF-toe.{S}", "DEF-foot.{S}", "{side}Toes"), ("DEF-breast.{S}", "DEF-spine.003", None),
     ("DEF-shoulder.{S}", "DEF-spine.003", "{side}Shoulder"),
     ("DEF-upper_arm.{S}", "DEF-shoulder.{S}", "{side}UpperArm"),
     ("DEF-upper_arm.{S}.001", "DEF-upper_arm.{S}", None),
     ("DEF-forearm.{S}", "DEF-upper_arm.{S}.001", "{side}LowerArm"),
     ("DEF-forearm.{S}.001", "DEF-forearm.{S}", None), ("DEF-hand.{S}", "DEF-forearm.{S}.001", "{side}Hand"),
     ("DEF-f_index.01.{S}", "DEF-hand.{S}", None)])

CONVENTIONS["character_creator"] = convention(
    [("RL_BoneRoot", None, None), ("CC_Base_Hip", "RL_BoneRoot", "hips"), ("CC_Base_Pelvis", "CC_Base_Hip", None),
     ("CC_Base_Waist", "CC_Base_Hip", "spine"), ("CC_Base_Spine01", "CC_Base_Waist", "chest"),
     ("CC_Base_Spine02", "CC_Base_Spine01", "upperChest"), ("CC_Base_NeckTwist01", "CC_Base_Spine02", "neck"),
     ("CC_Base_NeckTwist02", "CC_Base_NeckTwist01", None), ("CC_Base_Head", "CC_Base_NeckTwist02", "head"),
     ("CC_Base_FacialBone", "CC_Base_Head", None)],
    {"left": "L", "right": "R"},
    [("CC_Base_{S}_Thigh", "CC_Base_Pelvis", "{side}UpperLeg"), ("CC_Base_{S}_ThighTwist01", "CC_Base_{S}_Thigh", None),
     ("CC_Base_{S}_Calf", "CC_Base_{S}_Thigh", "{side}LowerLeg"),
     ("CC_Base_{S}_KneeShareBone", "CC_Base_{S}_Calf", None), ("CC_Base_{S}_Foot", "CC_Base_{S}_Calf", "{side}Foot"),
     ("CC_Base_{S}_ToeBaseShareBone", "CC_Base_{S}_Foot", None),
     ("CC_Base_{S}_ToeBase", "CC_Base_{S}_Foot", "{side}Toes"), ("CC_Base_{S}_Eye", "CC_Base_FacialBone", None),
     ("CC_Base_{S}_Clavicle", "CC_Base_Spine02", "{side}Shoulder"),
     ("CC_Base_{S}_Upperarm", "CC_Base_{S}_Clavicle", "{side}UpperArm"),
     ("CC_Base_{S}_UpperarmTwist01", "CC_Base_{S}_Upperarm", None),
     ("CC_Base_{S}_Forearm", "CC_Base_{S}_Upperarm", "{side}LowerArm"),
     ("CC_Base_{S}_ElbowShareBone", "CC_Base_{S}_Forearm", None),
     ("CC_Base_{S}_Hand", "CC_Base_{S}_Forearm", "{side}Hand")])

CONVENTIONS["cmu_mb"] = convention(
    [("Hips", None, "hips"), ("LowerBack", "Hips", "spine"), ("Spine", "LowerBack", "chest"),
     ("Spine1", "Spine", "upperChest"), ("Neck", "Spine1", "neck"), ("Neck1", "Neck", None), ("Head", "Neck1", "head")],
    LR,
    [("{S}HipJoint", "Hips", None), ("{S}UpLeg", "{S}HipJoint", "{side}UpperLeg"),
     ("{S}Leg", "{S}UpLeg", "{side}LowerLeg"), ("{S}Foot", "{S}Leg", "{side}Foot"),
     ("{S}ToeBase", "{S}Foot", "{side}Toes"), ("{S}Shoulder", "Spine1", "{side}Shoulder"),
     ("{S}Arm", "{S}Shoulder", "{side}UpperArm"), ("{S}ForeArm", "{S}Arm", "{side}LowerArm"),
     ("{S}Hand", "{S}ForeArm", "{side}Hand"), ("{S}FingerBase", "{S}Hand", None)])
# CMU 3dsMax: Shoulder is the upper arm, Collar the clavicle, Wrist the hand (lhand below it)
CONVENTIONS["cmu_max"] = convention(
    [("Hips", None, "hips"), ("lowerback", "Hips", "spine"), ("Chest", "lowerback", "chest"),
     ("Chest2", "Chest", "upperChest"), ("lowerneck", "Chest2", "neck"), ("Neck", "lowerneck", None),
     ("Head", "Neck", "head")],
    LR,
    [("{S}HipJoint", "Hips", None), ("{S}Hip", "{S}HipJoint", "{side}UpperLeg"),
     ("{S}Knee", "{S}Hip", "{side}LowerLeg"), ("{S}Ankle", "{S}Knee", "{side}Foot"), ("{S}Toe", "{S}Ankle", "{side}Toes"),
     ("{S}Collar", "Chest2", "{side}Shoulder"), ("{S}Shoulder", "{S}Collar", "{side}UpperArm"),
     ("{S}Elbow", "{S}Shoulder", "{side}LowerArm"), ("{S}Wrist", "{S}Elbow", "{side}Hand")])
# DAZ / Poser: Bend bones are the limbs, Twist bones helpers
CONVENTIONS["daz"] = convention(
    [("hip", None, "hips"), ("pelvis", "hip", None), ("abdomenLower", "hip", "spine"),
     ("abdomenUpper", "abdomenLower", "chest"), ("chestLower", "abdomenUpper", None),
     ("chestUpper", "chestLower", "upperChest"), ("neckLower", "chestUpper", "neck"),
     ("neckUpper", "neckLower", None), ("head", "neckUpper", "head")],
    {"left": "l", "right": "r"},
    [("{S}Collar", "chestUpper", "{side}Shoulder"), ("{S}ShldrBend", "{S}Collar", "{side}UpperArm"),
     ("{S}ShldrTwist", "{S}ShldrBend", None), ("{S}ForearmBend", "{S}ShldrTwist", "{side}LowerArm"),
     ("{S}ForearmTwist", "{S}ForearmBend", None), ("{S}Hand", "{S}ForearmTwist", "{side}Hand"),
     ("{S}ThighBend", "pelvis", "{side}UpperLeg"), ("{S}ThighTwist", "{S}ThighBend", None),
     ("{S}Shin", "{S}ThighTwist", "{side}LowerLeg"), ("{S}Foot", "{S}Shin", "{side}Foot"),
     ("{S}Toe", "{S}Foot", "{side}Toes")])

# DAZ Genesis 1 / Poser: one abdomen and one chest bone, Shldr/ForeArm without Bend/Twist
CONVENTIONS["daz_genesis1"] = convention(
    [("hip", None, "hips"), ("pelvis", "hip", None), ("abdomen", "hip", "spine"), ("chest", "abdomen", "chest"),
     ("neck", "chest", "neck"), ("head", "neck", "head")],
    {"left": "l", "right": "r"},
    [("{S}Collar", "chest", "{side}Shoulder"), ("{S}Shldr", "{S}Collar", "{side}UpperArm"),
     ("{S}ForeArm", "{S}Shldr", "{side}LowerArm"), ("{S}Hand", "{S}ForeArm", "{side}Hand"),
     ("{S}Thigh", "pelvis", "{side}UpperLeg"), ("{S}Shin", "{S}Thigh", "{side}LowerLeg"),
     ("{S}Foot", "{S}Shin", "{side}Foot"), ("{S}Toe", "{S}Foot", "{side}Toes")])
# Xsens MVN (its FBX / MVNX segment names): the trunk is named by vertebrae
CONVENTIONS["xsens_mvn"] = convention(
    [("Pelvis", None, "hips"), ("L5", "Pelvis", "spine"), ("L3", "L5", "chest"), ("T12", "L3", None),
     ("T8", "T12", "upperChest"), ("Neck", "T8", "neck"), ("Head", "Neck", "head")],
    LR,
    [("{S}Shoulder", "T8", "{side}Shoulder"), ("{S}UpperArm", "{S}Shoulder", "{side}UpperArm"),
     ("{S}ForeArm", "{S}UpperArm", "{side}LowerArm"), ("{S}Hand", "{S}ForeArm", "{side}Hand"),
     ("{S}UpperLeg", "Pelvis", "{side}UpperLeg"), ("{S}LowerLeg", "{S}UpperLeg", "{side}LowerLeg"),
     ("{S}Foot", "{S}LowerLeg", "{side}Foot"), ("{S}Toe", "{S}Foot", "{side}Toes")])
# Xsens MVN Analyze's BVH export: Collar is the clavicle, Shoulder the upper arm
CONVENTIONS["xsens_bvh"] = convention(
    [("Hips", None, "hips"), ("Chest", "Hips", "spine"), ("Chest2", "Chest", "chest"), ("Chest3", "Chest2", None),
     ("Chest4", "Chest3", "upperChest"), ("Neck", "Chest4", "neck"), ("Head", "Neck", "head")],
    LR,
    [("{S}Collar", "Chest4", "{side}Shoulder"), ("{S}Shoulder", "{S}Collar", "{side}UpperArm"),
     ("{S}Elbow", "{S}Shoulder", "{side}LowerArm"), ("{S}Wrist", "{S}Elbow", "{side}Hand"),
     ("{S}Hip", "Hips", "{side}UpperLeg"), ("{S}Knee", "{S}Hip", "{side}LowerLeg"),
     ("{S}Ankle", "{S}Knee", "{side}Foot"), ("{S}Toe", "{S}Ankle", "{side}Toes")])
# MakeHuman's default skeleton: root is the pelvis, spine05 (lowest) .. spine01, two-part limbs,
# clavicle.L -> shoulder01.L -> upperarm01.L (the clavicle is the shoulder, not shoulder01)
CONVENTIONS["makehuman"] = convention(
    [("root", None, "hips"), ("spine05", "root", "spine"), ("spine04", "spine05", None),
     ("spine03", "spine04", "chest"), ("spine02", "spine03", None), ("spine01", "spine02", "upperChest"),
     ("neck01", "spine01", "neck"), ("neck02", "neck01", None), ("neck03", "neck02", None), ("head", "neck03", "head")],
    {"left": "L", "right": "R"},
    [("clavicle.{S}", "spine01", "{side}Shoulder"), ("shoulder01.{S}", "clavicle.{S}", None),
     ("upperarm01.{S}", "shoulder01.{S}", "{side}UpperArm"), ("upperarm02.{S}", "upperarm01.{S}", None),
     ("lowerarm01.{S}", "upperarm02.{S}", "{side}LowerArm"), ("lowerarm02.{S}", "lowerarm01.{S}", None),
     ("wrist.{S}", "lowerarm02.{S}", "{side}Hand"), ("metacarpal1.{S}", "wrist.{S}", None),
     ("pelvis.{S}", "root", None), ("upperleg01.{S}", "pelvis.{S}", "{side}UpperLeg"),
     ("upperleg02.{S}", "upperleg01.{S}", None), ("lowerleg01.{S}", "upperleg02.{S}", "{side}LowerLeg"),
     ("lowerleg02.{S}", "lowerleg01.{S}", None), ("foot.{S}", "lowerleg02.{S}", "{side}Foot"),
     ("toe1-1.{S}", "foot.{S}", "{side}Toes")])


@pytest.mark.parametrize("name", sorted(CONVENTIONS))
def test_convention_maps_every_bone(name):
    sk, expected = CONVENTIONS[name]
    hm = map_humanoid(sk, source=name)
    assert hm.as_dict() == expected
    assert set(hm.missing) == set(CANONICAL_BONES) - set(expected)
    for canon, src in expected.items():
        assert hm.name(canon) == src and sk.names[hm.index[canon]] == src


def test_cmu_max_lhand_is_not_the_hand():
    # the 3dsMax-friendly CMU skeleton has a "lhand" below "LeftWrist": the wrist is the hand
    sk, expected = CONVENTIONS["cmu_max"]
    bones = [(n, None if p < 0 else sk.names[p]) for n, p in zip(sk.names, sk.parents)]
    bones += [("lhand", "LeftWrist"), ("rhand", "RightWrist"), ("LFingers", "lhand")]
    hm = map_humanoid(build(bones))
    assert hm.name("leftHand") == "LeftWrist" and hm.name("rightHand") == "RightWrist"


def test_shoulder_is_upper_arm_without_a_clavicle():
    # Shoulder -> Elbow -> Wrist with no other upper arm and no collar: Shoulder is the upper arm
    center = [("Hips", None, "hips"), ("Spine", "Hips", "spine"), ("Head", "Spine", "head")]
    limbs = [("{S}Shoulder", "Spine", "{side}UpperArm"), ("{S}Elbow", "{S}Shoulder", "{side}LowerArm"),
             ("{S}Wrist", "{S}Elbow", "{side}Hand"), ("{S}Hip", "Hips", "{side}UpperLeg"),
             ("{S}Knee", "{S}Hip", "{side}LowerLeg"), ("{S}Ankle", "{S}Knee", "{side}Foot")]
    sk, expected = convention(center, LR, limbs)
    hm = map_humanoid(sk)
    assert hm.as_dict() == expected
    assert "leftShoulder" in hm.missing and "neck" in hm.missing


def test_end_sites_and_helpers_are_never_mapped():
    for sk, _ in CONVENTIONS.values():
        hm = map_humanoid(sk)
        for j in hm.index.values():
            assert not sk.is_end_site[j]
            n = sk.names[j].lower().replace("necktwist01", "neck")  # CC's real neck bone
            assert not any(w in n for w in ("twist", "share", "nub", "_end", "ik_")), sk.names[j]


def test_normalize_name():
    assert normalize_name("mixamorig:LeftUpLeg")[:2] == ("L", "upleg")
    assert normalize_name("Bip001 R Thigh")[:2] == ("R", "thigh")
    assert normalize_name("DEF-upper_arm.L.001")[:3] == ("L", "upperarm", 1)
    assert normalize_name("upperarm_twist_01_l").helper
    assert normalize_name("lhand")[:2] == ("L", "hand")
    assert normalize_name("J_Bip_C_Hips")[:2] == ("C", "hips")
    assert normalize_name("CC_Base_L_ToeBaseShareBone").helper


# ---------------------------------------------------------------------------------------
# the shared clips

# DESIGN.md section 5 table, left side
DESIGN_TABLE = {
    "cmu_mb": {"hips": "Hips", "spine": "LowerBack", "chest": "Spine", "upperChest": "Spine1", "neck": "Neck",
               "head": "Head", "leftShoulder": "LeftShoulder", "leftUpperArm": "LeftArm",
               "leftLowerArm": "LeftForeArm", "leftHand": "LeftHand", "leftUpperLeg": "LeftUpLeg",
               "leftLowerLeg": "LeftLeg", "leftFoot": "LeftFoot", "leftToes": "LeftToeBase"},
    "cmu_max": {"hips": "Hips", "spine": "lowerback", "chest": "Chest", "upperChest": "Chest2", "neck": "lowerneck",
                "head": "Head", "leftShoulder": "LeftCollar", "leftUpperArm": "LeftShoulder",
                "leftLowerArm": "LeftElbow", "leftHand": "LeftWrist", "leftUpperLeg": "LeftHip",
                "leftLowerLeg": "LeftKnee", "leftFoot": "LeftAnkle", "leftToes": "LeftToe"},
    "cmu_iclone": {"hips": "CC_Base_Hip", "spine": "CC_Base_Waist", "chest": "CC_Base_Spine01",
                   "upperChest": "CC_Base_Spine02", "neck": "CC_Base_NeckTwist01", "head": "CC_Base_Head",
                   "leftShoulder": "CC_Base_L_Clavicle", "leftUpperArm": "CC_Base_L_Upperarm",
                   "leftLowerArm": "CC_Base_L_Forearm", "leftHand": "CC_Base_L_Hand",
                   "leftUpperLeg": "CC_Base_L_Thigh", "leftLowerLeg": "CC_Base_L_Calf",
                   "leftFoot": "CC_Base_L_Foot", "leftToes": "CC_Base_L_ToeBase"},
}


@pytest.mark.parametrize("clip", ALL_CLIPS, ids=lambda p: p.name)
def test_shared_clip_maps_as_in_design_table(clip):
    m = load_bvh(clip)
    hm = map_humanoid(m.skeleton, source=str(clip))
    assert hm.missing == ()
    d = hm.as_dict()
    for canon, name in DESIGN_TABLE[clip.parent.name].items():
        assert d[canon] == name
        right = canon.replace("left", "right")
        if right != canon:
            assert d[right] == name.replace("Left", "Right").replace("_L_", "_R_")
    # anatomy: hands are further from the hips than elbows, feet lower than knees (median frame)
    P = np.median(m.positions_m, axis=0)
    for side in ("left", "right"):
        hips = P[hm.index["hips"]]
        assert np.linalg.norm(P[hm.index[f"{side}Hand"]] - P[hm.index[f"{side}UpperArm"]]) > \
            np.linalg.norm(P[hm.index[f"{side}LowerArm"]] - P[hm.index[f"{side}UpperArm"]])
        assert P[hm.index[f"{side}Foot"], 1] < P[hm.index[f"{side}LowerLeg"], 1] < hips[1]
    # left is left: the left upper leg is on the character's left (x of facing-direction cross up)
    fwd_hint = P[hm.index["leftToes"]] - P[hm.index["leftFoot"]]
    lateral = P[hm.index["leftUpperLeg"]] - P[hm.index["rightUpperLeg"]]
    assert np.cross([0, 1, 0], fwd_hint) @ lateral > 0


# ---------------------------------------------------------------------------------------
# missing bones and bone maps

ODD = build([("root", None), ("pelvis_jnt", "root"), ("torso", "pelvis_jnt"), ("skull", "torso"),
             ("arm_a_l", "torso"), ("arm_b_l", "arm_a_l"), ("paw_l", "arm_b_l"),
             ("arm_a_r", "torso"), ("arm_b_r", "arm_a_r"), ("paw_r", "arm_b_r"),
             ("leg_a_l", "pelvis_jnt"), ("leg_b_l", "leg_a_l"), ("hoof_l", "leg_b_l"),
             ("leg_a_r", "pelvis_jnt"), ("leg_b_r", "leg_a_r"), ("hoof_r", "leg_b_r")])
ODD_MAP = {"hips": "pelvis_jnt", "spine": "torso", "head": "skull",
           "leftUpperArm": "arm_a_l", "leftLowerArm": "arm_b_l", "leftHand": "paw_l",
           "rightUpperArm": "arm_a_r", "rightLowerArm": "arm_b_r", "rightHand": "paw_r",
           "leftUpperLeg": "leg_a_l", "leftLowerLeg": "leg_b_l", "leftFoot": "hoof_l",
           "RightUpperLeg": "leg_a_r", "right_lower_leg": "leg_b_r", "rightfoot": "hoof_r"}


def test_missing_required_bones_are_listed_with_names_seen():
    with pytest.raises(InputError) as exc:
        map_humanoid(ODD, source="odd.bvh")
    msg = str(exc.value)
    assert msg.startswith("odd.bvh: humanoid bones not found")
    for b in ("head", "leftHand", "rightFoot"):
        assert b in msg
    assert "paw_l" in msg and "hoof_r" in msg and "--bone-map" in msg
    assert "\n" not in msg


def test_bone_map_file_maps_odd_names(tmp_path):
    p = tmp_path / "map.json"
    p.write_text(json.dumps(ODD_MAP))
    bm = load_bone_map(p)
    assert bm["rightUpperLeg"] == "leg_a_r" and bm["rightLowerLeg"] == "leg_b_r"  # keys normalized
    hm = map_humanoid(ODD, bone_map=bm, source="odd.bvh")
    assert hm.name("leftHand") == "paw_l" and hm.name("head") == "skull"
    assert all(b in hm.index for b in REQUIRED_BONES)
    assert map_humanoid(ODD, bone_map=str(p)).as_dict() == hm.as_dict()  # a path works too


def test_bone_map_overrides_automatic_choice():
    sk, _ = CONVENTIONS["plain"]
    hm = map_humanoid(sk, bone_map={"neck": "Spine2"})
    assert hm.name("neck") == "Spine2" and hm.by_user == ("neck",)


@pytest.mark.parametrize("content,pattern", [
    ("{not json", r"map.json:1: not valid JSON"),
    ("[1, 2]", r"bone map is a JSON list; expected an object"),
    ('{"leftHand": "a", "tail": "b", "wing": "c"}', r"unknown canonical bone\(s\) 'tail', 'wing'; expected keys"),
    ('{"leftHand": 3}', r"value for 'leftHand' is 3; expected a joint name"),
])
def test_bad_bone_map_files(tmp_path, content, pattern):
    p = tmp_path / "map.json"
    p.write_text(content)
    with pytest.raises(InputError, match=pattern) as exc:
        load_bone_map(p)
    assert str(exc.value).startswith(str(p))


def test_bone_map_naming_a_joint_that_does_not_exist(tmp_path):
    p = tmp_path / "map.json"
    p.write_text(json.dumps({**ODD_MAP, "head": "cranium"}))
    with pytest.raises(InputError, match=r"map.json: joint name\(s\) 'cranium' not in the skeleton of odd.bvh; "
                                         r"names seen: root, pelvis_jnt"):
        map_humanoid(ODD, bone_map=load_bone_map(p), source="odd.bvh")
    with pytest.raises(InputError, match=r"cannot read bone map"):
        load_bone_map(tmp_path / "missing.json")


def test_real_clip_with_bone_map_round_trip(tmp_path):
    # the automatic map of a real clip, written as a bone map, reproduces itself
    m = load_bvh(CLIP_PER_CONVENTION["cmu_max"])
    auto = map_humanoid(m.skeleton)
    p = tmp_path / "map.json"
    p.write_text(json.dumps(auto.as_dict()))
    assert map_humanoid(m.skeleton, bone_map=load_bone_map(p)).index == auto.index


def test_file_humanoid_map_is_used_exactly():
    # a skeleton carrying its file's humanoid map (VRM): those joints, whatever the names say
    sk, expected = CONVENTIONS["plain"]
    swapped = {**expected, "leftHand": "RightHand", "rightHand": "LeftHand"}
    del swapped["upperChest"]
    from dataclasses import replace
    hm = map_humanoid(replace(sk, humanoid=swapped))
    assert hm.as_dict() == swapped              # no rule fills in the upper chest either
    assert "upperChest" in hm.missing
    with pytest.raises(InputError, match=r"own humanoid bone map lacks the required bone\(s\) head"):
        map_humanoid(replace(sk, humanoid={k: v for k, v in expected.items() if k != "head"}), source="a.vrma")
