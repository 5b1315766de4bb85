"""Retarget the expression (4 components + events + breathing cycle) to rigs.

- `ARKIT_NAMES`: the 52 ARKit blend shapes, canonical camelCase, in Apple's order (the order
  of ARFaceAnchor.BlendShapeLocation in Apple's documentation, also Unreal's ARFaceBlendShape
  enum: eyeBlinkLeft = 0 ... browDownLeft = 41, cheekPuff = 46, tongueOut = 51).  Note the
  Live Link Face CSV uses another column order (JawRight before JawLeft): parse by name.
- `canonical_arkit_name(name)`: accepts any case, `_L`/`_R`, Left/Right, PascalCase (Live
  Link), separators; returns the canonical name or None.
- `to_arkit(components, events, breath_cycle=None) -> (F, 52)` following DESIGN.md section 2.
- `to_facs(...) -> {AU: (F,)}` action-unit intensities 0..1.
  Both also take leading axes, e.g. a crowd's (N, F, 4) components with (N, F) events ->
  (N, F, 52): one matrix product for all members, each equal to its own call.
- `load_mapping(path)`, `apply_mapping(components, events, mapping, breath_cycle=None)` for any
  other rig (VRM custom expressions, a studio's shape names).

Mapping file (JSON): sources -> lists of [target name, weight]:

    {"mouth_stretch": [["Mouth_Stretch_L", 1.0], ["Mouth_Stretch_R", 1.0]],
     "brows_down":    [["Brow_Down", 1.0]],
     "breath_puff":   [["Cheek_Puff", 0.8]]}

optionally wrapped as {"version": 1, "scale": 100, "map": {...}} (scale multiplies the clipped
0..1 weights, e.g. 100 for rigs keyed 0-100).  Sources are the components, `brows_down`
(positive part of brows), `brows_up` (negative part, as a positive number), the events and
`breath_cycle`.  Contributions to one target add up, then are clipped to 0..1.
"""
from __future__ import annotations

import re

import numpy as np

from winded.errors import InputError, ParameterError
from winded.textfile import CSV_NAME_FORBIDDEN

ARKIT_NAMES = (
    "eyeBlinkLeft", "eyeLookDownLeft", "eyeLookInLeft", "eyeLookOutLeft", "eyeLookUpLeft", "eyeSquintLeft", "eyeWideLeft",
    "eyeBlinkRight", "eyeLookDownRight", "eyeLookInRight", "eyeLookOutRight", "eyeLookUpRight", "eyeSquintRight", "eyeWideRight",
    "jawForward", "jawLeft", "jawRight", "jawOpen",
    "mouthClose", "mouthFunnel", "mouthPucker", "mouthLeft", "mouthRight", "mouthSmileLeft", "mouthSmileRight",
    "mouthFrownLeft", "mouthFrownRight", "mouthDimpleLeft", "mouthDimpleRight", "mouthStretchLeft", "mouthStretchRight",
    "mouthRollLower", "mouthRollUpper", "mouthShrugLower", "mouthShrugUpper", "mouthPressLeft", "mouthPressRight",
    "mouthLowerDownLeft", "mouthLowerDownRight", "mouthUpperUpLeft", "mouthUpperUpRight",
    "browDownLeft", "browDownRight", "browInnerUp", "browOuterUpLeft", "browOuterUpRight",
    "cheekPuff", "cheekSquintLeft", "cheekSquintRight", "noseSneerLeft", "noseSneerRight", "tongueOut",
)
ARKIT_INDEX = {n: i for i, n in enumerate(ARKIT_NAMES)}
_KEY = {re.sub(r"[^a-z]", "", n.lower()): n for n in ARKIT_NAMES}

COMPONENTS = ("mouth_stretch", "mouth_open", "eye_squint", "brows")  # = winded.expression.COMPONENTS
SOURCES = COMPONENTS + ("brows_down", "brows_up", "breath_puff", "gulp", "breath_cycle")

