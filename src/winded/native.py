"""libwinded (runtime/, C11) from Python: find, build and load it, and the same live pipeline
as `winded.live.engine.StreamingPipeline` on top of it (`NativePipeline`).

- `load()` -> the ctypes library, or None when it is not built (everything in winded works
  without it; `winded live --runtime native` then says so).  Looked up in $WINDED_NATIVE_LIB,
  then runtime/build/ of the source tree (where install.sh builds it).
- `build(build_dir)` runs CMake (configure, build) and returns the library's path.
- `NativePipeline`: `from_first_frame`, `push`, `push_world`, `idle` like StreamingPipeline,
  returning `LiveFrame`s; the conformance test (tests/test_runtime_conformance.py) holds the two
  within 1e-6 on the shared clips.
- `write_face_model(face_model_json, out_path)`: the learned engine's flat binary format
  (docs/runtime.md, "Face model format"), which the library loads.
- `mapping_table(mapping)`: a mapping JSON (winded.retarget) as the library's flat table.
- `NativeCrowd`: the crowd handle (N characters, world poses, one call a frame).

Size: one module because every class here is a thin view of one C handle over the same ctypes
declarations (`_SIGNATURES`, `Options`, `Frame`, `Info`) and the same load/build lookup; split,
each part would import all of them from a third module without owning anything.

ctypes (standard library) rather than cffi: no build step and no extra dependency; the calls
are per frame, where ctypes' overhead (a few us) is small against Python's own frame work.
"""
from __future__ import annotations

import ctypes
import math
import os
import shutil
import struct
import subprocess
from pathlib import Path

import numpy as np

from winded.errors import InputError, ParameterError

RUNTIME_DIR = Path(__file__).resolve().parents[2] / "runtime"
DEFAULT_BUILD_DIR = RUNTIME_DIR / "build"
LIB_NAME = "libwinded.so"
N_BONES, N_ARKIT, N_FACS = 55, 52, 17
SOURCES = ("mouth_stretch", "mouth_open", "eye_squint", "brows", "brows_down", "brows_up", "breath_puff", "gulp",
           "breath_cycle")
FACE_MODEL_MAGIC = b"WDFACE\0\0"
FACE_MODEL_VERSION = 1


class Options(ctypes.Structure):
    _fields_ = [("age_years", ctypes.c_double), ("sex", ctypes.c_int), ("height_m", ctypes.c_double),
                ("height_given", ctypes.c_int), ("mass_kg", ctypes.c_double), ("training_level", ctypes.c_double),
                ("hr_rest_bpm", ctypes.c_double), ("hr_max_bpm", ctypes.c_double),
                ("vo2max_ml_kg_min", ctypes.c_double), ("expressiveness", ctypes.c_double * 4),
                ("load_left_kg", ctypes.c_double), ("load_right_kg", ctypes.c_double),
                ("load_back_kg", ctypes.c_double), ("heart_model", ctypes.c_int), ("seed", ctypes.c_uint64),
                ("gap_s", ctypes.c_double)]


class Frame(ctypes.Structure):
    _fields_ = [("t_s", ctypes.c_double), ("components", ctypes.c_double * 4),
                ("arkit", ctypes.c_double * N_ARKIT), ("breath_puff", ctypes.c_double), ("gulp", ctypes.c_double),
                ("breath_cycle", ctypes.c_double), ("nhr", ctypes.c_double), ("hr_bpm", ctypes.c_double),
                ("vo2_ml_kg_min", ctypes.c_double), ("respiration_rate_bpm", ctypes.c_double),
                ("fatigue", ctypes.c_double), ("epoc_ml_kg", ctypes.c_double), ("energy_kcal", ctypes.c_double),
                ("power_w_per_kg", ctypes.c_double), ("power_w", ctypes.c_double), ("work_j", ctypes.c_double),
                ("at_rest", ctypes.c_int), ("fired", ctypes.c_int)]


class Info(ctypes.Structure):
    _fields_ = [("n_bones", ctypes.c_int), ("n_segments", ctypes.c_int), ("stature_estimate_m", ctypes.c_double),
                ("scale", ctypes.c_double), ("body_mass_kg", ctypes.c_double),
                ("displaced_mass_kg", ctypes.c_double), ("frames", ctypes.c_long), ("gaps", ctypes.c_long),
                ("rejected_frames", ctypes.c_long), ("in_gap", ctypes.c_int), ("t_last_s", ctypes.c_double),
                ("bytes", ctypes.c_size_t)]


