"""Shared fixtures.  Real recordings are read from ../shared/data at run time (never copied)."""
from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]
SHARED_DATA = REPO.parent / "shared" / "data"
MOCAP = SHARED_DATA / "mocap"
HEART = SHARED_DATA / "heart"
ICT_HEAD = SHARED_DATA / "heads" / "ict_facekit"

ALL_CLIPS = sorted(MOCAP.glob("*/*.bvh"))
# one clip per skeleton convention (CMU MotionBuilder, CMU 3dsMax, Character Creator)
CLIP_PER_CONVENTION = {
    "cmu_mb": MOCAP / "cmu_mb" / "13_29.bvh",
    "cmu_max": MOCAP / "cmu_max" / "131_01.bvh",
    "cmu_iclone": MOCAP / "cmu_iclone" / "002_03.bvh",
}

# a busy machine: conditions are waited for, never slept on
WAIT_DEADLINE_S = 300.0


def wait_for(cond, what: str, deadline_s: float = WAIT_DEADLINE_S, poll_s: float = 0.02):
    """cond()'s first truthy value, polled until deadline_s; AssertionError naming `what` after."""
    t_end = time.monotonic() + deadline_s
    while time.monotonic() < t_end:
        v = cond()
        if v:
            return v
        time.sleep(poll_s)
    raise AssertionError(f"timed out waiting for {what}")


@pytest.fixture(scope="session")
def shared_data() -> Path:
    if not SHARED_DATA.is_dir():
        raise RuntimeError(f"shared data not found at {SHARED_DATA}; tests need ../shared beside the repo")
    return SHARED_DATA


@pytest.fixture
def rng():
    return np.random.default_rng(20261213)


@pytest.fixture(scope="session")
def bpy_python() -> str:
    """The interpreter with Blender's bpy (tests/bpy_env.py: install.sh --test makes it)."""
    from bpy_env import bpy_candidates, find_bpy_python

    py = find_bpy_python()
    assert py is not None, (f"no Blender Python at {' or '.join(map(str, bpy_candidates()))}: run ./install.sh --test "
                            "(it installs bpy from PyPI) or set WINDED_BPY_PYTHON")
    return str(py)


def run_cli(args, capsys):
    """winded's CLI in this process: (exit code, stdout, stderr)."""
    from winded.cli import main

    with pytest.raises(SystemExit) as e:
        main(args)
    out = capsys.readouterr()
    return e.value.code, out.out, out.err
