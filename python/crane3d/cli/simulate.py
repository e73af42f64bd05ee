"""crane3d simulate: a scenario (the lab transfer, changed by a config file and flags) run
forward; its trajectory, or the measurement log its sensors would write, and a plot."""

from __future__ import annotations

import json
import math
import time
from pathlib import Path

import numpy as np

from ..errors import DomainError, SolverError
from ..names import INPUT_NAMES, STATE_NAMES
from .args import (
    MAX_N,
    MAX_SAMPLES,
    MAX_T,
    METHODS,
    RunError,
    UsageError,
    _array,
    _check_param,
    _cli_params,
    _float_arg,
    _int_arg,
    _integer,
    _make_crane,
    _oneline,
    _Outputs,
    _parse_noise,
    _real,
    _reject_constant,
    _show,
    _toml,
    _u_unit,
    _unknown,
)

CONFIG_KEYS = ("params", "x0", "T", "N", "U", "t_grid", "method", "rtol", "atol")


def _load_config(path_text: str) -> dict:
    path = Path(path_text)
    suffix = path.suffix.lower()
    if suffix not in (".toml", ".json"):
        raise UsageError(f"config '{path}' must be a .toml or .json file")
    if not path.exists():
        raise UsageError(f"config '{path}' does not exist")
    if path.is_dir():
        raise UsageError(f"config '{path}' is a directory, not a file")
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as e:
        raise UsageError(f"cannot read config '{path}': {_oneline(e)}") from None
    try:
        if suffix == ".json":
            cfg = json.loads(text, parse_constant=_reject_constant)
        else:
            cfg = _toml().loads(text)
    except RecursionError:
        raise UsageError(f"config '{path}' is nested too deeply") from None
    except ValueError as e:  # JSONDecodeError and TOMLDecodeError are ValueErrors
        raise UsageError(
            f"config '{path}' is not valid {suffix[1:].upper()}: {_oneline(e)}"
        ) from None
    if not isinstance(cfg, dict):
        raise UsageError(f"config '{path}' must be a table of settings, got a {type(cfg).__name__}")
    for key in cfg:
        if key == "x_ref":
            raise UsageError("config key 'x_ref' does not apply: simulate evaluates no cost")
        if key not in CONFIG_KEYS:
            raise _unknown("config key", key, CONFIG_KEYS)
    return cfg


