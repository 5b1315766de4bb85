"""libwinded's WebAssembly build for the tests, and the conformance vectors it is held to.

- `built_wasm()`: runtime/wasm/build.sh into a temporary directory keyed by the runtime's
  sources (runtime_support.source_hash), once per session; the directory also gets the ES
  module, so a page or Node imports it as shipped.
- `vectors()`: the native conformance test's vectors (tests/test_runtime_conformance.py: its
  cases, clips, characters, stream schedules, sessions and random draws) as one flat op stream
  for runtime/wasm/tests/replay.mjs, with the Python reference's outputs to check the replay's
  results against (`Vectors.check`).  Built once per session: the Python reference is the
  expensive part and serves the Node and the Chromium test alike.
"""
from __future__ import annotations

import functools
import math
import shutil
import subprocess
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from runtime_support import build_dir
from winded import native

WASM_DIR = native.RUNTIME_DIR / "wasm"
TOL = 1e-6
# one frame's record in the replay's output (replay.mjs, record())
RECORD = (["t_s"] + [f"components{i}" for i in range(4)] + [f"arkit{i}" for i in range(52)]
          + ["breath_puff", "gulp", "breath_cycle", "nhr", "hr_bpm", "vo2_ml_kg_min", "respiration_rate_bpm", "fatigue",
             "epoc_ml_kg", "energy_kcal", "power_w_per_kg", "power_w", "work_j", "at_rest", "fired"])
R = {name: i for i, name in enumerate(RECORD)}
OP_CREATE, OP_PUSH_LOCAL, OP_PUSH_WORLD, OP_IDLE, OP_SET_HR, OP_SET_NHR = 1, 2, 3, 4, 5, 6
OP_CREATE_FACE, OP_FACE_PUSH, OP_CREATE_HEART, OP_HEART_STEP, OP_FACS, OP_PREDICT, OP_INFO = 7, 8, 9, 10, 11, 12, 13


def chromium(args):
    """Debian's headless chromium through Playwright (a fixture's body: yields the browser)."""
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        b = p.chromium.launch(executable_path="/usr/bin/chromium", args=args)
        yield b
        b.close()


def wasm_tools() -> str | None:
    """Why the WebAssembly build cannot run here, or None when clang, wasm-ld and wasi-libc are there."""
    if not shutil.which("clang"):
        return "clang is not installed"
    if not shutil.which("wasm-ld"):
        return "wasm-ld (Debian: lld) is not installed"
    return None


@functools.lru_cache(maxsize=None)
def built_wasm() -> Path:
    """A directory with winded-runtime.wasm (SIMD128) and winded-runtime-nosimd.wasm, built from
    this checkout, and winded-runtime.mjs."""
    d = build_dir("wasm")
    if not (d / "winded-runtime.wasm").is_file() or not (d / "winded-runtime-nosimd.wasm").is_file():
        subprocess.run([str(WASM_DIR / "build.sh"), str(d)], check=True, capture_output=True, text=True)
    for name in ("winded-runtime.mjs", "winded-runtime.d.mts"):
        shutil.copy2(WASM_DIR / name, d / name)  # the module as edited now, next to its .wasm
    return d


def world_clip(path, n_frames=None):
    """(Unity bone names, world positions F x B x 3) of a clip's humanoid bones: what a host
    hands the library in world mode."""
    from winded.motion import load_bvh

    m = load_bvh(path)
    names, joints = native.humanoid_columns(m)
    return names, m.positions_m[:n_frames, joints]


def option_values(character, *, gap_s: float = 0.5) -> list[float]:
    """The 19 numbers of winded_options (replay.mjs OPTION_KEYS) for a Character."""
    o = native.options_for(character, gap_s=gap_s)
    return [o.age_years, o.sex, o.height_m, o.height_given, o.mass_kg, o.training_level, o.hr_rest_bpm, o.hr_max_bpm,
            o.vo2max_ml_kg_min, *o.expressiveness, o.load_left_kg, o.load_right_kg, o.load_back_kg, o.heart_model,
            float(o.seed), o.gap_s]


