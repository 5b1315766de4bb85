"""Readers of metabolic-cart exports for bench/metabolic_accuracy.py: each returns the bench's
columns (`time_s`, `vo2_ml_min` or `vo2_ml_kg_min`, `rr_per_min`, `ve_l_min`, `heart_rate_bpm`,
`speed_km_h`, `grade_pct`, `power_w`, `rest` (1 in a resting phase); NaN where a value is missing) and what the file says of
the person (age_years, sex, height_m, mass_kg; only what it holds).

Layouts as spiro reads them (R package smnnlt/spiro, R/spiro_import.R; its example files are the
shared ones, ../shared/data/metabolic/SOURCES.md):
- COSMED Excel (.xlsx): person in A1:B8 (label, value: Geschlecht/Sex, Alter/Age, Größe (cm)/
  Height (cm), Gewicht (kg)/Weight (Kg)); data from column J on, row 1 the names, row 2 the
  units, values from row 3 (blank rows skipped); t as a time of day (hh:mm:ss); Af/Rf, VE, VO2,
  HF/HR (0 = none), Speed (Kmh or Kmh*10), Grade, Power.  Read with openpyxl.
- Cortex MetaLyzer Excel 2003 XML (.xml, SpreadsheetML): person rows (Geschlecht/Sex,
  Geburtsdatum/Date of Birth, Größe/Height "178 cm", Gewicht/Weight "74,8kg", Startzeit/Start
  Time for the age); the data table is the row after the one whose first cell is "h:mm:ss"
  (names in the row above it, units in that row): t, V'O2 (L/min), AF/BF, V'E, HF/HR, P/WR (W),
  v (km/h).  Read with xml.etree (the format is plain XML; openpyxl reads only .xlsx).
- Vyntus CPX text (.txt, tab-separated, starts "ID-nummer:"): row 3 the names, row 4 the units,
  then one row per averaging interval; Tid (mm:ss), Last (W), HF, V'O2 (mL/min), V'O2/kg, V'E,
  BF.  No person but the mass, which spiro recovers as mean(V'O2 / V'O2/kg).
A bad file exits 2 with one line naming the file and what was expected (`fail`).
"""
from __future__ import annotations

import datetime as _dt
import re
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np


def fail(msg: str):
    print(msg, file=sys.stderr)
    raise SystemExit(2)


def seconds(value, where: str) -> float:
    """A cart's time cell (datetime.time, 'h:mm:ss', 'mm:ss', or seconds) in seconds."""
    if isinstance(value, _dt.time):
        return value.hour * 3600.0 + value.minute * 60.0 + value.second + value.microsecond * 1e-6
    if isinstance(value, _dt.timedelta):
        return value.total_seconds()
    if isinstance(value, (int, float)):
        return float(value)
    text = str(value).strip()
    parts = text.split(":")
    try:
        nums = [float(p.replace(",", ".")) for p in parts]
    except ValueError:
        fail(f"{where}: time {text!r}, expected h:mm:ss or mm:ss")
    s = 0.0
    for n in nums:
        s = 60.0 * s + n
    return s


def number(value) -> float:
    """A cell as a number (German decimal commas and units like '74,8kg' or '178 cm' accepted);
    NaN when empty or '-'."""
    if value is None:
        return float("nan")
    if isinstance(value, (int, float)):
        return float(value)
    m = re.match(r"\s*([-+]?\d+(?:[.,]\d+)?)", str(value))
    return float(m.group(1).replace(",", ".")) if m else float("nan")


def sex_of(text) -> str | None:
    t = str(text or "").strip().lower()
    if t.startswith(("m", "male")):
        return "male"
    if t.startswith(("w", "f", "k")):  # weiblich, female, kvinna
        return "female"
    return None


def _column(names, units, rows, want, where, *, scale_units=None):
    """Values (R,) of the first column named in `want` (NaN if absent), scaled by its unit."""
    for w in want:
        if w in names:
            j = names.index(w)
            v = np.array([number(r[j]) if j < len(r) else np.nan for r in rows])
            if scale_units:
                u = (units[j] or "").strip() if j < len(units) else ""
                if u not in scale_units:
                    fail(f"{where}: column {w!r} in {u!r}, expected one of {', '.join(scale_units)}")
                v = v * scale_units[u]
            return v
    return None


