"""Fuzz every reader and server endpoint of winded (issue #12) and print a table.

    python bench/fuzz.py [-n CASES] [--seed S] [--timeout S] [--targets a,b,...] [--save DIR]

For each target: N cases, each a mutation of a corpus built at run time from ../shared/data
(a BVH clip cut to 40 frames, the shared FIT file, the TCX and CSV recordings, a head cut from
the ICT FaceKit neutral, ...) and of the cases that reached new code.  A case is:
- a *clean error* when the reader raised winded's `WindedError` (one line for the user), the
  server answered 4xx, or the live parsers counted the packet as malformed and skipped it;
- *accepted* when it was read (or answered 2xx);
- a *traceback* for any other exception or a 5xx answer;
- a *hang* when it did not finish within --timeout seconds (the worker is killed and restarted).
Peak memory is the largest resident set of a worker process (`ru_maxrss`), imports included.
Goal: 0 tracebacks, 0 hangs and under 1 GB in >= 10,000 cases per target.

Coverage-guided: the worker records the lines of winded's own modules each case runs
(`sys.settrace`, winded frames only, one case in TRACE_EVERY) and a case that runs a line never
run before joins the corpus.  Why by hand and not atheris (a cp311 wheel installs): libFuzzer ends the run at the
first uncaught exception or timeout and keeps no per-case tally, while this table needs every
outcome counted and each hang isolated; hypothesis is used where the input is structured (the
tests of tests/test_live_fuzz.py).  Mutations: bit flips, interesting bytes, chunk deletion,
duplication and splicing, and number tokens replaced by hostile numbers (0, -1, 1e308, nan,
inf, 40-digit integers, ...).  Seeded: the same --seed gives the same cases (the parent
draws them; workers only run them).

Process isolation: each target runs in a worker process (fork of this one after the target
is set up); the parent sends a case, waits up to --timeout for the answer and kills the
worker on a hang.  --save DIR keeps every traceback and hang case for a regression test.
"""
from __future__ import annotations

import argparse
import gzip
import json
import multiprocessing as mp
import os
import random
import re
import resource
import socket
import sys
import tempfile
import time
import traceback
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
SHARED = Path(os.environ.get("WINDED_SHARED_DATA", REPO.parent / "shared" / "data"))  # the corpus source
sys.path.insert(0, str(REPO / "src"))
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # one core per worker on a shared machine
os.environ.setdefault("OMP_NUM_THREADS", "1")

CLEAN, ACCEPTED, TRACEBACK, HANG = "clean", "accepted", "traceback", "hang"
WINDED_SRC = str(REPO / "src" / "winded")
MAX_CASE_BYTES = 256 << 10  # cases are kept small: the readers' costs grow with size, not their bugs
# tracing makes a case 2-3x slower (measured: FIT 0.27 s traced, 0.12 s not, on a loaded 2-core
# machine): one case in TRACE_EVERY is traced for coverage, the others run at full speed
TRACE_EVERY = 4


# ---------------------------------------------------------------- corpora from the shared data

def _small_bvh(frames: int = 40) -> bytes:
    """The first `frames` frames of the smallest shared CMU clip."""
    clip = min((SHARED / "mocap" / "cmu_mb").glob("*.bvh"), key=lambda p: p.stat().st_size)
    text = clip.read_text()
    head, motion = text.split("MOTION", 1)
    lines = motion.strip().splitlines()
    body = [ln for ln in lines[2:] if ln.strip()][:frames]
    return (head + f"MOTION\nFrames: {len(body)}\n{lines[1]}\n" + "\n".join(body) + "\n").encode()


def _small_obj_head():
    """A small head cut from the ICT FaceKit neutral (faces among its first 300 vertices) and
    its jawOpen shape: (neutral OBJ text, shape OBJ text)."""
    import numpy as np
    ict = SHARED / "heads" / "ict_facekit"
    neutral = gzip.decompress((ict / "generic_neutral_mesh.obj.gz").read_bytes()).decode()
    shape_file = next(p for p in sorted(ict.glob("*.obj.gz")) if p.name.lower().startswith("jawopen"))
    shape = gzip.decompress(shape_file.read_bytes()).decode()
    keep = 300
    v = [ln for ln in neutral.splitlines() if ln.startswith("v ")][:keep]
    faces = []
    for ln in neutral.splitlines():
        if ln.startswith("f "):
            idx = [int(t.split("/")[0]) for t in ln.split()[1:]]
            if max(idx) <= keep:
                faces.append("f " + " ".join(map(str, idx)))
        if len(faces) >= 200:
            break
    sv = [ln for ln in shape.splitlines() if ln.startswith("v ")][:keep]
    _ = np  # numpy is imported by the readers anyway
    return "\n".join(v + faces) + "\n", "\n".join(sv) + "\n"