@dataclass
class Vectors:
    """An op stream, the face models it loads, and per output its size and its check."""

    ops: list = field(default_factory=list)
    blobs: list = field(default_factory=list)
    checks: list = field(default_factory=list)  # (n values, fn(values) -> largest difference)
    n_bones: int = 0
    events: dict = field(default_factory=dict)  # session name -> [(frame, event)] of the Python reference

    def emit(self, *values):
        for v in values:
            if isinstance(v, np.ndarray):
                self.ops.extend(v.ravel().tolist())
            elif isinstance(v, (list, tuple)):
                self.ops.extend(float(x) for x in v)
            else:
                self.ops.append(float(v))

    def expect(self, n, fn):
        self.checks.append((n, fn))

    def array(self) -> np.ndarray:
        return np.asarray(self.ops, dtype="<f8")

    def check(self, out: np.ndarray) -> float:
        """Every output against its reference (AssertionError naming the first miss); returns
        the largest difference seen."""
        n_total = sum(n for n, _ in self.checks)
        assert out.size == n_total, f"replay returned {out.size} values, expected {n_total}"
        k, worst = 0, 0.0
        for n, fn in self.checks:
            worst = max(worst, fn(out[k:k + n]))
            k += n
        return worst


def _diff(a, b, where, what):
    d = float(np.max(np.abs(np.asarray(a, float) - np.asarray(b, float))))
    assert d <= TOL, f"{where}: {what} differs by {d:.3g} (python {a}, wasm {b})"
    return d


def _live_check(py, where, n_joints):
    """Check of a pipeline frame's record (+ joints) against the reference LiveFrame."""
    ref = {"components": np.array(py.components), "arkit": np.array(py.arkit), "nhr": py.nhr, "hr_bpm": py.hr_bpm,
           "power_w_per_kg": py.power_w_per_kg, "respiration_rate_bpm": py.respiration_rate_bpm,
           "fatigue": py.fatigue, "epoc_ml_kg": py.epoc_ml_kg, "breath_puff": py.events.get("breath_puff", 0.0),
           "gulp": py.events.get("gulp", 0.0), "at_rest": py.at_rest, "t_s": py.t_s,
           "joints": None if py.joints_m is None else np.array(py.joints_m)}

    def fn(v):
        worst = 0.0
        for name in ("nhr", "hr_bpm", "power_w_per_kg", "respiration_rate_bpm", "fatigue", "epoc_ml_kg",
                     "breath_puff", "gulp"):
            worst = max(worst, _diff(ref[name], v[R[name]], where, name))
        worst = max(worst, _diff(ref["components"], v[R["components0"]:R["components0"] + 4], where, "components"),
                    _diff(ref["arkit"], v[R["arkit0"]:R["arkit0"] + 52], where, "arkit"))
        assert bool(v[R["at_rest"]]) == ref["at_rest"] and abs(v[R["t_s"]] - ref["t_s"]) <= 1e-9, where
        if ref["joints"] is not None:
            worst = max(worst, _diff(ref["joints"].ravel(), v[len(RECORD):], where, "joints"))
        return worst

    return (len(RECORD) + (n_joints if ref["joints"] is not None else 0)), fn


def _add_pipeline(vec, character, frames, steps, *, where, py_hook=None, gap_s=0.5):
    """A character created from frames[0], then the stream `steps` ((kind, frame, t, where)):
    the Python reference computed now, the same calls emitted for the replay."""
    from winded.live.engine import StreamingPipeline
    from winded.live.vmc import UNITY_INDEX

    bones, rest, mode = native.layout_from_first_frame(character, frames[0], gap_s=gap_s)
    idx = np.array([UNITY_INDEX[b] for b in bones])
    vec.emit(OP_CREATE, 0 if mode == "local" else 1, len(idx), idx, rest, option_values(character, gap_s=gap_s), -1)
    py = StreamingPipeline.from_first_frame(character, frames[0], gap_s=gap_s)
    nj = 3 * len(idx)
    for kind, f, t, w in steps:
        if py_hook:
            py_hook(kind, vec)
        if kind == "idle":
            vec.emit(OP_IDLE, t)
            vec.expect(*_live_check(py.idle(t), w, nj))
            continue
        if mode == "local":
            lp, lr, rp, rr = native.pose_arrays(f, idx, "local")
            vec.emit(OP_PUSH_LOCAL, t, -1, 1, rp is not None, rr is not None, lp, lr, *(a for a in (rp, rr) if a is not None))
        else:
            pos, rot = native.pose_arrays(f, idx, "world")
            vec.emit(OP_PUSH_WORLD, t, -1, 1, pos, rot)
        vec.expect(*_live_check(py.push(f, t), w, nj))
    vec.emit(OP_INFO)
    ref = (py.gaps, py.mechanics.rejected_frames, py.body.total_mass_kg, py.scale)

    def info(v, ref=ref, where=where):
        assert (v[0], v[1]) == ref[:2], f"{where}: gaps/rejected frames {v[:2]} vs python {ref[:2]}"
        assert abs(v[2] - ref[2]) <= 1e-12 and abs(v[3] - ref[3]) <= 1e-12, f"{where}: displaced mass / scale"
        return 0.0

    vec.expect(5, info)
    return py


