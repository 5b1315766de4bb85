"""The crowd handle against the Python reference: every member of a libwinded crowd (members
in SIMD lanes, docs/runtime.md "Speed") equals its own `StreamingPipeline` in world mode, frame
by frame, within 1e-6 (the double build) — members with different masses, sexes, loads, heights,
heart models and seeds, each at its own point of a looped clip (so the seams' pose cuts, the
filter restarts and prerolls fall on different frames in different lanes of a block), through a
pause of the stream.  The float32 build (-DWINDED_FLOAT32=ON) on the same frames within its
documented bound, and `winded crowd`'s native path (`animate_crowd(..., runtime="native")`)."""
from __future__ import annotations

import functools

import numpy as np
import pytest

from conftest import MOCAP
from runtime_support import built, library
from winded import native
from winded.body import Loads
from winded.character import Character
from winded.live.engine import StreamingPipeline
from winded.live.vmc import present_parents
from winded.motion import load_bvh
from winded.physiology.person import Person

TOL = 1e-6
# the float32 build's bound against the double reference (docs/runtime.md "float32 build"):
# about 3x the worst seen on these frames (power 0.018 W/kg, components 9e-4, ARKit 1.6e-3, NHR 1.5e-6,
# HR 1.4e-4 bpm; the events fired on the same frames)
F32_TOL = {"power_w_per_kg": 0.05, "nhr": 1e-5, "hr_bpm": 1e-3, "components": 3e-3, "arkit": 5e-3, "breath_puff": 1e-6, "gulp": 1e-6}
N_MEMBERS, N_FRAMES, GAP_AT = 9, 100, 70
FIELDS = ("components", "arkit", "nhr", "hr_bpm", "power_w_per_kg", "respiration_rate_bpm", "fatigue", "epoc_ml_kg")


@pytest.fixture(scope="module", autouse=True)
def lib():
    return library()


def _characters():
    out = []
    for i in range(N_MEMBERS):  # a block of 8 lanes and a single lane
        person = Person(age_years=25 + 4 * i, sex=("unspecified", "female", "male")[i % 3], mass_kg=60 + 3 * i,
                        training_level=2 + i % 5, height_m=1.62 if i == 6 else 1.75)
        loads = Loads(5.0, 0.0, 0.0) if i == 3 else Loads(0.0, 0.0, 8.0) if i == 8 else Loads()
        out.append(Character(person=person, height_given=i == 6, loads=loads, seed=100 + i,
                             heart_model="paper" if i == 4 else "improved"))
    return out


@functools.lru_cache(maxsize=None)
def _clip():
    """World positions and rotations of a shared clip, as the runtime's example reads them."""
    import tempfile
    from pathlib import Path

    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "clip.poses"
        native.write_poses(load_bvh(MOCAP / "cmu_iclone" / "002_03.bvh"), p)
        lines = p.read_text().splitlines()
    names = lines[1].split()
    rows = np.array([[float(v) for v in ln.split()] for ln in lines[2:]])
    B = len(names)
    return names, rows[:, :3 * B].reshape(-1, B, 3), rows[:, 3 * B:].reshape(-1, B, 4), 1.0 / float(lines[0].split()[4])


def _schedule():
    names, P, R, dt = _clip()
    t, out = 0.0, []
    for k in range(N_FRAMES):
        if k == GAP_AT:
            t += 2.0  # the stream pauses: every member rests, the mechanics restart
        # each member at its own point of the loop: its seam (a pose cut) on frame 12 + 6 i
        idx = [(k + len(P) - 12 - 6 * i) % len(P) for i in range(N_MEMBERS)]
        out.append((t, P[idx], R[idx]))
        t += dt
    return out


