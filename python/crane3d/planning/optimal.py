"""The optimal transfer on the nominal model: SQP, then Gauss-Newton on the terminal
state's sensitivities (optimal_transfer; the method is _nominal_plan's)."""

from __future__ import annotations

import math
import sys
import time

import numpy as np
from scipy.optimize import least_squares, minimize
from threadpoolctl import threadpool_limits

from .._core import Crane
from .lsq import SCALE, _EnsembleLSQ, transfer_problem
from .result import OPTIMAL, TransferResult, _measure
from .settings import _bounds, _check_effort, _check_settings


def optimal_transfer(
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
    rtol: float = 1e-8,
    atol: float = 1e-10,
    method: str = "dop853",
) -> TransferResult:
    """The optimal transfer on `crane` itself: optimize_transfer without uncertainty, with
    only the arguments that apply (see its docstring for J and the method). Starts from
    the unshaped baseline unless `initial` (N, 2) is given."""
    _check_settings(T, N, settle)
    _check_effort(max_iter, tol, effort_weight)
    u_max = _bounds(crane, u_max)
    p = transfer_problem(crane, start, target, T, N, u_max, initial)
    z, info = _nominal_plan(
        crane, p.x0, p.t_grid, p.x_ref, SCALE, u_max, p.z0, effort_weight, max_iter, tol,
        method, rtol, atol, progress,
    )  # fmt: skip
    return _measure(crane, OPTIMAL, p.start, p.target, p.t_grid, p.controls(z), settle, **info)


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
