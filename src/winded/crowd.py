"""Crowds: N characters doing the same session, each with its own body, face, seed and offset.

Public surface:
- `CrowdSpec(count, ranges={field: (lo, hi)}, sex_mix={sex: weight}, seed, offset_max_s)`
- `sample_characters(base, spec) -> list[Character]` (seeded: the same spec gives the same crowd)
- `sample_offsets(spec) -> (N,) s`
- `animate_crowd(prepared_or_clips, characters, *, fps, offsets_s, ...) -> Crowd`
  (`Crowd.sessions`: one `winded.pipeline.Session` per character; `Crowd.summary_rows()`).

Work is shared where it is exactly the same (docs/crowd.md):
- mechanics: a body's segment masses and inertias are de Leva fractions of the body mass
  (winded.body), so without loads every energy and power is proportional to the body mass and
  power per kg does not depend on it.  One session's mechanics is computed per distinct
  (sex, height) and scaled to each member's mass; a member with loads (whose displaced mass is
  not proportional to the body mass) gets its own body, once per distinct (sex, height, mass,
  loads).
- physiology: one vectorized step loop for all N characters
  (`winded.physiology.simulate.simulate_many`, the same blocks, `step` and interpolation as
  `simulate`), per heart model.
- expression and retarget: `winded.expression.express_many` (all members, vectorized over
  frames and members) and `winded.retarget.to_arkit` with a character axis (a few members a
  call, ARKIT_BLOCK_BYTES); each member equals its own `express` and `to_arkit`.

Offsets: a member with offset o s is o s into the session at t = 0 (the session wraps), so
every member shares one timeline of the same length and the exports line up frame for frame.
The shift is a whole number of frames (round(o fps)): a roll of the frames, no resampling.
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Sequence

import numpy as np

from winded.body import LOAD_KG_RANGE, Loads
from winded.character import EXPRESSIVENESS_RANGE, Character
from winded.physiology.person import AGE_YEARS_RANGE, HEIGHT_M_RANGE, MASS_KG_RANGE, TRAINING_LEVEL_RANGE
from winded.errors import ParameterError, check_range
from winded.physiology.person import SEXES

# field -> (name in messages, hard limits); the limits are the validators' own
# (winded.physiology.person, winded.body.Loads, winded.character.Character)
VARY_FIELDS = {
    "age": ("age", *AGE_YEARS_RANGE),
    "mass": ("mass", *MASS_KG_RANGE),
    "height": ("height", *HEIGHT_M_RANGE),
    "training_level": ("training level", *TRAINING_LEVEL_RANGE),
    "expressiveness": ("expressiveness scale", *EXPRESSIVENESS_RANGE),
    "mouth_stretch": ("expressiveness of mouth stretch", *EXPRESSIVENESS_RANGE),
    "mouth_open": ("expressiveness of mouth open", *EXPRESSIVENESS_RANGE),
    "eye_squint": ("expressiveness of eye squint", *EXPRESSIVENESS_RANGE),
    "brows": ("expressiveness of brows", *EXPRESSIVENESS_RANGE),
    "load_left": ("load in the left hand", *LOAD_KG_RANGE),
    "load_right": ("load in the right hand", *LOAD_KG_RANGE),
    "load_back": ("load on the back", *LOAD_KG_RANGE),
}
EXPRESSIVENESS_PARTS = ("mouth_stretch", "mouth_open", "eye_squint", "brows")
MAX_COUNT = 100_000
ARKIT_BLOCK_BYTES = 3 << 20
"""ARKit weights are made for as many members at a time as fit in 3 MiB.  numpy asks for huge
pages for arrays of 4 MiB and more, and on the shared machine first touching such memory is
5x slower than small arrays (751 MB: 1.47 s as one array, 0.26 s as 1000 arrays), which
outweighs the vectorization; the weights are the crowd's largest output."""


