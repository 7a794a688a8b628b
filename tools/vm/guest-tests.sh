#!/usr/bin/env bash
# guest-tests.sh OUT_DIR: runs inside the vcan VM (guest-init.sh starts it, as root, with vcan0
# and vcan1 up and the host's build at its host path). Runs the SocketCAN suites and reports
# every test like ctest does; a skipped test counts as a failure here, because in this VM
# nothing a SocketCAN test needs is missing. Then the motor bench over vcan (measurements, not
# pass/fail). Writes OUT_DIR/{tests_s,summary,rc}.
set -uo pipefail
out=${1:?usage: guest-tests.sh OUT_DIR}
. /vm.conf
cd "$SRC"
# binary:gtest-filter — the suites that need a kernel with CAN.
suites=(
  "test_hal_can:SocketCan*"
  "test_vcan:*"
)
t_start=$(cut -d' ' -f1 /proc/uptime)
# Each suite runs as one process: starting a binary that links ~250 shared libraries takes
# 10-20 s under emulation, so one process per test (as ctest does) would take many minutes.
# The report is still per test, from gtest's own lines.
total=0
passed=0
failed=()
for s in "${suites[@]}"; do
  bin=${s%%:*}
  flt=${s#*:}
  [ "$FILTER" != "*" ] && flt=$FILTER
  log=/tmp/$bin.log
  echo "== $bin --gtest_filter=$flt"
  t0=$(cut -d' ' -f1 /proc/uptime)
  timeout 300 "$BUILD/$bin" --gtest_filter="$flt" --gtest_color=no >"$log" 2>&1
  rc=$?
  t1=$(cut -d' ' -f1 /proc/uptime)
  awk -v a="$t0" -v b="$t1" 'BEGIN {printf "   (process start to exit %.1f s)\n", b - a}'
  # One line per test: PASS/FAIL/SKIP name ms; a test that started but has no result crashed.
  results=$(awk '
    /^\[ RUN      \] / {cur = $4; next}
    /^\[       OK \] / {print "PASS", $4, substr($5, 2); cur = ""; next}
    /^\[  FAILED  \] .*\(/ {print "FAIL", $4, substr($5, 2); cur = ""; next}
    /^\[  SKIPPED \] .*\(/ {print "SKIP", $4, substr($5, 2); cur = ""; next}
    END {if (cur != "") print "CRASH", cur, 0}' "$log")
  n_here=0
  while read -r what name ms; do
    [ -n "$what" ] || continue
    total=$((total + 1))
    n_here=$((n_here + 1))
    sec=$(awk -v m="$ms" 'BEGIN {printf "%.2f", m / 1000}')
    case "$what" in
      PASS) status="Passed" ;;
      SKIP) status="***Skipped (a failure in the VM)" ;;
      CRASH) status="***Exception/crash (exit $rc)" ;;
      *) status="***Failed" ;;
    esac
    printf '%3d Test #%d: %-66s %s %7s sec\n' "$total" "$total" "$name" "$status" "$sec"
    if [ "$what" = PASS ]; then
      passed=$((passed + 1))
    else
      failed+=("$name")
      # The test's own output, from its RUN line to its result.
      awk -v t="$name" '$0 ~ "^\\[ RUN      \\] " t "$" {p = 1} p {print "    | " $0}
        p && ($0 ~ "^\\[  FAILED  \\] " t " " || $0 ~ "^\\[  SKIPPED \\] " t " ") {p = 0}' "$log"
    fi
  done <<<"$results"
  if [ "$rc" != 0 ] && [ "${#failed[@]}" = 0 ]; then
    failed+=("$bin (exit $rc)")
    total=$((total + 1))
    sed 's/^/    | /' "$log" | tail -40
  elif [ "$n_here" = 0 ]; then
    echo "   (no test of $bin matches $flt)"
  fi
done
t_end=$(cut -d' ' -f1 /proc/uptime)
awk -v a="$t_start" -v b="$t_end" 'BEGIN {printf "%.1f\n", b - a}' >"$out/tests_s"
nf=${#failed[@]}
echo
if [ "$total" = 0 ]; then
  summary="no tests found"
  rc=1
elif [ "$nf" = 0 ]; then
  summary="100% tests passed, 0 tests failed out of $total"
  rc=0
else
  summary="$((passed * 100 / total))% tests passed, $nf tests failed out of $total"
  rc=1
fi
echo "$summary"
for f in "${failed[@]}"; do echo "  failed: $f"; done
echo "$summary" >"$out/summary"

if [ "${BENCH:-1}" = 1 ] && [ -x "$BUILD/motor_bench" ]; then
  echo
  echo "== motor_bench over socketcan:vcan0 (measured in the VM: TCG emulation, not metal)"
  RELAZY_MOTOR_BENCH_BUS=vcan0 RELAZY_MOTOR_BENCH_S=${BENCH_S:-5} timeout 120 "$BUILD/motor_bench" \
    --benchmark_filter='BareLoop|MotorLoop|SocketCanTransit' 2>&1 | tee "$out/bench.txt"
fi
echo "$rc" >"$out/rc"
