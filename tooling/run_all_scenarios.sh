#!/usr/bin/env bash
# tooling/run_all_scenarios.sh [RESULTS_DIR]   (inside env.sh)
# Runs every scenario of mission.launch.yaml (tooling/run_demo.sh each, one after the other)
# and writes RESULTS_DIR/scenarios.md: one row per run from its summary.json.
# Runs: door_opens, door_risky, door_risky_short, door_safe with 3 robots; door_opens with 2 and 5; loop_250m
# with 3. Each run is bounded by DEMO_WALL_TIMEOUT (default 270 s for door_opens, 900 s otherwise; loop_250m 1800 s:
# its 900 s of sim time at the ~0.6 real-time factor lockstep achieves here). Exit 0 only if every run
# reached its goal with zero collisions (the table is written either way).
set -uo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
out="${1:-results}"
runs=("door_opens 3" "door_risky 3" "door_risky_short 3" "door_safe 3" "door_opens 2" "door_opens 5" "loop_250m 3")
failed=0
for run in "${runs[@]}"; do
  read -r scenario robots <<< "$run"
  echo "=== $scenario, $robots robots ==="
  wall=$([[ "$scenario" == loop_250m ]] && echo "${DEMO_WALL_TIMEOUT:-1800}" || echo "${DEMO_WALL_TIMEOUT:-}")
  RESULTS_DIR="$out/r$robots" DEMO_WALL_TIMEOUT="$wall" tooling/run_demo.sh "$scenario" "$robots" || failed=$((failed + 1))
done
python -m formation_sim.scenario_table "$out" --out "$out/scenarios.md"
echo "wrote $out/scenarios.md ($failed of ${#runs[@]} runs failed)"
[[ "$failed" -eq 0 ]]
