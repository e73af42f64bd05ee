"""Identification in the same run: crane3d.identify (residuals at the sample times with
their analytic Jacobian from the core, SciPy least_squares) and the baseline a user writes
by hand without it: SciPy least_squares with finite differences over crane3d.simulate
(t_eval at the samples, the same tolerances), the same weights and bounds, once with
DOP853 and once with simulate's default BDF. The data: 10 s of 100 Hz measurements (x_M,
y_M, beta_x, beta_y) of a crane whose m_load, c_x, c_y, fc_x, fc_y differ from the lab
defaults, a multisine input within 15 N, noise 0.5 mm and 0.1 deg; every fit starts from
the lab crane.

    .venv/bin/python bench/bench_identify.py --repeat 5   # prints a table; --json FILE

bench/run.py runs it and puts its rows in the benchmark table.
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import numpy as np

import crane3d

TRUTH = {"m_load": 1.4, "c_x": 120.0, "c_y": 70.0, "fc_x": 4.0, "fc_y": 9.0}
NOISE = {"pos": 0.5e-3, "angle": float(np.deg2rad(0.1))}


def make_data(seed: int = 1) -> crane3d.RunLog:
    truth = crane3d.Crane().with_params(**TRUTH)
    t, u = crane3d.excitation(T=10.0, dt=0.01)
    return crane3d.simulate_run_log(truth, t, u, noise=NOISE, seed=seed)


def baseline_fit(data: crane3d.RunLog, method: str = "dop853") -> dict:
    """What a user writes without crane3d.identify (about 20 lines)."""
    from scipy.optimize import least_squares

    names = tuple(TRUTH)
    start = crane3d.Crane()
    w = np.array([1 / NOISE["pos"]] * 2 + [1 / NOISE["angle"]] * 2)

    def residuals(p):
        c = start.with_params(**dict(zip(names, p)))
        try:
            r = crane3d.simulate(c, np.zeros(8), data.t, data.u[:-1], t_eval=data.t,
                                 method=method, rtol=1e-8, atol=1e-10)  # fmt: skip
        except (crane3d.SolverError, crane3d.DomainError):
            return np.full(data.y.size, 1e6)
        y = np.column_stack([r.x_eval[:, :2], crane3d.sensor_from_state(r.x_eval[:, 2:4])])
        return ((y - data.y) * w).ravel()

    p0 = np.array([getattr(start.params, n) for n in names])
    t0 = time.perf_counter()
    sol = least_squares(residuals, p0, bounds=(1e-6 * p0, np.inf), x_scale="jac")
    wall = time.perf_counter() - t0
    J = sol.jac
    s2 = 2 * sol.cost / (data.y.size - len(names))
    se = np.sqrt(np.diag(s2 * np.linalg.inv(J.T @ J)))
    return {
        "estimates": dict(zip(names, sol.x)),
        "std_errors": dict(zip(names, se)),
        "wall_time": wall,
        "iterations": int(sol.njev),
        "evaluations": int(sol.nfev),
    }


def crane3d_fit(data: crane3d.RunLog) -> dict:
    res = crane3d.identify(crane3d.Crane(), data, fit=tuple(TRUTH))
    return {"estimates": res.estimates, "std_errors": res.std_errors, "wall_time": res.wall_time,
            "iterations": res.iterations, "evaluations": res.evaluations}  # fmt: skip


def summarise(name: str, fits: list) -> dict:
    f = fits[0]
    rel = max(abs(f["estimates"][n] - v) / v for n, v in TRUTH.items())
    sig = max(abs(f["estimates"][n] - v) / f["std_errors"][n] for n, v in TRUTH.items())
    return {
        "variant": name,
        "time_s": float(np.median([x["wall_time"] for x in fits])),
        "iterations": f["iterations"],
        "evaluations": f["evaluations"],
        "max_rel_error": rel,
        "max_sigma": sig,
    }


def run(repeat: int = 5) -> list:
    data = make_data()
    rows = []
    # alternated, so that a noisy moment on the machine hits both
    ours, fd, fd_bdf = [], [], []
    for _ in range(repeat):
        ours.append(crane3d_fit(data))
        fd.append(baseline_fit(data))
        fd_bdf.append(baseline_fit(data, "bdf"))
    rows.append(summarise("crane3d.identify (analytic Jacobian, DOP853)", ours))
    rows.append(summarise("least_squares + finite differences over simulate, DOP853", fd))
    rows.append(summarise("least_squares + finite differences over simulate, BDF", fd_bdf))
    return rows


def table(rows: list) -> str:
    lines = [
        "Identification of m_load, c_x, c_y, fc_x, fc_y from 10 s at 100 Hz (x_M, y_M, "
        "beta_x, beta_y; noise 0.5 mm, 0.1 deg), from the lab crane, medians of the same run:",
        "",
        "| fit | time | iterations | evaluations | max error / truth | max error / std error |",
        "|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['variant']} | {r['time_s']:.3f} s | {r['iterations']} | {r['evaluations']} | "
            f"{r['max_rel_error']:.2%} | {r['max_sigma']:.2f} |"
        )
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--json", help="write the rows to this file")
    args = ap.parse_args(argv)
    rows = run(args.repeat)
    print(table(rows))
    if args.json:
        with open(args.json, "w") as f:
            json.dump(rows, f, indent=2)
    return 0


if __name__ == "__main__":
    sys.exit(main())