def _build_problem(args) -> dict:
    """The lab 'transfer' scenario, changed by a config file, then by flags; every value
    checked, and T, N, U and t_grid consistent with each other."""
    from ..integrate import transfer_scenario

    cfg = _load_config(args.config) if args.config is not None else {}

    cfg_params = cfg.get("params", {})
    if not isinstance(cfg_params, dict):
        raise UsageError(f"params in the config must be a table, got {_show(cfg_params)}")
    params = {k: _check_param(k, v, " in the config") for k, v in cfg_params.items()}
    params.update(_cli_params(args))

    T = args.T if args.T is not None else cfg.get("T")
    T_from = "--T" if args.T is not None else "T"
    if T is not None:
        T = _real(T_from, T, lo=0.0, hi=MAX_T)
    N = args.N if args.N is not None else cfg.get("N")
    N_from = "--N" if args.N is not None else "N"
    if N is not None:
        N = _integer(N_from, N, 1, MAX_N)

    U = None
    if "U" in cfg:
        U = _array("U", cfg["U"], "a list of rows [u_x, u_y]", 2, width=2)
        if len(U) == 0 or len(U) > MAX_N:
            raise UsageError(f"U must have between 1 and {MAX_N} rows, got {len(U)}")
        if N is not None and len(U) != N:
            raise UsageError(f"U has {len(U)} rows but {N_from} = {N}")
        N = len(U)

    t_grid = None
    if "t_grid" in cfg:
        t_grid = _array("t_grid", cfg["t_grid"], "a list of N + 1 times", 1)
        if not 2 <= len(t_grid) <= MAX_N + 1:
            raise UsageError(f"t_grid must have between 2 and {MAX_N + 1} times, got {len(t_grid)}")
        if np.any(np.diff(t_grid) <= 0):
            raise UsageError("t_grid must be strictly increasing")
        if N is not None and len(t_grid) != N + 1:
            raise UsageError(f"t_grid has {len(t_grid)} times but N = {N} needs {N + 1}")
        N = len(t_grid) - 1
        span = float(t_grid[-1] - t_grid[0])
        if T is not None and not math.isclose(T, span, rel_tol=1e-9, abs_tol=1e-12):
            raise UsageError(f"{T_from} = {T:g} s but t_grid spans {span:g} s")
        if span > MAX_T:
            raise UsageError(f"t_grid must span at most {MAX_T:g} s, got {span:g}")

    N = 100 if N is None else N
    T = (5.0 if t_grid is None else float(t_grid[-1] - t_grid[0])) if T is None else T
    sc = transfer_scenario(N, T)
    if t_grid is None:
        t_grid = sc.t_grid

    if params.get("actuator") and U is None:
        raise UsageError(
            "with actuator=true the controls are normalised motor signals (about -1..1), but "
            "the default scenario's controls are forces in newtons: give U in a config file"
        )
    crane = _make_crane({**sc.params.to_dict(), **params})

    x0 = sc.x0
    if "x0" in cfg:
        x0 = _array("x0", cfg["x0"], "a list of 8 numbers", 1)
        if x0.shape != (8,):
            raise UsageError(f"x0 must have 8 entries, got {x0.size}")
        try:
            crane.rhs(x0, (sc.U if U is None else U)[0])
        except DomainError as e:
            raise UsageError(f"x0 is outside the model's domain: {_oneline(e)}") from None

    method = args.method if args.method is not None else cfg.get("method", "dop853")
    if method not in METHODS:
        raise UsageError(f"method must be one of {', '.join(METHODS)}; got {_show(method)}")
    rtol = args.rtol if args.rtol is not None else cfg.get("rtol", sc.rtol)
    rtol = _real("--rtol" if args.rtol is not None else "rtol", rtol, lo=0.0, hi=0.1)
    if rtol < 1e-14:  # below what double precision can deliver: the integrator would only grind
        raise UsageError(f"rtol must be >= 1e-14, got {rtol:g}")
    atol = args.atol if args.atol is not None else cfg.get("atol", sc.atol)
    atol = _real("--atol" if args.atol is not None else "atol", atol, lo=0.0, hi=1.0)

    return {
        "crane": crane,
        "x0": x0,
        "t_grid": np.asarray(t_grid, dtype=float),
        "U": sc.U if U is None else U,
        "method": method,
        "rtol": rtol,
        "atol": atol,
    }


TRAJECTORY_COLUMNS = ["t", *STATE_NAMES, *INPUT_NAMES]


def _write_trajectory(path: Path, r, fmt: str):
    t, x = r.t_eval, r.x_eval
    k = np.clip(np.searchsorted(r.t, t, side="right") - 1, 0, len(r.U) - 1)
    u = r.U[k]
    if fmt == "npz":
        with open(path, "wb") as f:
            np.savez(f, t=t, x=x, u=u, t_grid=r.t, U=r.U, columns=np.array(TRAJECTORY_COLUMNS))
    else:
        np.savetxt(
            path,
            np.column_stack([t, x, u]),
            delimiter=",",
            header=",".join(TRAJECTORY_COLUMNS),
            comments="",
            fmt="%.10g",
        )