def _small_glb() -> bytes:
    import numpy as np

    from winded.export.gltf import glb_bytes
    from winded.export.heads import load_head
    with tempfile.TemporaryDirectory() as d:
        n, s = _small_obj_head()
        Path(d, "neutral.obj").write_text(n)
        Path(d, "jawOpen.obj").write_text(s)
        head = load_head(Path(d))
    names = head.target_names
    return glb_bytes(head, names, np.array([0.0, 1.0]), np.zeros((2, len(names))))


def _face_model_json() -> bytes:
    import numpy as np

    from winded.expression.learned import COMPONENTS, ComponentSVR, FaceModel
    rng = np.random.default_rng(0)
    comps = {c: ComponentSVR(rng.normal(size=(3, 4)), rng.normal(size=3), 0.1, 0.5, 10.0, 0.02) for c in COMPONENTS}
    m = FaceModel(np.zeros(4), np.ones(4), comps)
    return json.dumps(m.to_dict(), indent=1).encode()


SEP = b"\n#--next-file--\n"  # cases of multi-file targets: the files joined by this line


# ---------------------------------------------------------------- targets
# each: setup() -> state (run once per worker), seeds() -> [bytes], run(state, data, workdir) -> outcome

class Target:
    name = ""
    trace = True
    seeds_cache: list = []

    def setup(self):
        return None

    def seeds(self) -> list[bytes]:
        raise NotImplementedError

    def run(self, state, data: bytes, work: Path) -> str:
        raise NotImplementedError


def _reader_outcome(fn) -> str:
    from winded.errors import WindedError
    try:
        fn()
    except WindedError:
        return CLEAN
    return ACCEPTED


class FileTarget(Target):
    suffix = ""
    reader = ("", "")  # (module, function) called with the case's path

    def read(self, path: Path):
        import importlib
        module, function = self.reader
        getattr(importlib.import_module(module), function)(path)

    def run(self, state, data, work):
        path = work / f"case{self.suffix}"
        path.write_bytes(data)
        return _reader_outcome(lambda: self.read(path))


class Bvh(FileTarget):
    name, suffix = "bvh", ".bvh"
    reader = ("winded.motion", "load_bvh")

    def seeds(self):
        return [_small_bvh()]


def _fit_fixed(data: bytes) -> bytes:
    """A FIT file with its header's data size and both CRCs made right again, so that a mutation
    reaches the record parser instead of stopping at the checksum."""
    import struct

    from fitparse.records import Crc
    hs = data[0] if data else 0
    if hs not in (12, 14) or len(data) < hs + 2:
        return data
    hdr = bytearray(data[:hs])
    body = data[hs:-2]
    struct.pack_into("<I", hdr, 4, len(body))
    if hs == 14:
        struct.pack_into("<H", hdr, 12, Crc.calculate(bytes(hdr[:12])))
    out = bytes(hdr) + body
    return out + struct.pack("<H", Crc.calculate(out))


def _small_fit(messages: int = 60) -> bytes:
    """The first `messages` messages of the shared FIT file (definitions included), re-framed:
    the whole 2,263-record file takes 0.35 s to parse, this cut a hundredth of it."""
    import io

    import fitparse
    raw = next(iter(sorted((SHARED / "heart" / "fit").glob("*.fit")))).read_bytes()
    ff = fitparse.FitFile(io.BytesIO(raw))
    end = None
    for i, _ in enumerate(ff.get_messages()):
        end = ff._file.tell()
        if i + 1 >= messages:
            break
    return _fit_fixed(raw[:end] + b"\0\0")


