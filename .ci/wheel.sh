#!/usr/bin/env bash
# The sdist and the wheels as a Python user gets them, on Python 3.11, 3.12 and 3.13 (pyenv's,
# under `pyenv root`/versions; none is missing quietly), in build-wheel/:
#  1. the sdist (python -m build --sdist), checked to hold only files of the source tree;
#  2. per Python, a wheel built from the unpacked sdist with exactly pyproject.toml's build
#     requirements (in a venv of its own, so that the build and ccache reuse what is there),
#     repaired with auditwheel; 3.12+ links the sundials4py requirement's static SUNDIALS 7,
#     3.11 (which has no sundials4py wheel) the same libraries given as SUNDIALS_DIR; the build
#     log must say so, and `auditwheel show`, ldd and the dynamic symbol table that the
#     extension needs and exports no SUNDIALS;
#  3. per Python, the wheel installed into a new venv, where the README's Python examples, the
#     CLI (--help and a simulation with CVODES) and the FMU export (built, then simulated by
#     fmpy) run with the system's Eigen and SUNDIALS development files hidden (a mount
#     namespace covers them);
#  4. the Python test suite against the SUNDIALS 7 wheel of $SUITE_PYTHON (3.12).
# Each part is timed. WHEEL_PYTHONS overrides the versions (e.g. "3.12"), SUITE_PYTHON the one
# the suite runs on.
set -euo pipefail
cd "$(dirname "$0")/.."
source .ci/ccache.sh
source .ci/sundials4py.sh
W=build-wheel
read -r -a PYTHONS <<<"${WHEEL_PYTHONS:-3.11 3.12 3.13}"
SUITE_PYTHON=${SUITE_PYTHON:-3.12}
PIPQ=(-q --disable-pip-version-check)
export PIP_NO_INPUT=1

fail() { echo "wheel: $*" >&2; exit 1; }
part_start=$SECONDS
part() {  # ends the part before, names the next
  if [ -n "${part_name:-}" ]; then echo "wheel: $part_name took $((SECONDS - part_start)) s"; fi
  part_name=$1
  part_start=$SECONDS
  [ -z "$1" ] || echo "== wheel: $1"
}

# --- the interpreters ----------------------------------------------------------------------
pyenv_bin=$(command -v pyenv || true)
for c in "${PYENV_ROOT:-}/bin/pyenv" "${HOME:-/root}/.pyenv/bin/pyenv"; do
  if [ -z "$pyenv_bin" ] && [ -x "$c" ]; then pyenv_bin=$c; fi
done
[ -n "$pyenv_bin" ] || fail "pyenv was not found (not on PATH, nor in \$PYENV_ROOT/bin or" \
  "~/.pyenv/bin): the wheels are built and tested on pyenv's Python ${PYTHONS[*]}"
pyenv_root=$("$pyenv_bin" root)
python_for() {  # X.Y: the newest pyenv CPython X.Y.N (not a -dev or free-threaded build)
  local v=$1 name py
  name=$(find "$pyenv_root/versions" -mindepth 1 -maxdepth 1 -printf '%f\n' 2>/dev/null |
    grep -E "^${v//./\\.}\.[0-9]+$" | sort -V | tail -n 1 || true)
  py="$pyenv_root/versions/$name/bin/python$v"
  if [ -z "$name" ] || [ ! -x "$py" ]; then
    fail "no Python $v in $pyenv_root/versions (pyenv install $v)"
  fi
  [ "$("$py" -c 'import sys; print("%d.%d" % sys.version_info[:2])')" = "$v" ] ||
    fail "$py is not Python $v"
  echo "$py"
}
declare -A PY
for v in "${PYTHONS[@]}" "$SUITE_PYTHON"; do PY[$v]=$(python_for "$v"); done
# what the build requirements are, read from pyproject.toml (markers are pip's to evaluate)
build_requires() {
  "$1" -c 'import tomllib; print("\n".join(tomllib.load(open("pyproject.toml", "rb"))["build-system"]["requires"]))'
}

# a venv with the given requirements, made again only when they changed (the stamp)
venv_with() {  # python, venv dir, requirement...
  local py=$1 dir=$2
  shift 2
  local want
  want=$(printf '%s\n' "$py" "$@")
  if [ "$(cat "$dir/.requirements" 2>/dev/null || true)" != "$want" ]; then
    rm -rf "$dir"
    "$py" -m venv "$dir"
    "$dir/bin/pip" install "${PIPQ[@]}" "$@"
    printf '%s\n' "$want" >"$dir/.requirements"
  fi
}

