"""crane3d fmu: the crane as an FMI 2.0 or 3.0 FMU."""

from __future__ import annotations

import sys
import time

from .. import _core
from ..errors import ParameterError
from .args import RunError, UsageError, _make_crane, _oneline, _parse_set


def cmd_fmu(args) -> int:
    from ..fmu import (
        FMUBuildError,
        _output_path,
        build_fmu,
        check_initialisable,
        fmi2_platform,
        fmi3_platform,
    )

    params = _parse_set(args.set)
    crane = _make_crane({**_core.Params().to_dict(), **params})
    try:
        check_initialisable(crane.params.to_dict())
    except ParameterError as e:
        raise UsageError(f"--set {_oneline(e)}") from None
    out = args.out
    if not out.strip() or not out.lower().endswith(".fmu"):
        raise UsageError(f"--out must be a file name ending in .fmu, got {out!r}")
    try:
        _output_path(out)
    except ValueError as e:
        raise UsageError(f"--out: {_oneline(e)}") from None

    def progress(line: str) -> None:
        if not args.quiet:
            print(f"crane3d fmu: {line} ...", file=sys.stderr, flush=True)

    t0 = time.perf_counter()
    try:
        path = build_fmu(out, fmi_version=args.fmi_version, progress=progress, **params)
    except ValueError as e:  # checked above; a directory changed under the build
        raise UsageError(f"--out: {_oneline(e)}") from None
    except FMUBuildError as e:
        # the reason, and the compiler's first error line rather than all of its output
        lines = str(e).splitlines()
        first_error = next((ln for ln in lines[1:] if "error" in ln), "")
        raise RunError(" ".join(x for x in (lines[0], first_error.strip()) if x)) from None
    changed = ", ".join(f"{k}={v}" for k, v in params.items()) or "lab crane defaults"
    platform = fmi3_platform if args.fmi_version == "3.0" else fmi2_platform
    print(
        f"crane3d fmu: wrote {path} (FMI {args.fmi_version}, Model Exchange and Co-Simulation, "
        f"{platform()[0]}; {changed}) in {time.perf_counter() - t0:.1f} s"
    )
    return 0


def add_parser(sub) -> None:
    fm = sub.add_parser(
        "fmu",
        help="export the crane as an FMI 2.0 or 3.0 FMU (Model Exchange and Co-Simulation)",
        description=(
            "Build an FMI 2.0 (or 3.0) FMU of the crane for Simulink, Modelica tools, fmpy "
            "and other "
            "FMI hosts: inputs u_x, u_y; outputs x_M, y_M, beta_x, beta_y; the 8 states; "
            "every crane parameter under its own name, with the defaults given by --set. "
            "The library is compiled from the C++ core with the system C++ compiler ($CXX "
            "or c++) and needs Eigen 3 and the FMI headers of the fmpy package "
            "(the fmu extra: pip install '.[fmu]' in a checkout). See docs/fmu.md."
        ),
    )
    fm.add_argument(
        "--set",
        action="append",
        metavar="NAME=VALUE",
        help="the FMU's default for a crane parameter, in its SI unit (docs/model.md), e.g. "
        "--set m_load=2 [kg] (repeatable)",
    )
    fm.add_argument("--out", default="crane3d.fmu", help="the FMU file (default crane3d.fmu)")
    fm.add_argument(
        "--fmi-version",
        choices=["2.0", "3.0"],
        default="2.0",
        help="FMI version (default 2.0, which every FMI tool imports)",
    )
    fm.add_argument("--quiet", action="store_true", help="no progress line on stderr")
    fm.set_defaults(func=cmd_fmu)
