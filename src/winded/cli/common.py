"""Helpers shared by the commands that run the pipeline: option parsing, the animate/demo session
runner, progress rendering and summaries.  Imports no command module (the commands import it)."""
from __future__ import annotations

import sys
from contextlib import contextmanager
from pathlib import Path


class _LazyConsole:
    """rich's Console on stderr, imported on first use: rich costs about 0.03 s of start-up, and a
    command whose stderr is not a terminal prints its progress as plain lines without it."""

    _console = None

    def real(self):
        """The Console itself (rich enters it as a context manager: `with` does not go through
        __getattr__)."""
        if _LazyConsole._console is None:
            from rich.console import Console
            _LazyConsole._console = Console(stderr=True)
        return _LazyConsole._console

    def __getattr__(self, name):
        return getattr(self.real(), name)


stderr = _LazyConsole()


@contextmanager
def progress_sink(enabled: bool = True):
    """Yield a `progress(stage, fraction)` callback rendered as a bar on stderr."""
    if not enabled or not sys.stderr.isatty():
        last = {"stage": ""}

        def quiet(stage: str, fraction: float) -> None:
            # a line per step: "reading a.bvh", "reading b.bvh", ... (the same clip twice in a row
            # too: its fraction differs); the closing "reading" after the last clip is not news
            if enabled and (stage, fraction) != last.get("key") and not last["stage"].startswith(stage + " "):
                last.update(stage=stage, key=(stage, fraction))
                # plain: rich would print the same line on a non-terminal (no style, no wrap)
                sys.stderr.write(f"{stage}\n")

        yield quiet
        return
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

    with Progress(TextColumn("{task.description}"), BarColumn(), TimeElapsedColumn(),
                  console=stderr.real(), transient=True) as bar:
        task = bar.add_task("starting", total=1.0)

        def update(stage: str, fraction: float) -> None:
            bar.update(task, description=stage, completed=fraction)

        yield update


def print_summary(summary: dict, written=(), reductions=None) -> None:
    """The results, on stdout (progress and warnings go to stderr), one plain line each: never
    wrapped in the middle of a value when stdout is a file or a pipe.  reductions: {file name:
    KeyReduction} of the keyframe outputs, printed with their files."""
    s = summary
    print(
        f"session {s['duration_s']:.1f} s, {s['frames']} frames; mean power {s['mean_power_w_per_kg']:.2f} W/kg; "
        f"peak HR {s['peak_hr_bpm']:.0f} bpm (NHR {s['peak_nhr']:.2f}); peak EPOC {s['peak_epoc_ml_kg']:.1f} ml/kg; "
        f"energy {s['energy_kcal']:.1f} kcal; {s['puffs']} breath puffs, {s['gulps']} gulps")
    active = ", ".join(f"{k} {100 * v:.0f}%" for k, v in s["active_fraction"].items())
    print(f"time active (>0.1): {active}")
    for path in written:
        print(wrote_line(path, (reductions or {}).get(Path(path).name)))


def wrote_line(path, reduction=None) -> str:
    """'wrote PATH (SIZE)', with the keys kept and the largest error for a reduced animation."""
    size = Path(path).stat().st_size
    text = f"wrote {path} ({size / 1e6:.2f} MB" if size >= 100_000 else f"wrote {path} ({size / 1e3:.1f} kB"
    return text + (f"; {reduction.describe()})" if reduction is not None else ")")


def clip_specs(clips, loop, rest, take=None):
    """ClipSpecs of the command line's clips with their --loop / --rest (once for all, or once per
    clip) and --take; missing files are refused before any work."""
    from winded.errors import InputError
    from winded.pipeline import ClipSpec

    for c in clips:
        if not c.is_file():
            raise InputError(f"{c}: no such clip file")
    loops = per_clip(loop, len(clips), "--loop", 1)
    rests = per_clip(rest, len(clips), "--rest", 0.0)
    return [ClipSpec(path=c, loop=n, rest_after_s=r, take=take) for c, n, r in zip(clips, loops, rests)]


def workout_specs(character, fps: float):
    """The built-in workout (winded.motion.synth) as the session, at the character's height if given."""
    from winded.motion.synth import workout
    from winded.pipeline import ClipSpec

    height = character.person.height_m if character.height_given else 1.75
    return [ClipSpec(motion=workout(fps=fps, height_m=height, seed=character.seed), label="built-in workout")]


