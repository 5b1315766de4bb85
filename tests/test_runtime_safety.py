"""libwinded is memory- and UB-clean: its C tests (bad arguments, NaN/infinite/huge poses,
times going backwards, gaps, idle) and the BVH example run under AddressSanitizer +
UndefinedBehaviorSanitizer (Debian's clang and compiler-rt, installed by install.sh --test) and
under valgrind memcheck without a report; the loaders' libFuzzer harness runs briefly from a
seed corpus without a finding (the long run is in docs/runtime.md)."""
from __future__ import annotations

import subprocess
import sys

from conftest import MOCAP
from runtime_support import built


def _poses(tmp_path):
    out = tmp_path / "clip.poses"
    r = subprocess.run([sys.executable, "-m", "winded.native", "poses", str(MOCAP / "cmu_max" / "131_03.bvh"), "-o", str(out)],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    return out


def test_c_tests_and_example_under_address_and_undefined_behaviour_sanitizers(tmp_path):
    d = built("asan", ("-DCMAKE_C_COMPILER=clang", "-DWINDED_SANITIZE=ON"), ("test_winded", "bvh_character"))
    env = {"ASAN_OPTIONS": "detect_leaks=1:abort_on_error=0:exitcode=23", "UBSAN_OPTIONS": "print_stacktrace=1",
           "PATH": "/usr/bin:/bin"}
    r = subprocess.run([str(d / "test_winded")], capture_output=True, text=True, timeout=900, env=env)
    assert r.returncode == 0 and "libwinded API tests passed" in r.stdout, r.stderr[-3000:]
    assert "runtime error" not in r.stderr and "AddressSanitizer" not in r.stderr, r.stderr[-3000:]
    r = subprocess.run([str(d / "bvh_character"), str(_poses(tmp_path)), "2"], capture_output=True, text=True,
                       timeout=900, env=env)
    assert r.returncode == 0 and "HR" in r.stdout, r.stderr[-3000:]
    assert "runtime error" not in r.stderr and "AddressSanitizer" not in r.stderr, r.stderr[-3000:]


def test_c_tests_and_example_under_valgrind_memcheck(tmp_path):
    d = built("debug", (), ("test_winded", "bvh_character"))
    vg = ["valgrind", "--tool=memcheck", "--error-exitcode=31", "--leak-check=full", "--errors-for-leak-kinds=all", "-q"]
    # the C tests' short mode (fewer frames: valgrind runs them ~50x slower), then the example
    for cmd in ([str(d / "test_winded"), "short"], [str(d / "bvh_character"), str(_poses(tmp_path)), "1"]):
        r = subprocess.run(vg + cmd, capture_output=True, text=True, timeout=1800)
        assert r.returncode == 0, (cmd, r.stderr[-3000:])
        assert "ERROR SUMMARY" not in r.stderr or "ERROR SUMMARY: 0 errors" in r.stderr, r.stderr[-3000:]


def test_loader_fuzz_harness_finds_nothing_in_a_short_run(tmp_path):
    import numpy as np

    from winded import native
    from winded.expression.learned import COMPONENTS, ComponentSVR, FaceModel

    d = built("fuzz", ("-DCMAKE_C_COMPILER=clang", "-DWINDED_FUZZ=ON"), ("fuzz_loaders",))
    corpus = tmp_path / "corpus"
    corpus.mkdir()
    r = np.random.default_rng(0)
    model = FaceModel(np.zeros(4), np.ones(4), {c: ComponentSVR(r.normal(size=(3, 4)), r.normal(size=3), 0.1, 0.5, 1.0, 0.02)
                                                for c in COMPONENTS})
    native.write_face_model(model, tmp_path / "m.wdface")
    (corpus / "model").write_bytes(b"\x01" + (tmp_path / "m.wdface").read_bytes())  # the loader path
    (corpus / "config").write_bytes(b"\xff" + bytes(range(256)) * 4)                 # the options / frames path
    res = subprocess.run([str(d / "fuzz_loaders"), "-max_total_time=10", "-print_final_stats=1", str(corpus)],
                         capture_output=True, text=True, timeout=600, cwd=tmp_path)
    assert res.returncode == 0, res.stderr[-3000:]
    assert "Done" in res.stderr and "ERROR" not in res.stderr, res.stderr[-3000:]
    runs = int(next(ln.rsplit(":", 1)[1] for ln in res.stderr.splitlines() if ln.startswith("stat::number_of_executed_units")))
    assert runs > 1000
