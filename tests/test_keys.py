"""Keyframe reduction of the animation outputs (winded.export.keys): on the curves of a real
clip, every frame of the full curve is within the tolerance of the reduced keys' linear
interpolation (checked with np.interp, independently of the module's own error), the reported
error is that largest difference, and the glb / Blender script carry the reduced keys while
the CSV, JSON and Live Link curves stay complete."""
from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from conftest import CLIP_PER_CONVENTION


@pytest.fixture(scope="module")
def real_curves():
    from winded.character import Character
    from winded.export.curves import arkit_columns
    from winded.pipeline import ClipSpec, animate

    session = animate([ClipSpec(path=CLIP_PER_CONVENTION["cmu_iclone"], loop=3, rest_after_s=10)], Character(), fps=30)
    names, w = arkit_columns(session.table())
    return session, names, session.time_s, np.clip(w, 0, 1)


def _interp_error(t, w, kept):
    """Largest |np.interp of the kept frames - full| over all frames, per column."""
    return np.array([np.abs(np.interp(t, t[kept[:, k]], w[kept[:, k], k]) - w[:, k]).max() for k in range(w.shape[1])])


@pytest.mark.parametrize("tol", [0.0005, 0.002, 0.01])
def test_every_frame_within_tolerance_and_fewer_keys(real_curves, tol):
    from winded.export.keys import keep_mask, keep_masks, max_error

    _, names, t, w = real_curves
    per = keep_masks(t, w, tol)
    err = _interp_error(t, w, per)
    assert err.max() <= tol + 1e-12
    assert per.sum() < 0.5 * w.size  # the reduction reduces: real curves are smooth between events
    assert per[0].all() and per[-1].all()
    assert max_error(t, w[:, 0], t[per[:, 0]], w[per[:, 0], 0]) == pytest.approx(err[0], abs=1e-12)
    # one column at a time gives the same keys as every column in one pass
    for k in (0, names.index("jawOpen"), w.shape[1] - 1):
        np.testing.assert_array_equal(keep_mask(t, w[:, k], tol), per[:, k])
    # shared keys (one glTF channel): every column within tolerance on the shared frames
    shared = keep_mask(t, w, tol)
    assert _interp_error(t, w, np.repeat(shared[:, None], w.shape[1], 1)).max() <= tol + 1e-12
    assert per.any(axis=1).sum() >= shared.sum() * 0.5
    # a tighter tolerance keeps more keys
    assert keep_masks(t, w, tol / 2).sum() > per.sum()


def test_shapes_the_reduction_must_keep_and_drop():
    from winded.export.keys import keep_mask

    t = np.arange(100) / 30.0
    ramp = 0.01 * np.arange(100)
    assert np.flatnonzero(keep_mask(t, ramp, 1e-6)).tolist() == [0, 99]  # a line: its two ends
    step = np.where(np.arange(100) < 40, 0.0, 0.8)
    assert np.flatnonzero(keep_mask(t, step, 0.002)).tolist() == [0, 39, 40, 99]  # both corners of the step
    spike = np.zeros(100)
    spike[50] = 0.003
    assert keep_mask(t, spike, 0.002)[50] and not keep_mask(t, spike, 0.004)[50]
    assert keep_mask(t, ramp, 0.0).all()  # tolerance 0: every frame


def test_glb_and_blender_script_carry_the_reduced_keys(real_curves, tmp_path):
    from winded.export.blender import read_blender_script_data, write_blender_script
    from winded.export.gltf import read_glb_weights, write_glb
    from winded.export.heads.procedural import procedural_head

    session, names, t, w = real_curves
    tol = 0.002
    full = tmp_path / "full.glb"
    reduced = tmp_path / "reduced.glb"
    head = procedural_head()
    r0 = write_glb(full, head, names, t, w, key_tolerance=0)
    r = write_glb(reduced, head, names, t, w, key_tolerance=tol)
    assert r0.keys == r0.full_keys and r.keys < r.full_keys and r.tolerance == tol
    glb_names, key_t, key_w = read_glb_weights(reduced)
    assert key_t.size < t.size and reduced.stat().st_size < full.stat().st_size
    errs = []
    for j, n in enumerate(glb_names):
        if n in names:  # float32 keys: within the tolerance plus float32 rounding of weights and times
            errs.append(np.abs(np.interp(t, key_t, key_w[:, j]) - w[:, names.index(n)]).max())
    assert max(errs) <= tol + 1e-5
    assert r.max_error == pytest.approx(max(errs), abs=1e-5)

    script = tmp_path / "winded.blender.py"
    rb = write_blender_script(script, session.table(), key_tolerance=tol)
    data = read_blender_script_data(script)
    times = np.array(data["time_s"])
    assert times.size == t.size
    got_err = 0.0
    for k, n in enumerate(data["names"]):
        idx = np.array(data["frames"][k])
        assert idx[0] == 0 and idx[-1] == t.size - 1
        got_err = max(got_err, np.abs(np.interp(times, times[idx], data["values"][k]) - w[:, names.index(n)]).max())
    assert got_err <= tol + 1e-6 and rb.max_error == pytest.approx(got_err, abs=1e-6)
    assert rb.keys == sum(len(f) for f in data["frames"]) < 0.5 * rb.full_keys


def test_cli_reports_sizes_and_errors_and_keeps_the_curves_complete(tmp_path):
    from winded.export.curves import read_csv
    from winded.export.gltf import read_glb_weights

    out = tmp_path / "o"
    r = subprocess.run([sys.executable, "-m", "winded", "animate", str(CLIP_PER_CONVENTION["cmu_iclone"]), "--loop", "2",
                        "--fps", "30", "--format", "csv,glb,blender", "--key-tolerance", "0.004", "-o", str(out)],
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    lines = {l.split()[1]: l for l in r.stdout.splitlines() if l.startswith("wrote ")}
    glb_line, blender_line = lines[str(out / "winded.glb")], lines[str(out / "winded.blender.py")]
    assert "MB" in glb_line or "kB" in glb_line
    for line in (glb_line, blender_line):
        assert "keys" in line and "max error 0.00" in line and "tolerance 0.004" in line
    assert "keys" not in lines[str(out / "winded.csv")]
    csv_t = read_csv(out / "winded.csv")
    _, key_t, _ = read_glb_weights(out / "winded.glb")
    assert key_t.size < csv_t.time_s.size  # the glb is reduced, the CSV has every frame
    assert np.allclose(np.diff(csv_t.time_s), 1 / 30, atol=1e-6)
    bad = subprocess.run([sys.executable, "-m", "winded", "animate", str(CLIP_PER_CONVENTION["cmu_iclone"]),
                          "--key-tolerance", "-1", "-o", str(tmp_path / "x")], capture_output=True, text=True, timeout=120)
    assert bad.returncode == 2 and "--key-tolerance" in bad.stderr and not (tmp_path / "x").exists()
