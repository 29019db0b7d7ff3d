#!/usr/bin/env bash
# The whole default suite, one worker each, from two checkouts at the same time: this machine's
# speed drifts by up to 2x within hours (and by 30 % within minutes), so only runs that overlap
# compare. BEFORE runs once; this checkout runs back to back for as long as BEFORE runs, and each
# of its runs that finished while BEFORE was still running is printed ("after").
#
#   git worktree add /tmp/before 634fbf2 && (cd /tmp/before && maturin build --release --out dist)
#   (unzip the wheel's exorehab/_core.abi3.so into /tmp/before/python/exorehab/)
#   tools/side_by_side.sh /tmp/before            # prints "before T" and "after T" lines, seconds
set -euo pipefail
before=${1:?usage: tools/side_by_side.sh BEFORE_CHECKOUT}
here=$(cd "$(dirname "$0")/.." && pwd)
py="$here/.venv/bin/python"
out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT
now() { date +%s.%N; }
(
  cd "$before"
  s=$(now)
  PYTHONPATH="$before/python" "$py" -m exorehab bench suites/default.toml --workers 1 --out "$out/before" >/dev/null 2>&1
  echo "before $(date -u +%H:%M:%S) $(echo "$(now) - $s" | bc)"
) &
pid=$!
cd "$here"
while kill -0 "$pid" 2>/dev/null; do
  rm -rf "$out/after"
  s=$(now)
  "$py" -m exorehab bench suites/default.toml --workers 1 --out "$out/after" >/dev/null 2>&1
  t=$(echo "$(now) - $s" | bc)
  if kill -0 "$pid" 2>/dev/null; then echo "after $(date -u +%H:%M:%S) $t"; else echo "after (ended after before) $(date -u +%H:%M:%S) $t"; fi
done
wait "$pid"
