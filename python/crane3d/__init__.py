"""crane3d: the fast, verified dynamics core for 3D overhead (gantry) cranes.

The model (state equations, analytic Jacobians, adjoint) and its integration (CVODES, and
the explicit Runge-Kutta methods with their discrete adjoint) are C++ (include/crane3d/);
this package is their NumPy interface, with the planners, the controllers, identification
and the bridges on top.

    >>> import crane3d
    >>> crane = crane3d.Crane()                       # lab crane
    >>> crane.rhs([0, 0, 0.1, 0, 0, 0, 0, 0], [5, 0]).shape
    (8,)
"""

# the modules the planners lived in before crane3d.planning, as attributes too
from . import robust as robust
from . import transfer as transfer
from ._core import (
    Crane,
    FrozenParams,
    Params,
    SolverOptions,
    __version__,
    get_num_threads,
    sensor_from_state,
    sensor_jacobian,
    set_num_threads,
    state_from_sensor,
)
from .closed_loop import ClosedLoopResult, simulate_closed_loop
from .ekf import Ekf
from .errors import (
    ControllerError,
    ControllerSettingError,
    DomainError,
    IntegrationDomainError,
    InvalidMeasurementError,
    ParameterError,
    SolverError,
)
from .gradcheck import GradientCheck, check_gradient
from .identify import (
    IdentifiabilityError,
    IdentificationError,
    IdentificationResult,
    InsufficientDataError,
    RunLog,
    RunLogError,
    excitation,
    identify,
    load_run_log,
    simulate_run_log,
)
from .integrate import (
    GradientResult,
    QuadraticCost,
    Scenario,
    SimulationResult,
    cost_gradient,
    evaluate_cost,
    simulate,
    solver_options,
    transfer_scenario,
)
from .mpc import MPC, MPCStats
from .names import INPUT_NAMES, SENSOR_NAMES, STATE_NAMES
from .planning import (
    ExecutorResultError,
    MinimumTimeResult,
    MonteCarloResult,
    PlanningSettingError,
    RobustnessReport,
    ScenarioSet,
    SensitivityCurve,
    TransferComparison,
    TransferInfeasibleError,
    TransferResult,
    UncertaintyError,
    baseline_transfer,
    compare_transfers,
    evaluate_plan,
    evaluation_grid,
    measure_transfer,
    minimum_time_transfer,
    monte_carlo,
    optimize_transfer,
    scenario_set,
    sensitivity_curve,
    shortest_shaped_transfer,
)
from .scipy_interface import ivp_functions, piecewise_constant


def __getattr__(name: str):
    # the names crane3d.identify had before "run log" (Measurements, ...): they warn
    from .identify import _DEPRECATED, _renamed

    if name in _DEPRECATED:
        return _renamed(name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = [
    "__version__",
    "STATE_NAMES",
    "INPUT_NAMES",
    "SENSOR_NAMES",
    "Crane",
    "FrozenParams",
    "Params",
    "get_num_threads",
    "set_num_threads",
    "SolverOptions",
    "sensor_from_state",
    "sensor_jacobian",
    "state_from_sensor",
    "DomainError",
    "IntegrationDomainError",
    "ParameterError",
    "SolverError",
    "GradientCheck",
    "check_gradient",
    "GradientResult",
    "QuadraticCost",
    "Scenario",
    "SimulationResult",
    "cost_gradient",
    "evaluate_cost",
    "simulate",
    "solver_options",
    "transfer_scenario",
    "IdentifiabilityError",
    "IdentificationError",
    "IdentificationResult",
    "InsufficientDataError",
    "RunLogError",
    "RunLog",
    "excitation",
    "identify",
    "load_run_log",
    "simulate_run_log",
    "ivp_functions",
    "piecewise_constant",
    "TransferComparison",
    "TransferInfeasibleError",
    "TransferResult",
    "baseline_transfer",
    "compare_transfers",
    "optimize_transfer",
    "measure_transfer",
    "MinimumTimeResult",
    "MonteCarloResult",
    "RobustnessReport",
    "ScenarioSet",
    "SensitivityCurve",
    "UncertaintyError",
    "PlanningSettingError",
    "ExecutorResultError",
    "evaluate_plan",
    "evaluation_grid",
    "minimum_time_transfer",
    "monte_carlo",
    "scenario_set",
    "sensitivity_curve",
    "shortest_shaped_transfer",
    "MPC",
    "MPCStats",
    "Ekf",
    "ControllerSettingError",
    "InvalidMeasurementError",
    "ClosedLoopResult",
    "ControllerError",
    "simulate_closed_loop",
]
