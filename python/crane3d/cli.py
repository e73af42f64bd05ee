"""crane3d command line: simulate the crane and write its trajectory and a plot."""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from . import _core
from .errors import DomainError, ParameterError, SolverError
from .integrate import QuadraticCost, simulate, transfer_scenario


def _load_config(path: Path) -> dict:
    text = path.read_text()
    if path.suffix.lower() == ".json":
        return json.loads(text)
    try:
        import tomllib
    except ModuleNotFoundError:  # Python < 3.11
        try:
            import tomli as tomllib
        except ModuleNotFoundError as e:
            raise SystemExit("reading TOML needs Python >= 3.11 or the 'tomli' package") from e
    return tomllib.loads(text)


def _parse_set(items) -> dict:
    out = {}
    for item in items or []:
        name, sep, value = item.partition("=")
        if not sep:
            raise SystemExit(f"--set expects name=value, got '{item}'")
        v = value.strip()
        if v.lower() in ("true", "false"):
            out[name.strip()] = v.lower() == "true"
        else:
            try:
                out[name.strip()] = float(v)
            except ValueError:
                out[name.strip()] = v
        continue
    return out


def _build_problem(args) -> dict:
    """The lab 'transfer' scenario, changed by a config file, then by flags."""
    cfg = _load_config(Path(args.config)) if args.config else {}
    T = float(args.T if args.T is not None else cfg.get("T", 5.0))
    N = int(args.N if args.N is not None else cfg.get("N", 100))
    sc = transfer_scenario(N, T)
    params = {**sc.params.to_dict(), **cfg.get("params", {}), **_parse_set(args.set)}
    x0 = np.asarray(cfg.get("x0", sc.x0), dtype=float)
    U = np.asarray(cfg["U"], dtype=float) if "U" in cfg else sc.U
    if U.shape != (N, 2):
        raise SystemExit(f"U in the config must have shape ({N}, 2), got {U.shape}")
    t_grid = np.asarray(cfg["t_grid"], dtype=float) if "t_grid" in cfg else sc.t_grid
    return {
        "crane": _core.Crane(**params),
        "x0": x0,
        "t_grid": t_grid,
        "U": U,
        "method": args.method or cfg.get("method", "bdf"),
        "rtol": float(args.rtol if args.rtol is not None else cfg.get("rtol", sc.rtol)),
        "atol": float(args.atol if args.atol is not None else cfg.get("atol", sc.atol)),
        "cost": sc.cost
        if "x_ref" not in cfg
        else QuadraticCost(sc.cost.Q, sc.cost.R, sc.cost.Qf, cfg["x_ref"]),
    }


def _write_trajectory(path: Path, r, fmt: str) -> Path:
    t, x = r.t_eval, r.x_eval
    k = np.clip(np.searchsorted(r.t, t, side="right") - 1, 0, len(r.U) - 1)
    u = r.U[k]
    names = [
        "t",
        "x_M",
        "y_M",
        "alpha_x",
        "alpha_y",
        "xdot_M",
        "ydot_M",
        "alphadot_x",
        "alphadot_y",
        "u_x",
        "u_y",
    ]
    if fmt == "npz":
        out = path.with_suffix(".npz")
        np.savez(out, t=t, x=x, u=u, t_grid=r.t, U=r.U, columns=np.array(names))
    else:
        out = path.with_suffix(".csv")
        np.savetxt(
            out,
            np.column_stack([t, x, u]),
            delimiter=",",
            header=",".join(names),
            comments="",
            fmt="%.10g",
        )
    return out


