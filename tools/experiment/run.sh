#!/usr/bin/env bash
# The paper's experiment (Congram and Barfoot, section V) on the simulated robot: teach the route
# once at midday, then repeat it ten times as the light fails (the simulator's --lighting-scale),
# with vision and lazy GNSS, days later from the afternoon into the night (--start-utc: the GNSS
# multipath that follows the satellite geometry is not the teach's); then once more in the dark
# without GNSS, the paper's argument that the later repeats would have failed with vision alone;
# then the baselines (issue 11) on the same repeats — the same start time, seed and lighting as
# relazy's repeat at that level — through the same tracker and safety supervisor
# (config localization.method): VO only (no localization), GNSS only (lazy GNSS, no vision) and a
# global-frame filter (one EKF in UTM as robot_localization + navsat_transform would, following
# the teach run's UTM track), each at EXP_BASELINE_LIGHTING (one daylight and one night level).
# Every repeat is recorded (relazy run --record) and replayed to get its estimates; the report is
# tools/experiment/report.py (Table I at the jigs, sensor use, longest dead-reckoning stretch) and
# tools/experiment/tracking.py (the error per sensor set along the route, the GNSS-only stretches'
# spectra against the GNSS noise of relazy-sim --gnss-truth, the estimate's jumps at handoffs).
#
#   tools/experiment/run.sh [BUILD_DIR]          (make experiment)
#   EXP_SCENARIO=FILE                     scenario (default tools/sim/scenarios/indoor_outdoor_paper.yaml,
#                                         the paper's 350 m with 123 m indoors;
#                                         tools/sim/scenarios/indoor_outdoor.yaml is the short one,
#                                         186 m with 30 indoors; underpass_south.yaml another route)
#   EXP_LIGHTING="1.0 0.9 ... 0.1"        lighting of each repeat (1 = the teach daylight); ten
#   EXP_FULL=1                            two seeds per lighting level (twenty repeats)
#   EXP_TEACH_S=S                         seconds of teach driving (default: the whole route)
#   EXP_BASELINE=1                        (default) add the baselines: vision only at the darkest
#                                         lighting; VO only, GNSS only, global filter at each level of
#   EXP_BASELINE_LIGHTING="1.0 0.1"       (levels of EXP_LIGHTING: same start time and seed)
#   EXP_BASELINES="vo_only gnss_only global_filter"   which of them (localization.method values)
#   EXP_OUT=DIR                           output directory (default: a new /tmp/relazy-exp.*)
#   EXP_KEEP_LOGS=1                       keep the input logs (~6 MB/s of driving) after replay
#   EXP_SIM_RT_PRIORITY=P                 SCHED_FIFO priority of relazy-sim's drives and plant in
#                                         the repeats (default 40; 0: none): the emulated drives
#                                         are hardware on a robot, and a build on the same two
#                                         cores must not make them miss relazy's heartbeats
# Runs in real time: each repeat drives the teach time + 40 s and is replayed, about (1 + repeats)
# x 8.5 minutes for the whole indoor_outdoor_paper route (teach 445 s), x 4.5 minutes for
# indoor_outdoor (240 s); by default 10 relazy repeats + 1 vision-only + 3 baselines x 2 levels =
# 17 repeats: about 2.5 hours on indoor_outdoor_paper (EXP_BASELINE=0: 1.6 h), 80 min on
# indoor_outdoor (EXP_BASELINE=0: 50 min).
# Writes DIR/experiment.txt (scenario=, teach_s=, repeat_s=): repeat.sh and report.py read it.
set -euo pipefail
BUILD=${1:-build}
SCENARIO=${EXP_SCENARIO:-tools/sim/scenarios/indoor_outdoor_paper.yaml}
LIGHTING=${EXP_LIGHTING:-"1.0 0.9 0.8 0.7 0.6 0.5 0.4 0.3 0.2 0.1"}
FULL=${EXP_FULL:-0}
BASELINE=${EXP_BASELINE:-1}
BASELINE_LIGHTING=${EXP_BASELINE_LIGHTING:-"1.0 0.1"}
BASELINES=${EXP_BASELINES:-"vo_only gnss_only global_filter"}
KEEP_LOGS=${EXP_KEEP_LOGS:-0}
OUT=${EXP_OUT:-$(mktemp -d /tmp/relazy-exp.XXXXXX)}
mkdir -p "$OUT"
# This run's own camera ring, GNSS pseudo-terminal and CAN ports (from its pid), in a copy of
# config/sim.yaml: two experiments, a demo or a HIL test on one machine must not read each other's
# camera or GNSS, nor bind each other's ports.
PORT=$((29000 + ($$ % 1800) * 2))
SHM=shm:relazy-exp-$$
PTY=$OUT/gnss-pty
SIM_ENDPOINTS=(--can "udp:$((PORT + 1)):127.0.0.1:$PORT" --gnss-link "$PTY" --camera-shm "$SHM")
CONFIG=$OUT/sim.yaml
sed -e "s|source: shm:relazy-sim$|source: $SHM|" -e "s|device: /tmp/relazy-sim-gnss |device: $PTY |" \
  -e "s|bus: udp:20000:127.0.0.1:20001 |bus: udp:$PORT:127.0.0.1:$((PORT + 1)) |" \
  config/sim.yaml > "$CONFIG"
