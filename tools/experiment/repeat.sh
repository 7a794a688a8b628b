#!/usr/bin/env bash
# One repeat of an experiment again (tools/experiment/run.sh's directory): the same map, seed,
# start time and lighting as its repeat N, driven by the relazy and relazy-sim of BUILD_DIR, so
# that two builds (before and after a change) can be compared on exactly the same repeat.
# Writes OUT_DIR as run.sh writes an experiment's directory with that one repeat (as repeat 1),
# so report.py and tracking.py read it.
#
#   tools/experiment/repeat.sh BUILD_DIR EXP_DIR N OUT_DIR [relazy-sim options...]
#   REPEAT_CONFIG=FILE   the configuration (default EXP_DIR/sim.yaml; e.g. EXP_DIR/gnss_only.yaml)
#   EXP_SCENARIO=FILE    the scenario (default: the one run.sh used, from EXP_DIR/experiment.txt;
#                        tools/sim/scenarios/indoor_outdoor.yaml for a directory without one)
#   REPEAT_S=S           seconds of driving (default: run.sh's, from EXP_DIR/experiment.txt; 280)
# Runs in real time (REPEAT_S + 10 s and the replay: ~5 min for indoor_outdoor, ~9 for
# indoor_outdoor_paper); run it on an otherwise idle machine: a loaded one delays even
# relazy's real-time motor loop and the emulated drives then fault on its heartbeat (README).
set -euo pipefail
[ $# -ge 4 ] || { sed -n '2,15p' "$0" >&2; exit 2; }
BUILD=$1 EXP=$2 N=$3 OUT=$4
shift 4
[ -f "$EXP/repeats.csv" ] && [ -f "$EXP/map.db" ] ||
  { echo "repeat.sh: $EXP has no repeats.csv and map.db (a run.sh directory)" >&2; exit 2; }
row=$(awk -F, -v n="$N" '$1 == n' "$EXP/repeats.csv")
[ -n "$row" ] || { echo "repeat.sh: no repeat $N in $EXP/repeats.csv" >&2; exit 2; }
IFS=, read -r _ label light gnss seed utc method <<< "$row"
CONFIG=${REPEAT_CONFIG:-$EXP/sim.yaml}
experiment() { [ -f "$EXP/experiment.txt" ] && sed -n "s/^$1=//p" "$EXP/experiment.txt"; }
RUN_SCENARIO=$(experiment scenario || true)
RUN_REPEAT_S=$(experiment repeat_s || true)
SCENARIO=${EXP_SCENARIO:-${RUN_SCENARIO:-tools/sim/scenarios/indoor_outdoor.yaml}}
# The experiment's own endpoints, from its configuration (run.sh wrote them there).
SHM=$(sed -n 's/^ *source: \(shm:[^ ]*\).*$/\1/p' "$CONFIG")
PTY=$(sed -n 's/^ *device: \([^ #]*\).*$/\1/p' "$CONFIG" | head -1)
BUS=$(sed -n 's/^ *bus: \(udp:[^ ]*\).*$/\1/p' "$CONFIG")
LOCAL=$(echo "$BUS" | cut -d: -f2) REMOTE=$(echo "$BUS" | cut -d: -f4)
mkdir -p "$OUT"
echo "N,label,lighting,gnss,seed,start_utc,method" > "$OUT/repeats.csv"
echo "1,$label,$light,$gnss,$seed,$utc,${method:-lazy}" >> "$OUT/repeats.csv"
for f in teach-truth.csv teach-gnss.csv; do [ -f "$EXP/$f" ] && cp "$EXP/$f" "$OUT/"; done
REPEAT_S=${REPEAT_S:-${RUN_REPEAT_S:-280}}  # s of relazy run (the simulator runs 10 s longer)
printf 'scenario=%s\nrepeat_s=%s\n' "$SCENARIO" "$REPEAT_S" > "$OUT/experiment.txt"
echo "== repeat $N of $EXP again: $label (lighting $light, seed $seed), $CONFIG, build $BUILD"
"$BUILD/relazy-sim" --scenario "$SCENARIO" --mode repeat --duration $((REPEAT_S + 10)) --quiet \
  --can "udp:$REMOTE:127.0.0.1:$LOCAL" --gnss-link "$PTY" --camera-shm "$SHM" --rt-priority 40 \
  --seed "$seed" --start-utc "$utc" --lighting-scale "$light" --truth "$OUT/repeat-1-truth.csv" \
  --gnss-truth "$OUT/repeat-1-gnss.csv" "$@" > "$OUT/sim-repeat-1.log" 2>&1 &
SIM=$!
trap 'kill $SIM 2>/dev/null || true' EXIT
sleep 2
"$BUILD/relazy" run --config "$CONFIG" --mode repeat --auto-resume --duration "$REPEAT_S" \
  --map "$EXP/map.db" --record "$OUT/repeat-1.log" > "$OUT/relazy-repeat-1.log" 2>&1 || true
wait "$SIM" || true
"$BUILD/relazy" replay --log "$OUT/repeat-1.log" --map "$EXP/map.db" \
  --estimates "$OUT/repeat-1-estimates.csv" > "$OUT/replay-1.log" 2>&1 ||
  echo "   replay: see $OUT/replay-1.log"
sed -n 's/^  \(.* differ\)$/   replay: \1/p' "$OUT/replay-1.log"
rm -f "$OUT/repeat-1.log"
grep -E "stop=" "$OUT/relazy-repeat-1.log" | sed 's/^/   /' || true
/usr/bin/python3 tools/experiment/report.py "$OUT" | tee "$OUT/report.txt"
/usr/bin/python3 tools/experiment/tracking.py "$OUT" | tee -a "$OUT/report.txt"
