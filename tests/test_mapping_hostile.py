"""Mappings (issue #12): target names that cannot become curve columns are refused when the
mapping is read, naming the mapping file, before any motion is read."""
from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

from conftest import CLIP_PER_CONVENTION
from winded.errors import InputError
from winded.retarget import load_mapping


@pytest.mark.parametrize("name", ["Jaw,Open", "Jaw[1]", "Jaw#", 'Jaw"Open', "Jaw\nOpen"])
def test_target_names_that_cannot_be_columns(tmp_path, name):
    path = tmp_path / "m.json"
    path.write_text(json.dumps({"mouth_open": [[name, 1.0]]}))
    with pytest.raises(InputError) as e:
        load_mapping(path)
    assert str(e.value).startswith(f"{path}: mouth_open[0]: target name") and "rig_<name>" in str(e.value)


def test_cli_refuses_the_mapping_before_the_work(tmp_path):
    path = tmp_path / "m.json"
    path.write_text(json.dumps({"mouth_open": [["Jaw,Open", 1.0]]}))
    r = subprocess.run([sys.executable, "-m", "winded", "animate", str(CLIP_PER_CONVENTION["cmu_mb"]), "--mapping", str(path),
                        "-o", str(tmp_path / "out.csv")], capture_output=True, text=True, env=dict(os.environ), timeout=600)
    assert r.returncode == 2 and str(path) in r.stderr and "Traceback" not in r.stderr, r.stderr
    assert "mechanics" not in r.stderr  # no progress line of the long work came before the refusal


@pytest.mark.parametrize("weight", ["1" + "0" * 30, "1e400", "-1e400"])
def test_huge_weights_are_refused_not_crashed_on(tmp_path, weight):
    # found by bench/fuzz.py: a 31-digit integer weight made np.isfinite raise TypeError
    path = tmp_path / "m.json"
    path.write_text('{"mouth_open": [["Jaw_Open", ' + weight + "]]}")
    with pytest.raises(InputError, match=r"weight must be a number in \[-10, 10\]"):
        load_mapping(path)
