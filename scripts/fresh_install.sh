#!/usr/bin/env bash
# The README's two command lines, verbatim, on a stock Debian 12: a clean root built with
# debootstrap, a clean checkout (git clone of this repository at one commit, --commit, default HEAD
# resolved once at the start, so every scenario tests the same commit) copied in, and
#   root:  both lines as root, in a root of its own;
#   user:  both lines as a created normal user "newcomer" in a second clean root: first without
#          sudo (install.sh must stop with one line naming the apt-get command, having changed
#          nothing), then with sudo rights (no password: nobody types here), where they must pass.
# Before the checkout is copied in, each root gets only what the README names as prerequisites:
# Debian's python3 and npm (and sudo for the user run).  ../shared (the recordings the tests read)
# is bind-mounted read-only beside each checkout.  Needs root (debootstrap, chroot, mounts) and
# the Debian mirror; takes about an hour on 2 busy cores (see docs/install.md for the figures).
#
#   sudo scripts/fresh_install.sh [--only root|user] [--keep] [--dir DIR] [--no-tests] [--commit REF]
#     --no-tests   run line 2 up to its install only (./install.sh --test), not the suite
#     --keep       leave the roots in DIR (default /var/tmp/winded-fresh) for a look inside
# Log lines "fresh: ..." with elapsed times; exit 0 only when every scenario passed.
set -euo pipefail
repo=$(cd "$(dirname "$0")/.." && pwd)
dir=/var/tmp/winded-fresh
only="" keep=0 tests=1 commit=HEAD
while [ $# -gt 0 ]; do
  case "$1" in
    --only) only=$2; shift ;;
    --keep) keep=1 ;;
    --dir) dir=$2; shift ;;
    --no-tests) tests=0 ;;
    --commit) commit=$2; shift ;;
    *) echo "fresh_install: unknown option $1" >&2; exit 2 ;;
  esac
  shift
done
# the commit, resolved before anything else: the repository may move while the scenarios run (in
# session 5 the user scenario cloned a later HEAD than the root one and collected 28 more tests)
sha=$(git -C "$repo" rev-parse --verify "$commit^{commit}") \
  || { echo "fresh_install: $commit is not a commit of $repo" >&2; exit 2; }
[ "$(id -u)" = 0 ] || { echo "fresh_install: needs root (debootstrap, chroot): sudo $0 $*" >&2; exit 1; }
# a private mount namespace: the chroots' mounts never reach the host and vanish with this script
if [ -z "${WINDED_FRESH_NS:-}" ]; then
  WINDED_FRESH_NS=1 exec unshare --mount --propagation private "$0" --dir "$dir" ${only:+--only "$only"} \
    $([ "$keep" = 1 ] && echo --keep) $([ "$tests" = 0 ] && echo --no-tests) --commit "$sha"
