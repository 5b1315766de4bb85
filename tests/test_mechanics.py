"""Mechanics: analytic physics, the shared clips, streaming vs offline, timeline operations."""
from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from conftest import ALL_CLIPS
from scipy.spatial.transform import Rotation

from winded.body import G_M_S2, Loads, build_body
from winded.errors import InputError, ParameterError
from winded.humanoid import map_humanoid
from winded.mechanics import METHODS, Mechanics, StreamingMechanics, compute_mechanics, trailing_work
from winded.motion import Motion, synth
from winded.motion.bvh import load_bvh
from winded.motion.fk import forward_kinematics

_CACHE: dict = {}


def clip(name):
    """(motion, humanoid map, body of 70 kg) of a shared clip, cached for the module."""
    path = next(p for p in ALL_CLIPS if p.stem == name)
    if name not in _CACHE:
        m = load_bvh(path, skip_frames="auto")
        hm = map_humanoid(m.skeleton, source=str(path))
        _CACHE[name] = (m, hm, build_body(m, hm, mass_kg=70))
    return _CACHE[name]


@pytest.fixture(scope="module")
def rest():
    """The procedural skeleton in its rest pose (upright, straight limbs, identity rotations),
    its map and body (70 kg)."""
    sk = synth.clip("stand", 1.0, fps=30).skeleton
    J = sk.n_joints
    q = np.tile([0.0, 0.0, 0.0, 1.0], (1, J, 1))
    pos, rot = forward_kinematics(sk.parents, sk.offsets_m[None], q)
    m = Motion(sk, pos, rot, 1 / 30, source="<rest pose>")
    hm = map_humanoid(m.skeleton)
    return m, hm, build_body(m, hm, mass_kg=70)


def rigid(rest_motion, time_s, translate, rotate=None):
    """A rigid copy of the rest pose: translate(t) (F,3) m, rotate(t) -> scipy Rotation (F,)."""
    p0 = rest_motion.positions_m[0]
    q0 = rest_motion.rotations_xyzw[0]
    F = len(time_s)
    pos = np.broadcast_to(p0, (F,) + p0.shape).copy()
    rot = np.broadcast_to(q0, (F,) + q0.shape).copy()
    if rotate is not None:
        R = rotate(time_s)
        pivot = p0[0]
        for f in range(F):  # test set-up only
            pos[f] = R[f].apply(p0 - pivot) + pivot
            rot[f] = (R[f] * Rotation.from_quat(q0)).as_quat()
    pos += translate(time_s)[:, None, :]
    return Motion(rest_motion.skeleton, pos, rot, float(time_s[1] - time_s[0]), source="<analytic>")


# --------------------------------------------------------------------------- analytic physics
def test_constant_velocity_has_constant_kinetic_energy_and_no_power(rest):
    m0, _, body = rest
    t = np.arange(120) / 60.0
    v = np.array([1.2, 0.0, 0.9])
    m = rigid(m0, t, lambda t: t[:, None] * v)
    M = body.mass_kg.sum()
    for method in METHODS:
        mech = compute_mechanics(m, body, method=method)
        np.testing.assert_allclose(mech.kinetic_translational_total_j, 0.5 * M * v @ v, rtol=1e-6)
        np.testing.assert_allclose(mech.kinetic_rotational_j, 0.0, atol=1e-9)
        assert np.max(mech.power_w) < 1e-5 * 0.5 * M * v @ v  # W, vs 79 J of kinetic energy
        assert np.max(mech.work_j) < 1e-5 * 0.5 * M * v @ v


