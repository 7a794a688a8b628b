#!/usr/bin/env bash
# Sanitizer builds (issue 15): builds relazy with ThreadSanitizer or AddressSanitizer + UBSan
# (CMake option RELAZY_SANITIZE) in its own build directory and runs the threaded suites — the
# runtime's threads, queues and mailbox, replay, the motor loop — and the hardware-in-the-loop
# tests, whose relazy and relazy-sim processes are instrumented too (a report in a child makes
# it exit non-zero, which fails the test). Prints each suite's result and time.
# Usage: tools/sanitize/run.sh thread|address [BUILD_DIR]   (from the repository root)
# SAN_SUITES overrides the suites (names of test executables).
set -euo pipefail
kind=${1:?usage: tools/sanitize/run.sh thread|address [BUILD_DIR]}
case "$kind" in
  thread) build=${2:-build-tsan} ;;
  address) build=${2:-build-asan} ;;
  *) echo "tools/sanitize/run.sh: thread or address, not '$kind'" >&2; exit 2 ;;
esac
jobs=${JOBS:-2}
default_suites="test_src_app test_control_motor_loop test_src_msg test_hil"
[ "$kind" = address ] && default_suites="$default_suites test_hal_camera test_hal_gnss"
suites=${SAN_SUITES:-$default_suites}
here=$(cd "$(dirname "$0")" && pwd)

start=$(date +%s)
cmake -S . -B "$build" -DCMAKE_BUILD_TYPE=RelWithDebInfo -DRELAZY_SANITIZE="$kind" \
  -DRELAZY_BUILD_BENCH=OFF >/dev/null
# shellcheck disable=SC2086
cmake --build "$build" -j"$jobs" --target $suites relazy relazy-sim
built=$(date +%s)

# Reports go to each process's stderr (the HIL tests keep the children's logs in BUILD/hil-*).
export TSAN_OPTIONS="halt_on_error=0 exitcode=66 second_deadlock_stack=1 suppressions=$here/tsan.supp ${TSAN_OPTIONS:-}"
export ASAN_OPTIONS="detect_leaks=1 abort_on_error=0 exitcode=66 ${ASAN_OPTIONS:-}"
export UBSAN_OPTIONS="print_stacktrace=1 halt_on_error=1 exitcode=66 ${UBSAN_OPTIONS:-}"
failed=()
summary=()
for s in $suites; do
  t0=$(date +%s)
  rc=0
  filter=()
  # The safety HIL judges stops against timing bounds (estimate_timeout_s 1 s); under a sanitizer
  # the localization thread is several times slower, so estimates go stale and the robot stops
  # for that: a timing result, not a finding. The other HIL tests drive relazy end to end.
  # Since FastDetector (our FAST, instrumented; cv::FAST in the system OpenCV was not) the TSan
  # build's VO takes ~0.5 s a frame, so the teach-then-repeat HIL's estimates go stale the same
  # way (it drove 0-8 of 18.5 m under TSan, 2026-12-22): left out until the front end is fast
  # enough instrumented; the joystick and allocation HIL tests stay.
  [ "$s" = test_hil ] && filter=(--gtest_filter='-HilSafety.*:Hil.TeachThenRepeat*')
  touch "$build/.$s.start"
  (cd "$build" && "./$s" --gtest_brief=1 "${filter[@]}" >"$s.$kind.log" 2>&1) || rc=$?
  dt=$(($(date +%s) - t0))
  # Counted in the suite's log and in the logs its HIL children wrote during this run.
  mapfile -t logs < <(echo "$build/$s.$kind.log"
    find "$build" -mindepth 2 -maxdepth 2 -path "$build/hil-*" -name '*.log' -newer "$build/.$s.start")
  reports=$(cat "${logs[@]}" | grep -c -E \
    "^(WARNING: ThreadSanitizer|==[0-9]+==ERROR: (AddressSanitizer|LeakSanitizer)|.*runtime error:)" || true)
  if [ "$rc" -ne 0 ]; then failed+=("$s"); fi
  summary+=("$(printf '%-26s %s  %4d s  %s sanitizer reports  (log: %s)' "$s" \
    "$([ "$rc" -eq 0 ] && echo passed || echo "FAILED rc=$rc")" "$dt" "$reports" "$build/$s.$kind.log")")
done
echo
echo "sanitize=$kind: build $((built - start)) s, tests $(($(date +%s) - built)) s"
printf '%s\n' "${summary[@]}"
if [ ${#failed[@]} -gt 0 ]; then
  echo "failed: ${failed[*]}" >&2
  exit 1
fi