# --- 1. the sdist ----------------------------------------------------------------------------
part "the sdist"
tools_py=${PY[${PYTHONS[0]}]}
# build (the frontend), scikit-build-core to make the sdist without an isolated environment,
# auditwheel and patchelf (which auditwheel runs)
venv_with "$tools_py" "$W/tools" "build>=1.2" "scikit-build-core>=0.10" "auditwheel>=6.8" patchelf
rm -rf "$W/sdist"
"$W/tools/bin/python" -m build --sdist --no-isolation --skip-dependency-check --outdir "$W/sdist" . >"$W/sdist.log" 2>&1 ||
  { cat "$W/sdist.log" >&2; fail "the sdist could not be made"; }
sdist=$(find "$W/sdist" -name 'crane3d-*.tar.gz')
[ -n "$sdist" ] || fail "no sdist in $W/sdist"
name=$(basename "$sdist" .tar.gz)
# every file of the sdist is one of the source tree's (tracked, or new and not ignored): no
# build directory, venv or cache travels in it
tar -tzf "$sdist" | sed -n "s|^$name/||p" | grep -v -e '/$' -e '^PKG-INFO$' | sort >"$W/sdist.files"
{ git ls-files --cached --others --exclude-standard; } | sort -u >"$W/tree.files"
extra=$(comm -23 "$W/sdist.files" "$W/tree.files")
[ -z "$extra" ] || fail "the sdist holds files that are not the source tree's: $(echo "$extra" | head -n 5)"
for f in pyproject.toml CMakeLists.txt cmake/crane3dSundials.cmake cmake/sundials_python_hooks.cpp \
  include/crane3d/model/crane.hpp bindings/module.cpp python/crane3d/__init__.py \
  python/crane3d/fmu/src/fmi2.cpp README.md; do
  grep -qxF "$f" "$W/sdist.files" || fail "the sdist lacks $f"
done
echo "wheel: $sdist, $(wc -l <"$W/sdist.files") files, $(du -k "$sdist" | cut -f1) KiB"
# unpacked again (and the wheels' builds started anew) only when the sdist changed: its
# files carry one fixed time stamp, which would hide a change from ninja
sum=$(sha256sum "$sdist" | cut -d' ' -f1)
src="$W/src/$name"
if [ "$(cat "$W/src/.sha256" 2>/dev/null || true)" != "$sum" ]; then
  rm -rf "$W/src" "$W"/py*/cmake
  mkdir -p "$W/src"
  tar -xzf "$sdist" -C "$W/src"
  echo "$sum" >"$W/src/.sha256"
fi

