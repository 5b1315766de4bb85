"""Oxygen uptake, breathing rate and ventilation of winded against breath-by-breath measurements.

    python bench/metabolic_accuracy.py PATH... [--age 22 --sex male --height 1.80 --mass 66]
                                       [--hr PATH=HR.csv] [--plot PNG]
    python bench/metabolic_accuracy.py            # the shared data (../shared/data/metabolic)

PATH: a breath-by-breath CSV with `time_s`, `vo2_ml_min` or `vo2_ml_kg_min`, `rr_per_min`, and
optionally `ve_l_min`, `heart_rate_bpm`, `speed_km_h`, `grade_pct`, `power_w`.  The person comes
from `PATH.person.toml` (age_years, sex, height_m, mass_kg[, training_level]) beside the file,
else from the flags.  `--hr PATH=HR.csv` joins a separate heart-rate recording (`time_s`,
`heart_rate_bpm`, its own clock) to PATH, aligned by the lag that maximises the correlation of
its HR with the treadmill work (speed/power converted to METs): the work is an outside clock,
so the physiological HR-VO2 lag we score is not absorbed by the alignment.

Two drives per file: (a) measured HR (with the work where the file has it: that is what a watch
gives), the person's HRmax/HRrest/VO2max calibrated from the HR and the work only
(`winded.physiology.calibrate`), never from the gas exchange; (b) work only (speed/power), the
person's chart values.  Scores on a 5-s grid after a 15-breath centred rolling median of the
measurement:
  VO2 RMSE ml/kg/min and % of (measured peak - 3.5); breathing rate RMSE /min and % of the
  measured range (peak - lowest); ventilation RMSE l/min and % of measured peak; lag (s) of the
  modelled curve behind the measured one (cross-correlation of the first differences, +-60 s);
  VO2 at +30/+60/+120 s after each effort bout ends (work drops to rest for at least that long)
  against the measured value.
Baselines (drive (a) only, they need HR): VO2 from %VO2R = %HRR (Swain & Leutholtz 1997) with
the same person values; breathing rate as the least-squares straight line on NHR fitted on the
file itself (an in-sample fit: an optimistic baseline).
"""
from __future__ import annotations

import argparse
import sys
import tomllib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "src"))
sys.path.insert(0, str(REPO / "bench"))

from conditions import run, verdict  # noqa: E402
from winded.physiology.person import VO2_REST_ML_KG_MIN, Person  # noqa: E402
from winded.physiology.simulate import simulate  # noqa: E402
from winded.physiology.work import mets_from_cycling_power, mets_from_running_speed  # noqa: E402

DATA = REPO.parent / "shared" / "data" / "metabolic"
DEFAULT = [DATA / "zan_ramp.breaths.csv", DATA / "zan_gxt.breaths.csv"]
DEFAULT_HR = {DATA / "zan_ramp.breaths.csv": DATA / "hr_ramp.hr.csv"}
# The shared files' person (SOURCES.md: male, 180 cm, 66 kg, 22 years on the test day); the
# ZAN export's [person] header says the same (geschlecht=M, groesse=180, gewicht=66).
DEFAULT_PERSON = dict(age_years=22.0, sex="male", height_m=1.80, mass_kg=66.0)
GRID_S = 5.0
MEDIAN_BREATHS = 15
RECOVERY_AT_S = (30.0, 60.0, 120.0)
BOUT_MIN_S = 60.0
"""An effort bout: work above rest for at least this long (shorter blips are not efforts)."""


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


def fail(msg: str):
    print(msg, file=sys.stderr)
    raise SystemExit(2)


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


def person_for(path: Path, args) -> Person:
    side = path.with_name(path.name + ".person.toml")
    values = dict(DEFAULT_PERSON) if path in DEFAULT else {}
    if side.exists():
        try:
            values.update(tomllib.loads(side.read_text()))
        except tomllib.TOMLDecodeError as e:
            fail(f"{side}: {e}")
    for k in ("age_years", "sex", "height_m", "mass_kg"):
        flag = getattr(args, k)
        if flag is not None:
            values[k] = flag
    missing = [k for k in ("age_years", "sex", "height_m", "mass_kg") if k not in values]
    if missing:
        fail(f"{path}: no person: write {side.name} or pass --{' --'.join(m.split('_')[0] for m in missing)}")
    return Person(**values)


def work_mets(cols, mass_kg):
    if "power_w" in cols and np.isfinite(cols["power_w"]).any():
        return mets_from_cycling_power(np.nan_to_num(cols["power_w"]), mass_kg)
    if "speed_km_h" in cols:
        grade = cols.get("grade_pct", np.zeros_like(cols["speed_km_h"]))
        return mets_from_running_speed(np.nan_to_num(cols["speed_km_h"]) / 3.6, np.nan_to_num(grade) / 100.0)
    return None


