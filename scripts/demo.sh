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
echo "demo: done; recording: $bag (replay: install/amphib_console/lib/amphib_console/replay $bag)"
