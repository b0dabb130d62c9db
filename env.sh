# Put this shell into the project environment:  source env.sh
# venv with ROS 2 Jazzy wheels, the built workspace, the loopback-only DDS
# profile and a default ROS_DOMAIN_ID. Every make target sources it.
_formation_root="$(cd "$(dirname "${BASH_SOURCE[0]:-$0}")" && pwd)"
if [[ ! -x "$_formation_root/.venv/bin/python" ]]; then
  echo "env.sh: no venv yet; run 'make setup' (or 'make test') first" >&2
  return 1 2>/dev/null || exit 1
fi
# shellcheck disable=SC1091
source "$_formation_root/.venv/bin/activate"
export AMENT_PREFIX_PATH="$VIRTUAL_ENV${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}"
export CMAKE_PREFIX_PATH="$VIRTUAL_ENV${CMAKE_PREFIX_PATH:+:$CMAKE_PREFIX_PATH}"
if [[ -f "$_formation_root/install/setup.bash" ]]; then
  # shellcheck disable=SC1091
  source "$_formation_root/install/setup.bash"
fi
export RMW_IMPLEMENTATION="${RMW_IMPLEMENTATION:-rmw_fastrtps_cpp}"
export FASTRTPS_DEFAULT_PROFILES_FILE="$_formation_root/tooling/fastdds_loopback.xml"
export FASTDDS_DEFAULT_PROFILES_FILE="$FASTRTPS_DEFAULT_PROFILES_FILE"
export ROS_DOMAIN_ID="${ROS_DOMAIN_ID:-230}"  # above the workspace tests' 1..200 (tests/conftest.py)
export FORMATION_ROOT="$_formation_root"
# The real ros2cli when a full Jazzy install provides it; else our subset.
if ! command -v ros2 >/dev/null 2>&1 || [[ "$(command -v ros2)" == "$_formation_root/tooling/bin/ros2" ]]; then
  export PATH="$_formation_root/tooling/bin:$PATH"
fi
unset _formation_root
