"""winded layer: effort over a speech performance (Live Link Face CSV in the app's layout,
Audio2Face JSON and CSV, Rhubarb cues), breath cues for sound, the breathing track, the body
curves.  The effort is a real session: the shared run clip looped, then rest."""
from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from conftest import MOCAP

RUN = MOCAP / "cmu_iclone" / "002_03.bvh"


def speech_performance(duration_s=20.0, fps=60.0, seed=1):
    """A talking face (winded.layer.synth): phrases of 1.4-2.6 s separated by pauses of 0.45-0.9 s."""
    from winded.layer.synth import talking_face
    return talking_face(duration_s, fps, seed)


@pytest.fixture(scope="module")
def sessions(tmp_path_factory):
    """Effort sessions: after a hard run (the run clip looped ~2.4 min, then rest) and at rest."""
    from winded.character import Character
    from winded.export.curves import write_json
    from winded.pipeline import ClipSpec, animate

    d = tmp_path_factory.mktemp("effort")
    char = Character.from_flat({"training_level": 3.0})
    run = animate([ClipSpec(path=RUN, loop=100, rest_after_s=60.0)], char).table()
    rest = animate([ClipSpec(path=MOCAP / "cmu_iclone" / "007_04.bvh", loop=1, rest_after_s=40.0)], char).table()
    write_json(d / "run.json", run)
    return {"run": run, "rest": rest, "run_json": d / "run.json", "end_of_run_s": float(run.time_s[-1] - 60.0)}


def _layer(perf, effort, offset_s, **kw):
    """Layered on the performance's own timing (pause growth has its own test)."""
    from winded.layer import layer
    return layer(perf, effort, offset_s=offset_s, **{"grow_pauses": False, **kw})


def test_live_link_face_csv_speech_is_kept_where_spoken_and_effort_shows_throughout(tmp_path, sessions):
    from winded.export.livelink import write_livelink_csv
    from winded.layer.performance import read_performance
    from winded.retarget import ARKIT_INDEX

    t, w, phrases, talking = speech_performance()
    write_livelink_csv(tmp_path / "talk.csv", t, w, fps=60)  # the app's layout (tests/test_livelinkface_csv.py)
    perf = read_performance(tmp_path / "talk.csv")
    assert perf.kind == "livelink-face" and perf.weights.shape == (t.size, 52)
    offset = sessions["end_of_run_s"] - 5.0  # talking from 5 s before the run ends into the rest
    take = _layer(perf, sessions["run"], offset)
    out = take.arkit_weights
    # speech shapes preserved where speech is active (away from the cross-fades), within 1e-6
    inner = np.zeros(t.size, bool)
    for a, b in phrases:
        inner |= (t >= a + 0.15) & (t < b - 0.15)
    for name in ("jawOpen", "mouthFunnel", "mouthSmileLeft", "eyeBlinkLeft"):
        j = ARKIT_INDEX[name]
        np.testing.assert_allclose(out[inner, j], perf.weights[inner, j], atol=1e-6, err_msg=name)
    # the effort's brows and squint on top of the speech throughout, talking or not
    eff_squint = np.interp(t, sessions["run"].time_s - offset, sessions["run"].columns["arkit_eyeSquintLeft"])
    assert eff_squint.min() > 0.05
    np.testing.assert_allclose(out[:, ARKIT_INDEX["eyeSquintLeft"]], np.clip(eff_squint, 0, 1), atol=1e-9)
    eff_brow = np.interp(t, sessions["run"].time_s - offset, sessions["run"].columns["arkit_browInnerUp"])
    np.testing.assert_allclose(out[:, ARKIT_INDEX["browInnerUp"]],
                               np.clip(perf.weights[:, ARKIT_INDEX["browInnerUp"]] + eff_brow, 0, 1), atol=1e-9)
    # breaths only in silences, and every pause of the breathless talker takes one
    inhales = [c for c in take.cues if c.kind == "inhale"]
    for c in inhales:
        mid = c.start_s + 0.5 * c.duration_s
        assert not talking[np.searchsorted(t, c.start_s):np.searchsorted(t, c.start_s + c.duration_s)].any(), c
        assert take.speech_weight[np.searchsorted(t, mid)] < 0.5
    gaps = [(b, a2) for (_, b), (a2, _) in zip(phrases[:-1], phrases[1:])]
    assert all(any(g0 <= c.start_s < g1 for c in inhales) for g0, g1 in gaps)
    # in the pauses the mouth opens with the gasp (jaw beyond the silent performance's 0)
    j = ARKIT_INDEX["jawOpen"]
    for g0, g1 in gaps:
        m = (t > g0 + 0.05) & (t < g1 - 0.05)
        assert out[m, j].max() > 0.1
    assert np.all(out[:, ARKIT_INDEX["mouthClose"]] <= out[:, j] + 1e-12)


