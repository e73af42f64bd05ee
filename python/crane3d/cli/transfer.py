"""crane3d transfer: the optimal anti-sway transfer next to bang-coast-bang and input
shaping; with --robust, the plans over a box of crane parameters; with --T min, the
shortest transfer times (the studies of crane3d.planning.studies)."""

from __future__ import annotations

import math
import time

import numpy as np

from .. import _core
from ..errors import DomainError, SolverError
from ..planning import studies
from ..planning.evaluation import sensitivity_curve
from ..planning.planner import compare_transfers
from ..planning.scenarios import _points, evaluation_grid, scenario_set
from ..planning.settings import UncertaintyError, default_u_max
from .args import (
    MAX_SETTLE,
    MAX_TRANSFER_N,
    MAX_TRANSFER_T,
    RunError,
    UsageError,
    _cli_params,
    _float_arg,
    _int_arg,
    _integer,
    _make_crane,
    _oneline,
    _Outputs,
    _progress,
    _real,
    _u_unit,
)

# The GIF is most of a default transfer's run time; 6 frames per second still show about
# 8 per swing of the 0.5 m rope (period 1.4 s), and 80 dpi keeps the labels legible.
ANIMATION_FPS = 6
ANIMATION_DPI = 80
MAX_SHAPED_T = studies.SHAPED_T_MAX  # --T min: how far the shapers' durations are searched [s]


def cmd_transfer(args) -> int:
    if args.robust is not None or args.T == "min":
        return _cmd_transfer_robust(args)
    for flag, given in (("--objective", args.objective != "mean"), ("--samples", args.samples)):
        if given:
            raise UsageError(f"{flag} applies with --robust only")
    start = [_real("--start", v) for v in args.start]
    target = [_real("--target", v) for v in args.target]
    T = _real("--T", args.T, lo=0.0, hi=MAX_TRANSFER_T)
    settle = _real("--settle", args.settle, lo=0.0, hi=MAX_SETTLE)
    if args.N is not None:
        N = _integer("--N", args.N, 2, MAX_TRANSFER_N)
    else:
        N = max(2, int(round(T * 10)))  # <= MAX_TRANSFER_N, since T <= MAX_TRANSFER_T
    if args.animation is not None and (args.no_plot or args.no_animation):
        why = "--no-plot" if args.no_plot else "--no-animation"
        raise UsageError(f"--animation cannot apply with {why}")
    crane = _make_crane({**_core.Params().to_dict(), **_cli_params(args)})
    u_max = default_u_max(crane)
    if args.u_max is not None:
        u_max = _real("--u-max", args.u_max, lo=0.0)
    out = _Outputs(args.out)
    try:
        print(
            f"crane3d transfer: ({start[0]:g}, {start[1]:g}) m -> "
            f"({target[0]:g}, {target[1]:g}) m in T = {T:g} s, N = {N}, "
            f"|u| <= {u_max:g}, settling window {settle:g} s"
        )
        t0 = time.perf_counter()
        _progress(
            args,
            f"simulating bang-coast-bang, ZV and ZVD over T + {settle:g} s and optimising "
            f"{N} controls (SQP, then Gauss-Newton)",
        )
        try:
            cmp = compare_transfers(
                crane, start, target, T, N, u_max, settle=settle, progress=not args.quiet
            )
        except (DomainError, SolverError, ValueError) as e:
            # ValueError: TransferInfeasibleError, found by simulating the request
            raise RunError(_oneline(e)) from None
        print()
        print(cmp.table())
        print(f"(max |u| in {_u_unit(crane)[1:-1]})")
        opt = cmp.results["optimal (SQP)"]
        print(
            f"\noptimiser: {opt.iterations} iterations, {opt.function_evals} evaluations of "
            f"the terminal state and its sensitivities, {opt.wall_time:.2f} s; {opt.message}"
        )
        if not args.no_plot:
            from ..plots import animate_transfer, plot_trajectory

            runs = {label: r.run for label, r in cmp.results.items()}
            _progress(args, f"writing the plot to {out.dir / 'transfer.png'}")
            plot_trajectory(
                runs,
                out.stage("transfer.png"),
                title=f"transfer in T = {T:g} s, |u| <= {u_max:g}",
                u_unit=_u_unit(crane),
            )
            if not args.no_animation:
                pick = {
                    k: cmp.results[k] for k in ("bang-coast-bang", "ZV shaped", "optimal (SQP)")
                }
                from matplotlib import animation

                name = "transfer.gif"
                if args.animation == "mp4":
                    if animation.writers.is_available("ffmpeg"):
                        name = "transfer.mp4"
                    else:
                        print("no MP4 writer (ffmpeg) found: writing a GIF instead")
                frames = int(math.ceil((T + settle) * ANIMATION_FPS))
                _progress(
                    args,
                    f"writing the animation to {out.dir / name} ({frames} frames, "
                    f"{ANIMATION_FPS} per second; --no-animation skips it)",
                )
                animate_transfer(pick, crane, out.stage(name), fps=ANIMATION_FPS, dpi=ANIMATION_DPI)
        written = out.commit()
    except BaseException:
        out.abort()
        raise
    for path in written:
        print(f"wrote {path}")
    print(f"total {time.perf_counter() - t0:.1f} s")
    return 0


