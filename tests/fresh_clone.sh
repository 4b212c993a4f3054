#!/usr/bin/env bash
# What a newcomer meets: clone this repository's committed HEAD into a temporary folder and run
# the README's two commands there, `make demo` then `make test`, each in the clone's own new
# venv with an empty pip cache; report both results. Exit 0 only when both succeed.
#
#   tests/fresh_clone.sh            # (or: make fresh-clone)   keeps nothing
#   tests/fresh_clone.sh --keep     # leaves the clone and its logs for a look
set -uo pipefail
repo="$(cd "$(dirname "$0")/.." && pwd)"
keep=0; [ "${1:-}" = "--keep" ] && keep=1
dir="$(mktemp -d "${TMPDIR:-/tmp}/t2b-fresh.XXXXXX")"
[ $keep = 1 ] || trap 'rm -rf "$dir"' EXIT
git clone -q "$repo" "$dir/clone" || { echo "fresh clone: git clone $repo failed"; exit 1; }
cd "$dir/clone" || exit 1
echo "fresh clone of $(git rev-parse --short HEAD) ($(git log -1 --format=%cd --date=iso)) in $dir/clone"
export PIP_CACHE_DIR="$dir/pip-cache"  # nothing from this machine's earlier installs
unset VIRTUAL_ENV OMP_NUM_THREADS
status=0
for target in demo test; do
  start=$(date +%s)
  make "$target" > "$dir/make-$target.log" 2>&1
  rc=$?
  secs=$(( $(date +%s) - start ))
  if [ "$target" = demo ]; then
    detail="$(cd demo_out 2>/dev/null && ls | tr '\n' ' ')"
  else
    detail="$(grep -E '[0-9]+ (passed|failed)' "$dir/make-$target.log" | tail -1)"
  fi
  if [ $rc = 0 ]; then echo "make $target: ok in ${secs} s: $detail"; else
    echo "make $target: FAILED (exit $rc) in ${secs} s: $detail"; tail -n 25 "$dir/make-$target.log" | sed 's/^/  | /'
    status=1
  fi
done
if [ $keep = 1 ]; then echo "kept: $dir (logs: make-demo.log, make-test.log)"; fi
exit $status
