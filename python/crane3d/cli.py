"""crane3d command line: simulate the crane, optimise its moves, identify its parameters.

Every input is checked before anything is computed; a user error is one line on stderr
(``crane3d: error: ...``) with exit code 2, a failure during the run (solver, domain)
exit code 1. Outputs are written to temporary files next to their destination and moved
into place only when the whole run has succeeded.
"""

from __future__ import annotations

import argparse
import difflib
import json
import math
import os
import signal
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

from . import _core
from .errors import DomainError, ParameterError, SolverError
from .names import INPUT_NAMES, STATE_NAMES

# Bounds that keep a mistyped number from exhausting memory or running for hours; far
# beyond anything the lab crane needs.
MAX_N = 100_000
MAX_SAMPLES = 1_000_000
MAX_T = 1.0e5
MAX_TRANSFER_N = 10_000
MAX_TRANSFER_T = 1.0e3
MAX_SETTLE = 1.0e3
MAX_SHAPED_T = 12.0  # --T min: how far the shapers' durations are searched [s]
# The GIF is most of a default transfer's run time; 6 frames per second still show about
# 8 per swing of the 0.5 m rope (period 1.4 s), and 80 dpi keeps the labels legible.
ANIMATION_FPS = 6
ANIMATION_DPI = 80

CONFIG_KEYS = ("params", "x0", "T", "N", "U", "t_grid", "method", "rtol", "atol")
METHODS = ("dop853", "dopri5", "bdf", "adams")
FRICTIONS = ("none", "viscous", "coulomb_viscous")


class UsageError(Exception):
    """Bad input: exit code 2."""


class RunError(Exception):
    """The run failed after its input was accepted: exit code 1."""


def _version() -> str:
    from . import __version__

    return __version__


# ---- scalar checks ------------------------------------------------------------------------
def _is_real(v) -> bool:
    # bool is an int subclass, but true/false for a number is always a typo.
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _real(name: str, v, lo: float | None = None, hi: float | None = None, open_lo=True):
    if not _is_real(v):
        raise UsageError(f"{name} must be a number, got {_show(v)}")
    x = float(v)
    if not math.isfinite(x):
        raise UsageError(f"{name} must be finite, got {_show(v)}")
    if lo is not None and (x <= lo if open_lo else x < lo):
        raise UsageError(f"{name} must be {'>' if open_lo else '>='} {lo:g}, got {x:g}")
    if hi is not None and x > hi:
        raise UsageError(f"{name} must be <= {hi:g}, got {x:g}")
    return x


def _integer(name: str, v, lo: int, hi: int) -> int:
    if isinstance(v, bool) or not isinstance(v, int):
        raise UsageError(f"{name} must be an integer, got {_show(v)}")
    if not lo <= v <= hi:
        raise UsageError(f"{name} must be between {lo} and {hi}, got {v}")
    return int(v)


def _show(v) -> str:
    if isinstance(v, float):
        s = f"{v:g}"
    elif isinstance(v, str) or not _jsonable(v):
        s = repr(v)
    else:
        s = json.dumps(v)
    return s if len(s) <= 60 else s[:57] + "..."


def _jsonable(v) -> bool:
    try:
        json.dumps(v)
        return True
    except (TypeError, ValueError, RecursionError):
        return False


def _array(name: str, v, shape_msg: str, ndim: int, width: int | None = None) -> np.ndarray:
    """A finite float array of ndim dimensions (rows of `width` when ndim == 2)."""
    if not isinstance(v, list):
        raise UsageError(f"{name} must be {shape_msg}, got {_show(v)}")
    rows = v if ndim == 2 else [v]
    if ndim == 2 and width is None and rows and isinstance(rows[0], list):
        width = len(rows[0])  # ragged rows are not a matrix
    for row in rows:
        if not isinstance(row, list) or (width is not None and len(row) != width):
            raise UsageError(f"{name} must be {shape_msg}, got {_show(v)}")
        for e in row:
            if not _is_real(e):
                raise UsageError(f"{name} must hold numbers only, got {_show(e)}")
            if not math.isfinite(float(e)):
                raise UsageError(f"{name} must be finite, got {_show(e)}")
    return np.asarray(v, dtype=float)


def _unknown(kind: str, key, known) -> UsageError:
    hint = difflib.get_close_matches(str(key), known, n=1)
    more = f" (did you mean '{hint[0]}'?)" if hint else f"; known: {', '.join(known)}"
    return UsageError(f"unknown {kind} {_show(key)}{more}")


