#!/usr/bin/env bash
# Installs winded from this checkout on a fresh machine: the web page's scripts from the npm
# registry (copied into the package), then the Python package.  `--test` adds the test tools
# and Debian's chromium for the browser tests.
set -euo pipefail
cd "$(dirname "$0")"
test_deps=0
[ "${1:-}" = "--test" ] && test_deps=1
# the native runtime's checks (tests/test_runtime_safety.py): clang with its sanitizer and
# libFuzzer runtimes, valgrind (Debian packages)
if [ "$test_deps" = 1 ] && { ! command -v clang >/dev/null 2>&1 || ! command -v valgrind >/dev/null 2>&1 \
    || ! ls /usr/lib/llvm-*/lib/clang/*/lib/linux/libclang_rt.fuzzer-*.a >/dev/null 2>&1; }; then
  echo "install: clang, compiler-rt and valgrind (Debian) for the native runtime's sanitizer, fuzz and memcheck tests" >&2
  (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq clang libclang-rt-dev valgrind cmake >/dev/null) \
    || { echo "install: could not install clang/valgrind" >&2; exit 1; }
fi
if [ "$test_deps" = 1 ] && ! command -v chromium >/dev/null 2>&1; then
  echo "install: chromium (Debian) for the browser tests" >&2
  (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium >/dev/null) \
    || { echo "install: could not install chromium" >&2; exit 1; }
fi
echo "install: web page scripts (npm)" >&2
npm --prefix web ci --no-audit --no-fund --loglevel=error
npm --prefix web run --silent build
echo "install: python package" >&2
if [ "$test_deps" = 1 ]; then
  python3 -m pip install --quiet --disable-pip-version-check -e ".[test]"
  # Blender as a Python module (bpy, PyPI) for tests/test_blender.py; it pins numpy < 2, so it
  # gets its own virtual environment and the tests run it in a subprocess.
  echo "install: Blender (bpy from PyPI) in .venv-bpy for the Blender import tests" >&2
  [ -x .venv-bpy/bin/python ] || python3 -m venv .venv-bpy
  .venv-bpy/bin/python -m pip install --quiet --disable-pip-version-check "bpy==5.0.1"
else
  python3 -m pip install --quiet --disable-pip-version-check -e .
fi
# libwinded, the live pipeline as a C library (runtime/, docs/runtime.md): built when a C
# compiler and CMake are there; winded live uses it then (--runtime), and works without it
if command -v cmake >/dev/null 2>&1 && { command -v cc >/dev/null 2>&1 || command -v gcc >/dev/null 2>&1 || command -v clang >/dev/null 2>&1; }; then
  echo "install: native runtime (runtime/ -> runtime/build/libwinded.so)" >&2
  cmake -S runtime -B runtime/build -DCMAKE_BUILD_TYPE=Release >/dev/null
  cmake --build runtime/build -j2 >/dev/null
else
  echo "install: no C compiler or CMake: the native runtime (libwinded) is not built; winded runs on Python alone" >&2
fi