fi
mirror=${DEBIAN_MIRROR:-http://deb.debian.org/debian}
start=$(date +%s)
log() { echo "fresh: [$(( $(date +%s) - start )) s] $*" >&2; }
mkdir -p "$dir"

# README's lines, read from the README itself so the test follows it
readme=$(git -C "$repo" show "$sha:README.md")
line1=$(grep -m1 '^\./install\.sh && ' <<<"$readme" | sed 's/ *#.*//')
line2=$(grep -m1 '^\./install\.sh --test && ' <<<"$readme" | sed 's/ *#.*//')
[ -n "$line1" ] && [ -n "$line2" ] || { echo "fresh_install: README's two command lines not found" >&2; exit 1; }
[ "$tests" = 1 ] || line2=${line2%% && *}
log "commit: $sha"
log "line 1: $line1"
log "line 2: $line2"

command -v debootstrap >/dev/null || { log "apt-get install debootstrap"; apt-get install -y -qq debootstrap >/dev/null; }
base="$dir/base"
if [ ! -x "$base/usr/bin/apt-get" ]; then  # the pristine debootstrap result, reused by later runs
  log "debootstrap bookworm from $mirror"
  rm -rf "$base.part"
  debootstrap bookworm "$base.part" "$mirror" >"$dir/debootstrap.log" 2>&1 \
    || { tail -5 "$dir/debootstrap.log" >&2; exit 1; }
  mv "$base.part" "$base"
fi

mounted=()
cleanup() {
  local i
  for (( i=${#mounted[@]}-1; i>=0; i-- )); do umount -R -l "${mounted[$i]}" 2>/dev/null || true; done
  mounted=()
}
trap cleanup EXIT
remove_root() {  # never rm -rf through a mount (/dev, ../shared are bound inside a root)
  if grep -q " $1[/ ]" /proc/self/mountinfo; then echo "fresh_install: $1 still has mounts" >&2; exit 1; fi
  rm -rf "$1"
}
bind() {  # bind SRC DEST [ro]
  mkdir -p "$2"; mount --rbind "$1" "$2"; mounted+=("$2")
  [ "${3:-}" = ro ] && mount -o remount,bind,ro "$2"
  return 0
}

root=""
new_root() {  # new_root NAME EXTRA_PACKAGES... -> $root, a fresh copy of base with the prerequisites
  root="$dir/$1"; shift
  remove_root "$root"
  cp -a "$base" "$root"
  cp /etc/resolv.conf "$root/etc/resolv.conf"
  mount -t proc proc "$root/proc"; mounted+=("$root/proc")
  bind /sys "$root/sys"; bind /dev "$root/dev"  # with /dev/pts and /dev/shm (chromium's shared memory)
  log "$(basename "$root"): apt-get install python3 npm ca-certificates $*"
  chroot "$root" env DEBIAN_FRONTEND=noninteractive sh -c \
    "apt-get update -qq && apt-get install -y -qq --no-install-recommends python3 npm ca-certificates $* >/dev/null" \
    || { log "prerequisites failed"; exit 1; }
  # The host's network setup, not winded's: a machine that reaches the registries through an
  # egress proxy with its own CA has it in /usr/local/share/ca-certificates and points the tools
  # at the system bundle; the root gets the same (nothing to copy on a machine without one).
  if compgen -G "/usr/local/share/ca-certificates/*.crt" >/dev/null; then
    cp /usr/local/share/ca-certificates/*.crt "$root/usr/local/share/ca-certificates/"
    chroot "$root" update-ca-certificates >/dev/null 2>&1
  fi
  local v
  for v in SSL_CERT_FILE NODE_EXTRA_CA_CERTS PIP_CERT REQUESTS_CA_BUNDLE CURL_CA_BUNDLE; do
    [ -n "${!v:-}" ] && [ -e "$root${!v}" ] && echo "$v=${!v}" >> "$root/etc/environment"
  done
  return 0
}

checkout() {  # checkout ROOT HOME OWNER -> HOME/winded, a clean clone, and HOME/shared
  git clone -q --no-hardlinks "$repo" "$1$2/winded"
  git -C "$1$2/winded" -c advice.detachedHead=false checkout -q "$sha"
  bind "$repo/../shared" "$1$2/shared" ro
  chroot "$1" chown -R "$3:$3" "$2/winded"
}

run_as() {  # run_as ROOT USER HOME COMMAND -> the command's exit code; output in the log
  chroot "$1" su - "$2" -c "cd $3/winded && $4"
}

failed=0
scenario() { log "$1: $2"; }
pass() { log "PASS $1 ($(( $(date +%s) - t0 )) s)"; }
fail() { log "FAIL $1"; failed=1; }

if [ -z "$only" ] || [ "$only" = root ]; then
  new_root root
  checkout "$root" /root root
  for line in "$line1" "$line2"; do
    t0=$(date +%s); scenario root "$line"
    if run_as "$root" root /root "$line" >"$dir/root-$t0.log" 2>&1; then pass "root: $line"; else fail "root: $line"; tail -30 "$dir/root-$t0.log" >&2; fi
  done
  cleanup
fi

if [ -z "$only" ] || [ "$only" = user ]; then
  new_root user sudo
  chroot "$root" useradd -m -s /bin/bash newcomer
  checkout "$root" /home/newcomer newcomer
  # without sudo rights: one line naming the command, nothing changed (no .venv, no node_modules)
  t0=$(date +%s); scenario user "without sudo rights: $line1"
  out=$(run_as "$root" newcomer /home/newcomer "$line1" 2>&1) && rc=0 || rc=$?
  if [ "$rc" != 0 ] && [ "$(printf '%s\n' "$out" | grep -c .)" = 1 ] && printf '%s' "$out" | grep -q "apt-get install" \
     && [ ! -e "$root/home/newcomer/winded/.venv" ] && [ ! -e "$root/home/newcomer/winded/web/node_modules" ]; then
    log "  said: $out"; pass "user without sudo: stops with one line"
  else
    printf '%s\n' "$out" | tail -20 >&2; fail "user without sudo: expected one line naming apt-get and no change (exit $rc)"
  fi
  echo "newcomer ALL=(ALL) NOPASSWD: ALL" > "$root/etc/sudoers.d/newcomer"
  chmod 440 "$root/etc/sudoers.d/newcomer"
  for line in "$line1" "$line2"; do
    t0=$(date +%s); scenario user "$line"
    if run_as "$root" newcomer /home/newcomer "$line" >"$dir/user-$t0.log" 2>&1; then pass "user: $line"; else fail "user: $line"; tail -30 "$dir/user-$t0.log" >&2; fi
  done
  [ -z "$(find "$root/home/newcomer/winded" -maxdepth 1 -name '.venv-bpy')" ] \
    || fail "user: the Blender environment landed in the checkout"
  [ -x "$root/home/newcomer/.cache/winded/bpy-5.0.1/bin/python" ] || fail "user: no Blender environment under ~/.cache/winded"
  cleanup
fi

[ "$keep" = 1 ] || { remove_root "$dir/root"; remove_root "$dir/user"; }
log "$([ $failed = 0 ] && echo "all passed" || echo "FAILED") in $(( $(date +%s) - start )) s; logs in $dir"
exit $failed
