#!/usr/bin/env bash
# AddressSanitizer + UBSan: the whole C++ test suite (ctest) and a bounded fuzz pass, in
# build-asan/ (never the Release build/, which valgrind checks: the two tools cannot share
# a binary). -O1 -g1: line numbers in reports, cheaper to compile than full -g.
# FUZZ_MODEL / FUZZ_INTEGRATIONS size the pass.
set -euo pipefail
cd "$(dirname "$0")/.."
source .ci/ccache.sh
BUILD_DIR=${ASAN_BUILD_DIR:-build-asan}
FUZZ_MODEL=${FUZZ_MODEL:-1000000}
FUZZ_INTEGRATIONS=${FUZZ_INTEGRATIONS:-1000}
cmake -S . -B "$BUILD_DIR" -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo \
  -DCMAKE_CXX_FLAGS_RELWITHDEBINFO="-O1 -g1" -DCMAKE_COMPILE_WARNING_AS_ERROR=ON \
  -DCRANE3D_SANITIZE=ON -DCRANE3D_BUILD_FUZZ=ON \
  -DCRANE3D_BUILD_BENCH=OFF -DCRANE3D_BUILD_APPS=OFF -DCRANE3D_INSTALL=OFF >/dev/null
cmake --build "$BUILD_DIR" --parallel 2

# Any report is fatal; leaks count (SUNDIALS objects are freed by RAII, so none is
# expected).
export ASAN_OPTIONS=detect_leaks=1:abort_on_error=1:strict_string_checks=1:detect_stack_use_after_return=1
export UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1
echo "== sanitized unit tests (ctest, ASan + UBSan)"
ctest --test-dir "$BUILD_DIR" --output-on-failure --parallel 2

echo "== fuzz pass: $FUZZ_MODEL model inputs, $FUZZ_INTEGRATIONS integrations"
start=$(date +%s)
if "$BUILD_DIR"/tests/fuzz/crane3d_fuzz -help=1 >/dev/null 2>&1; then
  # libFuzzer (clang): the same budget as a run count, from an empty corpus
  "$BUILD_DIR"/tests/fuzz/crane3d_fuzz -seed=1 -runs=$((FUZZ_MODEL + FUZZ_INTEGRATIONS))
else
  "$BUILD_DIR"/tests/fuzz/crane3d_fuzz "$FUZZ_MODEL" "$FUZZ_INTEGRATIONS"
fi
echo "fuzz pass took $(($(date +%s) - start)) s"
