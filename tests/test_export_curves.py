"""CSV and JSON curve tables: round trips, units, metadata, versioning, bad input."""
from __future__ import annotations

import json

import numpy as np
import pytest

from winded.errors import InputError, ParameterError
from winded.export.curves import (FORMAT_VERSION, CurveTable, arkit_columns, read_csv, read_curves,
                                  read_json, write_csv, write_json)


def _table(rng, frames=240):
    t = np.arange(frames) / 60.0
    cols = {
        "power_w": rng.uniform(0, 900, frames),
        "power_w_per_kg": rng.uniform(0, 12, frames),
        "hr_bpm": 60 + 120 * rng.random(frames),
        "brows": rng.uniform(-1, 1, frames),
        "arkit_jawOpen": rng.random(frames),
        "arkit_mouthStretchLeft": rng.random(frames),
        "mouthClose": rng.random(frames) * 0.1,
    }
    cols["hr_bpm"][min(5, frames - 1)] = np.nan  # a missing sample
    units = {"power_w": "W", "power_w_per_kg": "W/kg", "hr_bpm": "1/min", "brows": "1",
             "arkit_jawOpen": "1", "arkit_mouthStretchLeft": "1", "mouthClose": "1"}
    meta = {"character": {"age": 31, "sex": "female"}, "clips": [{"name": "run", "start_s": 0.0}]}
    return CurveTable(time_s=t, columns=cols, units=units, meta=meta)


@pytest.mark.parametrize("fmt", ["csv", "json"])
def test_round_trip_keeps_values_units_order_and_meta(tmp_path, rng, fmt):
    table = _table(rng)
    path = tmp_path / f"curves.{fmt}"
    (write_csv if fmt == "csv" else write_json)(path, table)
    back = (read_csv if fmt == "csv" else read_json)(path)
    assert back.names == table.names
    assert back.units == table.units
    np.testing.assert_allclose(back.time_s, table.time_s, rtol=1e-8, atol=1e-12)
    for n in table.names:
        np.testing.assert_allclose(back.columns[n], table.columns[n], rtol=1e-8, atol=1e-12, equal_nan=True)
    assert np.isnan(back.columns["hr_bpm"][5])
    assert back.meta["character"] == {"age": 31, "sex": "female"}
    assert back.meta["winded_version"]
    assert read_curves(path).names == table.names


def test_csv_header_carries_units_and_version(tmp_path, rng):
    path = tmp_path / "c.csv"
    write_csv(path, _table(rng, 3))
    lines = path.read_text().splitlines()
    assert lines[0] == f"# winded-curves {FORMAT_VERSION}"
    assert lines[1].startswith("# meta: {")
    assert lines[2].split(",")[:3] == ["time_s [s]", "power_w [W]", "power_w_per_kg [W/kg]"]
    assert len(lines) == 3 + 3


def test_json_has_format_units_and_column_order(tmp_path, rng):
    path = tmp_path / "c.json"
    table = _table(rng, 4)
    write_json(path, table)
    doc = json.loads(path.read_text())
    assert doc["format"] == "winded-curves" and doc["format_version"] == FORMAT_VERSION
    assert doc["names"] == table.names
    assert doc["units"]["time_s"] == "s" and doc["units"]["power_w"] == "W"
    assert doc["columns"]["hr_bpm"][3] is None and len(doc["columns"]["hr_bpm"]) == 4
    assert doc["frame_count"] == 4


def test_arkit_columns_pick_prefixed_and_bare_names(rng):
    table = _table(rng, 10)
    names, w = arkit_columns(table)
    assert names == ["jawOpen", "mouthStretchLeft", "mouthClose"]
    np.testing.assert_array_equal(w[:, 0], table.columns["arkit_jawOpen"])
    np.testing.assert_array_equal(w[:, 2], table.columns["mouthClose"])


def test_table_validation():
    t = np.arange(3.0)
    with pytest.raises(ParameterError, match="strictly increasing"):
        CurveTable(np.array([0.0, 1.0, 1.0]), {}, {})
    with pytest.raises(ParameterError, match="no unit"):
        CurveTable(t, {"a": t}, {})
    with pytest.raises(ParameterError, match="shape"):
        CurveTable(t, {"a": np.zeros(2)}, {"a": "1"})
    with pytest.raises(ParameterError, match="not allowed"):
        CurveTable(t, {"a,b": t}, {"a,b": "1"})
    table = CurveTable(t, {"a": t}, {"a": "m"})
    with pytest.raises(ValueError):
        table.columns["a"][0] = 5  # frozen arrays


def test_failed_write_leaves_no_file(tmp_path):
    # NaN in the metadata is not representable in strict JSON: the write fails midway
    table = CurveTable(np.arange(3.0), {"a": np.arange(3.0)}, {"a": "1"}, {"x": float("nan")})
    with pytest.raises(ValueError):
        write_json(tmp_path / "x.json", table)
    with pytest.raises(ValueError):
        write_csv(tmp_path / "x.csv", table)
    assert list(tmp_path.iterdir()) == []


