"""Anti-sway transfer: move the load from A to B in a set time and leave it hanging still.

optimize_transfer minimises a terminal-state cost over bounded piecewise-constant
controls by SQP and Gauss-Newton on its residuals (SciPy's SLSQP and least_squares, the
terminal state's sensitivities from one forward run). The baselines
are what industry does without a model: a rest-to-rest bang-coast-bang move, unshaped or
convolved with a ZV / ZVD input shaper tuned to the pendulum frequency sqrt(g / l), turned
into forces by feedforward of the cart's own dynamics. Every number a result reports is
measured by simulating the full model, including a free-motion settling window after T.
"""

from __future__ import annotations

import math
import sys
import time
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import least_squares, minimize

from ._core import Crane
from .errors import DomainError, SolverError
from .integrate import SimulationResult, simulate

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


# the name of the optimum in results and comparisons
OPTIMAL = "optimal (SQP)"


class TransferInfeasibleError(ValueError):
    """The requested transfer cannot be met: bad bounds, or a target that no admissible
    control reaches in time T."""


def default_u_max(crane: Crane) -> float:
    """30 N for force inputs; 1.0 for normalised actuator signals."""
    return 1.0 if crane.params.actuator else 30.0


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


def _bounds(crane: Crane, u_max) -> np.ndarray:
    b = default_u_max(crane) if u_max is None else u_max
    b = np.broadcast_to(np.asarray(b, dtype=float), (2,)).copy()
    if not np.all(np.isfinite(b)) or np.any(b <= 0):
        raise TransferInfeasibleError(f"u_max must be finite and > 0 per axis, got {u_max!r}")
    return b


def _is_real(v) -> bool:
    return isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, bool)


def _check_settings(T, N, settle) -> None:
    """The scalar arguments, before any work is done (a bad settle would otherwise surface
    only after the optimisation)."""
    for name, v, unit in (("T", T, " [s]"), ("settle", settle, " [s]")):
        if not _is_real(v):
            raise TypeError(f"{name} must be a real number{unit}, got {type(v).__name__}")
        if not (np.isfinite(v) and v > 0):
            raise TransferInfeasibleError(f"{name} must be finite and > 0{unit}, got {v!r}")
    if not isinstance(N, (int, np.integer)) or isinstance(N, bool):
        raise TypeError(f"N must be an integer >= 2, got {type(N).__name__}")
    if N < 2:
        raise TransferInfeasibleError(f"N must be an integer >= 2, got {N!r}")


def _check_effort(max_iter, tol, effort_weight) -> None:
    """The optimiser's settings, nominal and robust alike: a non-integer evaluation bound
    never matches SciPy's counter (it ran forever), a negative one returned the start as
    the optimum."""
    from .robust import PlanningSettingError, _check_plan_settings

    _check_plan_settings(max_iter, effort_weight)
    if (
        not isinstance(tol, (int, float, np.integer, np.floating))
        or isinstance(tol, bool)
        or not (np.isfinite(tol) and 0 < tol < 1)
    ):
        raise PlanningSettingError(f"tol must be a real number in (0, 1), got {tol!r}", "tol", tol)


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


# ---- baselines ---------------------------------------------------------------------------
# The vibration an EI shaper tolerates at the design frequency (the usual 5%).
EI_VIBRATION = 0.05


def _shaper(kind: str | None, omega: float):
    half = np.pi / omega
    if kind is None or kind == "none":
        return np.array([1.0]), np.array([0.0])
    if kind == "zv":
        return np.array([0.5, 0.5]), np.array([0.0, half])
    if kind == "zvd":
        return np.array([0.25, 0.5, 0.25]), np.array([0.0, half, 2 * half])
    if kind == "ei":
        # extra-insensitive (Singhose, Seering and Singer 1994) for a tolerable vibration
        # V = 5%: the undamped pendulum's impulses at 0, T/2 and T
        V = EI_VIBRATION
        return np.array([(1 + V) / 4, (1 - V) / 2, (1 + V) / 4]), np.array([0.0, half, 2 * half])
    raise ValueError(f"shaper must be None, 'zv', 'zvd' or 'ei', got {kind!r}")


def _trapezoid(t: np.ndarray, dist: float, D: float, ta: float):
    """Rest-to-rest bang-coast-bang: acceleration +a on [0, ta], 0, -a on [D - ta, D]."""
    vc = dist / (D - ta)
    a = vc / ta
    acc = np.where(t < ta, a, 0.0) - np.where((t >= D - ta) & (t < D), a, 0.0)
    acc = np.where((t < 0) | (t >= D), 0.0, acc)
    vel = np.clip(t, 0, ta) * a - np.clip(t - (D - ta), 0, ta) * a
    vel = np.where(t < 0, 0.0, vel)
    return acc, vel


