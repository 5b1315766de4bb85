"""libwinded builds where games are built (docs/runtime.md, "Windows and other compilers").

There is no MSVC on this machine; what can be checked here is checked:
- the sources use nothing MSVC's C lacks: no C99 complex, no variable-length arrays, GNU
  attributes and builtins only under `__GNUC__`, no POSIX headers, no aligned_alloc (a scan of
  the sources, and clang in MSVC mode: `--target=x86_64-pc-windows-msvc -fms-compatibility`,
  `_MSC_VER` defined and `__GNUC__` not, `-pedantic-errors -Werror -Wvla`, on mingw-w64's C
  headers, which support MSVC);
- the Windows DLL cross-builds with mingw-w64 and exports every function of winded.h (and the C
  tests, the example and the bench build as Windows programs);
- the filter design that used C99 complex arithmetic now gives the Python reference's
  coefficients bit for bit (it equals the old complex code at the library's 6 Hz / 120 Hz);
- the library compiles without a warning under gcc -O3 -Wall -Wextra -Wshadow -pedantic and
  clang -Weverything less a stated list (WARNING_EXCLUSIONS), warnings as errors.
"""
from __future__ import annotations

import re
import subprocess
from pathlib import Path

import numpy as np

from conftest import REPO
from runtime_support import c_declarations
from winded import dsp
from winded.native_launcher import compiler

RUNTIME = REPO / "runtime"
SOURCES = sorted((RUNTIME / "src").glob("*.c"))
HEADERS = sorted((RUNTIME / "src").glob("*.h")) + [RUNTIME / "include" / "winded.h"]
MINGW_INCLUDE = Path("/usr/x86_64-w64-mingw32/include")  # Debian's mingw-w64-x86-64-dev (install.sh --test)
# mingw-w64's headers put __declspec(noreturn / deprecated) after a declarator when __GNUC__ is
# not defined, which clang's MSVC mode refuses (MSVC's own headers put it first); nothing else
MSVC_SHIM = ("#include <_mingw.h>\n#undef __MINGW_ATTRIB_NORETURN\n#define __MINGW_ATTRIB_NORETURN\n"
             "#undef __MINGW_ATTRIB_DEPRECATED\n#define __MINGW_ATTRIB_DEPRECATED\n")
# gcc's warnings beyond CMake's -Wall -Wextra, as errors (gcc -O3: its flow-based warnings need the
# optimizer); the Windows DLL's build and the float32 compile below use them
GCC_STRICT = ["-Wshadow", "-pedantic"]
# clang -Weverything less these, each on purpose:
WARNING_EXCLUSIONS = {
    "comma": "`return wd_set_error(...), WINDED_ERR_...;` is the library's error idiom",
    "declaration-after-statement": "C99 and later allow it; the library is C11",
    "padded": "informational: the public structs' layout is the ABI (checked against C# in test_unity_binding)",
    "float-equal": "exact comparisons are the reference's (zero masks, ties, unchanged values)",
    "double-promotion": "C's NAN and INFINITY are float constants; the promotion is exact",
    "bad-function-cast": "(int)floor(x) and (int)rint(x) on values range-checked before",
    "sign-conversion": "int indices times size_t strides, all non-negative",
    "format-nonliteral": "fail(ch, code, fmt, what, v) forwards its call sites' literal formats",
    "pass-failed": "vectorizer remarks ('loop not vectorized'), not defects",
}


def _run(cmd, **kw):
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=600, **kw)
    assert r.returncode == 0, f"{' '.join(map(str, cmd))}\n{r.stdout}{r.stderr}"
    return r


def _gnu_guarded_lines(text: str, macros: str = r"__GNUC__|__clang__"):
    """(line number, line, guarded) for every line: guarded when an enclosing #if / #elif branch
    tests __GNUC__ or __clang__ (or `macros`; the #else of such a test is not guarded)."""
    stack = []
    for n, line in enumerate(text.splitlines(), 1):
        d = re.match(r"\s*#\s*(if|ifdef|ifndef|elif|else|endif)\b(.*)", line)
        if d:
            kind, cond = d.groups()
            gnu = bool(re.search(macros, cond)) and kind != "ifndef"
            if kind in ("if", "ifdef", "ifndef"):
                stack.append(gnu)
            elif kind == "elif":
                stack[-1] = gnu
            elif kind == "else":
                stack[-1] = False
            else:
                stack.pop()
            continue
        yield n, line, any(stack)


