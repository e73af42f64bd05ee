#!/usr/bin/env bash
# Configures and builds crane3d (Release) into build/, after setup.
set -euo pipefail
cd "$(dirname "$0")/.."
bash .ci/setup.sh
source .ci/ccache.sh
BUILD_DIR=${BUILD_DIR:-build}
cmake -S . -B "$BUILD_DIR" -G Ninja -DCMAKE_BUILD_TYPE=Release -DCMAKE_COMPILE_WARNING_AS_ERROR=ON >/dev/null
cmake --build "$BUILD_DIR" --parallel 2