# DESIGN.md section 2 table.  Primary targets weigh 1; the secondary shapes the table lists
# ("+ some mouthUpperUp", "+ cheekSquint") and the event shapes are winded's choices, and so are
# the strain shapes and the brow gain below (measured on the deformed ICT FaceKit and procedural
# heads, docs/expression.md "Reading as effort", tests/test_face_semantics.py):
# - eye_squint also lowers the upper lid (eyeBlink 0.3): ARKit's eyeSquint (the ICT FaceKit's)
#   raises only the lower lid, while a lid tightener (AU7) narrows the eye from both sides;
#   with it the eye opening shrinks by 45-50 % at squint 0.85 (a third without).
# - brows drive their shapes with a gain of 2 (clipped to 1): browDown = 1 lowers the ICT
#   FaceKit's brows by only 2.3 mm, so brows = +0.3 (a hard run) moved them 0.7 mm, below what a
#   viewer sees; with the gain, 1.4 mm at +0.3 and the full shape from +0.5 (and browInnerUp
#   likewise for the fatigue side).
# - brows_down (effort beats fatigue: a burst) adds noseSneer 0.5: the nose wrinkler (AU9) of
#   the strain and pain face (Prkachin 1992: AU4, AU6/7, AU9/10, AU43) that also pulls the inner
#   brows down; it never appears with brows < 0, so the breathless recovery face keeps a
#   smooth nose and raised brows.
BROW_GAIN = 2.0
DEFAULT_ARKIT_MAPPING = {
    "mouth_stretch": [("mouthStretchLeft", 1.0), ("mouthStretchRight", 1.0),
                      ("mouthUpperUpLeft", 0.3), ("mouthUpperUpRight", 0.3)],
    "mouth_open": [("jawOpen", 1.0)],
    "breath_cycle": [("jawOpen", 1.0)],
    "eye_squint": [("eyeSquintLeft", 1.0), ("eyeSquintRight", 1.0),
                   ("cheekSquintLeft", 0.5), ("cheekSquintRight", 0.5),
                   ("eyeBlinkLeft", 0.3), ("eyeBlinkRight", 0.3)],
    "brows_down": [("browDownLeft", BROW_GAIN), ("browDownRight", BROW_GAIN),
                   ("noseSneerLeft", 0.5), ("noseSneerRight", 0.5)],
    "brows_up": [("browInnerUp", BROW_GAIN)],
    "breath_puff": [("cheekPuff", 1.0), ("mouthFunnel", 0.6), ("mouthPucker", 0.3)],
    "gulp": [("mouthPressLeft", 0.8), ("mouthPressRight", 0.8), ("mouthRollLower", 0.5), ("mouthClose", 0.5)],
}
GULP_JAW_CLOSE = 0.8
"""A swallow closes the jaw: jawOpen is multiplied by (1 - 0.8 x gulp)."""

# FACS (Ekman & Friesen 1978) action units; AD 80 is FACS's 'swallow' code.
# The same choices as the ARKit table: AU43 (eyes closing) for eyeBlink, the brow gain, AU9.
DEFAULT_FACS_MAPPING = {
    "mouth_stretch": [("AU20", 1.0), ("AU10", 0.3)],
    "mouth_open": [("AU26", 1.0)],
    "breath_cycle": [("AU26", 1.0)],
    "eye_squint": [("AU7", 1.0), ("AU6", 0.5), ("AU43", 0.3)],
    "brows_down": [("AU4", BROW_GAIN), ("AU9", 0.5)],
    "brows_up": [("AU1", BROW_GAIN)],
    "breath_puff": [("AU34", 1.0), ("AU22", 0.6), ("AU18", 0.3)],
    "gulp": [("AU24", 0.8), ("AU28", 0.5), ("AD80", 1.0)],
}


def canonical_arkit_name(name: str) -> str | None:
    """Canonical ARKit name for any common spelling, or None.

    'eyeBlink_L', 'EyeBlinkLeft', 'eyeblinkleft', 'EYE_BLINK_LEFT', 'eye-blink.L' ->
    'eyeBlinkLeft'.  Names without a side ('jawOpen', 'cheekPuff') match as they are.
    """
    if not isinstance(name, str):
        return None
    s = name.strip()
    m = re.search(r"[_.\s-]([LR])$", s, flags=re.IGNORECASE)
    if m:
        s = s[: m.start()] + ("Left" if m.group(1).upper() == "L" else "Right")
    return _KEY.get(re.sub(r"[^a-z]", "", s.lower()))


def _sources(components, events, breath_cycle):
    """Source tracks shaped like components[..., 0]: (F,) or with leading axes (N, F)."""
    c = np.asarray(components, dtype=float)
    if c.ndim < 2 or c.shape[-1] != 4:
        raise ParameterError(f"components must have shape (F, 4) ({', '.join(COMPONENTS)}), or (N, F, 4) for N "
                             f"characters, got {c.shape}")
    shape = c.shape[:-1]
    src = {name: c[..., i] for i, name in enumerate(COMPONENTS)}
    src["brows_down"] = np.clip(c[..., 3], 0.0, None)
    src["brows_up"] = np.clip(-c[..., 3], 0.0, None)
    events = events or {}
    for name in ("breath_puff", "gulp"):
        v = events.get(name)
        src[name] = np.zeros(shape) if v is None else np.broadcast_to(np.asarray(v, dtype=float), shape)
    src["breath_cycle"] = np.zeros(shape) if breath_cycle is None else np.broadcast_to(np.asarray(breath_cycle, dtype=float), shape)
    return src, shape


