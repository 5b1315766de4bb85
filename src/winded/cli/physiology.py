"""`winded physiology CLIP.bvh -o OUT.csv [--plot OUT.png]`: heart rate, VO2, breathing, energy,
EPOC and fatigue per frame, next to the mechanics they come from.

The clip is read and its mechanics computed as in `winded mechanics` (looped `--loop N` times,
with `--rest-after S` seconds of rest), then `winded.physiology.simulate` runs the character's
heart model ('improved' by default, or `--heart-model paper`).  `--hr-recording FILE` (FIT, TCX
or CSV) replaces the model's heart rate by a measured one, aligned with `--hr-offset S`
(recording time = clip time + S); `--nhr-key T:NHR` steers the model toward artist keyframes.
`--work-recording FILE` (FIT, TCX or CSV with power or speed, with or without HR) runs the body
model on a workout instead of a clip: its work (winded.physiology.work.recording_mets) drives
VO2, breathing and EPOC, and its HR where it has one (gaps longer than 10 s modelled from the
work; the CSV's `hr_measured` column says which).  Writes a winded-curves CSV atomically and
prints a summary that says what was measured and what was modelled.
"""
from __future__ import annotations

from pathlib import Path
from typing import Annotated, List, Optional

import typer

from winded.cli import options as o

H = "Heart"
R = "Reading motion"


def physiology_table(mech, phys, character, source: str, *, mets=None):
    from winded.export.curves import CurveTable

    if mech is not None:
        cols = {"power_w": mech.power_w, "power_w_per_kg": mech.power_w_per_kg, "work_j": mech.work_j}
        units = {"power_w": "W", "power_w_per_kg": "W/kg", "work_j": "J"}
    else:  # a workout file: its work input
        cols, units = {"work_mets": mets}, {"work_mets": "METs"}
    for name, unit in phys.COLUMNS:
        cols[name] = getattr(phys, name)
        units[name] = unit or "1"
    if phys.hr_measured is not None:
        cols["hr_measured"], units["hr_measured"] = phys.hr_measured, "1"
    p = character.person
    meta = {"source": source, "heart_model": phys.model, "heart_source": phys.source,
            "person": {"age_years": p.age_years, "sex": p.sex, "height_m": p.height_m, "mass_kg": p.mass_kg,
                       "training_level": p.training_level, "hr_rest_bpm": p.hr_rest(), "hr_max_bpm": p.hr_max(),
                       "vo2max_ml_kg_min": p.vo2max()}}
    return CurveTable(time_s=phys.time_s, columns=cols, units=units, meta=meta)


def summary_lines(mech, phys, person, *, mets=None) -> list[str]:
    import numpy as np

    from winded.physiology.heart import paper_coefficients
    from winded.physiology.work import mets_from_mechanical

    t = phys.time_s
    k = int(np.argmax(phys.hr_bpm))
    if mets is None:
        mets = mets_from_mechanical(mech.power_w_per_kg)
        work = f"work      mean {mech.power_w_per_kg.mean():.2f} W/kg = {float(np.mean(mets)):.1f} METs "
    else:
        work = f"work      mean {float(np.mean(mets)):.1f} METs, peak {float(np.max(mets)):.1f} "
    t_root = float(paper_coefficients(person.training_level)[0])
    m = phys.hr_measured
    if m is None:
        heart_src = ""
        measured = []
    else:  # say what was measured and what the model filled in
        dt = np.diff(t, append=t[-1])
        mod_s = float(np.sum(dt[m < 0.5]))
        heart_src = " (measured)" if m[k] >= 0.5 else " (modelled)"
        peak_meas = f"{float(np.max(phys.hr_bpm[m >= 0.5])):.0f} bpm" if np.any(m >= 0.5) else "none"
        measured = [f"measured  HR measured over {t[-1] - t[0] - mod_s:.0f} s, modelled over {mod_s:.0f} s "
                    f"(gaps, before/after the recording); peak measured HR {peak_meas}"]
    return [
        f"session   {t[-1] - t[0]:.1f} s, {t.size} frames; heart: {phys.model} model ({phys.source})",
        f"person    {person.sex}, {person.age_years:g} y, {person.mass_kg:g} kg, TL {person.training_level:g}: "
        f"HR {person.hr_rest():.0f}-{person.hr_max():.0f} bpm, VO2max {person.vo2max():.1f} ml/kg/min",
        work + f"(paper's t_root {t_root:.1f} METs; {100 * float(np.mean(mets > t_root)):.0f}% of frames above)",
        f"heart     start {phys.hr_bpm[0]:.0f} bpm, peak {phys.hr_bpm[k]:.0f} bpm{heart_src} (NHR {phys.nhr[k]:.2f}) "
        f"at {t[k]:.1f} s, end {phys.hr_bpm[-1]:.0f} bpm",
        *measured,
        f"oxygen    peak VO2 {phys.vo2_ml_kg_min.max():.1f} ml/kg/min ({phys.vo2_pct_max.max():.0f}% VO2max); "
        f"peak EPOC {phys.epoc_ml_kg.max():.1f} ml/kg",
        f"breathing peak {phys.respiration_rate_bpm.max():.0f} breaths/min, {phys.ventilation_l_min.max():.0f} L/min",
        f"energy    {phys.energy_kcal[-1]:.1f} kcal; peak fatigue {phys.fatigue.max():.2f}",
    ]