def test_free_fall_turns_potential_into_kinetic_energy(rest):
    """y(t) = y0 - g t^2 / 2: dPE/dt = -M g^2 t and dKE/dt = +M g^2 t, so the no-transfer methods
    (segments, com, upper_lower) give 2 M g^2 t, and the transfer methods give 0."""
    m0, _, body = rest
    fps = 100.0
    t = np.arange(80) / fps
    m = rigid(m0, t, lambda t: np.stack([0 * t, -0.5 * G_M_S2 * t ** 2, 0 * t], axis=1))
    M = body.mass_kg.sum()
    inner = slice(20, -20)  # the filter's edges (0.2 s)
    expected = 2 * M * G_M_S2 ** 2 * t
    for method in ("segments", "com", "upper_lower"):
        mech = compute_mechanics(m, body, method=method)
        np.testing.assert_allclose(mech.power_w[inner], expected[inner], rtol=0.01)
    mech = compute_mechanics(m, body, method="segments")
    ke = mech.kinetic_translational_total_j
    np.testing.assert_allclose(ke[inner], 0.5 * M * (G_M_S2 * t[inner]) ** 2, rtol=0.01)
    # energy is conserved: PE + KE constant
    e = mech.potential_total_j + ke
    assert np.ptp(e[inner]) < 1e-3 * np.max(ke)
    for method in ("within_segment", "between_segments"):
        mech = compute_mechanics(m, body, method=method)
        assert np.max(mech.power_w[inner]) < 0.005 * expected[inner].max()


def test_spinning_body_has_half_i_omega_squared(rest):
    """The whole body turning about the vertical at 2 rad/s: segments whose long axis is
    vertical (trunk, thighs, shanks) spin about that axis, KEr = 1/2 I_long w^2."""
    m0, _, body = rest
    w = 2.0
    t = np.arange(90) / 60.0
    m = rigid(m0, t, lambda t: np.zeros((t.size, 3)), lambda t: Rotation.from_rotvec(np.outer(w * t, [0, 1, 0])))
    mech = compute_mechanics(m, body)
    for name in ("trunk", "left_thigh", "right_shank"):
        s = body.segment_names.index(name)
        np.testing.assert_allclose(mech.kinetic_rotational_j[5:-5, s], 0.5 * body.inertia_kg_m2[s, 1] * w ** 2, rtol=0.02)
    # and the rotational energy is steady: no power from it
    assert np.ptp(mech.kinetic_rotational_total_j[5:-5]) < 1e-3 * mech.kinetic_rotational_total_j.mean()


def test_trailing_work_is_the_windowed_integral():
    t = np.arange(300) / 100.0
    p = np.full(300, 50.0)
    w = trailing_work(t, p, 1.0, 0.01)
    np.testing.assert_allclose(w[150:], 50.0)          # 1 s window at 50 W
    np.testing.assert_allclose(w[:99], 50.0 * (np.arange(99) + 1) / 100)  # the start: partial window


# --------------------------------------------------------------------------- shared clips
@pytest.mark.parametrize("path", ALL_CLIPS, ids=lambda p: p.stem)
def test_every_shared_clip(path):
    m, hm, body = clip(path.stem)
    assert 1.4 <= m.info["standing_height_m"] <= 2.0
    mech = compute_mechanics(m, body)
    assert mech.power_w.shape == (m.n_frames,)
    assert np.all(np.isfinite(mech.power_w)) and np.all(mech.power_w >= 0)
    assert 0.3 < mech.power_w_per_kg.mean() < 40
    # triangle inequality: transfer between segments <= within segment <= no transfer, per frame
    within = compute_mechanics(m, body, method="within_segment").power_w
    between = compute_mechanics(m, body, method="between_segments").power_w
    assert np.all(between <= within + 1e-6) and np.all(within <= mech.power_w + 1e-6)
    # the additive methods' regions sum to the total
    np.testing.assert_allclose(sum(mech.power_w_by_region.values()), mech.power_w, rtol=1e-9)


def _ground_speed(m, hm):
    hips = m.positions_m[:, hm.index["hips"]][:, [0, 2]]
    return float(np.median(np.linalg.norm(np.diff(hips, axis=0), axis=1)) * m.fps)


def test_run_clip_speed():
    m, hm, _ = clip("002_03")
    assert 2.5 <= _ground_speed(m, hm) <= 3.2


def test_mean_power_ranks_intensity():
    """slow walk 007_04 < brisk walk 007_12 < run 002_03 and jumping jacks 13_29.  13_29 is
    "jumping jacks, side twists, bend over, squats": the jacks are its first 4 s (the hips bounce
    0.27-0.32 m there, < 0.04 m afterwards), so that part is compared."""
    p = {n: compute_mechanics(*clip(n)[::2]).power_w_per_kg for n in ("007_04", "007_12", "002_03", "13_29")}
    m13 = clip("13_29")[0]
    jacks = p["13_29"][: int(4.0 * m13.fps)].mean()
    assert p["007_04"].mean() < p["007_12"].mean() < p["002_03"].mean()
    assert p["007_12"].mean() < jacks