def cmd_simulate(args) -> int:
    prob = _build_problem(args)
    crane = prob["crane"]
    t_grid = prob["t_grid"]
    t_eval = np.linspace(t_grid[0], t_grid[-1], args.samples)
    t0 = time.perf_counter()
    r = simulate(
        crane,
        prob["x0"],
        t_grid,
        prob["U"],
        t_eval=t_eval,
        method=prob["method"],
        rtol=prob["rtol"],
        atol=prob["atol"],
    )
    wall = time.perf_counter() - t0
    out_dir = Path(args.out)
    out_dir.mkdir(parents=True, exist_ok=True)
    traj = _write_trajectory(out_dir / "trajectory", r, args.format)
    xf = r.x[-1]
    load = crane.payload_position(xf)
    sway = np.degrees(np.max(np.abs(r.x_eval[:, 2:4])))
    print(
        f"crane3d simulate: {len(prob['U'])} intervals over {t_grid[-1] - t_grid[0]:g} s, "
        f"{prob['method']}, rtol {prob['rtol']:g}"
    )
    print(f"  final cart position   x_M = {xf[0]:.4f} m, y_M = {xf[1]:.4f} m")
    print(f"  final payload         ({load[0]:.4f}, {load[1]:.4f}, {load[2]:.4f}) m")
    print(f"  final rope angles     {np.degrees(xf[2]):.3f} deg, {np.degrees(xf[3]):.3f} deg")
    print(f"  max |rope angle|      {sway:.3f} deg")
    print(
        f"  solver                {r.stats['steps']} steps, {r.stats['rhs_evals']} F evals, "
        f"{wall * 1e3:.1f} ms"
    )
    print(f"  wrote                 {traj}")
    if not args.no_plot:
        from .plots import plot_trajectory

        png = out_dir / "trajectory.png"
        plot_trajectory(r, png, title="crane3d simulate")
        print(f"  wrote                 {png}")
    return 0