_P = ctypes.c_void_p
_D = ctypes.POINTER(ctypes.c_double)
_I = ctypes.POINTER(ctypes.c_int)
_SIGNATURES = {
    "winded_version": (ctypes.c_char_p, []),
    "winded_bone_id": (ctypes.c_int, [ctypes.c_char_p]),
    "winded_options_init": (None, [ctypes.POINTER(Options)]),
    "winded_character_create": (ctypes.c_int, [ctypes.POINTER(Options), ctypes.c_int, _I, _D, ctypes.c_int, _P,
                                               ctypes.POINTER(_P), ctypes.c_char_p, ctypes.c_size_t]),
    "winded_character_destroy": (None, [_P]),
    "winded_character_error": (ctypes.c_char_p, [_P]),
    "winded_character_info": (ctypes.c_int, [_P, ctypes.POINTER(Info)]),
    "winded_character_push_local": (ctypes.c_int, [_P, _D, _D, _D, _D, ctypes.c_double, ctypes.c_int,
                                                   ctypes.POINTER(Frame)]),
    "winded_character_push_world": (ctypes.c_int, [_P, _D, _D, ctypes.c_double, ctypes.c_int, ctypes.POINTER(Frame)]),
    "winded_character_idle": (ctypes.c_int, [_P, ctypes.c_double, ctypes.POINTER(Frame)]),
    "winded_character_joints": (ctypes.c_int, [_P, _D, ctypes.c_int]),
    "winded_character_set_expressiveness": (ctypes.c_int, [_P, _D]),
    "winded_character_set_measured_hr": (ctypes.c_int, [_P, ctypes.c_double]),
    "winded_character_set_loads": (ctypes.c_int, [_P, ctypes.c_double, ctypes.c_double, ctypes.c_double]),
    "winded_character_set_nhr_target": (ctypes.c_int, [_P, ctypes.c_double, ctypes.c_double]),
    "winded_crowd_create": (ctypes.c_int, [ctypes.c_int, ctypes.POINTER(Options), ctypes.c_int, _I, _D, ctypes.c_int,
                                           ctypes.POINTER(_P), ctypes.c_char_p, ctypes.c_size_t]),
    "winded_crowd_destroy": (None, [_P]),
    "winded_crowd_error": (ctypes.c_char_p, [_P]),
    "winded_crowd_push_world": (ctypes.c_int, [_P, _D, _D, ctypes.c_double, ctypes.POINTER(Frame)]),
    "winded_crowd_push_world_soa": (ctypes.c_int, [_P, _D, _D, ctypes.c_double, ctypes.POINTER(Frame)]),
    "winded_crowd_member": (_P, [_P, ctypes.c_int]),
    "winded_real_bytes": (ctypes.c_int, []),
    "winded_face_model_load": (ctypes.c_int, [ctypes.c_char_p, ctypes.c_size_t, ctypes.POINTER(_P), ctypes.c_char_p,
                                              ctypes.c_size_t]),
    "winded_face_model_destroy": (None, [_P]),
    "winded_face_model_predict": (ctypes.c_int, [_P, _D, _D]),
    "winded_facs": (ctypes.c_int, [ctypes.POINTER(Frame), _D, ctypes.c_int]),
    "winded_facs_name": (ctypes.c_char_p, [ctypes.c_int]),
    "winded_mapping_create": (ctypes.c_int, [ctypes.c_int, _I, _I, _D, ctypes.c_int, ctypes.c_double,
                                             ctypes.POINTER(_P), ctypes.c_char_p, ctypes.c_size_t]),
    "winded_mapping_destroy": (None, [_P]),
    "winded_mapping_apply": (ctypes.c_int, [_P, ctypes.POINTER(Frame), _D, ctypes.c_int]),
    "winded_face_create": (ctypes.c_int, [ctypes.POINTER(Options), ctypes.c_double, ctypes.c_double, ctypes.c_double,
                                          _P, ctypes.POINTER(_P), ctypes.c_char_p, ctypes.c_size_t]),
    "winded_face_destroy": (None, [_P]),
    "winded_face_error": (ctypes.c_char_p, [_P]),
    "winded_face_push": (ctypes.c_int, [_P, ctypes.c_double, _D, ctypes.c_double, ctypes.c_double, ctypes.c_double,
                                        ctypes.c_double, ctypes.c_double, ctypes.POINTER(Frame)]),
    "winded_heart_create": (ctypes.c_int, [ctypes.POINTER(Options), ctypes.POINTER(_P), ctypes.c_char_p,
                                           ctypes.c_size_t]),
    "winded_heart_destroy": (None, [_P]),
    "winded_heart_error": (ctypes.c_char_p, [_P]),
    "winded_heart_step": (ctypes.c_int, [_P, ctypes.c_double, ctypes.c_double, ctypes.c_double, ctypes.c_double,
                                         ctypes.POINTER(Frame)]),
}

