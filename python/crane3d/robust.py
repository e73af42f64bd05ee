"""Planning and evaluation over what is not known about the crane.

The names of this module, kept where they always were; the code is in crane3d.planning
(scenarios: the sets of cranes; robust: the plan over a set; evaluation: a plan over a
grid, a sensitivity curve or Monte Carlo samples; minimum_time: the shortest transfer
time that meets a tolerance).
"""

from .planning.evaluation import (
    ExecutorResultError,
    MonteCarloResult,
    RobustnessReport,
    SensitivityCurve,
    evaluate_plan,
    monte_carlo,
    sensitivity_curve,
)
from .planning.lsq import _EnsembleLSQ as _EnsembleLSQ
from .planning.minimum_time import (
    MinimumTimeResult,
    minimum_time_transfer,
    shortest_shaped_transfer,
)
from .planning.minimum_time import _bisect as _bisect
from .planning.robust import robust_plan as robust_plan
from .planning.scenarios import ScenarioSet, evaluation_grid, scenario_set
from .planning.settings import PlanningSettingError, UncertaintyError
from .planning.settings import _check_count as _check_count

__all__ = [
    "ScenarioSet",
    "scenario_set",
    "evaluation_grid",
    "RobustnessReport",
    "evaluate_plan",
    "SensitivityCurve",
    "sensitivity_curve",
    "MonteCarloResult",
    "monte_carlo",
    "MinimumTimeResult",
    "minimum_time_transfer",
    "shortest_shaped_transfer",
    "UncertaintyError",
    "PlanningSettingError",
    "ExecutorResultError",
]
