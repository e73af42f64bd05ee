#!/usr/bin/env bash
# The whole C++ test suite against SUNDIALS 7, next to the system's 6.4 that the other scripts
# use: SUNDIALS 7 from the sundials4py wheel (.ci/sundials4py.sh), every test target built
# against it in build-sundials7/build and run with ctest, the leak check of the integration
# layer, then the package installed and the consumer project built against the installed
# copy (find_package(crane3d) with SUNDIALS 7). Fails if a program did not link that
# SUNDIALS (its static libraries) or loads a shared SUNDIALS at run time.
# PIP overrides the pip used (default .venv/bin/pip); JOBS the build's parallelism.
set -euo pipefail
cd "$(dirname "$0")/.."
source .ci/ccache.sh
source .ci/sundials4py.sh
JOBS="${JOBS:-2}"
sundials4py_unpack
sundials_dir=$SUNDIALS4PY_DIR
prefix=$SUNDIALS4PY_PREFIX

# SUNDIALS_DIR is searched before the system's package
D=build-sundials7
B="$D/build"
cmake -S . -B "$B" -G Ninja -DCMAKE_BUILD_TYPE=Release -DCMAKE_COMPILE_WARNING_AS_ERROR=ON \
  -DCRANE3D_BUILD_BENCH=OFF -DCRANE3D_BUILD_APPS=OFF -DCRANE3D_BUILD_PYTHON=OFF \
  -DSUNDIALS_DIR="$sundials_dir" >/dev/null
found=$(sed -n 's/^SUNDIALS_DIR:[A-Z]*=//p' "$B/CMakeCache.txt")
if [ "$found" != "$sundials_dir" ]; then
  echo "sundials7: CMake found SUNDIALS in $found, not in $sundials_dir" >&2
  exit 1
fi
cmake --build "$B" --parallel "$JOBS"

# the wheel's static libraries on the link line, no shared SUNDIALS at run time
check_links() {  # build directory, target path inside it
  if ! ninja -C "$1" -t commands "$2" | tail -n 1 | grep -q "$prefix/lib[^ ]*/libsundials_cvodes.a"; then
    echo "sundials7: $2 was not linked with $prefix's libsundials_cvodes.a" >&2
    exit 1
  fi
  if ldd "$1/$2" | grep -qi sundials; then
    echo "sundials7: $2 loads a shared SUNDIALS library:" >&2
    ldd "$1/$2" | grep -i sundials >&2
    exit 1
  fi
}
for t in crane3d_cvodes_tests crane3d_closed_loop_tests; do check_links "$B" "tests/$t"; done

ctest --test-dir "$B" --output-on-failure --parallel "$JOBS"

# SUNDIALS 7 frees its objects differently from 6 (the context owns the logger and the error
# handler stack), so the leak check runs against both
valgrind --quiet --leak-check=full --errors-for-leak-kinds=definite,indirect,possible \
  --error-exitcode=1 "$B/tests/crane3d_cvodes_tests" "[memcheck]" >/dev/null

# the installed package: its crane3dConfig.cmake finds SUNDIALS 7 (static, with the hooks the
# Python build of it needs) as the build did, given as SUNDIALS_DIR (under lib64/, where CMake
# does not look on Debian)
rm -rf "$B/prefix" "$B/consumer"
cmake --install "$B" --prefix "$B/prefix" >/dev/null
cmake -S tests/consumer -B "$B/consumer" -G Ninja -DCMAKE_BUILD_TYPE=Release \
  -DCMAKE_PREFIX_PATH="$PWD/$B/prefix" -DSUNDIALS_DIR="$sundials_dir" >/dev/null
cmake --build "$B/consumer" >/dev/null
[ -x "$B/consumer/crane3d_consumer_gradient" ] ||
  { echo "sundials7: the consumer found no crane3d::cvodes" >&2; exit 1; }
check_links "$B/consumer" crane3d_consumer_gradient
"$B/consumer/crane3d_consumer"
"$B/consumer/crane3d_consumer_mpc"
"$B/consumer/crane3d_consumer_gradient"
echo "sundials7: the C++ suite and the installed package pass against SUNDIALS $SUNDIALS4PY_VERSION ($sundials_dir)"
