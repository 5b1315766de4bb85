"""The whole offline pipeline on one session timeline: motion -> humanoid -> body ->
mechanics -> physiology -> expression -> retarget.

A session chains clips (each looped `loop` times, followed by `rest_after_s` of rest) because
real efforts last minutes and most clips last seconds.  Mechanics are computed per clip at the
clip's own frame rate (zero-phase filtering needs the whole clip), looped, and resampled onto
one uniform session timeline (`fps`, default the first clip's rate); rest is zero mechanical
power with the last pose held.  Physiology and expression then run once over the whole
timeline, so the body state carries over from clip to clip.

`prepare()` does the slow part (reading and mapping motions, building bodies) once, so the
preview can recompute a character change quickly with `animate(prepared, character)`.
"""
from __future__ import annotations

import functools

from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Sequence

import numpy as np

from winded.character import Character
from winded.errors import ParameterError, check_range
from winded.motion import Motion

Progress = Callable[[str, float], None]
"""progress(stage, fraction 0..1): the library reports, the CLI renders."""


def _no_progress(stage: str, fraction: float) -> None:
    pass


@dataclass(frozen=True)
class ClipSpec:
    """One clip of a session: a motion file (BVH, FBX, glTF/GLB, VRM, VRMA) or an in-memory
    Motion, looped, then rest; `take` picks the file's animation (None: ReadOptions.take)."""

    path: Path | None = None
    motion: Motion | None = None
    loop: int = 1
    rest_after_s: float = 0.0
    label: str = ""
    take: str | None = None

    def __post_init__(self):
        if (self.path is None) == (self.motion is None):
            raise ParameterError("a clip needs exactly one of a path or a motion")
        if not isinstance(self.loop, int) or not 1 <= self.loop <= 10000:
            raise ParameterError(f"loop count must be an integer from 1 to 10000, got {self.loop!r}")
        check_range("rest after clip", self.rest_after_s, 0, 24 * 3600, unit="s")

    @property
    def name(self) -> str:
        if self.label:
            return self.label
        return self.path.name if self.path is not None else self.motion.source


@dataclass(frozen=True)
class ReadOptions:
    """How motion files are read (see winded.motion.load.load_motion): `fps` overrides a BVH
    header's frame rate, `sample_fps` is the sampling rate of FBX and glTF animations, `take`
    their animation (stack) by name."""

    unit: str | float | None = None
    fps: float | None = None
    skip_frames: int | str | None = "auto"
    bone_map: dict | None = None
    take: str | None = None
    sample_fps: float | None = None


@dataclass(frozen=True)
class PreparedClip:
    spec: ClipSpec
    motion: Motion
    humanoid: object  # winded.humanoid.HumanoidMap


@dataclass(frozen=True)
class Prepared:
    clips: tuple[PreparedClip, ...]
    read: ReadOptions


def prepare(clips: Sequence[ClipSpec], *, read: ReadOptions = ReadOptions(),
            progress: Progress = _no_progress) -> Prepared:
    """Read and map every clip (the part of the work that does not depend on the character)."""
    from winded.humanoid import map_humanoid
    from winded.motion.load import load_motion

    if not clips:
        raise ParameterError("a session needs at least one clip")
    out = []
    for i, spec in enumerate(clips):
        progress(f"reading {spec.name}", i / len(clips))
        if spec.motion is not None:
            motion = spec.motion
        else:
            motion = load_motion(spec.path, unit=read.unit, fps=read.fps, skip_frames=read.skip_frames,
                                 take=spec.take if spec.take is not None else read.take, sample_fps=read.sample_fps)
        hmap = map_humanoid(motion.skeleton, bone_map=read.bone_map, source=str(spec.path or motion.source))
        out.append(PreparedClip(spec, motion, hmap))
    progress("reading", 1.0)
    return Prepared(tuple(out), read)


@dataclass(frozen=True)
class ClipPlacement:
    """Where a clip sits on the session timeline (for the preview's body view)."""

    name: str
    start_s: float
    end_s: float          # end of its loops (rest follows until the next clip)
    clip_duration_s: float
    motion: Motion         # as used (height-scaled)