@dataclass(frozen=True)
class CrowdSpec:
    """How a crowd is drawn around a base character.

    count : number of characters, 1..100000
    ranges : {field: (lo, hi)} uniform ranges (lo == hi fixes the value); fields in VARY_FIELDS.
        `expressiveness` scales all four of the base's expressiveness values by one factor;
        `mouth_stretch` ... `brows` scale one each (both may be given: they multiply).
    sex_mix : {sex: weight} drawn per character; empty = every member keeps the base's sex
    seed : seed of the draws (same seed, same crowd); members' event seeds derive from it
    offset_max_s : start offsets drawn uniformly from [0, offset_max_s] s (0 = lock-step)
    """

    count: int
    ranges: dict = field(default_factory=dict)
    sex_mix: dict = field(default_factory=dict)
    seed: int = 0
    offset_max_s: float = 0.0

    def __post_init__(self):
        if not isinstance(self.count, (int, np.integer)) or not 1 <= self.count <= MAX_COUNT:
            raise ParameterError(f"crowd count must be an integer from 1 to {MAX_COUNT}, got {self.count!r}")
        if not isinstance(self.seed, (int, np.integer)) or self.seed < 0:
            raise ParameterError(f"crowd seed must be a non-negative integer, got {self.seed!r}")
        check_range("crowd offset_max_s", self.offset_max_s, 0, 24 * 3600, unit="s")
        for key, rng in self.ranges.items():
            if key not in VARY_FIELDS:
                raise ParameterError(f"crowd range {key!r} is not a varied field; expected one of {', '.join(VARY_FIELDS)}")
            try:
                lo, hi = (float(x) for x in rng)
            except (TypeError, ValueError):
                raise ParameterError(f"crowd range {key} must be two numbers (lo, hi), got {rng!r}") from None
            name, low, high = VARY_FIELDS[key]
            for v in (lo, hi):
                if not low <= v <= high:  # also rejects NaN
                    raise ParameterError(f"crowd range {key}={lo:g}:{hi:g}: {name} must be between {low} and {high}")
            if lo > hi:
                raise ParameterError(f"crowd range {key}={lo:g}:{hi:g}: the low end is above the high end")
        for sex, w in self.sex_mix.items():
            if sex not in SEXES:
                raise ParameterError(f"crowd sex mix: unknown sex {sex!r}; expected some of {', '.join(SEXES)}")
            check_range(f"crowd sex mix weight of {sex}", w, 0, 1e6)
        if self.sex_mix and sum(float(w) for w in self.sex_mix.values()) <= 0:
            raise ParameterError("crowd sex mix: the weights sum to 0; give at least one positive weight")


def sample_offsets(spec: CrowdSpec) -> np.ndarray:
    """Start offsets (N,) s, uniform in [0, offset_max_s], from their own stream of the seed."""
    rng = np.random.default_rng([int(spec.seed), 1])
    return rng.uniform(0.0, float(spec.offset_max_s), spec.count) if spec.offset_max_s > 0 else np.zeros(spec.count)


def sample_characters(base: Character, spec: CrowdSpec) -> list[Character]:
    """`spec.count` characters around `base`: varied fields drawn uniformly (in the fixed order
    of VARY_FIELDS, so adding a range does not reshuffle the others' order of draws), sex drawn
    from the mix, and each member's event seed drawn (so members do not gulp in unison)."""
    rng = np.random.default_rng([int(spec.seed), 0])
    n = spec.count
    draws = {}
    for key in VARY_FIELDS:
        if key in spec.ranges:
            lo, hi = (float(x) for x in spec.ranges[key])
            draws[key] = rng.uniform(lo, hi, n)
    if spec.sex_mix:
        names = sorted(spec.sex_mix)
        w = np.array([float(spec.sex_mix[s]) for s in names])
        sexes = np.asarray(names)[rng.choice(len(names), size=n, p=w / w.sum())]
    else:
        sexes = np.full(n, base.person.sex)
    seeds = rng.integers(0, 2**31 - 1, n)
    out = []
    base_expr = np.asarray(base.expressiveness, dtype=float)
    for i in range(n):  # building n small frozen objects (validated), not a numeric hot path
        person = base.person
        changes = {"sex": str(sexes[i])}
        for key, attr in (("age", "age_years"), ("mass", "mass_kg"), ("height", "height_m"),
                          ("training_level", "training_level")):
            if key in draws:
                changes[attr] = float(draws[key][i])
        person = replace(person, **changes)
        expr = base_expr * (draws["expressiveness"][i] if "expressiveness" in draws else 1.0)
        for k, part in enumerate(EXPRESSIVENESS_PARTS):
            if part in draws:
                expr[k] *= draws[part][i]
        loads = Loads(*(float(draws[k][i]) if k in draws else float(getattr(base.loads, a))
                        for k, a in (("load_left", "left_hand_kg"), ("load_right", "right_hand_kg"),
                                     ("load_back", "back_kg"))))
        try:
            out.append(replace(base, person=person, loads=loads,
                               expressiveness=tuple(float(x) for x in np.minimum(expr, 5.0)),
                               seed=int(seeds[i]), height_given=base.height_given or "height" in draws))
        except ParameterError as e:
            raise ParameterError(f"crowd character {i}: {e}") from None
    return out