_LIB = None
_SINCE_1_1 = {"winded_real_bytes", "winded_crowd_push_world_soa"}  # entries a library built before may lack


def library_path(build_dir: Path | None = None) -> Path | None:
    """Where the built library is: $WINDED_NATIVE_LIB, else build_dir (default runtime/build)."""
    env = os.environ.get("WINDED_NATIVE_LIB")
    if env:
        return Path(env) if Path(env).is_file() else None
    p = Path(build_dir or DEFAULT_BUILD_DIR) / LIB_NAME
    return p if p.is_file() else None


def load(path: Path | None = None):
    """The ctypes library (cached), or None when it is not built."""
    global _LIB
    if _LIB is not None and path is None:
        return _LIB
    p = Path(path) if path else library_path()
    if p is None:
        return None
    lib = ctypes.CDLL(str(p))
    for name, (res, args) in _SIGNATURES.items():
        if name in _SINCE_1_1 and not hasattr(lib, name):
            continue  # a library built before 1.1 / 1.2
        fn = getattr(lib, name)
        fn.restype = res
        fn.argtypes = args
    if path is None:
        _LIB = lib
    return lib


def use(path) -> object:
    """Load the library at `path` and make it the one `require()` returns (tests, bench)."""
    global _LIB
    _LIB = load(path)
    return _LIB


def require():
    lib = load()
    if lib is None:
        raise ParameterError("the native runtime (libwinded) is not built: run ./install.sh with a C compiler and "
                             "CMake, or cmake -S runtime -B runtime/build && cmake --build runtime/build")
    return lib


def build(build_dir: Path | None = None, *, build_type: str = "Release", extra=(), targets=()) -> Path:
    """Configure and build runtime/ with CMake into build_dir (all targets, or `targets`);
    returns the library's path.
    Raises RuntimeError with the compiler's last lines when the build fails."""
    if not shutil.which("cmake"):
        raise RuntimeError("cmake not found")
    d = Path(build_dir or DEFAULT_BUILD_DIR)
    for cmd in (["cmake", "-S", str(RUNTIME_DIR), "-B", str(d), f"-DCMAKE_BUILD_TYPE={build_type}", *extra],
                ["cmake", "--build", str(d), "-j2", *(["--target", *targets] if targets else [])]):
        r = subprocess.run(cmd, capture_output=True, text=True)
        if r.returncode:
            raise RuntimeError(f"{' '.join(cmd)} failed:\n{(r.stdout + r.stderr)[-3000:]}")
    return d / LIB_NAME


def _dptr(a: np.ndarray):
    return a.ctypes.data_as(_D)


def options_for(character, *, gap_s: float = 0.5) -> Options:
    """The library's options for a winded Character."""
    p = character.person
    o = Options()
    o.age_years = p.age_years
    o.sex = {"unspecified": 0, "female": 1, "male": 2}[p.sex]
    o.height_m = p.height_m
    o.height_given = int(bool(character.height_given))
    o.mass_kg = p.mass_kg
    o.training_level = p.training_level
    nan = float("nan")
    o.hr_rest_bpm = nan if p.hr_rest_bpm is None else p.hr_rest_bpm
    o.hr_max_bpm = nan if p.hr_max_bpm is None else p.hr_max_bpm
    o.vo2max_ml_kg_min = nan if p.vo2max_ml_kg_min is None else p.vo2max_ml_kg_min
    for i, v in enumerate(character.expressiveness):
        o.expressiveness[i] = v
    o.load_left_kg, o.load_right_kg, o.load_back_kg = (character.loads.left_hand_kg, character.loads.right_hand_kg,
                                                       character.loads.back_kg)
    o.heart_model = {"improved": 0, "paper": 1}[character.heart_model]
    o.seed = int(character.seed)
    o.gap_s = float(gap_s)
    return o


