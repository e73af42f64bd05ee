#!/usr/bin/env bash
# The main job on built-in defaults: set up, then the anti-sway transfer of the lab crane
# from (0, 0) to (1.0, 0.5) m in 5 s: the optimum next to bang-coast-bang and ZV/ZVD input
# shaping. Prints the table, writes crane3d-out/transfer/transfer.png and transfer.gif.
# Arguments are passed to `crane3d transfer` (see `crane3d transfer --help`).
set -euo pipefail
cd "$(dirname "$0")/.."
bash .ci/setup.sh
.venv/bin/crane3d transfer "$@"