def _measurement_inputs(args, prob, samples: int) -> tuple:
    """The sample times, the controls held from each to the next, the noise and the
    seed of --format measurements, all checked before anything is simulated."""
    from ..identify import excitation

    noise = _parse_noise(args.noise)
    t_grid = prob["t_grid"]
    t = np.linspace(t_grid[0], t_grid[-1], samples)
    if args.excitation is not None:
        if args.config is not None and "U" in _load_config(args.config):
            raise UsageError("--excitation replaces the controls: do not also give U")
        u_max = 15.0 if args.u_max is None else _real("--u-max", args.u_max, lo=0.0)
        T, dt = float(t[-1] - t[0]), float(t[1] - t[0])
        try:
            _, u = excitation(T=T, dt=dt, u_max=u_max, kind=args.excitation)
        except ValueError as e:
            raise UsageError(
                f"--excitation {args.excitation} over --T {T:g} s with --samples {samples} "
                f"(a sample every {dt:g} s) is not possible: {_oneline(e)}; it needs "
                f"{'--T >= 1 s and ' if args.excitation == 'multisine' else ''}"
                "a sample every 0.25 s or less (its band reaches 2 Hz)"
            ) from None
        u = u[: len(t)]
    else:
        if args.u_max is not None:
            raise UsageError("--u-max applies to --excitation only")
        k = np.clip(np.searchsorted(t_grid, t, side="right") - 1, 0, len(prob["U"]) - 1)
        u = prob["U"][k]
    seed = None if args.seed is None else _integer("--seed", args.seed, 0, 2**63 - 1)
    return t, u, noise, seed


def _simulate_measurements(prob, inputs, out) -> tuple:
    """The log a crane's sensors would write: controls resampled to the sample times and
    held from each to the next, as a logging drive applies them; outputs with noise."""
    from ..identify import simulate_run_log
    from ..integrate import simulate

    t, u, noise, seed = inputs
    method = prob["method"]
    try:
        data = simulate_run_log(
            prob["crane"], t, u, x0=prob["x0"], noise=noise, seed=seed, method=method,
            rtol=min(prob["rtol"], 1e-10), atol=min(prob["atol"], 1e-12),
        )  # fmt: skip
        run = simulate(
            prob["crane"], prob["x0"], t, u[:-1], t_eval=t, method=method,
            rtol=prob["rtol"], atol=prob["atol"],
        )  # fmt: skip
    except (DomainError, SolverError) as e:
        raise RunError(_oneline(e)) from None
    data.to_csv(out.stage("measurements.csv"))
    return data, run


def cmd_simulate(args) -> int:
    from ..integrate import simulate

    samples = _integer("--samples", args.samples, 2, MAX_SAMPLES)
    prob = _build_problem(args)
    if args.format != "measurements":
        for flag, v in (("--noise", args.noise), ("--seed", args.seed),
                        ("--excitation", args.excitation), ("--u-max", args.u_max)):  # fmt: skip
            if v is not None:
                raise UsageError(f"{flag} applies to --format measurements only")
    inputs = _measurement_inputs(args, prob, samples) if args.format == "measurements" else None
    out = _Outputs(args.out)
    try:
        crane = prob["crane"]
        t_grid = prob["t_grid"]
        t_eval = np.linspace(t_grid[0], t_grid[-1], samples)
        t0 = time.perf_counter()
        if args.format == "measurements":
            data, r = _simulate_measurements(prob, inputs, out)
        else:
            try:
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
            except (DomainError, SolverError) as e:
                raise RunError(_oneline(e)) from None
        wall = time.perf_counter() - t0
        if args.format != "measurements":
            _write_trajectory(out.stage(f"trajectory.{args.format}"), r, args.format)
        if not args.no_plot:
            from ..plots import plot_trajectory

            plot_trajectory(
                r, out.stage("trajectory.png"), title="crane3d simulate", u_unit=_u_unit(crane)
            )
        written = out.commit()
    except BaseException:
        out.abort()
        raise
    xf = r.x[-1]
    load = crane.payload_position(xf)
    sway = np.degrees(np.max(np.abs(r.x_eval[:, 2:4])))
    print(
        f"crane3d simulate: {len(r.U)} intervals over {t_grid[-1] - t_grid[0]:g} s, "
        f"{prob['method']}, rtol {prob['rtol']:g}"
    )
    if args.format == "measurements":
        print(
            f"  measurements          {len(data)} samples of {', '.join(data.outputs)}, "
            f"controls held between samples"
        )
    print(f"  final cart position   x_M = {xf[0]:.4f} m, y_M = {xf[1]:.4f} m")
    print(f"  final payload         ({load[0]:.4f}, {load[1]:.4f}, {load[2]:.4f}) m")
    print(f"  final rope angles     {np.degrees(xf[2]):.3f} deg, {np.degrees(xf[3]):.3f} deg")
    print(f"  max |rope angle|      {sway:.3f} deg")
    print(
        f"  solver                {r.stats['steps']} steps, {r.stats['rhs_evals']} F evals, "
        f"{wall * 1e3:.1f} ms"
    )
    for path in written:
        print(f"  wrote                 {path}")
    return 0