@functools.lru_cache(maxsize=None)
def _reference():
    """Each member through its own Python StreamingPipeline (world mode): (frames, members) per field."""
    names, P, R, _ = _clip()
    par = present_parents(names)
    world0 = P[0]
    local = world0.copy()
    local[par >= 0] = world0[par >= 0] - world0[par[par >= 0]]
    pys = [StreamingPipeline(c, names, local, mode="world", rest_world_positions_m=world0) for c in _characters()]
    ref = {f: [] for f in FIELDS + ("breath_puff", "gulp", "t_s", "at_rest")}
    for t, p, r in _schedule():
        # Python's push_world takes the rescaled pose (world_pose scales), the library rescales itself
        frames = [py.push_world(p[i] * py.scale, r[i], t) for i, py in enumerate(pys)]
        for f in FIELDS + ("t_s", "at_rest"):
            ref[f].append([np.asarray(getattr(x, f), float) for x in frames])
        for e in ("breath_puff", "gulp"):
            ref[e].append([x.events.get(e, 0.0) for x in frames])
    return {k: np.array(v, float) for k, v in ref.items()}, [py.mechanics.rejected_frames for py in pys]


def _run_crowd(lib=None):
    names, P, _, _ = _clip()
    crowd = native.NativeCrowd(_characters(), names, P[0], lib=lib)
    got = {f: [] for f in FIELDS + ("breath_puff", "gulp", "t_s", "at_rest")}
    for t, p, r in _schedule():
        out = crowd.push_world(p, r, t)
        for f in got:
            got[f].append(np.array(out[f], float))
    return {k: np.array(v) for k, v in got.items()}, crowd


def test_crowd_members_equal_their_own_python_pipelines():
    ref, rejected = _reference()
    got, crowd = _run_crowd()
    for f, want in ref.items():
        d = np.abs(got[f] - want)
        k, i = np.unravel_index(np.argmax(d.reshape(d.shape[0], d.shape[1], -1).max(axis=2)), d.shape[:2])
        assert d.max() <= TOL, f"{f}: member {i} frame {k} differs by {d.max():.3g}"
    # the seams were cut alike in every lane, and power flowed in every member
    assert [crowd.info(i)["rejected_frames"] for i in range(crowd.n)] == rejected and min(rejected) > 0
    assert (ref["power_w_per_kg"][GAP_AT - 1] > 0.5).all() and (ref["power_w_per_kg"][GAP_AT] == 0).all()
    assert crowd.info(3)["n_segments"] == 15 and crowd.info(0)["n_segments"] == 14  # the left-hand load


def test_float32_build_within_its_bound():
    d = built("float32", extra=("-DWINDED_FLOAT32=ON",), targets=("winded",))
    lib32 = native.load(d / native.LIB_NAME)
    assert native.real_bytes(lib32) == 4 and native.real_bytes() == 8
    ref, _ = _reference()
    got, _ = _run_crowd(lib32)
    worst = {f: float(np.abs(got[f] - ref[f]).max()) for f in FIELDS + ("breath_puff", "gulp")}
    print("float32 worst differences:", {k: f"{v:.2g}" for k, v in worst.items()})
    for f, bound in F32_TOL.items():
        assert worst[f] <= bound, f"float32 {f}: {worst[f]:.3g} > {bound:.3g}"
    # float32 is not double: the bound is not vacuous
    assert worst["power_w_per_kg"] > 1e-9


