"""Hostile heart recordings (issue #12): a corrupted FIT field definition, one stray timestamp,
absurd power values and a bad --hr-recording are one-line errors, in bounded memory, before
the long work starts."""
from __future__ import annotations

import importlib.util
import io
import os
import random
import resource
import subprocess
import sys

import fitparse
import pytest

from conftest import CLIP_PER_CONVENTION, REPO, SHARED_DATA
from winded.errors import InputError
from winded.physiology import load_hr_recording

HR_CSV = SHARED_DATA / "metabolic" / "hr_ramp.hr.csv"


def _fuzz_module():
    spec = importlib.util.spec_from_file_location("winded_bench_fuzz", REPO / "bench" / "fuzz.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_corrupted_fit_field_definition_is_one_clear_error(tmp_path):
    # the first of a seeded series of mutations of the shared FIT file (re-framed, CRCs fixed)
    # on which fitparse itself fails with something other than FitParseError (a TypeError
    # from a corrupted field definition): found by bench/fuzz.py
    fz = _fuzz_module()
    seed = fz._small_fit()
    rng = random.Random(5)
    for _ in range(3000):
        data = fz._fit_fixed(fz.mutate(rng, seed, [seed]))
        try:
            list(fitparse.FitFile(io.BytesIO(data)).get_messages(["record", "session", "sport", "user_profile"]))
        except (fitparse.FitParseError, EOFError, OSError, ValueError, KeyError):
            continue
        except Exception as e:  # noqa: BLE001 -- what fitparse raises here is the point
            raw = e
            break
    else:
        pytest.fail("no case where fitparse raises a non-FitParseError was found")
    assert not isinstance(raw, fitparse.FitParseError)
    path = tmp_path / "corrupt.fit"
    path.write_bytes(data)
    with pytest.raises(InputError) as e:
        load_hr_recording(path)
    assert str(e.value).startswith(f"{path}: not a readable FIT file ({type(raw).__name__}")


def _csv_with(tmp_path, extra_rows, header="time_s,heart_rate_bpm"):
    rows = HR_CSV.read_text().splitlines()[1:200]
    path = tmp_path / "rec.csv"
    path.write_text("\n".join([header, *rows, *extra_rows]) + "\n")
    return path


def test_one_stray_timestamp_is_refused_with_the_gap_in_bounded_memory(tmp_path):
    path = _csv_with(tmp_path, ["1e9,130"])
    before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    with pytest.raises(InputError) as e:
        load_hr_recording(path)
    msg = str(e.value)
    assert "more than 48 h" in msg and "between sample 199" in msg and "t = 1e+09 s" in msg, msg
    assert resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - before < 200_000  # KiB: no per-second grid of 1e9 s


def test_absurd_power_is_refused(tmp_path):
    rows = HR_CSV.read_text().splitlines()[1:100]
    path = tmp_path / "p.csv"
    path.write_text("time_s,heart_rate_bpm,power_w\n" + "\n".join(f"{r},{1e12 if i == 50 else 150}" for i, r in enumerate(rows)) + "\n")
    with pytest.raises(InputError, match=r"power 1e\+12 W at t = 50 s .*expected 0\.\.3000 W"):
        load_hr_recording(path)


def _run(*args, timeout=600):
    env = dict(os.environ)
    return subprocess.run([sys.executable, "-m", "winded", *map(str, args)], capture_output=True, text=True,
                          env=env, timeout=timeout)


def test_fit_heart_refuses_1e12_watts(tmp_path):
    rows = HR_CSV.read_text().splitlines()[1:]
    path = tmp_path / "p.csv"
    path.write_text("time_s,heart_rate_bpm,power_w\n" + "\n".join(f"{r},{1e12 if i > 300 else 100}" for i, r in enumerate(rows)) + "\n")
    r = _run("fit-heart", path, "-o", tmp_path / "fit.json", "-q")
    assert r.returncode == 2 and "power 1e+12 W" in r.stderr and "Traceback" not in r.stderr, r.stderr
    assert not (tmp_path / "fit.json").exists()


def test_bad_hr_recording_is_refused_before_the_mechanics(tmp_path):
    from winded.character import Character
    from winded.pipeline import ClipSpec, HeartInputs, animate
    stages = []
    bad = _csv_with(tmp_path, ["1e9,130"])
    with pytest.raises(InputError, match="more than 48 h"):
        animate([ClipSpec(path=CLIP_PER_CONVENTION["cmu_mb"])], Character(), heart=HeartInputs(recording_path=bad),
                progress=lambda stage, f: stages.append(stage))
    assert stages == []  # nothing read, nothing computed
