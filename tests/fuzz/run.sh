#!/usr/bin/env bash
# Builds the libFuzzer targets with clang and runs each for ${FUZZ_SECONDS:-60} s under
# AddressSanitizer and UBSan, seeded with the real captures of ../shared/data/gnss.
# Usage: tests/fuzz/run.sh [BUILD_DIR]   (from the repository root)
set -euo pipefail
build=${1:-build-fuzz}
data=${RELAZY_DATA_DIR:-../shared/data}
cmake -S tests/fuzz -B "$build" -DCMAKE_CXX_COMPILER=clang++ >/dev/null
cmake --build "$build" -j2
mkdir -p "$build/corpus-gnss"
seeds=()
for d in "$data/gnss/gpsd" "$data/gnss/novatel"; do [ -d "$d" ] && seeds+=("$d"); done
"$build/gnss_fuzz" -max_total_time="${FUZZ_SECONDS:-60}" -max_len=16384 -rss_limit_mb=1024 \
  "$build/corpus-gnss" "${seeds[@]}"
