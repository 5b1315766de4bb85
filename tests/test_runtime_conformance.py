"""libwinded against the Python reference, frame by frame: `StreamingPipeline` (winded live)
and the library on the shared clips of all three skeleton conventions at 30, 60 and 120 fps,
local and world poses, loops (the clip's seam is a jump), a pause (gap), idle frames, loads,
both heart models, a height rescale, jittered frame times and a measured heart rate; then the
face stage alone over long sessions (events fire: identical times) with the rules and the
learned engine, and the heart step with measured and steered NHR.  Every output within 1e-6."""
from __future__ import annotations

import ctypes
import math

import numpy as np
import pytest

import winded.physiology
from conftest import MOCAP
from runtime_support import library
from winded import native
from winded.body import Loads
from winded.character import Character
from winded.live.engine import StreamingPipeline
from winded.live.replay import vmc_clip
from winded.live.vmc import UNITY_INDEX, PoseFrame
from winded.motion import load_bvh
from winded.physiology.person import Person

TOL = 1e-6
FIELDS = ("components", "arkit", "nhr", "hr_bpm", "power_w_per_kg", "respiration_rate_bpm", "fatigue", "epoc_ml_kg")


@pytest.fixture(scope="module", autouse=True)
def lib():
    return library()


def _frames(path, *, every=1, world=False, drop_rotations=False):
    """PoseFrames of a clip (winded's space), as VMC / WebSocket would deliver them."""
    m = load_bvh(path)
    vc = vmc_clip(m)
    idx = np.array([UNITY_INDEX[b] for b in vc.bone_names])
    present = np.zeros(55, bool)
    present[idx] = True
    out = []
    if world:
        from winded.humanoid import map_humanoid
        from winded.live.vmc import canonical_to_unity

        by = {canonical_to_unity(c): j for c, j in map_humanoid(m.skeleton, source=m.source).index.items()}
        joints = np.array([by[b] for b in vc.bone_names])
    for k in range(0, m.n_frames, every):
        lp, lr = np.zeros((55, 3)), np.full((55, 4), np.nan)
        if world:
            lp[idx] = m.positions_m[k, joints]
            if not drop_rotations:
                lr[idx] = m.rotations_xyzw[k, joints]
        else:
            lp[idx] = vc.local_positions_m[k]
            lr[idx] = vc.local_rotations_xyzw[k]
        out.append(PoseFrame(lp, lr, present, np.zeros(3), np.array([0.0, 0.0, 0.0, 1.0]), None, 0.0,
                             kind="world" if world else "local"))
    return out, m.dt_s * every


def _compare(py, nat, where):
    for name in FIELDS:
        a, b = np.asarray(getattr(py, name), float), np.asarray(getattr(nat, name), float)
        d = float(np.max(np.abs(a - b)))
        assert d <= TOL, f"{where}: {name} differs by {d:.3g} (python {a}, native {b})"
    for e in ("breath_puff", "gulp"):
        assert abs(py.events.get(e, 0.0) - nat.events[e]) <= TOL, f"{where}: event {e}"
    assert py.at_rest == nat.at_rest and abs(py.t_s - nat.t_s) <= 1e-9, where
    assert (py.joints_m is None) == (nat.joints_m is None), where
    if py.joints_m is not None:
        assert float(np.max(np.abs(py.joints_m - nat.joints_m))) <= TOL, f"{where}: joints"


CASES = {
    # convention/clip, fps, pose kind, character, frames, what else happens
    "iclone-60fps-world-loads-gap-idle": dict(clip="cmu_iclone/002_03.bvh", every=1, world=True, frames=900,
                                              character=dict(loads=Loads(5.0, 0.0, 8.0), seed=3),
                                              gap_at=400, idle_at=650, jitter=0.25),
    "max-120fps-local-paper-height": dict(clip="cmu_max/131_01.bvh", every=1, world=False, frames=1000,
                                          character=dict(heart_model="paper", height=1.62, seed=11)),
    "mb-30fps-world-no-rotations-female": dict(clip="cmu_mb/13_29.bvh", every=4, world=True, drop_rotations=True,
                                               frames=700, character=dict(sex="female", age=55, seed=5)),
}


