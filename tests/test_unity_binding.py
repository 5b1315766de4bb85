"""The Unity package (engines/unity/) on Debian's Mono: the C# binding (Winded.Native), the safe
wrapper, WindedRig (what the WindedFace MonoBehaviour does per frame, in Unity's space) and the
blend-shape name matching, compiled with mcs and run against the built libwinded on the shared
clips, equal to the C library (ctypes, same process inputs) and to the Python reference
(StreamingPipeline) within 1e-6; the struct layouts against the C compiler's (Linux x86-64 and,
with clang's Windows target, Win64); the P/Invoke declarations against every function of
winded.h; the MonoBehaviour and the editor script compiled against a stub of the UnityEngine
types they use (tests/unity/UnityEngineStub.cs: a compile check only, nothing of it runs).

What this cannot show: that WindedFace behaves in the Unity editor (no Unity here)."""
from __future__ import annotations

import ctypes
import functools
import hashlib
import json
import math
import os
import re
import shutil
import subprocess
import tempfile
from pathlib import Path

import numpy as np
import pytest

from conftest import MOCAP, REPO
from runtime_support import built, c_declarations, library
from winded import native
from winded.body import Loads
from winded.character import Character
from winded.live.engine import StreamingPipeline
from winded.live.replay import vmc_clip
from winded.live.vmc import UNITY_BONES, UNITY_INDEX, PoseFrame, winded_to_unity_positions, winded_to_unity_quaternions
from winded.motion import load_bvh
from winded.physiology.person import Person

TOL = 1e-6
UNITY = REPO / "engines" / "unity"
# everything of the package that compiles without UnityEngine (WindedFace.cs needs it)
PLAIN_CS = ["Native.cs", "WindedHandles.cs", "WindedCharacter.cs", "WindedBones.cs", "WindedBlendShapes.cs"]
TESTS_CS = REPO / "tests" / "unity"
# UnityEngine.HumanBodyBones in value order (docs.unity3d.com/ScriptReference/HumanBodyBones.html lists
# UpperChest after Chest, but its value is 54: it was appended in Unity 5.6, before LastBone)
UNITY_ENUM = ("Hips LeftUpperLeg RightUpperLeg LeftLowerLeg RightLowerLeg LeftFoot RightFoot Spine Chest Neck Head "
              "LeftShoulder RightShoulder LeftUpperArm RightUpperArm LeftLowerArm RightLowerArm LeftHand RightHand "
              "LeftToes RightToes LeftEye RightEye Jaw").split() + [
    f"{s}{f}{p}" for s in ("Left", "Right") for f in ("Thumb", "Index", "Middle", "Ring", "Little")
    for p in ("Proximal", "Intermediate", "Distal")] + ["UpperChest"]
FRAME_FIELDS = (["t_s"] + [f"components{i}" for i in range(4)] + [f"arkit{i}" for i in range(52)] +
                ["breath_puff", "gulp", "breath_cycle", "nhr", "hr_bpm", "vo2_ml_kg_min", "respiration_rate_bpm",
                 "fatigue", "epoc_ml_kg", "energy_kcal", "power_w_per_kg", "power_w", "work_j", "at_rest", "fired"])


# ------------------------------------------------------------------ build and run
def _mcs(out: Path, sources, *, target="library", refs=()):
    cmd = ["mcs", "-nologo", "-unsafe", "-warnaserror+", f"-target:{target}", f"-out:{out}",
           *[f"-r:{r}" for r in refs], *map(str, sources)]
    r = subprocess.run(cmd, capture_output=True, text=True)
    assert r.returncode == 0, f"mcs failed on {out.name}:\n{r.stdout}{r.stderr}"
    return out


@functools.lru_cache(maxsize=None)
def compiled() -> Path:
    """The C# assemblies, compiled once per session into a temp dir keyed by their sources."""
    sources = sorted(UNITY.rglob("*.cs")) + sorted(TESTS_CS.glob("*.cs"))
    h = hashlib.sha256(b"".join(p.read_bytes() for p in sources)).hexdigest()[:16]
    d = Path(tempfile.gettempdir()) / f"winded-unity-{h}"
    if (d / "done").is_file():
        return d
    d.mkdir(exist_ok=True)
    plain = [UNITY / "Runtime" / f for f in PLAIN_CS]
    _mcs(d / "WindedConformance.exe", plain + [TESTS_CS / "WindedConformance.cs"], target="exe")
    # compile check only: the MonoBehaviour and the editor script against the stub of UnityEngine
    stub = _mcs(d / "UnityEngine.dll", [TESTS_CS / "UnityEngineStub.cs"])
    runtime = _mcs(d / "Winded.Runtime.dll", sorted((UNITY / "Runtime").glob("*.cs")), refs=[stub])
    editor_cs = sorted((UNITY / "Editor").glob("*.cs"))
    if editor_cs:
        editor_stub = _mcs(d / "UnityEditor.dll", [TESTS_CS / "UnityEditorStub.cs"], refs=[stub])
        _mcs(d / "Winded.Editor.dll", editor_cs, refs=[stub, editor_stub, runtime])
    _mcs(d / "Samples.dll", sorted((UNITY / "Samples~").rglob("*.cs")), refs=[stub, runtime])
    (d / "done").write_text("ok")
    return d