class Fit(FileTarget):
    name, suffix = "fit", ".fit"
    reader = ("winded.physiology", "load_hr_recording")

    def seeds(self):
        return [_small_fit()]

    def run(self, state, data, work):
        return super().run(state, _fit_fixed(data), work)


class Tcx(FileTarget):
    name, suffix = "tcx", ".tcx"
    reader = ("winded.physiology", "load_hr_recording")

    def seeds(self):
        text = (SHARED / "metabolic" / "hr_ramp.tcx").read_text()
        # the first 60 trackpoints: the reader's work per point is the same for all
        parts = text.split("<Trackpoint>")
        tail = "</Track></Lap></Activity></Activities></TrainingCenterDatabase>\n"
        return [("<Trackpoint>".join(parts[:61]).rsplit("</Trackpoint>", 1)[0] + "</Trackpoint>" + tail).encode()]


class Csv(FileTarget):
    name, suffix = "csv_recording", ".csv"
    reader = ("winded.physiology", "load_hr_recording")

    def seeds(self):
        out = []
        for p in [SHARED / "metabolic" / "hr_ramp.hr.csv", *sorted((SHARED / "heart" / "fit_csv").glob("*.csv"))]:
            out.append(b"\n".join(p.read_bytes().splitlines()[:80]) + b"\n")
        return out


class FaceModelJson(FileTarget):
    name, suffix = "face_model", ".json"
    reader = ("winded.expression.learned", "load_face_model")

    def seeds(self):
        return [_face_model_json()]


class CharacterToml(FileTarget):
    name, suffix = "character_toml", ".toml"
    reader = ("winded.character", "load_character")

    def seeds(self):
        return [b'age = 35\nsex = "female"\nheight = 1.68\nmass = 61.5\ntraining-level = 6\n'
                b'expressiveness = [1.0, 1.2, 0.8, 1.0]\nload_back = 5\nheart_model = "paper"\nseed = 7\n']


class CharacterJson(CharacterToml):
    name, suffix = "character_json", ".json"

    def seeds(self):
        return [json.dumps({"age": 35, "sex": "male", "mass": 80, "training_level": 4, "hr_rest": 55,
                            "hr_max": 185, "expressiveness": [1, 1, 1, 1], "seed": 3}).encode()]


class MappingJson(FileTarget):
    name, suffix = "mapping", ".json"
    reader = ("winded.retarget", "load_mapping")

    def seeds(self):
        return [json.dumps({"version": 1, "scale": 100, "map": {
            "mouth_stretch": [["Mouth_Stretch_L", 1.0], ["Mouth_Stretch_R", 1.0]],
            "mouth_open": [{"target": "Jaw_Open", "weight": 0.8}], "eye_squint": ["Eye_Squint"],
            "brows": [["Brow_Down", 1.0]]}}).encode()]


class HeadGlb(FileTarget):
    name, suffix = "head_glb", ".glb"
    reader = ("winded.export.heads", "load_head")

    def seeds(self):
        return [_small_glb()]


class HeadGltf(FileTarget):
    name, suffix = "head_gltf", ".gltf"
    reader = ("winded.export.heads", "load_head")

    def seeds(self):
        import pygltflib
        with tempfile.TemporaryDirectory() as d:
            p = Path(d, "h.glb")
            p.write_bytes(_small_glb())
            g = pygltflib.GLTF2().load(str(p))
            g.convert_buffers(pygltflib.BufferFormat.DATAURI)
            return [g.to_json().encode()]


class MotionVrma(FileTarget):
    """The motion reader of glTF/GLB/VRM/VRMA (winded.motion.gltf) on the shared VRMA file."""
    name, suffix = "motion_vrma", ".vrma"
    reader = ("winded.motion.load", "load_motion")

    def seeds(self):
        return [(SHARED / "mocap" / "vrma" / "test.vrma").read_bytes()]


class HeadObjFolder(Target):
    name = "head_obj_folder"

    def seeds(self):
        n, s = _small_obj_head()
        return [n.encode() + SEP + s.encode(), n.encode() + SEP + gzip.compress(s.encode(), mtime=0)]

    def run(self, state, data, work):
        from winded.export.heads import load_head
        folder = work / "head"
        folder.mkdir()
        parts = data.split(SEP)
        (folder / "neutral.obj").write_bytes(parts[0])
        for i, p in enumerate(parts[1:3]):
            name = ("jawOpen", "eyeBlink_L")[i] + (".obj.gz" if p[:2] == b"\x1f\x8b" else ".obj")
            (folder / name).write_bytes(p)
        return _reader_outcome(lambda: load_head(folder))


