"""What every command shares: the errors that set the exit code, the checks of scalar and
array arguments (each naming the offending value), crane parameters from --set and
--params, the output folder written all at once, and progress lines."""

from __future__ import annotations

import argparse
import difflib
import json
import math
import os
import sys
import tempfile
from pathlib import Path

import numpy as np

from .. import _core
from ..errors import ParameterError

# Bounds that keep a mistyped number from exhausting memory or running for hours; far
# beyond anything the lab crane needs.
MAX_N = 100_000
MAX_SAMPLES = 1_000_000
MAX_T = 1.0e5
MAX_TRANSFER_N = 10_000
MAX_TRANSFER_T = 1.0e3
MAX_SETTLE = 1.0e3

METHODS = ("dop853", "dopri5", "bdf", "adams")
FRICTIONS = ("none", "viscous", "coulomb_viscous")


class UsageError(Exception):
    """Bad input: exit code 2."""


class RunError(Exception):
    """The run failed after its input was accepted: exit code 1."""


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


def _parse_noise(text) -> dict:
    """pos=0.5e-3,angle=0.1deg -> {'pos': 5e-4, 'angle': 0.001745...}: keys pos, vel,
    angle or an output name; values in SI units (m, m/s, rad), angles also with a deg or
    rad suffix."""
    from ..identify import _GROUPS, OUTPUTS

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


def _u_unit(crane) -> str:
    """The controls' unit for table headers and plot axes: forces, or motor signals."""
    return "[1]" if crane.params.actuator else "[N]"


def _progress(args, what: str) -> None:
    """What a long step is doing, on stderr (stdout keeps the results); --quiet drops it."""
    if not args.quiet:
        print(f"crane3d {args.command}: {what} ...", file=sys.stderr, flush=True)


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


def _float_arg(text: str) -> float:
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: '{text}'") from None


def _fail(message: str, code: int) -> int:
    print(f"crane3d: error: {_oneline(message)}", file=sys.stderr)
    return code
