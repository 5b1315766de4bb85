"""`winded calibrate RECORDING -o me.toml`: the person's HRrest, HRmax and VO2max from one
recording of heart rate with power or speed, written as a character file that `--character`
of the other commands reads.

HRrest/HRmax: the chart values widened by the recording's extremes (the one rule of
`winded.physiology.person.with_recorded_extremes`); VO2max: fitted so that the improved heart
model driven by the recording's work follows its heart rate (`winded.physiology.calibrate`),
and the training level that Jackson's equation gives that VO2max.  The person's age, sex,
height and mass: the options, else the file's athlete profile, else the defaults printed.
"""
from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer

from winded.cli import options as o


def register(app: typer.Typer) -> None:
    @app.command("calibrate")
    def calibrate_cmd(
        recording: Annotated[Path, typer.Argument(help="FIT, TCX or CSV recording with heart rate and power or speed.")],
        output: Annotated[Path, typer.Option("-o", "--output", help="Character file to write (.toml or .json).")] = Path("character.toml"),
        sport: Annotated[Optional[str], typer.Option("--sport", help="cycling, rowing or running (default: from the file).")] = None,
        character: o.CHARACTER_OPTIONS["character"] = None,
        age: o.Age = None, sex: o.Sex = None, height: o.Height = None, mass: o.Mass = None,
        training_level: o.TrainingLevel = None,
        quiet: Annotated[bool, typer.Option("--quiet", "-q", help="No summary.")] = False,
    ):
        """Estimate HRrest, HRmax and VO2max from a recording; write a character file."""
        import dataclasses

        import numpy as np

        from winded.character import Character, load_character, save_character
        from winded.errors import InputError, ParameterError
        from winded.physiology import load_hr_recording
        from winded.physiology.calibrate import calibrate_person
        from winded.physiology.work import recording_mets

        if output.suffix.lower() not in (".toml", ".json") or output.is_dir():
            raise ParameterError(f"-o {output}: expected a .toml or .json character file name")
        if sport is not None and sport not in ("cycling", "rowing", "running"):
            raise ParameterError(f"--sport must be cycling, rowing or running, got {sport!r}")
        base = load_character(character) if character is not None else Character()
        rec = load_hr_recording(recording)
        if np.count_nonzero(np.isfinite(rec.hr_bpm)) < 60:
            raise InputError(f"{recording}: fewer than 60 heart-rate samples; calibration needs a recording of HR")
        a = rec.athlete
        given = {"age_years": age, "sex": sex, "height_m": height, "mass_kg": mass, "training_level": training_level}
        person = base.person
        for k, v in given.items():
            if v is None and character is None and k in a:
                v = a[k]
            if v is not None:
                person = dataclasses.replace(person, **{k: v})
        mets, how = recording_mets(rec, person.mass_kg, sport)
        cal = calibrate_person(person, rec.time_s, rec.hr_bpm, rec.time_s, mets)
        save_character(dataclasses.replace(base, person=cal), output)
        if not quiet:
            typer.echo(f"work      {how}")
            typer.echo(f"person    {cal.sex}, {cal.age_years:g} y, {cal.height_m:g} m, {cal.mass_kg:g} kg")
            typer.echo(f"heart     HRrest {cal.hr_rest():.0f} bpm (chart {person.hr_rest():.0f}), "
                       f"HRmax {cal.hr_max():.0f} bpm (chart {person.hr_max():.0f})")
            typer.echo(f"oxygen    VO2max {cal.vo2max():.1f} ml/kg/min (chart {person.vo2max():.1f}); "
                       f"training level {cal.training_level:.1f}")
            typer.echo(f"wrote     {output}")
