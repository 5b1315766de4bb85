#!/usr/bin/env bash
# Issue 11's busy-machine proof: the whole test suite, N times in a row (default 3), on a clean
# clone of a named commit, while K busy-loop processes (default 2, `python3 -c 'while True: pass'`)
# keep the cores busy beside it.  Each run prints its pass/fail counts, its duration and the load
# average; the script exits 0 only when every run passed (no failure, no error).
#
#   scripts/busy_suite.sh [--from REPO] [--commit REF] [--runs N] [--loops K] [--dest DIR] [--keep-going]
#     --from REPO    the repository to clone (default: the one holding this script)
#     --commit REF   what to prove (default HEAD of REPO); cloned with `git clone`
#     --dest DIR     where the clone goes (default: beside this repository, busy-<sha>), so that
#                    ../shared (the recordings the tests read at run time) is beside it too
#     --keep-going   run all N even after a failing run (default: stop at the first failure)
# The test command is the README's line 2 after `&&`, with the clone's interpreter: `.venv/bin/python`
# when the clone has a .venv (after ./install.sh --test), else python3 with PYTHONPATH=<clone>/src
# (the project's dependencies installed in that python3).  The preview's built page (gitignored) is
# copied from REPO's src/winded/preview/static when present, else built with npm.
# Logs: DEST/busy-run-<i>.log; a summary line per run "busy: run i/N: ..." on stderr and at the end.
set -euo pipefail
repo=$(cd "$(dirname "$0")/.." && pwd)
commit=HEAD runs=3 loops=2 dest="" keep_going=0
while [ $# -gt 0 ]; do
  case "$1" in
    --from) repo=$(cd "$2" && pwd); shift ;;
    --commit) commit=$2; shift ;;
    --runs) runs=$2; shift ;;
    --loops) loops=$2; shift ;;
    --dest) dest=$2; shift ;;
    --keep-going) keep_going=1 ;;
    *) echo "busy_suite: unknown option $1" >&2; exit 2 ;;
  esac
  shift
done
sha=$(git -C "$repo" rev-parse --verify "$commit^{commit}") \
  || { echo "busy_suite: $commit is not a commit of $repo" >&2; exit 2; }
dest=${dest:-$(dirname "$repo")/busy-${sha:0:10}}
mkdir -p "$(dirname "$dest")"; dest=$(cd "$(dirname "$dest")" && pwd)/$(basename "$dest")
[ -d "$(dirname "$dest")/shared/data" ] \
  || { echo "busy_suite: $(dirname "$dest")/shared/data not found: the tests need ../shared beside the clone (choose --dest)" >&2; exit 2; }
log() { echo "busy: $*" >&2; }
load() { cut -d' ' -f1-3 /proc/loadavg; }

if [ ! -d "$dest/.git" ]; then
  git clone -q --no-hardlinks "$repo" "$dest"
else  # an earlier proof's clone: bring in the commit
  git -C "$dest" fetch -q "$repo" "$sha"
fi
git -C "$dest" -c advice.detachedHead=false checkout -q "$sha"
git -C "$dest" clean -qfdx -e .venv -e web/node_modules  # clean, but keep what is costly to fetch
[ -z "$(git -C "$dest" status --porcelain)" ] || { echo "busy_suite: $dest is not clean" >&2; exit 1; }
if command -v clang >/dev/null 2>&1 && command -v wasm-ld >/dev/null 2>&1; then
  "$dest/runtime/wasm/build.sh" >/dev/null
fi
[ -d "$dest/web/node_modules" ] || npm --prefix "$dest/web" ci --silent --no-audit --no-fund
npm --prefix "$dest/web" run build --silent >/dev/null

test_cmd=$(grep -m1 '^\./install\.sh --test && ' "$dest/README.md" | sed 's/ *#.*//; s/^[^&]*&& *//')
[ -n "$test_cmd" ] || { echo "busy_suite: README's test line not found" >&2; exit 1; }
if [ -x "$dest/.venv/bin/python" ]; then
  env_note=".venv"
else  # no .venv: the system python3 with the clone's source first (its dependencies installed)
  test_cmd=${test_cmd/#.venv\/bin\/python/python3}
  export PYTHONPATH="$dest/src"
  env_note="python3, PYTHONPATH=$dest/src"
fi
# the same flags as CI's: no cache written into the clone between runs
case "$test_cmd" in *"-p no:cacheprovider"*) ;; *) test_cmd="$test_cmd -p no:cacheprovider" ;; esac

pids=()
stop_loops() { local p; for p in "${pids[@]}"; do kill "$p" 2>/dev/null || true; done; pids=(); }
trap stop_loops EXIT
trap 'stop_loops; exit 130' INT TERM
for (( i=0; i<loops; i++ )); do
  python3 -c 'while True: pass' & pids+=($!)
done
log "commit $sha in $dest; $loops busy loops (pids ${pids[*]}); $(nproc) cores; load $(load)"
log "test command: $test_cmd ($env_note)"

summary=() failed=0
for (( i=1; i<=runs; i++ )); do
  l0=$(load); t0=$(date +%s)
  set +e
  (cd "$dest" && eval "$test_cmd") >"$dest/busy-run-$i.log" 2>&1
  rc=$?
  set -e
  secs=$(( $(date +%s) - t0 ))
  # pytest's last line, e.g. "950 passed, 2 warnings in 1234.56s (0:20:34)"
  counts=$(grep -E '^(=+ )?[0-9]+ (passed|failed|error)' "$dest/busy-run-$i.log" | tail -1 | sed 's/=//g; s/^ *//; s/ *$//')
  line="run $i/$runs: exit $rc; ${counts:-no pytest summary}; $((secs / 60)) min $((secs % 60)) s; load $l0 at start, $(load) at end"
  summary+=("$line"); log "$line"
  if [ "$rc" != 0 ]; then
    failed=$((failed + 1))
    grep -E '^(FAILED|ERROR) ' "$dest/busy-run-$i.log" | sed 's/^/busy:   /' >&2 || true
    [ "$keep_going" = 1 ] || break
  fi
done
stop_loops
log "summary for $sha ($(nproc) cores, $loops busy loops):"
for line in "${summary[@]}"; do log "  $line"; done
[ "$failed" = 0 ] && [ "${#summary[@]}" = "$runs" ]
