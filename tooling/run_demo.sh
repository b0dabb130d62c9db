#!/usr/bin/env bash
# tooling/run_demo.sh SCENARIO ROBOTS [launch args...]   (called by `make demo` inside env.sh)
# Runs the whole mission headless through `ros2 launch formation_sim mission.launch.yaml`,
# prints the monitor's progress lines and the summary, and exits 0 only if
# results/<scenario>/summary.json says the goal was reached with zero collisions.
# Environment: RESULTS_DIR (default results), REAL_TIME_FACTOR (default: the scenario's, see
# below), DEMO_WALL_TIMEOUT [s] (default 270 for door_opens: `make demo` must end within 5 minutes;
# 900 for the other scenarios), VERBOSE=1 prints every node's output.
set -uo pipefail
scenario="${1:-door_opens}"
robots="${2:-3}"
shift $(( $# >= 2 ? 2 : $# ))
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
results="${RESULTS_DIR:-results}"
# Real-time factor 1: measured on this 2-core machine, the leader's scan -> local plan latency is
# 64-85 ms median (p99 110-270 ms) with 3 robots (README "Mission results"), the median well within
# the 250 ms scan period; the sim never runs ahead of the factor it is given. REAL_TIME_FACTOR overrides.
rtf_default=1.0
rtf="${REAL_TIME_FACTOR:-$rtf_default}"
# Lockstep (default on): after each SICK scan the sim holds /clock until the local planner has
# answered that scan (sim lockstep_barrier /planning/local_status), so the outcome does not depend
# on how loaded this shared 2-core machine is; the pipeline's wall latency is still measured
# (leader_cycle_ms). LOCKSTEP=0 runs free in real time x REAL_TIME_FACTOR instead.
lockstep=$([[ "${LOCKSTEP:-1}" == 0 ]] && echo false || echo true)
# 270 s for the default scenario (`make demo` within 5 minutes); the others drive far longer routes
# (door_risky: 300 s of sim time, 476 s wall here, to the goal via the replanned corridor).
wall_default=$([[ "$scenario" == door_opens ]] && echo 270 || echo 900)
wall_timeout="${DEMO_WALL_TIMEOUT:-$wall_default}"
summary="$results/$scenario/summary.json"
mkdir -p "$results/$scenario"
rm -f "$summary" "$results/$scenario/md_ekf_checkpoint.npz"  # a checkpoint of an earlier run is not a restart
log="$results/$scenario/launch.log"
# 201..231: above the workspace tests' 1..200 (tests/conftest.py), so a demo next to `make test`
# never shares a DDS domain with it (session 4: a demo's ground truth mixed with a test mission's).
# Not 232: its port range (7400 + 250 x 232 + ...) leaves room for only a few participants, and
# md_ekf and the monitor died at start with "Calculated port number is too high" (session 6).
export ROS_DOMAIN_ID="${ROS_DOMAIN_ID:-$(( 201 + ($$ % 31) ))}"
echo "[demo] scenario=$scenario robots=$robots real_time_factor=$rtf lockstep=$lockstep results=$results/$scenario (ROS_DOMAIN_ID=$ROS_DOMAIN_ID, log $log)"
args=(formation_sim mission.launch.yaml "scenario:=$scenario" "robots:=$robots" "real_time_factor:=$rtf"
      "lockstep:=$lockstep" "results_dir:=$results" "wall_timeout:=$wall_timeout" "$@")
# The monitor ends the mission (goal, collision, time-out); the launch ends with it (on_exit: shutdown).
# `timeout` is the last resort if something hangs: the monitor's wall_timeout comes first.
if [[ "${VERBOSE:-0}" == 1 ]]; then
  timeout -s INT -k 20 $(( wall_timeout + 30 )) ros2 launch "${args[@]}" 2>&1 | tee "$log"
else
  timeout -s INT -k 20 $(( wall_timeout + 30 )) ros2 launch "${args[@]}" > "$log" 2>&1 &
  launch_pid=$!
  # Progress: the monitor's lines, collisions, door events, plans and node deaths; tail ends with the launch.
  tail --pid="$launch_pid" -n +1 -F "$log" 2>/dev/null \
    | grep --line-buffered -E '\[mission\] t=|COLLISION|process has died|door .* opened|global path' \
    | sed -u -e 's/^\[[a-z_]*-[0-9]*\] //' &
  wait "$launch_pid"
  wait  # the progress pipeline (tail exits once the launch has)
fi
if [[ ! -f "$summary" ]]; then
  echo "[demo] FAILED: no $summary (see $log)" >&2
  exit 1
fi
python - "$summary" <<'PY'
import json, sys
s = json.load(open(sys.argv[1]))
keys = ['goal_reached', 'outcome', 'collisions', 'min_clearance_m', 'mission_time_s', 'wall_time_s', 'path_length_m',
        'replans', 'risk_threshold', 'filter', 'anees', 'nees_below_upper_fraction', 'position_rmse_m',
        'heading_rmse_rad', 'leader_cycle_ms', 'messages_dropped', 'max_waypoint_jump', 'door_distance_m']
print('[demo] summary (' + sys.argv[1] + '):')
for k in keys:
    v = s.get(k)
    if isinstance(v, dict):
        v = {a: (round(b, 3) if isinstance(b, float) else b) for a, b in v.items() if a != 'what'}
    elif isinstance(v, float):
        v = round(v, 3)
    print(f'  {k:28s} {v}')
ok = s.get('goal_reached') is True and s.get('collisions') == 0
print('[demo] ' + ('OK: goal reached with zero collisions' if ok else 'FAILED: goal not reached or collisions'))
sys.exit(0 if ok else 1)
PY
