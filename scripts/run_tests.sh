#!/usr/bin/env bash
# Runs the test suite in the project's environment (see scripts/env.sh).
# Node tests isolate themselves on a ROS_DOMAIN_ID of their own, localhost only.
set -euo pipefail
cd "$(dirname "$0")/.."
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
ruff check . && ruff format --check .
python -m pytest tests -q -p no:cacheprovider --durations=20 "$@"
