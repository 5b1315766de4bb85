"""winded.motion.motion_from_arrays: world joint transforms held in memory (a Blender armature's
evaluated bones) give the same Motion, humanoid map and mechanics as the BVH reader, whatever
the joint order; malformed arrays are refused with one line naming the source and the field."""
from __future__ import annotations

import numpy as np
import pytest

from conftest import CLIP_PER_CONVENTION, MOCAP
from winded.body import build_body
from winded.errors import InputError
from winded.humanoid import map_humanoid
from winded.mechanics import compute_mechanics
from winded.motion import load_bvh, motion_from_arrays
from winded.motion.bvh import parse_bvh


def _arrays(path):
    bvh = parse_bvh(path)
    pos, rot = bvh.world()
    sk = bvh.skeleton
    return bvh, list(sk.names), sk.parents.copy(), pos, rot, sk.is_end_site.copy()


@pytest.mark.parametrize("path", [CLIP_PER_CONVENTION["cmu_iclone"], MOCAP / "cmu_iclone" / "007_04.bvh"],
                         ids=lambda p: p.name)
def test_arrays_in_any_joint_order_match_the_bvh_reader(path):
    """007_04 starts with a converter's T-pose frame: skip_frames='auto' trims it on both paths."""
    ref = load_bvh(path, skip_frames="auto")
    bvh, names, parents, pos, rot, ends = _arrays(path)
    # children before parents: reverse the joints (the order Blender can list re-parented bones in)
    perm = np.arange(len(names))[::-1]
    inv = np.argsort(perm)
    m = motion_from_arrays([names[k] for k in perm], np.where(parents[perm] >= 0, inv[np.maximum(parents[perm], 0)], -1),
                           pos[:, perm], rot[:, perm] * 3.0,  # not normalised: normalised on the way in
                           fps=1.0 / bvh.frame_time_s, is_end_site=ends[perm], skip_frames="auto", source="arrays")
    assert m.info["joint_order"] == "parents first"
    assert all(p < j for j, p in enumerate(m.skeleton.parents))
    for key in ("unit", "unit_source", "skipped_frames", "standing_height_m", "metres_per_unit"):
        assert m.info[key] == ref.info[key], key
    assert m.n_frames == ref.n_frames and m.dt_s == pytest.approx(ref.dt_s, rel=1e-12)
    at = [m.skeleton.names.index(n) for n in ref.skeleton.names]  # the reader's joints in m's order
    np.testing.assert_allclose(m.positions_m[:, at], ref.positions_m, atol=1e-12)
    np.testing.assert_allclose(np.abs(np.sum(m.rotations_xyzw[:, at] * ref.rotations_xyzw, axis=2)), 1.0, atol=1e-12)
    assert list(m.skeleton.is_end_site[at]) == list(ref.skeleton.is_end_site)
    # parents keep their meaning through the reordering
    for j, name in enumerate(ref.skeleton.names):
        p = ref.skeleton.parents[j]
        q = m.skeleton.parents[m.skeleton.names.index(name)]
        assert (p < 0 and q < 0) or ref.skeleton.names[p] == m.skeleton.names[q]
    # rest offsets: the parent-frame offset at the first frame, the BVH OFFSET of joints
    # without position channels
    plain = [j for j, ch in enumerate(bvh.channels) if ref.skeleton.parents[j] >= 0 and not any("position" in c for c in ch)]
    assert len(plain) > 10
    first = ref.info["skipped_frames"]
    if first == 0:
        np.testing.assert_allclose(m.skeleton.offsets_m[at][plain], ref.skeleton.offsets_m[plain], atol=1e-9)
    hm_ref, hm = map_humanoid(ref.skeleton), map_humanoid(m.skeleton)
    assert hm.as_dict() == hm_ref.as_dict()
    mech_ref = compute_mechanics(ref, build_body(ref, hm_ref, mass_kg=70, sex="female"))
    mech = compute_mechanics(m, build_body(m, hm, mass_kg=70, sex="female"))
    np.testing.assert_allclose(mech.power_w, mech_ref.power_w, rtol=1e-9, atol=1e-9)


def test_arrays_in_metres_need_no_detection():
    ref = load_bvh(CLIP_PER_CONVENTION["cmu_mb"])
    sk = ref.skeleton
    m = motion_from_arrays(sk.names, sk.parents, ref.positions_m, ref.rotations_xyzw, fps=ref.fps,
                           is_end_site=sk.is_end_site, unit="m")
    assert m.info["unit"] == "m" and m.info["unit_source"] == "override" and m.info["joint_order"] == "given"
    np.testing.assert_allclose(m.positions_m, ref.positions_m, atol=1e-12)
    assert m.info["standing_height_m"] == pytest.approx(ref.info["standing_height_m"], rel=1e-12)


def _small():
    names = ["Hips", "Spine", "Head"]
    parents = np.array([-1, 0, 1])
    pos = np.zeros((4, 3, 3))
    pos[:, :, 1] = [1.0, 1.3, 1.7]
    rot = np.zeros((4, 3, 4))
    rot[..., 3] = 1.0
    return names, parents, pos, rot


@pytest.mark.parametrize("change, message", [
    (lambda a: a.update(names=["Hips", "Hips", "Head"]), "'Hips' given twice"),
    (lambda a: a.update(parents=np.array([-1, 2, 1])), "are their own ancestors; expected a tree"),
    (lambda a: a.update(parents=np.array([-1, 0, 3])), "parents must be 3 integers from -1"),
    (lambda a: a.update(positions=a["positions"][:, :2]), r"positions must be \(frames, 3, 3\)"),
    (lambda a: a.update(rotations_xyzw=a["rotations_xyzw"][:2]), r"rotations must be \(frames, 3, 4\)"),
    (lambda a: a["positions"].__setitem__((2, 1, 0), np.nan), "frame 2 has non-finite"),
    (lambda a: a["rotations_xyzw"].__setitem__((3, 2), 0.0), "joint 'Head' has a zero rotation quaternion at frame 3"),
    (lambda a: a.update(is_end_site=[False]), "is_end_site must have 3 entries"),
    (lambda a: a.update(names=[]), "no joints"),
])
def test_malformed_arrays_are_refused_naming_the_source(change, message):
    names, parents, pos, rot = _small()
    args = {"names": names, "parents": parents, "positions": pos, "rotations_xyzw": rot}
    change(args)
    with pytest.raises(InputError, match=message) as e:
        motion_from_arrays(args["names"], args["parents"], args["positions"], args["rotations_xyzw"], fps=30,
                           is_end_site=args.get("is_end_site"), unit="m", source="armature 'Rig'")
    assert str(e.value).startswith("armature 'Rig': ") and "\n" not in str(e.value)
