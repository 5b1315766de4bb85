"""What the preview serves: one session of clips, recomputed for a character, as the page's
payload, the head, the exports and the character file.

The slow, character-independent work (reading and mapping the clips, loading the head) is done
once in `PreviewModel.__init__` through `winded.pipeline.prepare`; a character change runs
`winded.pipeline.animate(prepared, character)` again (mechanics, physiology, expression,
retarget) and re-encodes the payload.

Payload arrays are float32, little-endian, base64 inside the JSON (``{"b64": ..., "shape":
[...]}``): encoding 3,600 frames x 52 weights this way costs about a millisecond, while
writing them as JSON numbers costs tens of milliseconds and three times the bytes.  The page
gets the curves at most at `PAGE_MAX_FPS` (it interpolates between frames) and the body at
`BODY_FPS`, so a 120 fps clip does not cost twice the payload of a 60 fps one.
"""
from __future__ import annotations

import base64
import json
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np

from winded.character import Character, save_character
from winded.errors import ParameterError

PAGE_MAX_FPS = 60.0
"""Highest rate of the curves sent to the page, Hz (the display refresh it animates at)."""
BODY_FPS = 30.0
"""Rate of the joint positions sent for the body view, Hz (the page interpolates to 60)."""

EXPORT_FORMATS = ("csv", "json", "glb", "livelink", "blender")
"""The formats of `winded animate` that the preview's export offers (its exporter table's names)."""

# The plotted series: (key, label, unit, group, where in the session).  Groups are the page's
# plots: power; heart (HR and NHR); breathing and recovery (respiration, EPOC); the components.
SERIES = (
    ("power_w_per_kg", "power", "W/kg", "power", ("mechanics", "power_w_per_kg")),
    ("hr_bpm", "HR", "bpm", "heart", ("physiology", "hr_bpm")),
    ("nhr", "NHR", "1", "heart", ("physiology", "nhr")),
    ("respiration_rate_bpm", "respiration", "breaths/min", "breath", ("physiology", "respiration_rate_bpm")),
    ("epoc_ml_kg", "EPOC", "ml/kg", "breath", ("physiology", "epoc_ml_kg")),
    ("mouth_stretch", "mouth stretch", "1", "components", ("components", 0)),
    ("mouth_open", "mouth open", "1", "components", ("components", 1)),
    ("eye_squint", "eye squint", "1", "components", ("components", 2)),
    ("brows", "brows", "1 (-1 raised .. 1 lowered)", "components", ("components", 3)),
)


def b64_array(a, dtype: str = "<f4") -> dict:
    """{"b64": base64 of float32 (or `dtype`) little-endian bytes, "shape": [...]} of an array;
    "dtype" is added when it is not float32."""
    a = np.ascontiguousarray(np.asarray(a, dtype=dtype))
    d = {"b64": base64.b64encode(a.tobytes()).decode("ascii"), "shape": list(a.shape)}
    if dtype != "<f4":
        d["dtype"] = dtype
    return d


def decode_b64_array(d: dict) -> np.ndarray:
    """Inverse of `b64_array` (for tests and tools)."""
    return np.frombuffer(base64.b64decode(d["b64"]), dtype=d.get("dtype", "<f4")).reshape(d["shape"])


def _breath_curves(session) -> dict:
    """{"chest_deg", "clavicle_deg"} (F,) of the session (winded.breath.breath_body_curves)."""
    c = session.table().columns
    return {"chest_deg": c["breath_chest_deg"], "clavicle_deg": c["breath_clavicle_deg"]}


def _breath_joints(skeleton) -> dict | None:
    from winded.breath import breath_joints
    from winded.errors import InputError
    from winded.humanoid import map_humanoid

    try:
        return breath_joints(map_humanoid(skeleton))
    except InputError:
        return None


def body_key(session) -> str:
    """Identifies the body motion of a session (it changes with the character's height only)."""
    return ";".join(f"{pl.name}:{pl.motion.info.get('height_scale', 1.0):.6f}" for pl in session.placements)


@dataclass(frozen=True)
class Result:
    """One computed state of the preview.

    generation : int       the request generation that produced it (0 = at start-up)
    character : Character
    session : winded.pipeline.Session
    payload : bytes        the JSON the page reads (GET /api/session)
    compute_s : float      pipeline wall time, s
    encode_s : float       payload encoding wall time, s
    """

    generation: int
    character: Character
    session: object
    payload: bytes
    compute_s: float
    encode_s: float