def write_face_model(face_model, out_path) -> None:
    """Write a face model (a `FaceModel` or the path of its JSON) in the library's flat format,
    atomically.  Layout (little-endian): "WDFACE\\0\\0", u32 version 1, u32 features 4,
    u32 components 4, u32 0, f64 mean[4], f64 scale[4]; then per component (mouth_stretch,
    mouth_open, eye_squint, brows): u32 n_sv, u32 0, f64 gamma, f64 intercept,
    f64 support_vectors[n_sv][4], f64 dual_coef[n_sv]."""
    from winded.expression.learned import COMPONENTS, FaceModel, load_face_model
    from winded.export.atomic import atomic_write_bytes

    m = face_model if isinstance(face_model, FaceModel) else load_face_model(face_model)
    parts = [FACE_MODEL_MAGIC, struct.pack("<4I", FACE_MODEL_VERSION, 4, 4, 0),
             np.asarray(m.feature_mean, "<f8").tobytes(), np.asarray(m.feature_scale, "<f8").tobytes()]
    for c in COMPONENTS:
        s = m.components[c]
        sv = np.asarray(s.support_vectors, "<f8").reshape(-1, 4)
        parts += [struct.pack("<2I2d", sv.shape[0], 0, float(s.gamma), float(s.intercept)), sv.tobytes(),
                  np.asarray(s.dual_coef, "<f8").tobytes()]
    atomic_write_bytes(out_path, b"".join(parts))


class NativeCrowd:
    """The library's crowd handle: N characters on one skeleton, world poses, one call a frame
    (the members' mechanics run over SIMD lanes, docs/runtime.md "Speed").  Each member's
    results are those of its own `StreamingPipeline` in world mode (tests/test_runtime_conformance.py)."""

    def __init__(self, characters, bones, rest_world_positions_m, *, gap_s: float = 0.5, lib=None):
        from winded.live.vmc import UNITY_INDEX

        self._lib = lib = lib or require()
        self.n = len(characters)
        self.bones = tuple(bones)
        ids = np.ascontiguousarray([UNITY_INDEX[b] for b in self.bones], dtype=np.int32)
        rest = np.ascontiguousarray(rest_world_positions_m, dtype=float)
        self._opts = (Options * self.n)(*[options_for(c, gap_s=gap_s) for c in characters])
        err = ctypes.create_string_buffer(256)
        h = _P()
        if lib.winded_crowd_create(self.n, self._opts, len(ids), ids.ctypes.data_as(_I), _dptr(rest), 1,
                                   ctypes.byref(h), err, 256):
            raise ParameterError(f"native runtime: {err.value.decode()}")
        self.handle = h
        self._out = (Frame * self.n)()
        self.frames = np.ctypeslib.as_array(self._out)  # structured view of the last frames, no copy

    def push_world(self, positions_m, rotations_xyzw, t_s: float) -> np.ndarray:
        """positions_m (N, bones, 3) m, rotations_xyzw (N, bones, 4) or None -> the N frames
        (a structured array with Frame's fields, overwritten by the next push)."""
        pos = np.ascontiguousarray(positions_m, dtype=float)
        rot = None if rotations_xyzw is None else np.ascontiguousarray(rotations_xyzw, dtype=float)
        if pos.shape != (self.n, len(self.bones), 3) or (rot is not None and rot.shape != (self.n, len(self.bones), 4)):
            raise InputError(f"crowd frame: expected positions ({self.n}, {len(self.bones)}, 3) and rotations "
                             f"({self.n}, {len(self.bones)}, 4), got {pos.shape} and {None if rot is None else rot.shape}")
        if self._lib.winded_crowd_push_world(self.handle, _dptr(pos), None if rot is None else _dptr(rot), float(t_s),
                                             self._out):
            raise InputError(f"crowd frame: {self._lib.winded_crowd_error(self.handle).decode()}")
        return self.frames

    def push_world_soa(self, positions_m, rotations_xyzw, t_s: float) -> np.ndarray:
        """The same frame transposed (API 1.2): positions_m (bones, 3, N), rotations_xyzw
        (bones, 4, N), complete -> the N frames, as push_world gives them; the library reads
        blocks of 8 consecutive members in place."""
        pos = np.ascontiguousarray(positions_m, dtype=float)
        rot = np.ascontiguousarray(rotations_xyzw, dtype=float)
        B = len(self.bones)
        if pos.shape != (B, 3, self.n) or rot.shape != (B, 4, self.n):
            raise InputError(f"crowd frame (transposed): expected positions ({B}, 3, {self.n}) and rotations "
                             f"({B}, 4, {self.n}), got {pos.shape} and {rot.shape}")
        if self._lib.winded_crowd_push_world_soa(self.handle, _dptr(pos), _dptr(rot), float(t_s), self._out):
            raise InputError(f"crowd frame: {self._lib.winded_crowd_error(self.handle).decode()}")
        return self.frames

    def info(self, i: int) -> dict:
        m = self._lib.winded_crowd_member(self.handle, int(i))
        inf = Info()
        self._lib.winded_character_info(m, ctypes.byref(inf))
        return {k: getattr(inf, k) for k, _ in Info._fields_}

    def __del__(self):
        h = getattr(self, "handle", None)
        if h:
            self._lib.winded_crowd_destroy(h)
            self.handle = None


