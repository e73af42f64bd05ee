"""The anti-sway transfer as a multiple-shooting OCP in CasADi, solved by IPOPT.

    .venv/bin/python examples/casadi_transfer_ocp.py

The problem is crane3d.optimize_transfer's (move the load of the lab crane from (0, 0)
to (1.0 m, 0.5 m) in T = 5 s, N = 50 piecewise-constant controls, |u| <= 30 N, the load
at rest over the target at T), written as a nonlinear program over the interval states
and the controls, with one crane3d step function for all N intervals:

    minimise    sum_i ((x_N - x_target)_i / s_i)^2 + w dt sum_k |u_k / u_max|^2
    subject to  x_{k+1} = Phi(x_k, u_k, dt),  x_0 = start,  |u_k| <= u_max.

transfer_ocp(step, ...) builds it for any step function with the signature of
crane3d.casadi.step_function(crane, dt, n=N) (bench/ocp_casadi.py also hands it a
symbolic CasADi model for comparison).
"""

from __future__ import annotations

import time

import casadi as ca
import numpy as np

import crane3d
import crane3d.casadi

# the scaling of the terminal state in optimize_transfer's cost
SCALE = np.array([1e-3, 1e-3, 1e-3, 1e-3, 1e-3, 1e-3, 5e-3, 5e-3])


def transfer_ocp(
    step: ca.Function,
    crane: crane3d.Crane,
    start=(0.0, 0.0),
    target=(1.0, 0.5),
    T: float = 5.0,
    N: int = 50,
    u_max: float = 30.0,
    effort_weight: float = 1e-4,
    hessian: str = "exact",
    tol: float = 1e-10,
    print_level: int = 0,
):
    """Solve the transfer OCP with IPOPT. step: x (8, N), u (2, N) -> x+ (8, N). Returns
    (U (N, 2), X (N + 1, 8), J, stats) with stats the solver's (iterations, status, time).
    The initial guess is the unshaped bang-coast-bang move and its simulated states.
    hessian: IPOPT's exact Hessian (through the step's second derivatives) reaches the
    optimum; 'limited-memory' is cheaper per iteration but stops ~6e-4 above it here."""
    dt = T / N
    x0 = np.zeros(8)
    x0[:2] = start
    x_ref = np.zeros(8)
    x_ref[:2] = target
    guess = crane3d.baseline_transfer(crane, start, target, T, N, u_max, settle=0.1)
    X_guess = crane3d.simulate(crane, x0, guess.t_grid, guess.U).x

    X = ca.MX.sym("X", 8, N + 1)
    U = ca.MX.sym("U", 2, N)
    e = (X[:, N] - x_ref) / SCALE
    J = ca.sumsqr(e) + effort_weight * dt * ca.sumsqr(U / u_max)
    g = ca.vec(step(X[:, :N], U) - X[:, 1:])  # the shooting gaps
    z = ca.veccat(X, U)
    lbx_X = np.full((8, N + 1), -np.inf)
    ubx_X = np.full((8, N + 1), np.inf)
    lbx_X[:, 0] = ubx_X[:, 0] = x0
    lbx = np.concatenate([lbx_X.T.ravel(), np.full(2 * N, -u_max)])
    ubx = np.concatenate([ubx_X.T.ravel(), np.full(2 * N, u_max)])
    z0 = np.concatenate([X_guess.ravel(), guess.U.ravel()])
    # IPOPT's tolerances are absolute: J is ~5e-4 at the optimum, so it gets J / w (~5)
    solver = ca.nlpsol(
        "transfer",
        "ipopt",
        {"x": z, "f": J / effort_weight, "g": g},
        {
            "print_time": False,
            "ipopt.print_level": print_level,
            "ipopt.sb": "yes",
            "ipopt.tol": tol,
            "ipopt.hessian_approximation": hessian,
            "ipopt.max_iter": 1000,
        },
    )
    t0 = time.perf_counter()
    sol = solver(x0=z0, lbx=lbx, ubx=ubx, lbg=0.0, ubg=0.0)
    wall = time.perf_counter() - t0
    zs = np.asarray(sol["x"]).ravel()
    Xs = zs[: 8 * (N + 1)].reshape(N + 1, 8)
    Us = zs[8 * (N + 1) :].reshape(N, 2)
    st = solver.stats()
    stats = {
        "iterations": int(st["iter_count"]),
        "status": st["return_status"],
        "success": bool(st["success"]),
        "time_s": wall,
        "max_gap": float(np.abs(np.asarray(sol["g"])).max()),
    }
    return Us, Xs, float(sol["f"]) * effort_weight, stats


def main() -> int:
    crane = crane3d.Crane()
    T, N = 5.0, 50
    # the step at rtol 1e-12: at its default 1e-8 the optimum of the discretised NLP lies
    # ~2e-6 above the continuous problem's
    step = crane3d.casadi.step_function(crane, T / N, n=N, rtol=1e-12, atol=1e-14)
    U, X, J, stats = transfer_ocp(step, crane, T=T, N=N, tol=1e-12)
    ref = crane3d.optimize_transfer(crane, T=T, N=N)
    print(
        f"IPOPT, multiple shooting through crane3d.casadi.step_function: J = {J:.10g} in "
        f"{stats['iterations']} iterations, {stats['time_s']:.2f} s ({stats['status']})"
    )
    print(f"crane3d.optimize_transfer (single shooting, SQP + Gauss-Newton): J = {ref.J:.10g}")
    print(f"relative difference: {abs(J - ref.J) / ref.J:.1e}")
    print(f"cart at T: {X[-1, :2]} (target (1.0, 0.5)), max |u| = {np.abs(U).max():.2f} N")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