def register(app: typer.Typer) -> None:
    @app.command("physiology")
    @o.with_character(exclude=("expressiveness", "engine", "seed"))
    def physiology_cmd(
        clip: Annotated[Optional[Path], typer.Argument(help="BVH clip (omit with --demo).")] = None,
        output: Annotated[Path, typer.Option("-o", "--output", help="CSV file to write (winded-curves format).")] = Path("physiology.csv"),
        plot: Annotated[Optional[Path], typer.Option("--plot", help="Also write a PNG of HR, NHR, EPOC and breathing.")] = None,
        demo: Annotated[bool, typer.Option("--demo", help="Use the built-in procedural workout instead of a clip.")] = False,
        loop: Annotated[int, typer.Option("--loop", help="Play the clip this many times in a row.")] = 1,
        rest_after: Annotated[float, typer.Option("--rest-after", help="Seconds of rest after the clip(s).")] = 0.0,
        hr_recording: Annotated[Optional[Path], typer.Option("--hr-recording", help="Measured heart rate (FIT, TCX or CSV) replacing the model.", rich_help_panel=H)] = None,
        hr_offset: Annotated[float, typer.Option("--hr-offset", help="Recording time at the clip's start, s.", rich_help_panel=H)] = 0.0,
        nhr_key: Annotated[Optional[List[str]], typer.Option("--nhr-key", help="Steer toward an NHR keyframe TIME_S:NHR (repeatable).", rich_help_panel=H)] = None,
        work_recording: Annotated[Optional[Path], typer.Option("--work-recording", help="A workout file (FIT, TCX or CSV) with power or speed, with or without HR, instead of a clip.", rich_help_panel=H)] = None,
        char: Character = None,
        unit: Annotated[Optional[str], typer.Option("--unit", help="BVH length unit: cmu, cm, m, inch, mm or metres per unit.", rich_help_panel=R)] = None,
        fps: Annotated[Optional[float], typer.Option("--fps", help="Override the BVH header's frame rate.", rich_help_panel=R)] = None,
        take: o.Take = None,
        sample_fps: o.SampleFps = None,
        quiet: Annotated[bool, typer.Option("--quiet", "-q", help="No summary.")] = False,
    ):
        """Heart rate, VO2, breathing, energy, EPOC and fatigue of a clip, per frame, as CSV."""
        import numpy as np

        from winded.cli.common import unit_option
        from winded.errors import InputError, ParameterError, check_range
        from winded.export.curves import write_csv
        from winded.pipeline import ClipSpec, ReadOptions, prepare, session_mechanics
        from winded.physiology import Steer, load_hr_recording, simulate

        # validate everything before the long work
        if output.suffix.lower() != ".csv" or output.is_dir():
            raise ParameterError(f"-o {output}: expected a .csv file name")
        if plot is not None and plot.suffix.lower() != ".png":
            raise ParameterError(f"--plot {plot}: expected a .png file name")
        if work_recording is not None:
            if demo or clip is not None or hr_recording is not None or nhr_key:
                raise ParameterError("--work-recording replaces the clip: give it without a clip, --demo, --hr-recording or --nhr-key")
            return _from_workout(work_recording, output, plot, char, quiet)
        if demo == (clip is not None):
            raise ParameterError("give either a BVH clip or --demo")
        if clip is not None and not clip.is_file():
            raise InputError(f"{clip}: no such clip file")
        check_range("--hr-offset", hr_offset, -86400, 86400, unit="s")
        keys = None
        if nhr_key:
            from winded.cli.common import parse_nhr_keys

            keys = np.asarray(parse_nhr_keys(nhr_key, None), dtype=float)
        if hr_recording is not None and keys is not None:
            raise ParameterError("--hr-recording replaces the model; it cannot be combined with --nhr-key")
        recording = load_hr_recording(hr_recording) if hr_recording is not None else None

        if demo:
            from winded.motion.synth import workout

            spec = ClipSpec(motion=workout(fps=30.0 if fps is None else fps), loop=loop, rest_after_s=rest_after)
        else:
            spec = ClipSpec(path=clip, loop=loop, rest_after_s=rest_after)
        from winded.motion.scene import check_sample_fps
        prepared = prepare([spec], read=ReadOptions(unit=unit_option(unit), fps=fps if not demo else None, take=take,
                                                    sample_fps=check_sample_fps(sample_fps)))
        mech, _ = session_mechanics(prepared, char)
        steer = Steer.keyframes(keys[:, 0], keys[:, 1]) if keys is not None else None
        phys = simulate(mech.power_w_per_kg, mech.time_s, char.person, model=char.heart_model, steer=steer,
                        recording=recording, recording_offset_s=hr_offset)
        source = spec.name
        write_csv(output, physiology_table(mech, phys, char, source))
        if plot is not None:
            from winded.plot import plot_timeseries

            plot_timeseries(plot, phys.time_s, [
                ("Mechanical power", {"power": mech.power_w_per_kg}, "W/kg"),
                ("Heart rate", {"HR": phys.hr_bpm}, "bpm"),
                ("Normalized HR and fatigue", {"NHR": phys.nhr, "fatigue": phys.fatigue}, "0..1"),
                ("EPOC", {"EPOC": phys.epoc_ml_kg}, "ml/kg"),
                ("Respiration", {"rate": phys.respiration_rate_bpm}, "breaths/min"),
            ], title=f"winded physiology: {source} ({phys.model} model, {phys.source})")
        if not quiet:
            for line in summary_lines(mech, phys, char.person):
                typer.echo(line)
            typer.echo(f"wrote     {output}" + (f" and {plot}" if plot is not None else ""))