def real_bytes(lib=None) -> int:
    """8 when the library's mechanics run in double (the default), 4 for a WINDED_FLOAT32 build."""
    lib = lib or require()
    return int(lib.winded_real_bytes()) if hasattr(lib, "winded_real_bytes") else 8


class NativeFaceModel:
    """A face model loaded into the library (keep it alive while characters use it)."""

    def __init__(self, data: bytes, *, source: str = "face model"):
        lib = require()
        err = ctypes.create_string_buffer(256)
        h = _P()
        self._lib = lib
        self._data = data
        rc = lib.winded_face_model_load(data, len(data), ctypes.byref(h), err, 256)
        if rc:
            raise InputError(f"{source}: {err.value.decode()}")
        self.handle = h

    @classmethod
    def from_json(cls, path):
        import tempfile

        with tempfile.TemporaryDirectory() as d:
            out = Path(d) / "model.wdface"
            write_face_model(path, out)
            return cls(out.read_bytes(), source=str(path))

    def predict(self, features) -> np.ndarray:
        f = np.ascontiguousarray(features, dtype=float)
        out = np.zeros(4)
        self._lib.winded_face_model_predict(self.handle, _dptr(f), _dptr(out))
        return out

    def __del__(self):
        if getattr(self, "handle", None):
            self._lib.winded_face_model_destroy(self.handle)
            self.handle = None


def mapping_table(mapping) -> tuple[list, np.ndarray, np.ndarray, np.ndarray, float]:
    """(target names, source ids, target ids, weights, scale) of a mapping (winded.retarget)."""
    from winded.retarget import validate_mapping

    m = mapping if (isinstance(mapping, dict) and set(mapping) == {"scale", "map"}) else validate_mapping(mapping)
    names, src, tgt, w = [], [], [], []
    for s, pairs in m["map"].items():
        for t, wt in pairs:
            if t not in names:
                names.append(t)
            src.append(SOURCES.index(s))
            tgt.append(names.index(t))
            w.append(wt)
    return names, np.array(src, np.int32), np.array(tgt, np.int32), np.array(w, float), float(m["scale"])


def layout_from_first_frame(character, frame, *, gap_s: float = 0.5, on_notice=None):
    """(bones, rest, mode) of winded_character_create for a stream's first PoseFrame, by
    StreamingPipeline's first-frame rules (present bones, world or local, default offsets):
    rest is the local rest offsets (mode "local") or the first frame's world positions ("world")."""
    from winded.live.engine import StreamingPipeline
    from winded.live.vmc import UNITY_INDEX

    ref = StreamingPipeline.from_first_frame(character, frame, gap_s=gap_s, on_notice=on_notice)
    if ref.mode == "world":
        idx = np.array([UNITY_INDEX[b] for b in ref.bones])
        return ref.bones, np.array(frame.local_positions_m[idx], dtype=float), "world"
    return ref.bones, np.asarray(ref.rest_local, dtype=float), "local"