def load(path: Path, hr_path: Path | None, person: Person) -> Breaths:
    c = read_csv(path)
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
    if "heart_rate_bpm" in c and np.isfinite(c["heart_rate_bpm"]).sum() > 10 and np.nanmax(c["heart_rate_bpm"]) > 0:
        hr_t, hr = t, np.where(c["heart_rate_bpm"] > 0, c["heart_rate_bpm"], np.nan)
    b = Breaths(path, t, vo2, c["rr_per_min"], c.get("ve_l_min"), hr_t, hr, mets)
    if hr_path is not None:
        h = read_csv(hr_path)
        if "time_s" not in h or "heart_rate_bpm" not in h:
            fail(f"{hr_path}: expected columns time_s, heart_rate_bpm")
        if mets is None:
            fail(f"{path}: a separate HR file needs the work (speed/power) to align it")
        b.hr_lag_s = align_hr(h["time_s"], h["heart_rate_bpm"], t, mets, person)
        b.hr_t, b.hr = h["time_s"] - b.hr_lag_s, h["heart_rate_bpm"]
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


def rolling_median(x, n=MEDIAN_BREATHS):
    from numpy.lib.stride_tricks import sliding_window_view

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


def lag_s(model, meas):
    """Seconds the model trails the measurement: argmax of the cross-correlation of the first
    differences over +-60 s on the 5-s grid (positive = model late)."""
    dm, dz = np.diff(model), np.diff(meas)
    best, best_r = 0, -2.0
    k = int(60 / GRID_S)
    for s in range(-k, k + 1):
        a = dm[max(s, 0):len(dm) + min(s, 0)]
        b = dz[max(-s, 0):len(dz) + min(-s, 0)]
        if a.size > 10 and np.std(a) > 0 and np.std(b) > 0:
            r = np.corrcoef(a, b)[0, 1]
            if r > best_r:
                best, best_r = s, r
    return best * GRID_S


def drives(b: Breaths, person: Person):
    """{name: (grid t, vo2, rr, ve, nhr measured or None, person used)}."""
    try:
        from winded.physiology.calibrate import calibrate_person
    except ImportError:  # before the calibration existed: the old fit-heart rule, HRmax = max(chart, recorded)
        import dataclasses

        def calibrate_person(p, t, hr, *_):
            return dataclasses.replace(p, hr_max_bpm=max(p.hr_max(), float(np.nanmax(hr))))
    grid = np.arange(np.ceil(b.t[0] / GRID_S) * GRID_S, b.t[-1], GRID_S)
    fine = np.arange(b.t[0], b.t[-1], 1.0)
    out = {}
    w = None if b.mets is None else np.interp(fine, b.t, b.mets)
    if b.hr is not None:
        ok = np.isfinite(b.hr)
        rec = (b.hr_t[ok], b.hr[ok])
        cal = calibrate_person(person, rec[0], rec[1], fine if w is not None else None, w)
        ph = simulate(None, fine, cal, mets=w if w is not None else np.ones_like(fine), recording=rec)
        nhr = np.interp(grid, fine, ph.nhr)
        meas_cov = (grid >= rec[0][0]) & (grid <= rec[0][-1])
        out["(a) measured HR" + (" + work" if w is not None else "")] = (
            grid, *(np.interp(grid, fine, getattr(ph, k)) for k in ("vo2_ml_kg_min", "respiration_rate_bpm", "ventilation_l_min")),
            np.where(meas_cov, nhr, np.nan), cal)
    if w is not None:
        pw = simulate(None, fine, person, mets=w)
        out["(b) work only"] = (grid, *(np.interp(grid, fine, getattr(pw, k)) for k in ("vo2_ml_kg_min", "respiration_rate_bpm", "ventilation_l_min")),
                                None, person)
    return out


