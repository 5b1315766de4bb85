#!/usr/bin/env bash
# Builds libwinded (runtime/, CMake) for the Unity package and puts it where Unity loads it,
# with the .meta file that tells Unity which platform it is for:
#
#   Linux (x86_64)        Plugins/Linux/x86_64/libwinded.so      gcc or clang
#   macOS (arm64+x86_64)  Plugins/macOS/libwinded.dylib          Xcode's clang, one universal binary
#   Windows (x86_64)      Plugins/Windows/x86_64/winded.dll      mingw-w64 gcc: --windows from Linux, or
#                                                                 in an MSYS2 MinGW64 shell on Windows
#
#   engines/unity/build-plugin.sh                   for this machine, into engines/unity/Plugins/
#   engines/unity/build-plugin.sh --windows         Windows x86_64 from Linux (x86_64-w64-mingw32-gcc)
#   --build-dir DIR   the CMake build folder (default build/unity-<platform> in the checkout; an
#                     existing configured build is reused)
#   --plugins DIR     where the Plugins/<platform>/ folders go (default engines/unity/Plugins)
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
root="$(cd "$here/../.." && pwd)"
plugins="$here/Plugins" build_dir="" cross=""
while [ $# -gt 0 ]; do
  case "$1" in
    --build-dir) build_dir="$2"; shift ;;
    --plugins) plugins="$2"; shift ;;
    --windows) cross=windows ;;
    -h|--help) sed -n '2,16p' "$0" | sed 's/^# \{0,1\}//'; exit 0 ;;
    *) echo "build-plugin: unknown option $1 (expected --build-dir DIR, --plugins DIR, --windows)" >&2; exit 2 ;;
  esac
  shift
done
command -v cmake >/dev/null 2>&1 || { echo "build-plugin: cmake is needed (apt-get install cmake; brew install cmake)" >&2; exit 1; }

extra=()
case "${cross:-$(uname -s)}" in
  Linux) platform=Linux; folder=Linux/x86_64; built=libwinded.so; name=libwinded.so ;;
  Darwin) platform=macOS; folder=macOS; built=libwinded.dylib; name=libwinded.dylib
          extra=(-DCMAKE_OSX_ARCHITECTURES="arm64;x86_64" -DCMAKE_OSX_DEPLOYMENT_TARGET=10.13) ;;
  windows) platform=Windows; folder=Windows/x86_64; built=libwinded.dll; name=winded.dll
           command -v x86_64-w64-mingw32-gcc >/dev/null 2>&1 \
             || { echo "build-plugin: --windows needs mingw-w64 (apt-get install gcc-mingw-w64-x86-64-win32)" >&2; exit 1; }
           # -static-libgcc: the DLL then needs only Windows' own msvcrt.dll and kernel32.dll
           extra=(-DCMAKE_SYSTEM_NAME=Windows -DCMAKE_C_COMPILER=x86_64-w64-mingw32-gcc -DCMAKE_SHARED_LINKER_FLAGS=-static-libgcc) ;;
  # MSYS2's MinGW64 shell (MSVC: cmake -S runtime -B build; cmake --build build --config Release, not run here)
  MINGW*|MSYS*) platform=Windows; folder=Windows/x86_64; built=libwinded.dll; name=winded.dll
                extra=(-G "MSYS Makefiles" -DCMAKE_C_COMPILER=gcc -DCMAKE_SHARED_LINKER_FLAGS=-static-libgcc) ;;
  *) echo "build-plugin: no recipe for $(uname -s); see engines/unity/README.md" >&2; exit 1 ;;
esac
build_dir="${build_dir:-$root/build/unity-$platform}"

cmake -S "$root/runtime" -B "$build_dir" -DCMAKE_BUILD_TYPE=Release "${extra[@]}" >/dev/null
cmake --build "$build_dir" --config Release --target winded -j2 >/dev/null
lib="$build_dir/$built"
[ -f "$lib" ] || lib="$build_dir/$(basename "$built")"
[ -f "$lib" ] || { echo "build-plugin: the build made no $built in $build_dir" >&2; exit 1; }

# Unity's importer settings, one fixed GUID per file (so a rebuilt library keeps its identity)
folder_meta() {  # path guid
  [ -f "$1.meta" ] || printf 'fileFormatVersion: 2\nguid: %s\nfolderAsset: yes\nDefaultImporter:\n  externalObjects: {}\n  userData: \n  assetBundleName: \n  assetBundleVariant: \n' "$2" > "$1.meta"
}
plugin_meta() {  # path guid editor-os editor-cpu standalone-target
  local p
  {
    printf 'fileFormatVersion: 2\nguid: %s\nPluginImporter:\n  externalObjects: {}\n  serializedVersion: 2\n' "$2"
    printf '  iconMap: {}\n  executionOrder: {}\n  defineConstraints: []\n  isPreloaded: 0\n  isOverridable: 0\n'
    printf '  isExplicitlyReferenced: 0\n  validateReferences: 1\n  platformData:\n'
    printf '  - first:\n      Any: \n    second:\n      enabled: 0\n      settings: {}\n'
    printf '  - first:\n      Editor: Editor\n    second:\n      enabled: 1\n      settings:\n        CPU: %s\n        DefaultValueInitialized: true\n        OS: %s\n' "$4" "$3"
    for p in Linux64 OSXUniversal Win64; do
      if [ "$p" = "$5" ]; then
        printf '  - first:\n      Standalone: %s\n    second:\n      enabled: 1\n      settings:\n        CPU: %s\n' "$p" "$4"
      else
        printf '  - first:\n      Standalone: %s\n    second:\n      enabled: 0\n      settings:\n        CPU: None\n' "$p"
      fi
    done
    printf '  userData: \n  assetBundleName: \n  assetBundleVariant: \n'
  } > "$1.meta"
}
mkdir -p "$plugins/$folder"
case "$platform" in
  Linux) folder_meta "$plugins/Linux" 5e7c1a0d2b3f4c6e8a9b0c1d2e3f4a01
         folder_meta "$plugins/Linux/x86_64" 5e7c1a0d2b3f4c6e8a9b0c1d2e3f4a02
         plugin_meta "$plugins/$folder/$name" 5e7c1a0d2b3f4c6e8a9b0c1d2e3f4a03 Linux x86_64 Linux64 ;;
  macOS) folder_meta "$plugins/macOS" 5e7c1a0d2b3f4c6e8a9b0c1d2e3f4a11
         plugin_meta "$plugins/$folder/$name" 5e7c1a0d2b3f4c6e8a9b0c1d2e3f4a13 OSX AnyCPU OSXUniversal ;;
  Windows) folder_meta "$plugins/Windows" 5e7c1a0d2b3f4c6e8a9b0c1d2e3f4a21
           folder_meta "$plugins/Windows/x86_64" 5e7c1a0d2b3f4c6e8a9b0c1d2e3f4a22
           plugin_meta "$plugins/$folder/$name" 5e7c1a0d2b3f4c6e8a9b0c1d2e3f4a23 Windows x86_64 Win64 ;;
esac
cp "$lib" "$plugins/$folder/$name.tmp" && mv "$plugins/$folder/$name.tmp" "$plugins/$folder/$name"
echo "$plugins/$folder/$name"
