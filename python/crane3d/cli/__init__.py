"""crane3d command line: simulate the crane, optimise its moves, identify its parameters.

Every input is checked before anything is computed; a user error is one line on stderr
(``crane3d: error: ...``) with exit code 2, a failure during the run (solver, domain)
exit code 1. Outputs are written to temporary files next to their destination and moved
into place only when the whole run has succeeded.

One module per command (simulate, transfer, identify, fmu: each its command function and
its part of the parser); args holds what they share; app the parser and main.
"""

from .app import build_parser, main
from .args import RunError, UsageError
from .transfer import ANIMATION_DPI, ANIMATION_FPS

__all__ = ["main", "build_parser", "UsageError", "RunError", "ANIMATION_DPI", "ANIMATION_FPS"]
