#!/usr/bin/env bash
# Every test: set up, build with warnings as errors, run the unit tests, install the
# package and build the consumer project against the installed copy, sanitizers and fuzzing.
set -euo pipefail
cd "$(dirname "$0")/.."
source .ci/ccache.sh
# each part's wall time, printed when the next starts (and a summary at the end)
times=()
section() {
  if [ -n "${section_name:-}" ]; then times+=("$(printf '%5d s  %s' $((SECONDS - section_start)) "$section_name")"); fi
  section_name=$1
  section_start=$SECONDS
  [ -z "$1" ] || echo "== $1"
}
section "set up and build (build/)"
bash .ci/build.sh

section "unit tests (ctest)"
ctest --test-dir build --output-on-failure --parallel 2

section "installed package: find_package(crane3d) from a consumer project"
rm -rf build/prefix build/consumer
cmake --install build --prefix build/prefix >/dev/null
cmake -S tests/consumer -B build/consumer -G Ninja -DCMAKE_BUILD_TYPE=Release \
  -DCMAKE_PREFIX_PATH="$PWD/build/prefix" >/dev/null
cmake --build build/consumer >/dev/null
./build/consumer/crane3d_consumer
./build/consumer/crane3d_consumer_mpc
./build/consumer/crane3d_consumer_gradient

section "the core without SUNDIALS (-DCRANE3D_WITH_CVODES=OFF, build-core/)"
bash .ci/core_only.sh

section "the closed-loop example src/lqr_transfer, against the installed package"
rm -rf build/lqr
cmake -S src/lqr_transfer -B build/lqr -G Ninja -DCMAKE_BUILD_TYPE=Release \
  -DCMAKE_PREFIX_PATH="$PWD/build/prefix" >/dev/null
cmake --build build/lqr >/dev/null
./build/lqr/lqr_transfer

section "leak check of the integration layer (valgrind)"
valgrind --quiet --leak-check=full --errors-for-leak-kinds=definite,indirect,possible \
  --error-exitcode=1 ./build/tests/crane3d_cvodes_tests "[memcheck]"

section "sanitizers: ASan + UBSan build of the C++ tests on SUNDIALS 7, bounded fuzz pass (build-asan/)"
bash .ci/sanitize.sh

section "Python tests (pytest, SUNDIALS 6.4, on both cores)"
.venv/bin/python -m pytest -q -p no:cacheprovider -n 2

section "type stub of crane3d._core (stubtest against the module, and regenerated)"
.venv/bin/python -m mypy.stubtest crane3d._core --mypy-config-file pyproject.toml \
  --allowlist .ci/stubtest-allowlist.txt --ignore-unused-allowlist
bash .ci/stubs.sh --check

section "the sdist and the manylinux wheels on Python 3.11-3.13, each in a new venv (build-wheel/)"
bash .ci/wheel.sh

section "formatting (clang-format, ruff)"
files=$(git ls-files '*.hpp' '*.cpp')
clang-format --dry-run --Werror $files
.venv/bin/ruff check -q python tests/python bench
.venv/bin/ruff format -q --check python tests/python bench
section ""
printf '%s\n' "${times[@]}"
echo "all checks passed in $((SECONDS / 60)) min $((SECONDS % 60)) s"
