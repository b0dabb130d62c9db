#!/usr/bin/env bash
# colcon test (package tests) then the workspace tests in tests/.
# Fails on any failure and on zero tests executed.
set -uo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
# A domain of our own for this run, so parallel runs don't cross-talk
# (workspace tests pick one per test on top of this).
export ROS_DOMAIN_ID=$(( 100 + ($$ % 60) ))
export PYTHONDONTWRITEBYTECODE=1
export MPLBACKEND=Agg

# Two colcon runs side by side, one per core: one run tests the packages in dependency order
# (formation_control 83 s, then formation_localization 54 s, then the rest), although no package's
# tests need another's. Each run has its own log directory; every package's node tests use their own
# ROS_DOMAIN_IDs (README, Tests).
# Group b is every package not in group a, so a new package is tested too.
group_a_packages=(formation_msgs formation_control formation_planning)
colcon_group() {
  local name="$1"; shift
  colcon --log-base "log/test_$name" test "$@" \
    --event-handlers console_cohesion+ summary+ --return-code-on-test-failure \
    2>&1 | grep -v "doesn't contain any 'local_setup"
  return "${PIPESTATUS[0]}"
}
colcon_group a --packages-select "${group_a_packages[@]}" &
group_a=$!
colcon_group b --packages-skip "${group_a_packages[@]}"
rc_b=$?
wait "$group_a"
rc_a=$?
colcon_rc=$(( rc_a || rc_b ))
summary="$(colcon test-result --verbose 2>&1)"
result_rc=$?
echo "$summary"
total=$(echo "$summary" | sed -n 's/^Summary: \([0-9]*\) tests.*/\1/p' | tail -n 1)
if [[ "$colcon_rc" -ne 0 || "$result_rc" -ne 0 ]]; then
  echo "colcon test failed (colcon test rc=$colcon_rc, test-result rc=$result_rc)" >&2
  exit 1
fi
if [[ -z "$total" || "$total" -eq 0 ]]; then
  echo "colcon test executed no tests" >&2
  exit 1
fi

python -m pytest tests -p no:cacheprovider --strict-markers -ra --durations=20
rc=$?
if [[ "$rc" -eq 5 ]]; then
  echo "workspace tests: none collected" >&2
  exit 1
fi
exit "$rc"
