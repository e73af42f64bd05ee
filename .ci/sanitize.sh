#!/usr/bin/env bash
# AddressSanitizer + UBSan: the whole C++ test suite (ctest) and a bounded fuzz pass, in
# build-asan/, built against SUNDIALS 7 (the sundials4py wheel's static libraries,
# .ci/sundials4py.sh), while the Release build/ and its valgrind check use the system's 6.4:
# so every C++ test runs on both SUNDIALS versions without a third build of the suite, and
# the leak check covers both (SUNDIALS 7's context owns its logger and error handlers, and
# frees them differently). Then the package is installed from this tree and the consumer's
# CVODES program built against that copy and SUNDIALS 7 (find_package(crane3d) with a
# static SUNDIALS 7). -O1 -g1: line numbers in reports, cheaper to compile than full -g.
# FUZZ_MODEL / FUZZ_INTEGRATIONS size the pass.
set -euo pipefail
cd "$(dirname "$0")/.."
source .ci/ccache.sh
source .ci/sundials4py.sh
BUILD_DIR=${ASAN_BUILD_DIR:-build-asan}
FUZZ_MODEL=${FUZZ_MODEL:-1000000}
FUZZ_INTEGRATIONS=${FUZZ_INTEGRATIONS:-1000}
sundials4py_unpack
cmake -S . -B "$BUILD_DIR" -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo \
  -DCMAKE_CXX_FLAGS_RELWITHDEBINFO="-O1 -g1" -DCMAKE_COMPILE_WARNING_AS_ERROR=ON \
  -DCRANE3D_SANITIZE=ON -DCRANE3D_BUILD_FUZZ=ON -DSUNDIALS_DIR="$SUNDIALS4PY_DIR" \
  -DCRANE3D_BUILD_BENCH=OFF -DCRANE3D_BUILD_APPS=OFF >/dev/null
found=$(sed -n 's/^SUNDIALS_DIR:[A-Z]*=//p' "$BUILD_DIR/CMakeCache.txt")
if [ "$found" != "$SUNDIALS4PY_DIR" ]; then
  echo "sanitize: CMake found SUNDIALS in $found, not in $SUNDIALS4PY_DIR" >&2
  exit 1
fi
cmake --build "$BUILD_DIR" --parallel 2

# SUNDIALS 7's static libraries on the link line, no shared SUNDIALS at run time
check_links() {  # build directory, program path inside it
  if ! ninja -C "$1" -t commands "$2" | tail -n 1 | grep -q "$SUNDIALS4PY_PREFIX/lib[^ ]*/libsundials_cvodes.a"; then
    echo "sanitize: $2 was not linked with $SUNDIALS4PY_PREFIX's libsundials_cvodes.a" >&2
    exit 1
  fi
  if ldd "$1/$2" | grep -qi sundials; then
    echo "sanitize: $2 loads a shared SUNDIALS library:" >&2
    ldd "$1/$2" | grep -i sundials >&2
    exit 1
  fi
}
for t in tests/crane3d_cvodes_tests tests/crane3d_closed_loop_tests tests/fuzz/crane3d_fuzz; do
  check_links "$BUILD_DIR" "$t"
done

# Any report is fatal; leaks count (SUNDIALS objects are freed by RAII, so none is
# expected).
export ASAN_OPTIONS=detect_leaks=1:abort_on_error=1:strict_string_checks=1:detect_stack_use_after_return=1
export UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1
echo "== sanitized unit tests (ctest, ASan + UBSan, SUNDIALS $SUNDIALS4PY_VERSION)"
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

# the installed package: its crane3dConfig.cmake finds SUNDIALS 7 (static) as the build did,
# given as SUNDIALS_DIR (under lib64/, where CMake does not look on Debian). Only the CVODES
# program: the other two do not depend on SUNDIALS and are built against 6.4 and without it.
echo "== the installed package with SUNDIALS $SUNDIALS4PY_VERSION: the consumer's CVODES program"
rm -rf "$BUILD_DIR/prefix" "$BUILD_DIR/consumer"
cmake --install "$BUILD_DIR" --prefix "$BUILD_DIR/prefix" >/dev/null
cmake -S tests/consumer -B "$BUILD_DIR/consumer" -G Ninja -DCMAKE_BUILD_TYPE=Release \
  -DCMAKE_PREFIX_PATH="$PWD/$BUILD_DIR/prefix" -DSUNDIALS_DIR="$SUNDIALS4PY_DIR" >/dev/null
cmake --build "$BUILD_DIR/consumer" --target crane3d_consumer_gradient >/dev/null
check_links "$BUILD_DIR/consumer" crane3d_consumer_gradient
"$BUILD_DIR/consumer/crane3d_consumer_gradient"
echo "sanitize: the C++ suite (sanitized) and the installed package pass against SUNDIALS $SUNDIALS4PY_VERSION"