def test_breathing_grows_with_effort(tmp_path, sessions):
    from winded.layer.performance import Performance

    t, w, phrases, _ = speech_performance()
    perf = Performance(t, w, "synthetic", "test")
    hard = _layer(perf, sessions["run"], sessions["end_of_run_s"] - 5.0)
    calm = _layer(perf, sessions["rest"], 0.0)
    gasp = lambda take: np.mean([c.intensity for c in take.cues if c.kind == "inhale"])  # noqa: E731
    assert gasp(hard) > 1.5 * gasp(calm)
    n = lambda take: sum(c.kind == "inhale" for c in take.cues)  # noqa: E731
    assert n(hard) >= n(calm)


def _a2f_json(path, t, w, fps):
    from winded.retarget import ARKIT_NAMES

    names = [n[0].upper() + n[1:] for n in ARKIT_NAMES]  # Audio2Face writes PascalCase names
    order = np.random.default_rng(0).permutation(52)     # in its own order: read by name
    doc = {"exportFps": fps, "trackPath": "/World/audio2face/talk.wav", "numPoses": 52, "numFrames": int(t.size),
           "facsNames": [names[k] for k in order], "weightMat": w[:, order].round(6).tolist()}
    path.write_text(json.dumps(doc))


def _voice(t_end, phrases, sr=16000):
    ts = np.arange(int(t_end * sr)) / sr
    voice = 0.002 * np.sin(2 * np.pi * 50 * ts)  # the room's hum in the pauses
    for a, b in phrases:
        m = (ts >= a) & (ts < b)
        voice[m] = 0.5 * np.sin(2 * np.pi * 180 * ts[m]) * (0.6 + 0.4 * np.sin(2 * np.pi * 4.4 * ts[m]))
    return voice, sr


