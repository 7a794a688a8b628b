#!/usr/bin/env bash
# Dead reckoning in closed loop (issue #10): teach the start of indoor_outdoor in daylight (with
# wheel odometry, so the teach learns the slip model the repeat starts from), then
# repeat it with the camera blind (relazy-sim --fault camera-blind) and the GNSS receiver silent
# (gnss-silent) for DR_DURATION seconds from DR_START: relazy drives on wheel odometry alone. The
# repeat is recorded and replayed for its per-frame estimates; dead_reckoning.py compares them
# with the truth over the blind stretch.
#
#   tools/experiment/dead_reckoning.sh [BUILD_DIR]
#   DR_TEACH_S=60 DR_START=12 DR_DURATION=38 DR_SEED=7 DR_OUT=DIR
# Runs in real time: about 2 x DR_TEACH_S + 30 seconds.
set -euo pipefail
BUILD=${1:-build}
SCENARIO=tools/sim/scenarios/indoor_outdoor.yaml
CONFIG=config/sim.yaml
TEACH_S=${DR_TEACH_S:-60}
START=${DR_START:-12}
DURATION=${DR_DURATION:-38}
SEED=${DR_SEED:-7}
OUT=${DR_OUT:-$(mktemp -d /tmp/relazy-dr.XXXXXX)}
mkdir -p "$OUT"
MAP=$OUT/map.db
trap 'kill $(jobs -p) 2>/dev/null || true' EXIT
rm -f "$MAP" "$MAP-wal" "$MAP-shm"
echo "== teach ${TEACH_S} s, output in $OUT"
"$BUILD/relazy-sim" --scenario "$SCENARIO" --mode teach --teach-wait 4 --duration $((TEACH_S + 9)) \
  --quiet \
  --truth "$OUT/teach-truth.csv" > "$OUT/sim-teach.log" 2>&1 &
sleep 2
# With its motor thread (no --no-drive): the drives' encoders give relazy the wheel odometry the
# person teaching drove, as on the robot, so the teach learns the slip model the repeat starts from.
"$BUILD/relazy" run --config "$CONFIG" --mode teach --duration $((TEACH_S + 3)) \
  --map "$MAP" \
  > "$OUT/relazy-teach.log" 2>&1
wait || true
echo "== repeat, camera blind and GNSS silent from ${START} s for ${DURATION} s (seed $SEED)"
"$BUILD/relazy-sim" --scenario "$SCENARIO" --mode repeat --duration $((TEACH_S + 20)) --quiet \
  --seed "$SEED" --fault "camera-blind@${START}+${DURATION}" \
  --fault "gnss-silent@${START}+${DURATION}" --truth "$OUT/repeat-truth.csv" \
  > "$OUT/sim-repeat.log" 2>&1 &
sleep 2
"$BUILD/relazy" run --config "$CONFIG" --mode repeat --auto-resume --duration $((TEACH_S + 10)) \
  --map "$MAP" --record "$OUT/repeat.log" > "$OUT/relazy-repeat.log" 2>&1 || true
kill -INT %1 2>/dev/null || true
wait || true
"$BUILD/relazy" replay --log "$OUT/repeat.log" --map "$MAP" \
  --estimates "$OUT/repeat-estimates.csv" > "$OUT/replay.log" 2>&1 || echo "   replay: see $OUT/replay.log"
sed -n 's/^  \(.* differ\)$/   replay: \1/p' "$OUT/replay.log"
grep -hE "^relazy (repeat|teach)|slip model|stop=" "$OUT/relazy-teach.log" "$OUT/relazy-repeat.log" | sed 's/^/   /' || true
rm -f "$OUT/repeat.log"
/usr/bin/python3 tools/experiment/dead_reckoning.py "$OUT" "$START" "$DURATION" | tee "$OUT/report.txt"