def test_loads_raise_the_work_of_lifting():
    m, hm, body = clip("002_06")  # bend over, scoop up, rise, lift arm
    loaded = build_body(m, hm, mass_kg=70, loads=Loads(10, 10, 0))
    a = compute_mechanics(m, body)
    b = compute_mechanics(m, loaded)
    gain = b.work_j.sum() / a.work_j.sum()
    assert gain > 1.2
    # the extra work is in the arms (hand loads), not elsewhere
    assert b.power_w_by_region["arms"].mean() > 2 * a.power_w_by_region["arms"].mean()
    np.testing.assert_allclose(b.power_w_by_region["legs"], a.power_w_by_region["legs"])
    # W/kg stays per kg of BODY mass
    np.testing.assert_allclose(b.power_w_per_kg, b.power_w / 70)
    assert b.displaced_mass_kg == 90


def test_back_load_raises_trunk_work():
    m, hm, body = clip("002_06")
    a = compute_mechanics(m, body)
    b = compute_mechanics(m, build_body(m, hm, mass_kg=70, loads=Loads(back_kg=15)))
    assert b.power_w_by_region["trunk"].mean() > 1.2 * a.power_w_by_region["trunk"].mean()


def test_methods_differ_as_winter_predicts():
    """The centre-of-mass methods miss internal work: com < upper_lower < segments on a run."""
    m, _, body = clip("002_03")
    mean = {k: compute_mechanics(m, body, method=k).power_w.mean() for k in METHODS}
    assert mean["com"] < mean["upper_lower"] < mean["segments"]
    assert mean["between_segments"] < mean["within_segment"] < mean["segments"]


def test_split_trunk_close_to_whole_trunk():
    m, hm, body = clip("007_12")
    whole = compute_mechanics(m, body).power_w.mean()
    split = compute_mechanics(m, build_body(m, hm, mass_kg=70, trunk="split")).power_w.mean()
    assert abs(split / whole - 1) < 0.15


def test_frame_rate_independence():
    """13_29 captured at 120 fps, decimated to 60 and 30 fps: mean power within 5 %."""
    m, _, body = clip("13_29")
    full = compute_mechanics(m, body).power_w_per_kg.mean()
    for k in (2, 4):
        sub = replace(m, positions_m=m.positions_m[::k], rotations_xyzw=m.rotations_xyzw[::k], dt_s=m.dt_s * k)
        assert abs(compute_mechanics(sub, body).power_w_per_kg.mean() / full - 1) < 0.05


# --------------------------------------------------------------------------- streaming
def _stream(m, body, times=None, frames=None):
    s = StreamingMechanics(body)
    frames = range(m.n_frames) if frames is None else frames
    times = m.time_s if times is None else times
    return np.array([s.push(m.positions_m[f], m.rotations_xyzw[f], times[f]).power_w for f in frames])


@pytest.mark.parametrize("name", ["007_12", "002_03"])
def test_streaming_matches_offline(name):
    """Causal live mechanics vs zero-phase offline on a whole shared clip: mean power within 10 %."""
    m, _, body = clip(name)
    off = compute_mechanics(m, body).power_w.mean()
    on = _stream(m, body).mean()
    assert abs(on / off - 1) < 0.10


