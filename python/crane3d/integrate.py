"""Simulation, costs and adjoint gradients over piecewise-constant controls.

Thin NumPy front end of the C++ integration layer (include/crane3d/sim/integrate.hpp: CVODES'
BDF and Adams, and the explicit DOP853 and DOPRI5 with their discrete adjoint): inputs are
checked and converted here, everything numerical happens in C++ with the GIL released.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from . import _core
from ._core import Crane, SolverOptions

__all__ = [
    "QuadraticCost",
    "SimulationResult",
    "GradientResult",
    "simulate",
    "evaluate_cost",
    "cost_gradient",
    "solver_options",
    "Scenario",
    "transfer_scenario",
]

_OPTION_NAMES = (
    "atol_state",
    "max_steps",
    "carry_step",
    "h_init",
    "h_max",
    "restart_factor",
    "stability_bound",
    "horizontal_margin",
    "memory_limit",
    "checkpoint_steps",
    "param_gradient",
    "fixed_kernels",
)


def _real(a, name: str) -> np.ndarray:
    arr = np.asarray(a)
    if arr.dtype.kind not in "biuf":
        raise TypeError(f"{name} must hold real numbers, got dtype {arr.dtype}")
    return np.asarray(arr, dtype=np.float64, order="C")


def _shaped(a, name: str, shape: tuple) -> np.ndarray:
    arr = _real(a, name)
    if arr.shape != shape:
        raise ValueError(f"{name} must have shape {shape}, got {arr.shape}")
    return arr


def _matrix(a, n: int, name: str) -> np.ndarray:
    """(n, n), or (n,) for a diagonal, or a scalar times the identity."""
    arr = _real(a, name)
    if arr.ndim == 0:
        return float(arr) * np.eye(n)
    if arr.shape == (n,):
        return np.diag(arr)
    if arr.shape != (n, n):
        raise ValueError(f"{name} must be a scalar, shape ({n},) or ({n}, {n}); got {arr.shape}")
    return arr


class QuadraticCost(_core.QuadraticCost):
    """Quadratic tracking cost J = (x(T) - r_f)' Qf (x(T) - r_f) + int (x - r)' Q (x - r)
    + u' R u dt.

    Q, Qf: (8, 8), a diagonal (8,) or a scalar; R: (2, 2), (2,) or a scalar. x_ref: one
    state (8,), one per control interval (N, 8), or per interval plus the terminal one
    (N + 1, 8).
    """

    def __init__(self, Q, R, Qf, x_ref):
        ref = _real(x_ref, "x_ref")
        if ref.ndim == 1:
            ref = ref.reshape(1, -1)
        if ref.ndim != 2 or ref.shape[1] != 8:
            raise ValueError(f"x_ref must have shape (8,) or (n, 8), got {np.shape(x_ref)}")
        super().__init__(_matrix(Q, 8, "Q"), _matrix(R, 2, "R"), _matrix(Qf, 8, "Qf"), ref)

    def __repr__(self) -> str:
        return f"QuadraticCost(Q={self.Q!r}, R={self.R!r}, Qf={self.Qf!r}, x_ref={self.x_ref!r})"


def solver_options(method: str = "bdf", rtol: float = 1e-8, atol: float = 1e-10, **options):
    """A SolverOptions from keyword arguments (see SolverOptions for the names)."""
    o = SolverOptions()
    o.method = method
    o.rtol = float(rtol)
    o.atol = float(atol)
    for key, value in options.items():
        if key not in _OPTION_NAMES:
            raise TypeError(f"unknown solver option '{key}'; known: {', '.join(_OPTION_NAMES)}")
        if key == "atol_state" and value is not None:
            value = _shaped(value, "atol_state", (8,))
        setattr(o, key, value)
    return o


def _problem(x0, t_grid, U):
    t = _real(t_grid, "t_grid")
    if t.ndim != 1:
        raise ValueError(f"t_grid must be one-dimensional, got shape {t.shape}")
    u = _real(U, "U")
    if u.ndim != 2 or u.shape[1] != 2:
        raise ValueError(f"U must have shape (N, 2), got {u.shape}")
    return _shaped(x0, "x0", (8,)), t, u


@dataclass
class SimulationResult:
    """t: grid (N + 1,); x: states at the grid (N + 1, 8); t_eval, x_eval: dense output;
    stats: solver statistics (steps, rhs_evals, jac_evals, ...)."""

    t: np.ndarray
    x: np.ndarray
    t_eval: np.ndarray
    x_eval: np.ndarray
    U: np.ndarray
    stats: dict = field(default_factory=dict)


def simulate(
    crane: Crane,
    x0,
    t_grid,
    U,
    t_eval=None,
    method: str = "bdf",
    rtol: float = 1e-8,
    atol: float = 1e-10,
    **options,
) -> SimulationResult:
    """Integrate x' = F(x, u) from x0 over t_grid (N + 1 points) with U (N, 2) held
    constant on each interval; t_eval (non-decreasing, inside the grid) adds dense output.

    method defaults to "bdf" (CVODES), the robust choice; the CLI's ``crane3d simulate``,
    ``identify``, ``simulate_run_log`` and ``optimize_transfer`` default to "dop853",
    several times faster on the lab crane (docs/integration.md says which to pick).

    Raises ValueError for bad grids, controls or options, DomainError for an x0 outside
    the domain, IntegrationDomainError when the state leaves it, SolverError when the
    integrator fails."""
    x0, t, u = _problem(x0, t_grid, U)
    te = np.empty(0) if t_eval is None else _real(t_eval, "t_eval").ravel()
    o = solver_options(method, rtol, atol, **options)
    x, x_eval, stats = _core.simulate(crane, x0, t, u, te, o)
    return SimulationResult(t=t, x=x, t_eval=te, x_eval=x_eval, U=u, stats=stats)


def evaluate_cost(
    crane: Crane,
    x0,
    t_grid,
    U,
    cost: QuadraticCost,
    method: str = "bdf",
    rtol: float = 1e-8,
    atol: float = 1e-10,
    **options,
) -> float:
    """J alone (one forward pass)."""
    x0, t, u = _problem(x0, t_grid, U)
    J, _, _ = _core.evaluate_cost(
        crane, x0, t, u, cost, solver_options(method, rtol, atol, **options)
    )
    return J


@dataclass
class GradientResult:
    """J and its gradient: dJ_dU (N, 2), dJ_dx0 (8,), dJ_dp (dict by parameter name);
    x: states at the grid; stats: {'forward': ..., 'backward': ...}."""

    J: float
    dJ_dU: np.ndarray
    dJ_dx0: np.ndarray
    dJ_dp: dict
    x: np.ndarray
    stats: dict = field(default_factory=dict)


def cost_gradient(
    crane: Crane,
    x0,
    t_grid,
    U,
    cost: QuadraticCost,
    method: str = "bdf",
    rtol: float = 1e-8,
    atol: float = 1e-10,
    **options,
) -> GradientResult:
    """J and dJ/dU, dJ/dx0, dJ/dp by the adjoint of `method` (one forward, one backward
    pass): CVODES' continuous adjoint for bdf / adams, the discrete adjoint of the scheme
    (exact for the computed J) for dop853 / dopri5."""
    x0, t, u = _problem(x0, t_grid, U)
    o = solver_options(method, rtol, atol, **options)
    J, dU, dx0, dp, x, fwd, bwd = _core.cost_gradient(crane, x0, t, u, cost, o)
    return GradientResult(
        J=J,
        dJ_dU=dU,
        dJ_dx0=dx0,
        dJ_dp=dict(zip(Crane.param_names, dp.tolist())),
        x=x,
        stats={"forward": fwd, "backward": bwd},
    )


@dataclass
class Scenario:
    """A complete problem: crane parameters, x0, grid, controls, cost, solver options."""

    params: _core.Params
    x0: np.ndarray
    t_grid: np.ndarray
    U: np.ndarray
    cost: QuadraticCost
    rtol: float
    atol: float

    @property
    def crane(self) -> Crane:
        return Crane(self.params)


def transfer_scenario(N: int = 100, T: float = 5.0) -> Scenario:
    """The 'transfer' benchmark scenario (crane3d/scenarios.hpp): lab crane, T = 5 s,
    N = 100 intervals, U_k = [12 sin(2 pi k/N) + 4, 8 cos(2 pi k/N)] N, x_ref = (1, 0.5)."""
    p, x0, t, U, c, o = _core.transfer_scenario(N, T)
    cost = QuadraticCost(c.Q, c.R, c.Qf, c.x_ref)
    return Scenario(params=p, x0=x0, t_grid=t, U=U, cost=cost, rtol=o.rtol, atol=o.atol)