def _character(spec):
    spec = dict(spec)
    person = Person(age_years=spec.pop("age", 35), sex=spec.pop("sex", "unspecified"),
                    height_m=spec.pop("height", 1.75), mass_kg=75, training_level=spec.pop("tl", 4))
    height_given = "height" in spec or person.height_m != 1.75
    return Character(person=person, height_given=height_given, **spec)


def _steps(case, c, frames, dt):
    """The case's stream, in order: ("push", frame, t_s, where) and ("idle", None, t_s, where)
    (also replayed through the WebAssembly build, tests/wasm_support.py)."""
    rng = np.random.default_rng(7)
    t = 0.0
    for k in range(c["frames"]):
        f = frames[k % len(frames)]  # looped: the seam is a jump the mechanics must handle alike
        if k == c.get("gap_at"):
            t += 2.0  # a paused stream
        if k == c.get("idle_at"):
            for _ in range(20):  # the server's idle frames while the stream is silent
                t += 1 / 30
                yield "idle", None, t, f"{case} idle at {t:.3f} s"
            t += 1 / 30
        yield "push", f, t, f"{case} frame {k} at {t:.4f} s"
        t += dt * (1.0 + c.get("jitter", 0.0) * rng.uniform(-1, 1))


@pytest.mark.parametrize("case", sorted(CASES))
def test_pipeline_frame_by_frame_equals_python(case, monkeypatch):
    c = CASES[case]
    frames, dt = _frames(MOCAP / c["clip"], every=c["every"], world=c["world"], drop_rotations=c.get("drop_rotations", False))
    ch = _character(c["character"])
    py = StreamingPipeline.from_first_frame(ch, frames[0])
    nat = native.NativePipeline.from_first_frame(ch, frames[0])
    for kind, f, t, where in _steps(case, c, frames, dt):
        if kind == "idle":
            _compare(py.idle(t), nat.idle(t), where)
        else:
            _compare(py.push(f, t), nat.push(f, t), where)
    assert nat.gaps == py.gaps and nat.gaps >= (1 if "gap" in case else 0)
    # the loop seams are pose cuts / glitches dropped alike (mechanics.LIVE_CUT_M)
    assert nat.info()["rejected_frames"] == py.mechanics.rejected_frames
    if "loads" in case:
        assert nat.info()["displaced_mass_kg"] == pytest.approx(py.body.total_mass_kg, abs=1e-12)
    if "height" in case:
        assert nat.info()["scale"] == pytest.approx(py.scale, abs=1e-12) and py.scale != 1.0


def steered_step(drive, real_step):
    """winded.physiology.step fed as the host feeds the library: drive["hr"] a measured heart
    rate (recording mode), else drive["nhr"] an NHR target pulled with time constant drive["tau"]."""
    def step(state, power, dt_s, params, **kw):
        if drive["hr"] is not None:
            kw["nhr_observed"] = np.array([(drive["hr"] - params.hr_rest_bpm[0]) / (params.hr_max_bpm[0] - params.hr_rest_bpm[0])])
        elif drive["nhr"] is not None:
            kw["nhr_observed"] = np.array([drive["nhr"]])
            kw["steer_gain"] = np.array([-math.expm1(-dt_s / drive["tau"])])
        return real_step(state, power, dt_s, params, **kw)

    return step


def test_measured_and_steered_heart_rate_through_the_pipeline(monkeypatch):
    """The host's heart-rate feed: Python's step with nhr_observed (recording mode) and with a
    steering gain (NHR keys) against the library's set_measured_hr / set_nhr_target."""
    frames, dt = _frames(MOCAP / "cmu_iclone" / "001_01.bvh")
    ch = _character(dict(seed=2))
    py = StreamingPipeline.from_first_frame(ch, frames[0])
    nat = native.NativePipeline.from_first_frame(ch, frames[0])
    drive = {"hr": None, "nhr": None, "tau": 5.0}
    monkeypatch.setattr(winded.physiology, "step", steered_step(drive, winded.physiology.step))
    hr_seen = []
    for k in range(700):
        if k == 150:
            drive["hr"] = 165.0
            nat.set_measured_hr(165.0)
        if k == 350:
            drive["hr"] = None
            nat.set_measured_hr(None)
            drive["nhr"] = 0.2
            nat.set_nhr_target(0.2, 5.0)
        a, b = py.push(frames[k], k * dt), nat.push(frames[k], k * dt)
        _compare(a, b, f"measured HR frame {k}")
        hr_seen.append(b.hr_bpm)
    assert abs(hr_seen[300] - 165.0) < 1e-9  # the measured rate replaced the model's