# ---- crane parameters ---------------------------------------------------------------------
def _param_names() -> tuple:
    return tuple(_core.Params().to_dict())


def _check_param(name: str, v, where: str):
    names = _param_names()
    if name not in names:
        raise _unknown(f"crane parameter{where}", name, names)
    if name == "friction":
        if v not in FRICTIONS:
            raise UsageError(f"friction must be one of {', '.join(FRICTIONS)}; got {_show(v)}")
        return v
    if name == "actuator":
        if not isinstance(v, bool):
            raise UsageError(f"actuator must be true or false, got {_show(v)}")
        return v
    return _real(name, v)


def _parse_set(items) -> dict:
    out = {}
    for item in items or []:
        name, sep, value = item.partition("=")
        name, v = name.strip(), value.strip()
        if not sep or not name:
            raise UsageError(f"--set expects NAME=VALUE, got '{item}'")
        if name == "actuator":
            if v.lower() not in ("true", "false"):
                raise UsageError(f"--set actuator must be true or false, got '{v}'")
            parsed = v.lower() == "true"
        elif name == "friction":
            parsed = v
        else:
            try:
                parsed = float(v)
            except ValueError:
                parsed = v  # _check_param says why (or that the name is unknown)
        out[name] = _check_param(name, parsed, " in --set")
    return out


def _load_params(path_text: str) -> dict:
    """--params FILE: the identification.json that 'crane3d identify' writes (its full
    parameter set, or, without one, its estimates) or a JSON object of Params fields."""
    path = Path(path_text)
    if not path.exists():
        raise UsageError(f"--params '{path}' does not exist")
    if path.is_dir():
        raise UsageError(f"--params '{path}' is a directory, not a file")
    try:
        obj = json.loads(path.read_text(encoding="utf-8"), parse_constant=_reject_constant)
    except (OSError, UnicodeDecodeError) as e:
        raise UsageError(f"cannot read --params '{path}': {_oneline(e)}") from None
    except RecursionError:
        raise UsageError(f"--params '{path}' is nested too deeply") from None
    except ValueError as e:
        raise UsageError(f"--params '{path}' is not valid JSON: {_oneline(e)}") from None
    if not isinstance(obj, dict):
        raise UsageError(
            f"--params '{path}' must hold a JSON object of crane parameters, got a "
            f"{type(obj).__name__}"
        )
    where = f" in --params '{path}'"
    if "estimates" in obj:  # written by crane3d identify
        if obj.get("success") is not True:
            raise UsageError(
                f"--params '{path}': the identification it holds did not succeed "
                f"({_show(obj.get('message'))}); fix the fit, or give the parameters with --set"
            )
        params = obj.get("params", obj["estimates"])
        where = f" in the identification --params '{path}'"
    else:
        params = obj
    if not isinstance(params, dict):
        raise UsageError(
            f"--params '{path}': the parameters must be an object, got {_show(params)}"
        )
    return {k: _check_param(k, v, where) for k, v in params.items()}


def _cli_params(args) -> dict:
    """The crane parameters given by --params, then --set (which wins)."""
    params = _load_params(args.params) if getattr(args, "params", None) is not None else {}
    params.update(_parse_set(args.set))
    return params


def _make_crane(params: dict):
    try:
        return _core.Crane(**params)
    except ParameterError as e:
        raise UsageError(str(e)) from None


# ---- the config file ----------------------------------------------------------------------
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


def _reject_constant(name: str):
    raise ValueError(f"{name} is not a number JSON allows")


def _toml():
    try:
        import tomllib
    except ModuleNotFoundError:  # Python < 3.11
        try:
            import tomli as tomllib
        except ModuleNotFoundError:
            raise UsageError("reading TOML needs Python >= 3.11 or the 'tomli' package") from None
    return tomllib


def _oneline(e: BaseException) -> str:
    return " ".join(str(e).split())


# ---- the simulate problem -----------------------------------------------------------------
def _build_problem(args) -> dict:
    """The lab 'transfer' scenario, changed by a config file, then by flags; every value
    checked, and T, N, U and t_grid consistent with each other."""
    from .integrate import transfer_scenario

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
    if rtol < 1e-14:  # below what double precision can deliver: CVODES would only grind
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


