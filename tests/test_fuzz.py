"""A short run of bench/fuzz.py on every target (issue #12): the corpus seeds built from the
shared data are read (accepted), and a few dozen mutations of them give clean errors or are
accepted: no traceback, no hang, bounded memory.  The long run (10,000 cases per target) is
`python bench/fuzz.py`; its table is in docs/reliability.md."""
from __future__ import annotations

import importlib.util
import os

import pytest

from conftest import REPO

spec = importlib.util.spec_from_file_location("winded_bench_fuzz", REPO / "bench" / "fuzz.py")
fuzz = importlib.util.module_from_spec(spec)
spec.loader.exec_module(fuzz)

CASES = int(os.environ.get("WINDED_FUZZ_CASES", "25"))


@pytest.mark.parametrize("target", sorted(fuzz.TARGETS))
def test_fuzz_target_briefly(target):
    # generous per-case timeout: a hang is minutes, a loaded CI machine is seconds
    row = fuzz.fuzz_target(target, CASES, seed=12, timeout_s=120.0)
    print(fuzz._table([row]))
    assert row["seed_outcomes"] and all(o == fuzz.ACCEPTED for o in row["seed_outcomes"]), row["seed_outcomes"]
    failures = [(o, d[:80], detail.strip().splitlines()[-1:] ) for o, d, detail in row["failures"]]
    assert row[fuzz.TRACEBACK] == 0 and row[fuzz.HANG] == 0, failures
    assert row["cases"] == CASES == row[fuzz.CLEAN] + row[fuzz.ACCEPTED]
    assert row["peak_rss_mb"] < 1024
