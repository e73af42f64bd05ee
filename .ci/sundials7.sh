#!/usr/bin/env bash
# The CVODES C++ tests against SUNDIALS 7, next to the system's 6.4 that the other scripts
# use. SUNDIALS 7 comes from the sundials4py wheel on PyPI, which carries its static
# libraries, headers and CMake package: downloaded once into build-sundials7/wheel with the
# venv's pip (a wheel already there is reused), unpacked into build-sundials7/sundials, and
# crane3d_cvodes_tests and crane3d_closed_loop_tests built against it in
# build-sundials7/build and run with ctest. Fails if the tests did not link that SUNDIALS.
# PIP overrides the pip used (default .venv/bin/pip); JOBS the build's parallelism.
set -euo pipefail
cd "$(dirname "$0")/.."
source .ci/ccache.sh
D=build-sundials7
VERSION=7.9.0
PIP="${PIP:-.venv/bin/pip}"
JOBS="${JOBS:-2}"

find_wheel() {
  if [ -d "$D/wheel" ]; then find "$D/wheel" -maxdepth 1 -name "sundials4py-$VERSION-*.whl" | head -n 1; fi
}
wheel=$(find_wheel)
if [ -z "$wheel" ]; then
  "$PIP" download -q --disable-pip-version-check --no-deps --python-version 3.12 \
    --only-binary=:all: "sundials4py==$VERSION" -d "$D/wheel"
  wheel=$(find_wheel)
fi
[ -n "$wheel" ] || { echo "sundials7: no sundials4py $VERSION wheel in $D/wheel" >&2; exit 1; }

# unpacked again only when the wheel differs from the one unpacked last (the stamp)
S="$D/sundials"
if [ "$(cat "$S/.wheel" 2>/dev/null || true)" != "$(basename "$wheel")" ]; then
  rm -rf "$S"
  mkdir -p "$S"
  python3 -m zipfile -e "$wheel" "$S"
  basename "$wheel" >"$S/.wheel"
fi
config=$(find "$PWD/$S" -name SUNDIALSConfig.cmake -path '*/cmake/sundials/*' | head -n 1)
[ -n "$config" ] || { echo "sundials7: no SUNDIALSConfig.cmake in $S" >&2; exit 1; }
sundials_dir=$(dirname "$config")
prefix=$(cd "$sundials_dir/../../.." && pwd)
header_version=$(sed -n 's/^#define SUNDIALS_VERSION "\(.*\)"$/\1/p' \
  "$prefix/include/sundials/sundials_config.h")

# SUNDIALS_DIR is searched before the system's package
B="$D/build"
cmake -S . -B "$B" -G Ninja -DCMAKE_BUILD_TYPE=Release -DCMAKE_COMPILE_WARNING_AS_ERROR=ON \
  -DCRANE3D_BUILD_BENCH=OFF -DCRANE3D_BUILD_APPS=OFF -DCRANE3D_BUILD_PYTHON=OFF \
  -DSUNDIALS_DIR="$sundials_dir" >/dev/null
found=$(sed -n 's/^SUNDIALS_DIR:[A-Z]*=//p' "$B/CMakeCache.txt")
if [ "$found" != "$sundials_dir" ]; then
  echo "sundials7: CMake found SUNDIALS in $found, not in $sundials_dir" >&2
  exit 1
fi
targets=(crane3d_cvodes_tests crane3d_closed_loop_tests)
cmake --build "$B" --parallel "$JOBS" --target "${targets[@]}"

# the wheel's static libraries on the link line, no shared SUNDIALS at run time
for t in "${targets[@]}"; do
  if ! ninja -C "$B" -t commands "tests/$t" | tail -n 1 | grep -q "$prefix/lib[^ ]*/libsundials_cvodes.a"; then
    echo "sundials7: $t was not linked with $prefix's libsundials_cvodes.a" >&2
    exit 1
  fi
  if ldd "$B/tests/$t" | grep -qi sundials; then
    echo "sundials7: $t loads a shared SUNDIALS library:" >&2
    ldd "$B/tests/$t" | grep -i sundials >&2
    exit 1
  fi
done

# only the two targets are built: the other test targets' placeholders are left out
ctest --test-dir "$B" --output-on-failure --parallel "$JOBS" -E '_NOT_BUILT'
echo "sundials7: the CVODES tests pass against SUNDIALS $header_version ($sundials_dir)"
