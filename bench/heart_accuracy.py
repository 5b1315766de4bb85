"""Heart-rate accuracy of the heart models on recordings of work and heart rate.

    python bench/heart_accuracy.py [RECORDING ...] [--age 35 --sex male --mass 75 ...] [--plot PNG]
    python bench/heart_accuracy.py --clips      # mechanics of the shared clips -> METs, t_root
    python bench/heart_accuracy.py --timing     # simulate() cost, one minute at 60 fps
    python bench/heart_accuracy.py --step-scan  # the paper rule's step length, measured
    python bench/heart_accuracy.py --altimeter-lag  # barometric altitude delay, from coasting
    python bench/heart_accuracy.py --ceiling    # how high r can go on each recording's work input

For each recording (default: the shared FIT recordings with power or speed, and the Edge 500
export) the work input is converted to METs (winded.physiology.work.recording_mets) and the
heart rate to NHR with the person's HRrest/HRmax.  Person: what the file says (FIT
user_profile), else the command-line values, else the assumptions printed in the header
(age 35, male, 1.78 m, 75 kg, training level 5; HRmax/HRrest widened by the recording's extremes: with_recorded_extremes).

Scores: Pearson r and RMSE in % of the heart-rate reserve (NHR x 100), on a 2-s grid, dropouts
masked; per recording, then 'mean over recordings' (mean of the per-recording r and RMSE) and
'pooled (all samples)' (r and RMSE over all recordings' samples concatenated), and the same two
over the recordings with measured power only (ergometer power; the others' work is inferred
from GPS speed).  Models, each with three fitted constants:
  baseline   the recording's own mean NHR (r undefined)
  paper-TL   the paper's published laws at the training level (nothing fitted)
  paper-tree the paper's fitting: depth-1 tree on the change of NHR (t_root, c_inc, c_dec)
  paper-LS   the same three constants fitted by simulation least squares
  improved   VO2max, tau_on, tau_off fitted by simulation least squares
Per recording: constants fitted on that recording.  Leave-one-recording-out: the shared
constants (paper c_inc, c_dec; improved tau_on, tau_off) fitted on the other recordings, and
only the person's own constant (paper t_root; improved VO2max) set on the held-out one; the
'chart' variant sets nothing on it (paper laws at TL / improved with VO2max from Jackson).
"""
from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "src"))
sys.path.insert(0, str(Path(__file__).resolve().parent))
from conditions import run, verdict  # noqa: E402

from winded.physiology.fitting import GRID_S, MEASURED_SMOOTH_S, batch_simulate, fit_paper_tree, fit_simulation, prepare  # noqa: E402
from winded.physiology.person import Person, with_recorded_extremes  # noqa: E402
from winded.physiology.recordings import load_hr_recording  # noqa: E402
from winded.physiology.work import infer_sport, recording_mets  # noqa: E402

HEART = REPO.parent / "shared" / "data" / "heart"
DEFAULT = [HEART / "fit" / "sample-activity-indoor-trainer.fit", HEART / "fit" / "20170518-191602-1740899583.fit",
           HEART / "fit" / "2013-02-06-12-11-14.fit", HEART / "fit" / "activity-small-fenix2-run.fit",
           HEART / "fit" / "garmin-edge-500-activity-records.csv"]


def score(pred, s):
    v = s.valid
    e = pred[v] - s.nhr[v]
    r = float(np.corrcoef(pred[v], s.nhr[v])[0, 1]) if np.ptp(pred[v]) > 0 else float("nan")
    return r, float(100 * np.sqrt(np.mean(e ** 2))), e


