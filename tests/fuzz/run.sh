#!/usr/bin/env bash
# Builds the libFuzzer targets with clang (tests/fuzz/CMakeLists.txt) and runs each, one after the
# other with one job, for ${FUZZ_SECONDS:-60} s under AddressSanitizer and UBSan. Seeds: the real
# captures of ../shared/data (gnss; KITTI calib and PNG, EuRoC yaml through the seed generators)
# and what each target's seed generator writes (tests/fuzz/*_body.hpp: logs, maps, configs, ...).
# Corpora and crash artifacts stay in BUILD_DIR (never in git; a crasher worth keeping is
# minimized into tests/fuzz/regressions/<target>/, which `make test` replays).
# Prints per target: seconds run, executions, coverage (edges, features), what it found.
# Usage: tests/fuzz/run.sh [BUILD_DIR [TARGET...]]   (from the repository root); exit 1 if
# anything was found.
set -euo pipefail
build=${1:-build-fuzz}
shift || true
all=(gnss cannelloni can_text cia402 input_log map config calibration shm_ring png)
targets=("$@")
[ ${#targets[@]} -eq 0 ] && targets=("${all[@]}")
secs=${FUZZ_SECONDS:-60}
data=$(realpath -m "${RELAZY_DATA_DIR:-../shared/data}")
cmake -S tests/fuzz -B "$build" -DCMAKE_CXX_COMPILER=clang++ -DCMAKE_C_COMPILER=clang >/dev/null
cmake --build "$build" -j2 --target "${targets[@]/%/_fuzz}"

summary=()
found_any=0
for t in "${targets[@]}"; do
  corpus="$build/corpus-$t" seeds="$build/seeds-$t" art="$build/artifacts-$t" log="$build/fuzz-$t.log"
  mkdir -p "$corpus" "$art"
  dirs=("$corpus")
  if [ "$t" = gnss ]; then
    for d in "$data/gnss/gpsd" "$data/gnss/novatel"; do [ -d "$d" ] && dirs+=("$d"); done
    extra=(-max_len=16384)
  else
    rm -rf "$seeds"
    dirs+=("$seeds")
    extra=()
  fi
  before=$(find "$art" -type f | wc -l)
  start=$(date +%s)
  rc=0
  RELAZY_FUZZ_WRITE_SEEDS="$seeds" RELAZY_DATA_DIR="$data" "$build/${t}_fuzz" \
    -max_total_time="$secs" -timeout=10 -rss_limit_mb=2048 -print_final_stats=1 \
    -artifact_prefix="$art/" "${extra[@]}" "${dirs[@]}" >"$log" 2>&1 || rc=$?
  ran=$(($(date +%s) - start))
  execs=$(sed -n 's/^stat::number_of_executed_units: *//p' "$log" | tail -1)
  cov=$(grep -o 'cov: [0-9]* ft: [0-9]*' "$log" | tail -1 | sed 's/cov: \([0-9]*\) ft: \([0-9]*\)/\1 edges, \2 features/')
  new=$(($(find "$art" -type f | wc -l) - before))
  if [ "$rc" -ne 0 ] || [ "$new" -gt 0 ]; then
    found_any=1
    what=$(grep -m1 -E '^==[0-9]+==ERROR|^SUMMARY|runtime error|deadly signal|timeout after|out-of-memory' "$log" || true)
    result="FOUND (exit $rc): ${what:-see $log}; artifacts: $(ls -t "$art" | head -3 | tr '\n' ' ')"
  else
    result="nothing found"
  fi
  summary+=("$(printf '%-12s %5ss %10s execs  %-28s %s' "$t" "$ran" "${execs:-?}" "${cov:-?}" "$result")")
  echo "${summary[-1]}"
done
echo
echo "fuzz summary (FUZZ_SECONDS=$secs, logs: $build/fuzz-TARGET.log):"
printf '%s\n' "${summary[@]}"
exit $found_any