def _add_face_session(vec, name, ch, mech, phys, *, dt, engine=None, model_index=-1, cut=None):
    """The face stage over a session (test_runtime_conformance._face_run), events by frame."""
    import test_runtime_conformance as C
    from winded.expression import StreamingExpression

    F = len(mech.time_s) if cut is None else cut
    vec.emit(OP_CREATE_FACE, option_values(ch), mech.body_mass_kg, mech.displaced_mass_kg, dt, model_index)
    py = StreamingExpression(ch, engine=engine, body_mass_kg=mech.body_mass_kg,
                             displaced_mass_kg=mech.displaced_mass_kg, dt_nominal_s=dt)
    fired = vec.events.setdefault(name, [])
    for i, m_in, p_in, d, args in C.face_inputs(mech, phys, dt, F):
        a = py.push(m_in, p_in, d)
        vec.emit(OP_FACE_PUSH, *args)
        fired += [(i, e) for e in a.fired]
        ref = (np.array(a.components), a.events["breath_puff"], a.events["gulp"], a.breath_cycle,
               {"breath_puff", "gulp"} & set(a.fired))

        def fn(v, ref=ref, where=f"{name} frame {i}"):
            worst = max(_diff(ref[0], v[R["components0"]:R["components0"] + 4], where, "components"),
                        _diff(ref[1], v[R["breath_puff"]], where, "breath_puff"),
                        _diff(ref[2], v[R["gulp"]], where, "gulp"),
                        _diff(ref[3], v[R["breath_cycle"]], where, "breath_cycle"))
            bits = int(v[R["fired"]])
            got = {e for j, e in enumerate(("breath_puff", "gulp")) if bits >> j & 1}
            assert got == ref[4], f"{where}: events fired {sorted(got)}, python {sorted(ref[4])} (event times differ)"
            return worst

        vec.expect(len(RECORD), fn)