def _cmd_transfer_robust(args) -> int:
    start = [_real("--start", v) for v in args.start]
    target = [_real("--target", v) for v in args.target]
    settle = _real("--settle", args.settle, lo=0.0, hi=MAX_SETTLE)
    minimum = args.T == "min"
    T = None if minimum else _real("--T", args.T, lo=0.0, hi=MAX_TRANSFER_T)
    sway_tol = _real("--sway-tol", args.sway_tol, lo=0.0)
    error_tol = _real("--error-tol", args.error_tol, lo=0.0) * 1e-3
    if args.samples is not None:
        _integer("--samples", args.samples, 1, 50)
    if args.robust is None:
        for flag, given in (("--objective", args.objective != "mean"), ("--samples", args.samples)):
            if given:
                raise UsageError(f"{flag} applies with --robust only")
    if minimum and args.N is not None:
        raise UsageError("--N does not apply with --T min (it plans 20 intervals per second)")
    if args.animation is not None:
        raise UsageError("--animation applies without --robust and --T min only")
    crane = _make_crane({**_core.Params().to_dict(), **_cli_params(args)})
    u_max = default_u_max(crane)
    if args.u_max is not None:
        u_max = _real("--u-max", args.u_max, lo=0.0)
    unc = _parse_robust(args.robust) if args.robust is not None else None
    try:
        points = (
            evaluation_grid(crane, unc, args.samples)
            if unc is not None
            else _points(crane, None, None)
        )
        if unc is not None:
            scenario_set(crane, unc, args.samples)
    except UncertaintyError as e:
        raise UsageError(f"--robust: {_oneline(e)}") from None
    out = _Outputs(args.out)
    quiet = args.quiet
    t0 = time.perf_counter()
    try:
        where = (
            f"over {len(points)} cranes of "
            + ", ".join(f"{k} in [{a:g}, {b:g}]" for k, (a, b) in unc.items())
            if unc
            else "on the nominal crane"
        )
        print(
            f"crane3d transfer: ({start[0]:g}, {start[1]:g}) m -> ({target[0]:g}, "
            f"{target[1]:g}) m, |u| <= {u_max:g}, evaluated {where} "
            f"(settling window {settle:g} s)"
        )
        try:
            if minimum:
                _minimum_time(
                    args, crane, start, target, u_max, unc, settle, sway_tol, error_tol, out
                )
            else:
                N = args.N if args.N is not None else max(2, int(round(T * 20)))
                N = _integer("--N", N, 2, MAX_TRANSFER_N)
                cmp = studies.robust_comparison(
                    crane,
                    unc,
                    start,
                    target,
                    T,
                    N,
                    u_max,
                    samples=args.samples,
                    objectives=(args.objective,),
                    settle=settle,
                    points=points,
                    progress=not quiet,
                )
                for shaper, why in cmp.skipped.items():
                    print(f"{shaper.upper()}: {why}")
                print()
                print(cmp.table(_u_unit(crane)))
                rows = list(cmp.plans().items())
                if unc is not None:
                    best = rows[1][1]
                    print(
                        f"\nrobust plan: {len(best.scenarios)} scenarios, "
                        f"{best.function_evals} evaluations, {best.wall_time:.2f} s, "
                        f"{best.rejected_trials} rejected trial points; {best.message}"
                    )
                    _write_controls(out.stage("robust_controls.csv"), best)
                if not args.no_plot:
                    _robust_plots(crane, unc, rows, out, settle, sway_tol)
        except (DomainError, SolverError, ValueError) as e:
            raise RunError(_oneline(e)) from None
        written = out.commit()
    except BaseException:
        out.abort()
        raise
    for path in written:
        print(f"wrote {path}")
    print(f"total {time.perf_counter() - t0:.1f} s")
    return 0