@dataclass(frozen=True)
class Crowd:
    """Result of `animate_crowd`: one Session per character on one shared timeline."""

    sessions: tuple
    offsets_s: np.ndarray
    info: dict = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.sessions)

    def __getitem__(self, i):
        return self.sessions[i]

    def __iter__(self):
        return iter(self.sessions)

    def summary_rows(self) -> list[dict]:
        """One flat row per character: its parameters and summary figures."""
        from winded.expression import COMPONENTS

        rows = []
        for i, (s, off) in enumerate(zip(self.sessions, self.offsets_s)):
            c = s.character
            p = c.person
            sm = s.summary()
            row = {"index": i, "seed": c.seed, "offset_s": float(off), "age": p.age_years, "sex": p.sex,
                   "mass_kg": p.mass_kg, "height_m": p.height_m, "training_level": p.training_level}
            for name, v in zip(COMPONENTS, c.expressiveness):
                row[f"expressiveness_{name}"] = float(v)
            row.update(load_left_kg=c.loads.left_hand_kg, load_right_kg=c.loads.right_hand_kg,
                       load_back_kg=c.loads.back_kg)
            row.update(peak_hr_bpm=sm["peak_hr_bpm"], peak_nhr=sm["peak_nhr"],
                       peak_epoc_ml_kg=sm["peak_epoc_ml_kg"], energy_kcal=sm["energy_kcal"],
                       mean_power_w_per_kg=sm["mean_power_w_per_kg"])
            comps = s.expression.components
            for k, name in enumerate(COMPONENTS):
                row[f"mean_{name}"] = float(np.mean(comps[:, k]))
            row.update(puffs=sm["puffs"], gulps=sm["gulps"])
            rows.append(row)
        return rows


def _scaled(mech, mass_kg: float):
    """Mechanics of the same motion for a body of `mass_kg` without loads: energies and powers
    are proportional to the body mass (de Leva fractions), power per kg is unchanged."""
    k = mass_kg / mech.body_mass_kg
    return replace(mech, potential_j=mech.potential_j * k, kinetic_translational_j=mech.kinetic_translational_j * k,
                   kinetic_rotational_j=mech.kinetic_rotational_j * k, power_w=mech.power_w * k,
                   work_j=mech.work_j * k, power_w_by_region={r: v * k for r, v in mech.power_w_by_region.items()},
                   body_mass_kg=float(mass_kg), displaced_mass_kg=float(mass_kg))


def _rolled(mech, shift: int):
    """The session `shift` frames further on at t = 0 (wrapping); trailing work recomputed."""
    if shift == 0:
        return mech
    roll = lambda a: np.roll(a, -shift, axis=0)  # noqa: E731
    moved = replace(mech, potential_j=roll(mech.potential_j), kinetic_translational_j=roll(mech.kinetic_translational_j),
                    kinetic_rotational_j=roll(mech.kinetic_rotational_j))
    return moved._with_power(roll(mech.power_w), {r: roll(v) for r, v in mech.power_w_by_region.items()})


def _body_key(c: Character):
    loaded = (c.loads.left_hand_kg, c.loads.right_hand_kg, c.loads.back_kg) != (0.0, 0.0, 0.0)
    height = c.person.height_m if c.height_given else None
    return (c.person.sex, height, c.person.mass_kg if loaded else None,
            (c.loads.left_hand_kg, c.loads.right_hand_kg, c.loads.back_kg) if loaded else None)


