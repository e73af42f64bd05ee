"""crane3d identify: crane parameters fitted to a logged run, with their standard errors."""

from __future__ import annotations

import json
import math
import sys

from .. import _core
from ..errors import DomainError, SolverError
from .args import (
    METHODS,
    RunError,
    UsageError,
    _cli_params,
    _fail,
    _float_arg,
    _int_arg,
    _integer,
    _make_crane,
    _oneline,
    _Outputs,
    _parse_noise,
    _real,
    _unknown,
)


def cmd_identify(args) -> int:
    from ..identify import RunLogError, load_run_log

    fit = tuple(n.strip() for n in args.fit.split(",") if n.strip())
    known = _core.Crane.param_names
    for n in fit:
        if n not in known:
            raise _unknown("parameter in --fit", n, known)
    if not fit:
        raise UsageError("--fit needs at least one parameter name")
    if len(set(fit)) != len(fit):
        raise UsageError(f"--fit lists a parameter twice: {args.fit}")
    rtol = _real("--rtol", args.rtol, lo=0.0, hi=0.1)
    atol = _real("--atol", args.atol, lo=0.0, hi=1.0)
    max_iterations = _integer("--max-iterations", args.max_iterations, 1, 100_000)
    noise = _parse_noise(args.noise)
    for key, v in noise.items():
        if not v > 0:
            raise UsageError(f"--noise {key} must be > 0 for weighting, got {v}")
    crane = _make_crane({**_core.Params().to_dict(), **_cli_params(args)})
    try:
        data = load_run_log(args.data)
    except RunLogError as e:
        raise UsageError(str(e)) from None
    fit_x0 = {"positions": None, "all": True, "none": False}[args.fit_x0]
    out = _Outputs(args.out)
    try:
        print(
            f"crane3d identify: {len(data)} samples of {', '.join(data.outputs)} over "
            f"{data.t[-1] - data.t[0]:g} s; fitting {', '.join(fit)}"
        )

        def progress(info):
            if not args.quiet:
                ps = ", ".join(f"{k} {v:.6g}" for k, v in info["params"].items())
                print(f"  pass {info['stage']} iteration {info['iteration']:3d}: "
                      f"cost {info['cost']:.6g}  {ps}", file=sys.stderr, flush=True)  # fmt: skip

        from ..identify import IdentificationError, InsufficientDataError, identify

        try:
            res = identify(
                crane, data, fit=fit, fit_x0=fit_x0, noise=noise or None, method=args.method,
                rtol=rtol, atol=atol,
                max_iterations=max_iterations, progress=progress,
            )  # fmt: skip
        except (InsufficientDataError, RunLogError) as e:
            raise UsageError(_oneline(e)) from None
        except (IdentificationError, DomainError, SolverError) as e:
            raise RunError(_oneline(e)) from None
        except (TypeError, ValueError) as e:  # an option identify rejects
            raise UsageError(_oneline(e)) from None
        print()
        print(res.table())
        print()
        for n in data.outputs:
            unit = "deg" if n.startswith("beta") else ("m/s" if "dot" in n else "m")
            v = math.degrees(res.residual_rms[n]) if unit == "deg" else res.residual_rms[n]
            nv = math.degrees(res.noise_std[n]) if unit == "deg" else res.noise_std[n]
            print(f"  residual rms {n:<7} {v:.4g} {unit}  (weighted as noise {nv:.4g} {unit})")
        strong = [
            f"{a}/{b} {res.correlation[i, j]:+.2f}"
            for i, a in enumerate(res.names)
            for j, b in enumerate(res.names)
            if j > i and abs(res.correlation[i, j]) > 0.9
        ]
        if strong:
            print("  strongly correlated estimates: " + ", ".join(strong))
        print(
            f"  {res.iterations} iterations, {res.evaluations} evaluations, "
            f"{res.wall_time:.2f} s; {res.message}"
        )
        with open(out.stage("identification.json"), "w") as f:
            json.dump(res.to_dict(), f, indent=2)
        if not args.no_plot:
            from ..plots import plot_identification

            plot_identification(res, out.stage("identification.png"))
        written = out.commit()
    except BaseException:
        out.abort()
        raise
    for path in written:
        print(f"wrote {path}")
    if not res.success:
        # the files are written for diagnosis, but a script must not take this fit for one
        return _fail(f"the fit is not to be trusted: {res.message}", 1)
    return 0


def add_parser(sub) -> None:
    idp = sub.add_parser(
        "identify",
        help="fit crane parameters to a logged run (CSV or NPZ) and report their errors",
        description=(
            "Fit Params fields to a log of controls and measured outputs by weighted least "
            "squares on the outputs at the sample times (SciPy least_squares with the "
            "analytic residual Jacobian). DATA: CSV with the header t,u_x,u_y and any of "
            "x_M,y_M,xdot_M,ydot_M,beta_x,beta_y (SI units, angles in rad; other columns "
            "ignored), or .npz with arrays of those names; the controls are held from each "
            "sample to the next. The start is the lab crane changed by --set. Prints the "
            "progress per iteration and a table of estimates and standard errors; writes "
            "identification.json and identification.png (measured against fitted outputs, "
            "with the residuals). Make test data with 'crane3d simulate --format "
            "measurements --excitation multisine --noise pos=0.5e-3,angle=0.1deg'."
        ),
    )
    idp.add_argument("data", help="the log: .csv or .npz")
    idp.add_argument(
        "--fit",
        default=",".join(("m_load", "c_x", "c_y", "fc_x", "fc_y")),
        help="comma-separated Params fields to fit (default m_load,c_x,c_y,fc_x,fc_y)",
    )
    idp.add_argument(
        "--set",
        action="append",
        metavar="NAME=VALUE",
        help="a starting / fixed parameter value, in its SI unit (docs/model.md; repeatable)",
    )
    idp.add_argument(
        "--params",
        metavar="FILE",
        help="starting / fixed crane parameters from a JSON file: identification.json as "
        "'crane3d identify' writes it, or an object of Params fields; --set overrides it",
    )
    idp.add_argument(
        "--fit-x0",
        choices=["positions", "all", "none"],
        default="positions",
        help="which initial states to fit (default positions: the cart's start on the "
        "measured axes; the log is assumed to start at rest)",
    )
    idp.add_argument(
        "--noise",
        metavar="KEY=VALUE,...",
        help="noise standard deviations for the weights in SI units (pos [m], vel [m/s], "
        "angle [rad]; angles also with a deg or rad suffix), e.g. pos=0.5e-3,angle=0.1deg "
        "(default: estimated from the data)",
    )
    idp.add_argument(
        "--method",
        choices=METHODS,
        default="dop853",
        help="integrator (default dop853, as crane3d.identify; bdf, adams: CVODES forward "
        "sensitivities)",
    )
    idp.add_argument(
        "--rtol", type=_float_arg, default=1e-8, help="relative tolerance [1] (default 1e-8)"
    )
    idp.add_argument(
        "--atol",
        type=_float_arg,
        default=1e-10,
        help="absolute tolerance, in each state's unit (m, rad, m/s, rad/s; default 1e-10)",
    )
    idp.add_argument(
        "--max-iterations", type=_int_arg, default=100, dest="max_iterations",
        help="function evaluations allowed per pass (default 100)",
    )  # fmt: skip
    idp.add_argument(
        "--out",
        default="crane3d-out/identify",
        help="output directory (default crane3d-out/identify)",
    )
    idp.add_argument("--no-plot", action="store_true", help="do not write the PNG plot")
    idp.add_argument("--quiet", action="store_true", help="no progress lines")
    idp.set_defaults(func=cmd_identify)