def _apply(src, shape, mapping):
    names = []
    for targets in mapping.values():
        for t, _ in targets:
            if t not in names:
                names.append(t)
    index = {n: i for i, n in enumerate(names)}
    W = np.zeros((len(names), len(mapping)))
    order = list(mapping)
    for j, s in enumerate(order):
        for t, w in mapping[s]:
            W[index[t], j] += w
    # one 2-D product over all frames (and members)
    S = np.stack([src[s] for s in order], axis=-1).reshape(-1, len(order)) if order else np.zeros((int(np.prod(shape)), 0))
    return names, (S @ W.T).reshape(shape + (len(names),))


def to_arkit(components, events=None, breath_cycle=None) -> np.ndarray:
    """ARKit-52 weights (F, 52) in ARKIT_NAMES order, 0..1.

    components : (F, 4) from `Expression.components`; events : {"breath_puff", "gulp"} (F,);
    breath_cycle : (F,) or None (added to jawOpen).  A gulp closes the jaw, and
    mouthClose <= jawOpen always holds (ARKit's mouthClose is lips closed *over an open jaw*).
    With leading axes (N, F, 4), (N, F): (N, F, 52), member i equal to its own call.
    """
    c = np.asarray(components, dtype=float)
    if c.ndim <= 2 or c.shape[0] == 0:
        return _arkit(c, events, breath_cycle)
    # members in groups of about _ROWS frames: each group's passes over its weights stay in
    # cache (one pass over a 1000-member block is 4x slower than 1000 separate calls)
    lead = c.shape[:-2]
    c = c.reshape((-1,) + c.shape[-2:])
    ev = {k: np.broadcast_to(np.asarray(v, dtype=float), lead + c.shape[1:2]).reshape(c.shape[:2])
          for k, v in (events or {}).items() if v is not None}
    br = None if breath_cycle is None else np.broadcast_to(np.asarray(breath_cycle, dtype=float),
                                                          lead + c.shape[1:2]).reshape(c.shape[:2])
    out = np.empty(c.shape[:2] + (len(ARKIT_NAMES),))
    step = max(1, _ROWS // max(1, c.shape[1]))
    for a in range(0, len(c), step):
        b = slice(a, a + step)
        _arkit(c[b], {k: v[b] for k, v in ev.items()}, None if br is None else br[b], out=out[b])
    return out.reshape(lead + out.shape[1:])


_ROWS = 8192


def _arkit(components, events, breath_cycle, out=None):
    src, shape = _sources(components, events, breath_cycle)
    order = list(DEFAULT_ARKIT_MAPPING)
    S = np.stack([src[k] for k in order], axis=-1).reshape(-1, len(order))
    if out is None:
        out = np.empty(shape + (len(ARKIT_NAMES),))
    np.matmul(S, _ARKIT_W, out=out.reshape(-1, len(ARKIT_NAMES)))  # straight into the 52 columns: one pass
    np.clip(out, 0.0, 1.0, out=out)
    jo, mc = ARKIT_INDEX["jawOpen"], ARKIT_INDEX["mouthClose"]
    out[..., jo] *= 1.0 - GULP_JAW_CLOSE * np.clip(src["gulp"], 0.0, 1.0)
    out[..., mc] = np.minimum(out[..., mc], out[..., jo])
    return out


def _arkit_matrix():
    W = np.zeros((len(DEFAULT_ARKIT_MAPPING), len(ARKIT_NAMES)))
    for j, targets in enumerate(DEFAULT_ARKIT_MAPPING.values()):
        for t, w in targets:
            W[j, ARKIT_INDEX[t]] += w
    return W


_ARKIT_W = _arkit_matrix()
"""Source -> ARKit weight matrix of DEFAULT_ARKIT_MAPPING, (sources, 52)."""


def to_facs(components, events=None, breath_cycle=None) -> dict:
    """FACS action-unit intensities, {AU code: (F,) 0..1}: AU20 lip stretcher, AU26 jaw drop,
    AU25 lips part, AU27 mouth stretch (wide jaw, openings above 0.6), AU7 lid tightener,
    AU6 cheek raiser, AU43 eyes closing, AU4 brow lowerer, AU9 nose wrinkler, AU1 inner brow
    raiser, AU34 puff, AU22 funneler,
    AU18 pucker, AU24 lip pressor, AU28 lip suck, AD80 swallow.  With leading axes (N, F, 4):
    {AU: (N, F)}."""
    src, shape = _sources(components, events, breath_cycle)
    names, Y = _apply(src, shape, DEFAULT_FACS_MAPPING)
    out = {n: np.clip(Y[..., i], 0.0, 1.0) for i, n in enumerate(names)}
    jaw = np.clip(src["mouth_open"] + src["breath_cycle"], 0.0, 1.0)
    out["AU27"] = np.clip((jaw - 0.6) / 0.4, 0.0, 1.0)
    out["AU25"] = np.clip(jaw * 5.0, 0.0, 1.0)  # lips part as soon as the jaw drops
    return out


def load_mapping(path) -> dict:
    """Read and validate a mapping file (JSON, see module doc).  Returns
    {"scale": float, "map": {source: [(target, weight), ...]}}; errors name the file and key."""
    from winded.textfile import read_json_file

    data = read_json_file(path, what="a mapping file (an object of source -> [target, weight] lists)")
    return validate_mapping(data, source=str(path))


def validate_mapping(data, *, source: str = "mapping") -> dict:
    """Check a mapping given as a dict (same layouts as the file)."""
    if not isinstance(data, dict):
        raise InputError(f"{source}: expected a JSON object of source -> [[target, weight], ...]")
    scale = 1.0
    body = data
    if "map" in data:
        extra = sorted(set(data) - {"map", "scale", "version", "name", "description"})
        if extra:
            raise InputError(f"{source}: unknown key(s) {', '.join(extra)}; expected map, scale, version, name, description")
        body = data["map"]
        if "scale" in data:
            scale = data["scale"]
            if not isinstance(scale, (int, float)) or isinstance(scale, bool) or not (0 < scale <= 1e4):
                raise InputError(f"{source}: scale must be a number in (0, 10000], got {scale!r}")
        if not isinstance(body, dict):
            raise InputError(f"{source}: 'map' must be an object of source -> [[target, weight], ...]")
    out = {}
    for key, targets in body.items():
        if key not in SOURCES:
            raise InputError(f"{source}: {key!r} is not a source; expected one of {', '.join(SOURCES)}")
        if not isinstance(targets, list):
            raise InputError(f"{source}: {key}: expected a list of [target name, weight], got {type(targets).__name__}")
        pairs = []
        for i, item in enumerate(targets):
            if isinstance(item, dict):
                t, w = item.get("target", item.get("name")), item.get("weight", 1.0)
            elif isinstance(item, (list, tuple)) and len(item) == 2:
                t, w = item
            elif isinstance(item, str):
                t, w = item, 1.0
            else:
                raise InputError(f"{source}: {key}[{i}]: expected [target name, weight], got {item!r}")
            if not isinstance(t, str) or not t.strip():
                raise InputError(f"{source}: {key}[{i}]: target name must be a non-empty string, got {t!r}")
            if CSV_NAME_FORBIDDEN.search(t.strip()):
                raise InputError(f"{source}: {key}[{i}]: target name {t[:60]!r} must not contain , [ ] # \" or line "
                                 "breaks (it becomes the curve column rig_<name>)")
            if not isinstance(w, (int, float)) or isinstance(w, bool) or not -10 <= w <= 10:  # NaN fails too
                raise InputError(f"{source}: {key}[{i}] ({t}): weight must be a number in [-10, 10], got {w!r}")
            pairs.append((t.strip(), float(w)))
        out[key] = pairs
    if not out:
        raise InputError(f"{source}: the mapping is empty; expected at least one of {', '.join(SOURCES)}")
    return {"scale": float(scale), "map": out}


def apply_mapping(components, events, mapping, breath_cycle=None):
    """Weights for a custom rig: (names [K], (F, K) weights 0..1 x scale).

    mapping : the result of `load_mapping`, or a dict in any layout the file accepts.
    """
    if not (isinstance(mapping, dict) and set(mapping) == {"scale", "map"} and isinstance(mapping["map"], dict)
            and all(isinstance(v, list) and all(isinstance(p, tuple) for p in v) for v in mapping["map"].values())):
        mapping = validate_mapping(mapping)
    src, shape = _sources(components, events, breath_cycle)
    names, Y = _apply(src, shape, mapping["map"])
    return names, np.clip(Y, 0.0, 1.0) * mapping["scale"]