def _session(fps, loops=90, rest_s=30.0, jacks=True):
    """A real chained session: a run looped 90 times, a rest, jumping jacks (mechanics and
    physiology per frame, as `winded animate` computes them)."""
    from winded.physiology import simulate
    from winded.pipeline import ClipSpec, prepare, session_mechanics

    ch = Character(person=Person(training_level=2), seed=17)
    clips = [ClipSpec(path=MOCAP / "cmu_iclone" / "002_03.bvh", loop=loops, rest_after_s=rest_s)]
    if jacks:
        clips.append(ClipSpec(path=MOCAP / "cmu_mb" / "13_29.bvh", loop=1))
    mech, _ = session_mechanics(prepare(clips), ch, fps=fps)
    return ch, mech, simulate(mech.power_w_per_kg, mech.time_s, ch.person)


def face_inputs(mech, phys, dt, F):
    """Per frame of a session: (i, StreamingExpression's mechanics dict, its physiology dict,
    dt_s, the C face stage's arguments (power W, regions W, work J, NHR, respiration, EPOC, dt_s))."""
    regions = np.stack([mech.power_w_by_region[r] for r in ("head", "trunk", "arms", "legs")], axis=1)
    for i in range(F):
        d = dt if i == 0 else mech.time_s[i] - mech.time_s[i - 1]
        yield (i, {"power_w": mech.power_w[i], "power_w_by_region": dict(zip(("head", "trunk", "arms", "legs"), regions[i])),
                   "work_j": mech.work_j[i]},
               {"nhr": phys.nhr[i], "respiration_rate_bpm": phys.respiration_rate_bpm[i], "epoc_ml_kg": phys.epoc_ml_kg[i]},
               d, (mech.power_w[i], regions[i], mech.work_j[i], phys.nhr[i], phys.respiration_rate_bpm[i],
                   phys.epoc_ml_kg[i], d))


def _face_run(ch, mech, phys, *, engine=None, native_model=None, dt=None, cut=None):
    from winded.expression import StreamingExpression

    F = len(mech.time_s) if cut is None else cut
    py = StreamingExpression(ch, engine=engine, body_mass_kg=mech.body_mass_kg,
                             displaced_mass_kg=mech.displaced_mass_kg, dt_nominal_s=dt)
    nat = native.NativeFace(ch, body_mass_kg=mech.body_mass_kg, displaced_mass_kg=mech.displaced_mass_kg,
                            dt_nominal_s=dt, face_model=native_model)
    fired_py, fired_nat, worst = [], [], 0.0
    for i, m_in, p_in, d, args in face_inputs(mech, phys, dt, F):
        a = py.push(m_in, p_in, d)
        b = nat.push(*args)
        worst = max(worst, float(np.max(np.abs(a.components - np.array(b.components[:])))),
                    abs(a.events["breath_puff"] - b.breath_puff), abs(a.events["gulp"] - b.gulp),
                    abs(a.breath_cycle - b.breath_cycle))
        fired_py += [(i, e) for e in a.fired]
        fired_nat += [(i, e) for j, e in enumerate(("breath_puff", "gulp")) if b.fired >> j & 1]
    return worst, fired_py, fired_nat


@pytest.mark.parametrize("fps, loops, events", [(30.0, 90, 6), (120.0, 10, 0)])
def test_face_stage_over_a_long_session_same_values_and_event_times(fps, loops, events):
    ch, mech, phys = _session(fps, loops) if events else _session(fps, loops, rest_s=2.0, jacks=False)
    worst, fired_py, fired_nat = _face_run(ch, mech, phys, dt=1 / fps)
    assert worst <= TOL
    if events:  # the 4-minute session: puffs and gulps both fire
        assert len(fired_py) >= events and {e for _, e in fired_py} == {"breath_puff", "gulp"}
    assert fired_nat == fired_py  # the same frames: identical event times


