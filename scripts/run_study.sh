#!/usr/bin/env bash
# Set up .venv and run the main job: the paper's two case studies with the three controllers
# through the node graph (six recorded bags in bags/, tables, results/study.json, figures in
# results/figures/).
# Extra arguments go to the study command.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
bash scripts/setup_venv.sh
export ROS_AUTOMATIC_DISCOVERY_RANGE="${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}"
exec .venv/bin/ehs_study "$@"
