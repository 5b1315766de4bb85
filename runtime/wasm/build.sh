#!/usr/bin/env bash
# Builds libwinded to WebAssembly: runtime/wasm/winded-runtime.wasm (or OUT_DIR/winded-runtime.wasm),
# which winded-runtime.mjs loads.  Debian: apt-get install clang lld wasi-libc libclang-rt-dev-wasm32
# (clang's wasm32 target, wasm-ld, wasi-libc for malloc/vsnprintf/libm, compiler-rt's wasm32
# builtins).  Another WASI sysroot: WASI_SYSROOT=/path.  CC=clang-N picks the compiler.
#
#   runtime/wasm/build.sh [OUT_DIR]
#
# Two modules from the same sources (docs/runtime.md, "JavaScript"): winded-runtime.wasm with
# WebAssembly SIMD128 (-msimd128: the lane loops' OpenMP simd directives vectorize, two doubles a
# vector, as the native build's -fopenmp-simd), and winded-runtime-nosimd.wasm without, which
# winded-runtime.mjs loads where the engine has no SIMD128 (it validates a 31-byte SIMD module
# first).  WASM_SIMD=0 builds only the second, under both names.
# Flags: -O2 (WASM_OPT=-O3 / -Oz to compare: bench/wasm_browser.py --opts), -ffp-contract=off as
# the native build (no fused multiply-adds: the Python reference's rounding; wasm has none
# anyway), -fno-math-errno -fno-trapping-math as native (they change no value), a WASI "reactor"
# (no main; _initialize runs the C library's constructors), every WINDED_API function exported,
# debug names stripped.
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
out_dir=${1:-$here}
cc=${CC:-clang}
command -v "$cc" >/dev/null 2>&1 || { echo "wasm build: $cc not found (apt-get install clang lld wasi-libc libclang-rt-dev-wasm32)" >&2; exit 1; }
sysroot=()
[ -n "${WASI_SYSROOT:-}" ] && sysroot=(--sysroot "$WASI_SYSROOT")
mkdir -p "$out_dir"
tmp="$out_dir/.winded-runtime.wasm.$$"
trap 'rm -f "$tmp" "$tmp.nosimd"' EXIT
build() {  # output extra-flags...
  local out=$1
  shift
  "$cc" --target=wasm32-wasi "${sysroot[@]}" -std=c11 "${WASM_OPT:--O2}" -ffp-contract=off -fno-math-errno \
    -fno-trapping-math -Wall -Wextra -I"$here/../include" -mexec-model=reactor -Wl,--export-dynamic -Wl,--strip-all \
    "$@" -o "$out" "$here"/../src/*.c "$here/wd_wasm.c"
}
build "$tmp.nosimd"
if [ "${WASM_SIMD:-1}" = 0 ]; then
  cp "$tmp.nosimd" "$tmp"
else
  build "$tmp" -msimd128 -fopenmp-simd -DWD_OPENMP_SIMD
fi
# atomic: a page never loads half a module
mv -f "$tmp.nosimd" "$out_dir/winded-runtime-nosimd.wasm"
mv -f "$tmp" "$out_dir/winded-runtime.wasm"
echo "$out_dir/winded-runtime.wasm"