# ---- outputs ------------------------------------------------------------------------------
class _Outputs:
    """Files written to temporaries in the output directory and moved into place together
    by commit(); abort() removes the temporaries and any directory made for them."""

    def __init__(self, out: str):
        if not out.strip():  # Path("") would quietly mean the current directory
            raise UsageError(f"--out must be a directory name, got {out!r}")
        self.dir = Path(out)
        self._made: list[Path] = []
        self._staged: list[tuple[Path, Path]] = []
        self._check()

    def _check(self):
        d = self.dir

        if d.exists() and not d.is_dir():
            raise UsageError(f"--out '{d}' exists and is not a directory")
        missing = []
        p = d
        while not p.exists():
            missing.append(p)
            if p.parent == p:
                break
            p = p.parent
        if p.exists() and not p.is_dir():
            raise UsageError(f"--out '{d}': '{p}' is not a directory")
        try:
            for m in reversed(missing):
                m.mkdir()
                self._made.append(m)
            fd, probe = tempfile.mkstemp(dir=d, prefix=".crane3d-probe-")
            os.close(fd)
            os.unlink(probe)
        except OSError as e:
            self.abort()
            raise UsageError(f"--out '{d}' is not writable: {e.strerror or _oneline(e)}") from None

    def stage(self, name: str) -> Path:
        """A temporary path with the final name's suffix (writers pick the format by it)."""
        final = self.dir / name
        fd, tmp = tempfile.mkstemp(dir=self.dir, prefix=f".{final.stem}-", suffix=final.suffix)
        os.close(fd)
        self._staged.append((Path(tmp), final))
        return Path(tmp)

    def commit(self) -> list[Path]:
        umask = os.umask(0)
        os.umask(umask)
        for tmp, final in self._staged:
            os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes files private
            os.replace(tmp, final)
        done = [final for _, final in self._staged]
        self._staged = []
        return done

    def abort(self):
        for tmp, _ in self._staged:
            try:
                tmp.unlink()
            except OSError:
                pass
        self._staged = []
        for m in reversed(self._made):
            try:
                m.rmdir()
            except OSError:
                pass
        self._made = []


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


# ---- commands -----------------------------------------------------------------------------
def _parse_noise(text) -> dict:
    """pos=0.5e-3,angle=0.1deg -> {'pos': 5e-4, 'angle': 0.001745...}: keys pos, vel,
    angle or an output name; values in SI units (m, m/s, rad), angles also with a deg or
    rad suffix."""
    from .identify import _GROUPS, OUTPUTS

    if text is None:
        return {}
    noise = {}
    for item in text.split(","):
        key, eq, value = item.partition("=")
        key, value = key.strip(), value.strip()
        if not eq or not key or not value:
            raise UsageError(f"--noise expects KEY=VALUE[,KEY=VALUE...], got {text!r}")
        if key not in _GROUPS and key not in OUTPUTS:
            known = ", ".join(list(_GROUPS) + list(OUTPUTS))
            raise _unknown("--noise key", key, known.split(", "))
        deg = value.endswith("deg")
        rad = value.endswith("rad")
        number = value[:-3] if deg or rad else value
        try:
            v = float(number)
        except ValueError:
            raise UsageError(f"--noise {key}: not a number: {value!r}") from None
        if deg or rad:
            if key not in ("angle", "beta_x", "beta_y"):
                raise UsageError(f"--noise {key}: '{value[-3:]}' applies to angles only")
            v = math.radians(v) if deg else v
        if not (math.isfinite(v) and v >= 0):
            raise UsageError(f"--noise {key} must be finite and >= 0, got {value}")
        noise[key] = v
    return noise


