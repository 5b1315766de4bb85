"""`winded fit-heart RECORDING... -o heart.json`: learn the heart models from recordings of work
(power or speed) and heart rate, the way the paper did.

Per recording (participant): the paper model by a depth-1 regression tree on the change of NHR
(split = t_root, leaves = c_inc, c_dec; winded.physiology.fitting.fit_paper_tree), and the
improved model's three constants (VO2max, tau_on, tau_off) by simulation least squares.
Across recordings: a linear regression of t_root, c_inc, c_dec on the training level (needs
two or more different levels).  The person of each recording: the file's athlete profile
when it has one, else the options (defaults: 35 y, male, 1.78 m, 75 kg, training level 5;
HRmax/HRrest widened by the recording's extremes, winded.physiology.person.with_recorded_extremes).  Writes JSON (never pickles) atomically.
"""
from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated, List, Optional

import typer

from winded.cli import options as o


def register(app: typer.Typer) -> None:
    @app.command("fit-heart")
    def fit_heart_cmd(
        recordings: Annotated[List[Path], typer.Argument(help="FIT, TCX or CSV recordings with heart rate and power or speed.")],
        output: Annotated[Path, typer.Option("-o", "--output", help="JSON file to write.")] = Path("heart-fit.json"),
        model: Annotated[str, typer.Option("--model", help="paper, improved or both.")] = "both",
        levels: Annotated[Optional[str], typer.Option("--levels", help="Training level of each recording, comma-separated (overrides file and --training-level).")] = None,
        sport: Annotated[Optional[str], typer.Option("--sport", help="cycling, rowing or running (default: from the file).")] = None,
        age: o.Age = None, sex: o.Sex = None, height: o.Height = None, mass: o.Mass = None,
        training_level: o.TrainingLevel = None, hr_rest: o.HrRest = None, hr_max: o.HrMax = None,
        quiet: Annotated[bool, typer.Option("--quiet", "-q", help="No table.")] = False,
    ):
        """Fit t_root, c_inc, c_dec (paper) and VO2max, tau_on, tau_off (improved) per recording."""

        import numpy as np

        from winded import __version__ as version
        from winded.errors import ParameterError
        from winded.export.atomic import atomic_write_text
        from winded.physiology import Person, load_hr_recording
        from winded.physiology.person import with_recorded_extremes
        from winded.physiology.fitting import (MEASURED_SMOOTH_S, batch_simulate, fit_paper_tree, fit_population, fit_simulation,
                                               prepare)
        from winded.physiology.work import recording_mets

        if model not in ("paper", "improved", "both"):
            raise ParameterError(f"--model must be paper, improved or both, got {model!r}")
        if sport is not None and sport not in ("cycling", "rowing", "running"):
            raise ParameterError(f"--sport must be cycling, rowing or running, got {sport!r}")
        if output.suffix.lower() != ".json" or output.is_dir():
            raise ParameterError(f"-o {output}: expected a .json file name")
        level_list = None
        if levels is not None:
            try:
                level_list = [float(x) for x in levels.split(",") if x.strip()]
            except ValueError:
                raise ParameterError(f"--levels must be numbers like '3,5,7', got {levels!r}") from None
            if len(level_list) != len(recordings):
                raise ParameterError(f"--levels gives {len(level_list)} levels for {len(recordings)} recordings")
        rows, trees, tls = [], [], []
        loaded = [load_hr_recording(path) for path in recordings]  # every file checked before the fits
        for i, path in enumerate(recordings):
            rec = loaded[i]
            a = rec.athlete

            def pick(cli, key, default):
                return cli if cli is not None else a.get(key, default)
            tl = level_list[i] if level_list is not None else pick(training_level, "training_level", 5.0)
            person = Person(age_years=pick(age, "age_years", 35.0), sex=pick(sex, "sex", "male"),
                            height_m=pick(height, "height_m", 1.78), mass_kg=pick(mass, "mass_kg", 75.0),
                            training_level=tl, hr_rest_bpm=pick(hr_rest, "hr_rest_bpm", None), hr_max_bpm=hr_max)
            person = with_recorded_extremes(person, rec.hr_bpm)  # the one rule (winded.physiology.person)
            mets, how = recording_mets(rec, person.mass_kg, sport)
            s = prepare(Path(path).name, rec.time_s, rec.hr_bpm, mets, person)
            row = {"recording": str(path), "work_input": how, "duration_s": rec.duration_s,
                   "hr_dropouts": rec.dropouts(),
                   "person": {"age_years": person.age_years, "sex": person.sex, "height_m": person.height_m,
                              "mass_kg": person.mass_kg, "training_level": tl, "hr_rest_bpm": person.hr_rest(),
                              "hr_max_bpm": person.hr_max(), "from_file": sorted(a)}}

            def score(pred):
                v = s.valid
                return {"r": float(np.corrcoef(pred[v], s.nhr[v])[0, 1]),
                        "rmse_pct_hrr": float(100 * np.sqrt(np.mean((pred[v] - s.nhr[v]) ** 2)))}
            if model in ("paper", "both"):
                tf = fit_paper_tree([s], smooth_s=MEASURED_SMOOTH_S)
                vals = {"t_root": tf.t_root, "c_inc": tf.c_inc, "c_dec": tf.c_dec}
                row["paper"] = dict(vals, t_root_unit="METs", step_s=1.0,
                                    **score(batch_simulate([s], "paper", vals)[0][0]))
                trees.append(tf)
                tls.append(tl)
            if model in ("improved", "both"):
                f = fit_simulation([s], "improved")
                vals = {k: v for k, v in f.items() if k != "rmse"}
                row["improved"] = dict(vals, **score(batch_simulate([s], "improved", vals)[0][0]))
            rows.append(row)
        population = None
        note = ""
        if trees:
            try:
                population = {k: {"intercept": v[0], "slope_per_level": v[1]} for k, v in fit_population(trees, tls).items()}
            except ParameterError as e:
                note = str(e)
        out = {"format": "winded-heart-fit 1", "winded_version": version, "recordings": rows,
               "population": population, "population_note": note}
        atomic_write_text(output, json.dumps(out, indent=2) + "\n")
        if not quiet:
            for row in rows:
                line = f"{Path(row['recording']).name}: TL {row['person']['training_level']:g}"
                if "paper" in row:
                    p = row["paper"]
                    line += (f" | paper t_root {p['t_root']:.2f} METs c_inc {p['c_inc']:.5f} c_dec {p['c_dec']:.5f}"
                             f" (r {p['r']:.3f}, RMSE {p['rmse_pct_hrr']:.1f}%)")
                if "improved" in row:
                    p = row["improved"]
                    line += (f" | improved VO2max {p['vo2max_ml_kg_min']:.1f} tau_on {p['tau_on_s']:.0f} s "
                             f"tau_off {p['tau_off_s']:.0f} s (r {p['r']:.3f}, RMSE {p['rmse_pct_hrr']:.1f}%)")
                typer.echo(line)
            if population:
                typer.echo("across recordings: " + "; ".join(f"{k} = {v['intercept']:.5g} + {v['slope_per_level']:.5g} TL"
                                                             for k, v in population.items()))
            elif note:
                typer.echo(f"across recordings: {note}")
            typer.echo(f"wrote {output}")