@functools.lru_cache(maxsize=None)
def vectors() -> Vectors:
    """All the native conformance test's vectors, as one op stream with its references."""
    import winded.physiology
    import test_runtime_conformance as C
    from test_face_model import small_model
    from winded.physiology import heart_params, initial_state, step
    from winded.retarget import to_facs

    vec = Vectors()
    session = functools.lru_cache(maxsize=None)(C._session)  # the 30 fps session serves two sections
    # 1. the pipeline cases: three conventions, 30/60/120 fps, local/world, loops, gap, idle, loads...
    for case in sorted(C.CASES):
        c = C.CASES[case]
        frames, dt = C._frames(C.MOCAP / c["clip"], every=c["every"], world=c["world"],
                               drop_rotations=c.get("drop_rotations", False))
        _add_pipeline(vec, C._character(c["character"]), frames, C._steps(case, c, frames, dt), where=case)

    # 2. measured and steered heart rate through the pipeline (test_measured_and_steered_heart_rate...)
    frames, dt = C._frames(C.MOCAP / "cmu_iclone" / "001_01.bvh")
    drive = {"hr": None, "nhr": None, "tau": 5.0, "k": 0}
    real_step = winded.physiology.step
    steered = C.steered_step(drive, real_step)

    def hook(kind, vec):
        k = drive["k"]
        if k == 150:
            drive["hr"] = 165.0
            vec.emit(OP_SET_HR, 165.0)
        if k == 350:
            drive["hr"], drive["nhr"] = None, 0.2
            vec.emit(OP_SET_HR, math.nan)
            vec.emit(OP_SET_NHR, 0.2, 5.0)
        drive["k"] += 1

    winded.physiology.step = steered
    try:
        _add_pipeline(vec, C._character(dict(seed=2)), frames,
                      (("push", frames[k], k * dt, f"measured HR frame {k}") for k in range(700)),
                      where="measured HR", py_hook=hook)
    finally:
        winded.physiology.step = real_step

    # 3. the face stage over long sessions: events fire at the same frames
    for fps, loops, events in ((30.0, 90, 6), (120.0, 10, 0)):
        ch, mech, phys = session(fps, loops) if events else session(fps, loops, rest_s=2.0, jacks=False)
        _add_face_session(vec, f"face {fps:g} fps", ch, mech, phys, dt=1 / fps)

    # 4. the learned engine (a small RBF-SVR model in the flat format)
    import tempfile
    from dataclasses import replace

    model = small_model()
    with tempfile.TemporaryDirectory() as d:
        model.save(Path(d) / "face.json")
        native.write_face_model(model, Path(d) / "face.wdface")
        vec.blobs.append((Path(d) / "face.wdface").read_bytes())
        ch, mech, phys = session(30.0, 90)
        X = np.stack([mech.work_j, mech.power_w, phys.nhr, phys.epoc_ml_kg], axis=1)[::50]
        for x, y in zip(X, model.predict(X)):
            vec.emit(OP_PREDICT, 0, x)
            vec.expect(4, lambda v, y=y: _predict_check(v, y))
        _add_face_session(vec, "learned engine", replace(ch, engine=str(Path(d) / "face.json")), mech, phys, dt=1 / 30,
                          engine=str(Path(d) / "face.json"), model_index=0, cut=3000)

    # 5. the heart step with measured and steered NHR, both models (same draws as the native test)
    for model_name in ("improved", "paper"):
        from winded.character import Character
        from winded.physiology.person import Person

        ch = Character(person=Person(age_years=45, training_level=7), heart_model=model_name)
        p = heart_params(ch.person, model_name)
        s = initial_state(1)
        vec.emit(OP_CREATE_HEART, option_values(ch))
        for i, power, dt, obs, gain, kw in C.heart_draws():
            s = step(s, np.array([power]), dt, p, **kw)
            fr = winded.physiology.frame(s, p)
            vec.emit(OP_HEART_STEP, power, dt, obs, gain)
            ref = {n: float(getattr(fr, n)[0]) for n in ("nhr", "hr_bpm", "vo2_ml_kg_min", "respiration_rate_bpm",
                                                        "fatigue", "epoc_ml_kg", "energy_kcal")}

            def fn(v, ref=ref, where=f"heart {model_name} step {i}"):
                return max(_diff(r, v[R[n]], where, n) for n, r in ref.items())

            vec.expect(len(RECORD), fn)

    # 6. FACS of random frames (test_facs_of_a_frame_equals_python's draws: the conftest rng)
    rng = np.random.default_rng(20261213)  # conftest.rng
    c = np.column_stack([rng.uniform(0, 1, (200, 3)), rng.uniform(-1, 1, 200)])
    ev = {"breath_puff": rng.uniform(0, 1, 200), "gulp": rng.uniform(0, 1, 200)}
    cycle = rng.uniform(0, 0.4, 200)
    py = to_facs(c, ev, cycle)
    names = sorted(py)  # replay.mjs writes FACS values by name, sorted
    for k in range(len(c)):
        vec.emit(OP_FACS, c[k], ev["breath_puff"][k], ev["gulp"][k], cycle[k])
        ref = np.array([py[n][k] for n in names])
        vec.expect(len(names), lambda v, ref=ref, k=k: _diff(ref, v, f"FACS row {k}", f"action units {names}"))
    return vec


def _predict_check(v, y):
    d = float(np.max(np.abs(v - y)))
    assert d <= 1e-9, f"learned engine predict: {v} vs python {y} ({d:.3g})"
    return d