def _measurement_inputs(args, prob, samples: int) -> tuple:
    """The sample times, the controls held from each to the next, the noise and the
    seed of --format measurements, all checked before anything is simulated."""
    from .identify import excitation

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
    from .identify import simulate_measurements
    from .integrate import simulate

    t, u, noise, seed = inputs
    method = prob["method"]
    try:
        data = simulate_measurements(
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
    from .integrate import simulate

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
            from .plots import plot_trajectory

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


def cmd_identify(args) -> int:
    from .identify import MeasurementError, load_measurements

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
        data = load_measurements(args.data)
    except MeasurementError as e:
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

        from .identify import IdentificationError, InsufficientDataError, identify

        try:
            res = identify(
                crane, data, fit=fit, fit_x0=fit_x0, noise=noise or None, method=args.method,
                rtol=rtol, atol=atol,
                max_iterations=max_iterations, progress=progress,
            )  # fmt: skip
        except (InsufficientDataError, MeasurementError) as e:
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
            from .plots import plot_identification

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


def cmd_transfer(args) -> int:
    from .transfer import compare_transfers, default_u_max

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
            from .plots import animate_transfer, plot_trajectory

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


def _u_unit(crane) -> str:
    """The controls' unit for table headers and plot axes: forces, or motor signals."""
    return "[1]" if crane.params.actuator else "[N]"


def _progress(args, what: str) -> None:
    """What a long step is doing, on stderr (stdout keeps the results); --quiet drops it."""
    if not args.quiet:
        print(f"crane3d {args.command}: {what} ...", file=sys.stderr, flush=True)


def _robust_table(rows, u_unit: str = "[N]") -> str:
    head = (
        f"{'method':<20} {'worst sway [deg]':>16} {'mean sway [deg]':>15} "
        f"{'worst error [mm]':>16} {'mean error [mm]':>15} {'max |u| ' + u_unit:>12} "
        f"{'plan [s]':>9}"
        f" {'failed':>6}"
    )
    lines = [head, "-" * len(head)]
    for name, plan, rep in rows:
        # a crane whose run failed makes the worst case inf; the means are over the others
        lines.append(
            f"{name:<20} {rep.worst_sway:>16.3g} {rep.mean_sway:>15.3g} "
            f"{1e3 * rep.worst_error:>16.3g} {1e3 * rep.mean_error:>15.3g} "
            f"{np.abs(plan.U).max():>12.3g} {plan.wall_time:>9.2f} {len(rep.failed):>6d}"
        )
    return "\n".join(lines)


def _cmd_transfer_robust(args) -> int:
    from . import robust
    from .transfer import (
        TransferInfeasibleError,
        baseline_transfer,
        default_u_max,
        optimize_transfer,
    )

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
            robust.evaluation_grid(crane, unc, args.samples)
            if unc is not None
            else robust._points(crane, None, None)
        )
        if unc is not None:
            robust.scenario_set(crane, unc, args.samples)
    except robust.UncertaintyError as e:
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
                    args, crane, start, target, u_max, unc, points, settle, sway_tol, error_tol, out
                )
            else:
                N = args.N if args.N is not None else max(2, int(round(T * 20)))
                N = _integer("--N", N, 2, MAX_TRANSFER_N)
                rows = []
                nominal = optimize_transfer(
                    crane, start, target, T, N, u_max, settle=settle, progress=not quiet
                )
                rows.append(("nominal optimum", nominal))
                if unc is not None:
                    plan = optimize_transfer(
                        crane,
                        start,
                        target,
                        T,
                        N,
                        u_max,
                        settle=settle,
                        uncertainty=unc,
                        samples=args.samples,
                        objective=args.objective,
                        progress=not quiet,
                    )
                    rows.append((f"robust ({args.objective})", plan))
                for shaper in ("zv", "zvd", "ei"):
                    try:
                        r = baseline_transfer(
                            crane, start, target, T, N, u_max, shaper=shaper, settle=settle
                        )
                    except TransferInfeasibleError as e:
                        print(f"{shaper.upper()}: {_oneline(e)}")
                        continue
                    rows.append((r.method, r))
                reports = [
                    (name, p, robust.evaluate_plan(p, crane, points, settle)) for name, p in rows
                ]
                print()
                print(_robust_table(reports, _u_unit(crane)))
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
    from . import robust
    from .plots import plot_trajectory

    param = "rope_length" if unc is None or "rope_length" in unc else next(iter(unc))
    nominal = crane.params.to_dict()[param]
    # the box itself: beyond it a parameter may leave its valid range (a mass below 0)
    lo, hi = unc[param] if unc and param in unc else (0.8 * nominal, 1.2 * nominal)
    values = np.linspace(lo, hi, 49)
    curve = robust.sensitivity_curve(dict(rows), param, values, crane=crane, settle=settle)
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