class PreviewModel:
    """A session of clips and a head, recomputed per character.

    clips : ClipSpec list (as for `winded.pipeline.animate`)
    head : path of a head (GLB/glTF or OBJ folder, see `winded.export.heads.load_head`) or None
        for winded's procedural head
    fps : session frame rate, Hz (None: the first clip's, as `winded animate`)
    read : winded.pipeline.ReadOptions for BVH clips
    """

    def __init__(self, clips: Sequence, *, head: str | Path | None = None, fps: float | None = None,
                 read=None, progress=None):
        from winded.export.heads import load_head, procedural_head
        from winded.pipeline import ReadOptions, prepare

        self.fps = fps
        kwargs = {"read": read if read is not None else ReadOptions()}
        if progress is not None:
            kwargs["progress"] = progress
        self.prepared = prepare(list(clips), **kwargs)
        self.head = load_head(head) if head is not None else procedural_head()
        self.head_label = str(head) if head is not None else "winded procedural head"
        self._head_glb: bytes | None = None
        self._bodies: dict[str, bytes] = {}  # body_key -> GET /api/body bytes (a few heights)

    # ------------------------------------------------------------------ computing

    def compute(self, character: Character, check=None, *, generation: int = 0) -> Result:
        """Run the pipeline for `character`; `check(stage, fraction)` may raise to stop early."""
        from winded.pipeline import animate

        t0 = time.perf_counter()
        kwargs = {"fps": self.fps}
        if check is not None:
            kwargs["progress"] = check
        session = animate(self.prepared, character, **kwargs)
        t1 = time.perf_counter()
        if check is not None:
            check("encoding", 0.0)
        payload = self.payload(session, character, generation=generation, compute_s=t1 - t0)
        t2 = time.perf_counter()
        return Result(generation, character, session, payload, t1 - t0, t2 - t1)

    def payload(self, session, character: Character, *, generation: int, compute_s: float) -> bytes:
        """The page's JSON (see docs/preview.md, GET /api/session)."""
        t = np.asarray(session.time_s, dtype=np.float64)
        dt = session.dt_s or 1.0
        step = max(1, int(round((1.0 / dt) / PAGE_MAX_FPS)))
        sel = slice(0, None, step)
        p = session.physiology
        sources = {"mechanics": session.mechanics, "physiology": p}
        series = []
        for key, label, unit, group, (where, attr) in SERIES:
            if where == "components":
                values = session.expression.components[:, attr]
            else:
                values = getattr(sources[where], attr)
            series.append({"key": key, "label": label, "unit": unit, "group": group,
                           "data": b64_array(np.asarray(values)[sel])})
        summary = session.summary()
        moving = [int(k) for k in np.flatnonzero(np.any(session.arkit_weights != 0, axis=0))]
        doc = {
            "generation": generation,
            "character": character.to_flat(),
            "duration_s": float(t[-1] + dt),
            "fps": float(1.0 / dt),
            "page_fps": float(1.0 / (dt * step)),
            "time_s": b64_array(t[sel]),
            "series": series,
            # only the ARKit columns that move (the rest are 0 throughout): a third of the bytes
            "arkit": {"names": [session.arkit_names[k] for k in moving],
                      "weights": b64_array(session.arkit_weights[sel][:, moving])},
            "events": {k: [float(x) for x in v] for k, v in session.expression.event_times.items()},
            # breathing in the body view: chest extension and clavicle elevation, degrees (winded.breath)
            "breath": {k: b64_array(v[sel]) for k, v in _breath_curves(session).items()},
            "clips": [{"name": pl.name, "start_s": float(pl.start_s), "end_s": float(pl.end_s)}
                      for pl in session.placements],
            "body_key": body_key(session),
            "summary": summary,
            "timing": {"compute_s": compute_s},
            "head": {"source": self.head_label, "targets": self.head.target_names,
                     "n_vertices": int(self.head.positions.shape[0]),
                     "n_triangles": int(self.head.indices.shape[0])},
        }
        return json.dumps(doc, separators=(",", ":"), allow_nan=False).encode("utf-8")

    def body_payload(self, session) -> bytes:
        """`body(session)`, cached by body_key (the last 4)."""
        k = body_key(session)
        if k not in self._bodies:
            if len(self._bodies) >= 4:
                self._bodies.pop(next(iter(self._bodies)))
            self._bodies[k] = self.body(session)
        return self._bodies[k]

    @staticmethod
    def body(session) -> bytes:
        """GET /api/body: per clip, the skeleton and its joint positions at about BODY_FPS.  The
        page loops a clip between start_s and end_s and holds its last pose until the next clip.
        Only the height changes it, so the page fetches it again when `body_key` changes."""
        out = []
        placements = list(session.placements)
        for i, pl in enumerate(placements):
            m = pl.motion
            step = max(1, int(round(m.fps / BODY_FPS)))
            pos = m.positions_m[::step]
            sk = m.skeleton
            next_start = placements[i + 1].start_s if i + 1 < len(placements) else None
            out.append({
                "name": pl.name, "start_s": float(pl.start_s), "end_s": float(pl.end_s),
                "next_start_s": None if next_start is None else float(next_start),
                "clip_duration_s": float(pl.clip_duration_s), "fps": float(m.fps / step),
                "joints": list(sk.names), "parents": [int(x) for x in sk.parents],
                "end_site": [bool(x) for x in sk.is_end_site],
                "positions": b64_array(pos),
                "breath_joints": _breath_joints(sk),
            })
        doc = {"body_key": body_key(session), "clips": out}
        return json.dumps(doc, separators=(",", ":"), allow_nan=False).encode("utf-8")

    @staticmethod
    def poses(session, character: Character) -> bytes:
        """GET /api/poses: the session as the pose stream the page's own runtime computes from
        (runtime/wasm, the page's "compute: in page" mode): per session frame its time and either
        a pose (the humanoid bones' world positions and rotations of the clip frame playing
        then, looped as the session loops it) or nothing (a rest: the runtime's idle step), and
        the library's options of the character.  The clips are already height-scaled, so the
        options say height_given 0 (no second rescale in the page)."""
        from dataclasses import replace

        from winded.native import humanoid_columns, option_dict

        t = np.asarray(session.time_s, dtype=np.float64)
        pose_of = np.full(len(t), -1, dtype=np.int64)  # row of the stream's poses, -1 = idle
        positions, rotations, bones, n = [], [], None, 0
        for pl in session.placements:
            m = pl.motion
            names, joints = humanoid_columns(m)
            if bones is None:
                bones = names
            elif names != bones:
                raise ParameterError(f"clip {pl.name}: its humanoid bones differ from the first clip's; "
                                     "the page's runtime takes one skeleton per session")
            sel = np.flatnonzero((t >= pl.start_s) & (t < pl.end_s))
            k = np.minimum(np.rint(np.mod(t[sel] - pl.start_s, pl.clip_duration_s) / m.dt_s).astype(int), m.n_frames - 1)
            positions.append(m.positions_m[k][:, joints])
            rotations.append(m.rotations_xyzw[k][:, joints])
            pose_of[sel] = n + np.arange(len(sel))
            n += len(sel)
        doc = {
            "bones": bones, "mode": "world", "fps": float(1.0 / (session.dt_s or 1.0)),
            "options": option_dict(replace(character, height_given=False)),
            "t_s": b64_array(t, dtype="<f8"), "pose_of": b64_array(pose_of, dtype="<f8"),
            "positions": b64_array(np.concatenate(positions)), "rotations": b64_array(np.concatenate(rotations)),
        }
        return json.dumps(doc, separators=(",", ":"), allow_nan=False).encode("utf-8")

    # ------------------------------------------------------------------ files

    def head_glb(self) -> bytes:
        """The head with its morph targets (no animation that matters: the page drives the weights)."""
        if self._head_glb is None:
            from winded.export.gltf import glb_bytes

            names = self.head.target_names
            self._head_glb = glb_bytes(self.head, names, np.array([0.0, 1.0]), np.zeros((2, len(names))),
                                       name="neutral")
        return self._head_glb

    def export(self, session, fmt: str) -> tuple[bytes, str, str]:
        """(file bytes, file name, content type) of `session` in one of `EXPORT_FORMATS`,
        written by the same exporters as `winded animate`."""
        from winded.export import EXPORTERS

        if fmt not in EXPORT_FORMATS:
            raise ParameterError(f"format must be one of {', '.join(EXPORT_FORMATS)}, got {fmt!r}")
        exp = EXPORTERS[fmt]
        name = f"winded{exp.suffix}"
        with tempfile.TemporaryDirectory(prefix="winded-preview-") as d:
            path = Path(d) / name
            exp.write(session, path, head=self.head)
            data = path.read_bytes()
        ctype = {"csv": "text/csv; charset=utf-8", "livelink": "text/csv; charset=utf-8",
                 "json": "application/json", "glb": "model/gltf-binary",
                 "blender": "text/x-python; charset=utf-8"}[fmt]
        return data, name, ctype

    @staticmethod
    def character_file(character: Character, fmt: str) -> tuple[bytes, str, str]:
        """A character file (TOML or JSON) that `winded animate --character` reads."""
        if fmt not in ("toml", "json"):
            raise ParameterError(f"character file format must be toml or json, got {fmt!r}")
        name = f"character.{fmt}"
        with tempfile.TemporaryDirectory(prefix="winded-preview-") as d:
            path = Path(d) / name
            save_character(character, path)
            data = path.read_bytes()
        ctype = "application/toml; charset=utf-8" if fmt == "toml" else "application/json"
        return data, name, ctype
