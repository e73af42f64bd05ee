"""Planning a transfer: the baselines, the nominal and the robust optimum, their evaluation
over many cranes, the shortest transfer time, and the studies that compare them.

Built bottom-up: each module imports only the ones before it in LAYERS (a test parses every
module and holds it to that), so there is no import circle and any layer can be read,
tested and replaced with only what is below it in view.
"""

from .evaluation import (
    ExecutorResultError,
    MonteCarloResult,
    RobustnessReport,
    SensitivityCurve,
    evaluate_plan,
    monte_carlo,
    sensitivity_curve,
)
from .minimum_time import MinimumTimeResult, minimum_time_transfer, shortest_shaped_transfer
from .optimal import optimal_transfer
from .planner import compare_transfers, optimize_transfer
from .result import TransferComparison, TransferResult, measure_transfer
from .robust import robust_plan, robust_transfer
from .scenarios import ScenarioSet, evaluation_grid, scenario_set
from .settings import (
    PlanningSettingError,
    TransferInfeasibleError,
    UncertaintyError,
    default_u_max,
)
from .shaping import EI_VIBRATION, baseline_transfer
from .studies import (
    MinimumTimeStudy,
    RobustComparison,
    minimum_time_study,
    robust_comparison,
)

# Lowest first: a module may import only those before it.
LAYERS = (
    "settings",
    "result",
    "shaping",
    "scenarios",
    "lsq",
    "optimal",
    "robust",
    "evaluation",
    "planner",
    "minimum_time",
    "studies",
)

__all__ = [
    "EI_VIBRATION",
    "ExecutorResultError",
    "LAYERS",
    "MinimumTimeResult",
    "MinimumTimeStudy",
    "MonteCarloResult",
    "PlanningSettingError",
    "RobustComparison",
    "RobustnessReport",
    "ScenarioSet",
    "SensitivityCurve",
    "TransferComparison",
    "TransferInfeasibleError",
    "TransferResult",
    "UncertaintyError",
    "baseline_transfer",
    "compare_transfers",
    "default_u_max",
    "evaluate_plan",
    "evaluation_grid",
    "measure_transfer",
    "minimum_time_study",
    "minimum_time_transfer",
    "monte_carlo",
    "optimal_transfer",
    "optimize_transfer",
    "robust_comparison",
    "robust_plan",
    "robust_transfer",
    "scenario_set",
    "sensitivity_curve",
    "shortest_shaped_transfer",
]
