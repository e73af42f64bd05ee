#!/usr/bin/env bash
# The main job on built-in defaults: set up, build, evaluate the model at a state.
set -euo pipefail
cd "$(dirname "$0")/.."
bash .ci/build.sh >/dev/null
./build/src/crane3d_eval "$@"