for want in "source: $SHM" "device: $PTY" "bus: udp:$PORT:"; do
  grep -q "$want" "$CONFIG" ||
    { echo "run.sh: config/sim.yaml's camera, GNSS or CAN endpoint is not the one expected" >&2; exit 2; }
done
MAP=$OUT/map.db
# Per scenario: the whole route's teach time (the autopilot's drive after --teach-wait, as
# relazy-sim --realtime-factor 0 prints it, plus a few seconds); its jigs are report.py's
# (JIGS there, by the scenario's name; EXP_JIGS="--jig NAME:X,Y ..." for another scenario).
case "$(basename "$SCENARIO" .yaml)" in
  indoor_outdoor_paper) ROUTE_S=445 ;;  # 350.2 m: the route is done at 440.1 s
  indoor_outdoor) ROUTE_S=240 ;;
  underpass_south) ROUTE_S=155 ;;
  *) ROUTE_S=${EXP_TEACH_S:?"EXP_TEACH_S is needed for a scenario run.sh does not know"} ;;
esac
read -r -a JIGS <<< "${EXP_JIGS:-}"
TEACH_S=${EXP_TEACH_S:-$ROUTE_S}
REPEAT_S=$((TEACH_S + 40))
printf 'scenario=%s\nteach_s=%s\nrepeat_s=%s\n' "$SCENARIO" "$TEACH_S" "$REPEAT_S" \
  > "$OUT/experiment.txt"
# The teach at the scenario's start_utc_s (midday); the repeats three days later from 5:19 in the
# afternoon (5 h 19 min after the teach's clock time), one every 12 minutes, as the paper's.
T0=$(sed -n 's/^start_utc_s: *\([0-9]*\).*/\1/p' "$SCENARIO")
T0=${T0:-1781870400}
trap 'kill $(jobs -p) 2>/dev/null || true; rm -f "/dev/shm/${SHM#shm:}"' EXIT

# Vision only: the same configuration with the GNSS receiver switched off.
sed 's/^gnss:$/gnss:\n  enabled: false/' "$CONFIG" > "$OUT/vision-only.yaml"
"$BUILD/relazy" config check "$OUT/vision-only.yaml" > /dev/null
# The baselines: the same configuration with another localization.method.
for method in $BASELINES; do
  sed "s/^  method: lazy$/  method: $method/" "$CONFIG" > "$OUT/$method.yaml"
  grep -q "^  method: $method$" "$OUT/$method.yaml" ||
    { echo "run.sh: $CONFIG has no 'localization: method: lazy' to change" >&2; exit 2; }
  "$BUILD/relazy" config check "$OUT/$method.yaml" > /dev/null
done

START_WALL=$(date +%s)
echo "== experiment: $SCENARIO, output in $OUT"
echo "== teach: ${TEACH_S} s of the route at midday"
rm -f "$MAP" "$MAP-wal" "$MAP-shm"
# The simulator stands 4 s at the start (--teach-wait) so that relazy, started 2 s later, teaches
# the route from its start: the repeats are placed there (before, the map began ~0.9 m in).
"$BUILD/relazy-sim" --scenario "$SCENARIO" --mode teach --teach-wait 4 --duration $((TEACH_S + 9)) \
  --quiet \
  "${SIM_ENDPOINTS[@]}" \
  --start-utc "$T0" --truth "$OUT/teach-truth.csv" --gnss-truth "$OUT/teach-gnss.csv" \
  > "$OUT/sim-teach.log" 2>&1 &