def _from_workout(path: Path, output: Path, plot, char, quiet: bool) -> None:
    """`--work-recording`: the body model on a workout file, no clip."""
    import numpy as np

    from winded.export.curves import write_csv
    from winded.physiology import load_hr_recording, simulate
    from winded.physiology.work import recording_mets

    rec = load_hr_recording(path, require_hr=False)
    mets, how = recording_mets(rec, char.person.mass_kg)
    have_hr = np.count_nonzero(np.isfinite(rec.hr_bpm)) >= 2
    phys_person = char.person
    initial = None
    if have_hr:  # the person the simulation uses: HRmax/HRrest widened by the recording
        from winded.physiology import initial_state
        from winded.physiology.person import with_recorded_extremes

        phys_person = with_recorded_extremes(char.person, rec.hr_bpm)
        first = rec.hr_bpm[np.isfinite(rec.hr_bpm)][0]
        # the workout starts where its first HR sample says, not at rest
        initial = initial_state(1, nhr=(first - phys_person.hr_rest()) / (phys_person.hr_max() - phys_person.hr_rest()))
    phys = simulate(None, rec.time_s, char.person, model=char.heart_model, mets=mets, initial=initial,
                    recording=(rec.time_s, rec.hr_bpm) if have_hr else None, work_in_gaps=True)
    write_csv(output, physiology_table(None, phys, char, Path(path).name, mets=mets))
    if plot is not None:
        from winded.plot import plot_timeseries

        plot_timeseries(plot, phys.time_s, [
            ("Work", {"work": mets}, "METs"),
            ("Heart rate", {"HR": phys.hr_bpm}, "bpm"),
            ("Oxygen uptake", {"VO2": phys.vo2_ml_kg_min}, "ml/kg/min"),
            ("Breathing", {"rate": phys.respiration_rate_bpm, "VE": phys.ventilation_l_min}, "/min, L/min"),
            ("EPOC", {"EPOC": phys.epoc_ml_kg}, "ml/kg"),
        ], title=f"winded physiology: {Path(path).name} ({phys.model} model, {phys.source})")
    if not quiet:
        typer.echo(f"input     {how}" + ("" if have_hr else "; no heart rate in the file: all modelled"))
        for line in summary_lines(None, phys, phys_person, mets=mets):
            typer.echo(line)
        typer.echo(f"wrote     {output}" + (f" and {plot}" if plot is not None else ""))
