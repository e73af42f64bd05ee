"""The transfer OCP in CasADi, two ways, in the same run: multiple shooting with IPOPT
through crane3d.casadi.step_function, and the same OCP with the model written
symbolically in CasADi (bench/alternatives.py) and CasADi's CVODES integrator at the same
tolerances (rtol 1e-8, atol 1e-10), mapped over the N intervals. Both use IPOPT's exact
Hessian (what reaches the optimum; see docs/casadi.md) and are checked against
crane3d.optimize_transfer run to convergence. A third variant puts the symbolic model
under a fixed-step RK4 expression instead of CVODES (the fastest symbolic form; its
discretisation, not CVODES' tolerance, sets how close it gets to the optimum).

    .venv/bin/python bench/ocp_casadi.py             # prints a table, --json FILE for rows
    .venv/bin/python bench/ocp_casadi.py --repeat 3  # median of 3 solves per variant

bench/run.py runs it (full mode) and puts its rows in the benchmark table.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(HERE.parent / "examples"))


def symbolic_step(ca, crane, dt: float, N: int, rtol: float, atol: float):
    from alternatives import casadi_symbolic_model

    x, u, f = casadi_symbolic_model(ca, crane.params.to_dict())
    one = ca.integrator(
        "step",
        "cvodes",
        {"x": x, "p": u, "ode": f},
        0.0,
        dt,
        {
            "abstol": atol,
            "reltol": rtol,
        },
    )
    X = ca.MX.sym("x", 8, N)
    U = ca.MX.sym("u", 2, N)
    mapped = one.map(N)
    return ca.Function("symbolic_step", [X, U], [mapped(x0=X, p=U)["xf"]])


def symbolic_rk4_step(ca, crane, dt: float, N: int, substeps: int = 40):
    """The symbolic model under a fixed-step RK4 expression (SX, no adaptive integrator):
    the fastest symbolic variant; 40 substeps per 0.1 s interval are the fewest that
    stay near the optimum here (20 lose it)."""
    from alternatives import casadi_symbolic_model

    x, u, f = casadi_symbolic_model(ca, crane.params.to_dict())
    F = ca.Function("F", [x, u], [f])
    h, xk = dt / substeps, x
    for _ in range(substeps):
        k1 = F(xk, u)
        k2 = F(xk + h / 2 * k1, u)
        k3 = F(xk + h / 2 * k2, u)
        k4 = F(xk + h * k3, u)
        xk = xk + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    one = ca.Function("rk4", [x, u], [xk])
    X = ca.MX.sym("x", 8, N)
    U = ca.MX.sym("u", 2, N)
    return ca.Function("symbolic_rk4_step", [X, U], [one.map(N)(X, U)])


def run(repeat: int = 1, N: int = 50, T: float = 5.0, hessians=("exact",)) -> list:
    import casadi as ca
    from casadi_transfer_ocp import transfer_ocp

    import crane3d.casadi

    crane = crane3d.Crane()
    dt = T / N
    t0 = time.perf_counter()
    ref = crane3d.optimize_transfer(crane, T=T, N=N)
    t_ref = time.perf_counter() - t0
    variants = {
        "crane3d step_function": crane3d.casadi.step_function(crane, dt, n=N),
        "symbolic CasADi + CVODES": symbolic_step(ca, crane, dt, N, 1e-8, 1e-10),
        "symbolic CasADi + RK4 (40 substeps)": symbolic_rk4_step(ca, crane, dt, N),
    }
    rows = [
        {
            "name": "crane3d.optimize_transfer (single shooting, SQP + Gauss-Newton)",
            "time_s": t_ref,
            "J": ref.J,
            "iterations": ref.iterations,
        }
    ]
    for hess in hessians:
        for label, step in variants.items():
            times, out = [], None
            for _ in range(repeat):
                out = transfer_ocp(step, crane, T=T, N=N, hessian=hess)
                times.append(out[3]["time_s"])
            _, _, J, st = out
            rows.append(
                {
                    "name": f"IPOPT ({hess} Hessian), multiple shooting, {label}",
                    "variant": label,
                    "hessian": hess,
                    "time_s": float(np.median(times)),
                    "J": J,
                    "rel_diff_J": abs(J - ref.J) / ref.J,
                    "iterations": st["iterations"],
                    "status": st["status"],
                }
            )
    return rows


def table(rows: list) -> str:
    lines = [
        "| transfer OCP (N = 50) | time | iterations | J | vs optimize_transfer |",
        "|---|---|---|---|---|",
    ]
    for r in rows:
        rel = f"{r['rel_diff_J']:.1e}" if "rel_diff_J" in r else "reference"
        lines.append(
            f"| {r['name']} | {r['time_s']:.2f} s | {r['iterations']} | {r['J']:.8g} | {rel} |"
        )
    by = {(r.get("variant"), r.get("hessian")): r for r in rows}
    for hess in sorted({r["hessian"] for r in rows if "hessian" in r}):
        ours = by.get(("crane3d step_function", hess))
        theirs = by.get(("symbolic CasADi + CVODES", hess))
        if ours and theirs:
            lines.append(
                f"\n{hess} Hessian: crane3d / symbolic (CVODES) time = "
                f"{ours['time_s'] / theirs['time_s']:.3f} (target <= 2), J differs by "
                f"{abs(ours['J'] - theirs['J']) / theirs['J']:.1e} relative"
            )
        rk4 = by.get(("symbolic CasADi + RK4 (40 substeps)", hess))
        if ours and rk4:
            lines.append(
                f"\n{hess} Hessian: crane3d / symbolic (fixed-step RK4) time = "
                f"{ours['time_s'] / rk4['time_s']:.3f}, J differs by "
                f"{abs(ours['J'] - rk4['J']) / rk4['J']:.1e} relative"
            )
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeat", type=int, default=1)
    ap.add_argument("--json", default=None, help="write the rows to this file")
    ap.add_argument(
        "--limited-memory", action="store_true", help="also with IPOPT's limited-memory Hessian"
    )
    args = ap.parse_args(argv)
    hess = ("exact", "limited-memory") if args.limited_memory else ("exact",)
    rows = run(repeat=args.repeat, hessians=hess)
    print(table(rows))
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