def _table(names, units, rows, where, time_of):
    """The bench's columns from a cart's table (names, units, rows of cells)."""
    t = np.array([time_of(r[names.index("t") if "t" in names else 0], f"{where}: row {i + 1}") for i, r in enumerate(rows)])
    vo2 = _column(names, units, rows, ("V'O2 (STPD)", "V'O2", "VO2"), where,
                  scale_units={"L/min": 1000.0, "l/min": 1000.0, "mL/min": 1.0, "ml/min": 1.0})
    rr = _column(names, units, rows, ("AF", "BF", "Af", "Rf"), where)
    if vo2 is None or rr is None:
        fail(f"{where}: no VO2 or breathing-rate column (names: {', '.join(n for n in names if n)})")
    out = {"time_s": t, "vo2_ml_min": vo2, "rr_per_min": rr}
    ve = _column(names, units, rows, ("V'E (BTPS)", "V'E", "VE"), where)
    if ve is not None:
        out["ve_l_min"] = ve
    hr = _column(names, units, rows, ("HF", "HR"), where)
    if hr is not None:
        out["heart_rate_bpm"] = np.where(hr > 0, hr, np.nan)  # carts write 0 without a strap
    speed = _column(names, units, rows, ("Speed", "v"), where)
    if speed is not None:
        j = names.index("Speed") if "Speed" in names else names.index("v")
        out["speed_km_h"] = speed / (10.0 if (units[j] or "").strip() == "Kmh*10" else 1.0)
    grade = _column(names, units, rows, ("Grade",), where)
    if grade is not None:
        out["grade_pct"] = grade
    power = _column(names, units, rows, ("Power", "P", "WR", "Last"), where)
    if power is not None and np.isfinite(power).any():
        out["power_w"] = power
    if "Phase" in names:  # a cart's resting phase: sitting or standing still, not unloaded pedalling
        j = names.index("Phase")
        out["rest"] = np.array([1.0 if str(r[j] if j < len(r) else "").strip().lower() in REST_PHASES else 0.0 for r in rows])
    ok = np.isfinite(t)
    out = {k: v[ok] for k, v in out.items()}
    if ok.sum() < 3 or np.any(np.diff(out["time_s"]) <= 0):
        fail(f"{where}: expected at least 3 rows with strictly increasing times")
    return out


REST_PHASES = ("ruhe", "rest", "resting", "baseline")
"""Phase labels of a resting measurement (Cortex 'Ruhe', COSMED 'REST'): the work there is rest
(1 MET), whatever an ergometer formula gives for 0 W (ACSM's cycling equation: 2 METs unloaded)."""


def _meta(pairs, *labels):
    for k, v in pairs:
        if str(k or "").strip().rstrip(":") in labels and v not in (None, ""):
            return v
    return None


def read_cosmed(path: Path):
    try:
        import openpyxl
    except ImportError:
        fail(f"{path}: reading COSMED Excel needs openpyxl (pip install openpyxl)")
    try:
        wb = openpyxl.load_workbook(path, read_only=True, data_only=True)
    except Exception as e:  # zipfile.BadZipFile, KeyError, InvalidFileException: all "not an xlsx"
        fail(f"{path}: not a readable Excel .xlsx ({type(e).__name__}: {e})")
    rows = [list(r) for r in wb.worksheets[0].iter_rows(values_only=True)]
    wb.close()
    if len(rows) < 4:
        fail(f"{path}: expected a COSMED sheet (person in A1:B8, data from column J)")
    pairs = [(r[0], r[1]) for r in rows[:8] if len(r) > 1]
    data = [r[9:] for r in rows]
    names = [str(x).strip() if x is not None else "" for x in data[0]]
    units = [str(x).strip() if x is not None else "" for x in data[1]]
    if "t" not in names:
        fail(f"{path}: row 1 from column J has no 't' column; expected a COSMED export")
    j = names.index("t")
    body = [r for r in data[2:] if j < len(r) and r[j] is not None]
    cols = _table(names, units, body, str(path), seconds)
    person = {}
    s = sex_of(_meta(pairs, "Geschlecht", "Sex"))
    if s:
        person["sex"] = s
    for key, labels, scale in (("age_years", ("Alter", "Age"), 1.0), ("height_m", ("Größe (cm)", "Height (cm)"), 0.01),
                               ("mass_kg", ("Gewicht (kg)", "Gewicht (Kg)", "Weight (Kg)", "Weight (kg)"), 1.0)):
        v = number(_meta(pairs, *labels))
        if np.isfinite(v):
            person[key] = v * scale
    return cols, person