def _write_controls(path, plan) -> None:
    with open(path, "w") as f:
        f.write("# t_start [s], u_x, u_y: piecewise constant on [t_k, t_k+1)\n")
        f.write(f"# T = {plan.t_grid[-1]:.17g}\n")
        f.write("t,u_x,u_y\n")
        for t, u in zip(plan.t_grid[:-1], plan.U):
            f.write(f"{t:.17g},{u[0]:.17g},{u[1]:.17g}\n")


def _robust_plots(crane, unc, rows, out, settle, tolerance) -> None:
    from ..plots import plot_trajectory

    param = "rope_length" if unc is None or "rope_length" in unc else next(iter(unc))
    nominal = crane.params.to_dict()[param]
    # the box itself: beyond it a parameter may leave its valid range (a mass below 0)
    lo, hi = unc[param] if unc and param in unc else (0.8 * nominal, 1.2 * nominal)
    values = np.linspace(lo, hi, 49)
    curve = sensitivity_curve(dict(rows), param, values, crane=crane, settle=settle)
    curve.plot(
        out.stage("sensitivity.png"),
        tolerance=tolerance,
        title=f"residual sway against {param} (others nominal)",
    )
    plot_trajectory(
        {name: p.run for name, p in rows},
        out.stage("transfer.png"),
        title="transfers on the nominal crane",
        u_unit=_u_unit(crane),
    )


def _minimum_time(args, crane, start, target, u_max, unc, settle, sway_tol, error_tol, out) -> None:
    print(
        f"shortest T with <= {sway_tol:g} deg residual sway and <= {1e3 * error_tol:g} mm "
        f"final error"
    )
    study = studies.minimum_time_study(
        crane,
        unc,
        start,
        target,
        u_max,
        sway_tol,
        error_tol,
        samples=args.samples,
        objective=args.objective,
        settle=settle,
        shaped_T_max=MAX_SHAPED_T,
        progress=not args.quiet,
    )
    print()
    print(study.table())
    r = study.optimum
    rows = study.rows()
    _write_controls(out.stage("min_time_controls.csv"), r.plan)
    if not args.no_plot:
        from ..plots import plot_trajectory

        plot_trajectory(
            {n: m.plan.run for n, m in rows if m is not None},
            out.stage("transfer.png"),
            title="shortest transfers",
            u_unit=_u_unit(crane),
        )


def _time_arg(text: str):
    if text.strip().lower() == "min":
        return "min"
    return _float_arg(text)


def _parse_robust(text: str) -> dict:
    """NAME=LO:HI,NAME=LO:HI -> {name: (lo, hi)}; the names and intervals are checked by
    crane3d.scenario_set (UncertaintyError), the syntax here."""
    out = {}
    for item in text.split(","):
        name, sep, band = item.partition("=")
        lo, colon, hi = band.partition(":")
        if not sep or not colon or not name.strip():
            raise UsageError(f"--robust expects NAME=LO:HI[,NAME=LO:HI...], got '{item}'")
        if name.strip() in out:
            raise UsageError(f"--robust names '{name.strip()}' twice")
        try:
            out[name.strip()] = (float(lo), float(hi))
        except ValueError:
            raise UsageError(f"--robust: '{item}' needs numbers LO:HI") from None
    return out