# --- 2. the wheels ----------------------------------------------------------------------------
declare -A WHEEL
for v in "${PYTHONS[@]}"; do
  part "Python $v: wheel"
  E="$W/py$v"
  mapfile -t reqs < <(build_requires "${PY[$v]}")
  venv_with "${PY[$v]}" "$E/build-env" "${reqs[@]}"
  args=()
  if "$E/build-env/bin/python" -c "import importlib.metadata as m; m.version('sundials4py')" 2>/dev/null; then
    sundials_dir=$("$E/build-env/bin/python" -c "import sysconfig; print(sysconfig.get_path('purelib'))")/lib64/cmake/sundials
  else
    # no sundials4py for this Python: the same libraries, unpacked, as SUNDIALS_DIR
    PIP="$W/tools/bin/pip" sundials4py_unpack
    sundials_dir=$SUNDIALS4PY_DIR
    args+=("-Ccmake.define.SUNDIALS_DIR=$sundials_dir")
  fi
  rm -rf "$E/raw" "$E/dist"
  start=$SECONDS
  "$E/build-env/bin/pip" wheel -v --disable-pip-version-check --no-build-isolation --no-deps -w "$E/raw" "$src" \
    "-Cbuild-dir=$PWD/$E/cmake" "${args[@]}" >"$E/build.log" 2>&1 ||
    { tail -n 60 "$E/build.log" >&2; fail "Python $v: the wheel did not build (log: $E/build.log)"; }
  build_s=$((SECONDS - start))
  # what the build says it took (the last configure's lines)
  said_sundials=$(grep -o 'crane3d: CVODES from .*' "$E/build.log" | tail -n 1)
  said_eigen=$(grep -o 'crane3d: Eigen .*' "$E/build.log" | tail -n 1)
  echo "$said_eigen"
  echo "$said_sundials"
  case "$said_sundials" in
  "crane3d: CVODES from the sundials4py wheel's SUNDIALS 7."*", static libraries, in $sundials_dir") ;;
  *) fail "Python $v: the build did not link the static SUNDIALS 7 of $sundials_dir (log: $E/build.log)" ;;
  esac
  case "$said_eigen" in
  "crane3d: Eigen 3."*" from $PWD/$E/build-env/"*"/cmeel.prefix/include/eigen3") ;;
  *) fail "Python $v: the build did not take Eigen from the cmeel-eigen requirement (log: $E/build.log)" ;;
  esac

  PATH="$PWD/$W/tools/bin:$PATH" "$W/tools/bin/auditwheel" repair -w "$E/dist" "$E"/raw/*.whl >"$E/repair.log" 2>&1 ||
    { cat "$E/repair.log" >&2; fail "Python $v: auditwheel repair failed"; }
  wheel=$(find "$E/dist" -name 'crane3d-*manylinux*.whl')
  [ -n "$wheel" ] || fail "Python $v: auditwheel wrote no manylinux wheel (log: $E/repair.log)"
  WHEEL[$v]=$wheel
  show=$("$W/tools/bin/auditwheel" show "$wheel")
  echo "$show" | tr '\n' ' ' | sed 's/  */ /g'
  echo
  if echo "$show" | grep -qi sundials; then fail "Python $v: auditwheel show names SUNDIALS: $show"; fi
  # the extension itself: what it loads and what it exports
  x=$(mktemp -d)
  python3 -m zipfile -e "$wheel" "$x"
  so=$(find "$x/crane3d" -maxdepth 1 -name '_core*.so')
  [ -n "$so" ] || fail "Python $v: no crane3d/_core*.so in $wheel"
  ! ldd "$so" | grep -i -e sundials -e 'not found' ||
    fail "Python $v: the extension needs a shared SUNDIALS or a missing library"
  needed=$(readelf -d "$so" | sed -n 's/.*(NEEDED).*\[\(.*\)\]/\1/p' | tr '\n' ' ')
  exported=$(nm -D --defined-only "$so" | awk '{print $3}' | grep -v '^PyInit_' | grep -ci -e sundials -e '^SUN' -e '^CVode' -e '^N_V' || true)
  [ "$exported" = 0 ] || fail "Python $v: the extension exports $exported SUNDIALS symbols"
  [ -f "$x/crane3d/include/eigen3/Eigen/Core" ] || fail "Python $v: the wheel has no Eigen headers"
  rm -rf "$x"
  echo "wheel: $(basename "$wheel"): $(du -k "$wheel" | cut -f1) KiB, built in ${build_s} s; the extension needs: $needed"
done

