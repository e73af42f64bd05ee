"""The robust plan: one control sequence for every crane of a scenario set, the mean or the
worst of their terminal costs minimised (Gauss-Newton on the stacked residuals, then SLSQP
on the epigraph form for the worst)."""

from __future__ import annotations

import sys
import time

import numpy as np
from scipy.optimize import least_squares, minimize
from threadpoolctl import threadpool_limits

from .._core import Crane
from .lsq import SCALE, _EnsembleLSQ, transfer_problem
from .result import TransferResult, _measure
from .scenarios import ScenarioSet, scenario_set
from .settings import TransferInfeasibleError, _bounds, _check_plan_settings, _check_settings

# SLSQP iterations of the worst-case refinement: on 21 scenarios at T = 5 s, 60 took the
# largest scenario cost from 2.9 to 1.56 in 6 s, 200 only to 1.46 in 26 s.
_EPIGRAPH_ITERATIONS = 60


def robust_transfer(
    crane: Crane,
    uncertainty: dict,
    start=(0.0, 0.0),
    target=(1.0, 0.5),
    T: float = 5.0,
    N: int = 50,
    u_max=None,
    settle: float = 5.0,
    initial: np.ndarray | None = None,
    samples=None,
    objective: str = "mean",
    max_iter: int = 400,
    effort_weight: float = 1e-4,
    rtol: float = 1e-6,
    progress: bool = False,
) -> TransferResult:
    """One plan for every crane of scenario_set(crane, uncertainty, samples): the mean
    ("mean") or the largest ("worst") of their terminal costs, plus the effort, minimised
    (robust_plan). optimize_transfer with uncertainty=, with only the arguments that
    apply; starts from the ZVD-shaped move (itself robust to the rope length) unless
    `initial` (N, 2) is given. rtol: the scenarios' DOP853 tolerance. Measured on `crane`
    (the nominal one); the result carries the scenario set."""
    _check_settings(T, N, settle)
    _check_plan_settings(max_iter, effort_weight)
    u_max = _bounds(crane, u_max)
    if objective not in ("mean", "worst"):
        raise ValueError(f"objective must be 'mean' or 'worst', got {objective!r}")
    scenarios = scenario_set(crane, uncertainty, samples)  # named errors before any work
    p = transfer_problem(crane, start, target, T, N, u_max, initial, shaper="zvd")
    z, info = robust_plan(
        scenarios, p.x0, p.t_grid, p.x_ref, SCALE, u_max, p.z0, effort_weight, objective,
        max_iter, rtol, progress,
    )  # fmt: skip
    return _measure(
        crane, f"robust ({objective})", p.start, p.target, p.t_grid, p.controls(z), settle,
        scenarios=scenarios, **info,
    )  # fmt: skip


