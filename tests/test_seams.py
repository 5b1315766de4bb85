"""Clip starts and loop seams create no effort the motion does not have (issue 12).

Offline, the session loops a clip by wrapping its per-frame power, so a seam shows whatever
the clip's first and last frames show: a pose jump there (a converter's lead-in pose below
the T-pose trimming threshold) used to become 100-300 W/kg at every loop start.  Live, the
stream itself jumps back to the first pose at each seam (`winded replay --loop`): on the
shared clips whose seam is a small jump (13_29, 002_05, 002_06) that was 24-620 W/kg.
Shared clips are read at run time; the modified ones are built in memory."""
from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from conftest import ALL_CLIPS, MOCAP
from winded.body import build_body
from winded.character import Character
from winded.humanoid import map_humanoid
from winded.mechanics import StreamingMechanics, compute_mechanics
from winded.motion.bvh import load_bvh
from winded.pipeline import ClipSpec, prepare, session_mechanics

LOOPS = 3
NEAR_S = 0.15  # what counts as "at a seam": this long on either side of it


def _near_seams(time_s, clip_s, loops):
    near = np.zeros(time_s.shape, dtype=bool)
    for k in range(loops + 1):
        near |= np.abs(time_s - k * clip_s) < NEAR_S
    return near


def _looped_offline(motion):
    mech, placements = session_mechanics(prepare([ClipSpec(motion=motion, loop=LOOPS)]), Character())
    near = _near_seams(mech.time_s, placements[0].clip_duration_s, LOOPS)
    return mech.power_w_per_kg, near


@pytest.mark.parametrize("path", ALL_CLIPS, ids=lambda p: p.stem)
def test_offline_loop_seams_stay_within_the_clip(path):
    m = load_bvh(path, skip_frames="auto")
    p, near = _looped_offline(m)
    assert p[near].max() <= 1.02 * p[~near].max(), (p[near].max(), p[~near].max())


def _lead_in(m, step_m, frames=1, at_end=False):
    """The clip with `frames` first (or last) frames moved by step_m along x: a pose jump
    below the T-pose trimming threshold (0.3 m) and the glitch threshold (0.25 m)."""
    pos = np.array(m.positions_m)
    sl = slice(-frames, None) if at_end else slice(0, frames)
    pos[sl, :, 0] += step_m
    return replace(m, positions_m=pos)


@pytest.mark.parametrize("name", ["cmu_iclone/002_05", "cmu_max/131_01", "cmu_mb/13_29"])
@pytest.mark.parametrize("step_m, frames, at_end", [(0.15, 1, False), (0.08, 3, False), (0.2, 2, True),
                                                    (0.04, 1, False)])
def test_pose_jump_at_a_clip_end_makes_no_seam_spike(name, step_m, frames, at_end):
    m = load_bvh(MOCAP / f"{name}.bvh", skip_frames="auto")
    clean, near = _looped_offline(m)
    p, near = _looped_offline(_lead_in(m, step_m, frames, at_end))
    inner = clean[~near].max()
    # before the end repair: 002_05 with 0.15 m gave 270 W/kg against its own 5.4 W/kg
    assert p[near].max() <= 1.05 * inner, (p[near].max(), inner)
    assert abs(p[~near].mean() / clean[~near].mean() - 1) < 0.01


def test_end_repair_replaces_the_frames_before_the_jump_only():
    m = load_bvh(MOCAP / "cmu_iclone/002_05.bvh")
    body = build_body(m, map_humanoid(m.skeleton), mass_kg=70)
    assert compute_mechanics(m, body).info["end_frames_replaced"] == []
    F = m.n_frames
    assert compute_mechanics(_lead_in(m, 0.1, 2), body).info["end_frames_replaced"] == [0, 1]
    assert compute_mechanics(_lead_in(m, 0.1, 1, at_end=True), body).info["end_frames_replaced"] == [F - 1]
    # a glitch in the third frame: it and the two before it go
    pos = np.array(m.positions_m)
    pos[2, :, 1] += 0.1
    assert compute_mechanics(replace(m, positions_m=pos), body).info["end_frames_replaced"] == [0, 1, 2]


def _looped_live(m, body, loops=LOOPS, step=1):
    pos = np.ascontiguousarray(m.positions_m[::step])
    rot = np.ascontiguousarray(m.rotations_xyzw[::step])
    dt = m.dt_s * step
    F = pos.shape[0]
    s = StreamingMechanics(body)
    p = np.array([s.push(pos[k % F], rot[k % F], k * dt).power_w_per_kg for k in range(loops * F)])
    t = np.arange(loops * F) * dt
    near = np.zeros(t.shape, dtype=bool)
    for k in range(1, loops):  # the power after seam k (the live filter is causal)
        near |= (t >= k * F * dt - 0.02) & (t < k * F * dt + 0.3)
    return p, near


@pytest.mark.parametrize("name", ["cmu_mb/13_29", "cmu_iclone/002_05", "cmu_iclone/002_06", "cmu_iclone/002_04",
                                  "cmu_iclone/002_03"])
def test_live_loop_seams_stay_within_the_clip(name):
    """Replayed in a loop, as `winded replay --loop` streams it: the seam is a pose cut."""
    m = load_bvh(MOCAP / f"{name}.bvh", skip_frames="auto")
    body = build_body(m, map_humanoid(m.skeleton), mass_kg=70)
    p, near = _looped_live(m, body)
    # before the cut detection: 13_29 624 W/kg at the seams against 26.6 inside, 002_06 111
    # against 16.3, 002_05 24 against 5.5
    assert p[near].max() <= 1.05 * p[~near].max(), (p[near].max(), p[~near].max())


@pytest.mark.parametrize("path", ALL_CLIPS, ids=lambda p: p.stem)
def test_live_cut_detection_leaves_real_motion_alone(path):
    """No frame of any shared clip, at its rate and at 30 fps, is taken for a cut or glitch,
    except in the capture glitch of the climbing clip 001_14 (frames 1025-1031 at 60 fps)."""
    m = load_bvh(path, skip_frames="auto")
    body = build_body(m, map_humanoid(m.skeleton), mass_kg=70)
    for step in sorted({1, int(round(m.fps / 30))}):
        s = StreamingMechanics(body)
        pos, rot = np.ascontiguousarray(m.positions_m[::step]), np.ascontiguousarray(m.rotations_xyzw[::step])
        rejected = []
        for k in range(pos.shape[0]):
            before = s.rejected_frames
            s.push(pos[k], rot[k], k * m.dt_s * step)
            if s.rejected_frames > before:
                rejected.append(k * step)
        if path.stem == "001_14":
            assert all(1025 <= f <= 1035 for f in rejected), rejected
        else:
            assert rejected == [], (step, rejected)
