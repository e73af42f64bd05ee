"""Robust planning in one run: over rope_length in [0.4, 0.6] m x m_load in [0.5, 1.5] kg,
(0, 0) -> (1.0, 0.5) m, |u| <= 30 N, T = 5 s (N = 100):

- the nominal optimum, the robust optimum (mean and worst objective) and the ZV, ZVD and
  EI shapers, each evaluated on crane3d.evaluation_grid (25 x 9 cranes: the scenario
  points and three between each pair), with the planning time (the median of the plans'
  own wall time over --repeat);
- minimum time: the robust optimum's shortest T within 0.1 deg / 2 mm over that grid
  against the shortest shaped move that meets even 0.25 deg / 3 mm;
- Monte Carlo of 10,000 uniform samples of the robust plan (default executor).

    .venv/bin/python bench/bench_robust.py --repeat 3 --plot sensitivity.png --json FILE

The studies are crane3d.planning.studies, the ones `crane3d transfer --robust` and
`--T min` print. bench/run.py runs it and puts its rows in the benchmark table.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # see bench_python.py

import argparse  # noqa: E402
import json  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402

import crane3d  # noqa: E402
from crane3d.planning import studies  # noqa: E402

UNC = {"rope_length": (0.4, 0.6), "m_load": (0.5, 1.5)}
REQUEST = dict(start=(0.0, 0.0), target=(1.0, 0.5), T=5.0, N=100, u_max=30.0)


def run(repeat: int = 3, plot: str | None = None, mc_n: int = 10_000) -> dict:
    """The studies `crane3d transfer --robust` and `--T min` run (crane3d.planning.studies),
    on the request above, with both objectives and repeated plans for the timing."""
    crane = crane3d.Crane()
    cmp = studies.robust_comparison(
        crane, UNC, **REQUEST, objectives=("mean", "worst"), repeat=repeat
    )
    rows = []
    for row in cmp.rows:
        rep, plan = row.report, row.plan
        rows.append(
            {
                "method": row.name,
                "worst_sway_deg": rep.worst_sway,
                "mean_sway_deg": rep.mean_sway,
                "worst_error_mm": 1e3 * rep.worst_error,
                "mean_error_mm": 1e3 * rep.mean_error,
                "max_u": float(np.abs(plan.U).max()),
                "plan_s": row.plan_time,
                "evaluations": plan.function_evals,
                "scenarios": len(plan.scenarios) if plan.scenarios is not None else 1,
            }
        )
    res = {"grid_points": len(cmp.points), "table": rows}
    if plot:
        curve = crane3d.sensitivity_curve(cmp.plans(), "rope_length", np.linspace(0.38, 0.62, 49))
        curve.plot(plot, tolerance=0.1, title="residual sway against rope length (m_load 1 kg)")
    mt = studies.minimum_time_study(
        crane,
        UNC,
        REQUEST["start"],
        REQUEST["target"],
        REQUEST["u_max"],
        0.1,
        2e-3,
        shaped_tol=(0.25, 3e-3),
        shaped_T_min=3.0,
    )
    res["min_time"] = {
        "T": mt.optimum.T,
        "bracket": list(mt.optimum.bracket),
        "worst_sway_deg": mt.optimum.report.worst_sway,
        "worst_error_mm": 1e3 * mt.optimum.report.worst_error,
        "search_s": mt.optimum.wall_time,
        "tries": len(mt.optimum.history),
    }
    res["shaped_min_time"] = {
        k: None
        if s is None
        else {
            "T": s.T,
            "worst_sway_deg": s.report.worst_sway,
            "worst_error_mm": 1e3 * s.report.worst_error,
        }
        for k, s in mt.shaped.items()
    }
    robust = cmp.plans()["robust (mean)"]
    t0 = time.perf_counter()
    mc = crane3d.monte_carlo(robust, distribution=UNC, n=mc_n, seed=1)
    res["monte_carlo"] = {
        "n": mc_n,
        "wall_s": time.perf_counter() - t0,
        "worst_sway_deg": float(np.nanmax(mc.residual_sway)),
        "p99_sway_deg": float(np.nanquantile(mc.residual_sway, 0.99)),
        "worst_error_mm": 1e3 * float(np.nanmax(mc.final_error)),
        "failures": len(mc.failures),
    }
    return res


def table(res: dict) -> str:
    lines = [
        f"Robust planning, (0, 0) → (1.0, 0.5) m in T = 5 s, N = 100, \\|u\\| ≤ 30 N, over rope "
        f"0.4–0.6 m × payload 0.5–1.5 kg, evaluated on {res['grid_points']} cranes (25 × 9: "
        "the scenario points and three between each pair):",
        "",
        "| plan | worst sway [deg] | mean sway [deg] | worst error [mm] | mean error [mm] "
        "| max \\|u\\| [N] | planning [s] |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in res["table"]:
        lines.append(
            f"| {r['method']} | {r['worst_sway_deg']:.3g} | {r['mean_sway_deg']:.3g} | "
            f"{r['worst_error_mm']:.3g} | {r['mean_error_mm']:.3g} | {r['max_u']:.3g} | "
            f"{r['plan_s']:.2f} |"
        )
    mt = res["min_time"]
    lines += [
        "",
        "| shortest move over the same set | T [s] | worst sway [deg] | worst error [mm] |",
        "|---|---|---|---|",
        f"| robust optimum, ≤ 0.1 deg and ≤ 2 mm | {mt['T']:.3f} | {mt['worst_sway_deg']:.3g} "
        f"| {mt['worst_error_mm']:.3g} |",
    ]
    for k, s in res["shaped_min_time"].items():
        if s is None:
            lines.append(f"| {k.upper()} shaped, ≤ 0.25 deg and ≤ 3 mm | > 12 | | |")
        else:
            lines.append(
                f"| {k.upper()} shaped, ≤ 0.25 deg and ≤ 3 mm | {s['T']:.3f} | "
                f"{s['worst_sway_deg']:.3g} | {s['worst_error_mm']:.3g} |"
            )
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--json")
    ap.add_argument("--plot")
    ap.add_argument("--mc", type=int, default=10_000, help="Monte Carlo samples")
    args = ap.parse_args(argv)
    res = run(args.repeat, args.plot, args.mc)
    print(table(res))
    print(json.dumps({k: v for k, v in res.items() if k != "table"}, indent=1))
    if args.json:
        with open(args.json, "w") as f:
            json.dump(res, f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
