"""A planned transfer measured on the full model: TransferResult and the measurement every
planner and every baseline ends with (a simulation over [0, T], then a free settling
window after T)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .._core import Crane
from ..errors import DomainError, SolverError
from ..integrate import SimulationResult, simulate
from .settings import TransferInfeasibleError, _check_settings

# the name of the optimum in results and comparisons
OPTIMAL = "optimal (SQP)"


@dataclass
class TransferResult:
    """One transfer, measured on the full model.

    U: (N, 2) controls on t_grid; run: the simulation over [0, T] with dense output;
    settle: the free motion (u = 0) after T; final_error: |cart position(T) - target| [m];
    residual_sway: max rope angle from the vertical during the settling window [deg];
    max_sway: the same over the whole move [deg]; J: the optimiser's cost (None for
    baselines) and J_initial (its value at the starting controls); iterations,
    function_evals, wall_time [s]; message: the optimiser's or the baseline's note;
    params: the crane it was measured on (Params.to_dict()). A robust plan also has
    scenarios (the ScenarioSet it was optimised over), scenario_J (each one's terminal
    cost) and rejected_trials (trial points at which a scenario's run failed)."""

    method: str
    t_grid: np.ndarray
    U: np.ndarray
    run: SimulationResult
    settle: SimulationResult
    final_error: float
    residual_sway: float
    max_sway: float
    J: float | None = None
    J_initial: float | None = None
    iterations: int = 0
    function_evals: int = 0
    wall_time: float = 0.0
    message: str = ""
    target: np.ndarray = field(default_factory=lambda: np.zeros(2))
    params: dict | None = None
    scenarios: object = None
    scenario_J: np.ndarray | None = None
    rejected_trials: int = 0

    def __repr__(self) -> str:
        # the generated repr prints every array and both simulations: tens of kilobytes
        T = float(self.t_grid[-1] - self.t_grid[0]) if len(self.t_grid) else 0.0
        u = float(np.abs(self.U).max()) if np.size(self.U) else 0.0
        robust = f", {len(self.scenarios)} scenarios" if self.scenarios is not None else ""
        return (
            f"<TransferResult {self.method!r}: N = {len(self.U)} over T = {T:g} s, "
            f"final_error {self.final_error:.3g} m, residual_sway {self.residual_sway:.3g} deg, "
            f"max_sway {self.max_sway:.3g} deg, max |u| {u:.3g}, "
            f"{self.iterations} iterations, {self.wall_time:.2f} s{robust}>"
        )


@dataclass
class TransferComparison:
    """The optimum next to the baselines, same T and force bound."""

    results: dict

    def __repr__(self) -> str:
        names = ", ".join(repr(k) for k in self.results)
        return f"<TransferComparison of {len(self.results)} transfers: {names}; .table()>"

    def table(self) -> str:
        head = (
            f"{'method':<22} {'final error [mm]':>16} {'residual sway [deg]':>20} "
            f"{'max sway [deg]':>15} {'max |u|':>8} {'iters':>6} {'time [s]':>9}"
        )
        lines = [head, "-" * len(head)]
        for r in self.results.values():
            lines.append(
                f"{r.method:<22} {1000 * r.final_error:>16.3g} {r.residual_sway:>20.3g} "
                f"{r.max_sway:>15.3g} {np.abs(r.U).max():>8.3g} {r.iterations:>6d} "
                f"{r.wall_time:>9.2f}"
            )
        return "\n".join(lines)


def _rope_angle_deg(crane: Crane, x: np.ndarray) -> np.ndarray:
    """The rope's angle from the vertical: sin(alpha) = horizontal load offset / l, the
    offset from the model's payload position (precise near 0, unlike arccos of the depth)."""
    offset = crane.payload_position(x)[:, :2] - x[:, :2]
    s = np.hypot(offset[:, 0], offset[:, 1]) / crane.params.rope_length
    return np.degrees(np.arcsin(np.clip(s, 0.0, 1.0)))


def _check_request(crane: Crane, start, target, T: float, N: int, u_max: np.ndarray):
    start = np.asarray(start, dtype=float)
    target = np.asarray(target, dtype=float)
    if start.shape != (2,) or target.shape != (2,) or not np.all(np.isfinite([start, target])):
        raise TransferInfeasibleError("start and target must be finite (x, y) pairs in metres")
    # Reachability: the distance covered from rest with the full bound along each axis
    # (the other axis idle) over T, simulated on the full model, bounds what any
    # admissible control can do.
    d = target - start
    for axis in range(2):
        if d[axis] == 0:
            continue
        U = np.zeros((1, 2))
        U[0, axis] = np.sign(d[axis]) * u_max[axis]
        x0 = np.zeros(8)
        try:
            r = simulate(crane, x0, [0.0, T], U)
        except (DomainError, SolverError) as e:
            raise TransferInfeasibleError(
                f"u_max = {u_max[axis]:g} along {'xy'[axis]} is beyond the model: full force "
                f"drives the crane out of the model's domain within T = {T:g} s ({e})"
            ) from e
        reach = abs(r.x[-1, axis])
        if abs(d[axis]) > reach:
            name = "xy"[axis]
            raise TransferInfeasibleError(
                f"a move of {abs(d[axis]):.3g} m along {name} in T = {T:g} s is not possible "
                f"with |u_{name}| <= {u_max[axis]:g}: full force reaches {reach:.3g} m; "
                f"raise T or u_max"
            )
    return start, target


def _measure(crane, method, start, target, t_grid, U, settle: float, **info) -> TransferResult:
    T = t_grid[-1]
    x0 = np.zeros(8)
    x0[:2] = start
    per = max(4, int(np.ceil(400 / len(U))))
    te = np.linspace(0.0, T, len(U) * per + 1)
    run = simulate(crane, x0, t_grid, U, t_eval=te)
    n_settle = max(1, int(np.ceil(settle / 0.1)))
    ts = np.linspace(T, T + settle, n_settle + 1)
    free = simulate(
        crane,
        run.x[-1],
        ts,
        np.zeros((n_settle, 2)),
        t_eval=np.linspace(T, T + settle, 20 * n_settle + 1),
    )
    return TransferResult(
        method=method,
        t_grid=np.asarray(t_grid, dtype=float),
        U=U,
        run=run,
        settle=free,
        final_error=float(np.hypot(*(run.x[-1, :2] - target))),
        residual_sway=float(_rope_angle_deg(crane, free.x_eval).max()),
        max_sway=float(
            max(_rope_angle_deg(crane, run.x_eval).max(), _rope_angle_deg(crane, free.x_eval).max())
        ),
        target=np.asarray(target, dtype=float),
        params=crane.params.to_dict(),
        **info,
    )


def measure_transfer(crane: Crane, plan: TransferResult, settle: float | None = None):
    """The same controls (plan.t_grid, plan.U) run on another crane: final error,
    residual and maximum sway as that crane would show them (e.g. a plan made on the
    nominal model, executed on the identified one)."""
    if not isinstance(plan, TransferResult):
        raise TypeError(f"plan must be a TransferResult, got {type(plan).__name__}")
    start = plan.run.x[0, :2]
    settle = float(plan.settle.t[-1] - plan.settle.t[0]) if settle is None else float(settle)
    _check_settings(plan.t_grid[-1], len(plan.U), settle)
    return _measure(crane, plan.method, start, plan.target, plan.t_grid, plan.U, settle)