class CaptureSession(Target):
    name = "capture_session"

    def seeds(self):
        participant = (b'id = "p1"\nage = 30\nsex = "female"\nheight = 1.7\nmass = 62\ntraining_level = 5\n'
                       b'exercise = "run"\n[timing]\nface_offset_s = 0.0\n')
        face = b"time_s,mouth_stretch,mouth_open,eye_squint,brows\n0,0,0,0,0\n0.2,10,20,5,-10\n0.3,40,50,30,20\n"
        return [participant + SEP + face]

    def setup(self):
        return _small_bvh()

    def run(self, bvh, data, work):
        from winded.capture import load_session
        folder = work / "session"
        folder.mkdir()
        parts = data.split(SEP) + [b""]
        (folder / "participant.toml").write_bytes(parts[0])
        (folder / "face.csv").write_bytes(parts[1])
        (folder / "motion.bvh").write_bytes(bvh)
        return _reader_outcome(lambda: load_session(folder))


class Vmc(Target):
    name = "vmc_osc"

    def seeds(self):
        import numpy as np

        from winded.live.engine import default_local_offsets
        from winded.live.vmc import UNITY_BONES, BoneEncoder
        bones = ("Hips", "Spine", "Chest", "Neck", "Head", "LeftUpperLeg", "RightUpperLeg", "LeftLowerLeg",
                 "RightLowerLeg", "LeftFoot", "RightFoot", "LeftUpperArm", "RightUpperArm")
        pos = default_local_offsets(1.75)[[UNITY_BONES.index(b) for b in bones]]
        rot = np.tile([0.0, 0.0, 0.0, 1.0], (len(bones), 1))
        return [BoneEncoder(bones).encode(np.zeros(3), np.array([0, 0, 0, 1.0]), pos, rot, 0.5)]

    def setup(self):
        from winded.live.vmc import VmcParser
        return VmcParser(on_notice=lambda text: None)

    def run(self, parser, data, work):
        before = parser.stats.malformed
        parser.feed(data, time.monotonic())
        return CLEAN if parser.stats.malformed > before else ACCEPTED


class WebSocketInput(Target):
    name = "websocket_input"

    def seeds(self):
        bones = {"Hips": {"position": [0, 0.95, 0], "rotation": [0, 0, 0, 1]}, "Spine": {"rotation": [0, 0, 0, 1]},
                 "Head": {"rotation": [0.1, 0, 0, 0.995]}, "LeftUpperLeg": {"rotation": [0, 0, 0, 1]}}
        return [json.dumps({"type": "pose", "t_s": 1.25, "bones": bones}).encode(),
                json.dumps({"type": "pose", "mode": "world", "unit": "cm", "root": {"position": [0, 0, 0], "rotation": [0, 0, 0, 1]},
                            "bones": [{"name": "Hips", "position": [0, 95, 0], "rotation": [0, 0, 0, 1]}]}).encode()]

    def setup(self):
        from winded.live.ws import WsPoseParser
        return WsPoseParser(on_notice=lambda text: None)

    def run(self, parser, data, work):
        before = parser.stats.malformed  # the live parsers count and skip what they refuse
        parser.feed(data, time.monotonic())
        return CLEAN if parser.stats.malformed > before else ACCEPTED


