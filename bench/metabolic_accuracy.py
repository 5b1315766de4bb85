"""Oxygen uptake, breathing rate and ventilation of winded against breath-by-breath measurements.

    python bench/metabolic_accuracy.py PATH... [--age 22 --sex male --height 1.80 --mass 66 [--vo2max V]]
                                       [--hr PATH=HR.csv|.tcx|.fit] [--plot PNG]
    python bench/metabolic_accuracy.py            # the shared data (../shared/data/metabolic)
    WINDED_SRC=/tmp/old/src python bench/metabolic_accuracy.py   # score an older winded's src/

PATH: a breath-by-breath CSV with `time_s`, `vo2_ml_min` or `vo2_ml_kg_min`, `rr_per_min`, and
optionally `ve_l_min`, `heart_rate_bpm`, `speed_km_h`, `grade_pct`, `power_w`, `rest` (1 where the
person rests: 1 MET whatever the ergometer formula says for 0 W); or a cart's own
export: COSMED Excel (.xlsx), Cortex MetaLyzer Excel XML (.xml), Vyntus text (.txt)
(bench/metabolic_carts.py).  The person comes from what the file says (the COSMED and Cortex
headers; Vyntus only the mass), then `PATH.person.toml` (age_years, sex, height_m, mass_kg[,
training_level]) beside the file, then the flags.  `--hr PATH=HR` joins a separate heart-rate
recording (CSV, TCX or FIT through winded's own reader, its own clock) to PATH, aligned by the
lag that maximises the correlation of its HR with the HR the heart model predicts from the
treadmill work: the work is an outside clock, so the physiological HR-VO2 lag we score is not
absorbed by the alignment.

Three drives per file, where the file allows: (a) measured HR with the work (what a watch and a
treadmill give), the person's HRmax/HRrest/VO2max calibrated from the HR and the work only
(`winded.physiology.calibrate`), never from the gas exchange; (c) measured HR only (no speed or
power: VO2 from the HR-inferred demand), HRmax/HRrest from the recording, VO2max the chart's;
(b) work only (speed/power), the person's chart values.  Scores on a 5-s grid after a centred
rolling median of the measurement over 15 breaths (fewer in short files: at most 1/20 of the
breaths, so a 13-breath test is not flattened); a cart's time-averaged export (COSMED 10-s,
Vyntus 1-min rows) is scored on its own rows against the model averaged over each row's interval:
  VO2 RMSE ml/kg/min and % of (measured peak - 3.5); breathing rate RMSE /min and % of the
  measured range (peak - lowest); ventilation RMSE l/min and % of measured peak; lag (s) of the
  modelled curve behind the measured one (cross-correlation of the first differences, +-60 s;
  '-' below 20 grid points).
Recovery, at every horizon the data allow (RECOVERY_AT_S, each needing a rest at least that
long after an effort bout of >= 60 s): VO2 measured (the median of the breaths within 5 s of the
horizon inside the rest: a centred median across the next bout's start would mix effort in) vs
modelled, % off, and the share of the end-of-effort excess (VO2 - 3.5) still left, which scores
the off-kinetics apart from the level.  Where the HR recording continues past the gas exchange
(the ramp's watch ran on after exhaustion), the heart's recovery is scored too: HR at +30/+60 s
measured vs drive (b)'s, with the work taken as rest after the last breath (the runner stepped
off: HR falls 15-20 bpm in 30 s), and the VO2 the HR drives predict there printed unscored.
Baselines (after each HR drive, same person values): VO2 from %VO2R = %HRR (Swain & Leutholtz
1997); breathing rate as the least-squares straight line on NHR fitted on the file itself (an
in-sample fit: an optimistic baseline).
"""
from __future__ import annotations

import argparse
import os
import sys
import tomllib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, os.environ.get("WINDED_SRC") or str(REPO / "src"))  # WINDED_SRC: score another tree
sys.path.insert(0, str(REPO / "bench"))

