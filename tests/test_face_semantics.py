"""The face reads as effort, not as a laugh (issue 20), measured on the deformed meshes of both
heads, the real ICT FaceKit folder and winded's procedural head:

* every ARKit target of the procedural head moves the same landmark regions in the same
  directions as the ICT FaceKit's target of that name (iBUG-68 landmarks, heads aligned by a
  similarity transform);
* the default components -> ARKit mapping (winded.retarget.to_arkit) keeps the mouth corners
  from rising against the upper lip at effort, opens the lips with mouth_open, lowers and
  raises the brows by visible amounts, narrows the eyes by a third at squint 0.85;
* a hard short effort (a lift, a sprint start) shows strain and the recovery shows breathing.

The sessions are the whole pipeline on the built-in workout and a real lift clip (CMU 02_06),
chosen by docs/render_heads.py, the script that draws docs/img/effort_strip.png.
"""
from __future__ import annotations

import sys

import numpy as np
import pytest

from conftest import ICT_HEAD, REPO
from winded.export.heads import landmarks as L
from winded.export.heads import load_head, procedural_head
from winded.retarget import ARKIT_NAMES, to_arkit

sys.path.insert(0, str(REPO / "docs"))
import render_heads  # noqa: E402  (the docs script: its sessions and moments are the strip's)


@pytest.fixture(scope="module")
def ict():
    return load_head(ICT_HEAD)


@pytest.fixture(scope="module")
def proc():
    return procedural_head()


@pytest.fixture(scope="module", params=["ict", "procedural"])
def head(request, ict, proc):
    return ict if request.param == "ict" else proc


@pytest.fixture(scope="module")
def moments():
    run, plan, lift = render_heads.sessions()
    return {label: (table, i) for label, table, i in render_heads.pick_moments(run, plan, lift)}, run


def _face(head, components, events=None, breath_cycle=None):
    """Measures of the head deformed by the default mapping of (n, 4) components: list of dicts."""
    c = np.atleast_2d(np.asarray(components, dtype=float))
    W = to_arkit(c, events, breath_cycle)
    regs, lms = L.regions(head), L.landmark_vertices(head)
    out = []
    for w in W:
        pos = head.deformed({n: float(x) for n, x in zip(ARKIT_NAMES, w) if x})
        out.append(L.face_measures(head, pos, regs, lms))
    return out


def _at(table, i):
    c = table.columns
    comp = np.array([[c[k][i] for k in render_heads.COMPONENTS]])
    ev = {k: np.array([c["event_" + k][i]]) for k in ("breath_puff", "gulp")}
    return comp, ev, np.array([c["breath_cycle"][i]])


# ---------------------------------------------------------------- targets vs the ICT FaceKit


def test_procedural_targets_move_like_the_ict_facekits(ict, proc):
    table = L.compare_targets(proc, ict)
    assert len(table) >= 21      # every procedural target has an ICT FaceKit twin
    for name, rows in table.items():
        top_h = max(r["head_mm"] for r in rows.values())
        top_r = max(r["ref_mm"] for r in rows.values())
        assert 0.5 < top_h / top_r < 2.0, (name, top_h, top_r)        # amplitudes alike (ICT scale)
        for region, r in rows.items():
            if r["ref_moves"]:           # more than 1/3 of the target's largest region motion
                assert r["cos"] >= 0.8, (name, region, r)
                assert r["head_mm"] > 0.25 * top_h, (name, region, r)
            if r["head_moves"]:          # and nothing moves that the ICT head keeps still
                assert r["ref_mm"] > 0.25 * top_r, (name, region, r)


def test_brow_down_knits_and_eye_squint_lifts_the_lid(ict, proc):
    for head in (ict, proc):
        regs = L.regions(head)
        m = L.region_motion(head, head.targets["browDownLeft"], regs)
        assert m["browInnerL"][0] < -0.001 and m["browOuterL"][0] < -0.002   # toward the midline, m
        assert m["browInnerL"][1] < -0.001 and m["browOuterL"][1] < -0.001   # and down
        m = L.region_motion(head, head.targets["eyeSquintLeft"], regs)
        assert m["lowerLidL"][1] > 0.0015                                    # the lower lid rises
        assert abs(m["upperLidL"][1]) < 0.3 * m["lowerLidL"][1]              # the upper lid: eyeBlink