class PreviewApi(Target):
    """Raw HTTP requests over a real loopback socket to a real PreviewServer (2 s clip)."""
    name = "preview_http"
    trace = False  # the server runs in its own threads; coverage is not traced there

    def seeds(self):
        body = json.dumps({"age": 40, "mass": 70, "expressiveness": [1, 1, 1, 1]}).encode()
        post = (b"POST /api/character HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Type: application/json\r\n"
                b"Content-Length: " + str(len(body)).encode() + b"\r\n\r\n" + body)
        gets = [b"GET /api/status HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n",
                b"GET /api/export?format=csv HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n",
                b"GET /api/character.toml HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n",
                b"GET /index.html HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n"]
        return [post, *gets]

    def setup(self):
        from winded.character import Character
        from winded.motion.synth import clip
        from winded.pipeline import ClipSpec
        from winded.preview.model import PreviewModel
        from winded.preview.server import PreviewServer
        static = Path(tempfile.mkdtemp(prefix="winded-fuzz-static-"))
        (static / "index.html").write_text("<!doctype html><title>fuzz</title>\n")
        model = PreviewModel([ClipSpec(motion=clip("run", 2.0, fps=30))])
        srv = PreviewServer(model, Character(), port=0, static_dir=static, log=lambda m: None).start()
        return srv

    def run(self, srv, data, work):
        port = srv.httpd.server_address[1]
        data = re.sub(rb"Host: [^\r\n]*", f"Host: 127.0.0.1:{port}".encode(), data, count=1)
        with socket.create_connection(("127.0.0.1", port), timeout=60) as s:
            s.sendall(data)
            s.shutdown(socket.SHUT_WR)  # a short body ends here: the server must answer, not wait
            chunks = []
            while True:
                b = s.recv(65536)
                if not b:
                    break
                chunks.append(b)
        reply = b"".join(chunks)
        m = re.match(rb"HTTP/1\.[01] (\d{3})", reply)
        if not m:
            # http.server answers nothing to a request line it cannot even split; a closed
            # connection is the clean refusal there (the server kept running: next case)
            return CLEAN
        status = int(m.group(1))
        if status >= 500 and status not in (501, 505):  # 501/505: http.server's answers to unknown methods/versions
            raise RuntimeError(f"HTTP {status}: {reply[:300]!r}")
        return ACCEPTED if status < 400 else CLEAN


TARGETS = {t.name: t for t in (Bvh(), Fit(), Tcx(), Csv(), FaceModelJson(), CharacterToml(), CharacterJson(),
                                MappingJson(), HeadGlb(), HeadGltf(), MotionVrma(), HeadObjFolder(), CaptureSession(), Vmc(),
                                WebSocketInput(), PreviewApi())}


# ---------------------------------------------------------------- mutations

HOSTILE_NUMBERS = [b"0", b"-1", b"-0", b"1e308", b"-1e308", b"1e999", b"nan", b"NaN", b"inf", b"-inf", b"Infinity",
                   b"9" * 40, b"1" + b"0" * 25, b"4294967296", b"2147483648", b"-2147483649", b"1e-320", b"0.0",
                   b"65535", b"255", b"true", b"null", b'"1"', b"[]", b"{}", b"1_0", b"0x10", b"1e20"]
INTERESTING_BYTES = [0x00, 0xFF, 0x7F, 0x80, 0x0A, 0x0D, 0x09, 0x20, 0x22, 0x5B, 0x7B, 0x2C]
_NUMBER = re.compile(rb"-?\d+(?:\.\d+)?(?:[eE][-+]?\d+)?")


def mutate(rng: random.Random, data: bytes, corpus: list[bytes]) -> bytes:
    b = bytearray(data)
    for _ in range(rng.choice((1, 1, 1, 2, 3, 6))):
        op = rng.randrange(9)
        n = len(b)
        if op == 0 and n:                                   # bit flip
            i = rng.randrange(n)
            b[i] ^= 1 << rng.randrange(8)
        elif op == 1 and n:                                 # interesting byte
            b[rng.randrange(n)] = rng.choice(INTERESTING_BYTES)
        elif op == 2 and n:                                 # delete a chunk
            i = rng.randrange(n)
            del b[i:i + rng.choice((1, 4, 16, 256, 4096))]
        elif op == 3 and n:                                 # duplicate a chunk
            i = rng.randrange(n)
            chunk = b[i:i + rng.choice((1, 8, 64, 1024))]
            j = rng.randrange(n)
            b[j:j] = chunk * rng.choice((1, 2, 16))
        elif op == 4:                                       # random bytes
            j = rng.randrange(n + 1)
            b[j:j] = bytes(rng.randrange(256) for _ in range(rng.choice((1, 2, 4, 8))))
        elif op in (5, 6):                                  # a number token -> a hostile one
            nums = [m.span() for m in _NUMBER.finditer(bytes(b[:65536]))]
            if nums:
                s, e = rng.choice(nums)
                b[s:e] = rng.choice(HOSTILE_NUMBERS)
        elif op == 7 and corpus:                            # splice with another corpus entry
            other = rng.choice(corpus)
            if other and n:
                i, j = rng.randrange(n), rng.randrange(len(other))
                b = b[:i] + other[j:j + rng.choice((16, 256, 4096))] + b[i:]
        elif op == 8 and n:                                 # truncate
            del b[rng.randrange(n):]
    return bytes(b[:MAX_CASE_BYTES])


