"""The one motion type passed from readers (BVH, procedural, live) to the later stages.

Conventions (DESIGN.md section 2): SI units, world Y up, right-handed.  Quaternions are
scipy's scalar-last (x, y, z, w) order.
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np


@dataclass(frozen=True)
class Skeleton:
    """Joint hierarchy.

    names : tuple[str] [shape=(J,)]      joint names as in the source (End Sites are joints too,
                                          named "<parent>_End", flagged in `is_end_site`)
    parents : np.ndarray[int] [shape=(J,)]  parent index, -1 for the root; parents[j] < j
    offsets_m : np.ndarray [shape=(J, 3)]  rest offset from the parent joint, metres
    is_end_site : np.ndarray[bool] [shape=(J,)]
    humanoid : dict[str, str] | None        the file's own humanoid bone map {canonical: joint
                                          name} (VRM/VRMA), used exactly by map_humanoid; None
                                          when the file names no bones (they are then found by
                                          name conventions)
    """

    names: tuple[str, ...]
    parents: np.ndarray
    offsets_m: np.ndarray
    is_end_site: np.ndarray
    humanoid: dict | None = None

    @property
    def n_joints(self) -> int:
        return len(self.names)

    def index(self, name: str) -> int:
        return self.names.index(name)

    def children(self, j: int) -> list[int]:
        return [int(c) for c in np.flatnonzero(self.parents == j)]


@dataclass(frozen=True)
class Motion:
    """World-space motion of a skeleton, sampled at a constant frame time.

    positions_m : np.ndarray [shape=(F, J, 3)]   world joint positions, metres
    rotations_xyzw : np.ndarray [shape=(F, J, 4)] world joint orientations (x, y, z, w)
    dt_s : float > 0                              frame time, seconds
    source : str                                  file name or "<generated ...>"
    info : dict                                   what the reader decided: unit, scale,
                                                  fps source, skipped frames, ...
    """

    skeleton: Skeleton
    positions_m: np.ndarray
    rotations_xyzw: np.ndarray
    dt_s: float
    source: str = "<memory>"
    info: dict = field(default_factory=dict)

    @property
    def n_frames(self) -> int:
        return int(self.positions_m.shape[0])

    @property
    def fps(self) -> float:
        return 1.0 / self.dt_s

    @property
    def duration_s(self) -> float:
        return self.n_frames * self.dt_s

    @property
    def time_s(self) -> np.ndarray:
        """Frame times, seconds [shape=(F,)], starting at 0."""
        return np.arange(self.n_frames) * self.dt_s

    def trimmed(self, start: int = 0, stop: int | None = None) -> "Motion":
        """Frames [start:stop] as a new Motion."""
        sl = slice(start, stop)
        info = dict(self.info, trimmed=(start, stop))
        return replace(self, positions_m=self.positions_m[sl], rotations_xyzw=self.rotations_xyzw[sl], info=info)

    def scaled(self, factor: float) -> "Motion":
        """Uniformly scaled about the world origin (used to impose a character height)."""
        sk = replace(self.skeleton, offsets_m=self.skeleton.offsets_m * factor)
        return replace(self, skeleton=sk, positions_m=self.positions_m * factor,
                       info=dict(self.info, height_scale=float(factor)))