@dataclass(frozen=True)
class Session:
    """Result of `animate`: every stage's output on one uniform timeline."""

    time_s: np.ndarray
    mechanics: object      # winded.mechanics.Mechanics
    physiology: object     # winded.physiology.Physiology
    expression: object     # winded.expression.Expression
    arkit_names: tuple[str, ...]
    arkit_weights: np.ndarray  # (F, 52), 0..1
    character: Character
    placements: tuple[ClipPlacement, ...]
    info: dict = field(default_factory=dict)
    mapping: dict | None = None
    """A custom-rig mapping (winded.retarget.load_mapping): its targets become `rig_` curves."""

    @property
    def dt_s(self) -> float:
        return float(self.time_s[1] - self.time_s[0]) if len(self.time_s) > 1 else 0.0

    @property
    def duration_s(self) -> float:
        return float(len(self.time_s) * self.dt_s)

    @functools.cached_property
    def cues(self) -> list:
        """The breath cues of the session (winded.breath.breath_cues), computed once."""
        from winded.breath import breath_cues
        return breath_cues(self._table(with_body_breath=False))

    def table(self):
        """Every curve as a CurveTable (names, units, metadata) for the exporters, with the
        breathing body curves (winded.breath.BODY_CURVES) at the end."""
        return self._table(with_body_breath=True)

    def _table(self, *, with_body_breath: bool):
        from winded.export.curves import CurveTable
        from winded.expression import COMPONENTS

        m, p, e = self.mechanics, self.physiology, self.expression
        cols: dict[str, np.ndarray] = {}
        units: dict[str, str] = {}

        def add(name, values, unit):
            cols[name] = np.asarray(values, dtype=float)
            units[name] = unit

        add("power_w", m.power_w, "W")
        add("power_w_per_kg", m.power_w_per_kg, "W/kg")
        add("work_j", m.work_j, "J")
        for region, values in m.power_w_by_region.items():
            add(f"power_{region}_w", values, "W")
        add("nhr", p.nhr, "1")
        add("hr_bpm", p.hr_bpm, "1/min")
        add("vo2_ml_kg_min", p.vo2_ml_kg_min, "ml/kg/min")
        add("vo2_pct_max", p.vo2_pct_max, "%")
        add("respiration_rate_bpm", p.respiration_rate_bpm, "breaths/min")
        add("ventilation_l_min", p.ventilation_l_min, "L/min")
        add("energy_kcal_min", p.energy_kcal_min, "kcal/min")
        add("energy_kcal", p.energy_kcal, "kcal")
        add("epoc_ml_kg", p.epoc_ml_kg, "ml/kg")
        add("fatigue", p.fatigue, "1")
        for k, name in enumerate(COMPONENTS):
            add(name, e.components[:, k], "1" if name != "brows" else "1 (-1 raised .. 1 lowered)")
        for name, values in e.events.items():
            add(f"event_{name}", values, "1")
        add("breath_cycle", e.breath_cycle, "1")
        for k, name in enumerate(self.arkit_names):
            add(f"arkit_{name}", self.arkit_weights[:, k], "1")
        from winded.retarget import apply_mapping, to_facs

        for au, values in to_facs(e.components, e.events, breath_cycle=e.breath_cycle).items():
            add(f"facs_{au}", values, "1")
        if self.mapping is not None:
            names, weights = apply_mapping(e.components, e.events, self.mapping, breath_cycle=e.breath_cycle)
            for k, name in enumerate(names):
                add(f"rig_{name}", weights[:, k], "1")
        if with_body_breath:
            from winded.breath import BODY_CURVE_UNITS, breath_body_curves

            for name, values in breath_body_curves(CurveTable(time_s=self.time_s, columns=cols, units=units),
                                                   self.cues).items():
                add(name, values, BODY_CURVE_UNITS[name])
        meta = {
            "character": self.character.to_flat(),
            "clips": [{"name": pl.name, "start_s": pl.start_s, "end_s": pl.end_s} for pl in self.placements],
            "fps": 1.0 / self.dt_s if self.dt_s else None,
            "event_times_s": {k: list(map(float, v)) for k, v in e.event_times.items()},
            **self.info,
        }
        return CurveTable(time_s=self.time_s.copy(), columns=cols, units=units, meta=meta)

    def summary(self) -> dict:
        from winded.expression import COMPONENTS

        p, e = self.physiology, self.expression
        active = {name: float(np.mean(np.abs(e.components[:, k]) > 0.1)) for k, name in enumerate(COMPONENTS)}
        return {
            "duration_s": self.duration_s,
            "frames": int(len(self.time_s)),
            "mean_power_w_per_kg": float(np.mean(self.mechanics.power_w_per_kg)),
            "peak_hr_bpm": float(np.max(p.hr_bpm)),
            "peak_nhr": float(np.max(p.nhr)),
            "peak_epoc_ml_kg": float(np.max(p.epoc_ml_kg)),
            "energy_kcal": float(p.energy_kcal[-1]),
            "active_fraction": active,
            "puffs": len(e.event_times.get("breath_puff", [])),
            "gulps": len(e.event_times.get("gulp", [])),
        }


@dataclass(frozen=True)
class HeartInputs:
    """Optional heart inputs: a measured recording (replaces the model) or steering samples."""

    recording_path: Path | None = None
    recording_offset_s: float = 0.0
    """recording time = session time + offset."""
    nhr_keyframes: tuple[tuple[float, float], ...] = ()
    fit_path: Path | None = None
    """A `winded fit-heart` file whose fitted constants replace the defaults for this character."""
    fit_recording: int = 0


def _height_scaled(motion: Motion, character: Character) -> Motion:
    if not character.height_given:
        return motion
    standing = motion.info.get("standing_height_m")
    if not standing:
        return motion
    return motion.scaled(character.person.height_m / float(standing))


