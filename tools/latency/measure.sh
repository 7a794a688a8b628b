#!/usr/bin/env bash
# Latency of relazy run on relazy-sim, idle and under CPU load, with cyclictest beside it.
#
#   tools/latency/measure.sh [--build DIR] [--out DIR] [--duration S] [--conditions "idle stress"]
#
# 1. teaches a route (relazy-sim's autopilot drives; relazy run --mode teach --no-drive);
# 2. per condition, a simulated repeat that relazy drives (relazy run --mode repeat --auto-resume
#    --profile OUT/profile-COND.json), the motor thread at SCHED_FIFO with the priority of the
#    configuration (runtime.threads.motor.priority of config/sim.yaml), and in the same run
#    `cyclictest -m -p PRIO -i 1000 -D S -q -h 10000` at that priority (OUT/cyclictest-COND.txt);
#    condition stress adds `stress-ng --cpu 2` for the whole run;
#    relazy with runtime.mlockall (as cyclictest -m);
# 3. `uptime` before and after each run (OUT/uptime-COND.txt): on a shared machine the load
#    average says what else ran;
# 4. tools/latency/report.py over all of it: OUT/latency.png and the table OUT/summary.txt.
#
# Needs root (or CAP_SYS_NICE) for SCHED_FIFO: without it relazy says so and runs unprioritised,
# and cyclictest refuses (its file then is missing and the report leaves it out).
# Packages: rt-tests, stress-ng, python3-matplotlib (tools/install-deps.sh).
set -euo pipefail

here=$(cd "$(dirname "$0")" && pwd)
src=$(cd "$here/../.." && pwd)
build=$src/build
out=$src/build/latency
duration=30
conditions="idle stress"
while [ $# -gt 0 ]; do
  case $1 in
    --build) build=$(cd "$2" && pwd); shift 2 ;;
    --out) out=$2; shift 2 ;;
    --duration) duration=$2; shift 2 ;;
    --conditions) conditions=$2; shift 2 ;;
    -h|--help) sed -n '2,20p' "$0" | sed 's/^# \{0,1\}//'; exit 0 ;;
    *) echo "measure.sh: unknown argument $1 (see --help)" >&2; exit 2 ;;
  esac
done
for tool in "$build/relazy" "$build/relazy-sim"; do
  [ -x "$tool" ] || { echo "measure.sh: $tool not built (make build)" >&2; exit 2; }
done
for tool in cyclictest stress-ng; do
  command -v $tool >/dev/null || { echo "measure.sh: $tool missing (tools/install-deps.sh)" >&2; exit 2; }
done
mkdir -p "$out"
out=$(cd "$out" && pwd)

# This run's own camera ring, GNSS pty and UDP ports, so a demo or a HIL test is not disturbed.
tag=latency-$$
port=$((24000 + ($$ % 2000) * 2))
config=$out/sim.yaml
sed -e "s|source: shm:relazy-sim|source: shm:relazy-$tag|" \
    -e "s|device: /tmp/relazy-sim-gnss|device: $out/gnss-pty|" \
    -e "s|bus: udp:20000:127.0.0.1:20001|bus: udp:$port:127.0.0.1:$((port + 1))|" \
    -e "s|mlockall: false|mlockall: true|" \
    "$src/config/sim.yaml" > "$config"
prio=$(sed -n 's/^ *motor: *{ *priority: *\([0-9][0-9]*\).*/\1/p' "$config" | head -1)
prio=${prio:-50}
scenario=$src/tools/sim/scenarios/indoor_outdoor.yaml
sim_io=(--can "udp:$((port + 1)):127.0.0.1:$port" --gnss-link "$out/gnss-pty"
        --camera-shm "shm:relazy-$tag" --quiet)

pids=()
cleanup() { for p in "${pids[@]}"; do kill "$p" 2>/dev/null || true; done; }
trap cleanup EXIT

map=$out/map.db
teach_s=$((duration + 15))
echo "measure.sh: teaching ${teach_s} s (map $map)"
rm -f "$map"
"$build/relazy-sim" --scenario "$scenario" --mode teach --duration $((teach_s + 4)) "${sim_io[@]}" \
  > "$out/sim-teach.log" 2>&1 &
sim=$!; pids+=($sim)
sleep 2
"$build/relazy" run --config "$config" --mode teach --no-drive --duration "$teach_s" --map "$map" \
  > "$out/relazy-teach.log" 2>&1
wait $sim || true

for cond in $conditions; do
  echo "measure.sh: repeat '$cond', ${duration} s, motor and cyclictest at SCHED_FIFO $prio"
  rm -f "$out/profile-$cond.json" "$out/cyclictest-$cond.txt"
  echo "before: $(uptime)" > "$out/uptime-$cond.txt"
  "$build/relazy-sim" --scenario "$scenario" --mode repeat --duration $((duration + 10)) \
    "${sim_io[@]}" --truth "$out/truth-$cond.csv" > "$out/sim-$cond.log" 2>&1 &
  sim=$!; pids+=($sim)
  stress=
  if [ "$cond" = stress ]; then
    stress-ng --cpu 2 --timeout $((duration + 8))s > "$out/stress-ng.log" 2>&1 &
    stress=$!; pids+=($stress)
  fi
  sleep 2
  cyclictest -m -p "$prio" -i 1000 -D "$duration" -q -h 10000 \
    --histfile="$out/cyclictest-$cond.txt" > "$out/cyclictest-$cond.log" 2>&1 &
  ct=$!; pids+=($ct)
  "$build/relazy" run --config "$config" --mode repeat --auto-resume --duration "$duration" \
    --map "$map" --profile "$out/profile-$cond.json" > "$out/relazy-$cond.log" 2>&1 || \
    echo "measure.sh: relazy exited $? (see $out/relazy-$cond.log)" >&2
  wait $ct || echo "measure.sh: cyclictest failed (see $out/cyclictest-$cond.log)" >&2
  echo "after:  $(uptime)" >> "$out/uptime-$cond.txt"
  kill -INT $sim 2>/dev/null || true
  wait $sim 2>/dev/null || true
  if [ -n "$stress" ]; then kill $stress 2>/dev/null || true; wait $stress 2>/dev/null || true; fi
  cat "$out/uptime-$cond.txt"
done

files=() labels=()
for cond in $conditions; do
  if [ -s "$out/profile-$cond.json" ]; then
    files+=("$out/profile-$cond.json"); labels+=(--label "relazy $cond")
  fi
done
for cond in $conditions; do
  if [ -s "$out/cyclictest-$cond.txt" ]; then
    files+=("$out/cyclictest-$cond.txt"); labels+=(--label "$cond")
  fi
done
/usr/bin/python3 "$here/report.py" "${files[@]}" "${labels[@]}" -o "$out/latency.png" \
  | tee "$out/summary.txt"
for cond in $conditions; do
  [ -s "$out/truth-$cond.csv" ] && /usr/bin/python3 -c '
import csv, math, sys
r = [(float(a[1]), float(a[2])) for a in list(csv.reader(open(sys.argv[1])))[1:]]
print("%s: relazy drove %.1f m" % (sys.argv[2], sum(math.dist(p, q) for p, q in zip(r, r[1:]))))
' "$out/truth-$cond.csv" "$cond"
  echo "$cond: $(head -1 "$out/uptime-$cond.txt")"
  echo "$cond: $(tail -1 "$out/uptime-$cond.txt")"
done | tee -a "$out/summary.txt"
