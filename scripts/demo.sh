#!/usr/bin/env bash
# Amphib's main job: a scripted training run over the real ROS 2 graph, recorded to MCAP.
#
#   scripts/demo.sh [SCENARIO.yaml] [--duration S]
#
# Installs whatever is missing (scripts/setup.sh), then brings up the nodes as separate
# processes — sim, motion_cue — and lets the console run the scenario (default: the drive
# down the ramp into the water, src/amphib_dynamics/config/ramp_entry.yaml). The console
# starts the recorder (`record`, a child process) once the graph is discovered, drives the
# scenario's driver profile, stops the sim at the scenario's duration, stops the recorder
# and prints the summary with the MCAP path (out/demo/...). Every process is stopped on exit.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"

scenario="src/amphib_dynamics/config/ramp_entry.yaml"
duration=()
while [ $# -gt 0 ]; do
  case "$1" in
    --duration) duration=(--duration "$2"); shift 2;;
    -h|--help) sed -n '2,11p' "$0"; exit 0;;
    *) scenario="$1"; shift;;
  esac
done

scripts/setup.sh
# shellcheck disable=SC1091
source scripts/env.sh
# A domain of its own for this run, so that a second demo or a test run never cross-talks.
export ROS_DOMAIN_ID="${AMPHIB_DEMO_DOMAIN_ID:-$(( (RANDOM % 100) + 101 ))}"

stamp="$(date +%Y%m%d-%H%M%S)"
outdir="out/demo/$stamp"
mkdir -p "$outdir"
bag="$outdir/run.mcap"
echo "demo: ROS_DOMAIN_ID=$ROS_DOMAIN_ID, logs and recording in $outdir"

pids=()
cleanup() {
  local rc=$?
  for pid in "${pids[@]}"; do
    if kill -0 "$pid" 2>/dev/null; then kill -INT -- "-$pid" 2>/dev/null || true; fi
  done
  for pid in "${pids[@]}"; do
    for _ in $(seq 50); do kill -0 "$pid" 2>/dev/null || break; sleep 0.1; done
    if kill -0 "$pid" 2>/dev/null; then kill -KILL -- "-$pid" 2>/dev/null || true; fi
  done
  exit "$rc"
}
trap cleanup EXIT
trap 'exit 130' INT TERM

start() {  # start NAME EXECUTABLE ARGS...: own process group, output to $outdir/NAME.log
  local name="$1"; shift
  setsid "$@" >"$outdir/$name.log" 2>&1 &
  pids+=("$!")
  echo "demo: started $name (pid $!)"
}

lib="install/amphib_dynamics/lib/amphib_dynamics"
console="install/amphib_console/lib/amphib_console/console"
start sim "$lib/sim"
start motion_cue "$lib/motion_cue"

# Discovery: poll the sim's state through the console (each try bounded), never a fixed sleep.
deadline=$(( $(date +%s) + 60 ))
until "$console" --timeout 5 status >"$outdir/status.txt" 2>&1; do
  if [ "$(date +%s)" -ge "$deadline" ]; then
    echo "demo: the sim did not come up within 60 s; see $outdir/sim.log" >&2
    exit 1
  fi
  for pid in "${pids[@]}"; do
    kill -0 "$pid" 2>/dev/null || { echo "demo: a node died; see $outdir/*.log" >&2; exit 1; }
  done
done
echo "demo: graph up: $(cat "$outdir/status.txt")"

# The run: the console records (child `record` process), drives, stops, summarises.
"$console" --timeout 20 run "$scenario" --record "$bag" "${duration[@]}" \
  --summary-json "$outdir/summary.json"
"$console" --timeout 10 exit >/dev/null
echo "demo: training run done; recording: $bag"
echo "demo:   (replay: install/amphib_console/lib/amphib_console/replay $bag)"

