"""Python-side benchmarks: call overhead, batch throughput, and the integrators through
the bindings next to the same C++ calls, in one run. Medians of repeated timings.

    .venv/bin/python bench/bench_python.py [--quick] [--json FILE]
"""

from __future__ import annotations

import os

# OpenBLAS's idle worker threads spin on this 2-core machine and take a core from
# crane3d's own batch threads; nothing here uses BLAS. Set before numpy is imported.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse  # noqa: E402
import json  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import timeit  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

import crane3d  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent


def median_time(stmt, number: int, repeat: int) -> float:
    return float(np.median(timeit.repeat(stmt, number=number, repeat=repeat)) / number)


def cpp_transfer_times(repeat: int, min_time: float | None = None) -> dict:
    """Medians of the C++ benchmark of the same scenario, if it is built."""
    exe = ROOT / "build" / "bench" / "crane3d_bench_integration"
    if not exe.exists():
        return {}
    out = subprocess.run(
        [
            str(exe),
            "--benchmark_filter=transfer_J.*/method:2/fixed:1/atol:10",
            f"--benchmark_repetitions={repeat}",
            "--benchmark_report_aggregates_only=true",
            "--benchmark_format=json",
        ]
        + ([f"--benchmark_min_time={min_time}"] if min_time else []),
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    res = {}
    for b in json.loads(out)["benchmarks"]:
        if b.get("aggregate_name") == "median":
            key = "J" if b["run_name"].startswith("BM_transfer_J/") else "J_and_gradient"
            res[key] = b["real_time"] * {"ms": 1e-3, "us": 1e-6, "ns": 1e-9}[b["time_unit"]]
    return res


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer repetitions")
    ap.add_argument("--json", help="write the results to this file")
    args = ap.parse_args(argv)
    rep = 3 if args.quick else 7
    crane = crane3d.Crane()
    x = np.array([0.1, 0.2, 0.05, -0.03, 0.1, -0.2, 0.3, 0.1])
    u = np.array([3.0, -2.0])
    res = {}
    res["rhs_single_s"] = median_time(lambda: crane.rhs(x, u), 20000, rep)
    res["jacobian_x_single_s"] = median_time(lambda: crane.jacobian_x(x, u), 20000, rep)
    n = 200_000 if args.quick else 1_000_000
    rng = np.random.default_rng(0)
    X = np.column_stack(
        [rng.uniform(-1, 1, (n, 2)), rng.uniform(-0.5, 0.5, (n, 2)), rng.uniform(-1, 1, (n, 4))]
    )
    U = rng.uniform(-20, 20, (n, 2))
    res["rhs_batch_rows_per_s"] = n / median_time(lambda: crane.rhs(X, U), 1, rep)
    out = np.empty((n, 8))
    res["rhs_batch_out_rows_per_s"] = n / median_time(lambda: crane.rhs(X, U, out=out), 1, rep)
    res["jacobian_x_batch_rows_per_s"] = n / median_time(lambda: crane.jacobian_x(X, U), 1, rep)
    sc = crane3d.transfer_scenario()
    res["simulate_transfer_s"] = median_time(
        lambda: crane3d.simulate(sc.crane, sc.x0, sc.t_grid, sc.U), 1, rep
    )
    res["J_transfer_s"] = median_time(
        lambda: crane3d.evaluate_cost(sc.crane, sc.x0, sc.t_grid, sc.U, sc.cost), 1, rep
    )
    res["cost_gradient_transfer_s"] = median_time(
        lambda: crane3d.cost_gradient(sc.crane, sc.x0, sc.t_grid, sc.U, sc.cost), 1, rep
    )

    # The fast back end, the one the C++ comparison is made on. Python and C++ alternate,
    # round by round, and the ratio is the median of the rounds' ratios: timed minutes
    # apart on a shared machine, the two differed by up to 1.7x with no difference in the
    # work (callgrind: the binding adds under 1% to the instructions of one J). Nine rounds:
    # with five, one burst of load on a shared machine moved the median by 30%.
    def py_J():
        return crane3d.evaluate_cost(sc.crane, sc.x0, sc.t_grid, sc.U, sc.cost, method="dop853")

    def py_G():
        return crane3d.cost_gradient(sc.crane, sc.x0, sc.t_grid, sc.U, sc.cost, method="dop853")

    rounds = 3 if args.quick else 9
    pj, pg, cj, cg = [], [], [], []
    for _ in range(rounds):
        pj.append(median_time(py_J, 5, 3))
        pg.append(median_time(py_G, 5, 3))
        cpp = cpp_transfer_times(3, min_time=0.2)
        if cpp:
            cj.append(cpp["J"])
            cg.append(cpp["J_and_gradient"])
    res["J_transfer_dop853_s"] = float(np.median(pj))
    res["cost_gradient_transfer_dop853_s"] = float(np.median(pg))
    if cj:
        res["cpp_J_transfer_s"] = float(np.median(cj))
        res["cpp_J_and_gradient_transfer_s"] = float(np.median(cg))
        res["python_over_cpp_J"] = float(np.median(np.array(pj) / np.array(cj)))
        res["python_over_cpp_gradient"] = float(np.median(np.array(pg) / np.array(cg)))
    for k, v in res.items():
        print(f"{k:34s} {v:.4g}")
    if args.json:
        Path(args.json).write_text(json.dumps(res, indent=2))
    return res


if __name__ == "__main__":
    sys.exit(0 if main() else 1)
