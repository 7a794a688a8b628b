#!/usr/bin/env bash
# make bench: runs every benchmark binary that was built (each prints ratios against its own
# in-process baseline).
set -euo pipefail
BUILD=${1:-build}
found=0
for b in "$BUILD"/*_bench; do
  [ -x "$b" ] || continue
  found=1
  echo "== $b"
  "$b"
done
[ "$found" = 1 ] || echo "no benchmarks built yet"