def test_bad_files_name_file_line_and_field(tmp_path, rng):
    good = tmp_path / "good.csv"
    write_csv(good, _table(rng, 5))
    lines = good.read_text().splitlines()

    bad = tmp_path / "bad_number.csv"
    lines2 = list(lines)
    lines2[5] = lines2[5].replace(lines2[5].split(",")[1], "fast", 1)
    bad.write_text("\n".join(lines2) + "\n")
    with pytest.raises(InputError, match=r"bad_number\.csv:6: field 'power_w' is 'fast'; expected a number"):
        read_csv(bad)

    short = tmp_path / "short.csv"
    short.write_text("\n".join(lines[:4] + [lines[4].rsplit(",", 1)[0]]) + "\n")
    with pytest.raises(InputError, match=r"short\.csv:5: \d+ fields; expected"):
        read_csv(short)

    nover = tmp_path / "nover.csv"
    nover.write_text("\n".join(lines[2:]) + "\n")
    with pytest.raises(InputError, match="missing '# winded-curves N' line"):
        read_csv(nover)

    newer = tmp_path / "newer.csv"
    newer.write_text("\n".join([f"# winded-curves {FORMAT_VERSION + 1}"] + lines[1:]) + "\n")
    with pytest.raises(InputError, match="newer than this winded reads"):
        read_csv(newer)

    j = tmp_path / "bad.json"
    j.write_text(json.dumps({"format": "winded-curves", "format_version": 1, "names": ["a"],
                             "units": {"a": "1"}, "time_s": [0, 1], "columns": {"a": [1]}}))
    with pytest.raises(InputError, match=r"field 'columns.a' has 1 values; expected 2"):
        read_json(j)
    j.write_text("{not json")
    with pytest.raises(InputError, match=r"bad\.json:1: not valid JSON"):
        read_json(j)
    with pytest.raises(InputError, match="expected .json or .csv"):
        read_curves(tmp_path / "x.txt")


def _winded(*args):
    import subprocess
    import sys
    return subprocess.run([sys.executable, "-m", "winded", *map(str, args)], capture_output=True, text=True, timeout=120)


def test_export_command_converts_between_curve_formats(tmp_path, rng):
    table = _table(rng, 30)
    src = tmp_path / "c.json"
    write_json(src, table)
    r = _winded("export", "csv", src, "-o", tmp_path / "c.csv")
    assert r.returncode == 0, r.stderr
    r = _winded("export", "json", tmp_path / "c.csv", "-o", tmp_path / "d.json")
    assert r.returncode == 0, r.stderr
    back = read_json(tmp_path / "d.json")
    assert back.names == table.names and back.units == table.units
    np.testing.assert_allclose(back.columns["power_w"], table.columns["power_w"], rtol=1e-8)

    bad = tmp_path / "bad.csv"
    bad.write_text("time_s [s],a [1]\n0,1\n")
    r = _winded("export", "json", bad, "-o", tmp_path / "e.json")
    assert r.returncode == 2
    assert r.stderr.strip().splitlines() == [f"winded: error: {bad}:1: missing '# winded-curves N' line; "
                                             "expected a winded-curves CSV"]
    assert not (tmp_path / "e.json").exists()


@pytest.mark.parametrize("meta, words", [('{"a": ' + "1" * 5000 + "}", "integer of 5000 digits"),
                                         ("[" * 100_000, "nested too deep")])
def test_hostile_meta_lines_are_one_line_errors(tmp_path, meta, words):
    # issue #12: a huge integer or deep nesting in the meta line gave ValueError/RecursionError
    from winded.export.curves import read_csv
    path = tmp_path / "c.csv"
    path.write_text(f"# winded-curves 1\n# meta: {meta}\ntime_s [s],x [1]\n0,1\n")
    with pytest.raises(InputError) as e:
        read_csv(path)
    assert str(e.value).startswith(f"{path}:2: not valid JSON") and words in str(e.value)


@pytest.mark.parametrize("frames,columns", [(240, 7), (0, 7), (3, 0), (0, 0)])
def test_json_text_is_the_documented_layout(rng, frames, columns):
    """json_bytes against the layout built value by value with Python's '%.9g' (null for
    missing): header, time_s, then one array per column, keys in the table's order."""
    from winded.export.curves import json_bytes

    full = _table(rng, max(frames, 1))
    names = full.names[:columns]
    table = CurveTable(time_s=full.time_s[:frames], columns={n: full.columns[n][:frames] for n in names},
                       units={n: full.units[n] for n in names}, meta=full.meta)

    def array(v):
        return "[" + ",".join("null" if not np.isfinite(x) else "%.9g" % x for x in v.tolist()) + "]"

    from winded import __version__

    head = {"format": "winded-curves", "format_version": FORMAT_VERSION, "winded_version": __version__,
            "frame_count": frames, "names": names, "units": {"time_s": "s", **table.units},
            "meta": {**table.meta, "winded_version": __version__}}
    want = (json.dumps(head, indent=1)[:-2] + ',\n "time_s": ' + array(table.time_s) + ',\n "columns": {'
            + ",".join(f'\n  {json.dumps(n)}: {array(table.columns[n])}' for n in names) + "\n }\n}\n")
    assert json_bytes(table).decode("ascii") == want
    doc = json.loads(want)
    assert doc["names"] == names and len(doc["time_s"]) == frames