def pose_arrays(frame, idx, mode: str):
    """The C API's arrays of a PoseFrame for the present bones idx: mode "local" -> (local
    positions with NaN rows where not given, local rotations, root position or None, root
    rotation or None); "world" -> (world positions, world rotations)."""
    if mode == "local":
        lp = np.array(frame.local_positions_m[idx], dtype=float)
        given = getattr(frame, "positions_given", None)
        if given is not None:
            lp[~given[idx]] = np.nan
        lr = np.ascontiguousarray(frame.local_rotations_xyzw[idx], dtype=float)
        rp = None if frame.root_position_m is None else np.ascontiguousarray(frame.root_position_m, dtype=float)
        rr = None if frame.root_rotation_xyzw is None else np.ascontiguousarray(frame.root_rotation_xyzw, dtype=float)
        return lp, lr, rp, rr
    return (np.ascontiguousarray(frame.local_positions_m[idx], dtype=float),
            np.ascontiguousarray(frame.local_rotations_xyzw[idx], dtype=float))


class NativePipeline:
    """`StreamingPipeline` on libwinded: same constructor arguments (bones, rest offsets,
    mode), same `push` / `push_world` / `idle`, `LiveFrame` results."""

    def __init__(self, character, bones, rest_local_positions_m, *, mode: str = "local",
                 rest_world_positions_m=None, gap_s: float = 0.5, on_notice=None, face_model=None):
        from winded.live.vmc import UNITY_INDEX

        self._lib = lib = require()
        self.character = character
        self.bones = tuple(bones)
        self.mode = mode
        self.gap_s = float(gap_s)
        self.on_notice = on_notice or (lambda text: None)
        self._idx = np.array([UNITY_INDEX[b] for b in self.bones])
        if character.engine != "rules" and face_model is None:
            face_model = NativeFaceModel.from_json(character.engine)
        self.face_model = face_model
        ids = np.ascontiguousarray(self._idx, dtype=np.int32)
        rest = np.ascontiguousarray(rest_local_positions_m if mode == "local" else rest_world_positions_m, dtype=float)
        err = ctypes.create_string_buffer(256)
        h = _P()
        self._opts = options_for(character, gap_s=gap_s)
        rc = lib.winded_character_create(ctypes.byref(self._opts), len(ids), ids.ctypes.data_as(_I), _dptr(rest),
                                         0 if mode == "local" else 1, face_model.handle if face_model else None,
                                         ctypes.byref(h), err, 256)
        if rc:
            raise ParameterError(f"native runtime: {err.value.decode()}")
        self.handle = h
        self._frame = Frame()
        self._late_bones_told = False
        from winded.live.vmc import present_parents

        self.parents = present_parents(self.bones)
        i = self.info()
        self.stature_estimate_m, self.scale = i["stature_estimate_m"], i["scale"]

    @classmethod
    def from_first_frame(cls, character, frame, *, gap_s: float = 0.5, on_notice=None):
        bones, rest, mode = layout_from_first_frame(character, frame, gap_s=gap_s, on_notice=on_notice)
        return cls(character, bones, rest if mode == "local" else None, mode=mode,
                   rest_world_positions_m=rest if mode == "world" else None, gap_s=gap_s, on_notice=on_notice)

    def _check(self, rc):
        if rc:
            msg = self._lib.winded_character_error(self.handle).decode()
            raise InputError(f"live frame: {msg}")

    @property
    def t_last_s(self) -> float | None:
        t = self.info()["t_last_s"]
        return None if math.isnan(t) else t

    @property
    def in_gap(self) -> bool:
        return bool(self.info()["in_gap"])

    def _joints(self) -> np.ndarray:
        out = np.zeros((len(self.bones), 3))
        self._lib.winded_character_joints(self.handle, _dptr(out), out.size)
        return out

    def _live(self, with_joints=None):
        from winded.live.engine import LiveFrame

        f = self._frame
        ev = {"breath_puff": f.breath_puff, "gulp": f.gulp}
        return LiveFrame(t_s=f.t_s, components=np.array(f.components[:]), arkit=np.array(f.arkit[:]), nhr=f.nhr,
                         hr_bpm=f.hr_bpm, power_w_per_kg=f.power_w_per_kg,
                         respiration_rate_bpm=f.respiration_rate_bpm, fatigue=f.fatigue, events=ev,
                         at_rest=bool(f.at_rest), epoc_ml_kg=f.epoc_ml_kg, joints_m=with_joints)

    def push(self, frame, t_s: float, *, gap: bool | None = None):
        from winded.live.engine import check_mode, tell_late_bones

        check_mode(self, frame)
        tell_late_bones(self, frame)
        g = -1 if gap is None else int(bool(gap))
        if self.mode == "local":
            lp, lr, rp, rr = pose_arrays(frame, self._idx, "local")
            rc = self._lib.winded_character_push_local(self.handle, _dptr(lp), _dptr(lr),
                                                       None if rp is None else _dptr(rp),
                                                       None if rr is None else _dptr(rr), float(t_s), g,
                                                       ctypes.byref(self._frame))
            self._check(rc)
            return self._live(with_joints=self._joints())
        pos, rot = pose_arrays(frame, self._idx, "world")
        self._check(self._lib.winded_character_push_world(self.handle, _dptr(pos), _dptr(rot), float(t_s), g,
                                                          ctypes.byref(self._frame)))
        return self._live(with_joints=self._joints())

    def push_world(self, positions_m, rotations_xyzw, t_s: float, *, gap: bool | None = None):
        pos = np.ascontiguousarray(positions_m, dtype=float)
        rot = None if rotations_xyzw is None else np.ascontiguousarray(rotations_xyzw, dtype=float)
        g = -1 if gap is None else int(bool(gap))
        self._check(self._lib.winded_character_push_world(self.handle, _dptr(pos), None if rot is None else _dptr(rot),
                                                          float(t_s), g, ctypes.byref(self._frame)))
        return self._live(with_joints=self._joints())

    def idle(self, t_s: float):
        self._check(self._lib.winded_character_idle(self.handle, float(t_s), ctypes.byref(self._frame)))
        return self._live()

    def set_measured_hr(self, hr_bpm: float | None) -> None:
        self._check(self._lib.winded_character_set_measured_hr(self.handle, math.nan if hr_bpm is None else float(hr_bpm)))

    def set_nhr_target(self, nhr: float | None, tau_s: float = 5.0) -> None:
        self._check(self._lib.winded_character_set_nhr_target(self.handle, math.nan if nhr is None else float(nhr),
                                                              float(tau_s)))

    def set_loads(self, left_kg: float = 0.0, right_kg: float = 0.0, back_kg: float = 0.0) -> None:
        """Loads picked up or dropped between frames (the mechanics restart; docs/runtime.md)."""
        self._check(self._lib.winded_character_set_loads(self.handle, float(left_kg), float(right_kg), float(back_kg)))

    def set_expressiveness(self, values) -> None:
        e = np.ascontiguousarray(values, dtype=float)
        self._check(self._lib.winded_character_set_expressiveness(self.handle, _dptr(e)))

    def info(self) -> dict:
        i = Info()
        self._lib.winded_character_info(self.handle, ctypes.byref(i))
        return {k: getattr(i, k) for k, _ in Info._fields_}

    @property
    def gaps(self) -> int:
        return self.info()["gaps"]

    @property
    def frames(self) -> int:
        return self.info()["frames"]

    def facs(self) -> dict:
        out = np.zeros(N_FACS)
        self._lib.winded_facs(ctypes.byref(self._frame), _dptr(out), N_FACS)
        return {self._lib.winded_facs_name(i).decode(): float(out[i]) for i in range(N_FACS)}

    def __del__(self):
        if getattr(self, "handle", None):
            self._lib.winded_character_destroy(self.handle)
            self.handle = None


