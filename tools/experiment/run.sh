#!/usr/bin/env bash
# The paper's experiment (Congram and Barfoot, section V) on the simulated robot: teach the
# indoor-outdoor route once at midday, then repeat it several times as the light fails (the
# simulator's --lighting-scale), with vision and lazy GNSS; then once more in the dark without
# GNSS, the paper's argument that the later repeats would have failed with vision alone.
# Every repeat is recorded (relazy run --record) and replayed to get its estimates; the report is
# tools/experiment/report.py (Table I at the jigs, sensor use, longest dead-reckoning stretch).
#
#   tools/experiment/run.sh [BUILD_DIR]
#   EXP_LIGHTING="1.0 0.6 0.35 0.2 0.1"  lighting of each repeat (1 = the teach daylight)
#   EXP_TEACH_S=240                       seconds of teach driving (240: the whole 186 m route)
#   EXP_BASELINE=1                        add the vision-only repeat at the darkest lighting
#   EXP_OUT=DIR                           output directory (default: a new /tmp/relazy-exp.*)
#   EXP_KEEP_LOGS=1                       keep the input logs (~6 MB/s of driving) after replay
# Runs in real time: about (1 + repeats) x 4.5 minutes for the whole route.
set -euo pipefail
BUILD=${1:-build}
LIGHTING=${EXP_LIGHTING:-"1.0 0.6 0.35 0.2 0.1"}
TEACH_S=${EXP_TEACH_S:-240}
BASELINE=${EXP_BASELINE:-1}
KEEP_LOGS=${EXP_KEEP_LOGS:-0}
OUT=${EXP_OUT:-$(mktemp -d /tmp/relazy-exp.XXXXXX)}
mkdir -p "$OUT"
SCENARIO=tools/sim/scenarios/indoor_outdoor.yaml
CONFIG=config/sim.yaml
MAP=$OUT/map.db
REPEAT_S=$((TEACH_S + 40))
trap 'kill $(jobs -p) 2>/dev/null || true' EXIT

# Vision only: the same configuration with the GNSS receiver switched off.
sed 's/^gnss:$/gnss:\n  enabled: false/' "$CONFIG" > "$OUT/vision-only.yaml"
"$BUILD/relazy" config check "$OUT/vision-only.yaml" > /dev/null

echo "== experiment: output in $OUT"
echo "== teach: ${TEACH_S} s of the route at midday"
rm -f "$MAP" "$MAP-wal" "$MAP-shm"
"$BUILD/relazy-sim" --scenario "$SCENARIO" --mode teach --duration $((TEACH_S + 5)) --quiet \
  --truth "$OUT/teach-truth.csv" > "$OUT/sim-teach.log" 2>&1 &
sleep 2
"$BUILD/relazy" run --config "$CONFIG" --mode teach --no-drive --duration "$TEACH_S" --map "$MAP" \
  > "$OUT/relazy-teach.log" 2>&1
wait || true
"$BUILD/relazy-map" info "$MAP" | tee "$OUT/map-info.txt"
"$BUILD/relazy-map" export "$MAP" --format csv --output "$OUT/map.csv"

echo "N,label,lighting,gnss" > "$OUT/repeats.csv"
repeat() {  # N LABEL LIGHTING CONFIG GNSS
  local n=$1 label=$2 light=$3 config=$4 gnss=$5
  echo "== repeat $n: $label (lighting $light, GNSS $gnss)"
  "$BUILD/relazy-sim" --scenario "$SCENARIO" --mode repeat --duration $((REPEAT_S + 10)) --quiet \
    --seed $((100 + n)) --lighting-scale "$light" --truth "$OUT/repeat-$n-truth.csv" \
    > "$OUT/sim-repeat-$n.log" 2>&1 &
  sleep 2
  "$BUILD/relazy" run --config "$config" --mode repeat --auto-resume --duration "$REPEAT_S" \
    --map "$MAP" --record "$OUT/repeat-$n.log" > "$OUT/relazy-repeat-$n.log" 2>&1 || true
  wait || true
  "$BUILD/relazy" replay --log "$OUT/repeat-$n.log" --map "$MAP" \
    --estimates "$OUT/repeat-$n-estimates.csv" > "$OUT/replay-$n.log" 2>&1 || \
    echo "   replay of repeat $n: see $OUT/replay-$n.log"
  sed -n 's/^  \(.* differ\)$/   replay: \1/p' "$OUT/replay-$n.log"
  [ "$KEEP_LOGS" = 1 ] || rm -f "$OUT/repeat-$n.log"
  grep -E "^relazy repeat|stop=" "$OUT/relazy-repeat-$n.log" | sed 's/^/   /' || true
  echo "$n,$label,$light,$gnss" >> "$OUT/repeats.csv"
}

n=0
darkest=1.0
for light in $LIGHTING; do
  n=$((n + 1))
  repeat "$n" "vision+gnss" "$light" "$CONFIG" on
  darkest=$light
done
if [ "$BASELINE" = 1 ]; then
  n=$((n + 1))
  repeat "$n" "vision only" "$darkest" "$OUT/vision-only.yaml" off
fi

echo "== results"
/usr/bin/python3 tools/experiment/report.py "$OUT" --plot "$OUT/lateral-error.png" | tee "$OUT/report.txt"
