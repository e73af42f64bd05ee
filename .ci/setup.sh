#!/usr/bin/env bash
# Installs what crane3d needs on Debian 12, idempotently: nothing is fetched when it is
# already there. Sourced by demo.sh and test.sh; safe to run on its own.
set -euo pipefail

APT_PACKAGES=(
  build-essential cmake ninja-build pkg-config
  libeigen3-dev          # the core's only dependency
  libsundials-dev        # CVODES (pulls ~160 packages)
  catch2                 # unit tests (v2)
  libbenchmark-dev       # Google Benchmark
  clang-format
  ccache                 # compiler cache: rebuilds of unchanged sources are nearly free
  valgrind               # leak check of the integration tests
  python3-venv python3-dev  # the Python package is built into a venv
)

SUDO=""
if [ "$(id -u)" -ne 0 ]; then SUDO="sudo"; fi

missing=()
for p in "${APT_PACKAGES[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -gt 0 ]; then
  echo "setup: installing ${missing[*]}"
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
fi

# Python: a venv in .venv with the build and test requirements, then crane3d itself
# (editable, so a rebuild picks up C++ changes; build files reused from build/py-*).
cd "$(dirname "$0")/.."
source .ci/ccache.sh
PY=${PYTHON:-python3}
if [ ! -x .venv/bin/python ]; then
  echo "setup: creating .venv"
  "$PY" -m venv .venv
fi
# hypothesis: property-based tests; pytest-xdist: the suite on both cores; mypy (stubtest) and pybind11-stubgen (pinned, so the
# committed stub is reproducible): the type stub of crane3d._core. casadi and control: the
# optional bridges crane3d.casadi and crane3d.control, tested in CI; distributed: the Dask
# executor crane3d.monte_carlo is tested on. fmpy: the FMI headers
# `crane3d fmu` compiles against, and the host that tests the FMU. gymnasium: the optional
# environment crane3d.envs.
STUBGEN_VERSION=3.0.0
PIP_REQS=("pybind11>=2.12" "scikit-build-core>=0.10" numpy scipy matplotlib pillow pytest pytest-xdist ruff
  hypothesis mypy "pybind11-stubgen==$STUBGEN_VERSION" "casadi>=3.6" "control>=0.10" fmpy threadpoolctl "distributed>=2024.1"
  "gymnasium>=1.0")
if ! .venv/bin/python -c "import pybind11, scikit_build_core, numpy, scipy, matplotlib, PIL, pytest, xdist, hypothesis, mypy.stubtest, casadi, control, fmpy, threadpoolctl, distributed, gymnasium" 2>/dev/null ||
  [ "$(.venv/bin/python -c "import importlib.metadata as m; print(m.version('pybind11-stubgen'))" 2>/dev/null)" != "$STUBGEN_VERSION" ] ||
  [ ! -x .venv/bin/ruff ]; then
  echo "setup: installing Python packages ${PIP_REQS[*]}"
  .venv/bin/pip install -q --disable-pip-version-check "${PIP_REQS[@]}"
fi
# fmpy pulls the cmake package into .venv, which scikit-build-core would prefer; the CMake on
# the PATH is the one a fresh `pip install .` uses, so the two share build/py-* instead of
# reconfiguring (and rebuilding) it in turn.
CMAKE_EXECUTABLE="$(command -v cmake)" \
  .venv/bin/pip install -q --disable-pip-version-check --no-build-isolation -e . >/dev/null
