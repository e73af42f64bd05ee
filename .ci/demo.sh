#!/usr/bin/env bash
# The main job on built-in defaults: set up, build, and run the crane3d command line on
# the lab 'transfer' scenario (writes crane3d-out/trajectory.csv and trajectory.png).
# Arguments are passed to `crane3d simulate` (see `crane3d simulate --help`).
set -euo pipefail
cd "$(dirname "$0")/.."
bash .ci/setup.sh
.venv/bin/crane3d simulate "$@"