def baseline_transfer(
    crane: Crane,
    start=(0.0, 0.0),
    target=(1.0, 0.5),
    T: float = 5.0,
    N: int = 50,
    u_max=None,
    shaper: str | None = None,
    settle: float = 5.0,
) -> TransferResult:
    """A bang-coast-bang move (shaper=None) or its ZV / ZVD-shaped version.

    The reference is planned per axis as a rest-to-rest trapezoid lasting T minus the
    shaper's duration, convolved with the shaper's impulses (tuned to sqrt(g / l)), and
    turned into controls by feedforward through the model with the rope vertical: there
    the cart acceleration is affine in u, so u = (a_ref - X(v_ref, u=0)) / (dX/du). The
    acceleration phase is the shortest (of 2% to 50% of the move) whose controls fit the
    bound; what cannot fit is clipped (and said in .message)."""
    _check_settings(T, N, settle)
    u_max = _bounds(crane, u_max)
    start, target = _check_request(crane, start, target, T, N, u_max)
    t0 = time.perf_counter()
    p = crane.params
    omega = np.sqrt(p.g / p.rope_length)
    amps, delays = _shaper(shaper, omega)
    D = T - delays[-1]
    if D <= 0:
        raise TransferInfeasibleError(
            f"T = {T:g} s is shorter than the shaper ({delays[-1]:.3g} s)"
        )
    t_grid = np.linspace(0.0, T, N + 1)
    sub = 16
    ts = (t_grid[:-1, None] + (np.arange(sub) + 0.5)[None, :] * (T / N / sub)).ravel()
    d = target - start
    best = None
    # "bang": the shortest acceleration phase whose feedforward fits the bound
    for frac in (0.02, 0.03, 0.05, 0.075, 0.1, 0.15, 0.2, 0.3, 0.4, 0.5):
        ta = frac * D
        acc = np.zeros((ts.size, 2))
        vel = np.zeros((ts.size, 2))
        for axis in range(2):
            if d[axis] == 0:
                continue
            for A, tau in zip(amps, delays):
                a_i, v_i = _trapezoid(ts - tau, d[axis], D, ta)
                acc[:, axis] += A * a_i
                vel[:, axis] += A * v_i
        xs = np.zeros((ts.size, 8))
        xs[:, 4:6] = vel
        free = crane.rhs(xs, np.zeros(2))[:, 4:6]  # X, Y with u = 0
        gain = np.einsum("nii->ni", crane.jacobian_u(xs, np.zeros(2))[:, 4:6, :])
        u = (acc - free) / gain
        U = u.reshape(N, sub, 2).mean(axis=1)
        peak = np.max(np.abs(U) / u_max)
        if best is None or peak < best[0]:
            best = (peak, U, frac)
        if peak <= 1.0:
            break
    peak, U, frac = best
    note = f"accel. phase {frac:.2f} of the move"
    if peak > 1.0:
        U = np.clip(U, -u_max, u_max)
        note += f"; feedforward clipped to the bound (needed {peak:.2f} x u_max)"
    name = "bang-coast-bang" if shaper in (None, "none") else f"{shaper.upper()} shaped"
    return _measure(
        crane,
        name,
        start,
        target,
        t_grid,
        U,
        settle,
        wall_time=time.perf_counter() - t0,
        message=note,
    )