def parse_output(output: Path, formats: str | None):
    """Decide (folder, formats, single file) from -o and --format."""
    from winded.errors import ParameterError
    from winded.export import EXPORTERS

    chosen = None
    if formats:
        chosen = [f.strip() for f in formats.split(",") if f.strip()]
        bad = [f for f in chosen if f not in EXPORTERS]
        if bad:
            raise ParameterError(f"--format: unknown format(s) {', '.join(bad)}; expected some of {', '.join(EXPORTERS)}")
    name = output.name.lower()
    for fmt, exp in sorted(EXPORTERS.items(), key=lambda kv: -len(kv[1].suffix)):
        if name.endswith(exp.suffix):
            if chosen and chosen != [fmt]:
                raise ParameterError(f"-o {output} names one {fmt} file but --format asks for {', '.join(chosen)}")
            return None, [fmt], output
    return output, chosen, None


def parse_nhr_keys(keys: list[str] | None, keys_file: Path | None):
    from winded.errors import InputError, ParameterError

    out = []
    for k in keys or []:
        try:
            t, v = k.split(":")
            out.append((float(t), float(v)))
        except ValueError:
            raise ParameterError(f"--nhr-key must look like TIME_S:NHR (e.g. 120:0.6), got {k!r}") from None
    if keys_file is not None:
        import csv
        try:
            with open(keys_file, newline="", encoding="utf-8") as f:
                for lineno, row in enumerate(csv.reader(f), 1):
                    if not row or row[0].strip().startswith("#"):
                        continue
                    try:
                        out.append((float(row[0]), float(row[1])))
                    except (ValueError, IndexError):
                        if lineno == 1:
                            continue  # header
                        raise InputError(f"{keys_file}:{lineno}: expected 'time_s,nhr' numbers, got {','.join(row)!r}") from None
        except OSError as e:
            raise InputError(f"{keys_file}: cannot read NHR keyframes ({e.strerror})") from None
    for t, v in out:
        if not (0 <= v <= 1) or t < 0:
            raise ParameterError(f"NHR keyframe {t}:{v} out of range: time >= 0 s and NHR in [0, 1]")
    return tuple(sorted(out))


def per_clip(values, n, name, default):
    from winded.errors import ParameterError

    if not values:
        return [default] * n
    if len(values) == 1:
        return list(values) * n
    if len(values) != n:
        raise ParameterError(f"{name} given {len(values)} times for {n} clips; give it once (for all) or once per clip")
    return list(values)


def run_session(clip_specs, character, *, output: Path, formats, fps, head_path, heart, read,
                method, cutoff_hz, plot, quiet, stem="winded", mapping_path=None, livelink_fps=60,
                key_tolerance=None):
    """Shared by `animate` and `demo`: run, write, summarize."""
    from winded.export import DEFAULT_TOLERANCE, EXPORTERS, write_all
    from winded.export.atomic import atomic_folder
    from winded.export.keys import check_tolerance
    from winded.pipeline import animate

    out_dir, fmts, single = parse_output(output, formats)
    key_tolerance = check_tolerance(DEFAULT_TOLERANCE if key_tolerance is None else key_tolerance)
    reductions = {}
    if livelink_fps not in (30, 60):  # checked before the long work (winded.export.livelink.CSV_FPS)
        from winded.errors import ParameterError
        raise ParameterError(f"--livelink-fps must be 30 or 60, got {livelink_fps}")
    head = head_option(head_path)
    mapping = None
    if mapping_path is not None:
        from winded.retarget import load_mapping
        mapping = load_mapping(mapping_path)
    with progress_sink(not quiet) as progress:
        session = animate(clip_specs, character, fps=fps, heart=heart, read=read, method=method,
                          cutoff_hz=cutoff_hz, mapping=mapping, progress=progress)
        progress("writing", 0.0)
        if single is not None:
            info = EXPORTERS[fmts[0]].write(session, single, head=head, livelink_fps=livelink_fps,
                                            key_tolerance=key_tolerance)
            if info is not None:
                reductions[single.name] = info
            written = [single]
        else:  # all files or none: staged beside the folder, moved in when every one is written
            with atomic_folder(out_dir) as stage:
                staged = write_all(session, stage, fmts, stem=stem, head=head, livelink_fps=livelink_fps,
                                   key_tolerance=key_tolerance, reductions=reductions)
            written = [out_dir / p.name for p in staged]
        if plot is not None:
            EXPORTERS["plot"].write(session, plot)
            written.append(plot)
    if not quiet:
        print_summary(session.summary(), written, reductions)
    return session