def load(paths, args):
    series, notes = [], []
    for path in paths:
        rec = load_hr_recording(path)
        a = rec.athlete
        pick = lambda cli, key, default: cli if cli is not None else a.get(key, default)  # noqa: E731
        base = Person(age_years=pick(args.age, "age_years", 35.0), sex=pick(args.sex, "sex", "male"),
                      height_m=pick(args.height, "height_m", 1.78), mass_kg=pick(args.mass, "mass_kg", 75.0),
                      training_level=pick(args.training_level, "training_level", 5.0),
                      hr_rest_bpm=pick(args.hr_rest, "hr_rest_bpm", None), hr_max_bpm=args.hr_max)
        base = with_recorded_extremes(base, rec.hr_bpm)  # the one rule (winded.physiology.person)
        mets, how = recording_mets(rec, base.mass_kg, args.sport)
        has_power = rec.power_w is not None and bool(np.isfinite(rec.power_w).any())
        series.append(prepare(Path(path).name, rec.time_s, rec.hr_bpm, mets, base, measured_power=has_power))
        notes.append(f"  {Path(path).name}: {rec.duration_s / 60:.0f} min, {rec.dropouts()} HR dropouts; {how}; "
                     f"person {base.sex}, {base.age_years:.0f} y, {base.mass_kg:.1f} kg, TL {base.training_level:g}, "
                     f"HR {base.hr_rest():.0f}-{base.hr_max():.0f} bpm{' (file profile)' if a else ''}")
    return series, notes


def run_accuracy(args):
    paths = args.recordings or DEFAULT
    series, notes = load(paths, args)
    print("Recordings:")
    print("\n".join(notes))
    t0 = time.perf_counter()
    names = [s.name for s in series]
    per = {k: [] for k in ("baseline", "paper-TL", "paper-tree", "paper-LS", "improved")}
    fitted = {}
    for s in series:
        per["baseline"].append(score(np.full(s.nhr.shape, np.nanmean(s.nhr)), s))
        per["paper-TL"].append(score(batch_simulate([s], "paper", {})[0][0], s))
        tf = fit_paper_tree([s], smooth_s=MEASURED_SMOOTH_S)
        per["paper-tree"].append(score(batch_simulate([s], "paper", {"t_root": tf.t_root, "c_inc": tf.c_inc, "c_dec": tf.c_dec})[0][0], s))
        for model, key in (("paper", "paper-LS"), ("improved", "improved")):
            f = fit_simulation([s], model)
            fitted[(s.name, model)] = f
            per[key].append(score(batch_simulate([s], model, {k: v for k, v in f.items() if k != "rmse"})[0][0], s))
        fitted[(s.name, "tree")] = tf
    table("Per recording (each model's 3 constants fitted on that recording)", names, per, series)
    for s in series:
        tf, fp, fi = fitted[(s.name, "tree")], fitted[(s.name, "paper")], fitted[(s.name, "improved")]
        print(f"  {s.name}: tree t_root {tf.t_root:.2f} METs c_inc {tf.c_inc:.5f} c_dec {tf.c_dec:.5f} | "
              f"LS t_root {fp['t_root']:.2f} c_inc {fp['c_inc']:.5f} c_dec {fp['c_dec']:.5f} | "
              f"improved VO2max {fi['vo2max_ml_kg_min']:.1f} tau_on {fi['tau_on_s']:.0f} s tau_off {fi['tau_off_s']:.0f} s")

    loo = {k: [] for k in ("baseline", "paper-chart", "paper", "improved-chart", "improved")}
    loo_pred = {}
    for i, s in enumerate(series):
        others = [o for j, o in enumerate(series) if j != i]
        loo["baseline"].append(score(np.full(s.nhr.shape, np.nanmean(s.nhr)), s))
        for model, own, shared in (("paper", "t_root", ("c_inc", "c_dec")), ("improved", "vo2max_ml_kg_min", ("tau_on_s", "tau_off_s"))):
            g = fit_simulation(others, model, shared=shared, per_series=(own,))
            gv = {k: g[k] for k in shared}
            chart = batch_simulate([s], model, gv)[0][0]
            loo[f"{model}-chart"].append(score(chart, s))
            h = fit_simulation([s], model, shared=(own,), fixed=gv)
            pred = batch_simulate([s], model, dict(gv, **{own: h[own]}))[0][0]
            loo[model].append(score(pred, s))
            loo_pred[(s.name, model)] = pred
            print(f"  held out {s.name} [{model}]: shared {', '.join(f'{k} {v:.4g}' for k, v in gv.items())}; own {own} {h[own]:.4g}")
    table("Leave one recording out (shared constants from the others; 'chart' = nothing set on the held-out one)", names, loo, series)
    print(f"\nbench time {time.perf_counter() - t0:.0f} s")
    if args.plot is not None:
        plot_loo(args.plot, series, loo_pred, loo)
        print(f"wrote {args.plot}")
    return per, loo