class _Handle:
    """An owned library handle: created by `create(..., &h, err, n)`, freed by `destroy`."""

    _destroy = ""
    _error = ""

    def _create(self, fn, *args):
        self._lib = require()
        err = ctypes.create_string_buffer(256)
        h = _P()
        rc = getattr(self._lib, fn)(*args, ctypes.byref(h), err, 256)
        if rc:
            raise ParameterError(f"native runtime: {err.value.decode()}")
        self.handle = h
        self.frame = Frame()

    def _check(self, rc):
        if rc:
            raise InputError(getattr(self._lib, self._error)(self.handle).decode())

    def __del__(self):
        if getattr(self, "handle", None):
            getattr(self._lib, self._destroy)(self.handle)
            self.handle = None


class NativeFace(_Handle):
    """`StreamingExpression` on libwinded: push(mechanics values, physiology values, dt_s) -> Frame."""

    _destroy, _error = "winded_face_destroy", "winded_face_error"

    def __init__(self, character, *, body_mass_kg: float, displaced_mass_kg: float, dt_nominal_s: float = 1 / 60,
                 face_model: NativeFaceModel | None = None):
        self._opts = options_for(character)
        self.face_model = face_model
        self._create("winded_face_create", ctypes.byref(self._opts), float(body_mass_kg), float(displaced_mass_kg),
                     float(dt_nominal_s), face_model.handle if face_model else None)
        self._regions = np.zeros(4)

    def push(self, power_w, regions, work_j, nhr, rr, epoc, dt_s) -> Frame:
        self._regions[:] = regions
        self._check(self._lib.winded_face_push(self.handle, float(power_w), _dptr(self._regions), float(work_j),
                                               float(nhr), float(rr), float(epoc), float(dt_s),
                                               ctypes.byref(self.frame)))
        return self.frame