def cmd_transfer(args) -> int:
    from .transfer import compare_transfers, default_u_max

    params = {**_core.Params().to_dict(), **_parse_set(args.set)}
    crane = _core.Crane(**params)
    u_max = args.u_max if args.u_max is not None else default_u_max(crane)
    N = args.N if args.N is not None else max(2, int(round(args.T * 10)))
    print(
        f"crane3d transfer: ({args.start[0]:g}, {args.start[1]:g}) m -> "
        f"({args.target[0]:g}, {args.target[1]:g}) m in T = {args.T:g} s, N = {N}, "
        f"|u| <= {u_max:g}, settling window {args.settle:g} s"
    )
    t0 = time.perf_counter()
    cmp = compare_transfers(
        crane,
        args.start,
        args.target,
        args.T,
        N,
        u_max,
        settle=args.settle,
        progress=not args.quiet,
    )
    print()
    print(cmp.table())
    opt = cmp.results["optimal (L-BFGS-B)"]
    print(
        f"\noptimiser: {opt.iterations} iterations, {opt.function_evals} cost+gradient "
        f"evaluations, {opt.wall_time:.2f} s; {opt.message}"
    )
    out_dir = Path(args.out)
    out_dir.mkdir(parents=True, exist_ok=True)
    if not args.no_plot:
        from .plots import animate_transfer, plot_trajectory

        runs = {}
        for label, r in cmp.results.items():
            runs[label] = r.run
        png = out_dir / "transfer.png"
        plot_trajectory(runs, png, title=f"transfer in T = {args.T:g} s, |u| <= {u_max:g}")
        print(f"wrote {png}")
        if not args.no_animation:
            pick = {
                k: cmp.results[k] for k in ("bang-coast-bang", "ZV shaped", "optimal (L-BFGS-B)")
            }
            from matplotlib import animation

            path = out_dir / "transfer.gif"
            if args.animation == "mp4":
                if animation.writers.is_available("ffmpeg"):
                    path = out_dir / "transfer.mp4"
                else:
                    print("no MP4 writer (ffmpeg) found: writing a GIF instead")
            print(f"wrote {animate_transfer(pick, crane, path)}")
    print(f"total {time.perf_counter() - t0:.1f} s")
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="crane3d",
        description="Dynamics of a 3D overhead crane: simulate it, optimise its moves.",
    )
    sub = p.add_subparsers(dest="command", metavar="COMMAND")
    s = sub.add_parser(
        "simulate",
        help="simulate a scenario and write its trajectory and a plot",
        description=(
            "Simulate the crane under piecewise-constant controls. Without options: the lab "
            "crane on the 'transfer' scenario (T = 5 s, N = 100 intervals, "
            "U_k = [12 sin(2 pi k/N) + 4, 8 cos(2 pi k/N)] N). A config file (TOML or JSON) "
            "may set params (a table of Params fields), x0, T, N, U (N rows of 2), t_grid, "
            "method, rtol, atol; flags override it."
        ),
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    s.add_argument("--config", help="TOML or JSON file describing the scenario")
    s.add_argument("--T", type=float, help="horizon [s] (default 5)")
    s.add_argument("--N", type=int, help="number of control intervals (default 100)")
    s.add_argument(
        "--set",
        action="append",
        metavar="NAME=VALUE",
        help="override a crane parameter, e.g. --set m_load=2 (repeatable)",
    )
    s.add_argument("--method", choices=["bdf", "adams"], help="integration method (default bdf)")
    s.add_argument("--rtol", type=float, help="relative tolerance (default 1e-8)")
    s.add_argument("--atol", type=float, help="absolute tolerance (default 1e-10)")
    s.add_argument("--samples", type=int, default=501, help="output times, evenly spaced")
    s.add_argument("--out", default="crane3d-out", help="output directory")
    s.add_argument("--format", choices=["csv", "npz"], default="csv", help="trajectory file")
    s.add_argument("--no-plot", action="store_true", help="do not write the PNG plot")
    s.set_defaults(func=cmd_simulate)

    tr = sub.add_parser(
        "transfer",
        help="optimal anti-sway transfer compared with bang-coast-bang and input shaping",
        description=(
            "Move the load from START to TARGET in T seconds and leave it hanging still: the "
            "optimum over piecewise-constant controls (L-BFGS-B with adjoint gradients) "
            "next to an unshaped bang-coast-bang move and its ZV / ZVD-shaped versions, all "
            "with the same T and bound, measured on the full model including a free "
            "settling window after T. Prints the table, writes transfer.png and an "
            "animation transfer.gif."
        ),
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    tr.add_argument(
        "--start",
        type=float,
        nargs=2,
        default=(0.0, 0.0),
        metavar=("X", "Y"),
        help="start cart position [m]",
    )
    tr.add_argument(
        "--target",
        type=float,
        nargs=2,
        default=(1.0, 0.5),
        metavar=("X", "Y"),
        help="target cart position [m]",
    )
    tr.add_argument("--T", type=float, default=5.0, help="transfer time [s]")
    tr.add_argument("--N", type=int, help="control intervals (default: 10 per second)")
    tr.add_argument(
        "--u-max",
        type=float,
        dest="u_max",
        help="bound on |u| per axis (default 30 N, or 1.0 for actuator signals)",
    )
    tr.add_argument("--settle", type=float, default=5.0, help="free settling window [s]")
    tr.add_argument(
        "--set",
        action="append",
        metavar="NAME=VALUE",
        help="override a crane parameter (repeatable), e.g. --set actuator=true",
    )
    tr.add_argument("--out", default="crane3d-out", help="output directory")
    tr.add_argument("--no-plot", action="store_true", help="write no pictures")
    tr.add_argument(
        "--animation",
        choices=["gif", "mp4"],
        default="gif",
        help="animation format (MP4 needs ffmpeg; GIF uses Pillow)",
    )
    tr.add_argument("--no-animation", action="store_true", help="skip the animation")
    tr.add_argument("--quiet", action="store_true", help="no progress lines")
    tr.set_defaults(func=cmd_transfer)
    return p


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        return args.func(args)
    except (DomainError, ParameterError, SolverError, ValueError, TypeError) as e:
        print(f"crane3d {args.command}: error: {e}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