# --- 3. the wheels in new venvs, no development package in sight ------------------------------
# Runs a command in a mount namespace where the system's Eigen and SUNDIALS development files
# (headers, CMake packages, pkg-config files, unversioned libraries) are covered, as on a
# machine without them. Where namespaces are not allowed, it says so and runs the command as
# it is (the checks of where Eigen and the extension come from still hold).
hidden=()
while read -r f; do
  case "$f" in
  /usr/include/*/* | /usr/lib/*.so | /usr/lib/*/cmake/* | /usr/share/eigen3/* | */pkgconfig/*) hidden+=("$f") ;;
  esac
done < <(dpkg -L libeigen3-dev libsundials-dev 2>/dev/null | sort -u)
bare() {
  if [ "${CRANE3D_BARE_INSIDE:-}" = 1 ]; then "$@"; return; fi
  if unshare -m --propagation private true 2>/dev/null; then
    # directories first under an empty tmpfs, then files that stay visible under /dev/null
    unshare -m --propagation private env CRANE3D_BARE_INSIDE=1 bash -c '
      for f in /usr/include/eigen3 /usr/include/sundials /usr/include/cvodes /usr/include/cvode \
               /usr/include/nvector /usr/include/sunmatrix /usr/include/sunlinsol \
               /usr/share/eigen3 /usr/lib/x86_64-linux-gnu/cmake/sundials; do
        if [ -d "$f" ]; then mount -t tmpfs none "$f"; fi
      done
      while read -r f; do
        if [ -f "$f" ] && [ ! -L "$f" ]; then mount --bind /dev/null "$f"; fi
        if [ -L "$f" ] && [ -e "$f" ]; then mount --bind /dev/null "$(readlink -f "$f")" 2>/dev/null || true; fi
      done <<<"$HIDDEN"
      if [ -e /usr/include/eigen3/Eigen/Core ]; then echo "wheel: Eigen is still visible" >&2; exit 1; fi
      exec "$@"' bash "$@"
  else
    echo "wheel: no mount namespace here; running with the development files visible" >&2
    "$@"
  fi
}
export HIDDEN
HIDDEN=$(printf '%s\n' "${hidden[@]}")
# One Python's check, its output in $E/venv.log. The three run side by side: most of their
# time is pip unpacking NumPy, SciPy and Matplotlib, and the compiler building the FMU.
check_venv() {
  local v=$1 E="$W/py$1" venv start=$SECONDS
  rm -rf "$E/venv" "$E/run"
  "${PY[$v]}" -m venv "$E/venv"
  # --no-compile: the modules are compiled when first imported instead, only those used
  "$E/venv/bin/pip" install "${PIPQ[@]}" --no-compile "${WHEEL[$v]}[fmu]"
  echo "wheel: Python $v: installed with its dependencies and fmpy in $((SECONDS - start)) s"
  mkdir -p "$E/run"
  venv=$(cd "$E/venv" && pwd)
  cd "$E/run"
  export PATH="$venv/bin:$PATH"
  bare python - "$venv" <<'PY'
import sys
from pathlib import Path

import crane3d
import crane3d._core
import crane3d.fmu

venv = Path(sys.argv[1])
for what, path in [
    ("crane3d", crane3d.__file__),
    ("crane3d._core", crane3d._core.__file__),
    ("Eigen for the FMU", crane3d.fmu.eigen_include_dir()),
    ("crane3d headers for the FMU", crane3d.fmu.crane3d_include_dir()),
]:
    if venv not in Path(path).resolve().parents:
        sys.exit(f"wheel: {what} comes from {path}, not from the venv {venv}")
print(f"wheel: crane3d {crane3d.__version__} from {Path(crane3d.__file__).parent}")
PY
  bare python ../../../tests/python/readme_examples.py >readme.log
  tail -n 1 readme.log
  bare crane3d --help >/dev/null
  bare crane3d simulate --method bdf --T 2 --N 20 --samples 41 --no-plot --out sim >simulate.log
  [ "$(wc -l <sim/trajectory.csv)" = 42 ] || { echo "crane3d simulate wrote no 41-row trajectory" >&2; return 1; }
  bare crane3d fmu --out crane.fmu --quiet
  bare python - <<'PY'
import fmpy
import numpy as np

import crane3d

u = np.array([(0.0, 10.0, 0.0)], dtype=[("time", float), ("u_x", float), ("u_y", float)])
r = fmpy.simulate_fmu("crane.fmu", stop_time=2.0, output=["x_M", "alpha_x"], input=u)
# the same move by the module (the FMU steps with DOP853 at rtol 1e-8 too)
ref = crane3d.simulate(crane3d.Crane(), np.zeros(8), [0.0, 2.0], [[10.0, 0.0]], method="dop853")
got, want = (r["x_M"][-1], r["alpha_x"][-1]), (ref.x[-1, 0], ref.x[-1, 2])
assert np.allclose(got, want, rtol=1e-5, atol=1e-7), (got, want)
print(f"wheel: the FMU ran in fmpy: x_M(2 s) = {got[0]:.6f} m, as the module computes it")
PY
  echo "wheel: Python $v: the installed wheel's checks took $((SECONDS - start)) s"
}
part "Python ${PYTHONS[*]}: the wheels in new venvs (side by side)"
declare -A JOB
for v in "${PYTHONS[@]}"; do
  (check_venv "$v") >"$W/py$v/venv.log" 2>&1 &
  JOB[$v]=$!
done
failed=()
for v in "${PYTHONS[@]}"; do
  wait "${JOB[$v]}" || failed+=("$v")
  cat "$W/py$v/venv.log"
done
[ ${#failed[@]} = 0 ] || fail "Python ${failed[*]}: the installed wheel failed (logs: $W/py*/venv.log)"

# --- 4. the Python suite against a SUNDIALS 7 wheel --------------------------------------------
if [ -n "${WHEEL[$SUITE_PYTHON]:-}" ]; then
  part "Python $SUITE_PYTHON: the Python test suite against the wheel (SUNDIALS 7)"
  E="$W/py$SUITE_PYTHON"
  # the extras the suite tests, as setup.sh installs them into .venv
  "$E/venv/bin/pip" install "${PIPQ[@]}" pytest pytest-xdist hypothesis pillow "casadi>=3.6" "control>=0.10" \
    "distributed>=2024.1" "gymnasium>=1.0"
  venv=$(cd "$E/venv" && pwd)
  PATH="$venv/bin:$PATH" "$venv/bin/python" -m pytest -q -p no:cacheprovider -n 2 tests/python
fi
part ""
echo "wheel: ${PYTHONS[*]} built, repaired, installed and tested"