from conditions import run, verdict  # noqa: E402
from metabolic_carts import READERS, averaged_interval_s, fail  # noqa: E402
from winded.errors import InputError  # noqa: E402
from winded.physiology.person import VO2_REST_ML_KG_MIN, Person  # noqa: E402
from winded.physiology.recordings import load_hr_recording  # noqa: E402
from winded.physiology.simulate import simulate  # noqa: E402
from winded.physiology.work import mets_from_cycling_power, mets_from_running_speed  # noqa: E402

DATA = REPO.parent / "shared" / "data" / "metabolic"
ZAN = [DATA / "zan_ramp.breaths.csv", DATA / "zan_gxt.breaths.csv"]
CARTS = [DATA / "cortex_test.xml", DATA / "cosmed_test.xlsx", DATA / "vyntus_test.txt"]
DEFAULT = ZAN + CARTS
DEFAULT_HR = {DATA / "zan_ramp.breaths.csv": DATA / "hr_ramp.tcx"}  # the watch's original file
# The ZAN files' person (SOURCES.md: male, 180 cm, 66 kg, 22 years on the test day); the ZAN
# export's [person] header says the same (geschlecht=M, groesse=180, gewicht=66).
DEFAULT_PERSON = dict(age_years=22.0, sex="male", height_m=1.80, mass_kg=66.0)
ASSUMED = {DATA / "vyntus_test.txt": dict(age_years=35.0, sex="unspecified", height_m=1.79)}
"""The Vyntus export holds no age, sex or height (spiro recovers only the mass): in the default
run they are assumed, the mean of the shared set's other people (22, 38, 45 years; 1.78-1.80 m)
and 'unspecified' sex, and printed as assumed.  The row's level rests on that assumption."""
GRID_S = 5.0
MEDIAN_BREATHS = 15
RECOVERY_AT_S = (15.0, 25.0, 30.0, 60.0, 120.0)
HR_RECOVERY_AT_S = (30.0, 60.0, 120.0)
RECOVERY_WINDOW_S = 5.0
BOUT_MIN_S = 60.0
"""An effort bout: work above rest for at least this long (shorter blips are not efforts)."""
BASE = "    baseline of {}: %VO2R=%HRR / RR line on NHR"


@dataclass
class Breaths:
    path: Path
    t: np.ndarray
    vo2_kg: np.ndarray
    rr: np.ndarray
    ve: np.ndarray | None
    hr_t: np.ndarray | None
    hr: np.ndarray | None
    mets: np.ndarray | None
    hr_lag_s: float | None = None
    interval_s: float | None = None
    """A cart's averaging interval (s) for time-averaged rows; None breath by breath."""


def read_csv(path: Path) -> dict[str, np.ndarray]:
    try:
        lines = path.read_text().splitlines()
    except OSError as e:
        fail(f"{path}: cannot read ({e.strerror})")
    if not lines:
        fail(f"{path}: empty file, expected a CSV header")
    head = [h.strip() for h in lines[0].split(",")]
    cols: dict[str, list[float]] = {h: [] for h in head}
    for i, line in enumerate(lines[1:], start=2):
        if not line.strip():
            continue
        cells = line.split(",")
        if len(cells) != len(head):
            fail(f"{path}:{i}: {len(cells)} fields, expected {len(head)} ({','.join(head)})")
        for h, c in zip(head, cells):
            c = c.strip()
            try:
                cols[h].append(float(c) if c else float("nan"))
            except ValueError:
                fail(f"{path}:{i}: field {h!r} is {c!r}, expected a number")
    return {h: np.asarray(v) for h, v in cols.items()}


def read_any(path: Path) -> tuple[dict[str, np.ndarray], dict]:
    """(columns, what the file says of the person) for a CSV or a cart export (by suffix)."""
    if not path.exists():
        fail(f"{path}: no such file")
    reader = READERS.get(path.suffix.lower())
    return reader(path) if reader else (read_csv(path), {})


