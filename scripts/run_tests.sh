#!/usr/bin/env bash
# Set up .venv (with test tools) and run the whole test suite: lint, format check, type
# check, pytest.
# Every ROS test isolates itself (own ROS_DOMAIN_ID, localhost-only discovery, own log dir).
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
bash scripts/setup_venv.sh --dev
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
export ROS_LOG_DIR="${ROS_LOG_DIR:-$(mktemp -d -t ehs_ros_log.XXXXXX)}"
echo "[test] ruff check"
.venv/bin/ruff check .
echo "[test] ruff format --check"
.venv/bin/ruff format --check .
echo "[test] mypy (strict on the ROS-free cores; pyproject.toml)"
.venv/bin/mypy -p ehs_runtime -p ehs_observers -p ehs_planner -p ehs_controller -p ehs_hardware \
  -p ehs_plant -p ehs_workbench -p ehs_bringup
echo "[test] pytest"
.venv/bin/python -m pytest "$@"