# ---------------------------------------------------------------- worker

_lines: set = set()


def _tracer(frame, event, arg):
    code = frame.f_code
    if not code.co_filename.startswith(WINDED_SRC):
        return None
    _lines.add((code.co_filename, frame.f_lineno))

    def local(f, ev, a):
        if ev == "line":
            _lines.add((f.f_code.co_filename, f.f_lineno))
        return local
    return local


def _worker(target_name: str, conn, parent_end=None) -> None:
    if parent_end is not None:
        parent_end.close()  # else the worker holds its own pipe open and never sees the parent go
    import logging
    import warnings
    warnings.simplefilter("ignore")  # numpy's overflow warnings on hostile numbers are not errors
    logging.disable(logging.CRITICAL)  # python-osc logs every odd argument type it skips
    target = TARGETS[target_name]
    try:
        state = target.setup()
        # warm-up: the first run imports the reader's modules (seconds on a loaded machine),
        # which must not count against the first case's timeout
        with tempfile.TemporaryDirectory(prefix="winded-fuzz-") as d:
            target.run(state, target.seeds_cache[0], Path(d))
    except Exception:
        conn.send(("setup-failed", traceback.format_exc()))
        return
    conn.send(("ready", None))
    while True:
        msg = conn.recv()
        if msg is None:
            break
        data, trace = msg
        before = len(_lines)
        with tempfile.TemporaryDirectory(prefix="winded-fuzz-") as d:
            if trace and target.trace:
                sys.settrace(_tracer)
            try:
                outcome, detail = target.run(state, data, Path(d)), ""
            except BaseException as e:  # a traceback: what the user must never see
                if isinstance(e, KeyboardInterrupt):
                    raise
                outcome, detail = TRACEBACK, "".join(traceback.format_exception(e))[-3000:]
            finally:
                sys.settrace(None)
        rss_kb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
        conn.send((outcome, detail, len(_lines) > before, rss_kb))


class _Runner:
    def __init__(self, target_name: str, timeout_s: float):
        self.target_name, self.timeout_s = target_name, timeout_s
        self.proc = None
        self.conn = None

    def start(self):
        ctx = mp.get_context("fork")
        parent, child = ctx.Pipe()
        self.proc = ctx.Process(target=_worker, args=(self.target_name, child, parent), daemon=True)
        self.proc.start()
        child.close()
        self.conn = parent
        if not parent.poll(600):
            raise RuntimeError(f"{self.target_name}: worker did not start")
        kind, detail = parent.recv()
        if kind != "ready":
            raise RuntimeError(f"{self.target_name}: setup failed:\n{detail}")

    def run(self, data: bytes, trace: bool):
        if self.proc is None or not self.proc.is_alive():
            self.start()
        self.conn.send((data, trace))
        if self.conn.poll(self.timeout_s):
            try:
                return self.conn.recv()
            except EOFError:
                pass
            self.kill()
            return (TRACEBACK, "the worker process died", False, 0)
        self.kill()
        return (HANG, f"no answer within {self.timeout_s} s", False, 0)

    def kill(self):
        if self.proc is not None:
            self.proc.kill()
            self.proc.join(10)
        self.proc = None

    def close(self):
        if self.proc is not None and self.proc.is_alive():
            try:
                self.conn.send(None)
                self.proc.join(10)
            except OSError:
                pass
        self.kill()