# ---------------------------------------------------------------- the mapping on deformed meshes


def test_mouth_corners_never_rise_against_the_upper_lip_at_effort(head, moments):
    by_label, run = moments
    rest = _face(head, *_at(*by_label["at rest"]))[0]
    # every fifth of a second of the workout, and the strip's moments (sprint peak, lift peak,
    # recovery); not during a swallow (0.3 s pulses: the ICT FaceKit's own mouthPress lifts the
    # corners with the pressed lower lip, about 1.5 mm, and that is no smile either)
    step = int(round(0.2 / np.median(np.diff(run.time_s))))
    frames = np.arange(0, len(run.time_s), step)
    frames = frames[run.columns["event_gulp"][frames] < 0.02]
    assert len(frames) > 0.9 * len(run.time_s) / step
    comp = np.stack([run.columns[k][frames] for k in render_heads.COMPONENTS], axis=1)
    ev = {k: run.columns["event_" + k][frames] for k in ("breath_puff", "gulp")}
    faces = _face(head, comp, ev, run.columns["breath_cycle"][frames])
    faces += [_face(head, *_at(t, i))[0] for t, i in by_label.values()]
    for f in faces:
        for s in "LR":
            assert f["corner_rise_" + s] <= rest["corner_rise_" + s] + 1e-5
    peak = _face(head, *_at(*by_label["sprint peak"]))[0]
    assert peak["corner_rise_L"] < rest["corner_rise_L"] - 0.005            # the open mouth drops them


def test_lips_part_with_mouth_open(head):
    f = _face(head, [[0, x, 0, 0] for x in (0.0, 0.25, 0.5, 0.75, 1.0)])
    ap = [x["lip_aperture"] for x in f]
    assert np.all(np.diff(ap) > 0.004)           # m: every quarter opens the lips by more than 4 mm
    assert ap[-1] > 0.025


def test_brows_move_visibly_both_ways(head):
    rest, down, up, down1, up1 = _face(head, [[0, 0, 0, b] for b in (0.0, 0.3, -0.3, 1.0, -1.0)])
    for s in "LR":
        b = "brow_" + s
        # brows = +-0.3 (a hard run, the recovery): more than 1.5 mm down and up (ICT FaceKit:
        # 1.8 mm and 2.2 mm; docs/expression.md); full scale 3-4 mm
        assert down[b] < rest[b] - 0.0015 and up[b] > rest[b] + 0.0015
        assert down1[b] < down[b] - 0.001 and up1[b] > up[b] + 0.001


def test_eye_opening_shrinks_by_a_third_at_squint_085(head):
    rest, sq = _face(head, [[0, 0, 0, 0], [0, 0, 0.85, 0]])
    for s in "LR":
        a = "eye_aperture_" + s
        assert sq[a] < (2 / 3) * rest[a]
        assert sq[a] > 0.2 * rest[a]             # narrowed, not shut


def test_strain_and_breathlessness_look_different(head, moments):
    by_label, _ = moments
    rest, lift, sprint, after = (_face(head, *_at(*by_label[k]))[0]
                                 for k in ("at rest", "lift peak", "sprint peak", "30 s after"))
    mm = 0.001
    for strain in (lift, sprint):
        # strain: lips stretched, brows lowered, eyes narrowed, cheeks raised
        assert strain["mouth_width"] > rest["mouth_width"] + 5 * mm
        assert strain["brow_L"] < rest["brow_L"] - 1.5 * mm
        assert strain["eye_aperture_L"] < 0.7 * rest["eye_aperture_L"]
        assert strain["cheek_L"] > rest["cheek_L"] + 2 * mm
    # the lift is a closed-mouth strain (lips barely part); the sprint start pants too
    assert lift["lip_aperture"] < 6 * mm < sprint["lip_aperture"]
    # recovery: the jaw open with relaxed lips, brows raised by fatigue, eyes open again
    assert after["lip_aperture"] > 15 * mm
    assert after["mouth_width"] < rest["mouth_width"] + 0.6 * (sprint["mouth_width"] - rest["mouth_width"])
    assert after["brow_L"] > rest["brow_L"] + 1.5 * mm
    assert after["eye_aperture_L"] > 0.8 * rest["eye_aperture_L"]
