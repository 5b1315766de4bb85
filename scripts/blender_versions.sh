#!/usr/bin/env bash
# Run the Blender tests (the add-on's and the generated keying script's) under every bpy
# installed in ${XDG_CACHE_HOME:-~/.cache}/winded/bpy-*/ (or the interpreters given as arguments).
#
#   scripts/blender_versions.sh                       # each ~/.cache/winded/bpy-*/bin/python
#   scripts/blender_versions.sh /path/to/bpy/python   # these only
#
# CI runs only the bpy release install.sh pins (BPY_VERSION); an older one for this script is
# installed by hand, outside the checkout, e.g. Blender 4.2 LTS (the add-on's minimum):
#   python3.11 -m venv ~/.cache/winded/bpy-4.2.0
#   ~/.cache/winded/bpy-4.2.0/bin/python -m pip install bpy==4.2.0 numpy==1.26.4
# (numpy 1.26.4 is what Blender 4.2 ships; pip would otherwise take numpy 2.)
# Exit status: non-zero when any version fails; a summary line per version at the end.
set -u
cd "$(dirname "$0")/.."
export PYTHONPATH="$PWD/src${PYTHONPATH:+:$PYTHONPATH}"
if [ $# -gt 0 ]; then
  pythons=("$@")
else
  pythons=()
  for p in "${XDG_CACHE_HOME:-$HOME/.cache}"/winded/bpy-*/bin/python; do
    [ -x "$p" ] && pythons+=("$p")
  done
fi
[ ${#pythons[@]} -gt 0 ] || { echo "blender_versions: no bpy found under ${XDG_CACHE_HOME:-$HOME/.cache}/winded/bpy-*/ (./install.sh --test makes one)" >&2; exit 2; }
status=0 summary=()
for py in "${pythons[@]}"; do
  version=$("$py" -c 'import bpy; print(bpy.app.version_string)' 2>/dev/null | tail -1) \
    || { summary+=("$py: no bpy"); status=1; continue; }
  echo "== Blender $version ($py)"
  if WINDED_BPY_PYTHON="$py" nice -n 10 python3 -m pytest -q -p no:cacheprovider \
       tests/test_blender_addon.py tests/test_blender.py; then
    summary+=("Blender $version: passed")
  else
    summary+=("Blender $version: FAILED"); status=1
  fi
done
printf '%s\n' "${summary[@]}"
exit $status