def test_streaming_handles_irregular_frame_times():
    """Frames sampled at irregular times (2-6 ticks of 240 Hz apart) give the offline power."""
    m = synth.clip("run", 8.0, fps=240)
    body = build_body(m, map_humanoid(m.skeleton), mass_kg=70)
    idx = np.cumsum(np.random.default_rng(3).integers(2, 7, size=1000))
    idx = idx[idx < m.n_frames]
    on = _stream(m, body, frames=idx)
    off = compute_mechanics(m, body).power_w.mean()
    assert abs(on.mean() / off - 1) < 0.10
    # out-of-order frames are dropped, bad frames raise
    s = StreamingMechanics(body)
    a = s.push(m.positions_m[0], m.rotations_xyzw[0], 1.0)
    assert s.push(m.positions_m[1], m.rotations_xyzw[1], 0.5) is a
    with pytest.raises(InputError, match="NaN"):
        s.push(np.full_like(m.positions_m[0], np.nan), m.rotations_xyzw[0], 2.0)
    with pytest.raises(InputError, match="expected positions"):
        s.push(m.positions_m[0][:3], m.rotations_xyzw[0], 2.0)


def test_streaming_pose_cut_on_the_third_frame_after_a_reset():
    """Regression: a whole-body jump on the third frame after a reset (before any running mean of
    the deviation exists) is judged by the absolute cut test, not a crash."""
    m = synth.clip("run", 2.0, fps=60)
    body = build_body(m, map_humanoid(m.skeleton), mass_kg=70)
    s = StreamingMechanics(body)
    for f in range(2):
        s.push(m.positions_m[f], m.rotations_xyzw[f], m.time_s[f])
    shifted = m.positions_m[2] + np.array([0.06, 0.0, 0.0])  # 6 cm sideways: past LIVE_CUT_M
    first = s.push(shifted, m.rotations_xyzw[2], m.time_s[2])
    assert s.rejected_frames == 1 and np.isfinite(first.power_w)
    for f in range(3, 20):  # the stream goes on
        out = s.push(m.positions_m[f] + np.array([0.06, 0.0, 0.0]), m.rotations_xyzw[f], m.time_s[f])
    assert np.isfinite(out.power_w)


def test_streaming_work_window():
    m, _, body = clip("007_12")
    s = StreamingMechanics(body, window_s=0.5)
    frames = [s.push(m.positions_m[f], m.rotations_xyzw[f], m.time_s[f]) for f in range(m.n_frames)]
    p = np.array([f.power_w for f in frames])
    w = np.array([f.work_j for f in frames])
    n = int(0.5 * m.fps)
    # at 60 fps a frame spans 2 internal ticks; the window holds ~0.5 s of power
    np.testing.assert_allclose(w[-1], p[-n:].mean() * 0.5, rtol=0.15)
    assert set(frames[-1].power_w_by_region) == {"head", "trunk", "arms", "legs"}


# --------------------------------------------------------------------------- timeline operations
def test_resample_tile_concatenate():
    m, _, body = clip("007_12")
    mech = compute_mechanics(m, body)
    same = mech.resampled(mech.time_s)
    np.testing.assert_allclose(same.power_w, mech.power_w)
    fine = mech.resampled(np.arange(0, mech.time_s[-1], 1 / 240))
    assert abs(fine.power_w.mean() / mech.power_w.mean() - 1) < 0.02
    t3 = mech.tiled(3)
    assert t3.n_frames == 3 * mech.n_frames and np.all(np.diff(t3.time_s) > 0)
    assert t3.power_w.mean() == pytest.approx(mech.power_w.mean())
    # after the first loop the trailing work window spans the seam: steady, equal to a full window
    k = mech.n_frames + 5
    inside = (t3.time_s > t3.time_s[k] - 1.0 + 1e-9) & (t3.time_s <= t3.time_s[k])
    assert t3.work_j[k] == pytest.approx(t3.power_w[inside].sum() * m.dt_s, rel=1e-6)
    joined = Mechanics.concatenate([mech, mech.at_rest()], restart_time=True)
    assert joined.n_frames == 2 * mech.n_frames
    assert np.all(joined.power_w[mech.n_frames:] == 0)
    assert joined.work_j[mech.n_frames + 2] > 0 and joined.work_j[-1] == 0  # the window empties
    with pytest.raises(ParameterError, match="increase"):
        Mechanics.concatenate([mech, mech])
    other = compute_mechanics(m, build_body(m, clip("007_12")[1], mass_kg=70, trunk="split"))
    with pytest.raises(ParameterError, match="segments"):
        Mechanics.concatenate([mech, other], restart_time=True)