def robust_plan(
    scenarios: ScenarioSet,
    x0,
    t_grid,
    x_ref,
    scale,
    u_max,
    z0,
    effort_weight: float,
    objective: str,
    max_iter: int,
    rtol: float,
    progress: bool,
):
    """z = U / u_max minimising the scenarios' terminal costs J_s (their mean, or their
    maximum) plus the effort. Returns (z, info).

    mean: Gauss-Newton with bounds (SciPy's trust-region reflective least_squares) on all
    scenarios' residuals stacked: the cost is a sum of squares, and with the Jacobian of
    every terminal state (one ensemble call) it needs far fewer evaluations than L-BFGS-B
    on the summed gradient (measured, rope 0.4-0.6 m x payload 0.5-1.5 kg, T = 5 s: 95
    evaluations for 21 scenarios at N = 100, where L-BFGS-B had not converged after 1,000
    iterations, 92 s, for 15 scenarios at N = 50). max_iter bounds its evaluations.
    worst: the mean solution, then the epigraph form min t s.t. J_s <= t for every s
    (SLSQP with the exact constraint gradients 2 r_s' dr_s/dz, at most 60 iterations more),
    which lowers the largest scenario cost where the mean leaves it (measured: 2.9 ->
    1.6). J and J_initial include the effort term, as optimize_transfer's J does."""
    max_iter, effort_weight = _check_plan_settings(max_iter, effort_weight)
    t_start = time.perf_counter()
    prob, z0 = _EnsembleLSQ.started(
        scenarios.cranes,
        x0,
        t_grid,
        x_ref,
        scale,
        u_max,
        effort_weight,
        z0,
        "dop853",
        rtol,
        rtol * 1e-2,
    )
    first = prob.scenario_costs(z0)
    penalty = [1e3 * (1.0 + np.mean(first))]
    shown = [0]

    def report(phase: str, J, bound=None) -> None:
        # the epigraph's iterates carry their bound t >= every J_s: no extra evaluation
        costs = (
            f"worst J <= {bound:.6g}"
            if J is None
            else f"mean J = {np.mean(J):.6g}  worst J = {np.max(J):.6g}"
        )
        print(
            f"  robust transfer ({phase}): evaluation {prob.evals:4d}  {costs}  "
            f"({time.perf_counter() - t_start:.1f} s)",
            file=sys.stderr,
            flush=True,
        )

    if progress:  # at once: one evaluation of a large set can take seconds
        report("start", first)

    def fun(z):
        r = prob.residuals(z, penalty[0])
        # every 10th new point; prob.evals counts distinct points, fun may see one twice
        if progress and prob.evals // 10 > shown[0]:
            shown[0] = prob.evals // 10
            report("Gauss-Newton", prob.scenario_costs(z))
        return r

    # the Jacobians are small (8 S x 2 N): threaded BLAS only contends with the ensemble's
    # own threads (measured: a 220 x 100 SVD took 0.29 s under load instead of 1 ms)
    with threadpool_limits(limits=1, user_api="blas"):
        res = least_squares(
            fun,
            z0,
            jac=prob.jacobian,
            bounds=(-1.0, 1.0),
            method="trf",
            # stop when an iteration lowers the cost by less than 3e-5 of it: past that
            # the valley is long and flat, and where a tight xtol happened to stop it moved
            # with rounding-level changes of the sensitivities (94 or 400 evaluations).
            # Measured on the box of docs/robust.md: ftol 1e-3 stopped after 37
            # evaluations at 0.116 deg worst sway, 1e-4 after 68 at 0.0956 deg, 3e-5
            # after 105 (3.5 s) at 0.0913 deg; 400 evaluations reach 0.0879 deg in 14 s
            ftol=3e-5,
            xtol=1e-10,
            gtol=1e-10,
            max_nfev=max_iter,
        )
        z = res.x
        message = str(res.message)
        iterations = int(res.nfev)
        if progress:
            report("Gauss-Newton done", prob.scenario_costs(z))
        if objective == "worst":
            z, msg, nit = _epigraph(
                prob, z, effort_weight, t_grid, max_iter, minimize, report if progress else None
            )
            message += f"; epigraph (SLSQP): {msg}"
            iterations += nit
    J = prob.scenario_costs(z)
    _, _, failed = prob.raw(z)
    if failed:  # never accepted by either solver; kept as a guard against a silent inf
        raise TransferInfeasibleError(
            f"the robust plan ended on controls that fail on {len(failed)} scenarios "
            f"(first: {failed[0][0]})"
        )
    if prob.rejected:
        message += f" ({prob.rejected} rejected trial points)"
    w = prob.effort**2

    def total(costs, zz):  # as optimize_transfer's J: terminal cost plus effort
        head = np.mean(costs) if objective == "mean" else np.max(costs)
        return float(head + np.sum(w * zz**2))

    return z, {
        "iterations": iterations,
        "function_evals": prob.evals,
        "rejected_trials": prob.rejected,
        "scenario_J": J,
        "J": total(J, z),
        "J_initial": total(first, z0),
        "message": message,
        "wall_time": time.perf_counter() - t_start,
    }


def _epigraph(prob: _EnsembleLSQ, z, effort_weight, t_grid, max_iter, minimize, report=None):
    n = z.size
    w = prob.effort**2

    def cons(v):
        R, _, failed = prob.raw(v[:n])
        if failed:  # a rejected trial: as violated as the start was, many times over
            return np.full(len(prob.cranes), -1e3 * (1.0 + abs(v[n])))
        return v[n] - np.sum(R**2, axis=1)

    def cons_jac(v):
        R, D, failed = prob.raw(v[:n])
        G = np.zeros((len(prob.cranes), n)) if failed else -2.0 * np.einsum("si,sij->sj", R, D)
        return np.hstack([G, np.ones((len(prob.cranes), 1))])

    J0 = prob.scenario_costs(z)
    v0 = np.append(z, 1.01 * np.max(J0))
    res = minimize(
        lambda v: v[n] + np.sum(w * v[:n] ** 2),
        v0,
        jac=lambda v: np.append(2.0 * w * v[:n], 1.0),
        method="SLSQP",
        constraints=[{"type": "ineq", "fun": cons, "jac": cons_jac}],
        bounds=[(-1.0, 1.0)] * n + [(0.0, None)],
        options={"maxiter": min(_EPIGRAPH_ITERATIONS, max_iter), "ftol": 1e-10},
        callback=None if report is None else lambda v: report("epigraph", None, v[n]),
    )
    zz = np.clip(res.x[:n], -1.0, 1.0)
    # keep the refinement only if it lowered the worst scenario (SLSQP may stop anywhere)
    if np.max(prob.scenario_costs(zz)) < np.max(J0):
        return zz, str(res.message), int(res.nit)
    return z, f"{res.message} (kept the mean solution)", int(res.nit)