def animate_crowd(clips, characters: Sequence[Character], *, fps: float | None = None,
                  offsets_s=None, read=None, method: str = "segments", cutoff_hz: float = 6.0,
                  progress=None, first_index: int = 0) -> Crowd:
    """Run the pipeline for every character over one chained session of clips.

    clips : sequence of `winded.pipeline.ClipSpec` or a `Prepared` (read once for all)
    characters : N Characters (e.g. `sample_characters`)
    fps : session frame rate, Hz (default: the first clip's)
    offsets_s : (N,) s >= 0, each member's start offset into the session (default 0)
    first_index : the first member's index in a larger crowd cut into parts (`winded.batch`),
        recorded as each member's `crowd_index`
    Returns a `Crowd`; member i equals `winded.pipeline.animate(clips, characters[i])` when its
    offset is 0 (tests/test_crowd.py)."""
    from winded.expression import express_many
    from winded.physiology.simulate import simulate_many
    from winded.pipeline import Prepared, ReadOptions, Session, _no_progress, clip_warnings, prepare, session_mechanics
    from winded.retarget import ARKIT_NAMES, to_arkit

    progress = progress or _no_progress
    characters = list(characters)
    n = len(characters)
    if n == 0:
        raise ParameterError("a crowd needs at least one character")
    offsets = np.zeros(n) if offsets_s is None else np.asarray(offsets_s, dtype=float).ravel()
    if offsets.shape != (n,):
        raise ParameterError(f"offsets_s needs one value per character ({n}), got {offsets.size}")
    if np.any(~np.isfinite(offsets)) or np.any(offsets < 0):
        raise ParameterError("offsets_s must be finite and >= 0 s")
    prepared = clips if isinstance(clips, Prepared) else prepare(clips, read=read or ReadOptions(), progress=progress)

    # mechanics: once per distinct body, scaled to each member's mass when there are no loads
    groups: dict = {}
    for i, c in enumerate(characters):
        groups.setdefault(_body_key(c), []).append(i)
    mechs: list = [None] * n
    placements: list = [None] * n
    for g, (key, members) in enumerate(groups.items()):
        progress(f"mechanics of body {g + 1}/{len(groups)}", g / len(groups))
        ref = characters[members[0]]
        mech, pl = session_mechanics(prepared, ref, fps=fps, method=method, cutoff_hz=cutoff_hz)
        for i in members:
            same = characters[i].person.mass_kg == ref.person.mass_kg
            mechs[i] = mech if (same or key[2] is not None) else _scaled(mech, characters[i].person.mass_kg)
            placements[i] = pl
    time_s = mechs[0].time_s
    dt_s = float(time_s[1] - time_s[0]) if time_s.size > 1 else 1.0
    shifts = np.rint(offsets / dt_s).astype(np.int64) % time_s.size
    mechs = [_rolled(m, int(s)) for m, s in zip(mechs, shifts)]

    # physiology: one vectorized step loop per heart model for all its members
    progress("physiology", 0.0)
    phys: list = [None] * n
    by_model: dict = {}
    for i, c in enumerate(characters):
        by_model.setdefault(c.heart_model, []).append(i)
    for model, members in by_model.items():
        power = np.stack([mechs[i].power_w_per_kg for i in members])
        for i, ph in zip(members, simulate_many(power, time_s, [characters[i].person for i in members], model=model)):
            phys[i] = ph

    progress("expression", 0.5)
    exprs = express_many(mechs, phys, characters)
    progress("retarget", 0.9)
    sessions = []
    block = max(1, ARKIT_BLOCK_BYTES // (8 * len(ARKIT_NAMES) * max(1, time_s.size)))
    for b in range(0, n, block):
        part = exprs[b:b + block]
        weights = to_arkit(np.stack([e.components for e in part]),
                           {k: np.stack([e.events[k] for e in part]) for k in part[0].events},
                           breath_cycle=np.stack([e.breath_cycle for e in part]))
        for i, expr, w in zip(range(b, b + len(part)), part, weights):
            info = {"method": method, "cutoff_hz": cutoff_hz, "crowd_index": first_index + i,
                    "offset_s": float(shifts[i] * dt_s), **clip_warnings(prepared)}
            sessions.append(Session(time_s=time_s, mechanics=mechs[i], physiology=phys[i], expression=expr,
                                    arkit_names=tuple(ARKIT_NAMES), arkit_weights=w, character=characters[i],
                                    placements=placements[i], info=info))
    progress("done", 1.0)
    return Crowd(tuple(sessions), shifts * dt_s,
                 {"bodies": len(groups), "characters": n, "heart_models": sorted(by_model)})
