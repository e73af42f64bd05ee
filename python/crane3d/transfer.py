"""Anti-sway transfer: move the load from A to B in a set time and leave it hanging still.

The names of this module, kept where they always were; the code is in crane3d.planning
(planner: optimize_transfer and compare_transfers; optimal: the nominal optimum, SQP then
Gauss-Newton on the terminal state's sensitivities; shaping: the bang-coast-bang and
input-shaped baselines; result: TransferResult and the measurement on the full model).
"""

from .planning.planner import compare_transfers, optimize_transfer
from .planning.result import OPTIMAL as OPTIMAL
from .planning.result import TransferComparison, TransferResult, measure_transfer
from .planning.settings import TransferInfeasibleError, default_u_max
from .planning.shaping import EI_VIBRATION as EI_VIBRATION
from .planning.shaping import _shaper as _shaper
from .planning.shaping import baseline_transfer

__all__ = [
    "TransferInfeasibleError",
    "TransferResult",
    "TransferComparison",
    "optimize_transfer",
    "baseline_transfer",
    "compare_transfers",
    "measure_transfer",
    "default_u_max",
]
