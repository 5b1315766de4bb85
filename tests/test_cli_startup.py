"""What `winded` imports before it works (start-up cost, issues 11 and 19), and --version / -h."""
from __future__ import annotations

import subprocess
import sys

from conftest import MOCAP

PROBE = ("import sys, runpy; sys.argv = ['winded'] + sys.argv[1:]\n"
         "try:\n    runpy.run_module('winded', run_name='__main__')\n"
         "except SystemExit as e:\n    assert not e.code, e.code\n"
         "print('IMPORTED', sorted(sys.modules))\n")


def _run(*args: str) -> tuple[str, set[str]]:
    r = subprocess.run([sys.executable, "-c", PROBE, *args], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    head, _, mods = r.stdout.rpartition("IMPORTED ")
    names = set(eval(mods))  # the list of module names the probe printed
    return head, names | {m.split(".")[0] for m in names}


def test_help_imports_neither_numpy_nor_rich():
    out, mods = _run("--help")
    assert "Usage:" in out and "animate" in out and "crowd" in out
    assert not mods & {"numpy", "rich", "scipy", "matplotlib", "sklearn", "pyarrow"}, mods


def test_version_and_short_help():
    from winded import __version__

    out, mods = _run("--version")
    assert out.strip() == f"winded {__version__}"
    assert "numpy" not in mods
    out, _ = _run("-h")
    assert "Usage:" in out and "--version" in out
    out, _ = _run("animate", "-h")
    assert "--format" in out and "--loop" in out


def test_animate_to_csv_imports_no_scipy(tmp_path):
    """scipy's signal, interpolate, ndimage and spatial modules (and numpy.ma, pulled in by
    np.median and np.percentile) cost more to import than a clip's work: the animate path uses
    winded.dsp."""
    clip = MOCAP / "cmu_iclone" / "002_03.bvh"
    _, mods = _run("animate", str(clip), "--format", "csv", "-o", str(tmp_path / "out"))
    assert not mods & {"scipy", "matplotlib", "sklearn", "pyarrow", "numpy.ma"}, sorted(mods)
    assert (tmp_path / "out" / "winded.csv").stat().st_size > 0
    # the quick path (winded.cli.quick): no typer (it imports pydantic), no rich off a terminal,
    # no readers of what the line does not ask for (heart recordings, TOML)
    assert not mods & {"typer", "pydantic", "click", "rich", "xml", "tomllib", "csv"}, sorted(mods)