def fuzz_target(name: str, n: int, *, seed: int = 0, timeout_s: float = 10.0, save: Path | None = None,
                progress=None) -> dict:
    """Run `n` cases against target `name`; returns the table row (and the failing cases)."""
    target = TARGETS[name]
    rng = random.Random(f"{seed}:{name}")
    corpus = list(target.seeds())
    target.seeds_cache = list(corpus)
    runner = _Runner(name, timeout_s)
    row = {"target": name, "cases": 0, CLEAN: 0, ACCEPTED: 0, TRACEBACK: 0, HANG: 0, "peak_rss_mb": 0.0,
           "corpus": len(corpus), "failures": [], "seed_outcomes": []}
    t0 = time.monotonic()
    try:
        for i in range(n):
            data = corpus[i] if i < len(corpus) else mutate(rng, rng.choice(corpus), corpus)
            outcome, detail, new_lines, rss_kb = runner.run(data, i % TRACE_EVERY == 0)
            row["cases"] += 1
            row[outcome] += 1
            if i < len(target.seeds_cache):
                row["seed_outcomes"].append(outcome)
            row["peak_rss_mb"] = max(row["peak_rss_mb"], rss_kb / 1024)
            if new_lines and outcome != HANG and len(corpus) < 2000:
                corpus.append(data)
            if outcome in (TRACEBACK, HANG):
                row["failures"].append((outcome, data, detail))
                if save is not None:
                    save.mkdir(parents=True, exist_ok=True)
                    stem = f"{name}-{outcome}-{i}"
                    (save / f"{stem}.case").write_bytes(data)
                    (save / f"{stem}.txt").write_text(detail)
            if progress is not None and (i + 1) % 500 == 0:
                progress(row, time.monotonic() - t0)
    finally:
        runner.close()
    row["corpus"] = len(corpus)
    row["seconds"] = time.monotonic() - t0
    return row


def _table(rows) -> str:
    head = f"{'target':<18}{'cases':>8}{'clean':>8}{'accepted':>10}{'tracebacks':>12}{'hangs':>7}{'peak MB':>9}{'corpus':>8}{'s':>7}"
    lines = [head, "-" * len(head)]
    for r in rows:
        lines.append(f"{r['target']:<18}{r['cases']:>8}{r[CLEAN]:>8}{r[ACCEPTED]:>10}{r[TRACEBACK]:>12}{r[HANG]:>7}"
                     f"{r['peak_rss_mb']:>9.0f}{r['corpus']:>8}{r.get('seconds', 0):>7.0f}")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("-n", type=int, default=10_000, help="cases per target (default 10000)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--timeout", type=float, default=10.0, help="seconds per case before it counts as a hang")
    ap.add_argument("--targets", default=",".join(TARGETS), help="comma-separated: " + ", ".join(TARGETS))
    ap.add_argument("--save", type=Path, default=None, help="folder to keep traceback and hang cases in")
    args = ap.parse_args(argv)
    names = [t for t in args.targets.split(",") if t]
    unknown = [t for t in names if t not in TARGETS]
    if unknown:
        ap.error(f"unknown target(s) {', '.join(unknown)}")
    sys.path.insert(0, str(REPO / "bench"))
    from conditions import load_line, machine_line  # what every bench prints beside its figures
    print(machine_line(), flush=True)
    print(f"winded fuzz: {args.n} cases per target, seed {args.seed}, timeout {args.timeout} s per case; "
          f"load average {os.getloadavg()[0]:.2f} at start", flush=True)
    rows = []
    for name in names:
        def progress(row, dt):
            print(f"  {row['target']}: {row['cases']} cases, {row[TRACEBACK]} tracebacks, {row[HANG]} hangs, "
                  f"{dt:.0f} s", flush=True)
        row = fuzz_target(name, args.n, seed=args.seed, timeout_s=args.timeout, save=args.save, progress=progress)
        rows.append(row)
        for outcome, data, detail in row["failures"][:3]:
            last = detail.strip().splitlines()[-1] if detail.strip() else ""
            print(f"  {name} {outcome}: {last[:160]}  (case {data[:60]!r})", flush=True)
        print(_table([row]).splitlines()[-1] + f"   (load average {os.getloadavg()[0]:.2f} at its end)", flush=True)
    print()
    print(_table(rows))
    print(load_line())
    return 1 if any(r[TRACEBACK] or r[HANG] for r in rows) else 0


if __name__ == "__main__":
    raise SystemExit(main())
