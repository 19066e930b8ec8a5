# Source me: the Amphib environment (venv, ROS paths, install/, loopback-only DDS).
# Usage: source scripts/env.sh   (after scripts/setup.sh)
_amphib_root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
# shellcheck disable=SC1091
source "$_amphib_root/.venv/bin/activate"
export AMENT_PREFIX_PATH="$_amphib_root/.venv${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}"
export CMAKE_PREFIX_PATH="$_amphib_root/.venv${CMAKE_PREFIX_PATH:+:$CMAKE_PREFIX_PATH}"
case $- in *u*) _amphib_u=1; set +u;; *) _amphib_u=0;; esac
# shellcheck disable=SC1091
source "$_amphib_root/install/setup.bash"
[ "$_amphib_u" = 1 ] && set -u
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
export ROS_DOMAIN_ID="${ROS_DOMAIN_ID:-$(( (RANDOM % 100) + 1 ))}"
export PYTHONUNBUFFERED=1
export MPLBACKEND=Agg
unset _amphib_u
