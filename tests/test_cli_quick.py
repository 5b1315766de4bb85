"""The quick path of `winded animate` (winded.cli.quick) against typer on the same option table:
the values it gives the command are typer's, and every command line it does not take goes to
typer unchanged (help, errors)."""
from __future__ import annotations

import subprocess
import sys

import pytest
import typer

from conftest import MOCAP
from winded.cli import animate, options, quick, spec

CLIP = str(MOCAP / "cmu_iclone" / "002_03.bvh")
CLIP2 = str(MOCAP / "cmu_iclone" / "006_10.bvh")

PLAIN = [
    [CLIP, "-o", "out"],
    [CLIP, "--format", "csv", "-o", "out", "-q"],
    ["--output=out.csv", CLIP, CLIP2, "--loop", "2", "--loop", "3", "--rest", "1.5", "--rest", "2e1"],
    [CLIP, "-o", "o", "--fps", "30", "--head", "h.glb", "--plot", "p.png", "--key-tolerance", "0",
     "--livelink-fps", "30", "--mapping", "m.json", "--unit", "cm", "--bvh-fps", "120", "--skip-frames", "5",
     "--bone-map", "b.json", "--method", "com", "--cutoff-hz", ".5", "--hr-recording", "r.fit",
     "--hr-offset", "12.25", "--nhr-key", "1:0.5", "--nhr-key", "9:0.25", "--nhr-keys", "k.csv",
     "--heart-fit", "f.json", "--heart-fit-recording", "1", "--quiet"],
    [CLIP, "-o", "o", "--age", "44", "--sex", "female", "--height", "1.6", "--mass", "58.5", "--tl", "7",
     "--hr-rest", "55", "--hr-max", "181", "--vo2max", "41", "--expressiveness", "1,0.5,1,1",
     "--load-left", "2", "--load-right", "0", "--load-back", "10", "--heart-model", "paper",
     "--engine", "rules", "--seed", "7"],
    [CLIP, "-o", "o", "--training-level=3.5", "--seed=0"],
]

NOT_PLAIN = [
    [CLIP, "-o", "o", "--help"],
    [CLIP, "-o", "o", "-h"],
    [],
    [CLIP],                                    # -o missing
    ["-o", "o"],                               # no clip
    [CLIP, "-o", "o", "--fps", "30", "--fps", "25"],   # repeated (typer keeps the last)
    [CLIP, "-o", "o", "--hr-offset", "-5"],    # a value that looks like an option
    [CLIP, "-o", "o", "--fps", "abc"],
    [CLIP, "-o", "o", "--seed", "1.5"],
    [CLIP, "-o", "o", "--loop", "+2"],
    [CLIP, "-o", "o", "--fps", "inf"],
    [CLIP, "-o", "o", "--fps", "1_0"],
    [CLIP, "-o", "o", "--no-such-option", "1"],
    [CLIP, "-o", "o", "--quiet=yes"],
    [CLIP, "-o", "o", "-qo", "x"],
    [CLIP, "-o", "o", "--", "-weird.bvh"],
    [CLIP, "-o", "o", "--version"],
    [CLIP, "-o"],
    [CLIP, "-o", ""],
]


def _typer_values(args: list[str]) -> dict:
    """What typer hands the command for `winded animate ARGS` (the real option table, a
    recording command in place of the work)."""
    got = {}

    def record(**values):
        got.update(values)

    app = typer.Typer(add_completion=False)
    options.spec_command(app, "animate", animate.OPTIONS, record)

    @app.callback()
    def _root() -> None:
        pass
    app(args=["animate", *args], standalone_mode=False)
    return got


@pytest.mark.parametrize("args", PLAIN, ids=range(len(PLAIN)))
def test_quick_values_are_typers(args):
    values = quick.parse(args, animate.OPTIONS + spec.CHARACTER)
    assert values is not None
    from winded.cli.common import build_character

    char = build_character(**{o.name: values.pop(o.name) for o in spec.CHARACTER})
    theirs = _typer_values(args)
    their_char = theirs.pop("char")
    assert values.keys() == theirs.keys()
    for name in values:  # typer gives lists of the repeatable options; the command takes any sequence
        mine, their = values[name], theirs[name]
        if isinstance(their, (list, tuple)):
            mine, their = list(mine), list(their)
        assert mine == their and type(mine) is type(their), (name, mine, their)
    assert char == their_char


@pytest.mark.parametrize("args", NOT_PLAIN, ids=range(len(NOT_PLAIN)))
def test_other_lines_go_to_typer(args):
    assert quick.parse(args, animate.OPTIONS + spec.CHARACTER) is None


def test_help_and_errors_stay_typers(tmp_path):
    """A line the quick path does not take gets typer's usage error (exit 2), and --help its help."""
    def winded(*args):
        return subprocess.run([sys.executable, "-m", "winded", "animate", *args], capture_output=True,
                              text=True, timeout=300)

    r = winded(CLIP, "-o", str(tmp_path / "o"), "--fps", "abc")
    assert r.returncode == 2 and "Invalid value for '--fps'" in r.stderr and "Traceback" not in r.stderr
    r = winded(CLIP, "-o", str(tmp_path / "o"), "--bogus")
    assert r.returncode == 2 and "No such option: --bogus" in r.stderr
    r = winded("--help")
    assert r.returncode == 0 and "--heart-fit-recording" in r.stdout and "--seed" in r.stdout
    # winded's own errors on the quick path: one line, exit 2
    r = winded(str(tmp_path / "missing.bvh"), "-o", str(tmp_path / "o"))
    assert r.returncode == 2 and r.stderr.strip().endswith("missing.bvh: no such clip file"), r.stderr
    r = winded(CLIP, "-o", str(tmp_path / "o"), "--sex", "robot")
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and "robot" in r.stderr, r.stderr