# ---------------------------------------------------------------------------------------
# Part 2, the lab: Fig. 5, virtual tank tests of the six side-body schemes recorded as an
# MTi would, roll identification (eqs. 9-12), a trial with a hidden effect diagnosed and the
# error ladder, and the real KVLCC2 model test. Every step writes a PNG/HTML report.
lab="$outdir/lab"
mkdir -p "$lab"
tank="$lib/tank_test"
rollid="install/amphib_rollid/lib/amphib_rollid/rollid"
shared="$root/../shared/data/kvlcc2-roll-decay/model_test_21337.csv"

echo "demo: [lab 1/6] Fig. 5 of the paper from the same scenario -> $lab/fig5_ramp_entry.png"
"$lib/ramp_figure" --scenario "$scenario" --out "$lab/fig5_ramp_entry.png" >"$lab/fig5.log"

echo "demo: [lab 2/6] virtual tank tests, schemes a-f, 5 deg heel, MTi noise (seed 1)"
for s in a b c d e f; do
  "$tank" --scheme "$s" --heel-deg 5 --seed 1 --out "$lab/tank_$s.mcap" >>"$lab/tank.log"
done

echo "demo: [lab 3/6] identification of scheme a (eq. 10, GA + fast, segments) -> $lab/fit_a/"
"$rollid" fit "$lab/tank_a.mcap" --model paper --segments auto --json "$lab/fit_a.json" \
  --report "$lab/fit_a" | sed 's/^/  /'
echo "demo:           where eq. 10 misses the tank, and which effect is missing -> $lab/diagnose_a/"
"$rollid" diagnose "$lab/tank_a.mcap" --model paper --json "$lab/diagnose_a.json" \
  --report "$lab/diagnose_a" | sed 's/^/  /'

echo "demo: [lab 4/6] scheme study (Fig. 9) -> $lab/schemes/"
"$rollid" schemes "$lab"/tank_?.mcap --json "$lab/schemes.json" --report "$lab/schemes" \
  | sed 's/^/  /'

echo "demo: [lab 5/6] a trial with a hidden effect: compare, see where it fails, learn what is"
echo "demo:           missing, add it, watch the error fall -> $lab/hidden/"
mkdir -p "$lab/hidden"    # rollid --report creates one folder level, not a tree
python - "$lab/hidden.mcap" <<'PY'
import sys
from amphib_dynamics.hidden_effects import make_trial
# The generator is the truth side: rollid below sees only the recorded MCAP.
make_trial('quadratic_damping', strength_frac=0.05, noise_deg=0.02, seed=11, out_path=sys.argv[1])
PY
"$rollid" diagnose "$lab/hidden.mcap" --model linear --json "$lab/hidden_diagnose.json" \
  --report "$lab/hidden/diagnose" | sed 's/^/  /'
"$rollid" ladder "$lab/hidden.mcap" --json "$lab/hidden_ladder.json" \
  --report "$lab/hidden/ladder" | sed 's/^/  /'

if [ -f "$shared" ]; then
  echo "demo: [lab 6/6] the real KVLCC2 roll decay (30 s after release; full-record diagnosis)"
  "$rollid" fit "$shared" --model linear --duration 30 --json "$lab/kvlcc2_linear.json" \
    --report "$lab/kvlcc2_linear" | sed 's/^/  /'
  "$rollid" fit "$shared" --model paper --duration 30 --json "$lab/kvlcc2_paper.json" \
    --report "$lab/kvlcc2_paper" | sed 's/^/  /'
  "$rollid" diagnose "$shared" --model paper --json "$lab/kvlcc2_diagnose.json" \
    --report "$lab/kvlcc2_diagnose" | sed 's/^/  /'
else
  echo "demo: [lab 6/6] skipped: $shared not found (the KVLCC2 data sit in shared/ beside the repo)"
fi

echo "demo: done. Open the reports:"
find "$outdir" -name index.html | sort | sed 's/^/  /'
echo "  $lab/fig5_ramp_entry.png"