def plot_loo(path, series, preds, scores):
    """One panel per recording: measured HR and the left-one-out predictions of both models."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    from matplotlib.figure import Figure

    from winded.export.atomic import atomic_path

    fig = Figure(figsize=(11, 2.1 * len(series) + 0.4), dpi=90)
    axes = fig.subplots(len(series), 1, squeeze=False)[:, 0]
    for i, (ax, s) in enumerate(zip(axes, series)):
        lo, hi = s.person.hr_rest(), s.person.hr_max()
        bpm = lambda n: lo + n * (hi - lo)  # noqa: E731
        minutes = s.time_s / 60.0
        ax.plot(minutes, bpm(s.nhr), color="black", lw=0.9, label="measured")
        for model, color, style in (("improved", "tab:red", "-"), ("paper", "tab:blue", "--")):
            r, rmse, _ = scores[model][i]
            ax.plot(minutes, bpm(preds[(s.name, model)]), color=color, ls=style, lw=0.9,
                    label=f"{model}: r {r:.3f}, RMSE {rmse:.1f} % HRR")
        kind = "power" if s.measured_power else "work from GPS speed"
        ax.set_title(f"{s.name} ({kind})", fontsize=9, loc="left")
        ax.set_ylabel("HR, bpm", fontsize=8)
        ax.tick_params(labelsize=7)
        ax.legend(fontsize=7, loc="lower right", ncol=3, frameon=False)
    axes[-1].set_xlabel("minutes", fontsize=8)
    fig.suptitle("Heart rate left-one-recording-out: shared constants from the other recordings, VO2max / t_root "
                 "set on each", fontsize=9)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png")


def table(title, names, results, series):
    """One row per recording, then two summary rows:
    'mean over recordings' = mean of the per-recording r and of the per-recording RMSE;
    'pooled (all samples)' = r and RMSE over the samples of all recordings concatenated."""
    print(f"\n{title}")
    keys = list(results)
    w = max(max(len(n) for n in names), 22) + 2
    print(" " * w + "".join(f"{k:>20s}" for k in keys))
    print(" " * w + "".join(f"{'r    RMSE%':>20s}" for _ in keys))
    for i, n in enumerate(names):
        row = "".join(f"{_fmt(results[k][i][0]):>13s}{results[k][i][1]:7.1f}" for k in keys)
        print(f"{n:<{w}s}{row}")
    for label, pick in (("", lambda s: True), ("with power: ", lambda s: s.measured_power)):
        idx = [i for i, s in enumerate(series) if pick(s)]
        if not idx or (label and len(idx) == len(series)):
            continue
        measured = np.concatenate([series[i].nhr[series[i].valid] for i in idx])
        mean_row, pooled_row = "", ""
        for k in keys:
            rs = [results[k][i][0] for i in idx if np.isfinite(results[k][i][0])]
            mean_row += f"{_fmt(np.mean(rs) if rs else float('nan')):>13s}{np.mean([results[k][i][1] for i in idx]):7.1f}"
            e = np.concatenate([results[k][i][2] for i in idx])
            pred = measured + e
            r_pool = float(np.corrcoef(pred, measured)[0, 1]) if np.ptp(pred) > 0 else float("nan")
            pooled_row += f"{_fmt(r_pool):>13s}{100 * np.sqrt(np.mean(e ** 2)):7.1f}"
        print(f"{label + 'mean over recordings':<{w}s}{mean_row}")
        print(f"{label + 'pooled (all samples)':<{w}s}{pooled_row}")


def _fmt(r):
    return "  -  " if not np.isfinite(r) else f"{r:.3f}"


def run_clips(args):
    import glob

    from winded.body import build_body
    from winded.humanoid import map_humanoid
    from winded.mechanics import compute_mechanics
    from winded.motion import synth
    from winded.motion.bvh import load_bvh
    from winded.physiology.heart import paper_coefficients
    from winded.physiology.simulate import simulate
    from winded.physiology.work import DEFAULT_EFFICIENCY, W_PER_KG_PER_MET, mets_from_mechanical, mets_from_running_speed

    person = Person(age_years=30, sex="male", training_level=5)
    t_root = float(paper_coefficients(person.training_level)[0])
    print(f"Clips: Winter segment power -> METs (ratio {DEFAULT_EFFICIENCY}); t_root(TL {person.training_level:g}) = {t_root:.2f} METs")
    print(f"{'clip':<22s}{'hip v m/s':>10s}{'P W/kg':>9s}{'METs':>7s}{'ACSM':>7s}{'ratio':>7s}  vs t_root")
    clips = [(Path(f).name, lambda f=f: load_bvh(f)) for f in sorted(glob.glob(str(REPO.parent / "shared/data/mocap/*/*.bvh")))]
    clips += [(f"synth {a}", lambda a=a: synth.clip(a, 20, fps=60)) for a in ("stand", "walk", "brisk_walk", "run", "sprint")]
    run_mech = None
    for name, make in clips:
        m = make()
        hm = map_humanoid(m.skeleton, source=name)
        mech = compute_mechanics(m, build_body(m, hm, mass_kg=70))
        hips = m.positions_m[:, hm.index["hips"]]
        v = float(np.median(np.linalg.norm(np.diff(hips[:, [0, 2]], axis=0), axis=1) / m.dt_s))
        p = float(np.median(mech.power_w_per_kg))
        mets = float(mets_from_mechanical(p))
        acsm = float(mets_from_running_speed(v))
        ratio = f"{p / ((acsm - 1) * W_PER_KG_PER_MET):7.2f}" if acsm > 1.05 else "      -"
        print(f"{name:<22s}{v:10.2f}{p:9.2f}{mets:7.1f}{acsm:7.1f}{ratio}  {'above' if mets > t_root else 'below'}")
        if name == "002_03.bvh":
            run_mech = mech
    if run_mech is not None:
        # steady running: loop the run clip for 20 minutes; compare with ACSM + Swain
        n = int(np.ceil(1200 / run_mech.duration_s))
        pw = np.tile(run_mech.power_w_per_kg, n)
        t = np.arange(pw.size) * run_mech.dt_s
        v_run = 3.04
        target = (float(mets_from_running_speed(v_run)) - 1) * 3.5 / (person.vo2max() - 3.5)
        print(f"\nSteady running (002_03 looped 20 min, person TL 5 male 30 y, VO2max {person.vo2max():.1f}): "
              f"ACSM {float(mets_from_running_speed(v_run)):.1f} METs + Swain -> NHR {target:.2f}")
        for model in ("paper", "improved"):
            ph = simulate(pw, t, person, model=model)
            at = [float(np.interp(x, t, ph.nhr)) for x in (120, 300, 600, 1200)]
            print(f"  {model:9s} NHR at 2/5/10/20 min: " + " ".join(f"{x:.2f}" for x in at))


def run_step_scan(args):
    """The paper's rule step length (and so its time scale) measured on the recordings: the
    published laws at the training level, c_inc and c_dec applied per step of length L."""
    from winded.physiology.heart import paper_coefficients

    series, notes = load(args.recordings or DEFAULT, args)
    print("Paper's rule with the published laws, one application per step of L seconds:")
    print(f"{'L, s':>6s}{'mean r':>9s}{'mean RMSE %':>13s}")
    for length in (0.25, 0.5, 1.0, 2.0, 4.0, 8.0):
        rs, es = [], []
        for s in series:
            tr, ci, cd = paper_coefficients(s.person.training_level)
            pred = batch_simulate([s], "paper", {"c_inc": float(ci) / length, "c_dec": float(cd) / length})[0][0]
            r, e, _ = score(pred, s)
            rs.append(r)
            es.append(e)
        print(f"{length:6.2f}{np.mean(rs):9.3f}{np.mean(es):13.1f}")


def run_altimeter_lag(args):
    """The altitude sensor's delay: grade from altitude at each lag vs the grade implied by the
    deceleration while coasting (winded.physiology.work.altimeter_lag_scan)."""
    from winded.physiology.work import altimeter_lag_scan

    for path in args.recordings or DEFAULT:
        scan = altimeter_lag_scan(load_hr_recording(path), (0, 2, 4, 6, 8, 9, 10, 11, 12, 15, 20))
        if not scan:
            print(f"{Path(path).name}: no coasting samples with speed, cadence and altitude")
            continue
        best = max(scan, key=scan.get)
        print(f"{Path(path).name}: r(lagged altitude grade, coasting grade) "
              + " ".join(f"{k:g} s {v:.3f}" for k, v in scan.items()) + f"; best {best:g} s")


def run_ceiling(args):
    """How high Pearson r can go on each recording's work input (the goal: r >= 0.93).

    1. 'model, best in-sample': the improved model with all three constants chosen on the
       recording itself to maximize r (grid VO2max x tau_on x tau_off), an upper end for the
       model on that input (left-one-out can only be lower, or equal by luck);
    2. road rides (speed, no power): the same, with the unknown road-load constants (rider mass,
       CdA) varied as well;
    3. learned maps from the same input: ridge regression and gradient boosting on the work
       input low-passed at 4-640 s (and its log), 5 contiguous blocks of the recording, each
       predicted from a model trained on the other four."""
    import itertools

    from scipy.signal import lfilter
    from sklearn.ensemble import HistGradientBoostingRegressor
    from sklearn.linear_model import Ridge

    paths = args.recordings or DEFAULT
    series, _ = load(paths, args)
    grid = {"vo2max_ml_kg_min": (30.0, 35.0, 40.0, 45.0, 50.0, 55.0, 60.0, 65.0, 70.0, 80.0),
            "tau_on_s": (8.0, 12.0, 16.0, 20.0, 28.0, 36.0, 50.0, 70.0, 100.0),
            "tau_off_s": (30.0, 45.0, 60.0, 75.0, 90.0, 110.0, 130.0, 160.0, 200.0)}
    combos = np.array(list(itertools.product(*grid.values())))
    values = {k: combos[:, i] for i, k in enumerate(grid)}

    def best_r(s):
        preds = batch_simulate([s], "improved", values)[0]
        rs = [score(pr, s)[0] for pr in preds]
        i = int(np.nanargmax(rs))
        return rs[i], combos[i]

    def learned_r(s, make):
        taus = (4, 10, 20, 40, 80, 160, 320, 640)
        cols = []
        for tau in taus:
            a = np.exp(-GRID_S / tau)
            cols.append(lfilter([1 - a], [1, -a], s.mets, zi=[a * s.mets[0]])[0])
        X = np.stack(cols, 1)
        X = np.c_[X, np.log(X[:, [2, 4, 6]])]
        v, K = s.valid, s.nhr.size
        block = np.minimum(np.arange(K) * 5 // K, 4)
        pred = np.full(K, np.nan)
        for b in range(5):
            train, test = v & (block != b), v & (block == b)
            pred[test] = make().fit(X[train], s.nhr[train]).predict(X[test])
        return float(np.corrcoef(pred[v], s.nhr[v])[0, 1])

    print("How high r can go on each recording's work input (goal r >= 0.93):")
    print(f"{'recording':<40s}{'model best in-sample':>22s}{'ridge (blocked CV)':>20s}{'boosting (blocked CV)':>23s}")
    bests = []
    for path, s in zip(paths, series):
        r, c = best_r(s)
        bests.append(r)
        ridge = learned_r(s, lambda: Ridge(1e-3))
        boost = learned_r(s, lambda: HistGradientBoostingRegressor(max_iter=200, learning_rate=0.05, max_leaf_nodes=15, random_state=0))
        print(f"{s.name:<40s}{r:10.3f} (VO2max {c[0]:.0f}, {c[1]:.0f}/{c[2]:.0f} s){ridge:12.3f}{boost:23.3f}", flush=True)
        rec = load_hr_recording(path)
        if s.measured_power or rec.speed_m_s is None or (args.sport or infer_sport(rec)) != "cycling":
            continue
        best = (-1.0, None)
        for mass, cda in itertools.product((60.0, 75.0, 90.0, 110.0), (0.20, 0.28, 0.35, 0.45)):
            mets, _ = recording_mets(rec, mass, "cycling", cda_m2=cda)
            r2, c2 = best_r(dataclasses.replace(s, mets=prepare(s.name, rec.time_s, rec.hr_bpm, mets, s.person).mets))
            best = max(best, (r2, (mass, cda, *c2)), key=lambda x: x[0])
        m, cda, *c2 = best[1]
        print(f"{'  + rider mass 60-110 kg, CdA 0.20-0.45':<40s}{best[0]:10.3f} ({m:.0f} kg, CdA {cda:.2f}, VO2max {c2[0]:.0f}, {c2[1]:.0f}/{c2[2]:.0f} s)", flush=True)
        bests[-1] = max(bests[-1], best[0])
    print(f"{'mean over recordings (model best)':<40s}{np.mean(bests):10.3f}")


def run_timing(args):
    from winded.physiology.simulate import simulate

    person = Person()
    t = np.arange(3600) / 60.0
    p = np.abs(np.sin(t)) * 10
    for model in ("improved", "paper"):
        simulate(p, t, person, model=model)
        times, cpus = [], []  # wall and CPU seconds: on a shared machine the wall mostly waits for a core
        for _ in range(20):
            t0, c0 = time.perf_counter(), time.process_time()
            simulate(p, t, person, model=model)
            times.append(time.perf_counter() - t0)
            cpus.append(time.process_time() - c0)
        print(f"simulate(), 1 min at 60 fps, {model}: CPU median {1000 * np.median(cpus):.1f} ms, min "
              f"{1000 * min(cpus):.1f} ms (goal < 50 ms: {verdict(np.median(cpus) < 0.05)}); "
              f"wall median {1000 * np.median(times):.1f} ms, min {1000 * min(times):.1f} ms")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("recordings", nargs="*", type=Path)
    ap.add_argument("--age", type=float)
    ap.add_argument("--sex", choices=("female", "male", "unspecified"))
    ap.add_argument("--height", type=float)
    ap.add_argument("--mass", type=float)
    ap.add_argument("--training-level", type=float)
    ap.add_argument("--hr-rest", type=float)
    ap.add_argument("--hr-max", type=float)
    ap.add_argument("--sport", choices=("cycling", "rowing", "running"))
    ap.add_argument("--clips", action="store_true")
    ap.add_argument("--timing", action="store_true")
    ap.add_argument("--step-scan", action="store_true", help="measure the paper rule's step length")
    ap.add_argument("--altimeter-lag", action="store_true", help="measure the altitude sensor's delay (road rides)")
    ap.add_argument("--ceiling", action="store_true", help="how high r can go on each recording's work input")
    ap.add_argument("--plot", type=Path, help="also write a PNG of the left-one-out predictions (e.g. docs/img/heart_accuracy.png)")
    args = ap.parse_args(argv)
    if args.timing:
        run_timing(args)
    elif args.clips:
        run_clips(args)
    elif args.step_scan:
        run_step_scan(args)
    elif args.altimeter_lag:
        run_altimeter_lag(args)
    elif args.ceiling:
        run_ceiling(args)
    else:
        run_accuracy(args)


if __name__ == "__main__":
    run(main)