# ---- the optimum ---------------------------------------------------------------------------
def optimize_transfer(
    crane: Crane,
    start=(0.0, 0.0),
    target=(1.0, 0.5),
    T: float = 5.0,
    N: int = 50,
    u_max=None,
    settle: float = 5.0,
    initial: np.ndarray | None = None,
    max_iter: int = 400,
    tol: float = 1e-10,
    effort_weight: float = 1e-4,
    progress: bool = False,
    rtol: float | None = None,
    atol: float = 1e-10,
    method: str = "dop853",
    uncertainty: dict | None = None,
    samples=None,
    objective: str = "mean",
) -> TransferResult:
    """Optimal anti-sway transfer over N piecewise-constant controls within |u| <= u_max.

    Minimises J = sum_i ((x_i(T) - x_target_i) / s_i)^2 + effort_weight * int |u / u_max|^2 dt
    with s = (1 mm, 1 mm, 1 mrad, 1 mrad, 1 mm/s, 1 mm/s, 5 mrad/s, 5 mrad/s): a load at
    rest over the target at T, so it stays still afterwards. SQP on U / u_max (SLSQP with
    the terminal state as an equality constraint), then Gauss-Newton with bounds on J
    itself, both on the terminal state's forward sensitivities, to J's optimum whatever
    machine it runs on (see _nominal_plan); it stops when an iteration lowers J by less
    than tol of it, or after max_iter evaluations; starts from the unshaped baseline
    unless `initial` is given. progress=True prints one line per evaluation to stderr. `method`
    integrates J and the terminal state's sensitivities: DOP853 by default (the fastest
    that meets rtol on the lab crane, see docs/integration.md); the result is measured
    with BDF, a second, independent integrator.

    Robust planning: with uncertainty={"rope_length": (0.4, 0.6), "m_load": (0.5, 1.5)}
    (any real Params fields), J is taken on every crane of a scenario set over that box
    (crane3d.scenario_set(crane, uncertainty, samples): a grid with the corners, 7 levels
    of rope length and 3 of anything else by default) and objective="mean" minimises their
    mean, "worst" their maximum. The scenarios run in parallel in C++; the optimiser is
    Gauss-Newton with bounds (then SLSQP on the epigraph form for "worst"), which the
    stacked least-squares structure allows (see crane3d.robust.robust_plan); max_iter
    bounds its Gauss-Newton evaluations, rtol the scenarios' DOP853 tolerance (default 1e-6
    there, 1e-8 for the nominal plan); method, atol and tol apply to the nominal plan only.
    The default start is the ZVD-shaped move, itself robust to the rope length. A trial
    point at which any scenario fails (the load swung towards
    the horizontal, a solver giving up) is rejected like a step that raised the cost. The
    result is measured on `crane` (the nominal one), and carries the scenario set."""
    _check_settings(T, N, settle)
    _check_effort(max_iter, tol, effort_weight)
    u_max = _bounds(crane, u_max)
    if objective not in ("mean", "worst"):
        raise ValueError(f"objective must be 'mean' or 'worst', got {objective!r}")
    scenarios = None
    if uncertainty is not None:
        from .robust import scenario_set

        scenarios = scenario_set(crane, uncertainty, samples)  # named errors before any work
    elif samples is not None or objective != "mean":
        which = "samples" if samples is not None else "objective"
        raise ValueError(f"{which} applies to a robust plan only: give uncertainty too")
    start, target = _check_request(crane, start, target, T, N, u_max)
    t_grid = np.linspace(0.0, T, N + 1)
    x0 = np.zeros(8)
    x0[:2] = start
    x_ref = np.zeros(8)
    x_ref[:2] = target
    scale = np.array([1e-3, 1e-3, 1e-3, 1e-3, 1e-3, 1e-3, 5e-3, 5e-3])
    if initial is None:
        shaper = "zvd" if scenarios is not None else None
        try:
            initial = baseline_transfer(crane, start, target, T, N, u_max, shaper, settle=0.1).U
        except TransferInfeasibleError:  # T shorter than the shaper: start unshaped
            initial = baseline_transfer(crane, start, target, T, N, u_max, settle=0.1).U
    initial = np.asarray(initial, dtype=float)
    if initial.shape != (N, 2):
        raise ValueError(f"initial must have shape ({N}, 2), got {initial.shape}")
    z0 = np.clip(initial / u_max, -1.0, 1.0).ravel()
    if scenarios is not None:
        from .robust import robust_plan

        z, info = robust_plan(
            scenarios,
            x0,
            t_grid,
            x_ref,
            scale,
            u_max,
            z0,
            effort_weight,
            objective,
            max_iter,
            1e-6 if rtol is None else rtol,
            progress,
        )
        return _measure(
            crane,
            f"robust ({objective})",
            start,
            target,
            t_grid,
            z.reshape(N, 2) * u_max,
            settle,
            scenarios=scenarios,
            **info,
        )
    z, info = _nominal_plan(
        crane,
        x0,
        t_grid,
        x_ref,
        scale,
        u_max,
        z0,
        effort_weight,
        max_iter,
        tol,
        method,
        1e-8 if rtol is None else rtol,
        atol,
        progress,
    )
    return _measure(
        crane,
        OPTIMAL,
        start,
        target,
        t_grid,
        z.reshape(N, 2) * u_max,
        settle,
        **info,
    )


