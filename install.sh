#!/usr/bin/env bash
# Installs winded from this checkout into a project-local virtual environment, .venv (PEP 668:
# Debian's and Ubuntu's system Python refuse a global pip install): the web page's scripts from
# the npm registry (copied into the package), then the Python package; `.venv/bin/winded` runs it.
#
#   ./install.sh            winded and its dependencies in .venv
#   ./install.sh --test     + pytest, Playwright, bvhio in .venv; Debian's chromium (apt) for the
#                           browser tests, Mono (mono-mcs, mono-runtime) for the Unity binding's,
#                           assimp-utils for an ASCII FBX, mingw-w64 for the Windows DLL check; Blender as a Python module (bpy, about 1 GB) in its own
#                           environment under ${XDG_CACHE_HOME:-~/.cache}/winded/ (bpy pins
#                           numpy < 2 and Python 3.11); tests find it there
#   --bpy-dir DIR           put the Blender environment in DIR instead (e.g. --bpy-dir .venv-bpy
#                           keeps it in the checkout, where the tests also look)
#
# .venv/bin/winded is the native launcher when a C compiler is there (runtime/launcher/), else
# pip's console script (the Python launcher); install.sh says which.
#
# Prerequisites, checked before anything changes: Python >= 3.11 with its venv module, npm.
# Steps that need root (apt-get) run directly as root, through sudo when it is there, and
# otherwise stop with the exact command to run.
set -euo pipefail
cd "$(dirname "$0")"
BPY_VERSION=5.0.1  # the bpy release the Blender tests run (PyPI "bpy"; wheels for CPython 3.11 only)
test_deps=0
bpy_dir="${XDG_CACHE_HOME:-$HOME/.cache}/winded/bpy-$BPY_VERSION"
while [ $# -gt 0 ]; do
  case "$1" in
    --test) test_deps=1 ;;
    --bpy-dir) [ $# -ge 2 ] || { echo "install: --bpy-dir needs a folder" >&2; exit 2; }; bpy_dir="$2"; shift ;;
    -h|--help) sed -n '2,20p' "$0" | sed 's/^# \{0,1\}//'; exit 0 ;;
    *) echo "install: unknown option $1 (expected --test, --bpy-dir DIR)" >&2; exit 2 ;;
  esac
  shift
done
say() { echo "install: $*" >&2; }
die() { echo "install: $*" >&2; exit 1; }

# -- prerequisites: all checked, nothing changed yet ------------------------------------------
python=${PYTHON:-python3}
command -v "$python" >/dev/null 2>&1 \
  || die "Python 3.11 or newer is needed and $python was not found (Debian/Ubuntu: apt-get install python3 python3-venv)"
"$python" -c 'import sys; sys.exit(sys.version_info < (3, 11))' \
  || die "Python 3.11 or newer is needed; $python is $("$python" -c 'import platform; print(platform.python_version())') (set PYTHON=/path/to/python3.11)"
command -v npm >/dev/null 2>&1 \
  || die "npm is needed for the preview page's scripts and was not found (Debian/Ubuntu: apt-get install npm)"

# Debian and Ubuntu ship the venv module's pip in a separate package (python3.X-venv).
apt_packages=()
if [ ! -x .venv/bin/python ] && ! "$python" -m ensurepip --version >/dev/null 2>&1; then
  command -v apt-get >/dev/null 2>&1 \
    || die "$python has no working venv module (ensurepip); install your distribution's python venv package"
  apt_packages+=("python$("$python" -c 'import sys; print(f"{sys.version_info[0]}.{sys.version_info[1]}")')-venv")
