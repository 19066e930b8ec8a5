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
# One ROS domain per checkout (and user), the same in every shell that sources this file, so
# that a sim in one terminal and the console in another find each other; another checkout
# (a CI clone) most likely gets another one. An exported ROS_DOMAIN_ID wins. (It was drawn at
# random per shell: two terminals of one checkout could not see each other.)
if [ -z "${ROS_DOMAIN_ID:-}" ]; then
  _amphib_sum="$(printf '%s:%s' "${USER:-$(id -un)}" "$_amphib_root" | cksum)"
  export ROS_DOMAIN_ID="$(( ${_amphib_sum%% *} % 100 + 1 ))"
  unset _amphib_sum
fi
export PYTHONUNBUFFERED=1
export MPLBACKEND=Agg
unset _amphib_u
