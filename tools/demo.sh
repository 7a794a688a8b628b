#!/usr/bin/env bash
# make demo: relazy on its embedded default, the simulated robot (config/sim.yaml + relazy-sim).
#
#   1. teach: relazy-sim's autopilot drives the first part of the indoor-outdoor route while
#      `relazy run --mode teach` builds the map from the simulated stereo camera and GNSS;
#   2. repeat: relazy-sim's plant now moves only by the wheel speeds relazy commands over the
#      (UDP) CAN bus to the emulated CiA 402 drives; `relazy run --mode repeat` localizes against
#      the map (vision + lazy GNSS) and drives the route back, starting 0.15 m and 2 degrees off;
#   3. the true path-tracking error from the simulator's ground truth.
# DEMO_TEACH_S sets the length of the taught route in seconds of driving (default 75: open
# ground, a turn, and into the building where GNSS is lost).
set -euo pipefail
BUILD=${1:-build}
TEACH_S=${DEMO_TEACH_S:-75}
OUT=$(mktemp -d /tmp/relazy-demo.XXXXXX)
SCENARIO=tools/sim/scenarios/indoor_outdoor.yaml
MAP=$OUT/map.db
trap 'kill $(jobs -p) 2>/dev/null || true' EXIT

echo "== relazy demo: output in $OUT"
echo "== teach: ${TEACH_S} s of the indoor-outdoor route (autopilot)"
"$BUILD/relazy-sim" --scenario "$SCENARIO" --mode teach --duration $((TEACH_S + 5)) --quiet \
  --truth "$OUT/teach-truth.csv" > "$OUT/sim-teach.log" 2>&1 &
sleep 2
"$BUILD/relazy" run --config config/sim.yaml --mode teach --no-drive --duration "$TEACH_S" --map "$MAP"
wait || true
"$BUILD/relazy-map" info "$MAP"

echo "== repeat: relazy drives the taught route over CAN"
"$BUILD/relazy-sim" --scenario "$SCENARIO" --mode repeat --duration $((TEACH_S + 25)) --quiet \
  --truth "$OUT/repeat-truth.csv" > "$OUT/sim-repeat.log" 2>&1 &
sleep 2
"$BUILD/relazy" run --config config/sim.yaml --mode repeat --auto-resume --duration $((TEACH_S + 15)) \
  --map "$MAP" | tee "$OUT/relazy-repeat.log"
wait || true

echo "== path-tracking error (ground truth of the simulator)"
/usr/bin/python3 tools/path_tracking_error.py "$OUT/teach-truth.csv" "$OUT/repeat-truth.csv"