def person_for(path: Path, args, from_file: dict | None = None) -> Person:
    """File header, then the sidecar `PATH.person.toml`, then the flags (later wins)."""
    side = path.with_name(path.name + ".person.toml")
    values = dict(DEFAULT_PERSON) if path in ZAN else {}
    values.update(from_file or {})
    for k, v in ASSUMED.get(path, {}).items():
        values.setdefault(k, v)
    if side.exists():
        try:
            values.update(tomllib.loads(side.read_text()))
        except tomllib.TOMLDecodeError as e:
            fail(f"{side}: {e}")
    for k in ("age_years", "sex", "height_m", "mass_kg", "vo2max_ml_kg_min"):
        flag = getattr(args, k, None)
        if flag is not None:
            values[k] = flag
    missing = [k for k in ("age_years", "sex", "height_m", "mass_kg") if k not in values]
    if missing:
        fail(f"{path}: no person: write {side.name} or pass --{' --'.join(m.split('_')[0] for m in missing)}")
    return Person(**values)


def work_mets(cols, mass_kg):
    """METs of the work column (power first, else speed and grade); 1 MET where a cart's phase
    says rest (bench/metabolic_carts.py REST_PHASES)."""
    mets = None
    if "power_w" in cols and np.isfinite(cols["power_w"]).any():
        mets = mets_from_cycling_power(np.nan_to_num(cols["power_w"]), mass_kg)
    elif "speed_km_h" in cols and np.isfinite(cols["speed_km_h"]).any():
        grade = cols.get("grade_pct", np.zeros_like(cols["speed_km_h"]))
        mets = mets_from_running_speed(np.nan_to_num(cols["speed_km_h"]) / 3.6, np.nan_to_num(grade) / 100.0)
    if mets is not None and "rest" in cols:
        mets = np.where(cols["rest"] > 0, 1.0, mets)
    return mets


def load(path: Path, hr_path: Path | None, person: Person, cols: dict | None = None) -> Breaths:
    c = read_any(path)[0] if cols is None else cols
    for need in ("time_s", "rr_per_min"):
        if need not in c:
            fail(f"{path}: no column {need!r} (columns: {', '.join(c)})")
    if "vo2_ml_kg_min" in c:
        vo2 = c["vo2_ml_kg_min"]
    elif "vo2_ml_min" in c:
        vo2 = c["vo2_ml_min"] / person.mass_kg
    else:
        fail(f"{path}: no column 'vo2_ml_min' or 'vo2_ml_kg_min'")
    t = c["time_s"]
    if np.any(~np.isfinite(t)) or np.any(np.diff(t) <= 0):
        fail(f"{path}: time_s must be finite and strictly increasing")
    mets = work_mets(c, person.mass_kg)
    hr_t = hr = None
    b = Breaths(path, t, vo2, c["rr_per_min"], c.get("ve_l_min"), None, None, mets, interval_s=averaged_interval_s(t))
    if "heart_rate_bpm" in c and np.isfinite(c["heart_rate_bpm"]).sum() >= 3 and np.nanmax(c["heart_rate_bpm"]) > 0:
        b.hr_t, b.hr = t, np.where(c["heart_rate_bpm"] > 0, c["heart_rate_bpm"], np.nan)
        if b.interval_s:  # a row's mean HR belongs mid-interval; 1-s samples between (longer gaps are not bridged)
            lo, hi = row_bounds(b)
            ok = np.isfinite(b.hr)
            b.hr_t = np.arange(0.5 * (lo + hi)[ok][0], 0.5 * (lo + hi)[ok][-1] + 0.5, 1.0)
            b.hr = np.interp(b.hr_t, 0.5 * (lo + hi)[ok], b.hr[ok])
    if hr_path is not None:
        try:
            rec = load_hr_recording(hr_path)
        except InputError as e:
            fail(str(e))
        if mets is None:
            fail(f"{path}: a separate HR file needs the work (speed/power) to align it")
        b.hr_lag_s = align_hr(rec.time_s, rec.hr_bpm, t, mets, person)
        b.hr_t, b.hr = rec.time_s - b.hr_lag_s, rec.hr_bpm
    return b


