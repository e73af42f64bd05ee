#!/usr/bin/env bash
# The core without SUNDIALS, as a project that does not need CVODES gets it: configured with
# -DCRANE3D_WITH_CVODES=OFF (SUNDIALS is never looked for), its tests built and run, the
# package installed, and the consumer project built against that prefix: the model and the
# MPC, with no SUNDIALS library linked. In build-core/.
set -euo pipefail
cd "$(dirname "$0")/.."
source .ci/ccache.sh
B=build-core
cmake -S . -B "$B" -G Ninja -DCMAKE_BUILD_TYPE=Release -DCMAKE_COMPILE_WARNING_AS_ERROR=ON \
  -DCRANE3D_WITH_CVODES=OFF -DCRANE3D_BUILD_BENCH=OFF -DCRANE3D_BUILD_APPS=OFF >/dev/null
cmake --build "$B" --parallel 2
ctest --test-dir "$B" --output-on-failure --parallel 2
rm -rf "$B/prefix" "$B/consumer"
cmake --install "$B" --prefix "$B/prefix" >/dev/null
if [ -e "$B/prefix/share/cmake/crane3d/crane3dCvodesTargets.cmake" ]; then
  echo "core only: the cvodes component was installed" >&2
  exit 1
fi
cmake -S tests/consumer -B "$B/consumer" -G Ninja -DCMAKE_BUILD_TYPE=Release \
  -DCMAKE_PREFIX_PATH="$PWD/$B/prefix" >/dev/null
cmake --build "$B/consumer" >/dev/null
"$B/consumer/crane3d_consumer"
"$B/consumer/crane3d_consumer_mpc"
if [ -e "$B/consumer/crane3d_consumer_gradient" ]; then
  echo "core only: the CVODES consumer was built without the component" >&2
  exit 1
fi
if ldd "$B/consumer/crane3d_consumer_mpc" | grep -qi sundials; then
  echo "core only: the MPC consumer links SUNDIALS" >&2
  exit 1
fi
echo "core only: no SUNDIALS needed"