def test_sources_use_nothing_msvc_c_lacks():
    forbidden = [
        (r"complex\.h|_Complex|_Imaginary", "C99 complex (MSVC's C has none)"),
        (r"#\s*include\s*<(unistd|pthread|sys/[\w/]+|dlfcn|alloca)\.h>", "a POSIX header"),
        (r"\b(aligned_alloc|posix_memalign|memalign|alloca)\s*\(", "an allocator MSVC lacks (_aligned_malloc)"),
        (r"__int128|\btypeof\b|__typeof__|\b__auto_type\b", "a GNU extension"),
        (r"^\s*#\s*pragma\s+omp", "a bare OpenMP pragma (WD_SIMD guards them)"),
    ]
    gnu_only = r"__attribute__|__builtin_|__has_attribute|__SANITIZE_"
    found = []
    for path in SOURCES + HEADERS:
        text = path.read_text()
        # what only Linux builds see (a crowd's madvise: <sys/mman.h>) may use a POSIX header
        linux_only = {n for n, _, g in _gnu_guarded_lines(text, r"__linux__") if g}
        for n, line, guarded in _gnu_guarded_lines(text):
            code = re.sub(r"/\*.*?\*/|//.*", "", line)
            for pat, why in forbidden:
                if why == "a POSIX header" and n in linux_only:
                    continue
                if re.search(pat, code):
                    found.append(f"{path.name}:{n}: {why}: {line.strip()}")
            if re.search(gnu_only, code) and not guarded:
                found.append(f"{path.name}:{n}: GNU-only outside #if __GNUC__: {line.strip()}")
    assert not found, "\n".join(found)
    assert all(re.search(forbidden[0][0], c) for c in ("double _Complex z;", "#include <complex.h>"))
    # the scan itself finds what it looks for
    bad = "#if defined(_MSC_VER)\nx __attribute__((y));\n#endif\n#if defined(__GNUC__)\nok __attribute__((y));\n#else\nz __builtin_x();\n#endif\n"
    assert [n for n, line, g in _gnu_guarded_lines(bad) if not g and "__" in line] == [2, 7]
    linux = "#if defined(__linux__)\n#include <sys/mman.h>\n#else\n#include <unistd.h>\n#endif\n"
    assert [n for n, line, g in _gnu_guarded_lines(linux, r"__linux__") if g] == [2]


def test_sources_compile_in_msvc_mode_without_complex_or_vlas(tmp_path):
    """clang as MSVC's front end (no __GNUC__, _MSC_VER 1920) on every source and the header from
    C and C++, pedantic, warnings as errors, VLAs refused."""
    shim = tmp_path / "msvc_shim.h"
    shim.write_text(MSVC_SHIM)
    base = ["clang", "--target=x86_64-pc-windows-msvc", "-fms-compatibility", "-fsyntax-only", "-Werror", "-Wall",
            "-Wextra", "-Wvla", "-D__STDC_NO_COMPLEX__", "-D__STDC_NO_VLA__", f"-I{RUNTIME / 'include'}",
            "-include", str(shim), "-isystem", str(MINGW_INCLUDE)]
    macros = _run(base[:3] + ["-dM", "-E", "-x", "c", "/dev/null"]).stdout
    assert "_MSC_VER" in macros and "__GNUC__" not in macros
    for src in SOURCES + [RUNTIME / "wasm" / "wd_wasm.c", RUNTIME / "examples" / "bvh_character.c"]:
        _run(base + ["-std=c11", "-pedantic-errors", str(src)])
    cpp = tmp_path / "uses_header.cpp"
    cpp.write_text('#include "winded.h"\nint main() { winded_options o; winded_options_init(&o); return (int)o.seed; }\n')
    _run(base + ["-x", "c++", "-std=c++14", "-pedantic-errors", str(cpp)])
    # the check refuses what MSVC would: a variable-length array (clang accepts _Complex whatever
    # __STDC_NO_COMPLEX__ says: C99 complex is refused by test_sources_use_nothing_msvc_c_lacks's scan)
    vla = tmp_path / "vla.c"
    vla.write_text("void f(int n) { double a[n]; a[0] = 1; (void)a; }\n")
    assert subprocess.run(base + ["-std=c11", str(vla)], capture_output=True).returncode != 0


def test_windows_dll_cross_builds_with_mingw_and_exports_the_api(tmp_path):
    """engines/unity/build-plugin.sh --windows: winded.dll (gcc 12 -O3 -Wall -Wextra -Wshadow
    -pedantic, warnings as errors: also the double build's warning check), with exactly winded.h's
    functions exported, and the C tests, example and bench as Windows programs."""
    build = tmp_path / "build"
    _run(["cmake", "-S", str(RUNTIME), "-B", str(build), "-DCMAKE_BUILD_TYPE=Release", "-DCMAKE_SYSTEM_NAME=Windows",
          "-DCMAKE_C_COMPILER=x86_64-w64-mingw32-gcc", "-DCMAKE_SHARED_LINKER_FLAGS=-static-libgcc",
          "-DWINDED_WERROR=ON", f"-DCMAKE_C_FLAGS={' '.join(GCC_STRICT)}"])
    _run(["nice", "-n", "5", "cmake", "--build", str(build), "-j2"])
    # the C tests, the example and the bench too (they ran under Wine by hand: docs/runtime.md)
    assert all((build / f).is_file() for f in ("test_winded.exe", "bvh_character.exe", "bench_winded.exe"))
    dll = build / "libwinded.dll"
    dump = _run(["x86_64-w64-mingw32-objdump", "-p", str(dll)]).stdout
    table = dump.split("[Ordinal/Name Pointer] Table", 1)[1].split("\n\n", 1)[0]
    exported = set(re.findall(r"\]\s+(\w+)", table))
    declared = set(c_declarations())
    assert len(declared) >= 40 and exported == declared, (sorted(declared - exported), sorted(exported - declared))
    imports = set(re.findall(r"DLL Name: (\S+)", dump))
    assert imports <= {"KERNEL32.dll", "msvcrt.dll"}, imports  # nothing a player's machine lacks


