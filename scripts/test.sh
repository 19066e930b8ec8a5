#!/usr/bin/env bash
# Every Amphib test: set-up if needed, lint (ruff), type check (mypy), then pytest over the
# package tests (pure modules and in-process nodes) and test/ (real processes over DDS).
# Extra arguments go to pytest, e.g. scripts/test.sh -k roll -x
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
scripts/setup.sh
# shellcheck disable=SC1091
source scripts/env.sh
echo "test: ROS_DOMAIN_ID=$ROS_DOMAIN_ID (tests that start processes pick their own)"
echo "test: ruff"
ruff check src test scripts
echo "test: mypy"
mypy src/amphib_dynamics/amphib_dynamics src/amphib_console/amphib_console \
  src/amphib_rollid/amphib_rollid
echo "test: pytest"
exec python -m pytest -q -ra "$@"
