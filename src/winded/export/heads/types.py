"""The `Head` type shared by every source of heads, and what the sources share: vertex normals,
ARKit name matching, the display palette and the unit guess.

Coordinates: metres, Y up, the face looks along +Z (glTF's forward), the character's left is +X.
"""
from __future__ import annotations

import re
from dataclasses import dataclass, field

import numpy as np

from winded.errors import ParameterError


# ---------------------------------------------------------------- the Head type


@dataclass(frozen=True)
class Head:
    """A triangle mesh with morph targets.

    positions : (V, 3) float32, metres, neutral face.
    normals : (V, 3) float32, unit.
    indices : (T, 3) uint32 triangles, counter-clockwise seen from outside.
    targets : dict canonical ARKit name -> (V, 3) float32 position deltas (m) at weight 1.
    colors : (V, 3) float32 linear RGB 0..1 or None.
    name, source : labels; info : how it was read (scale, dropped parts, ignored files).
    """
    positions: np.ndarray
    normals: np.ndarray
    indices: np.ndarray
    targets: dict
    name: str = "head"
    source: str = ""
    colors: np.ndarray | None = None
    info: dict = field(default_factory=dict)

    def __post_init__(self):
        p = np.asarray(self.positions, dtype=np.float32)
        if p.ndim != 2 or p.shape[1] != 3 or p.shape[0] == 0:
            raise ParameterError(f"head positions must be (V, 3) with V > 0, got {p.shape}")
        n = np.asarray(self.normals, dtype=np.float32)
        if n.shape != p.shape:
            raise ParameterError(f"head normals must be {p.shape} like positions, got {n.shape}")
        idx = np.asarray(self.indices)
        if idx.ndim != 2 or idx.shape[1] != 3 or idx.size == 0:
            raise ParameterError(f"head indices must be (T, 3) with T > 0, got {idx.shape}")
        if idx.min() < 0 or idx.max() >= p.shape[0]:
            raise ParameterError(f"head indices must lie in 0..{p.shape[0] - 1}")
        targets = {}
        for k, d in self.targets.items():
            d = np.asarray(d, dtype=np.float32)
            if d.shape != p.shape:
                raise ParameterError(f"head target {k!r} has shape {d.shape}; expected {p.shape} like positions")
            targets[str(k)] = d
        c = None
        if self.colors is not None:
            c = np.asarray(self.colors, dtype=np.float32)
            if c.shape != p.shape:
                raise ParameterError(f"head colors must be {p.shape} like positions, got {c.shape}")
        object.__setattr__(self, "positions", p)
        object.__setattr__(self, "normals", n)
        object.__setattr__(self, "indices", idx.astype(np.uint32))
        object.__setattr__(self, "targets", targets)
        object.__setattr__(self, "colors", c)

    @property
    def target_names(self) -> list[str]:
        return list(self.targets)

    def deformed(self, weights: dict) -> np.ndarray:
        """(V, 3) positions with the named targets applied at the given weights."""
        p = self.positions.astype(np.float64)
        for name, w in weights.items():
            if name in self.targets and w:
                p = p + float(w) * self.targets[name]
        return p


def vertex_normals(positions: np.ndarray, indices: np.ndarray) -> np.ndarray:
    """(V, 3) area-weighted unit vertex normals of a triangle mesh (unused vertices: +Z)."""
    p = np.asarray(positions, dtype=np.float64)
    tri = np.asarray(indices, dtype=np.int64)
    fn = np.cross(p[tri[:, 1]] - p[tri[:, 0]], p[tri[:, 2]] - p[tri[:, 0]])  # length = 2 * area
    n = np.zeros_like(p)
    for c in range(3):      # bincount: a scatter-add far faster than np.add.at
        for k in range(3):
            n[:, k] += np.bincount(tri[:, c], weights=fn[:, k], minlength=len(p))
    length = np.linalg.norm(n, axis=1, keepdims=True)
    out = np.where(length > 1e-20, n / np.maximum(length, 1e-20), np.array([0.0, 0.0, 1.0]))
    return out.astype(np.float32)


# ---------------------------------------------------------------- name matching

_SIDE = re.compile(r"(?i)(?:[_.\s-]?(left|right|l|r))$")


def match_arkit_names(names) -> dict:
    """Map source shape names to canonical ARKit names.

    Returns {source name: (canonical name, scale)}.  A sided name whose unsided form is the
    ARKit shape (ICT's ``browInnerUp_L``/``_R``, ``cheekPuff_L``/``_R``) maps to that shape with
    scale 1; the caller sums the halves.  Unknown names are left out.
    """
    from winded.retarget import ARKIT_NAMES, canonical_arkit_name

    arkit = set(ARKIT_NAMES)
    out = {}
    for n in names:
        c = canonical_arkit_name(n)
        if c is None:
            m = _SIDE.search(n)
            if m and m.start() > 0:
                c = canonical_arkit_name(n[:m.start()])
                if c is not None and (c + "Left" in arkit or c + "Right" in arkit):
                    c = None  # a sided shape must keep its side
        if c is not None:
            out[n] = c
    return out

# display colours (linear RGB) of the procedural head, reused for the parts of OBJ heads
_SKIN = np.array([0.80, 0.58, 0.47])
_LIP = np.array([0.62, 0.28, 0.28])
_BROW = np.array([0.22, 0.15, 0.11])
_SCLERA = np.array([0.92, 0.92, 0.90])
_IRIS = np.array([0.20, 0.33, 0.45])
_PUPIL = np.array([0.03, 0.03, 0.03])
_MOUTH_IN = np.array([0.28, 0.06, 0.07])
_TEETH = np.array([0.93, 0.91, 0.84])


def _unit_scale(positions: np.ndarray, scale) -> float:
    if scale is not None:
        s = float(scale)
        if not (np.isfinite(s) and s > 0):
            raise ParameterError(f"head scale must be a positive number (metres per file unit), got {scale!r}")
        return s
    # a head is 0.15-0.3 m across; files in centimetres (ICT FaceKit) are 15-40 units across
    extent = float(np.max(np.ptp(positions, axis=0)))
    return 0.01 if extent > 3.0 else 1.0



from winded.gltfio import MAX_GLTF_FILE_BYTES as MAX_HEAD_FILE_BYTES  # noqa: E402 (one limit for heads and glTF)


def check_head_file(path, *, max_bytes: int = MAX_HEAD_FILE_BYTES) -> int:
    """The size of `path` if it is a regular file of at most `max_bytes`, else InputError
    (`winded.gltfio.check_file`)."""
    from winded.gltfio import check_file
    return check_file(path, max_bytes=max_bytes, what="head file")


def check_head_arrays(source, positions, indices, targets: dict, normals=None) -> None:
    """Refuse a head that would turn into nonsense or a crash further on: non-finite
    positions, normals or target deltas, triangles referring to missing vertices."""
    from winded.errors import InputError

    if not np.all(np.isfinite(positions)):
        raise InputError(f"{source}: vertex positions contain NaN or infinity")
    if normals is not None and not np.all(np.isfinite(normals)):
        raise InputError(f"{source}: vertex normals contain NaN or infinity")
    if len(indices) and (indices.min() < 0 or indices.max() >= len(positions)):
        raise InputError(f"{source}: a triangle refers to vertex {int(indices.max()) if indices.max() >= len(positions) else int(indices.min())}; "
                         f"the mesh has vertices 0..{len(positions) - 1}")
    for name, d in targets.items():
        if not np.all(np.isfinite(d)):
            raise InputError(f"{source}: morph target {name!r} contains NaN or infinity")