def _nominal_plan(
    crane,
    x0,
    t_grid,
    x_ref,
    scale,
    u_max,
    z0,
    effort_weight,
    max_iter,
    tol,
    method,
    rtol,
    atol,
    progress,
):
    """z = U / u_max minimising J = |r(z)|^2 + |sqrt(w dt) z|^2, r the terminal state's
    scaled residuals. Returns (z, info).

    Two stages, both on the terminal state's sensitivities (8 x 2N, one forward run):
    1. SLSQP on the constrained form: min |sqrt(w dt) z|^2 subject to r(z) = 0 and the
       bounds. With the terminal weights 1e6 times the effort's, J's optimum leaves a
       residual of ~1e-7 (sub-micrometre), so this is the same optimum to ~1e-11 in J, and
       SQP converges to it superlinearly (measured on the README's transfer: 21 evaluations).
       Gauss-Newton on J directly converges only linearly there (~300 evaluations): the
       curvature it leaves out, sum r_i d2r_i/dz2, outweighs the effort's in the null
       space of dr/dz. L-BFGS-B on the adjoint gradient (before) stopped ~2e-4 above the
       optimum at a point that moved with one machine's rounding or another's.
    2. Gauss-Newton with bounds (trust-region reflective) on J itself from the better of
       the SLSQP point and the start: it lands on J's own optimum (a step or two where
       SLSQP met it; the whole way where the target cannot be met exactly, e.g. for a
       large effort weight or a short T). It stops when an iteration lowers J by less
       than tol of it (1e-13 at the least: below it a decrease is the integrator's and
       the rounding's). max_iter bounds the evaluations of both stages together."""
    from threadpoolctl import threadpool_limits

    from .robust import _EnsembleLSQ

    t_start = time.perf_counter()
    prob, z0 = _EnsembleLSQ.started(
        [crane], x0, t_grid, x_ref, scale, u_max, effort_weight, z0, method, rtol, atol
    )

    def J_of(z) -> float:
        _, _, bad = prob.raw(z)
        return math.inf if bad else float(np.sum(prob.residuals(z, 0.0) ** 2))

    def report(stage: str, z) -> None:
        if progress:
            print(
                f"  transfer: {stage} evaluation {prob.evals:4d}  J = {J_of(z):.6g}  "
                f"({time.perf_counter() - t_start:.1f} s)",
                file=sys.stderr,
                flush=True,
            )

    J_initial = J_of(z0)
    w = prob.effort**2
    wn = w / np.mean(w) if np.mean(w) > 0 else np.ones_like(w)  # SLSQP's BFGS starts at I

    def constraint(z):
        R, _, bad = prob.raw(z)
        # a trial that failed: violated many times over, so the line search backs off
        return np.full(R.shape[1], 1e3) if bad else R[0]

    def constraint_jac(z):
        R, D, bad = prob.raw(z)
        return np.zeros((R.shape[1], z.size)) if bad else D[0]

    # the Jacobians are small (8 + 2N rows): threaded BLAS would only contend with itself
    with threadpool_limits(limits=1, user_api="blas"):
        sq = minimize(
            lambda z: float(np.sum(wn * z * z)),
            z0,
            jac=lambda z: 2.0 * wn * z,
            method="SLSQP",
            bounds=[(-1.0, 1.0)] * z0.size,
            constraints=[{"type": "eq", "fun": constraint, "jac": constraint_jac}],
            callback=lambda z: report("SQP", z),
            options={"maxiter": max(1, max_iter // 2), "ftol": max(tol, 1e-12)},
        )
        z1 = np.clip(sq.x, -1.0 + 1e-10, 1.0 - 1e-10)
        if not J_of(z1) < J_initial:
            z1 = z0
        penalty = 1e3 * (1.0 + J_initial)
        budget = max(1, max_iter - prob.evals)

        def fun(z):
            r = prob.residuals(z, penalty)
            report("Gauss-Newton", z)
            return r

        gn = least_squares(
            fun,
            z1,
            jac=prob.jacobian,
            bounds=(-1.0, 1.0),
            method="trf",
            # below ~1e-13 of J a decrease is the integrator's and the rounding's, not the
            # optimiser's: a tighter tol would only spend the budget (and SciPy warns on
            # stderr for a tolerance below eps)
            ftol=max(tol, 1e-13),
            xtol=max(1e-2 * tol, 1e-15),
            gtol=max(1e-2 * tol, 1e-15),
            max_nfev=budget,
        )
    z = gn.x if J_of(gn.x) <= J_of(z1) else z1
    message = f"SLSQP: {sq.message} ({sq.nit} iterations); Gauss-Newton: {gn.message}"
    if prob.rejected:
        message += f" ({prob.rejected} rejected trial points)"
    return z, {
        "J": J_of(z),
        "J_initial": J_initial,
        "iterations": int(sq.nit) + int(gn.nfev),
        "function_evals": prob.evals,
        "wall_time": time.perf_counter() - t_start,
        "message": message,
    }


def compare_transfers(
    crane: Crane,
    start=(0.0, 0.0),
    target=(1.0, 0.5),
    T: float = 5.0,
    N: int = 50,
    u_max=None,
    settle: float = 5.0,
    progress: bool = False,
) -> TransferComparison:
    """The optimum and the baselines (unshaped, ZV, ZVD) for the same request."""
    _check_settings(T, N, settle)
    out = {}
    for shaper in (None, "zv", "zvd"):
        r = baseline_transfer(crane, start, target, T, N, u_max, shaper=shaper, settle=settle)
        out[r.method] = r
    opt = optimize_transfer(
        crane,
        start,
        target,
        T,
        N,
        u_max,
        settle=settle,
        initial=out["bang-coast-bang"].U,
        progress=progress,
    )
    out[opt.method] = opt
    return TransferComparison(results=out)