def evaluate(b: Breaths, person: Person, plot=None):
    grid = np.arange(np.ceil(b.t[0] / GRID_S) * GRID_S, b.t[-1], GRID_S)
    vo2_m = np.interp(grid, b.t, rolling_median(b.vo2_kg))
    rr_m = np.interp(grid, b.t, rolling_median(b.rr))
    ve_m = None if b.ve is None else np.interp(grid, b.t, rolling_median(b.ve))
    vo2_span = float(np.max(vo2_m) - VO2_REST_ML_KG_MIN)
    rr_span = float(np.ptp(rr_m))
    rows = []
    ends = [] if b.mets is None else bouts(b.t, b.mets)

    def recov(vo2):
        cells = []
        for dt in RECOVERY_AT_S:
            pairs = [(np.interp(e + dt, grid, vo2), np.interp(e + dt, grid, vo2_m)) for e, rest in ends if rest >= dt]
            if not pairs:
                cells.append("n/a")
                continue
            m, z = np.array(pairs).T
            cells.append(f"{100 * np.mean(np.abs(m - z) / z):.0f}% ({np.mean(m):.1f}/{np.mean(z):.1f}, n={len(pairs)})")
        return cells

    for name, (g, vo2, rr, ve, nhr, used) in drives(b, person).items():
        rows.append((name, vo2, rr, ve, used))
        if nhr is not None:
            ok = np.isfinite(nhr)
            base_vo2 = np.where(ok, VO2_REST_ML_KG_MIN + nhr * (used.vo2max() - VO2_REST_ML_KG_MIN), np.nan)
            A = np.c_[np.ones(ok.sum()), nhr[ok]]
            coef = np.linalg.lstsq(A, rr_m[ok], rcond=None)[0]
            base_rr = np.where(ok, coef[0] + coef[1] * np.nan_to_num(nhr), np.nan)
            rows.append(("    baseline %VO2R=%HRR / RR line on NHR", base_vo2, base_rr, None, used))
    print(f"\n{b.path.name}: {b.t.size} breaths, {b.t[0]:.0f}-{b.t[-1]:.0f} s; measured VO2 peak "
          f"{vo2_m.max():.1f} ml/kg/min, RR {rr_m.min():.1f}-{rr_m.max():.1f}/min"
          + ("" if ve_m is None else f", VE peak {ve_m.max():.0f} l/min")
          + ("" if b.hr_lag_s is None else f"; HR file aligned at offset {b.hr_lag_s:+.0f} s")
          + f"; {len(ends)} effort bouts")
    print(f"  {'drive':44s} {'VO2 RMSE':>16s} {'RR RMSE':>15s} {'VE RMSE':>15s} {'lag VO2/RR':>10s}  "
          + "  ".join(f"VO2 +{int(d)} s" for d in RECOVERY_AT_S))
    results = {}
    for name, vo2, rr, ve, used in rows:
        e_vo2, e_rr = rmse(vo2, vo2_m), rmse(rr, rr_m)
        e_ve = None if (ve is None or ve_m is None) else rmse(ve, ve_m)
        ok = np.isfinite(vo2)
        lags = (f"{lag_s(vo2[ok], vo2_m[ok]):+.0f}/{lag_s(rr[ok], rr_m[ok]):+.0f}")
        results[name] = (100 * e_vo2 / vo2_span, 100 * e_rr / rr_span)
        print(f"  {name:44s} {e_vo2:5.1f} ({100 * e_vo2 / vo2_span:4.1f} %)  {e_rr:5.1f} ({100 * e_rr / rr_span:4.1f} %)  "
              + ("      -        " if e_ve is None else f"{e_ve:5.1f} ({100 * e_ve / ve_m.max():4.1f} %)")
              + f" {lags:>10s}  " + "  ".join(f"{c:>10s}" for c in recov(vo2)))
        if name.startswith("(a)"):
            print(f"  {'':44s} person: HRrest {used.hr_rest():.0f}, HRmax {used.hr_max():.0f} bpm, VO2max {used.vo2max():.1f} ml/kg/min (from HR and work)")
    if plot is not None:
        plot.append((b.path.name, grid, vo2_m, rr_m, ve_m, rows))
    return results


def draw(path, panels):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(3, len(panels), figsize=(7 * len(panels), 9), squeeze=False)
    for j, (name, grid, vo2_m, rr_m, ve_m, rows) in enumerate(panels):
        for i, (label, meas, k) in enumerate((("VO2 ml/kg/min", vo2_m, 1), ("breaths/min", rr_m, 2), ("VE l/min", ve_m, 3))):
            ax = axes[i][j]
            if meas is not None:
                ax.plot(grid, meas, "k", lw=2, label="measured (15-breath median)")
            for ri, r in enumerate(rows):
                if r[k] is not None:  # one colour per drive in every panel
                    ax.plot(grid, r[k], lw=1, color=f"C{ri}", label=r[0].strip())
            ax.set_ylabel(label)
            if i == 0:
                ax.set_title(name)
            if i == 2:
                ax.set_xlabel("s")
        axes[0][j].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=80)
    print(f"plot: {path}")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("paths", nargs="*", type=Path)
    ap.add_argument("--age", dest="age_years", type=float)
    ap.add_argument("--sex", choices=("female", "male", "unspecified"))
    ap.add_argument("--height", dest="height_m", type=float, help="m")
    ap.add_argument("--mass", dest="mass_kg", type=float, help="kg")
    ap.add_argument("--hr", action="append", default=[], metavar="PATH=HR.csv")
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
    goals = []
    for p in paths:
        person = person_for(p, args)
        res = evaluate(load(p, hr_files.get(p), person), person, panels)
        a = [k for k in res if k.startswith("(a)")]
        if a:
            vo2, rr = res[a[0]]
            bv, br = res["    baseline %VO2R=%HRR / RR line on NHR"]
            goals.append((p.name, vo2, rr, bv, br))
    for name, vo2, rr, bv, br in goals:
        print(f"goal {name}: VO2 {vo2:.1f} % <= 10 % and < baseline {bv:.1f} %: {verdict(vo2 <= 10 and vo2 < bv)}; "
              f"RR {rr:.1f} % <= 12 % and < baseline {br:.1f} %: {verdict(rr <= 12 and rr < br)}")
    if panels:
        draw(args.plot, panels)


if __name__ == "__main__":
    run(main)