def test_pauses_grow_out_of_breath_and_the_voice_is_warped_with_them(tmp_path, sessions):
    from winded.layer import MAX_PAUSE_GROWTH_S, layer
    from winded.layer.performance import Performance
    from winded.retarget import ARKIT_INDEX

    t, w, phrases, talking = speech_performance()
    perf = Performance(t, w, "synthetic", "test")
    voice, sr = _voice(t[-1] + 1 / 60, phrases)
    hard = layer(perf, sessions["run"], offset_s=sessions["end_of_run_s"] + 2.0, audio=(voice, sr))
    calm = layer(perf, sessions["rest"], offset_s=0.0)
    info = hard.meta["layer"]
    # at rest the performance keeps its timing; right after the run its pauses grow
    assert calm.meta["layer"]["added_s"] == 0 and calm.time_s.size == t.size
    assert info["added_s"] > 0.1 * len(phrases) and len(info["pauses_grown"]) >= len(phrases) // 2
    assert all(0 < g["added_s"] <= MAX_PAUSE_GROWTH_S + 1e-9 for g in info["pauses_grown"])
    assert hard.time_s[-1] == pytest.approx(t[-1] + info["added_s"], abs=1e-9)
    # every output frame is the performance at performance_time_s: speech intact, phrases whole
    tp = hard.performance_time_s
    assert np.all(np.diff(tp) >= -1e-12) and tp[-1] == pytest.approx(t[-1])
    j = ARKIT_INDEX["jawOpen"]
    inner = np.zeros(tp.size, bool)
    for a, b in phrases:
        inner |= (tp >= a + 0.15) & (tp < b - 0.15)
    np.testing.assert_allclose(hard.arkit_weights[inner, j], np.interp(tp[inner], t, w[:, j]), atol=1e-6)
    for a, b in phrases:  # a phrase lasts as long as it did: time is added only in pauses
        held = np.flatnonzero((tp >= a) & (tp < b))
        assert (held[-1] - held[0]) == pytest.approx(np.count_nonzero((t >= a) & (t < b)) - 1, abs=1)
    # the pauses that grew take longer breaths than the same pauses on the original timing
    kept = layer(perf, sessions["run"], offset_s=sessions["end_of_run_s"] + 2.0, grow_pauses=False)
    in_grown = [c.duration_s for c in hard.cues if c.kind == "inhale"
                and any(g["at_s"] - 1.0 < c.start_s < g["at_s"] + g["added_s"] for g in info["pauses_grown"])]
    as_kept = [c.duration_s for c in kept.cues if c.kind == "inhale"]
    assert len(in_grown) == len(info["pauses_grown"])
    assert min(in_grown) > min(as_kept) + 0.05 and np.mean(in_grown) > np.mean(as_kept) + 0.02
    # the voice: longer by the added time, its speech where the warped performance speaks
    samples, sr2 = hard.audio
    assert sr2 == sr and samples.size == pytest.approx(voice.size + info["added_s"] * sr, abs=len(phrases) * 2)
    hop = sr // 50
    rms = np.sqrt(np.mean(samples[: samples.size // hop * hop].reshape(-1, hop) ** 2, axis=1))
    tc = (np.arange(rms.size) + 0.5) / 50
    spoken = np.interp(tc, hard.time_s, inner.astype(float)) > 0.99
    assert rms[spoken].min() > 0.05  # the voice (>= 0.07 RMS) where the warped performance speaks
    assert np.median(rms[~spoken & (np.interp(tc, hard.time_s, hard.speech_weight) < 0.01)]) < 0.01
    # inserted time is room tone, not digital silence
    for g in info["pauses_grown"]:
        seg = samples[int((g["at_s"] + 0.2 * g["added_s"]) * sr): int((g["at_s"] + 0.8 * g["added_s"]) * sr)]
        assert 0.0005 < np.sqrt(np.mean(seg ** 2)) < 0.01


def test_audio2face_json_and_csv_and_rhubarb_read_as_performances(tmp_path):
    from winded.layer.performance import read_performance
    from winded.retarget import ARKIT_INDEX, ARKIT_NAMES

    t, w, _, _ = speech_performance(duration_s=6.0, fps=30.0)
    _a2f_json(tmp_path / "a2f.json", t, w, 30)
    p = read_performance(tmp_path / "a2f.json")
    assert p.kind == "audio2face-json"
    np.testing.assert_allclose(p.weights, w, atol=1e-6)
    np.testing.assert_allclose(p.time_s, t - t[0], atol=1e-9)
    header = "timeCode," + ",".join(f"blendShapes.{n[0].upper() + n[1:]}" for n in ARKIT_NAMES)
    rows = [f"{ti:.4f}," + ",".join(f"{x:.6f}" for x in r) for ti, r in zip(t + 1.0, w)]
    (tmp_path / "animation_frames.csv").write_text(header + "\n" + "\n".join(rows) + "\n")
    q = read_performance(tmp_path / "animation_frames.csv")
    assert q.kind == "audio2face-3d-csv"
    np.testing.assert_allclose(q.weights, w, atol=1e-6)
    assert q.time_s[0] == 0.0
    # Rhubarb: D is wide open, A closed, X idle
    (tmp_path / "cues.tsv").write_text("0.00\tX\n0.40\tD\n0.80\tA\n1.10\tX\n")
    r = read_performance(tmp_path / "cues.tsv")
    jaw = r.weights[:, ARKIT_INDEX["jawOpen"]]
    assert jaw[np.searchsorted(r.time_s, 0.6)] == pytest.approx(0.6)
    assert jaw[np.searchsorted(r.time_s, 0.2)] == 0.0
    assert r.weights[np.searchsorted(r.time_s, 0.95), ARKIT_INDEX["mouthClose"]] == pytest.approx(0.3)
    (tmp_path / "cues.json").write_text(json.dumps({"metadata": {"duration": 1.5}, "mouthCues": [
        {"start": 0.0, "end": 0.4, "value": "X"}, {"start": 0.4, "end": 0.8, "value": "D"},
        {"start": 0.8, "end": 1.5, "value": "X"}]}))
    r2 = read_performance(tmp_path / "cues.json")
    assert r2.time_s[-1] >= 1.49 and r2.weights[np.searchsorted(r2.time_s, 0.6), ARKIT_INDEX["jawOpen"]] == pytest.approx(0.6)


def test_audio_energy_places_the_breaths_in_the_sound_s_silences(tmp_path, sessions):
    from winded.breath import write_wav
    from winded.layer import layer
    from winded.layer.audio import read_wav
    from winded.layer.performance import Performance

    t, w, phrases, _ = speech_performance()
    sr = 16000
    ts = np.arange(int(t[-1] * sr)) / sr
    voice = np.zeros(ts.size)
    for a, b in phrases:
        m = (ts >= a) & (ts < b)
        voice[m] = 0.5 * np.sin(2 * np.pi * 180 * ts[m]) * (0.6 + 0.4 * np.sin(2 * np.pi * 4.4 * ts[m]))
    write_wav(tmp_path / "voice.wav", voice, sr)
    audio = read_wav(tmp_path / "voice.wav")
    assert audio[1] == sr
    # a performance whose mouth never rests (constant jaw): only the audio can tell the pauses
    w2 = w.copy()
    w2[:, 17] = np.maximum(w2[:, 17], 0.2)
    take = layer(Performance(t, w2, "x", "test"), sessions["run"], offset_s=sessions["end_of_run_s"] - 5, audio=audio,
                 grow_pauses=False)
    inhales = [c for c in take.cues if c.kind == "inhale"]
    assert len(inhales) >= len(phrases) - 1
    for c in inhales:
        assert not any(a < c.start_s + 0.01 < b for a, b in phrases), c


def test_breath_cues_follow_the_face_s_breathing_and_the_audio_follows_the_cues(tmp_path, sessions):
    from winded.breath import breath_audio, breath_cues, write_wav
    from winded.layer.audio import read_wav

    table = sessions["run"]
    cues = breath_cues(table)
    t = table.time_s
    inh = [c for c in cues if c.kind == "inhale"]
    exh = [c for c in cues if c.kind == "exhale"]
    assert inh and exh
    rr = np.interp([c.start_s for c in inh], t, table.columns["respiration_rate_bpm"])
    periods = np.diff([c.start_s for c in inh])
    np.testing.assert_allclose(periods, 60.0 / rr[1:], rtol=0.15)  # one inhalation per breath
    # each inhalation is centred on a jaw opening of the face's breathing cycle where it shows
    bc = table.columns["breath_cycle"]
    centred = [bc[np.searchsorted(t, c.start_s + c.duration_s / 2)] for c in inh]
    edges = [bc[np.searchsorted(t, c.start_s)] for c in inh]
    shows = np.array(centred) > 0.05
    assert shows.sum() > 10 and np.mean(np.array(centred)[shows] > np.array(edges)[shows]) > 0.9
    # I:E from 1:2 at rest toward 1:1 at effort
    nhr = np.interp([c.start_s for c in inh], t, table.columns["nhr"])
    ratio = np.array([c.duration_s for c in inh[:-1]]) / np.array([e.duration_s for e in exh[:len(inh) - 1]])
    assert ratio[nhr[:-1] > 0.7].mean() > ratio[nhr[:-1] < 0.3].mean()
    sr = 8000
    window = [c for c in cues if 140 < c.start_s < 170]
    x = breath_audio(window, 175.0, sample_rate=sr)
    write_wav(tmp_path / "b.wav", x, sr)
    y, _ = read_wav(tmp_path / "b.wav")
    inside = np.zeros(y.size, bool)
    for c in window:
        inside[int(c.start_s * sr):int((c.start_s + c.duration_s) * sr)] = True
    assert np.sqrt(np.mean(y[inside] ** 2)) > 0.02
    assert np.max(np.abs(y[~inside])) < 1e-3  # silence where no cue is


def test_body_curves_and_the_additive_bvh(tmp_path, sessions):
    from winded.breath import breath_body_curves, write_breath_bvh
    from winded.motion.bvh import load_bvh

    table = sessions["run"]
    curves = breath_body_curves(table)
    t, nhr = table.time_s, table.columns["nhr"]
    hard, calm = nhr > 0.7, nhr < 0.2
    peak = lambda c, m: np.percentile(curves[c][m], 98)  # noqa: E731
    assert peak("breath_chest_deg", hard) > 1.5 * peak("breath_chest_deg", calm)
    assert peak("breath_clavicle_deg", hard) > 1.0 and peak("breath_clavicle_deg", calm) == 0.0
    write_breath_bvh(tmp_path / "b.bvh", t, curves, fps=30)
    m = load_bvh(tmp_path / "b.bvh", unit="cm", skip_frames=0)
    names = list(m.skeleton.names)
    left = names.index("LeftShoulder")
    # the left clavicle's tip rises when the clavicle elevation is large
    tip = m.positions_m[:, names.index("LeftShoulder_End"), 1] if "LeftShoulder_End" in names else m.positions_m[:, left, 1]
    tf = np.arange(m.positions_m.shape[0]) * m.dt_s + t[0]
    clav = np.interp(tf, t, curves["breath_clavicle_deg"])
    assert np.corrcoef(tip, clav)[0, 1] > 0.9
    # the same curves are in every session's CSV (recomputed here from the other columns read back)
    from winded.breath import BODY_CURVES
    from winded.export.curves import read_csv, write_csv

    write_csv(tmp_path / "run.csv", table)
    back = read_csv(tmp_path / "run.csv")
    again = breath_body_curves(back)
    for c in BODY_CURVES:
        np.testing.assert_allclose(back.columns[c], again[c], atol=1e-6, err_msg=c)
        np.testing.assert_allclose(back.columns[c], curves[c], atol=1e-6, err_msg=c)


def test_layer_command_end_to_end_and_bad_inputs(tmp_path, sessions):
    from winded.export.livelink import read_livelink_csv, write_livelink_csv

    from winded.breath import write_wav
    from winded.export.curves import read_csv
    from winded.layer.audio import read_wav

    t, w, phrases, _ = speech_performance(duration_s=8.0)
    write_livelink_csv(tmp_path / "talk.csv", t, w, fps=60)
    write_wav(tmp_path / "voice.wav", *_voice(t[-1], phrases))
    out = tmp_path / "out"
    r = subprocess.run([sys.executable, "-m", "winded", "layer", tmp_path / "talk.csv", "--effort", sessions["run_json"],
                        "--offset", "100", "-o", out, "--format", "csv,json,livelink,cues,cues_csv,breath_bvh",
                        "--breath-audio", tmp_path / "breath.wav", "--weights", "brows=1.5", "--audio", tmp_path / "voice.wav"],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert "breaths placed" in r.stdout and "pauses lengthened by" in r.stdout
    assert {p.name for p in out.iterdir()} == {"winded.csv", "winded.json", "winded.livelink.csv", "winded.cues.json",
                                               "winded.cues.csv", "winded.breath.bvh", "winded.voice.wav"}
    curves = read_csv(out / "winded.csv")
    added = curves.time_s[-1] - t[-1]
    assert added > 0.2 and curves.columns["performance_time_s"][-1] == pytest.approx(t[-1], abs=1e-6)
    voice, sr = read_wav(out / "winded.voice.wav")
    assert voice.size / sr == pytest.approx(t[-1] + added, abs=0.05)
    take = read_livelink_csv(out / "winded.livelink.csv")
    assert take.weights.shape[1] == 52 and abs(take.time_s[-1] - curves.time_s[-1]) < 0.05
    r = subprocess.run([sys.executable, "-m", "winded", "layer", tmp_path / "talk.csv", "--effort", sessions["run_json"],
                        "--offset", "100", "-o", tmp_path / "kept.csv", "--keep-timing"], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0 and "lengthened" not in r.stdout, r.stderr
    assert read_csv(tmp_path / "kept.csv").time_s[-1] == pytest.approx(t[-1])
    cues = json.loads((out / "winded.cues.json").read_text())
    assert cues["format"] == "winded-breath-cues 1" and any(c["kind"] == "inhale" for c in cues["cues"])
    assert (tmp_path / "breath.wav").stat().st_size > 1000
    for args, msg in [
        (["--effort", sessions["run_json"], "--offset", "1000"], "the effort session covers"),
        (["--weights", "chin=2", "--effort", sessions["run_json"]], "unknown group 'chin'"),
        ([], "exactly one of --effort"),
        (["--effort", sessions["run_json"], "--format", "plot"], "plot cannot be layered"),
    ]:
        r = subprocess.run([sys.executable, "-m", "winded", "layer", tmp_path / "talk.csv", *map(str, args), "-o",
                            tmp_path / "bad"], capture_output=True, text=True, timeout=300)
        assert r.returncode == 2 and "Traceback" not in r.stderr, r.stderr
        assert msg in r.stderr.strip().splitlines()[-1]
        assert not (tmp_path / "bad").exists()
    (tmp_path / "junk.csv").write_text("a,b\n1,2\n")
    r = subprocess.run([sys.executable, "-m", "winded", "layer", tmp_path / "junk.csv", "--effort", sessions["run_json"]],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 2 and "junk.csv:1: not a known performance layout" in r.stderr


def test_animate_writes_cues_on_request_only(tmp_path):
    r = subprocess.run([sys.executable, "-m", "winded", "animate", RUN, "--loop", "5", "-o", tmp_path / "a", "-q"],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert not list((tmp_path / "a").glob("*.cues.*"))
    r = subprocess.run([sys.executable, "-m", "winded", "animate", RUN, "--loop", "5", "-o", tmp_path / "b",
                        "--format", "csv,cues", "-q"], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert {p.name for p in (tmp_path / "b").iterdir()} == {"winded.csv", "winded.cues.json"}


def test_glb_carries_breathing_on_the_clip_s_own_bones(tmp_path):
    """The glb of a session animated on a clip has the clip's skeleton as nodes and a `breathing`
    animation whose rotations follow the chest-extension and clavicle curves and, applied in the
    animated body, tilt the chest back and lift both shoulders.  Directions come from the moving
    body's feet (toes point forward) and world up, not from the code under test."""
    import pygltflib
    from scipy.spatial.transform import Rotation

    from winded.breath import breath_body_curves, breath_cues
    from winded.character import Character
    from winded.export import write_all
    from winded.export.heads.gltf import _accessor, _gltf_blob
    from winded.pipeline import ClipSpec, animate

    session = animate([ClipSpec(path=RUN, loop=100, rest_after_s=10.0)], Character.from_flat({"training_level": 3.0}))
    write_all(session, tmp_path, ["glb"])
    doc = pygltflib.GLTF2().load(str(tmp_path / "winded.glb"))
    blob = _gltf_blob(doc, tmp_path / "winded.glb")
    assert [a.name for a in doc.animations] == ["winded", "breathing"]
    sk = session.placements[0].motion.skeleton
    names = [n.name for n in doc.nodes[1:]]
    assert names == [n for n, e in zip(sk.names, sk.is_end_site) if not e]
    by = {n.name: i for i, n in enumerate(doc.nodes)}
    anim = doc.animations[1]
    rot = {}
    for ch in anim.channels:
        smp = anim.samplers[ch.sampler]
        key_t = np.asarray(_accessor(doc, blob, smp.input, tmp_path), float).reshape(-1)
        rot[ch.target.node] = (key_t, np.asarray(_accessor(doc, blob, smp.output, tmp_path), float).reshape(-1, 4))
    assert {doc.nodes[j].name for j in rot} == {"CC_Base_Spine01", "CC_Base_Spine02", "CC_Base_L_Clavicle",
                                                 "CC_Base_R_Clavicle"}
    table = session.table()
    curves = breath_body_curves(table, breath_cues(table))
    times = np.linspace(5.0, table.time_s[-1] - 1.0, 300)

    def at(name, t):
        kt, q = rot[by[name]]
        return Rotation.from_quat([np.interp(t, kt, q[:, c]) for c in range(4)])

    # amplitudes: the two chest bones turn about one axis by the chest curve in all; each clavicle by its curve
    chest_seen = [(at("CC_Base_Spine01", t) * at("CC_Base_Spine02", t)).magnitude() for t in times]
    clav_seen = [[at(f"CC_Base_{s}_Clavicle", t).magnitude() for s in "LR"] for t in times]
    chest_want = np.interp(times, table.time_s, curves["breath_chest_deg"])
    clav_want = np.interp(times, table.time_s, curves["breath_clavicle_deg"])
    assert chest_want.max() > 1.0 and clav_want.max() > 0.5  # the run breathes hard enough to show both
    np.testing.assert_allclose(np.degrees(chest_seen), chest_want, atol=0.01)
    np.testing.assert_allclose(np.degrees(clav_seen), np.stack([clav_want, clav_want], axis=1), atol=0.01)
    # directions, in the animated body mid-run (world Y up): applied in each bone's own frame, the
    # rotation tilts the chest back (the head moves against the way the toes point) and lifts
    # both shoulders
    motion = session.placements[0].motion
    f = motion.n_frames // 2
    P = motion.positions_m[f]
    I = sk.names.index
    forward = P[I("CC_Base_L_ToeBase")] - P[I("CC_Base_L_Foot")]
    forward[1] = 0.0
    t_hard = times[int(np.argmax(clav_want))]
    for bone in ("CC_Base_Spine01", "CC_Base_Spine02"):
        R = Rotation.from_quat(motion.rotations_xyzw[f, I(bone)])
        moved = (R * at(bone, t_hard) * R.inv()).apply(P[I("CC_Base_Head")] - P[I(bone)]) - (P[I("CC_Base_Head")] - P[I(bone)])
        assert moved @ forward < 0, bone
    for side in "LR":
        R = Rotation.from_quat(motion.rotations_xyzw[f, I(f"CC_Base_{side}_Clavicle")])
        v = P[I(f"CC_Base_{side}_Upperarm")] - P[I(f"CC_Base_{side}_Clavicle")]
        assert ((R * at(f"CC_Base_{side}_Clavicle", t_hard) * R.inv()).apply(v) - v)[1] > 0, side