def _minimum_time(
    args, crane, start, target, u_max, unc, points, settle, sway_tol, error_tol, out
) -> None:
    from . import robust
    from .transfer import TransferInfeasibleError

    quiet = args.quiet
    print(
        f"shortest T with <= {sway_tol:g} deg residual sway and <= {1e3 * error_tol:g} mm "
        f"final error"
    )
    rows = []
    r = robust.minimum_time_transfer(
        crane,
        start,
        target,
        u_max,
        sway_tol,
        error_tol,
        uncertainty=unc,
        samples=args.samples,
        objective=args.objective,
        settle=settle,
        progress=not quiet,
    )
    rows.append(("robust optimum" if unc else "optimum", r))
    for shaper in ("zv", "zvd", "ei"):
        try:
            rows.append(
                (
                    f"{shaper.upper()} shaped",
                    robust.shortest_shaped_transfer(
                        crane,
                        shaper,
                        start,
                        target,
                        u_max,
                        sway_tol,
                        error_tol,
                        uncertainty=unc,
                        samples=args.samples,
                        settle=settle,
                        T_max=MAX_SHAPED_T,
                        progress=not quiet,
                    ),
                )
            )
        except TransferInfeasibleError:
            rows.append((f"{shaper.upper()} shaped", None))
    head = (
        f"{'method':<16} {'shortest T [s]':>14} {'worst sway [deg]':>16} "
        f"{'worst error [mm]':>16} {'search [s]':>10}"
    )
    print()
    print(head)
    print("-" * len(head))
    for name, m in rows:
        if m is None:
            print(f"{name:<16} {'> ' + format(MAX_SHAPED_T, 'g'):>14}")
            continue
        shortest = f"{m.T:.3f}" if m.bracket[0] is not None else f"<= {m.T:.3f}"
        print(
            f"{name:<16} {shortest:>14} {m.report.worst_sway:>16.3g} "
            f"{1e3 * m.report.worst_error:>16.3g} {m.wall_time:>10.1f}"
        )
    _write_controls(out.stage("min_time_controls.csv"), r.plan)
    if not args.no_plot:
        from .plots import plot_trajectory

        plot_trajectory(
            {n: m.plan.run for n, m in rows if m is not None},
            out.stage("transfer.png"),
            title="shortest transfers",
            u_unit=_u_unit(crane),
        )


def cmd_fmu(args) -> int:
    from .fmu import (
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


# ---- the parser ---------------------------------------------------------------------------
class _Parser(argparse.ArgumentParser):
    """argparse's errors as one line (`crane3d: error: ...`), raised as UsageError so
    main() returns instead of exiting."""

    def error(self, message):
        raise UsageError(f"{_oneline(message)} (see '{self.prog} --help')")


def _int_arg(text: str) -> int:
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not an integer: '{text}'") from None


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


def _float_arg(text: str) -> float:
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: '{text}'") from None


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(
        prog="crane3d",
        description=(
            "Dynamics of a 3D overhead crane: simulate it, optimise its moves, identify it "
            "from a logged run."
        ),
    )
    p.add_argument("--version", action="version", version=f"crane3d {_version()}")
    sub = p.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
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
    return p


class _Stopped(BaseException):
    """SIGTERM or SIGHUP, raised where the program is, so that it unwinds as it does for
    Ctrl-C (KeyboardInterrupt) and the half-written outputs are removed."""

    def __init__(self, signum: int):
        super().__init__(signum)
        self.signum = signum


def _stop(signum, frame):
    # once: a second signal during the cleanup would cut it short
    for s in _STOP_SIGNALS:
        if signal.getsignal(s) is _stop:
            signal.signal(s, signal.SIG_IGN)
    raise _Stopped(signum)


_STOP_SIGNALS = tuple(getattr(signal, n) for n in ("SIGTERM", "SIGHUP") if hasattr(signal, n))


def _fail(message: str, code: int) -> int:
    print(f"crane3d: error: {_oneline(message)}", file=sys.stderr)
    return code


def main(argv=None) -> int:
    """Runs the CLI on argv (sys.argv[1:] when None) and returns the exit code."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except UsageError as e:
        return _fail(str(e), 2)
    except SystemExit as e:  # --help and --version
        return e.code if isinstance(e.code, int) else 0
    if not getattr(args, "func", None):
        return _fail(
            "a command is required: simulate, transfer, identify or fmu (see 'crane3d --help')",
            2,
        )
    # handlers can only be set from the main thread (main() may run in another); a signal
    # already ignored (nohup) or handled by an embedding program is left to it
    previous = {}
    if threading.current_thread() is threading.main_thread():
        for s in _STOP_SIGNALS:
            if signal.getsignal(s) is signal.SIG_DFL:
                previous[s] = signal.signal(s, _stop)
    try:
        return args.func(args)
    except _Stopped as e:
        return _fail(f"stopped by {signal.Signals(e.signum).name}", 128 + e.signum)
    except UsageError as e:
        return _fail(str(e), 2)
    except RunError as e:
        return _fail(str(e), 1)
    except (DomainError, SolverError, ParameterError) as e:
        return _fail(str(e), 1)
    except OSError as e:
        return _fail(f"cannot write the output: {e}", 1)
    except MemoryError:
        return _fail("out of memory", 1)
    except KeyboardInterrupt:
        return _fail("interrupted", 130)
    finally:
        for s, h in previous.items():
            signal.signal(s, h)


if __name__ == "__main__":
    sys.exit(main())