def parse_expressiveness(text: str | None):
    if text is None:
        return None
    from winded.errors import ParameterError

    parts = [p for p in text.replace(" ", ",").split(",") if p]
    try:
        values = [float(p) for p in parts]
    except ValueError:
        raise ParameterError(f"--expressiveness must be four numbers like '1,1,1,1', got {text!r}") from None
    if len(values) != 4:
        raise ParameterError(f"--expressiveness must be four numbers (stretch, open, squint, brows), got {len(values)}")
    return values


def build_character(*, character: Path | None = None, age=None, sex=None, height=None, mass=None,
                    training_level=None, hr_rest=None, hr_max=None, vo2max=None, expressiveness=None,
                    load_left=None, load_right=None, load_back=None, heart_model=None, engine=None,
                    seed=None) -> Character:
    from winded.character import Character, load_character  # numpy and the stages: not for --help

    base = load_character(character) if character is not None else Character()
    values = dict(age=age, sex=sex, height=height, mass=mass, training_level=training_level,
                  hr_rest=hr_rest, hr_max=hr_max, vo2max=vo2max,
                  expressiveness=parse_expressiveness(expressiveness), load_left=load_left,
                  load_right=load_right, load_back=load_back, heart_model=heart_model,
                  engine=engine, seed=seed)
    return Character.from_flat(values, base=base, source="command line")


def unit_option(unit):
    if unit is None:
        return None
    try:
        return float(unit)
    except ValueError:
        return unit


def skip_option(skip):
    from winded.errors import ParameterError

    if skip is None or skip == "auto":
        return skip
    try:
        n = int(skip)
    except ValueError:
        raise ParameterError(f"--skip-frames must be a frame count or 'auto', got {skip!r}") from None
    if n < 0:
        raise ParameterError(f"--skip-frames must be >= 0, got {n}")
    return n


def bone_map_option(path):
    if path is None:
        return None
    from winded.humanoid import load_bone_map
    return load_bone_map(path)


def parse_vary(items: list[str] | None) -> dict:
    """['training_level=0:10', 'age=40', ...] -> {field: (lo, hi)}; one clear error per bad item."""
    from winded.crowd import VARY_FIELDS
    from winded.errors import ParameterError

    out = {}
    for item in items or []:
        key, sep, rng = item.partition("=")
        key = key.strip().replace("-", "_")
        if not sep or not key or not rng.strip():
            raise ParameterError(f"--vary must look like FIELD=LO:HI (e.g. training_level=0:10), got {item!r}")
        if key not in VARY_FIELDS:
            raise ParameterError(f"--vary {item!r}: unknown field {key!r}; expected one of {', '.join(VARY_FIELDS)}")
        if key in out:
            raise ParameterError(f"--vary {key} given twice")
        parts = rng.split(":")
        try:
            values = [float(p) for p in parts]
        except ValueError:
            raise ParameterError(f"--vary {item!r}: expected numbers LO:HI (or one number), got {rng!r}") from None
        if len(values) not in (1, 2):
            raise ParameterError(f"--vary {item!r}: expected LO:HI (or one number), got {len(values)} numbers")
        lo, hi = values[0], values[-1]
        if lo > hi:
            raise ParameterError(f"--vary {item!r}: the low end {lo:g} is above the high end {hi:g}")
        out[key] = (lo, hi)
    return out


def parse_sex_mix(text: str | None) -> dict:
    """'female=0.5,male=0.5' (or 'female,male' for equal shares) -> {sex: weight}."""
    from winded.errors import ParameterError

    if not text:
        return {}
    out = {}
    for part in (p.strip() for p in text.split(",")):
        if not part:
            continue
        sex, sep, w = part.partition("=")
        try:
            out[sex.strip()] = float(w) if sep else 1.0
        except ValueError:
            raise ParameterError(f"--sex-mix must look like female=0.5,male=0.5, got {text!r}") from None
    return out


def head_option(path):
    """The --head of a command, loaded (and so checked) before any work; None without one."""
    if path is None:
        return None
    from winded.export.heads import load_head
    return load_head(path)
