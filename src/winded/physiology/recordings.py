"""Heart-rate recordings: FIT (fitparse), TCX (xml.etree) and CSV (csv, header-detected).

`load_hr_recording(path) -> HRRecording` gives time (s from the first sample), HR (bpm; NaN
where the strap dropped out: missing or zero values), and power (W) and speed (m/s) when the
file has them.  FIT developer fields are read too (the Concept2 ErgIQ `Power`, `Speed` and
`Heart Rate` fields of rowing files), standard fields win.  The reader also keeps what the file
says about the athlete (FIT user_profile: weight, height, gender, resting HR, activity class)
and the sport, so benches can use them; nothing is guessed here.
"""
from __future__ import annotations

import csv
import datetime as _dt
import re
import struct
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from winded.errors import InputError


@dataclass(frozen=True)
class HRRecording:
    """A recording: arrays (K,), time_s strictly increasing from 0."""
    time_s: np.ndarray
    hr_bpm: np.ndarray
    """Heart rate, bpm; NaN = dropout."""
    power_w: np.ndarray | None
    speed_m_s: np.ndarray | None
    source: str
    sport: str = ""
    """'cycling', 'rowing', 'running', ... when the file says so."""
    altitude_m: np.ndarray | None = None
    distance_m: np.ndarray | None = None
    cadence_rpm: np.ndarray | None = None
    """Pedal (or stride/stroke) cadence, rpm, when the file has it; 0 = coasting."""
    temperature_c: np.ndarray | None = None
    """The device's temperature sensor (ambient air, warmed by sun and body), degC, when present."""
    athlete: dict = field(default_factory=dict)
    """From the file when present: mass_kg, height_m, sex, hr_rest_bpm, training_level."""
    start_utc: str = ""

    @property
    def duration_s(self) -> float:
        return float(self.time_s[-1] - self.time_s[0])

    def dropouts(self) -> int:
        return int(np.count_nonzero(~np.isfinite(self.hr_bpm)))


