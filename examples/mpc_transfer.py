"""Nonlinear MPC moving the load on a crane that is not the one it was designed for.

The plant's rope is 20% longer and its payload 50% heavier than the controller's model
(the lab crane), and the sensors are noisy (0.5 mm on the cart, 0.1 deg on the rope).
Three ways to move the load from (0, 0) to (1.0, 0.5) m with |u| <= 30 N:

  MPC         crane3d.MPC on the nominal model, N = 25, dt = 50 ms, from the noisy
              measurements through its extended Kalman filter
  LQR         the discrete LQR of src/lqr_transfer (linearisation of the nominal model at
              the target, saturated), on the plant's true state: no estimator, no noise
  open loop   crane3d.optimize_transfer on the nominal model (T = 5 s), executed on the
              plant by crane3d.measure_transfer

Prints a table (time until the cart stays within 1 cm, residual sway from then on, final
error, per-step solve time) and writes a plot of positions and sway against time to
PATH (default mpc_transfer.png in the current directory).

    python examples/mpc_transfer.py [--quick] [--plot PATH] [--T SECONDS]

--quick runs a shorter horizon of simulated time and skips the plot (the test).
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np
import scipy.linalg

import crane3d

TARGET = np.array([1.0, 0.5])
DT = 0.05
U_MAX = 30.0
NOISE = {"pos": 5e-4, "angle": np.radians(0.1)}


def rope_angle_deg(x: np.ndarray) -> np.ndarray:
    """The rope's angle from the vertical, sin^2 a = sin^2 a_x + sin^2 a_y (5)."""
    s2 = np.sin(x[:, 2]) ** 2 + np.sin(x[:, 3]) ** 2
    return np.degrees(np.arcsin(np.sqrt(np.clip(s2, 0.0, 1.0))))


def metrics(t: np.ndarray, x: np.ndarray) -> dict:
    """Time from which the cart stays within 1 cm of the target, the largest rope angle
    from then on, and the final position error."""
    err = np.hypot(x[:, 0] - TARGET[0], x[:, 1] - TARGET[1])
    outside = np.nonzero(err >= 0.01)[0]
    k = 0 if len(outside) == 0 else outside[-1] + 1
    reached = k < len(t)
    return {
        "t_1cm": t[k] if reached else np.inf,
        "residual_sway": rope_angle_deg(x[k:]).max() if reached else np.nan,
        "final_error": err[-1],
    }


def run_mpc(nominal, plant, T, seed=0):
    mpc = crane3d.MPC(nominal, dt=DT, horizon=25, target=TARGET, u_max=U_MAX)
    r = crane3d.simulate_closed_loop(
        plant, np.zeros(8), mpc, DT, T, measurement_noise=NOISE, seed=seed
    )
    st = mpc.stats
    return r.t, r.x, st.solve_time, st


def lqr_gain(nominal, dt):
    """src/lqr_transfer's design: Q, R as there, on the zero-order-hold step at the target
    (Crane.step's sensitivities), the discrete Riccati equation by SciPy."""
    x_t = np.zeros(8)
    x_t[:2] = TARGET
    _, A, B = nominal.step(x_t, np.zeros(2), dt, sensitivities=True, method="bdf", rtol=1e-10)
    Q = np.diag([1000, 1000, 1e4, 1e4, 1, 1, 50, 50])
    R = 1e-3 * np.eye(2)
    P = scipy.linalg.solve_discrete_are(A, B, Q, R)
    return np.linalg.solve(R + B.T @ P @ B, B.T @ P @ A), x_t


def run_lqr(nominal, plant, T, dt=0.02):
    K, x_t = lqr_gain(nominal, dt)
    n = int(round(T / dt))
    x = np.zeros((n + 1, 8))
    times = np.empty(n)
    for k in range(n):
        t0 = time.perf_counter()
        u = np.clip(-K @ (x[k] - x_t), -U_MAX, U_MAX)
        times[k] = time.perf_counter() - t0
        x[k + 1] = plant.step(x[k], u, dt, method="bdf", rtol=1e-8)
    return np.arange(n + 1) * dt, x, times