_SS = "{urn:schemas-microsoft-com:office:spreadsheet}"


def _xml_rows(path: Path):
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as e:
        fail(f"{path}:{e.position[0]}: not valid XML ({e})")
    rows = []
    for row in root.iter(_SS + "Row"):
        cells = []
        for c in row.findall(_SS + "Cell"):
            idx = c.get(_SS + "Index")  # SpreadsheetML skips empty cells with ss:Index (1-based)
            if idx is not None:
                cells.extend([None] * (int(idx) - 1 - len(cells)))
            d = c.find(_SS + "Data")
            cells.append(None if d is None else d.text)
        rows.append(cells)
    if not rows:
        fail(f"{path}: no spreadsheet rows; expected a Cortex Excel XML export")
    return rows


def read_cortex(path: Path):
    rows = _xml_rows(path)
    start = next((i for i, r in enumerate(rows) if r and r[0] == "h:mm:ss"), None)
    if start is None or start == 0:
        fail(f"{path}: no data table (a row starting 'h:mm:ss' under the names); expected a Cortex export")
    names = [str(x or "").strip() for x in rows[start - 1]]
    units = [str(x or "").strip() for x in rows[start]]
    body = [r for r in rows[start + 1:] if r and r[0]]
    cols = _table(names, units, body, str(path), seconds)
    pairs = [(r[0], r[1]) for r in rows[:start] if len(r) > 1]
    person = {}
    s = sex_of(_meta(pairs, "Geschlecht", "Sex"))
    if s:
        person["sex"] = s
    h, m = number(_meta(pairs, "Größe", "Height")), number(_meta(pairs, "Gewicht", "Weight"))
    if np.isfinite(h):
        person["height_m"] = h / 100.0
    if np.isfinite(m):
        person["mass_kg"] = m
    born, test = _meta(pairs, "Geburtsdatum", "Date of Birth"), _meta(pairs, "Startzeit", "Start Time")
    try:
        b = _dt.datetime.strptime(str(born).strip(), "%d.%m.%Y")
        d = _dt.datetime.strptime(str(test).strip().split()[0], "%d.%m.%Y")
        person["age_years"] = round((d - b).days / 365.25, 1)
    except (TypeError, ValueError):
        pass
    return cols, person


def read_vyntus(path: Path):
    try:
        lines = path.read_text(encoding="latin-1").splitlines()
    except OSError as e:
        fail(f"{path}: cannot read ({e.strerror})")
    if len(lines) < 5 or not lines[0].startswith("ID-nummer"):
        fail(f"{path}: expected a Vyntus export (line 1 'ID-nummer:', line 3 names, line 4 units)")
    names = [x.strip() for x in lines[2].split("\t")]
    units = [x.strip() for x in lines[3].split("\t")]
    body = [ln.split("\t") for ln in lines[4:] if ln.strip()]
    names = ["t" if n == "Tid" else n for n in names]
    cols = _table(names, units, body, str(path), seconds)
    person = {}
    per_kg = _column(names, units, body, ("V'O2/kg",), str(path))
    if per_kg is not None:
        mass = cols["vo2_ml_min"] / per_kg[: cols["vo2_ml_min"].size]
        if np.isfinite(mass).any():
            person["mass_kg"] = round(float(np.nanmean(mass)), 1)  # as spiro recovers it
    return cols, person


READERS = {".xlsx": read_cosmed, ".xml": read_cortex, ".txt": read_vyntus}


def averaged_interval_s(t) -> float | None:
    """The averaging interval of a cart's time-averaged export (s), or None for breath-by-breath
    rows: averaged exports have one fixed interval (at least 80 % of the intervals within 0.01 s of
    the median), breaths do not (documented choice; the shared files: COSMED 10 s, Vyntus 60 s,
    ZAN and Cortex breath by breath)."""
    d = np.diff(np.asarray(t, dtype=float))
    if d.size < 2:
        return None
    med = float(np.median(d))
    return med if np.mean(np.abs(d - med) <= 0.01) >= 0.8 else None
