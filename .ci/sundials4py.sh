# Sourced by sanitize.sh and wheel.sh: SUNDIALS 7 from the sundials4py wheel on PyPI, which
# carries its static, position-independent libraries, headers and CMake package. The wheel is
# downloaded once into build-sundials7/wheel with the venv's pip (one already there is
# reused) and unpacked into build-sundials7/sundials (again only when the wheel differs from
# the one unpacked last). Sets SUNDIALS4PY_DIR (the directory of SUNDIALSConfig.cmake, for
# -DSUNDIALS_DIR), SUNDIALS4PY_PREFIX and SUNDIALS4PY_VERSION (from its sundials_config.h).
# The version is pyproject.toml's build requirement, so that every SUNDIALS 7 build here is
# the same one. PIP overrides the pip used (default .venv/bin/pip).
sundials4py_unpack() {
  local d=build-sundials7 pip="${PIP:-.venv/bin/pip}" version wheel config
  version=$(sed -n 's/.*"sundials4py==\([0-9.]*\)[;"].*/\1/p' pyproject.toml)
  [ -n "$version" ] || { echo "sundials4py: no sundials4py==X.Y.Z requirement in pyproject.toml" >&2; return 1; }
  wheel=$(find "$d/wheel" -maxdepth 1 -name "sundials4py-$version-*.whl" 2>/dev/null | head -n 1 || true)
  if [ -z "$wheel" ]; then
    "$pip" download -q --disable-pip-version-check --no-deps --python-version 3.12 \
      --only-binary=:all: "sundials4py==$version" -d "$d/wheel"
    wheel=$(find "$d/wheel" -maxdepth 1 -name "sundials4py-$version-*.whl" | head -n 1)
  fi
  [ -n "$wheel" ] || { echo "sundials4py: no sundials4py $version wheel in $d/wheel" >&2; return 1; }
  local s="$d/sundials"
  if [ "$(cat "$s/.wheel" 2>/dev/null || true)" != "$(basename "$wheel")" ]; then
    rm -rf "$s"
    mkdir -p "$s"
    python3 -m zipfile -e "$wheel" "$s"
    basename "$wheel" >"$s/.wheel"
  fi
  config=$(find "$PWD/$s" -name SUNDIALSConfig.cmake -path '*/cmake/sundials/*' | head -n 1)
  [ -n "$config" ] || { echo "sundials4py: no SUNDIALSConfig.cmake in $s" >&2; return 1; }
  SUNDIALS4PY_DIR=$(dirname "$config")
  SUNDIALS4PY_PREFIX=$(cd "$SUNDIALS4PY_DIR/../../.." && pwd)
  SUNDIALS4PY_VERSION=$(sed -n 's/^#define SUNDIALS_VERSION "\(.*\)"$/\1/p' \
    "$SUNDIALS4PY_PREFIX/include/sundials/sundials_config.h")
}