def session_mechanics(prepared: Prepared, character: Character, *, fps: float | None = None,
                      method: str = "segments", cutoff_hz: float = 6.0, window_s: float = 1.0,
                      progress: Progress = _no_progress):
    """Mechanics of every clip, looped and placed with rests on one uniform timeline."""
    from winded.body import build_body
    from winded.mechanics import Mechanics, compute_mechanics

    first = prepared.clips[0].motion
    fps = float(fps) if fps is not None else first.fps
    check_range("session fps", fps, 1, 1000, unit="Hz")
    dt_s = 1.0 / fps

    pieces, placements, start_s = [], [], 0.0
    n_clips = len(prepared.clips)
    for i, pc in enumerate(prepared.clips):
        progress(f"mechanics of {pc.spec.name}", i / n_clips)
        motion = _height_scaled(pc.motion, character)
        body = build_body(motion, pc.humanoid, mass_kg=character.person.mass_kg,
                          sex=character.person.sex, loads=character.loads)
        mech = compute_mechanics(motion, body, method=method, cutoff_hz=cutoff_hz, window_s=window_s)
        clip_s = motion.duration_s
        loops_s = clip_s * pc.spec.loop
        pieces.append(("clip", start_s, loops_s, mech, clip_s))
        placements.append(ClipPlacement(pc.spec.name, start_s, start_s + loops_s, clip_s, motion))
        start_s += loops_s
        if pc.spec.rest_after_s > 0:
            pieces.append(("rest", start_s, pc.spec.rest_after_s, mech, clip_s))
            start_s += pc.spec.rest_after_s
    progress("mechanics", 1.0)

    n_frames = max(int(round(start_s * fps)), 2)
    time_s = np.arange(n_frames) * dt_s
    parts = []
    for kind, t0, length_s, mech, clip_s in pieces:
        sel = (time_s >= t0) & (time_s < t0 + length_s)
        if not np.any(sel):
            continue
        local = time_s[sel] - t0
        if kind == "clip":
            # loop: wrap into the clip; the mechanics are per-frame rates so wrapping is seamless
            local = np.mod(local, clip_s)
            parts.append(mech.resampled(local).retimed(time_s[sel]))
        else:
            parts.append(mech.resampled(np.full(local.shape, mech.time_s[-1])).at_rest().retimed(time_s[sel]))
    return Mechanics.concatenate(parts), tuple(placements)


def clip_warnings(prepared: Prepared) -> dict:
    """{"warnings": [...]} of the readers' warnings on the clips (winded.errors.warn), for a
    session's metadata (the CSV/JSON meta); {} when there are none."""
    warned = [w for pc in prepared.clips for w in pc.motion.info.get("warnings", [])]
    return {"warnings": warned} if warned else {}


def animate(clips: Sequence[ClipSpec] | Prepared, character: Character, *, fps: float | None = None,
            heart: HeartInputs = HeartInputs(), read: ReadOptions = ReadOptions(),
            method: str = "segments", cutoff_hz: float = 6.0, mapping: dict | None = None,
            progress: Progress = _no_progress) -> Session:
    """Run the whole pipeline for one character over a chained session of clips.

    mapping : optional custom-rig mapping (`winded.retarget.load_mapping`); its target curves
        are added to the session's table as `rig_<name>` columns."""
    from winded.expression import express
    from winded.physiology import simulate
    from winded.retarget import ARKIT_NAMES, to_arkit

    if character.engine not in (None, "rules"):  # a bad face model is refused before the long work too
        from winded.expression import _resolve_engine
        _resolve_engine(character.engine)  # cached: express() reuses it
    recording = None
    if heart.recording_path is not None:  # read (and refused) before the long work
        from winded.physiology import load_hr_recording

        recording = load_hr_recording(heart.recording_path)
    prepared = clips if isinstance(clips, Prepared) else prepare(clips, read=read, progress=progress)
    mech, placements = session_mechanics(prepared, character, fps=fps, method=method,
                                         cutoff_hz=cutoff_hz, progress=progress)
    progress("physiology", 0.0)
    steer = None
    if heart.nhr_keyframes:
        from winded.physiology import Steer

        keys = np.asarray(heart.nhr_keyframes, dtype=float)
        steer = Steer.keyframes(keys[:, 0], keys[:, 1])
    params = None
    if heart.fit_path is not None:
        from winded.physiology.fitted import fitted_params

        params = fitted_params(heart.fit_path, character.person, character.heart_model,
                               recording=heart.fit_recording)
    phys = simulate(mech.power_w_per_kg, mech.time_s, character.person, model=character.heart_model,
                    steer=steer, recording=recording, recording_offset_s=heart.recording_offset_s,
                    params=params)
    progress("expression", 0.5)
    expr = express(mech, phys, character)
    weights = to_arkit(expr.components, expr.events, breath_cycle=expr.breath_cycle)
    progress("done", 1.0)
    info = {"method": method, "cutoff_hz": cutoff_hz}
    info.update(clip_warnings(prepared))
    if heart.recording_path is not None:
        info["hr_recording"] = str(heart.recording_path)
    return Session(time_s=mech.time_s, mechanics=mech, physiology=phys, expression=expr,
                   arkit_names=tuple(ARKIT_NAMES), arkit_weights=weights, character=character,
                   placements=placements, info=info, mapping=mapping)