fi
bpy_python="" bpy_wanted=0
if [ "$test_deps" = 1 ]; then
  command -v chromium >/dev/null 2>&1 || apt_packages+=(chromium)
  # Assimp's command line: the ASCII FBX of tests/test_readers.py (a real exporter's file)
  command -v assimp >/dev/null 2>&1 || apt_packages+=(assimp-utils)
  # the native runtime's checks (tests/test_runtime_safety.py): clang with its sanitizer and
  # libFuzzer runtimes, valgrind, and CMake to build it
  if ! command -v clang >/dev/null 2>&1 || ! command -v valgrind >/dev/null 2>&1 || ! command -v cmake >/dev/null 2>&1 \
     || ! ls /usr/lib/llvm-*/lib/clang/*/lib/linux/libclang_rt.fuzzer-*.a >/dev/null 2>&1; then
    apt_packages+=(clang libclang-rt-dev valgrind cmake)
  fi
  # the Unity package's C# binding, compiled and run against libwinded (tests/test_unity_binding.py)
  command -v mcs >/dev/null 2>&1 && command -v mono >/dev/null 2>&1 || apt_packages+=(mono-mcs mono-runtime)
  # the Windows DLL cross-built with mingw-w64 and its headers for the MSVC-mode compile check
  # (tests/test_runtime_portability.py; ~32 MB download)
  command -v x86_64-w64-mingw32-gcc >/dev/null 2>&1 || apt_packages+=(gcc-mingw-w64-x86-64-win32)
  # the WebAssembly build (runtime/wasm/build.sh, tests/test_wasm_conformance.py): wasm-ld,
  # wasi-libc, compiler-rt's wasm32 builtins
  if ! command -v wasm-ld >/dev/null 2>&1 || [ ! -f /usr/lib/wasm32-wasi/libc.a ] \
     || ! ls /usr/lib/llvm-*/lib/clang/*/lib/wasi/libclang_rt.builtins-wasm32.a >/dev/null 2>&1; then
    apt_packages+=(lld wasi-libc libclang-rt-dev-wasm32)
  fi
  # the shared libraries bpy's module links (X11 and GL client libraries, no display needed),
  # and libatomic1 for the node binary in Playwright's driver (not in a minimal Debian 12)
  if command -v dpkg-query >/dev/null 2>&1; then
    for pkg in libgl1 libsm6 libice6 libx11-6 libxext6 libxfixes3 libxi6 libxkbcommon0 libxrender1 libxxf86vm1 libatomic1; do
      dpkg-query -W -f='${Status}' "$pkg" 2>/dev/null | grep -q "ok installed" || apt_packages+=("$pkg")
    done
  fi
  [ "$("$bpy_dir/bin/python" -c 'from importlib.metadata import version; print(version("bpy"))' 2>/dev/null)" = "$BPY_VERSION" ] \
    || bpy_wanted=1
  if [ "$bpy_wanted" = 1 ] && [ ! -x "$bpy_dir/bin/python" ]; then
    # bpy's wheels are built for one CPython: 3.11 for Blender 4.x and 5.0
    for cand in "$python" python3.11; do
      if command -v "$cand" >/dev/null 2>&1 && "$cand" -c 'import sys; sys.exit(sys.version_info[:2] != (3, 11))' 2>/dev/null; then
        bpy_python=$cand; break
      fi
    done
    [ -n "$bpy_python" ] || die "Blender's bpy $BPY_VERSION needs Python 3.11 for the Blender tests; install python3.11 (with its venv module) or set WINDED_BPY_PYTHON to an interpreter that has bpy"
  fi
fi
if [ ${#apt_packages[@]} -gt 0 ]; then
  apt_cmd="apt-get update && apt-get install -y ${apt_packages[*]}"
  # sudo when it will work: without a password, or asking for one on a terminal
  if [ "$(id -u)" = 0 ]; then
    as_root=()
  elif command -v sudo >/dev/null 2>&1 && { sudo -n true 2>/dev/null || [ -t 0 ]; }; then
    as_root=(sudo)
  else
    die "needs root for Debian packages (${apt_packages[*]}); run as root: $apt_cmd"
  fi
fi

# -- changes ------------------------------------------------------------------------------------
if [ ${#apt_packages[@]} -gt 0 ]; then
  say "Debian packages: ${apt_packages[*]} (apt-get${as_root:+ through sudo})"
  "${as_root[@]}" env DEBIAN_FRONTEND=noninteractive apt-get update -qq \
    && "${as_root[@]}" env DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "${apt_packages[@]}" >/dev/null \
    || die "could not install ${apt_packages[*]}; run as root: $apt_cmd"
fi
# libwinded as WebAssembly (runtime/wasm/winded-runtime.wasm, loaded by winded-runtime.mjs; the
# page build below copies both into the preview page): built when clang has the wasm32 target,
# wasm-ld and a WASI sysroot; without them the page computes on the server only
if command -v clang >/dev/null 2>&1 && command -v wasm-ld >/dev/null 2>&1; then
  if runtime/wasm/build.sh >/dev/null 2>/tmp/winded-wasm-build.$$; then
    say "WebAssembly runtime (runtime/wasm/winded-runtime.wasm with SIMD128, winded-runtime-nosimd.wasm without)"
  else
    say "WebAssembly runtime not built ($(tail -n 1 /tmp/winded-wasm-build.$$)); the preview page computes on the server"
  fi
  rm -f /tmp/winded-wasm-build.$$
else
  say "no clang/wasm-ld: the WebAssembly runtime is not built (Debian: apt-get install clang lld wasi-libc libclang-rt-dev-wasm32)"
fi
say "web page scripts (npm)"
npm --prefix web ci --no-audit --no-fund --loglevel=error
npm --prefix web run --silent build
say "python package into .venv"
[ -x .venv/bin/python ] || "$python" -m venv .venv
pip=(.venv/bin/python -m pip install --quiet --disable-pip-version-check)
if [ "$test_deps" = 1 ]; then
  "${pip[@]}" -e ".[test]"
  if [ "$bpy_wanted" = 1 ]; then
    say "Blender (bpy $BPY_VERSION from PyPI, about 1 GB) into $bpy_dir for the Blender tests"
    mkdir -p "$(dirname "$bpy_dir")"
    [ -x "$bpy_dir/bin/python" ] || "$bpy_python" -m venv "$bpy_dir"
    "$bpy_dir/bin/python" -m pip install --quiet --disable-pip-version-check "bpy==$BPY_VERSION"
  fi
else
  "${pip[@]}" -e .
fi
# the `winded` command: pip made .venv/bin/winded the Python launcher (a console script); with a
# C compiler it is replaced by the native launcher (runtime/launcher/, docs/server.md: the same
# protocol without an interpreter's start; it runs the Python entry whenever no server takes a
# call).  Built here after every pip run, since pip writes the console script again.
# the C compiler both builds use: winded.native_launcher.compiler() ($CC, else cc, gcc or clang),
# one search for the launcher, the runtime and the tests
c_compiler=$(.venv/bin/python -c 'from winded.native_launcher import compiler; print(compiler() or "")')
if [ -n "$c_compiler" ]; then
  if .venv/bin/python -m winded.native_launcher install .venv/bin/winded 2>/tmp/winded-launcher-build.$$; then
    say "the winded command: the native launcher (C, runtime/launcher/winded_launcher.c) as .venv/bin/winded"
  else
    say "the winded command: the Python launcher (the native one failed: $(tail -n 1 /tmp/winded-launcher-build.$$))"
  fi
  rm -f /tmp/winded-launcher-build.$$
else
  say "the winded command: the Python launcher (no C compiler for the native one)"
fi
# libwinded, the live pipeline as a C library (runtime/, docs/runtime.md): built when a C
# compiler and CMake are there; winded live uses it then (--runtime), and works without it
if command -v cmake >/dev/null 2>&1 && [ -n "$c_compiler" ]; then
  say "native runtime (runtime/ -> runtime/build/libwinded.so)"
  CC="$c_compiler" cmake -S runtime -B runtime/build -DCMAKE_BUILD_TYPE=Release >/dev/null
  cmake --build runtime/build -j2 >/dev/null
  # the same library as the Unity package's Linux plugin (engines/unity/Plugins/, docs/runtime.md)
  if [ "$(uname -s)" = Linux ]; then engines/unity/build-plugin.sh --build-dir runtime/build >/dev/null; fi
else
  say "no C compiler or CMake: the native runtime (libwinded) is not built; winded runs on Python alone"
fi
say "done: .venv/bin/winded runs winded (or: source .venv/bin/activate)"