class NativeHeart(_Handle):
    """The physiology step on libwinded: step(power W/kg, dt_s, nhr_observed, steer_gain) -> Frame."""

    _destroy, _error = "winded_heart_destroy", "winded_heart_error"

    def __init__(self, character):
        self._opts = options_for(character)
        self._create("winded_heart_create", ctypes.byref(self._opts))

    def step(self, power_w_per_kg, dt_s, nhr_observed=math.nan, steer_gain=math.nan) -> Frame:
        self._check(self._lib.winded_heart_step(self.handle, float(power_w_per_kg), float(dt_s), float(nhr_observed),
                                                float(steer_gain), ctypes.byref(self.frame)))
        return self.frame


def humanoid_columns(motion) -> tuple[list[str], np.ndarray]:
    """(Unity bone names in the library's order, the Motion's joint index of each): the
    humanoid bones a host hands the library in world mode."""
    from winded.humanoid import map_humanoid
    from winded.live.vmc import UNITY_BONES, canonical_to_unity

    by = {canonical_to_unity(c): j for c, j in map_humanoid(motion.skeleton, source=motion.source).index.items()}
    names = [b for b in UNITY_BONES if b in by]
    return names, np.array([by[b] for b in names])


def option_dict(character, *, gap_s: float = 0.5) -> dict:
    """The library's options of a Character by winded_options' names (the JavaScript API's
    `options`, runtime/wasm/winded-runtime.mjs); None where the library takes its default."""
    o = options_for(character, gap_s=gap_s)
    out = {}
    for name, _ in Options._fields_:
        v = getattr(o, name)
        v = list(v) if name == "expressiveness" else v
        out[name] = None if isinstance(v, float) and math.isnan(v) else v
    return out


def write_poses(motion, path) -> int:
    """The humanoid bones of a Motion as the text poses the C example reads
    (runtime/examples/bvh_character.c): `winded-poses 1 B F FPS`, the B Unity bone names,
    then per frame B world positions (x y z, m) and B world rotations (x y z w).  Returns B."""
    from winded.export.atomic import atomic_write_text

    names, joints = humanoid_columns(motion)
    pos = motion.positions_m[:, joints].reshape(motion.n_frames, -1)
    rot = motion.rotations_xyzw[:, joints].reshape(motion.n_frames, -1)
    rows = np.concatenate([pos, rot], axis=1)
    lines = [f"winded-poses 1 {len(names)} {motion.n_frames} {1.0 / motion.dt_s:.17g}", " ".join(names)]
    lines += [" ".join(f"{v:.17g}" for v in row) for row in rows]
    atomic_write_text(path, "\n".join(lines) + "\n")
    return len(names)


def main(argv=None) -> int:
    """python3 -m winded.native poses CLIP.bvh -o OUT.poses | face-model MODEL.json -o OUT.wdface | build"""
    import argparse

    ap = argparse.ArgumentParser(prog="python3 -m winded.native", description=main.__doc__)
    ap.add_argument("what", choices=("poses", "face-model", "build"))
    ap.add_argument("src", nargs="?")
    ap.add_argument("-o", "--out")
    a = ap.parse_args(argv)
    try:
        if a.what == "build":
            print(build())
            return 0
        if not a.src or not a.out:
            ap.error(f"{a.what} needs SRC and -o OUT")
        if a.what == "poses":
            from winded.motion import load_bvh

            write_poses(load_bvh(a.src), a.out)
        else:
            write_face_model(a.src, a.out)
    except (InputError, ParameterError) as e:
        import sys

        sys.stderr.write(f"winded.native: {e}\n")
        return 2
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