def test_bad_parameters(rest):
    m, _, body = clip("007_12")
    with pytest.raises(ParameterError, match="method"):
        compute_mechanics(m, body, method="magic")
    with pytest.raises(ParameterError, match="cut-off"):
        compute_mechanics(m, body, cutoff_hz=0.0)
    low_fps = replace(m, dt_s=1 / 12.0)
    with pytest.raises(ParameterError, match="too high"):
        compute_mechanics(low_fps, body, cutoff_hz=6.0)
    m0, _, body0 = rest
    with pytest.raises(InputError, match="at least 3 frames"):
        compute_mechanics(m0, body0)
    with pytest.raises(ParameterError, match="joints"):
        compute_mechanics(m0, body)


def test_trailing_work_matches_brute_force_on_irregular_times(rng):
    t = np.cumsum(rng.uniform(0.005, 0.05, size=400))
    p = rng.uniform(0, 100, size=t.size)
    w = trailing_work(t, p, 0.7, 0.02)
    step = np.diff(t, prepend=t[0] - 0.02)
    brute = np.array([np.sum((p * step)[(t > ti - 0.7) & (t <= ti)]) for ti in t])
    np.testing.assert_allclose(w, brute, rtol=1e-9, atol=1e-9)


def test_glitch_frames_are_repaired_offline_and_dropped_live():
    """A converter's T-pose first frame (007_12 read without skipping) and a one-frame marker
    swap (a hand teleported by 1 m) must not reach the power curve."""
    raw = load_bvh(next(p for p in ALL_CLIPS if p.stem == "007_12"), skip_frames=0)
    body = build_body(raw, map_humanoid(raw.skeleton), mass_kg=70)
    mech = compute_mechanics(raw, body)
    assert mech.info["repaired_frames"] == [0]
    assert mech.power_w_per_kg.max() < 60                         # 79,000 W/kg without the repair
    m, hm, body = clip("007_12")
    clean = compute_mechanics(m, body)
    assert clean.info["repaired_frames"] == []
    pos = m.positions_m.copy()
    hand = [j for j in range(pos.shape[1]) if hm.index["leftHand"] in (j, m.skeleton.parents[j])]
    pos[60, hand] += [0.0, 1.0, 0.0]
    glitched = replace(m, positions_m=pos)
    mech = compute_mechanics(glitched, body)
    assert mech.info["repaired_frames"] == [60]
    assert abs(mech.power_w.mean() / clean.power_w.mean() - 1) < 0.02
    s = StreamingMechanics(body)
    live = np.array([s.push(pos[f], m.rotations_xyzw[f], m.time_s[f]).power_w for f in range(m.n_frames)])
    assert s.rejected_frames == 1
    assert abs(live.mean() / clean.power_w.mean() - 1) < 0.10


def test_power_is_invariant_to_moving_and_turning_the_whole_scene():
    """Translating the clip changes PE by M g dy and nothing else; turning it about the vertical
    changes nothing (the segment frames and angular velocities turn with the body)."""
    m, _, body = clip("002_03")
    base = compute_mechanics(m, body)
    M = body.mass_kg.sum()
    moved = compute_mechanics(replace(m, positions_m=m.positions_m + [5.0, 2.0, -3.0]), body)
    np.testing.assert_allclose(moved.power_w, base.power_w, rtol=1e-7, atol=1e-6)
    np.testing.assert_allclose(moved.potential_total_j - base.potential_total_j, M * G_M_S2 * 2.0, rtol=1e-9)
    R = Rotation.from_euler("y", 90, degrees=True)
    F, J = m.positions_m.shape[:2]
    pos = R.apply(m.positions_m.reshape(-1, 3)).reshape(F, J, 3)
    rot = (R * Rotation.from_quat(m.rotations_xyzw.reshape(-1, 4))).as_quat().reshape(F, J, 4)
    turned = compute_mechanics(replace(m, positions_m=pos, rotations_xyzw=rot), body)
    np.testing.assert_allclose(turned.power_w, base.power_w, rtol=1e-6, atol=1e-5)
    np.testing.assert_allclose(turned.kinetic_rotational_j, base.kinetic_rotational_j, rtol=1e-6, atol=1e-8)