FILTER_PROGRAM = r"""
#include <stdio.h>
#include <stdlib.h>
#include "wd_internal.h"
int main(int argc, char **argv)
{
    static wd_body body;
    static wd_mech_params m;
    body.n_seg = 14;
    for (int i = 1; i + 1 < argc; i += 2) {
        wd_mech_params_init(&m, &body, atof(argv[i]), 1.0, atof(argv[i + 1]), 0.5);
        printf("%a %a %a %a %a %a %a\n", m.b0, m.b1, m.b2, m.a1, m.a2, m.zi0[0], m.zi0[1]);
    }
    return 0;
}
"""


def test_filter_design_without_complex_equals_the_python_reference(tmp_path):
    """The Butterworth design (once C99 complex, now numpy's complex arithmetic on pairs of
    doubles): b0, b1, b2, a1, a2 equal winded.dsp.butter_lowpass_sos to the bit over a grid of
    cut-offs and rates; the steady state (sosfilt_zi: LAPACK's solve in Python, a closed form in C)
    within 1e-12 (largest seen 3.8e-13, at low cut-offs, where 1 + a1 + a2 is small)."""
    src = tmp_path / "filter.c"
    src.write_text(FILTER_PROGRAM)
    exe = tmp_path / "filter"
    _run([compiler(), "-std=c11", "-O0", "-ffp-contract=off", f"-I{RUNTIME / 'include'}", f"-I{RUNTIME / 'src'}", "-o", str(exe),
          str(src), *map(str, SOURCES), "-lm"])
    grid = [(6, 120), (6, 60), (6, 30), (1, 120), (10, 120), (3, 100), (20, 240), (0.5, 120), (13, 90), (7.7, 121),
            (2, 1000), (40, 90)]
    out = _run([str(exe), *[str(v) for pair in grid for v in pair]]).stdout.splitlines()
    assert len(out) == len(grid)
    for (fc, fs), line in zip(grid, out):
        c = np.array([float.fromhex(v) for v in line.split()])
        sos = dsp.butter_lowpass_sos(2, fc, fs)[0]
        zi = dsp.sosfilt_zi(sos[None])[0]
        assert c[:5].tolist() == [sos[0], sos[1], sos[2], sos[4], sos[5]], (fc, fs)
        assert np.max(np.abs(c[5:] - zi)) <= 1e-12, (fc, fs)


def test_library_compiles_without_warnings_gcc_and_clang(tmp_path):
    """clang -Weverything less WARNING_EXCLUSIONS, -Werror, double and float32 builds; gcc -O3
    -Wall -Wextra -Wshadow -pedantic -Werror on the float32 build (the double one: the Windows
    DLL's build above; the AVX2 clones left out here, they repeat the same code)."""
    inc = f"-I{RUNTIME / 'include'}"
    gcc = ["nice", "-n", "5", "gcc", "-std=c11", "-O3", "-Wall", "-Wextra", *GCC_STRICT, "-Werror", "-ffp-contract=off",
           "-fopenmp-simd", "-DWD_OPENMP_SIMD", "-DWD_NO_CLONES", "-DWINDED_FLOAT32", inc, "-c", "-o", "/dev/null"]
    clang = ["clang", "-std=c11", "-fsyntax-only", "-Weverything", "-Werror",
             *[f"-Wno-{w}" for w in WARNING_EXCLUSIONS], "-fopenmp-simd", "-DWD_OPENMP_SIMD", inc]
    for extra in ([], ["-DWINDED_FLOAT32"]):
        _run(clang + extra + list(map(str, SOURCES)))
    for src in SOURCES:
        if "wd_real" in src.read_text():  # the files the float32 build changes
            _run(gcc + [str(src)])
    # the clang check is live: one of the warnings it keeps
    shadow = tmp_path / "shadow.c"
    shadow.write_text("int f(int a) { int r = 0; { int a = 2; r = a; } return r + a; }\n")
    assert subprocess.run(clang + [str(shadow)], capture_output=True).returncode != 0