def load_hr_recording(path, *, require_hr: bool = True) -> HRRecording:
    """Read a FIT, TCX or CSV heart-rate recording (by suffix).  Bad files raise InputError.
    require_hr=False: a workout file of power or speed without heart rate is accepted too (its
    hr_bpm is then all NaN)."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: no such heart-rate recording")
    suffix = path.suffix.lower()
    readers = {".fit": _read_fit, ".tcx": _read_tcx, ".csv": _read_csv}
    if suffix not in readers:
        raise InputError(f"{path}: unknown recording format {suffix!r}; expected .fit, .tcx or .csv")
    return readers[suffix](path, require_hr)


# A recording is one session: the longest ultra-endurance events recorded on one device run
# about two days (Spartathlon cut-off 36 h); 48 h also bounds every per-second grid built from
# a recording (172,800 samples).  A stray timestamp (a row at t = 1e9 s, a FIT record months
# away) is refused with the gap that gives it away, not turned into gigabytes of grid.
MAX_SPAN_S = 48 * 3600.0
# Physiological bounds of the work inputs: world-class track sprinters reach a maximal power of
# about 1,600 W on a cycle ergometer (Dorel et al. 2005, Int J Sports Med 26:739, 1,600 +- 117 W);
# 3,000 W leaves a wide margin.  Speed: road descents are clocked at up to ~130 km/h (36 m/s).
POWER_W_RANGE = (0.0, 3000.0)
SPEED_M_S_RANGE = (0.0, 40.0)


def _check_span(path, t):
    span = float(t[-1] - t[0]) if np.all(np.isfinite(t[[0, -1]])) else float("inf")
    if span > MAX_SPAN_S:
        gaps = np.diff(t)
        k = int(np.argmax(np.where(np.isfinite(gaps), gaps, np.inf)))
        raise InputError(f"{path}: the samples span {span:.4g} s, more than {MAX_SPAN_S / 3600:.0f} h: the largest gap, "
                         f"{gaps[k]:.4g} s, lies between sample {k + 1} (t = {t[k]:.6g} s) and sample {k + 2} "
                         f"(t = {t[k + 1]:.6g} s); expected one session (a stray timestamp?)")


def _check_bounds(path, t, values, label, unit, rng):
    if values is None:
        return
    bad = np.flatnonzero(np.isfinite(values) & ((values < rng[0]) | (values > rng[1])))
    if bad.size:
        k = int(bad[0])
        raise InputError(f"{path}: {label} {values[k]:.6g} {unit} at t = {t[k]:.6g} s ({bad.size} sample(s) out of range); "
                         f"expected {rng[0]:g}..{rng[1]:g} {unit}")


def _finish(path, times, hr, power, speed, *, sport="", altitude=None, distance=None, cadence=None, athlete=None,
            start="", temperature=None, require_hr=True):
    t = np.asarray(times, dtype=float)
    if t.size < 2:
        raise InputError(f"{path}: fewer than 2 samples with a time; expected a recording of heart rate over time")
    if not np.all(np.isfinite(t)):
        raise InputError(f"{path}: a sample time is not finite; expected times in seconds")
    order = np.argsort(t, kind="stable")
    t = t[order]
    keep = np.r_[True, np.diff(t) > 0]  # duplicate timestamps: keep the first
    idx = order[keep]
    t = t[keep]

    def col(a):
        if a is None:
            return None
        a = np.asarray(a, dtype=float)[idx]
        return a if np.isfinite(a).any() else None

    _check_span(path, t)
    hr = np.asarray(hr, dtype=float)[idx]
    hr = np.where((hr > 0) & (hr < 260), hr, np.nan)  # 0 = strap lost contact
    if require_hr and not np.isfinite(hr).any():
        raise InputError(f"{path}: no heart-rate values; expected a heart_rate field")
    power, speed = col(power), col(speed)
    _check_bounds(path, t - t[0], power, "power", "W", POWER_W_RANGE)
    _check_bounds(path, t - t[0], speed, "speed", "m/s", SPEED_M_S_RANGE)
    return HRRecording(time_s=t - t[0], hr_bpm=hr, power_w=power, speed_m_s=speed, source=str(path),
                       sport=sport, altitude_m=col(altitude), distance_m=col(distance), cadence_rpm=col(cadence),
                       temperature_c=col(temperature), athlete=athlete or {},
                       start_utc=start)


# ---------------------------------------------------------------- FIT
def _read_fit(path: Path, require_hr: bool = True) -> HRRecording:
    import fitparse

    try:
        ff = fitparse.FitFile(str(path))
        messages = list(ff.get_messages(["record", "session", "sport", "user_profile"]))
    except (fitparse.FitParseError, EOFError, OSError, ValueError, KeyError, TypeError, IndexError, struct.error) as e:
        # fitparse raises TypeError/IndexError/struct.error on corrupted field definitions
        raise InputError(f"{path}: not a readable FIT file ({type(e).__name__}: {str(e)[:120]})") from None
    times, hr, power, speed, alt, dist, dist_dev, cad, temp = [], [], [], [], [], [], [], [], []
    sport, athlete = "", {}
    nan = float("nan")
    for m in messages:
        if m.name == "record":
            v = {}
            for d in m:  # standard fields first; developer fields fill the gaps
                if d.value is not None and (d.name not in v or v[d.name] is None):
                    v[d.name] = d.value
            ts = v.get("timestamp")
            if not isinstance(ts, _dt.datetime):
                continue
            times.append(ts.replace(tzinfo=_dt.timezone.utc).timestamp())

            def first(*names):
                for n in names:
                    x = v.get(n)
                    if isinstance(x, (int, float)):
                        return float(x)
                return nan
            hr.append(first("heart_rate", "Heart Rate"))
            power.append(first("power", "Power"))
            speed.append(first("enhanced_speed", "speed", "Speed"))
            alt.append(first("enhanced_altitude", "altitude"))
            dist.append(first("distance"))
            cad.append(first("cadence"))
            temp.append(first("temperature"))
            dist_dev.append(first("Distance"))  # developer field (Concept2 ErgIQ)
        elif m.name in ("session", "sport") and not sport:
            sub, sp = m.get_value("sub_sport"), m.get_value("sport")
            if sub in ("indoor_rowing",):
                sport = "rowing"
            elif isinstance(sp, str) and sp not in ("generic", "fitness_equipment"):
                sport = sp
            elif sub == "indoor_cycling":
                sport = "cycling"
        elif m.name == "user_profile":
            w, h, g = m.get_value("weight"), m.get_value("height"), m.get_value("gender")
            r, ac, age = m.get_value("resting_heart_rate"), m.get_value("activity_class"), m.get_value("age")
            if isinstance(w, (int, float)) and w > 0:
                athlete["mass_kg"] = float(w)
            if isinstance(h, (int, float)) and h > 0:
                athlete["height_m"] = float(h)
            if g in ("male", "female"):
                athlete["sex"] = g
            if isinstance(r, (int, float)) and r > 0:
                athlete["hr_rest_bpm"] = float(r)
            if isinstance(ac, (int, float)) and ac > 0:
                athlete["training_level"] = min(float(ac) / 10.0, 10.0)  # FIT activity_class: 0-100 (x10)
            if isinstance(age, (int, float)) and age > 0:
                athlete["age_years"] = float(age)
    if not times:
        raise InputError(f"{path}: FIT file has no record messages with a timestamp")
    # some devices write a constant standard distance next to a live developer one: keep the live one
    if np.nanmax(np.r_[dist_dev, 0.0]) > np.nanmax(np.r_[dist, 0.0]):
        dist = dist_dev
    start = _dt.datetime.fromtimestamp(min(times), _dt.timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ")
    if not sport and np.isfinite(power).any():
        sport = "cycling"
    return _finish(path, times, hr, power, speed, sport=sport, altitude=alt, distance=dist, cadence=cad, athlete=athlete,
                   require_hr=require_hr,
                   start=start, temperature=temp)


# ---------------------------------------------------------------- TCX
def _local(tag: str) -> str:
    return tag.rsplit("}", 1)[-1]


def _parse_iso(text: str, where: str) -> float:
    s = text.strip()
    if s.endswith("Z"):
        s = s[:-1] + "+00:00"
    try:
        d = _dt.datetime.fromisoformat(s)
    except ValueError:
        raise InputError(f"{where}: bad time {text!r}; expected ISO 8601 like 2013-02-06T12:11:14Z") from None
    if d.tzinfo is None:
        d = d.replace(tzinfo=_dt.timezone.utc)
    return d.timestamp()


def _read_tcx(path: Path, require_hr: bool = True) -> HRRecording:
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as e:
        raise InputError(f"{path}:{e.position[0]}: not valid TCX/XML ({e})") from None
    sport = ""
    for el in root.iter():
        if _local(el.tag) == "Activity":
            sport = (el.get("Sport") or "").lower()
            sport = {"biking": "cycling"}.get(sport, sport)
            break
    times, hr, power, speed, alt, dist, cad = [], [], [], [], [], [], []
    nan = float("nan")
    for i, tp in enumerate(el for el in root.iter() if _local(el.tag) == "Trackpoint"):
        vals = {}
        for el in tp.iter():
            name = _local(el.tag)
            if name == "HeartRateBpm":
                for sub in el:
                    if _local(sub.tag) == "Value":
                        vals["hr"] = sub.text
            elif name in ("Time", "Speed", "Watts", "AltitudeMeters", "DistanceMeters", "Cadence"):
                vals[name] = el.text
        if "Time" not in vals:
            continue
        where = f"{path}: trackpoint {i + 1}"
        times.append(_parse_iso(vals["Time"], where))

        def num(key, label):
            x = vals.get(key)
            if x is None or not x.strip():
                return nan
            try:
                return float(x)
            except ValueError:
                raise InputError(f"{where}: {label} {x!r} is not a number") from None
        hr.append(num("hr", "HeartRateBpm"))
        power.append(num("Watts", "Watts"))
        speed.append(num("Speed", "Speed"))
        alt.append(num("AltitudeMeters", "AltitudeMeters"))
        dist.append(num("DistanceMeters", "DistanceMeters"))
        cad.append(num("Cadence", "Cadence"))
    if not times:
        raise InputError(f"{path}: no Trackpoint with a Time; expected a TCX activity")
    if not sport and np.isfinite(power).any():
        sport = "cycling"
    return _finish(path, times, hr, power, speed, sport=sport, altitude=alt, distance=dist, cadence=cad,
                   require_hr=require_hr)


# ---------------------------------------------------------------- CSV
_TIME_REL = ("t_s", "time_s", "elapsed_s", "seconds", "secs", "time")
_TIME_ABS = ("timestamp_utc", "timestamp", "datetime", "date_time")
_HR = ("heart_rate_bpm", "heart_rate", "heartrate", "hr_bpm", "hr", "heart rate", "bpm", "pulse")
_POWER = ("power_w", "power", "watts")
_SPEED = ("speed_m_s", "enhanced_speed", "speed")
_ALT = ("altitude_m", "enhanced_altitude", "altitude", "elevation")
_DIST = ("distance_m", "distance")
_CAD = ("cadence_rpm", "cadence")
_TEMP = ("temperature_c", "temperature", "temp")
_TZ_WORD = re.compile(r"\s[A-Z]{3,4}\s(?=\d{4}$)")  # 'Sun Sep 25 06:00:22 PDT 2011'


def _pick(header, names):
    low = [h.strip().lower() for h in header]
    for n in names:
        if n in low:
            return low.index(n)
    return None


def _abs_time(text: str, where: str) -> float:
    s = text.strip()
    if re.match(r"^\d{4}-\d{2}-\d{2}", s):
        return _parse_iso(s.replace(" ", "T", 1), where)
    s2 = _TZ_WORD.sub(" ", s)  # the zone word is constant within a file: only differences matter
    for fmt in ("%a %b %d %H:%M:%S %Y", "%d/%m/%Y %H:%M:%S", "%m/%d/%Y %H:%M:%S"):
        try:
            return _dt.datetime.strptime(s2, fmt).replace(tzinfo=_dt.timezone.utc).timestamp()
        except ValueError:
            pass
    raise InputError(f"{where}: cannot read time {text!r}; expected seconds or a date-time")


def _read_csv(path: Path, require_hr: bool = True) -> HRRecording:
    from winded.textfile import read_text_file

    rows = list(csv.reader(read_text_file(path, what="a heart-rate CSV").splitlines()))
    if not rows:
        raise InputError(f"{path}: empty CSV; expected a header with time and heart-rate columns")
    header = rows[0]
    i_hr = _pick(header, _HR)
    i_rel, i_abs = _pick(header, _TIME_REL), _pick(header, _TIME_ABS)
    if i_hr is None and require_hr:
        raise InputError(f"{path}:1: no heart-rate column; expected one of {', '.join(_HR)}")
    if i_rel is None and i_abs is None:
        raise InputError(f"{path}:1: no time column; expected one of {', '.join(_TIME_REL + _TIME_ABS)}")
    cols = {"p": _pick(header, _POWER), "v": _pick(header, _SPEED), "a": _pick(header, _ALT), "d": _pick(header, _DIST),
            "c": _pick(header, _CAD), "T": _pick(header, _TEMP)}
    times, hr = [], []
    data = {k: [] for k in cols}
    nan = float("nan")
    for ln, row in enumerate(rows[1:], start=2):
        if not row or all(not c.strip() for c in row):
            continue
        where = f"{path}:{ln}"

        def num(i, label):
            if i is None or i >= len(row) or not row[i].strip():
                return nan
            try:
                return float(row[i])
            except ValueError:
                raise InputError(f"{where}: column {header[i]!r} ({label}) = {row[i]!r} is not a number") from None
        if i_rel is not None:
            t = num(i_rel, "time, s")
        else:
            t = _abs_time(row[i_abs], where) if i_abs < len(row) and row[i_abs].strip() else nan
        if not np.isfinite(t):
            continue
        times.append(t)
        hr.append(num(i_hr, "heart rate, bpm"))
        for k, i in cols.items():
            data[k].append(num(i, k))
    return _finish(path, times, hr, data["p"], data["v"], altitude=data["a"], distance=data["d"], require_hr=require_hr,
                   cadence=data["c"], temperature=data["T"], sport="cycling" if np.isfinite(data["p"]).any() else "")