def align_hr(hr_t, hr, t, mets, person: Person) -> float:
    """Offset (s) of the HR clock: HR time = breath time + offset.  The HR the heart model
    predicts from the work (its kinetics fitted on other recordings, heart_accuracy.py) is
    correlated with the recorded HR at every whole-second offset; the best is taken."""
    grid = np.arange(t[0], t[-1], 1.0)
    model = simulate(None, grid, person, mets=np.interp(grid, t, mets)).nhr
    best, best_r = 0.0, -2.0
    ok = np.isfinite(hr)
    for off in np.arange(-(hr_t[-1] - hr_t[0]), hr_t[-1] - hr_t[0], 1.0):
        g = grid + off
        inside = (g >= hr_t[ok][0]) & (g <= hr_t[ok][-1])
        if inside.sum() < 0.8 * grid.size:
            continue
        r = np.corrcoef(np.interp(g[inside], hr_t[ok], hr[ok]), model[inside])[0, 1]
        if r > best_r:
            best, best_r = float(off), r
    return best


def median_window(n_breaths: int) -> int:
    """MEDIAN_BREATHS, or 1/20 of a short file's breaths (odd, >= 1)."""
    n = max(1, min(MEDIAN_BREATHS, n_breaths // 20))
    return n if n % 2 else n - 1 if n > 1 else 1


def rolling_median(x, n=MEDIAN_BREATHS):
    from numpy.lib.stride_tricks import sliding_window_view

    if n <= 1:
        return np.asarray(x, dtype=float)
    h = n // 2
    xp = np.pad(np.asarray(x, dtype=float), h, mode="edge")
    return np.nanmedian(sliding_window_view(xp, n), axis=1)


def bouts(t, mets):
    """(end time of each effort bout, rest length after it) from the work column."""
    moving = mets > 1.5
    edges = np.flatnonzero(np.diff(moving.astype(int)))
    out = []
    start = t[0] if moving[0] else None
    for e in edges:
        if moving[e + 1]:
            start = t[e + 1]
        elif start is not None:
            end = t[e]
            nxt = t[edges[edges > e][0] + 1] if (edges > e).any() else t[-1]
            if end - start >= BOUT_MIN_S:
                out.append((float(end), float(nxt - end)))
            start = None
    if start is not None and t[-1] - start >= BOUT_MIN_S:
        out.append((float(t[-1]), 0.0))
    return out


def rmse(a, b):
    ok = np.isfinite(a) & np.isfinite(b)
    return float(np.sqrt(np.mean((a[ok] - b[ok]) ** 2)))


def lag_s(model, meas, step_s=GRID_S):
    """Seconds the model trails the measurement: argmax of the cross-correlation of the first
    differences over +-60 s on the grid (positive = model late); None on fewer than 20 points."""
    if model.size < 20:
        return None
    dm, dz = np.diff(model), np.diff(meas)
    best, best_r = 0, -2.0
    k = int(60 / step_s)
    for s in range(-k, k + 1):
        a = dm[max(s, 0):len(dm) + min(s, 0)]
        b = dz[max(-s, 0):len(dz) + min(-s, 0)]
        if a.size > 10 and np.std(a) > 0 and np.std(b) > 0:
            r = np.corrcoef(a, b)[0, 1]
            if r > best_r:
                best, best_r = s, r
    return best * step_s


def timeline(b: Breaths):
    """(fine 1-s times of the simulation, scoring times).  The simulation starts at the first
    row's interval for averaged rows (the cart's first average began there) and runs on to the
    HR recording's end where it outlasts the gas exchange (recovery of the heart)."""
    t0 = max(0.0, b.t[0] - b.interval_s) if b.interval_s else b.t[0]
    t1 = b.t[-1] if b.hr is None else max(b.t[-1], float(np.nanmax(b.hr_t[np.isfinite(b.hr)])))
    fine = np.arange(t0, t1 + 0.5, 1.0)
    grid = b.t.copy() if b.interval_s else np.arange(np.ceil(b.t[0] / GRID_S) * GRID_S, b.t[-1], GRID_S)
    return fine, grid


def row_bounds(b: Breaths):
    """(start, end) of each time-averaged row's interval: from the row before (the first: one
    interval back, not before 0)."""
    return np.maximum(np.r_[b.t[0] - b.interval_s, b.t[:-1]], 0.0), b.t


def sample(b: Breaths, fine, y, grid):
    """The model on the scoring times: interpolated, or averaged over each row's interval
    (NaN where less than half of the interval has values)."""
    if not b.interval_s:
        return np.interp(grid, fine, y)
    ok = np.isfinite(y).astype(float)
    yz = np.where(ok > 0, y, 0.0)
    c = np.concatenate([[0.0], np.cumsum(0.5 * (yz[1:] + yz[:-1]) * np.diff(fine))])
    k = np.concatenate([[0.0], np.cumsum(0.5 * (ok[1:] + ok[:-1]) * np.diff(fine))])
    lo, hi = row_bounds(b)
    lo = np.maximum(lo, fine[0])
    cover = np.interp(hi, fine, k) - np.interp(lo, fine, k)
    return np.where(cover >= 0.5 * np.maximum(hi - lo, 1e-9),
                    (np.interp(hi, fine, c) - np.interp(lo, fine, c)) / np.maximum(cover, 1e-9), np.nan)


def drives(b: Breaths, person: Person):
    """{name: (vo2, rr, ve on the 1-s timeline, hr_bpm, nhr measured (NaN outside) or None, person)}
    and the timeline."""
    try:
        from winded.physiology.calibrate import calibrate_person
    except ImportError:  # winded before the calibration (PYTHONPATH=<old src>: the docs' "before"): fit-heart's rule
        import dataclasses

        def calibrate_person(p, t, hr, *_):
            return dataclasses.replace(p, hr_max_bpm=max(p.hr_max(), float(np.nanmax(hr))))
    import inspect

    hr_only = {"work_known": False} if "work_known" in inspect.signature(simulate).parameters else {}
    fine, _ = timeline(b)
    out = {}
    w = None
    if b.mets is not None:  # after the last row the person is at rest (a stopped treadmill)
        w = np.where(fine <= b.t[-1], np.interp(fine, b.t, b.mets), 1.0)
    keys = ("vo2_ml_kg_min", "respiration_rate_bpm", "ventilation_l_min", "hr_bpm")
    if b.hr is not None:
        ok = np.isfinite(b.hr)
        rec = (b.hr_t[ok], b.hr[ok])
        cov = np.interp(fine, rec[0], np.ones(ok.sum()), left=np.nan, right=np.nan)
        if w is not None:
            cal = calibrate_person(person, rec[0], rec[1], fine, w)
            ph = simulate(None, fine, cal, mets=w, recording=rec)
            out["(a) measured HR + work"] = (*(getattr(ph, k) for k in keys), ph.nhr * cov, cal)
        cal = calibrate_person(person, rec[0], rec[1])
        ph = simulate(None, fine, cal, mets=np.ones_like(fine), recording=rec, **hr_only)
        out["(c) measured HR only"] = (*(getattr(ph, k) for k in keys), ph.nhr * cov, cal)
    if w is not None:
        pw = simulate(None, fine, person, mets=w)
        out["(b) work only"] = (*(getattr(pw, k) for k in keys), None, person)
    return out, fine


def _near(t, y, at, lo, hi):
    """Median of the samples within RECOVERY_WINDOW_S of `at`, inside [lo, hi] (NaN if none)."""
    sel = (t >= max(at - RECOVERY_WINDOW_S, lo)) & (t <= min(at + RECOVERY_WINDOW_S, hi)) & np.isfinite(y)
    return float(np.median(y[sel])) if sel.any() else float("nan")


def recovery(b: Breaths, fine, rows):
    """VO2 recovery after each effort bout at every horizon the rests allow:
    {dt: (n, measured mean, {row: (model mean, mean % off, excess left model, excess left measured,
    mean % off at the end of the effort)})}: the last splits the level's error from the kinetics'."""
    ends = [] if b.mets is None else bouts(b.t, b.mets)
    out = {}
    for dt in RECOVERY_AT_S:
        use = [(e, r) for e, r in ends if r >= dt]
        if not use:
            continue
        meas = np.array([_near(b.t, b.vo2_kg, e + dt, e, e + r) for e, r in use])
        meas0 = np.array([_near(b.t, b.vo2_kg, e - RECOVERY_WINDOW_S, e - 2 * RECOVERY_WINDOW_S, e) for e, _ in use])
        res = {}
        for name, vo2 in rows:
            m = np.interp([e + dt for e, _ in use], fine, vo2)
            m0 = np.interp([e for e, _ in use], fine, vo2)
            res[name] = (float(np.mean(m)), float(100 * np.mean(np.abs(m - meas) / meas)),
                         float(np.mean((m - VO2_REST_ML_KG_MIN) / (m0 - VO2_REST_ML_KG_MIN))),
                         float(np.mean((meas - VO2_REST_ML_KG_MIN) / (meas0 - VO2_REST_ML_KG_MIN))),
                         float(100 * np.mean(np.abs(m0 - meas0) / meas0)))
        out[dt] = (len(use), float(np.mean(meas)), res)
    return out


def heart_recovery(b: Breaths, fine, drv):
    """Where the HR recording outlasts the gas exchange after the last bout: {dt: (measured HR,
    {drive: (HR, VO2)})} at HR_RECOVERY_AT_S after the last breath (HR scored for drive (b), the
    HR drives' VO2 unscored: nothing measured it)."""
    if b.hr is None or b.mets is None:
        return {}
    ends = bouts(b.t, b.mets)
    if not ends or ends[-1][1] > 0:
        return {}
    e = ends[-1][0]
    ok = np.isfinite(b.hr)
    out = {}
    for dt in HR_RECOVERY_AT_S:
        if b.hr_t[ok][-1] < e + dt:
            continue
        hr = _near(b.hr_t[ok], b.hr[ok], e + dt, e, np.inf)
        out[dt] = (hr, {name: (float(np.interp(e + dt, fine, v[3])), float(np.interp(e + dt, fine, v[0])))
                        for name, v in drv.items()})
    return out


def evaluate(b: Breaths, person: Person, plot=None, assumed=()):
    drv, fine = drives(b, person)
    _, grid = timeline(b)
    n_med = median_window(b.t.size)
    smooth = (lambda x: x) if b.interval_s else (lambda x: np.interp(grid, b.t, rolling_median(x, n_med)))
    vo2_m, rr_m = smooth(b.vo2_kg), smooth(b.rr)
    ve_m = None if b.ve is None else smooth(b.ve)
    vo2_span = float(np.max(vo2_m) - VO2_REST_ML_KG_MIN)
    rr_span = float(np.ptp(rr_m))
    rows = []
    for name, (vo2, rr, ve, hr, nhr, used) in drv.items():
        rows.append((name, sample(b, fine, vo2, grid), sample(b, fine, rr, grid), sample(b, fine, ve, grid), used))
        if nhr is not None:
            n = sample(b, fine, nhr, grid)
            ok = np.isfinite(n)
            base_vo2 = np.where(ok, VO2_REST_ML_KG_MIN + n * (used.vo2max() - VO2_REST_ML_KG_MIN), np.nan)
            A = np.c_[np.ones(ok.sum()), n[ok]]
            coef = np.linalg.lstsq(A, rr_m[ok], rcond=None)[0]
            base_rr = np.where(ok, coef[0] + coef[1] * np.nan_to_num(n), np.nan)
            rows.append((BASE.format(name[:3]), base_vo2, base_rr, None, used))
    ends = [] if b.mets is None else bouts(b.t, b.mets)
    kind = (f"{b.interval_s:.0f}-s averages" if b.interval_s else f"{b.t.size} breaths, {n_med}-breath median")
    print(f"\n{b.path.name}: {kind}, {b.t[0]:.0f}-{b.t[-1]:.0f} s; measured VO2 peak "
          f"{vo2_m.max():.1f} ml/kg/min, RR {rr_m.min():.1f}-{rr_m.max():.1f}/min"
          + ("" if ve_m is None else f", VE peak {ve_m.max():.0f} l/min")
          + ("" if b.hr is None else f", HR {np.nanmin(b.hr):.0f}-{np.nanmax(b.hr):.0f}")
          + ("" if b.hr_lag_s is None else f"; HR file aligned at offset {b.hr_lag_s:+.0f} s")
          + f"; {len(ends)} effort bouts")
    print(f"  person: {person.sex}, {person.age_years:g} y, {person.height_m:.2f} m, {person.mass_kg:g} kg"
          + (f" ({', '.join(assumed)} assumed: not in the file)" if assumed else ""))
    print(f"  {'drive':48s} {'VO2 RMSE':>16s} {'RR RMSE':>15s} {'VE RMSE':>15s} {'lag VO2/RR':>10s}")
    results = {}
    for name, vo2, rr, ve, used in rows:
        e_vo2, e_rr = rmse(vo2, vo2_m), rmse(rr, rr_m)
        e_ve = None if (ve is None or ve_m is None) else rmse(ve, ve_m)
        ok = np.isfinite(vo2)
        step = float(np.median(np.diff(grid))) if grid.size > 1 else GRID_S
        la, lr = lag_s(vo2[ok], vo2_m[ok], step), lag_s(rr[ok], rr_m[ok], step)
        lags = "-" if la is None else f"{la:+.0f}/{lr:+.0f}"
        results[name] = (100 * e_vo2 / vo2_span, 100 * e_rr / rr_span)
        print(f"  {name:48s} {e_vo2:5.1f} ({100 * e_vo2 / vo2_span:4.1f} %)  {e_rr:5.1f} ({100 * e_rr / rr_span:4.1f} %)  "
              + ("      -        " if e_ve is None else f"{e_ve:5.1f} ({100 * e_ve / ve_m.max():4.1f} %)")
              + f" {lags:>10s}")
        if name.startswith(("(a)", "(c)")):
            print(f"  {'':48s} person: HRrest {used.hr_rest():.0f}, HRmax {used.hr_max():.0f} bpm, VO2max {used.vo2max():.1f} "
                  f"ml/kg/min ({'from HR and work' if name.startswith('(a)') else 'HR extremes; VO2max the chart or --vo2max'})")
    rec = recovery(b, fine, [(name, v[0]) for name, v in drv.items()])
    results["recovery"] = rec
    if rec:
        print("  recovery VO2 after the effort bouts (measured: median of the breaths within 5 s of the horizon, inside the rest;"
              " 'left': share of the end-of-effort excess over 3.5 still there, model vs measured):")
        for dt, (n, meas, res) in rec.items():
            print(f"    +{dt:.0f} s, {n} rests: measured {meas:.1f}; " + "; ".join(
                f"{name} {m:.1f} ({off:.0f} % off, left {left:.2f} vs {left_m:.2f}; at the effort's end {off0:.0f} % off)"
                for name, (m, off, left, left_m, off0) in res.items()))
    else:
        print("  recovery VO2: no rest after an effort bout in this file")
    hrec = heart_recovery(b, fine, drv)
    results["heart recovery"] = hrec
    for dt, (hr, res) in hrec.items():
        print(f"    after the last breath +{dt:.0f} s (HR only recorded): HR measured {hr:.0f}, (b) work only "
              f"{res['(b) work only'][0]:.0f} bpm ({100 * abs(res['(b) work only'][0] - hr) / hr:.0f} % off); VO2 predicted, "
              "not measured: " + ", ".join(f"{k[:3]} {v[1]:.1f}" for k, v in res.items()))
    if plot is not None:
        plot.append((b.path.name, grid, vo2_m, rr_m, ve_m, rows))
    return results


def draw(path, panels):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(3, len(panels), figsize=(5 * len(panels), 9), squeeze=False)
    for j, (name, grid, vo2_m, rr_m, ve_m, rows) in enumerate(panels):
        for i, (label, meas, k) in enumerate((("VO2 ml/kg/min", vo2_m, 1), ("breaths/min", rr_m, 2), ("VE l/min", ve_m, 3))):
            ax = axes[i][j]
            if meas is not None:
                ax.plot(grid, meas, "k", lw=2, marker="o" if grid.size < 30 else None, ms=3, label="measured")
            for r in rows:
                if r[k] is not None:  # one colour per drive in every panel
                    ci = ("(a)", "(c)", "(b)").index(r[0][:3]) if r[0][:3] in ("(a)", "(c)", "(b)") else 3 + ("(c)" in r[0])
                    ax.plot(grid, r[k], lw=1, color=f"C{ci}", ls="--" if "baseline" in r[0] else "-", label=r[0].strip())
            ax.set_ylabel(label)
            if i == 0:
                ax.set_title(name)
            if i == 2:
                ax.set_xlabel("s")
        axes[0][j].legend(fontsize=6)
    fig.tight_layout()
    fig.savefig(path, dpi=70)
    print(f"plot: {path}")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("paths", nargs="*", type=Path)
    ap.add_argument("--age", dest="age_years", type=float)
    ap.add_argument("--sex", choices=("female", "male", "unspecified"))
    ap.add_argument("--height", dest="height_m", type=float, help="m")
    ap.add_argument("--mass", dest="mass_kg", type=float, help="kg")
    ap.add_argument("--vo2max", dest="vo2max_ml_kg_min", type=float,
                    help="ml/kg/min: replaces the chart's (a diagnostic: from the gas exchange it is not a score)")
    ap.add_argument("--hr", action="append", default=[], metavar="PATH=HR")
    ap.add_argument("--plot", type=Path)
    args = ap.parse_args()
    paths = args.paths or DEFAULT
    hr_files = dict(DEFAULT_HR) if not args.paths else {}
    for spec in args.hr:
        if "=" not in spec:
            fail(f"--hr {spec}: expected PATH=HR.csv")
        a, h = spec.split("=", 1)
        hr_files[Path(a)] = Path(h)
    panels = [] if args.plot else None
    goals, recov = [], []
    for p in paths:
        cols, from_file = read_any(p)
        person = person_for(p, args, from_file)
        assumed = [k for k in ASSUMED.get(p, {}) if k not in from_file and getattr(args, k, None) is None]
        res = evaluate(load(p, hr_files.get(p), person, cols), person, panels, assumed)
        for k in ("(a) measured HR + work", "(c) measured HR only"):
            if k in res:
                goals.append((p.name, k, *res[k], *res[BASE.format(k[:3])]))
        for dt, (n, _, r) in res["recovery"].items():
            recov.append((p.name, dt, n, r))
    for name, drive, vo2, rr, bv, br in goals:
        print(f"goal {name} {drive[:3]}: VO2 {vo2:.1f} % <= 10 % and < baseline {bv:.1f} %: {verdict(vo2 <= 10 and vo2 < bv)}; "
              f"RR {rr:.1f} % <= 12 % and < baseline {br:.1f} %: {verdict(rr <= 12 and rr < br)}")
    at60 = [x for x in recov if x[1] >= 60]
    if at60:
        for name, dt, n, r in at60:
            print(f"goal {name} recovery +{dt:.0f} s: " + "; ".join(f"{k[:3]} {v[1]:.0f} % off: {verdict(v[1] <= 15)}" for k, v in r.items()))
    else:
        near = max(recov, key=lambda x: x[1]) if recov else None
        print("goal recovery VO2 within 15 % at +60 s: not scorable (no file has gas exchange 60 s after an effort)"
              + ("" if near is None else f"; the longest horizon, +{near[1]:.0f} s on {near[0]} ({near[2]} rests): "
                 + "; ".join(f"{k[:3]} {v[1]:.0f} % off" for k, v in near[3].items())))
    if panels:
        draw(args.plot, panels)


if __name__ == "__main__":
    run(main)