@functools.lru_cache(maxsize=None)
def plugins() -> Path:
    """engines/unity/build-plugin.sh on the session's CMake build, into a temp Plugins folder."""
    out = Path(tempfile.mkdtemp(prefix="winded-unity-plugins-"))
    r = subprocess.run([str(UNITY / "build-plugin.sh"), "--build-dir", str(built()), "--plugins", str(out)],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stdout + r.stderr
    return out


def mono(*args, check=True) -> subprocess.CompletedProcess:
    env = dict(os.environ, LD_LIBRARY_PATH=str(plugins() / "Linux" / "x86_64"))
    r = subprocess.run(["mono", str(compiled() / "WindedConformance.exe"), *map(str, args)], capture_output=True,
                       text=True, env=env)
    if check:
        assert r.returncode == 0, r.stdout + r.stderr
    return r


def run_script(tmp_path: Path, lines: list[str]) -> list[list[str]]:
    script, out = tmp_path / "script.txt", tmp_path / "out.txt"
    script.write_text("\n".join(lines) + "\n")
    mono("run", script, out)
    return [ln.split(" ") for ln in out.read_text().splitlines()]


def hx(v) -> str:
    """A double as the hex of its bits, which the C# program reads exactly (its decimal parser is
    not correctly rounded: 73 of 300,000 random values came back one ulp off)."""
    return "h" + np.float64(v).view(np.uint64).item().to_bytes(8, "big").hex()


def fmt(a) -> str:
    h = np.ascontiguousarray(np.ravel(np.asarray(a, float)), ">f8").tobytes().hex()
    return " ".join("h" + h[i:i + 16] for i in range(0, len(h), 16))


def num(tok: str) -> float:
    return float(np.frombuffer(bytes.fromhex(tok[1:]), ">f8")[0]) if tok[0] == "h" else float(tok)


def options_line(o: native.Options, tag="options") -> str:
    parts = []
    for name, _ in native.Options._fields_:
        v = getattr(o, name)
        if name == "expressiveness":
            parts.append("expressiveness=" + ",".join(hx(x) for x in v))
        elif isinstance(v, float):
            parts.append(f"{name}={hx(v)}")
        else:
            parts.append(f"{name}={v}")
    return tag + " " + " ".join(parts)


def c_row(f: native.Frame) -> np.ndarray:
    return np.array([f.t_s, *f.components, *f.arkit, f.breath_puff, f.gulp, f.breath_cycle, f.nhr, f.hr_bpm,
                     f.vo2_ml_kg_min, f.respiration_rate_bpm, f.fatigue, f.epoc_ml_kg, f.energy_kcal, f.power_w_per_kg,
                     f.power_w, f.work_j, f.at_rest, f.fired], float)


def cs_rows(out, tag="frame") -> np.ndarray:
    rows = [row[1:] for row in out if row[0] == tag]
    flat = [tok for row in rows for tok in row]
    is_hex = np.array([tok[0] == "h" for tok in flat], bool)
    vals = np.zeros(len(flat))
    vals[is_hex] = np.frombuffer(bytes.fromhex("".join(tok[1:] for tok in flat if tok[0] == "h")), ">f8")
    vals[~is_hex] = [float(tok) for tok in flat if tok[0] != "h"]
    return vals.reshape(len(rows), -1)


def worst(a: np.ndarray, b: np.ndarray) -> float:
    assert a.shape == b.shape, (a.shape, b.shape)
    return float(np.max(np.abs(a - b))) if a.size else 0.0


def compare_python(py_frames, rows, where):
    """Every output of the Python reference (LiveFrame) against the C# rows."""
    col = {n: i for i, n in enumerate(FRAME_FIELDS)}
    assert len(py_frames) == len(rows), where
    for k, (p, r) in enumerate(zip(py_frames, rows)):
        pairs = [(p.components, r[1:5]), (p.arkit, r[5:57]), ([p.nhr, p.hr_bpm, p.power_w_per_kg,
                  p.respiration_rate_bpm, p.fatigue, p.epoc_ml_kg, p.events.get("breath_puff", 0.0),
                  p.events.get("gulp", 0.0)], r[[col["nhr"], col["hr_bpm"], col["power_w_per_kg"],
                  col["respiration_rate_bpm"], col["fatigue"], col["epoc_ml_kg"], col["breath_puff"], col["gulp"]]])]
        for a, b in pairs:
            d = worst(np.asarray(a, float), np.asarray(b, float))
            assert d <= TOL, f"{where} frame {k}: C# differs from Python by {d:.3g}"
        assert bool(p.at_rest) == bool(r[col["at_rest"]]) and abs(p.t_s - r[0]) <= 1e-9, f"{where} frame {k}"


@pytest.fixture(scope="module", autouse=True)
def lib():
    return library()


# ------------------------------------------------------------------ clips
def world_frames(path, every=1):
    """World poses of a clip's humanoid bones (winded space), their Unity names, dt."""
    from winded.humanoid import map_humanoid
    from winded.live.vmc import canonical_to_unity

    m = load_bvh(path)
    by = {canonical_to_unity(c): j for c, j in map_humanoid(m.skeleton, source=m.source).index.items()}
    names = [b for b in UNITY_BONES if b in by]
    j = np.array([by[b] for b in names])
    return names, m.positions_m[::every][:, j], m.rotations_xyzw[::every][:, j], m.dt_s * every


def pose_frame(names, pos, rot):
    idx = np.array([UNITY_INDEX[b] for b in names])
    present = np.zeros(55, bool)
    present[idx] = True
    lp, lr = np.zeros((55, 3)), np.full((55, 4), np.nan)
    lp[idx] = pos
    if rot is not None:
        lr[idx] = rot
    return PoseFrame(lp, lr, present, np.zeros(3), np.array([0.0, 0.0, 0.0, 1.0]), None, 0.0, kind="world")


def character(**kw):
    person = Person(age_years=kw.pop("age", 35), sex=kw.pop("sex", "unspecified"), height_m=kw.pop("height", 1.75),
                    mass_kg=kw.pop("mass", 75), training_level=kw.pop("tl", 4))
    return Character(person=person, height_given=person.height_m != 1.75, **kw)


# ------------------------------------------------------------------ the API surface
def _c_functions():
    return {name: len(args) for name, (_, args) in c_declarations().items()}


def test_binding_declares_every_function_of_the_c_api_with_its_arguments():
    c = _c_functions()
    cs = {}
    # parameter attributes ([In], [Out], [MarshalAs(...)]) left out: they hold parentheses
    text = re.sub(r"\[(?:In|Out|MarshalAs\([^)]*\))\]\s*", "", (UNITY / "Runtime" / "Native.cs").read_text())
    for m in re.finditer(r"(?:EntryPoint = \"(\w+)\"\)\]\s*)?public static extern [\w\[\]]+ (winded_\w+)\(([^)]*)\)", text):
        name = m.group(1) or m.group(2)
        args = m.group(3).strip()
        cs.setdefault(name, set()).add(0 if not args else args.count(",") + 1)
    assert len(c) >= 40
    assert sorted(cs) == sorted(c), f"missing in C#: {sorted(set(c) - set(cs))}, extra: {sorted(set(cs) - set(c))}"
    for name, n in c.items():
        assert cs[name] == {n}, f"{name}: C has {n} arguments, C# {cs[name]}"


# a C type (const dropped, arrays as pointers) -> the C# types that marshal to it
_HANDLES = {"winded_character": "CharacterHandle", "winded_crowd": "CrowdHandle", "winded_face": "FaceHandle",
            "winded_heart": "HeartHandle", "winded_face_model": "FaceModelHandle", "winded_mapping": "MappingHandle"}
_CS_FOR_C = {"double": {"double"}, "int": {"int"}, "size_t": {"UIntPtr"}, "void": {"void"}, "uint64_t": {"ulong"},
             "double*": {"double[]"}, "int*": {"int[]"}, "char*": {"byte[]"}, "void*": {"byte[]"},
             "const char*": {"string", "IntPtr"},  # an argument the library reads / a returned string
             "winded_options*": {"ref WindedOptions", "WindedOptions[]"},
             "winded_frame*": {"out WindedFrame", "ref WindedFrame", "WindedFrame[]"},
             "winded_info*": {"out WindedInfo64", "out WindedInfo32"},
             **{f"{c}*": {cs, "IntPtr"} for c, cs in _HANDLES.items()},
             **{f"{c}**": {f"out {cs}"} for c, cs in _HANDLES.items()}}


def _c_type(decl: str, returned=False) -> str:
    """'const double *rest_m' -> 'double*', 'const double features[4]' -> 'double*',
    'const char *' (returned) -> 'const char*'."""
    decl = decl.strip()
    arr = decl.endswith("]")
    decl = re.sub(r"\[[^]]*\]$", "", decl).strip()
    if not returned:
        decl = re.sub(r"\s*\b\w+$", "", decl) if re.search(r"[\w\*]\s+\**\w+$|\*\w+$", decl) else decl
    const_char = re.match(r"const\s+char\s*\*$", decl)
    t = re.sub(r"\bconst\b", "", decl).replace(" ", "") + ("*" if arr else "")
    return "const char*" if const_char else t


def _c_signatures(text: str) -> dict:
    return {name: (_c_type(ret, returned=True), [_c_type(a) for a in args])
            for name, (ret, args) in c_declarations(text).items()}


def _cs_signatures(text: str) -> dict:
    text = re.sub(r"\[(?:In|Out|MarshalAs\([^)]*\))\]\s*", "", text)
    out = {}
    for m in re.finditer(r"(?:EntryPoint = \"(\w+)\"\)\]\s*)?public static extern ([\w\[\]]+) (winded_\w+)\(([^)]*)\)", text):
        args = [re.sub(r"\s+\w+$", "", a.strip()) for a in m.group(4).split(",")] if m.group(4).strip() else []
        out.setdefault(m.group(1) or m.group(3), []).append((m.group(2), args))
    return out


def _signature_mismatches(c_text: str, cs_text: str) -> list:
    c, cs = _c_signatures(c_text), _cs_signatures(cs_text)
    bad = []
    for name, (ret, args) in c.items():
        for cs_ret, cs_args in cs.get(name, []):
            if cs_ret not in _CS_FOR_C[ret]:
                bad.append(f"{name}: returns {ret}, C# {cs_ret}")
            if len(cs_args) != len(args):
                bad.append(f"{name}: {len(args)} arguments, C# {len(cs_args)}")
                continue
            for i, (a, b) in enumerate(zip(args, cs_args)):
                if b not in _CS_FOR_C[a]:
                    bad.append(f"{name} argument {i + 1}: C {a}, C# {b} (expected one of {sorted(_CS_FOR_C[a])})")
    return bad


def _c_struct_fields(text: str, name: str) -> list:
    """[(field, C type, array length)] of `typedef struct name { ... } name;`."""
    text = re.sub(r"/\*.*?\*/", "", text, flags=re.S)
    consts = {k: int(v) for k, v in re.findall(r"#define (WINDED_N_\w+) (\d+)", text)}
    body = re.search(r"typedef struct %s \{(.*?)\} %s;" % (name, name), text, flags=re.S).group(1)
    out = []
    for decl in body.split(";"):
        m = re.match(r"\s*([\w ]+?)\s+(\w+(?:\[\w+\])?(?:\s*,\s*\w+(?:\[\w+\])?)*)\s*$", decl)
        if m:
            for v in m.group(2).split(","):
                n, _, k = v.strip().partition("[")
                k = k.rstrip("]")
                out.append((n, m.group(1), (consts[k] if k in consts else int(k)) if k else 1))
    return out


def _cs_struct_fields(text: str, name: str) -> list:
    body = re.search(r"struct %s\s*\{(.*?)\n    \}" % name, text, flags=re.S).group(1)
    out = []
    for m in re.finditer(r"^\s*public (fixed )?(\w+) ([\w\s,\[\]\.]+?);", re.sub(r"//.*", "", body), flags=re.M):
        for v in m.group(3).split(","):
            n, _, k = v.strip().partition("[")
            k = k.rstrip("]").replace("Native.", "WINDED_")
            out.append((n, m.group(2), k))
    return out


_CS_FIELD = {"double": "double", "int": "int", "uint64_t": "ulong", "size_t": "UIntPtr"}


def _struct_mismatches(c_text: str, cs_text: str) -> list:
    consts = {k: int(v) for k, v in re.findall(r"#define (WINDED_N_\w+) (\d+)", c_text)}
    bad = []
    for c_name, cs_name, c_long in (("winded_options", "WindedOptions", None), ("winded_frame", "WindedFrame", None),
                                    ("winded_info", "WindedInfo64", "long"), ("winded_info", "WindedInfo32", "int")):
        c, cs = _c_struct_fields(c_text, c_name), _cs_struct_fields(cs_text, cs_name)
        if [f[0] for f in c] != [f[0] for f in cs]:
            bad.append(f"{cs_name}: fields {[f[0] for f in cs]}, C {[f[0] for f in c]}")
            continue
        for (n, ct, k), (_, cst, csk) in zip(c, cs):
            want = c_long if ct == "long" else _CS_FIELD.get(ct)
            n_cs = 1 if not csk else consts[csk] if csk in consts else int(csk) if csk.isdigit() else -1
            if cst != want or n_cs != k:
                bad.append(f"{cs_name}.{n}: C {ct}[{k}], C# {cst}[{n_cs}]")
    return bad


def test_binding_argument_return_and_field_types_match_winded_h():
    """Every P/Invoke declaration's return and argument types and every struct field's type and
    array length against winded.h (sizes and offsets: the layout test below); a changed type on
    either side fails here."""
    c_text = (REPO / "runtime" / "include" / "winded.h").read_text()
    cs_text = (UNITY / "Runtime" / "Native.cs").read_text()
    assert len(_c_signatures(c_text)) >= 40 and len(_c_struct_fields(c_text, "winded_frame")) == 18
    assert _signature_mismatches(c_text, cs_text) == []
    assert _struct_mismatches(c_text, cs_text) == []
    # the checks see a mismatch: a float time, a missing out, an int seed, an array one short
    for a, b in (("double t_s,\n            [Out] WindedFrame[] out_);", "float t_s,\n            [Out] WindedFrame[] out_);"),
                 ("out CharacterHandle out_", "CharacterHandle out_"), ("public ulong seed;", "public int seed;"),
                 ("public fixed double expressiveness[4];", "public fixed double expressiveness[3];")):
        assert a in cs_text, a
        mutated = cs_text.replace(a, b, 1)
        assert _signature_mismatches(c_text, mutated) + _struct_mismatches(c_text, mutated), b


def _c_layout_program(fields: dict) -> str:
    rows = []
    for struct, names in fields.items():
        c = {"WindedOptions": "winded_options", "WindedFrame": "winded_frame", "WindedInfo64": "winded_info",
             "WindedInfo32": "winded_info"}[struct]
        rows.append(f"sizeof({c})")
        rows += [f"offsetof({c}, {n})" for n in names]
    return ("#include <stddef.h>\n#include \"winded.h\"\n"
            f"const long long layout[] = {{{', '.join(rows)}}};\n"
            "#ifndef DATA_ONLY\n#include <stdio.h>\nint main(void) { for (size_t i = 0; i < sizeof layout / sizeof *layout; i++) printf(\"%lld\\n\", layout[i]); "
            "return 0; }\n#endif\n")


def test_struct_layouts_equal_the_c_compilers_on_linux_and_win64(tmp_path):
    """Marshal.SizeOf / OffsetOf of every field against offsetof: the host C compiler (LP64) and
    clang for x86_64-pc-windows-msvc (LLP64, C's long is 4 bytes: WindedInfo32)."""
    lines = mono("layout").stdout.splitlines()
    cs = {}
    for ln in lines[:-1]:
        key, v = ln.rsplit(" ", 1)
        struct, field = key[:-5], "size"
        if not key.endswith(" size"):
            struct, field = key.split(".")
        cs.setdefault(struct, {})[field] = int(v)
    fields = {s: [f for f in d if f != "size"] for s, d in cs.items()}
    (tmp_path / "layout.c").write_text(_c_layout_program(fields))
    inc = f"-I{REPO / 'runtime' / 'include'}"
    subprocess.run(["cc", inc, "-o", str(tmp_path / "layout"), str(tmp_path / "layout.c")], check=True)
    host = [int(v) for v in subprocess.run([str(tmp_path / "layout")], capture_output=True, text=True).stdout.split()]
    asm = subprocess.run(["clang", "-target", "x86_64-pc-windows-msvc", "-ffreestanding", "-DDATA_ONLY", inc, "-S", "-o", "-",
                          str(tmp_path / "layout.c")], capture_output=True, text=True, check=True).stdout
    win = [int(v) for v in re.findall(r"\.quad\s+(\d+)", asm)]
    assert len(host) == len(win) == sum(len(v) + 1 for v in fields.values())
    k = 0
    for struct, names in fields.items():
        expected = win if struct == "WindedInfo32" else host
        for name in ["size"] + names:
            assert cs[struct][name] == expected[k], f"{struct}.{name}: C# {cs[struct][name]}, C {expected[k]}"
            if struct in ("WindedOptions", "WindedFrame"):
                assert host[k] == win[k], f"{struct}.{name} differs between Linux and Win64"
            k += 1
    assert lines[-1] == "LongIs32Bits False"


def test_tables_bones_unity_enum_arkit_and_facs_equal_the_library(lib):
    rows = [ln.split() for ln in mono("tables").stdout.splitlines()]
    assert rows[0] == ["version", lib.winded_version().decode(), "8"]  # the double build, as the reference
    bones = [r for r in rows if r[0] == "bone"]
    assert len(bones) == 55
    for r in bones:
        i = int(r[1])
        name = r[2]
        assert name == r[3] == UNITY_BONES[i], f"winded id {i}: library {name}, package {r[3]}"
        assert UNITY_ENUM[int(r[4])] == name, f"{name}: HumanBodyBones value {r[4]} is {UNITY_ENUM[int(r[4])]}"
        assert int(r[5]) == i  # FromUnity inverts ToUnity
        assert int(r[6]) == ctypes.CDLL(str(built() / native.LIB_NAME)).winded_bone_parent(i)
        assert int(r[7]) == i  # case-insensitive lookup
    arkit = [r for r in rows if r[0] == "arkit"]
    from winded.retarget import ARKIT_NAMES

    assert [r[2] for r in arkit] == [r[3] for r in arkit] == list(ARKIT_NAMES)
    assert [r[2] for r in rows if r[0] == "facs"] == [lib.winded_facs_name(i).decode() for i in range(17)]
    assert rows[-1] == ["bone_id_unknown", "-1"]
    # the compile stub's enum carries the same values as the table above
    stub = dict(re.findall(r"(\w+) = (\d+)", (TESTS_CS / "UnityEngineStub.cs").read_text()))
    assert all(int(stub[n]) == v for v, n in enumerate(UNITY_ENUM)) and stub["LastBone"] == "55"


def test_blend_shape_names_match_like_the_python_side(tmp_path):
    from winded.export.heads.types import match_arkit_names
    from winded.retarget import ARKIT_NAMES

    names = []
    for n in ARKIT_NAMES:
        snake = re.sub(r"([A-Z])", r"_\1", n)
        names += [n, n.upper(), n.lower(), snake, snake.upper(), f" {n} "]
        if n.endswith(("Left", "Right")):
            base, side = (n[:-4], "L") if n.endswith("Left") else (n[:-5], "R")
            names += [f"{base}_{side}", f"{base}.{side.lower()}", f"{base}-{side}", f"{base} {side}", f"{base}{side}"]
        else:
            names += [f"{n}_L", f"{n}_R", f"{n}Left"]  # the ICT FaceKit's halves of unsided shapes
    names += ["Basis", "eyeBlink", "mouthSmile_M", "jaw_open_", "EYE_BLINK_LEFT", "eye-blink.L", "browDown",
              "cheekPuffRight", "mouthSmile_LL", "", "noseSneer_X", "tongue_out"]
    prefixed = ["blendShape1.jawOpen", "Face.eyeBlink_L", "head_geo.BROW_INNER_UP", "a.b.cheekPuff_R", "blendShape2.Basis"]
    (tmp_path / "names.txt").write_text("\n".join(names + prefixed) + "\n")
    mono("match", tmp_path / "names.txt", tmp_path / "out.txt")
    got = (tmp_path / "out.txt").read_text().split("\n")[:-1]
    assert len(got) == len(names) + len(prefixed)
    py = match_arkit_names(names)
    for n, g in zip(names, got):
        assert g == py.get(n, "-"), f"{n!r}: C# {g}, Python {py.get(n, '-')}"
    assert sum(g != "-" for g in got[:len(names)]) > 52 * 6
    # the Unity rule: a prefix up to the last '.' is dropped when the whole name does not match
    for n, g in zip(prefixed, got[len(names):]):
        assert g == match_arkit_names([n.rsplit(".", 1)[1]]).get(n.rsplit(".", 1)[1], "-"), n
    assert got[len(names):] == ["jawOpen", "eyeBlinkLeft", "browInnerUp", "cheekPuff", "-"]


# ------------------------------------------------------------------ conformance on the shared clips
def test_rig_in_unity_space_equals_c_and_python_frame_by_frame(tmp_path):
    """WindedRig (WindedFace's per-frame path) fed the CMU iClone clip at 60 fps in Unity's space
    (bones in Unity's enum order, not winded's), with loads, jittered times, a repeated time
    (a paused game: skipped), a 2 s pause (a gap), idle frames and a loop seam."""
    names, pos, rot, dt = world_frames(MOCAP / "cmu_iclone" / "002_03.bvh")
    ch = character(loads=Loads(5.0, 0.0, 8.0), seed=3)
    order = sorted(range(len(names)), key=lambda i: UNITY_ENUM.index(names[i]))  # Animator's order
    u_pos, u_rot = winded_to_unity_positions(pos), winded_to_unity_quaternions(rot)
    lines = [options_line(native.options_for(ch)), "rig " + " ".join(names[i] for i in order)]
    py = StreamingPipeline.from_first_frame(ch, pose_frame(names, pos[0], rot[0]))
    nat = native.NativePipeline.from_first_frame(ch, pose_frame(names, pos[0], rot[0]))
    py_out, c_out = [], []
    rng = np.random.default_rng(7)
    t = 0.0
    F = 520
    for k in range(F):
        f = k % len(pos)
        if k == 250:
            t += 2.0
        if k == 400:
            for _ in range(20):
                t += 1 / 30
                lines.append(f"idle {hx(t)}")
                py_out.append(py.idle(t))
                nat.idle(t)
                c_out.append(c_row(nat._frame))
            t += 1 / 30
        vals = np.concatenate([u_pos[f][order], u_rot[f][order]], axis=1)
        lines.append(f"pose {hx(t)} {fmt(vals)}")
        frame = pose_frame(names, pos[f], rot[f])
        py_out.append(py.push(frame, t))
        nat.push(frame, t)
        c_out.append(c_row(nat._frame))
        if k == 100:
            lines.append(f"pose {hx(t)} {fmt(vals)}")  # the same time again: skipped
        t += dt * (1.0 + 0.25 * rng.uniform(-1, 1))
    lines += ["joints", "info"]
    out = run_script(tmp_path, lines)
    assert sum(r[0] == "skipped" for r in out) == 1
    rows = cs_rows(out)
    d_c = worst(rows, np.array(c_out))
    assert d_c == 0.0, f"C# vs C: {d_c:.3g}"  # the same library on the same bits: bit for bit
    compare_python(py_out, rows, "rig")
    joints = cs_rows(out, "joints")[0].reshape(-1, 3)
    assert worst(joints, nat._joints()) == 0.0 and worst(joints, py_out[-1].joints_m) <= TOL
    info = [r for r in out if r[0] == "info"][0]
    i = nat.info()
    assert (int(info[1]), int(info[7]), int(info[8]), int(info[9])) == (i["n_bones"], i["frames"], i["gaps"], i["rejected_frames"])
    assert num(info[6]) == i["displaced_mass_kg"] and i["gaps"] >= 1 and i["rejected_frames"] == py.mechanics.rejected_frames
    # the face moved: the comparison is not one of zeros
    assert rows[:, 5:57].max() > 0.05 and rows[:, FRAME_FIELDS.index("hr_bpm")].max() > 90


def test_rig_120fps_paper_heart_height_rescale_and_run_time_changes(tmp_path):
    """CMU 3ds Max at 120 fps through the rig: paper heart model, a 1.62 m rescale, a 55-year-old
    woman; Python for the first 150 frames, then the run-time calls (expressiveness, loads, a
    measured heart rate, an NHR target, back to the model) against the C library for all."""
    names, pos, rot, dt = world_frames(MOCAP / "cmu_max" / "131_01.bvh")
    ch = character(heart_model="paper", height=1.62, sex="female", age=55, seed=11,
                   expressiveness=(1.5, 0.5, 2.0, 1.0))
    u_pos, u_rot = winded_to_unity_positions(pos), winded_to_unity_quaternions(rot)
    lines = [options_line(native.options_for(ch)), "rig " + " ".join(names)]
    py = StreamingPipeline.from_first_frame(ch, pose_frame(names, pos[0], rot[0]))
    nat = native.NativePipeline.from_first_frame(ch, pose_frame(names, pos[0], rot[0]))
    py_out, c_out = [], []
    changes = {150: ("set_expressiveness 2 2 0.5 3", lambda: nat.set_expressiveness([2, 2, 0.5, 3])),
               250: ("set_loads 10 10 0", lambda: nat.set_loads(10, 10, 0)),
               350: ("set_measured_hr 150", lambda: nat.set_measured_hr(150.0)),
               450: (f"set_nhr_target {hx(0.2)} 4", lambda: nat.set_nhr_target(0.2, 4.0)),
               550: ("set_measured_hr nan", lambda: nat.set_measured_hr(None))}
    for k in range(650):
        if k in changes:
            lines.append(changes[k][0])
            changes[k][1]()
        vals = np.concatenate([u_pos[k], u_rot[k]], axis=1)
        lines.append(f"pose {hx(k * dt)} {fmt(vals)}")
        frame = pose_frame(names, pos[k], rot[k])
        if k < 150:
            py_out.append(py.push(frame, k * dt))
        nat.push(frame, k * dt)
        c_out.append(c_row(nat._frame))
    lines.append("facs")
    out = run_script(tmp_path, lines)
    rows = cs_rows(out)
    assert worst(rows, np.array(c_out)) == 0.0
    compare_python(py_out, rows[:150], "rig 120 fps")
    hr = rows[:, FRAME_FIELDS.index("hr_bpm")]
    assert abs(hr[400] - 150.0) < 1e-9 and abs(hr[600] - 150.0) > 1.0  # measured, then the model again
    assert worst(cs_rows(out, "facs")[0], np.array(list(nat.facs().values()))) == 0.0


@pytest.mark.parametrize("kind", ["world-no-rotations-30fps", "local-120fps"])
def test_character_world_without_rotations_and_local_poses_equal_c_and_python(tmp_path, kind):
    """The wrapper's PushWorld(rotations null) on CMU MotionBuilder at 30 fps and PushLocal (VMC
    style local rotations over the rest pose) on CMU 3ds Max at 120 fps, winded's space."""
    ch = character(sex="female", age=45, seed=5) if kind.startswith("world") else character(heart_model="paper", seed=9)
    lines = [options_line(native.options_for(ch))]
    if kind.startswith("world"):
        names, pos, _, dt = world_frames(MOCAP / "cmu_mb" / "13_29.bvh", every=4)
        frames = [pose_frame(names, p, None) for p in pos]
    else:
        vc = vmc_clip(load_bvh(MOCAP / "cmu_max" / "131_01.bvh"))
        names, dt = list(vc.bone_names), vc.dt_s
        idx = np.array([UNITY_INDEX[b] for b in names])
        present = np.zeros(55, bool)
        present[idx] = True
        frames = []
        for k in range(len(vc.local_positions_m)):
            lp, lr = np.zeros((55, 3)), np.full((55, 4), np.nan)
            lp[idx], lr[idx] = vc.local_positions_m[k], vc.local_rotations_xyzw[k]
            frames.append(PoseFrame(lp, lr, present, np.zeros(3), np.array([0.0, 0.0, 0.0, 1.0]), None, 0.0, kind="local"))
    py = StreamingPipeline.from_first_frame(ch, frames[0])
    nat = native.NativePipeline.from_first_frame(ch, frames[0])
    idx = np.array([UNITY_INDEX[b] for b in py.bones])
    rest = py.rest_local if py.mode == "local" else frames[0].local_positions_m[idx]
    lines += [f"rest {fmt(rest)}", f"character {py.mode} " + " ".join(py.bones)]
    py_out, c_out = [], []
    for k in range(220):
        f, t = frames[k % len(frames)], k * dt
        if py.mode == "local":
            lines.append(f"local {hx(t)} -1 {fmt(f.local_positions_m[idx])} {fmt(f.local_rotations_xyzw[idx])} "
                         f"{fmt(f.root_position_m)} {fmt(f.root_rotation_xyzw)}")
        else:
            lines.append(f"world {hx(t)} -1 {fmt(f.local_positions_m[idx])} -")
        py_out.append(py.push(f, t))
        nat.push(f, t)
        c_out.append(c_row(nat._frame))
    out = run_script(tmp_path, lines)
    rows = cs_rows(out)
    assert worst(rows, np.array(c_out)) == 0.0
    compare_python(py_out, rows, kind)
    assert rows[:, FRAME_FIELDS.index("power_w_per_kg")].max() > 1.0


def test_crowd_and_its_transposed_push_equal_the_c_crowd_and_members_are_borrowed(tmp_path, lib):
    """WindedCrowd.PushWorld equals the C crowd (ctypes) to the bit; PushWorldSoa
    (winded_crowd_push_world_soa) on the same poses transposed gives the same frames to the bit.
    9 members: a block of 8 lanes (read in place from the transposed poses) and one more."""
    names, pos, rot, dt = world_frames(MOCAP / "cmu_iclone" / "002_03.bvh")
    ids = np.array([UNITY_INDEX[b] for b in names], np.int32)
    chars = [character(seed=1), character(mass=95, seed=2, loads=Loads(0.0, 0.0, 20.0)), character(age=65, tl=1, seed=3),
             character(sex="female", mass=58, seed=4), character(age=22, tl=8, seed=5),
             character(mass=110, seed=6, loads=Loads(5.0, 0.0, 0.0)), character(height=1.9, seed=7),
             character(age=45, tl=2, heart_model="paper", seed=8), character(sex="male", tl=6, seed=9)]
    M, K = len(chars), 160
    opts = (native.Options * M)(*[native.options_for(c) for c in chars])
    lines = [options_line(o, "crowd_options") for o in opts] + [f"rest {fmt(pos[0])}", "crowd " + " ".join(names),
                                                                 "crowd_soa " + " ".join(names)]
    h, err = ctypes.c_void_p(), ctypes.create_string_buffer(256)
    rest = np.ascontiguousarray(pos[0])
    assert lib.winded_crowd_create(M, opts, len(ids), ids.ctypes.data_as(ctypes.POINTER(ctypes.c_int)),
                                   rest.ctypes.data_as(ctypes.POINTER(ctypes.c_double)), 1, ctypes.byref(h), err, 256) == 0
    frames = (native.Frame * M)()
    c_out = []
    for k in range(K):
        # each member a little apart in time along the clip, as a crowd would be
        p = np.ascontiguousarray(np.stack([pos[(k + 40 * m) % len(pos)] for m in range(M)]))
        r = np.ascontiguousarray(np.stack([rot[(k + 40 * m) % len(pos)] for m in range(M)]))
        lines.append(f"crowd_world {hx(k * dt)} {fmt(p)} {fmt(r)}")
        # the same poses transposed (member fastest) into the second crowd
        lines.append(f"crowd_world_soa {hx(k * dt)} {fmt(p.transpose(1, 2, 0))} {fmt(r.transpose(1, 2, 0))}")
        assert lib.winded_crowd_push_world(h, p.ctypes.data_as(ctypes.POINTER(ctypes.c_double)),
                                           r.ctypes.data_as(ctypes.POINTER(ctypes.c_double)), k * dt, frames) == 0
        c_out += [c_row(frames[m]) for m in range(M)]
    lines += ["crowd_member_info 1", "crowd_dispose_then_member"]
    out = run_script(tmp_path, lines)
    lib.winded_crowd_destroy(h)
    rows = cs_rows(out)
    assert worst(rows, np.array(c_out)) == 0.0
    soa = cs_rows(out, "frame_soa")  # NaN-free: equal bits
    assert soa.shape == rows.shape and np.array_equal(soa.view(np.uint64), rows.view(np.uint64))
    hr = rows[:, FRAME_FIELDS.index("hr_bpm")].reshape(-1, M)
    assert np.ptp(hr[-1]) > 1.0  # different people
    member = [r for r in out if r[0] == "member"][0]
    assert int(member[1]) == K and num(member[3]) > num(member[2])  # the 20 kg back load
    assert ["member", "disposed"] in out


def test_face_and_heart_stages_face_model_mapping_and_facs_equal_c(tmp_path, lib):
    """The stages alone on random inputs, the learned engine (predict and a face run), a custom
    mapping table and FACS, C# against the C library through ctypes."""
    from winded.expression.learned import COMPONENTS, ComponentSVR, FaceModel

    rng = np.random.default_rng(11)
    ch = character(seed=4)
    lines = [options_line(native.options_for(ch))]
    model_path = tmp_path / "face.wdface"
    # an RBF-SVR model of the trained layout with random support vectors: the file, the loader
    # and the evaluation are what is compared (fitting one, test_face_model, takes ~10 s)
    model = FaceModel(feature_mean=np.array([80.0, 300.0, 0.4, 5.0]), feature_scale=np.array([60.0, 250.0, 0.25, 4.0]),
                      components={c: ComponentSVR(rng.normal(0, 1, (60, 4)), rng.normal(0, 0.05, 60), 0.1 * i, 0.3 + 0.1 * i,
                                                  10.0, 0.01) for i, c in enumerate(COMPONENTS)})
    native.write_face_model(model, model_path)
    nm = native.NativeFaceModel(model_path.read_bytes())
    feats = np.column_stack([rng.uniform(0, 300, 40), rng.uniform(0, 900, 40), rng.uniform(0, 1, 40), rng.uniform(0, 20, 40)])
    lines += [f"model_load {model_path}"] + [f"model_predict {fmt(x)}" for x in feats]
    predicted = np.array([nm.predict(x) for x in feats])
    np.testing.assert_allclose(predicted, model.predict(feats), atol=1e-9, rtol=0)
    c_face = []
    for use_model in (False, True):
        face = native.NativeFace(ch, body_mass_kg=75.0, displaced_mass_kg=75.0, dt_nominal_s=1 / 30,
                                 face_model=nm if use_model else None)
        lines.append(f"face_create 75 75 {hx(1 / 30)}" + (" model" if use_model else ""))
        for i in range(900):
            power = float(rng.choice([0.0, 150.0, 600.0])) * rng.uniform(0.5, 1.5)
            reg = rng.dirichlet(np.ones(4)) * power
            work, nhr, rr, epoc = power * 0.8, min(1.0, i / 600), 12 + 30 * min(1.0, i / 600), i / 90
            d = 1 / 30 * rng.uniform(0.7, 1.3)
            lines.append(f"face_push {hx(power)} {fmt(reg)} {hx(work)} {hx(nhr)} {hx(rr)} {hx(epoc)} {hx(d)}")
            c_face.append(c_row(face.push(power, reg, work, nhr, rr, epoc, d)))
    heart = native.NativeHeart(ch)
    lines.append("heart_create")
    c_heart = []
    for i in range(600):
        power, dt = float(rng.choice([0.0, 3.0, 12.0, 25.0])), float(rng.uniform(0.005, 2.0))
        obs, gain = (float(rng.uniform(0.2, 0.9)), math.nan) if 200 <= i < 300 else \
            (0.7, -math.expm1(-dt / 5.0)) if 300 <= i < 400 else (math.nan, math.nan)
        lines.append(f"heart_step {hx(power)} {hx(dt)} {fmt([obs])} {fmt([gain])}")
        c_heart.append(c_row(heart.step(power, dt, obs, gain)))
    # a mapping table on the last heart frame (its components are the face's, zero here) and on a face frame
    src, tgt, w = [0, 1, 1, 3, 5, 6, 8], [0, 1, 2, 2, 3, 0, 1], [1.0, 0.7, 0.5, 1.0, 2.0, 0.6, 1.0]
    lines.append(f"mapping 4 {hx(0.9)} " + " ".join(f"{s}:{t}:{hx(x)}" for s, t, x in zip(src, tgt, w)))
    mh = ctypes.c_void_p()
    P = ctypes.POINTER
    assert lib.winded_mapping_create(7, (ctypes.c_int * 7)(*src), (ctypes.c_int * 7)(*tgt), (ctypes.c_double * 7)(*w), 4, 0.9,
                                     ctypes.byref(mh), ctypes.create_string_buffer(256), 256) == 0
    lines.append("mapping_apply")
    c_mapped = np.zeros(4)
    lib.winded_mapping_apply(mh, ctypes.byref(heart.frame), c_mapped.ctypes.data_as(P(ctypes.c_double)), 4)
    lib.winded_mapping_destroy(mh)
    lines.append("dispose_all")
    out = run_script(tmp_path, lines)
    assert worst(cs_rows(out, "predict"), predicted) == 0.0
    rows = cs_rows(out)
    assert worst(rows[:1800], np.array(c_face)) == 0.0
    assert worst(rows[1800:], np.array(c_heart)) == 0.0
    assert worst(cs_rows(out, "mapped")[0], c_mapped) == 0.0
    fired = rows[:1800, FRAME_FIELDS.index("fired")]
    assert rows[:1800, 1:5].max() > 0.2 and out[-1] == ["disposed"]
    assert np.array_equal(fired, np.array(c_face)[:, FRAME_FIELDS.index("fired")])


def test_errors_carry_the_librarys_message_and_bad_sizes_are_refused(tmp_path, lib):
    names, pos, rot, _ = world_frames(MOCAP / "cmu_mb" / "13_29.bvh")
    o = native.options_for(character())
    o.expressiveness[2] = 9.0
    ids = np.array([UNITY_INDEX[b] for b in names], np.int32)
    err = ctypes.create_string_buffer(256)
    rest = np.ascontiguousarray(pos[0])
    rc = lib.winded_character_create(ctypes.byref(o), len(ids), ids.ctypes.data_as(ctypes.POINTER(ctypes.c_int)),
                                     rest.ctypes.data_as(ctypes.POINTER(ctypes.c_double)), 1, None,
                                     ctypes.byref(ctypes.c_void_p()), err, 256)
    good = options_line(native.options_for(character()))
    bad_pos = pos[1].copy()
    bad_pos[3, 1] = np.nan
    out = run_script(tmp_path, [
        options_line(o), f"rest {fmt(rest)}", "character world " + " ".join(names),
        good, "character world " + " ".join(names),
        f"world 0.0 -1 {fmt(pos[0])} {fmt(rot[0])}",
        f"world 0.0 -1 {fmt(pos[1])} {fmt(rot[1])}",  # time does not increase
        f"world 0.02 -1 {fmt(bad_pos)} {fmt(rot[1])}",
        "world_short 0.03",  # one bone short: refused before the library reads it
        "rig Hips Spine Head LeftUpperArm",  # an avatar without legs or hands
    ])
    assert out[0][:2] == ["error", str(rc)] and " ".join(out[0][2:]) == err.value.decode()
    assert "expressiveness[2]" in err.value.decode()
    assert out[1][0] == "frame"
    assert out[2][:2] == ["error", "2"] and "does not follow" in " ".join(out[2])
    assert out[3][:2] == ["error", "2"] and "not finite" in " ".join(out[3])
    assert out[4][0] == "argerror" and "positionsM needs" in " ".join(out[4])
    assert out[5][0] == "argerror" and "LeftHand" in " ".join(out[5]) and "RightFoot" in " ".join(out[5])


# ------------------------------------------------------------------ the package
def test_monobehaviour_and_editor_compile_against_the_unity_stub():
    """Compile check only (the stub is not Unity): WindedFace.cs and the editor script are valid
    C# against the UnityEngine / UnityEditor members they use, with warnings as errors."""
    d = compiled()
    assert all((d / f).is_file() for f in ("Winded.Runtime.dll", "Winded.Editor.dll", "Samples.dll"))
    face = (UNITY / "Runtime" / "WindedFace.cs").read_text()
    for call in ("GetBoneTransform((HumanBodyBones)", "SetBlendShapeWeight", "WindedBlendShapes.Match", "rig.Step"):
        assert call in face


def test_package_manifest_assemblies_and_meta_files():
    pkg = json.loads((UNITY / "package.json").read_text())
    assert re.fullmatch(r"[a-z0-9.-]+", pkg["name"]) and pkg["name"].count(".") >= 2
    assert re.fullmatch(r"\d+\.\d+\.\d+", pkg["version"]) and re.fullmatch(r"\d{4}\.\d", pkg["unity"])
    assert f"## [{pkg['version']}]" in (UNITY / "CHANGELOG.md").read_text()
    runtime = json.loads((UNITY / "Runtime" / "Winded.Runtime.asmdef").read_text())
    editor = json.loads((UNITY / "Editor" / "Winded.Editor.asmdef").read_text())
    assert runtime["allowUnsafeCode"] is True and editor["includePlatforms"] == ["Editor"]
    assert runtime["name"] in editor["references"]
    # an immutable (git) package needs a .meta beside every asset and folder; GUIDs unique
    guids = {}
    for p in sorted(UNITY.rglob("*")):
        rel = p.relative_to(UNITY)
        if p.suffix == ".meta" or any(part.endswith("~") or part.startswith(".") for part in rel.parts) \
                or rel.name == "libwinded.so":
            continue
        meta = p.with_name(p.name + ".meta")
        assert meta.is_file(), f"{rel} has no .meta"
        g = re.search(r"^guid: ([0-9a-f]{32})$", meta.read_text(), re.M)
        assert g, f"{rel}.meta has no guid"
        assert g.group(1) not in guids, f"{rel} and {guids.get(g.group(1))} share a guid"
        guids[g.group(1)] = rel


def test_build_plugin_script_puts_the_linux_library_where_unity_loads_it():
    lib = plugins() / "Linux" / "x86_64" / "libwinded.so"
    assert lib.is_file()
    syms = subprocess.run(["nm", "-D", "--defined-only", str(lib)], capture_output=True, text=True, check=True).stdout
    assert set(_c_functions()) <= set(re.findall(r"\b(winded_\w+)$", syms, re.M))
    meta = (plugins() / "Linux" / "x86_64" / "libwinded.so.meta").read_text()
    assert "PluginImporter" in meta and "Linux64" in meta
    assert shutil.which("mono") and mono("tables").returncode == 0  # loaded from there