def test_crowd_members_equal_characters_alone_through_set_loads():
    """A crowd member (lanes of 8) against the same character alone (one lane), including loads
    picked up by one member between frames (winded_character_set_loads on winded_crowd_member),
    a measured heart rate fed to another and an NHR target to a third (the heart kernel's
    per-lane selects in a mixed block): the same code, so the same numbers to the last bit."""
    names, P, _, _ = _clip()
    chars = _characters()
    crowd = native.NativeCrowd(chars, names, P[0])
    alone = [native.NativePipeline(c, names, None, mode="world", rest_world_positions_m=P[0]) for c in chars]
    lib = native.require()
    worst = 0.0
    for k, (t, p, r) in enumerate(_schedule()):
        if k == 30:
            assert lib.winded_character_set_loads(lib.winded_crowd_member(crowd.handle, 2), 3.0, 0.0, 10.0) == 0
            alone[2].set_loads(3.0, 0.0, 10.0)
        if k == 20:
            assert lib.winded_character_set_measured_hr(lib.winded_crowd_member(crowd.handle, 4), 150.0) == 0
            alone[4].set_measured_hr(150.0)
            assert lib.winded_character_set_nhr_target(lib.winded_crowd_member(crowd.handle, 6), 0.7, 5.0) == 0
            alone[6].set_nhr_target(0.7, 5.0)
        out = crowd.push_world(p, r, t)
        for i, a in enumerate(alone):
            f = a.push_world(p[i], r[i], t)
            worst = max(worst, abs(f.power_w_per_kg - out["power_w_per_kg"][i]), abs(f.hr_bpm - out["hr_bpm"][i]),
                        float(np.abs(f.arkit - out["arkit"][i]).max()))
            for name in FIELDS:
                assert np.array_equal(getattr(f, name), out[name][i]), f"member {i} {name} at t = {t}"
            for name in ("breath_puff", "gulp"):
                assert f.events[name] == out[name][i], f"member {i} {name} at t = {t}"
    # the drives took hold (not vacuous): member 4 shows the measured rate, member 6 is steered up
    others = [i for i in range(len(chars)) if i not in (4, 6)]
    assert abs(out["hr_bpm"][4] - 150.0) < 0.5 and out["nhr"][6] > 3 * out["nhr"][others].max()
    assert worst == 0.0
    assert crowd.info(2)["n_segments"] == 16 and crowd.info(2)["displaced_mass_kg"] == pytest.approx(chars[2].person.mass_kg + 13.0)


def test_members_of_one_body_equal_characters_alone_through_set_loads_in_any_block():
    """Members of one body (the same sex, mass, stature and loads: runs of blocks of 8 then read
    one copy of their geometry, docs/runtime.md) and a block that differs (one heavier member)
    between two runs, against the same characters alone to the last bit; loads picked up by a
    member of the first block of a run, of a later block of that run and of the second run (its
    block reads its own geometry again before it is written: the run's other members keep theirs)."""
    names, P, R, dt = _clip()
    n = 42  # blocks 0-1 one body, block 2 with a heavier member, blocks 3-4 the first body, 2 single lanes
    chars = [Character(person=Person(age_years=20 + i, mass_kg=80.0 if i == 20 else 70.0, training_level=1 + i % 7),
                       seed=300 + i) for i in range(n)]
    crowd = native.NativeCrowd(chars, names, P[0])
    alone = [native.NativePipeline(c, names, None, mode="world", rest_world_positions_m=P[0]) for c in chars]
    lib = native.require()
    loads_at = {30: 3, 40: 13, 50: 36}
    t, peak = 0.0, np.zeros(n)
    for k in range(N_FRAMES):
        if k in loads_at:
            i = loads_at[k]
            assert lib.winded_character_set_loads(lib.winded_crowd_member(crowd.handle, i), 4.0, 0.0, 6.0) == 0
            alone[i].set_loads(4.0, 0.0, 6.0)
        if k == GAP_AT:
            t += 2.0
        idx = [(k + 5 * i) % len(P) for i in range(n)]
        out = crowd.push_world(P[idx], R[idx], t)
        for i, a in enumerate(alone):
            f = a.push_world(P[idx[i]], R[idx[i]], t)
            for name in FIELDS:
                assert np.array_equal(getattr(f, name), out[name][i]), f"member {i} {name} at frame {k}"
        peak = np.maximum(peak, out["power_w_per_kg"])
        t += dt
    # the loads took hold in the three members and in no other
    displaced = [crowd.info(i)["displaced_mass_kg"] for i in range(n)]
    assert [i for i in range(n) if displaced[i] > chars[i].person.mass_kg + 1] == sorted(loads_at.values())
    assert peak.min() > 1.0  # and every member moved