def test_learned_engine_in_the_library_equals_python(tmp_path):
    from test_face_model import small_model

    model = small_model()
    path = tmp_path / "face.json"
    model.save(path)
    ch, mech, phys = _session(30.0)
    from dataclasses import replace

    ch = replace(ch, engine=str(path))
    nm = native.NativeFaceModel.from_json(path)
    X = np.stack([mech.work_j, mech.power_w, phys.nhr, phys.epoc_ml_kg], axis=1)[::50]
    np.testing.assert_allclose(np.array([nm.predict(x) for x in X]), model.predict(X), atol=1e-9, rtol=0)
    worst, fired_py, fired_nat = _face_run(ch, mech, phys, engine=str(path), native_model=nm, dt=1 / 30, cut=3000)
    assert worst <= TOL and fired_nat == fired_py


def test_face_model_file_errors_name_the_problem(tmp_path):
    from test_face_model import small_model

    out = tmp_path / "m.wdface"
    native.write_face_model(small_model(), out)
    data = out.read_bytes()
    native.NativeFaceModel(data)  # loads
    for bad, expected in ((data[:50], "header"), (b"XXXXXXXX" + data[8:], "magic"), (data[:-8], "support vectors"),
                          (data + b"\0" * 8, "after the last component")):
        with pytest.raises(winded.errors.InputError, match=expected):
            native.NativeFaceModel(bad)


def heart_draws(n=2000):
    """The heart step's inputs: (i, power W/kg, dt_s, nhr_observed, steer_gain, step()'s keywords):
    random powers and steps (a 45 s one every 97), measured NHR in 500-900, steered in 900-1300."""
    rng = np.random.default_rng(3)
    for i in range(n):
        power = float(rng.choice([0.0, 3.0, 12.0, 25.0]))
        dt = float(rng.uniform(0.005, 2.0)) if i % 97 else 45.0
        obs, gain, kw = math.nan, math.nan, {}
        if 500 <= i < 900:
            obs = float(rng.uniform(0.2, 0.9))
            kw["nhr_observed"] = np.array([obs])
        elif 900 <= i < 1300:
            obs, gain = 0.7, -math.expm1(-dt / 5.0)
            kw["nhr_observed"], kw["steer_gain"] = np.array([obs]), np.array([gain])
        yield i, power, dt, obs, gain, kw


@pytest.mark.parametrize("model", ["improved", "paper"])
def test_heart_step_with_measured_and_steered_nhr_equals_python(model):
    from winded.physiology import heart_params, initial_state, step

    ch = Character(person=Person(age_years=45, training_level=7), heart_model=model)
    p = heart_params(ch.person, model)
    s = initial_state(1)
    h = native.NativeHeart(ch)
    for i, power, dt, obs, gain, kw in heart_draws():
        s = step(s, np.array([power]), dt, p, **kw)
        f = h.step(power, dt, obs, gain)
        fr = winded.physiology.frame(s, p)
        for name, a in (("nhr", fr.nhr), ("hr_bpm", fr.hr_bpm), ("vo2_ml_kg_min", fr.vo2_ml_kg_min),
                        ("respiration_rate_bpm", fr.respiration_rate_bpm), ("fatigue", fr.fatigue),
                        ("epoc_ml_kg", fr.epoc_ml_kg), ("energy_kcal", fr.energy_kcal)):
            assert abs(float(a[0]) - getattr(f, name)) <= TOL, (i, name, float(a[0]), getattr(f, name))


def test_facs_of_a_frame_equals_python(lib, rng):
    """winded_facs (the C table) against winded.retarget.to_facs on random components, events
    and breathing cycles, every action unit by name."""
    from winded.retarget import to_facs

    c = np.column_stack([rng.uniform(0, 1, (200, 3)), rng.uniform(-1, 1, 200)])
    ev = {"breath_puff": rng.uniform(0, 1, 200), "gulp": rng.uniform(0, 1, 200)}
    cycle = rng.uniform(0, 0.4, 200)
    py = to_facs(c, ev, cycle)
    names = [lib.winded_facs_name(i).decode() for i in range(native.N_FACS)]
    assert sorted(names) == sorted(py)
    f, out = native.Frame(), np.zeros(native.N_FACS)
    for k in range(len(c)):
        f.components[:] = list(c[k])
        f.breath_puff, f.gulp, f.breath_cycle = ev["breath_puff"][k], ev["gulp"][k], cycle[k]
        assert lib.winded_facs(ctypes.byref(f), out.ctypes.data_as(ctypes.POINTER(ctypes.c_double)), native.N_FACS) == 0
        for i, n in enumerate(names):
            assert abs(out[i] - py[n][k]) <= TOL, (n, k)
