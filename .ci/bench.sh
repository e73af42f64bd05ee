#!/usr/bin/env bash
# The benchmark suite: set up, build (Release), add the optional CasADi extra, run.
# --quick: about a minute, README untouched. Results in results/.
set -euo pipefail
cd "$(dirname "$0")/.."
bash .ci/build.sh >/dev/null
bash .ci/setup.sh
.venv/bin/python -c "import casadi" 2>/dev/null ||
  .venv/bin/pip install -q --disable-pip-version-check "casadi>=3.6" ||
  echo "bench: CasADi could not be installed; its rows will say skipped"
exec .venv/bin/python bench/run.py "$@"