def test_transposed_frames_equal_the_host_order():
    """winded_crowd_push_world_soa (poses as (bones, 3, N) and (bones, 4, N), API 1.2) gives the
    frames of winded_crowd_push_world to the last bit: a block of 8 read in place (a rescaled
    member among them), the single lane, the pause; a bad value is named and steps no member."""
    names, P, _, _ = _clip()
    chars = _characters()
    host, soa = native.NativeCrowd(chars, names, P[0]), native.NativeCrowd(chars, names, P[0])
    lib = native.require()
    for t, p, r in _schedule():
        a = host.push_world(p, r, t).copy()
        b = soa.push_world_soa(np.ascontiguousarray(p.transpose(1, 2, 0)), np.ascontiguousarray(r.transpose(1, 2, 0)), t)
        for f in FIELDS + ("breath_puff", "gulp", "t_s", "at_rest", "work_j", "fired"):
            assert np.array_equal(a[f], b[f]), f"{f} differs at t = {t}"
    for i in (6, 8):  # the rescaled member, the single lane: the joints they were given
        ja, jb = (np.zeros(3 * len(names)) for _ in range(2))
        for crowd, j in ((host, ja), (soa, jb)):
            assert lib.winded_character_joints(lib.winded_crowd_member(crowd.handle, i), native._dptr(j), j.size) == 0
        assert np.array_equal(ja, jb) and np.abs(ja).max() > 0.1
    pos = np.ascontiguousarray(p.transpose(1, 2, 0))
    rot = np.ascontiguousarray(r.transpose(1, 2, 0))
    rot[names.index("LeftHand"), 2, 5] = np.nan
    frames = [soa.info(i)["frames"] for i in range(soa.n)]
    with pytest.raises(native.InputError, match="member 5: rotation of bone LeftHand is not finite"):
        soa.push_world_soa(pos, rot, t + 0.1)
    with pytest.raises(native.InputError, match=r"expected positions \(22, 3, 9\)"):
        soa.push_world_soa(pos[:, :, :4], rot, t + 0.1)
    assert [soa.info(i)["frames"] for i in range(soa.n)] == frames  # nothing stepped


def test_a_crowds_single_lane_equals_the_character_alone_as_loads_change():
    """A crowd of one is one lane of its own, laid out with its segments padded to whole SIMD
    vectors and its loads of 0 kg left out (they add exactly 0 to every sum): the same frames as
    the character alone (which has no such segments) to the last bit, also after a load is picked
    up (the layout changes: 14 -> 15 segments) and dropped again between frames."""
    names, P, R, dt = _clip()
    char = _characters()[1]
    crowd = native.NativeCrowd([char], names, P[0])
    alone = native.NativePipeline(char, names, None, mode="world", rest_world_positions_m=P[0])
    lib = native.require()
    powers = []
    for k in range(120):
        t = k * dt
        if k == 40:
            assert lib.winded_character_set_loads(lib.winded_crowd_member(crowd.handle, 0), 0.0, 6.0, 0.0) == 0
            alone.set_loads(0.0, 6.0, 0.0)
        if k == 80:
            assert lib.winded_character_set_loads(lib.winded_crowd_member(crowd.handle, 0), 0.0, 0.0, 0.0) == 0
            alone.set_loads(0.0, 0.0, 0.0)
        i = (k * 3) % len(P)  # every third frame of the clip: fast motion, seams
        out = crowd.push_world(P[i][None], R[i][None], t)
        f = alone.push_world(P[i], R[i], t)
        for name in FIELDS:
            assert np.array_equal(getattr(f, name), out[name][0]), f"{name} at frame {k}"
        powers.append(f.power_w_per_kg)
    assert crowd.info(0)["n_segments"] == 14 and max(powers[45:80]) > 1.0  # the load was carried, power flowed