def run_open_loop(nominal, plant, T):
    t0 = time.perf_counter()
    plan = crane3d.optimize_transfer(nominal, (0.0, 0.0), TARGET, T=5.0, N=50, u_max=U_MAX)
    wall = time.perf_counter() - t0
    res = crane3d.measure_transfer(plant, plan, settle=max(T - 5.0, 0.5))
    t = np.concatenate([res.run.t_eval, res.settle.t_eval[1:]])
    x = np.vstack([res.run.x_eval, res.settle.x_eval[1:]])
    return t, x, wall


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="short run, no plot")
    ap.add_argument("--T", type=float, default=None, help="simulated time [s] (default 10)")
    ap.add_argument(
        "--plot",
        default="mpc_transfer.png",
        help="the plot's file, PNG (default mpc_transfer.png in the current directory)",
    )
    a = ap.parse_args(argv)
    if not a.quick:
        # checked before the runs, not after them
        folder = os.path.dirname(os.path.abspath(a.plot))
        if not os.path.isdir(folder) or not os.access(folder, os.W_OK):
            ap.error(f"--plot {a.plot}: the directory {folder} does not exist or is not writable")
    T = a.T if a.T is not None else (3.0 if a.quick else 10.0)

    nominal = crane3d.Crane()
    p = nominal.params
    plant = nominal.with_params(rope_length=1.2 * p.rope_length, m_load=1.5 * p.m_load)

    runs = {}
    t, x, solve, st = run_mpc(nominal, plant, T)
    runs["MPC (N = 25, dt = 50 ms, EKF)"] = (t, x, solve)
    worst_cpu = st.solve_cpu_time.max()
    t, x, solve = run_lqr(nominal, plant, T)
    runs["LQR (dt = 20 ms, true state)"] = (t, x, solve)
    if not a.quick:
        t, x, wall = run_open_loop(nominal, plant, T)
        runs["open-loop optimum (T = 5 s)"] = (t, x, np.array([wall]))

    head = (
        f"| {'method':<30} | within 1 cm at [s] | residual sway [deg] | final error [mm] "
        f"| solve per step, median / worst [ms] |"
    )
    print(head)
    print("|" + "|".join("-" * (len(c)) for c in head.split("|")[1:-1]) + "|")
    out = {}
    for name, (t, x, solve) in runs.items():
        m = metrics(t, x)
        out[name] = m
        if name.startswith("open"):
            timing = f"plan {solve[0]:.2f} s (offline)"
        elif name.startswith("LQR"):
            timing = "one matrix product"
        else:
            timing = (
                f"{1e3 * np.median(solve):.2f} / {1e3 * solve.max():.2f} "
                f"({1e3 * worst_cpu:.2f} CPU)"
            )
        print(
            f"| {name:<30} | {m['t_1cm']:>18.2f} | {m['residual_sway']:>19.3f} "
            f"| {1e3 * m['final_error']:>16.2f} | {timing:>35} |"
        )
    print(
        f"MPC: {st.iterations.mean():.2f} DDP iterations per step on average, "
        f"{int(st.converged.sum())}/{len(st.converged)} converged, "
        f"{int(st.fallback.sum())} fallbacks, {int(st.failed_trials.sum())} failed trial rollouts"
    )

    if not a.quick:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(3, 1, figsize=(8, 8), sharex=True)
        for name, (t, x, _) in runs.items():
            ax[0].plot(t, x[:, 0], label=name)
            ax[1].plot(t, x[:, 1], label=name)
            ax[2].plot(t, rope_angle_deg(x), label=name)
        ax[0].set_ylabel("x_M [m]")
        ax[1].set_ylabel("y_M [m]")
        ax[2].set_ylabel("rope angle [deg]")
        ax[2].set_xlabel("t [s]")
        ax[2].axhline(0.2, color="gray", lw=0.5, ls="--")
        ax[2].set_yscale("symlog", linthresh=0.1)
        ax[2].set_ylim(0.0, None)
        for a_ in ax:
            a_.grid(alpha=0.3)
        ax[0].legend(fontsize=8)
        fig.suptitle("rope +20%, payload +50%, noise 0.5 mm / 0.1 deg")
        fig.tight_layout()
        fig.savefig(a.plot, dpi=90)
        print(f"wrote {a.plot}")
    return out


if __name__ == "__main__":
    main()