sleep 2
# relazy's motor thread runs in the teach too (no --no-drive): the drives' encoders give it the
# wheel odometry of the teach drive, as on the robot, and the teach learns the slip model the
# repeats' dead reckoning starts from (dead_reckoning.refine_carry_stretches).
"$BUILD/relazy" run --config "$CONFIG" --mode teach --duration $((TEACH_S + 3)) \
  --map "$MAP" \
  > "$OUT/relazy-teach.log" 2>&1
wait || true
"$BUILD/relazy-map" info "$MAP" | tee "$OUT/map-info.txt"
"$BUILD/relazy-map" export "$MAP" --format csv --output "$OUT/map.csv"

echo "N,label,lighting,gnss,seed,start_utc,method" > "$OUT/repeats.csv"
repeat() {  # N LABEL LIGHTING CONFIG GNSS SEED START_UTC [METHOD]
  local n=$1 label=$2 light=$3 config=$4 gnss=$5 seed=$6 utc=$7 method=${8:-lazy}
  echo "== repeat $n: $label (lighting $light, GNSS $gnss, seed $seed," \
    "UTC $(date -u -d @"$utc" +%FT%TZ))"
  "$BUILD/relazy-sim" --scenario "$SCENARIO" --mode repeat --duration $((REPEAT_S + 10)) --quiet \
    "${SIM_ENDPOINTS[@]}" \
    --rt-priority "${EXP_SIM_RT_PRIORITY:-40}" \
    --seed "$seed" --start-utc "$utc" --lighting-scale "$light" --truth "$OUT/repeat-$n-truth.csv" \
    --gnss-truth "$OUT/repeat-$n-gnss.csv" \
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
  echo "$n,$label,$light,$gnss,$seed,$utc,$method" >> "$OUT/repeats.csv"
}

SEEDS=1
[ "$FULL" = 1 ] && SEEDS=2
n=0
level=0
darkest=1.0
last_utc=$T0
declare -A LEVEL_UTC LEVEL_SEED  # relazy's repeat at each lighting level (its first seed)
for light in $LIGHTING; do
  utc=$((T0 + 3 * 86400 + 5 * 3600 + 19 * 60 + level * 12 * 60))
  level=$((level + 1))
  LEVEL_UTC[$light]=$utc
  LEVEL_SEED[$light]=$((100 + n + 1))
  for k in $(seq 1 "$SEEDS"); do
    n=$((n + 1))
    repeat "$n" "vision+gnss" "$light" "$CONFIG" on $((100 + n)) "$utc"
  done
  darkest=$light
  last_utc=$utc
done
if [ "$BASELINE" = 1 ]; then
  n=$((n + 1))
  repeat "$n" "vision only" "$darkest" "$OUT/vision-only.yaml" off $((100 + n)) "$last_utc"
  for method in $BASELINES; do
    for light in $BASELINE_LIGHTING; do
      if [ -z "${LEVEL_UTC[$light]+x}" ]; then
        echo "== $method at lighting $light: not one of EXP_LIGHTING's levels, skipped" >&2
        continue
      fi
      n=$((n + 1))
      repeat "$n" "${method//_/ }" "$light" "$OUT/$method.yaml" on "${LEVEL_SEED[$light]}" \
        "${LEVEL_UTC[$light]}" "$method"
    done
  done
fi

echo "== results"
/usr/bin/python3 tools/experiment/report.py "$OUT" ${JIGS[@]+"${JIGS[@]}"} \
  --plot "$OUT/lateral-error.png" | tee "$OUT/report.txt"
echo | tee -a "$OUT/report.txt"
/usr/bin/python3 tools/experiment/tracking.py "$OUT" --plot "$OUT/tracking.png" \
  --map "$OUT/map-error.png" | tee -a "$OUT/report.txt"
echo "== $(basename "$SCENARIO"): $n repeats in $((($(date +%s) - START_WALL) / 60)) min" \
  "(commit $(git rev-parse --short HEAD 2>/dev/null || echo unknown), $(date -u +%F))" |
  tee -a "$OUT/report.txt"