def add_parser(sub) -> None:
    tr = sub.add_parser(
        "transfer",
        help="optimal anti-sway transfer compared with bang-coast-bang and input shaping",
        description=(
            "Move the load from START to TARGET in T seconds and leave it hanging still: the "
            "optimum over piecewise-constant controls (SQP on the terminal sensitivities) "
            "next to an unshaped bang-coast-bang move and its ZV / ZVD-shaped versions, all "
            "with the same T and bound, measured on the full model including a free "
            "settling window after T. Prints the table, writes transfer.png and an "
            "animation transfer.gif. With --robust, plans over a box of crane parameters "
            "and compares the plans over it (with the EI shaper too); with --T min, finds "
            "the shortest T that meets a sway and position tolerance."
        ),
    )
    tr.add_argument(
        "--start",
        type=_float_arg,
        nargs=2,
        default=(0.0, 0.0),
        metavar=("X", "Y"),
        help="start cart position [m] (default 0 0)",
    )
    tr.add_argument(
        "--target",
        type=_float_arg,
        nargs=2,
        default=(1.0, 0.5),
        metavar=("X", "Y"),
        help="target cart position [m] (default 1 0.5)",
    )
    tr.add_argument(
        "--T",
        type=_time_arg,
        default=5.0,
        help=f"transfer time [s], up to {MAX_TRANSFER_T:g} (default 5), or 'min': the "
        "shortest T that meets --sway-tol and --error-tol (over --robust's set when given), "
        "next to the shortest T at which each shaper does",
    )
    tr.add_argument(
        "--robust",
        metavar="NAME=LO:HI,...",
        help="plan over an uncertainty box of crane parameters, e.g. "
        "rope_length=0.4:0.6,m_load=0.5:1.5, and compare the nominal optimum, the robust "
        "one and the ZV / ZVD / EI shapers over it; writes sensitivity.png",
    )
    tr.add_argument(
        "--objective",
        choices=["mean", "worst"],
        default="mean",
        help="robust plan: minimise the mean or the worst scenario's terminal cost (default mean)",
    )
    tr.add_argument(
        "--samples",
        type=_int_arg,
        help="robust plan: levels per parameter of the scenario grid (default 7 for "
        "rope_length, 3 for others)",
    )
    tr.add_argument(
        "--sway-tol",
        type=_float_arg,
        dest="sway_tol",
        default=0.1,
        help="--T min: residual sway tolerance [deg] (default 0.1)",
    )
    tr.add_argument(
        "--error-tol",
        type=_float_arg,
        dest="error_tol",
        default=2.0,
        help="--T min: final position tolerance [mm] (default 2)",
    )
    tr.add_argument(
        "--N",
        type=_int_arg,
        help=f"control intervals, 2..{MAX_TRANSFER_N} (default 10 per second)",
    )
    tr.add_argument(
        "--u-max",
        type=_float_arg,
        dest="u_max",
        help="bound on |u| per axis: forces [N], or normalised signals [1] with --set "
        "actuator=true (default 30 N or 1.0)",
    )
    tr.add_argument(
        "--settle",
        type=_float_arg,
        default=5.0,
        help=f"free settling window [s], up to {MAX_SETTLE:g} (default 5)",
    )
    tr.add_argument(
        "--set",
        action="append",
        metavar="NAME=VALUE",
        help="override a crane parameter, in its SI unit (docs/model.md; repeatable), e.g. "
        "--set actuator=true",
    )
    tr.add_argument(
        "--out",
        default="crane3d-out/transfer",
        help="output directory (default crane3d-out/transfer)",
    )
    tr.add_argument(
        "--params",
        metavar="FILE",
        help="crane parameters from a JSON file: identification.json as 'crane3d identify' "
        "writes it, or an object of Params fields; --set overrides it",
    )
    tr.add_argument("--no-plot", action="store_true", help="write no pictures")
    tr.add_argument(
        "--animation",
        choices=["gif", "mp4"],
        help="animation format (default gif; MP4 needs ffmpeg, GIF uses Pillow)",
    )
    tr.add_argument("--no-animation", action="store_true", help="skip the animation")
    tr.add_argument("--quiet", action="store_true", help="no progress lines")
    tr.set_defaults(func=cmd_transfer)
