#!/usr/bin/env bash
# The type stub python/crane3d/_core.pyi, generated from the built module by
# pybind11-stubgen (version pinned in setup.sh, so the output is reproducible).
#   bash .ci/stubs.sh          regenerate it
#   bash .ci/stubs.sh --check  fail if the committed stub is not what the module gives
set -euo pipefail
cd "$(dirname "$0")/.."
out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT
.venv/bin/pybind11-stubgen crane3d._core -o "$out" --exit-code >/dev/null
if [ "${1:-}" = "--check" ]; then
  if ! diff -u python/crane3d/_core.pyi "$out/crane3d/_core.pyi"; then
    echo "stubs: python/crane3d/_core.pyi is out of date; run bash .ci/stubs.sh" >&2
    exit 1
  fi
else
  cp "$out/crane3d/_core.pyi" python/crane3d/_core.pyi
fi