def add_parser(sub) -> None:
    s = sub.add_parser(
        "simulate",
        help="simulate a scenario and write its trajectory and a plot",
        description=(
            "Simulate the crane under piecewise-constant controls. Without options: the lab "
            "crane on the 'transfer' scenario (T = 5 s, N = 100 intervals, "
            "U_k = [12 sin(2 pi k/N) + 4, 8 cos(2 pi k/N)] N). A config file (TOML or JSON) "
            "may set params (a table of Params fields), x0, T, N, U (N rows of 2), t_grid "
            "(N + 1 increasing times spanning T), method, rtol, atol; flags override "
            "it. Unknown keys, wrong types and inconsistent T / N / U / t_grid are errors. "
            "With --set actuator=true the controls are normalised signals, so U must be "
            "given."
        ),
    )
    s.add_argument("--config", help="TOML or JSON file describing the scenario")
    s.add_argument(
        "--params",
        metavar="FILE",
        help="crane parameters from a JSON file: identification.json as 'crane3d identify' "
        "writes it, or an object of Params fields; --set overrides it",
    )
    s.add_argument("--T", type=_float_arg, help="horizon [s] (default 5)")
    s.add_argument(
        "--N", type=_int_arg, help=f"number of control intervals, 1..{MAX_N} (default 100)"
    )
    s.add_argument(
        "--set",
        action="append",
        metavar="NAME=VALUE",
        help="override a crane parameter, in its SI unit (docs/model.md), e.g. --set m_load=2 "
        "[kg] (repeatable)",
    )
    s.add_argument(
        "--method",
        choices=METHODS,
        help="integration method (default dop853, the fastest here; bdf for stiff friction; "
        "crane3d.simulate in Python defaults to bdf)",
    )
    s.add_argument("--rtol", type=_float_arg, help="relative tolerance [1] (default 1e-8)")
    s.add_argument(
        "--atol",
        type=_float_arg,
        help="absolute tolerance, in each state's unit (m, rad, m/s, rad/s; default 1e-10)",
    )
    s.add_argument(
        "--samples",
        type=_int_arg,
        default=501,
        help=f"output times, evenly spaced, 2..{MAX_SAMPLES} (default 501)",
    )
    s.add_argument(
        "--out",
        default="crane3d-out/simulate",
        help="output directory (default crane3d-out/simulate)",
    )
    s.add_argument(
        "--format",
        choices=["csv", "npz", "measurements"],
        default="csv",
        help="trajectory file (default csv), or measurements: a measurement log "
        "measurements.csv (t,u_x,u_y,x_M,y_M,beta_x,beta_y) at the --samples times, the "
        "input for 'crane3d identify'",
    )
    s.add_argument(
        "--noise",
        metavar="KEY=VALUE,...",
        help="measurements: Gaussian noise standard deviations in SI units (pos [m], vel "
        "[m/s], angle [rad], or an output name), angles also with a deg or rad suffix, "
        "e.g. pos=0.5e-3,angle=0.1deg",
    )
    s.add_argument("--seed", type=_int_arg, help="measurements: seed of the noise")
    s.add_argument(
        "--excitation",
        choices=["multisine", "prbs"],
        help="measurements: replace the controls by a persistently exciting input "
        "(crane3d.excitation) for identification",
    )
    s.add_argument(
        "--u-max",
        type=_float_arg,
        dest="u_max",
        help="measurements: bound of the --excitation input per axis [N] (default 15)",
    )
    s.add_argument("--no-plot", action="store_true", help="do not write the PNG plot")
    s.set_defaults(func=cmd_simulate)
