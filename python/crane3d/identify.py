"""Identification of the crane's parameters from a logged run.

Words: a *measurement* is the sensor vector y (what the crane's encoders give at one
time), a *run log* (``RunLog``) a logged run; a run log that cannot be used is a
``RunLogError``, a measurement that cannot be used (given to a controller) an
``InvalidMeasurementError``. The names before this distinction (``Measurements``,
``MeasurementError``, ``load_measurements``, ``simulate_measurements``) still work and
warn (DeprecationWarning).

A run log holds the controls u at sample times t, held until the next
sample, and measured outputs y among the cart positions ``x_M``, ``y_M``, their velocities
``xdot_M``, ``ydot_M`` and the encoder angles ``beta_x``, ``beta_y`` of eq. (4).
``identify`` fits chosen ``Params`` fields (and optionally the initial state) by weighted
least squares on residuals taken at the sample times. The residuals, their Jacobian
dr/dp, dr/dx0 (forward sensitivities of the explicit Runge-Kutta scheme) and the states
come from the C++ core (include/crane3d/identification/measurements.hpp) in one call per evaluation.

``method``: 'dop853' (the default, the fastest here) or 'dopri5' differentiate the
explicit scheme (exact for the computed residuals); 'bdf' or 'adams' integrate CVODES'
forward sensitivity equations (derivatives to the tolerance; the choice for stiff
friction).

The solver is SciPy's ``least_squares`` (trust-region reflective) with that analytic
Jacobian: a well-kept, bounded Gauss-Newton/Levenberg-Marquardt-type method. Its Python
overhead per iteration is microseconds against the milliseconds of one integration with
sensitivities, so an LM loop in C++ would buy nothing measurable.
"""

from __future__ import annotations

import csv
import io
import math
import numbers
import time
import warnings
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import _core
from ._core import Crane
from .errors import DomainError, SolverError
from .integrate import solver_options
from .names import SENSOR_NAMES

__all__ = [
    "OUTPUTS",
    "RunLog",
    "RunLogError",
    "IdentificationError",
    "IdentifiabilityError",
    "InsufficientDataError",
    "IdentificationResult",
    "load_run_log",
    "simulate_run_log",
    "excitation",
    "identify",
]

# The names of this module before "run log" was the word for a logged run.
_DEPRECATED = {
    "Measurements": "RunLog",
    "MeasurementError": "RunLogError",
    "load_measurements": "load_run_log",
    "simulate_measurements": "simulate_run_log",
}


def _renamed(name: str):
    """The object a deprecated name stands for, with a DeprecationWarning pointing at the
    caller of the module's __getattr__ (crane3d's or this module's)."""
    new = _DEPRECATED[name]
    warnings.warn(
        f"crane3d.{name} is deprecated: use crane3d.{new} (the same object)",
        DeprecationWarning,
        stacklevel=3,
    )
    return globals()[new]


def __getattr__(name: str):
    if name in _DEPRECATED:
        return _renamed(name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


OUTPUTS = ("x_M", "y_M", "xdot_M", "ydot_M", "beta_x", "beta_y")
UNITS = {"x_M": "m", "y_M": "m", "xdot_M": "m/s", "ydot_M": "m/s", "beta_x": "rad", "beta_y": "rad"}
# Typical sensor noise: the scale of the floor on estimated noise levels.
_NOMINAL_STD = {"x_M": 1e-3, "y_M": 1e-3, "xdot_M": 1e-2, "ydot_M": 1e-2}
_NOMINAL_STD.update(beta_x=1e-3, beta_y=1e-3)
_GROUPS = {"pos": ("x_M", "y_M"), "vel": ("xdot_M", "ydot_M"), "angle": ("beta_x", "beta_y")}
DEFAULT_FIT = ("m_load", "c_x", "c_y", "fc_x", "fc_y")
# Magnitudes no crane reaches: a log beyond them has wrong units or corrupt cells, and
# would only drive the fit to absurd parameters.
_MAX_ABS = {"x_M": 1e4, "y_M": 1e4, "xdot_M": 1e3, "ydot_M": 1e3}
_MAX_ABS_U = 1e6
# A log this short cannot separate signal from noise (the noise estimate alone needs
# third differences), whatever is fitted.
_MIN_SAMPLES = 10
# Finite parameter bounds beyond this magnitude are no bounds at all (math.inf says so).
_MAX_BOUND = 1e30
# The longest sample interval a fit accepts [s]: the lab pendulum swings with a period of
# 1.4 s, so a log sampled more coarsely cannot show the swing, and the integration work
# grows with the span in seconds (a log in milliseconds, 12 samples "10 s" apart, would
# be integrated over hours).
_MAX_SAMPLE_INTERVAL = 1.0
# Residuals this many times the noise level mean the model does not explain the data.
_MISFIT_RATIO = 3.0
# Integration work. The start may take up to _START_STEPS_PER_SAMPLE steps per sample
# (or per second: BDF at rtol 1e-10 takes about 100 per sample and 10,000 per second on
# the lab crane, DOP853 at 1e-8 about 5 and 500); beyond that it is too stiff to be a
# crane. A trial point may then take _TRIAL_FACTOR times the start's steps: one far
# beyond (a rope shrunk to nothing, friction grown a thousandfold) is stiff and rejected
# like one that leaves the domain, instead of being integrated for seconds. The whole fit
# may take _BUDGET_FACTOR evaluations' worth of the start's steps (a fit typically takes
# 10-30), and at least _MIN_BUDGET steps (a fraction of a second per 100,000).
_START_STEPS_PER_SAMPLE = 1_000
_START_STEPS_PER_SECOND = 50_000
_MIN_STEPS = 20_000
_TRIAL_FACTOR = 10
_BUDGET_FACTOR = 60
_MIN_BUDGET = 200_000


class RunLogError(ValueError):
    """A run log that cannot be used: missing columns, times not strictly
    increasing, NaN or Inf, values outside the model's domain or any physical range,
    wrong shapes, unreadable files. The message names the offending entries; ``column``,
    ``row`` and ``value`` hold them where one cell is to blame (else None)."""

    def __init__(self, message: str, column=None, row=None, value=None):
        super().__init__(message)
        self.column = column
        self.row = row
        self.value = value


class IdentificationError(RuntimeError):
    """The fit could not be carried out (its start leaves the model's domain, too few
    samples, the solver failed)."""


class IdentifiabilityError(IdentificationError):
    """The data cannot determine some fitted parameters: the residual Jacobian is
    (numerically) rank deficient. ``parameters`` names those involved, ``correlation``
    is the matrix of the fitted parameters (None if a column is zero)."""

    def __init__(self, message: str, parameters: tuple, correlation=None):
        super().__init__(message)
        self.parameters = parameters
        self.correlation = correlation


class InsufficientDataError(IdentifiabilityError):
    """The log cannot determine any fitted parameter, found before the fit starts.
    ``reason``: ``"too_few_samples"``, ``"no_variation"`` (no measured output moves
    beyond its noise) or ``"no_excitation"`` (zero controls from rest)."""

    def __init__(self, message: str, parameters: tuple, reason: str):
        super().__init__(message, parameters)
        self.reason = reason


def _name_tuple(names, what: str) -> tuple:
    """A single name, or a sequence of names (a string is one name, not its letters)."""
    if isinstance(names, str):
        return (names,)
    try:
        out = tuple(names)
    except TypeError:
        raise TypeError(
            f"{what} must be a name or a sequence of names, got {type(names).__name__}"
        ) from None
    for n in out:
        if not isinstance(n, str):
            raise TypeError(f"{what} must hold names (strings), got {n!r} in {out!r}")
    return out


def _finite_1d(a, name: str) -> np.ndarray:
    if np.ma.isMaskedArray(a) and np.ma.getmaskarray(a).any():
        # np.asarray drops the mask: the hidden values would be fitted as data
        idx = tuple(int(i) for i in np.argwhere(np.ma.getmaskarray(a))[0])
        raise RunLogError(
            f"{name} has masked (missing) entries, the first at index {idx}: drop those "
            "samples or fill them before building the log",
            row=idx[0],
        )
    arr = np.asarray(a)
    if arr.dtype.kind not in "biuf":
        raise RunLogError(f"{name} must hold real numbers, got dtype {arr.dtype}")
    return np.ascontiguousarray(arr, dtype=np.float64)


def _first_bad(arr: np.ndarray, bad: np.ndarray, name: str, columns):
    idx = np.argwhere(bad)[0]
    row = int(idx[0])
    column = name if arr.ndim == 1 else columns[int(idx[1])]
    where = f"row {row}" if arr.ndim == 1 else f"row {row}, column {column}"
    return where, column, row, float(arr[tuple(idx)])


def _check_finite(arr: np.ndarray, name: str, columns=None):
    bad = ~np.isfinite(arr)
    if bad.any():
        where, column, row, value = _first_bad(arr, bad, name, columns)
        raise RunLogError(f"{name} is not finite at {where} (value {value})", column, row, value)


def _check_range(arr: np.ndarray, name: str, columns, limits, why: str):
    """limits: per column the bound on |value| that the column must stay below (None:
    unbounded)."""
    lim = np.array([np.inf if v is None else v for v in limits])
    bad = np.abs(arr) >= lim
    if bad.any():
        where, column, row, value = _first_bad(arr, bad, name, columns)
        bound = lim[list(columns).index(column)]
        raise RunLogError(
            f"{name} at {where} is {value:g}: {why(column, bound)}", column, row, value
        )


def _range_reason(column: str, bound: float) -> str:
    if column.startswith("beta"):
        return (
            "encoder angles lie in (-pi/2, pi/2) rad, the model's domain (a log in degrees? "
            "convert with np.deg2rad)"
        )
    unit = UNITS.get(column, "N")
    return f"|{column}| must be below {bound:g} {unit}: no crane reaches that (units? a bad cell?)"


@dataclass(frozen=True)
class RunLog:
    """A logged run: times t (K,), controls u (K, 2) [N, or motor signals with the
    actuator model] held from each sample to the next, measured outputs y (K, m) for the
    names in ``outputs`` (SI units, angles in rad)."""

    t: np.ndarray
    u: np.ndarray
    y: np.ndarray
    outputs: tuple

    def __post_init__(self):
        t = _finite_1d(self.t, "t")
        u = _finite_1d(self.u, "u")
        y = _finite_1d(self.y, "y")
        outputs = _name_tuple(self.outputs, "outputs")
        if t.ndim != 1 or t.size < 2:
            raise RunLogError(f"t must be one-dimensional with >= 2 samples, got {t.shape}")
        K = t.size
        if u.shape != (K, 2):
            raise RunLogError(f"u must have shape ({K}, 2), got {u.shape}")
        for name in outputs:
            if name not in OUTPUTS:
                raise RunLogError(f"unknown output '{name}'; known: {', '.join(OUTPUTS)}")
        if len(set(outputs)) != len(outputs):
            raise RunLogError(f"outputs are listed twice: {outputs}")
        if not outputs:
            raise RunLogError("no outputs: at least one of " + ", ".join(OUTPUTS))
        if y.ndim == 1 and len(outputs) == 1:
            y = y.reshape(-1, 1)
        if y.shape != (K, len(outputs)):
            raise RunLogError(f"y must have shape ({K}, {len(outputs)}), got {y.shape}")
        _check_finite(t, "t")
        _check_finite(u, "u", ("u_x", "u_y"))
        _check_finite(y, "y", outputs)
        _check_range(u, "u", ("u_x", "u_y"), (_MAX_ABS_U,) * 2, _range_reason)
        limits = [math.pi / 2 if n.startswith("beta") else _MAX_ABS[n] for n in outputs]
        _check_range(y, "y", outputs, limits, _range_reason)
        with np.errstate(over="ignore"):  # an infinite interval is still increasing
            dt = np.diff(t)
        if not (dt > 0).all():
            k = int(np.argmax(~(dt > 0))) + 1
            raise RunLogError(
                f"t must be strictly increasing: t[{k}] = {t[k]!r} <= t[{k - 1}] = {t[k - 1]!r}"
            )
        for name, v in (("t", t), ("u", u), ("y", y), ("outputs", outputs)):
            object.__setattr__(self, name, v)
        for a in (t, u, y):
            a.setflags(write=False)

    def __len__(self) -> int:
        return int(self.t.size)

    def __repr__(self) -> str:
        span = f"{self.t[0]:g} .. {self.t[-1]:g} s"
        return (
            f"RunLog({len(self)} samples over {span}, u (K, 2), outputs {', '.join(self.outputs)})"
        )

    def output(self, name: str) -> np.ndarray:
        """The measured column of one output."""
        if name not in self.outputs:
            raise KeyError(f"'{name}' is not measured here; measured: {', '.join(self.outputs)}")
        return self.y[:, self.outputs.index(name)]

    def select(self, outputs) -> RunLog:
        """The same run with a subset of the outputs."""
        outputs = _name_tuple(outputs, "outputs")
        # no outputs: the constructor's named error, not np.stack's "need at least one array"
        y = np.stack([self.output(n) for n in outputs], 1) if outputs else np.zeros((len(self), 0))
        return RunLog(self.t, self.u, y, outputs)

    def to_csv(self, path) -> Path:
        """Writes the CSV that ``load_run_log`` reads (header t,u_x,u_y,<outputs>)."""
        path = Path(path)
        table = np.column_stack([self.t, self.u, self.y])
        header = ",".join(("t", "u_x", "u_y") + self.outputs)
        tmp = path.with_name(path.name + ".part")
        np.savetxt(tmp, table, delimiter=",", header=header, comments="", fmt="%.17g")
        tmp.replace(path)
        return path

    def to_npz(self, path) -> Path:
        path = Path(path)
        arrays = {"t": self.t, "u_x": self.u[:, 0], "u_y": self.u[:, 1]}
        arrays.update({n: self.output(n) for n in self.outputs})
        with open(path.with_name(path.name + ".part"), "wb") as f:
            np.savez(f, **arrays)
        path.with_name(path.name + ".part").replace(path)
        return path


def _from_columns(columns: dict, source: str) -> RunLog:
    missing = [c for c in ("t", "u_x", "u_y") if c not in columns]
    if missing:
        raise RunLogError(
            f"{source}: missing column(s) {', '.join(missing)}; "
            f"found {', '.join(columns) or 'none'} (required: t, u_x, u_y; outputs among "
            + ", ".join(OUTPUTS)
            + ")"
        )
    outputs = tuple(n for n in OUTPUTS if n in columns)
    if not outputs:
        raise RunLogError(
            f"{source}: no output columns; found {', '.join(columns)}, expected some of "
            + ", ".join(OUTPUTS)
        )
    t = columns["t"]
    return RunLog(
        t=t,
        u=np.column_stack([columns["u_x"], columns["u_y"]]),
        y=np.column_stack([columns[n] for n in outputs]),
        outputs=outputs,
    )


_KNOWN_COLUMNS = ("t", "u_x", "u_y") + OUTPUTS


def _load_npz(path: Path) -> RunLog:
    try:
        with open(path, "rb") as f:
            magic = f.read(6)
    except OSError as e:
        raise RunLogError(f"{path}: cannot be read ({_one_line(e)})") from None
    if magic == b"\x93NUMPY":
        raise RunLogError(
            f"{path}: a single .npy array, not an .npz archive of named columns "
            f"(t, u_x, u_y, outputs); write it with np.savez(path, t=..., u_x=..., ...)"
        )
    if not magic.startswith(b"PK"):
        raise RunLogError(f"{path}: not an .npz archive (it is not a zip file)")
    try:
        z = np.load(path, allow_pickle=False)
    except (OSError, EOFError, ValueError, zipfile.BadZipFile) as e:
        raise RunLogError(f"{path}: not a readable .npz archive ({_one_line(e)})") from None
    if not isinstance(z, np.lib.npyio.NpzFile):
        raise RunLogError(
            f"{path}: a single .npy array, not an .npz archive of named columns "
            f"(t, u_x, u_y, outputs); write it with np.savez(path, t=..., u_x=..., ...)"
        )
    with z:
        cols = {}
        for k in z.files:
            if k not in _KNOWN_COLUMNS:
                continue
            try:
                a = np.asarray(z[k])
            except ValueError as e:
                what = (
                    "holds Python objects, not numbers"
                    if "pickle" in str(e)
                    else "cannot be read, its header is damaged"
                )
                raise RunLogError(f"{path}: array {k} {what} ({_one_line(e)})", column=k) from None
            except Exception as e:  # truncated or corrupt member: zlib, zipfile, EOF
                if isinstance(e, MemoryError) and not _small_member(z, k):
                    raise
                raise RunLogError(
                    f"{path}: array {k} cannot be read, the archive is damaged or truncated "
                    f"({type(e).__name__}: {_one_line(e)})",
                    column=k,
                ) from None
            # a column is a vector; (K, 1) or (1, K) is one too, but (2, K) is not one
            # column, and raveling it would silently interleave samples
            if sum(d > 1 for d in a.shape) > 1:
                raise RunLogError(
                    f"{path}: array {k} has shape {a.shape}, not one column of samples",
                    column=k,
                )
            cols[k] = a.ravel()
    for k, v in cols.items():
        if v.dtype.kind not in "biuf":
            raise RunLogError(
                f"{path}: array {k} must hold real numbers, got dtype {v.dtype}", column=k
            )
    lengths = {k: v.size for k, v in cols.items()}
    if len(set(lengths.values())) > 1:
        raise RunLogError(f"{path}: arrays of different lengths {lengths}")
    return _with_source(lambda: _from_columns(cols, str(path)), path)


def _small_member(z, k: str) -> bool:
    """Whether the archive's member for array k is small: a MemoryError reading it then
    comes from a damaged header that declares far more data than the file holds."""
    try:
        return z.zip.getinfo(k + ".npy").file_size < 2**30
    except (AttributeError, KeyError):
        return False


def _one_line(e: BaseException) -> str:
    return " ".join(str(e).split())


def _decode(path: Path, raw: bytes) -> str:
    """The text of a CSV file: UTF-8 (a spreadsheet's byte-order mark dropped) or UTF-16
    with its byte-order mark; anything else is named, not guessed."""
    if raw.startswith((b"\xff\xfe", b"\xfe\xff")):
        try:
            return raw.decode("utf-16")
        except UnicodeDecodeError as e:
            raise RunLogError(f"{path}: broken UTF-16 text at byte {e.start}") from None
    if b"\x00" in raw:
        raise RunLogError(
            f"{path}: a binary file (it holds NUL bytes), not CSV text; give a .csv or .npz log"
        )
    try:
        return raw.decode("utf-8-sig")
    except UnicodeDecodeError as e:
        line = raw[: e.start].count(b"\n") + 1
        raise RunLogError(
            f"{path}, line {line}: not UTF-8 text (byte 0x{raw[e.start]:02x}); save the log "
            "as UTF-8 CSV"
        ) from None


def _with_source(build, path: Path) -> RunLog:
    try:
        return build()
    except RunLogError as e:
        if str(e).startswith(str(path)):
            raise
        raise RunLogError(f"{path}: {e}", e.column, e.row, e.value) from None


def load_run_log(path) -> RunLog:
    """Reads a log: CSV with a header row naming the columns t,u_x,u_y and any of
    x_M,y_M,xdot_M,ydot_M,beta_x,beta_y (SI units, angles in rad; other columns are
    ignored), or an .npz with arrays of those names.

    The CSV is UTF-8 (a byte-order mark is allowed) or UTF-16 with a byte-order mark;
    lines starting with ``#`` are comments, and a commented header (``# t,u_x,...`` as
    ``np.savetxt`` writes it) is used when no other names the columns. Anything
    unreadable is a RunLogError naming the file and what is wrong."""
    path = Path(path)
    if path.is_dir():
        raise RunLogError(f"{path}: a directory, not a log file")
    if not path.exists():
        raise RunLogError(f"{path}: no such file")
    if not path.is_file():
        # a FIFO or a device: reading it would block, or never end (/dev/zero)
        raise RunLogError(f"{path}: not a regular file (a pipe or a device?), not a log")
    if path.suffix.lower() == ".npz":
        return _load_npz(path)
    try:
        raw = path.read_bytes()
    except OSError as e:
        raise RunLogError(f"{path}: cannot be read ({_one_line(e)})") from None
    if raw.startswith(b"PK\x03\x04") or raw.startswith(b"\x93NUMPY"):
        raise RunLogError(
            f"{path}: a NumPy file, not CSV text; name it .npz if it is an np.savez archive"
        )
    text = _decode(path, raw)
    try:
        parsed = list(enumerate(csv.reader(io.StringIO(text, newline="")), start=1))
    except csv.Error as e:
        raise RunLogError(f"{path}: not a readable CSV file ({_one_line(e)})") from None
    comments = [(n, r) for n, r in parsed if r and r[0].lstrip().startswith("#")]
    rows = [
        (n, r)
        for n, r in parsed
        if r and any(c.strip() for c in r) and not r[0].lstrip().startswith("#")
    ]
    if not rows:
        raise RunLogError(f"{path}: empty file")

    def names(row):
        return [c.strip() for c in row]

    if (
        comments
        and comments[0][0] < rows[0][0]
        and not set(names(rows[0][1])) & set(_KNOWN_COLUMNS)
    ):
        # np.savetxt's default writes the header as a comment: use the last comment before
        # the data if it names the columns
        n, r = [c for c in comments if c[0] < rows[0][0]][-1]
        cells = [r[0].lstrip()[1:], *r[1:]]
        if set(names(cells)) & set(_KNOWN_COLUMNS):
            rows.insert(0, (n, cells))
    header = names(rows[0][1])
    if len(set(header)) != len(header):
        raise RunLogError(f"{path}: repeated column names in the header {header}")
    wanted = {n: i for i, n in enumerate(header) if n in _KNOWN_COLUMNS}
    data = {n: np.empty(len(rows) - 1) for n in wanted}
    for k, (line, row) in enumerate(rows[1:]):
        if len(row) != len(header):
            raise RunLogError(
                f"{path}, line {line}: {len(row)} fields, the header has {len(header)}", row=k
            )
        for n, i in wanted.items():
            try:
                data[n][k] = _cell_number(row[i])
            except ValueError:
                raise RunLogError(
                    f"{path}, line {line}, column {n}: not a number: {row[i]!r}",
                    column=n,
                    row=k,
                    value=row[i],
                ) from None
    if len(rows) < 3:
        raise RunLogError(f"{path}: fewer than two samples")
    return _with_source(lambda: _from_columns(data, str(path)), path)


def _cell_number(cell: str) -> float:
    """A CSV cell as a number. Python's float() also reads '1_0' as 10 and other scripts'
    digits ('\u0661' as 1): in a log those are corrupt cells, not numbers."""
    if "_" in cell or not cell.isascii():
        raise ValueError(cell)
    return float(cell)


def _noise_std(noise, outputs) -> dict:
    """Per-output standard deviations from {output or group ('pos', 'vel', 'angle'): std}."""
    if noise is None:
        return {}
    if not isinstance(noise, dict):
        raise TypeError(
            f"noise must be a dict {{output or 'pos'/'vel'/'angle': std}}, got "
            f"{type(noise).__name__}"
        )
    std = {}
    for key, v in noise.items():
        names = _GROUPS.get(key, (key,)) if isinstance(key, str) else (key,)
        if names[0] not in OUTPUTS:
            raise ValueError(
                f"noise: unknown key {key!r}; use pos, vel, angle or one of {', '.join(OUTPUTS)}"
            )
        if isinstance(v, bool) or not isinstance(v, numbers.Real):
            raise TypeError(f"noise: {key} must be a number, got {v!r}")
        try:
            v = float(v)
        except OverflowError:  # an int beyond the float range
            v = math.inf
        if not (math.isfinite(v) and v >= 0):
            raise ValueError(f"noise: {key} must be finite and >= 0, got {v}")
        hi = 1e3 * _NOMINAL_STD[names[0]]
        if v > hi:
            unit = UNITS[names[0]]
            raise ValueError(
                f"noise: {key} = {v:g} {unit} is no sensor's noise standard deviation (at most "
                f"{hi:g} {unit}); the noise argument is in SI units, angles in rad"
            )
        for n in names:
            std[n] = v
    return {n: s for n, s in std.items() if n in outputs}


def _options(method, rtol, atol):
    # named here: the core's refusal of method=None lists pybind11 overloads, and
    # float("x") does not say which argument it was
    if not isinstance(method, str):
        raise TypeError(f"method must be a string, got {method!r}")
    for name, v in (("rtol", rtol), ("atol", atol)):
        if isinstance(v, bool) or not isinstance(v, numbers.Real):
            raise TypeError(f"{name} must be a number, got {v!r}")
    return solver_options(method, rtol, atol)


def simulate_run_log(
    crane: Crane,
    t,
    u,
    x0=None,
    outputs=SENSOR_NAMES,
    noise=None,
    seed=None,
    method: str = "dop853",
    rtol: float = 1e-10,
    atol: float = 1e-12,
) -> RunLog:
    """What the crane's sensors would log for controls u (K, 2) held between the sample
    times t (K,): the outputs at t, with Gaussian noise of the given standard deviations
    (``noise={'pos': 0.5e-3, 'angle': np.deg2rad(0.1)}``, or by output name)."""
    outputs = tuple(outputs)
    clean = RunLog(t, u, np.zeros((np.size(t), len(outputs))), outputs)
    x0 = np.zeros(8) if x0 is None else np.asarray(x0, dtype=np.float64)
    o = _options(method, rtol, atol)
    r, *_ = _core.measurement_residuals(
        crane, x0, clean.t, clean.u[:-1], clean.t, clean.y, list(outputs),
        np.ones(len(outputs)), o, False,
    )  # fmt: skip
    y = np.array(r)
    std = _noise_std(noise, outputs)
    if std:
        rng = np.random.default_rng(seed)
        for j, n in enumerate(outputs):
            if std.get(n, 0.0) > 0:
                y[:, j] += rng.normal(0.0, std[n], size=y.shape[0])
    return RunLog(clean.t, clean.u, y, outputs)


# An excitation beyond these is no identification run (a day at 100 Hz is 1e7 samples),
# only memory and minutes of sines.
_MAX_EXCITATION_SAMPLES = 10**7
_MAX_MULTISINE_TERMS = 10**9


def excitation(
    T: float = 10.0,
    dt: float = 0.01,
    u_max=15.0,
    kind: str = "multisine",
    band=(0.1, 2.0),
    seed=0,
):
    """A persistently exciting input for identification: (t (K,), u (K, 2)) on a grid of
    step dt over [0, T], |u| <= u_max per axis.

    ``multisine``: a sum of sines at the harmonics of 1/T inside ``band`` [Hz] with
    Schroeder phases (low crest factor), the two axes on interleaved harmonics so that
    their effects separate; it moves the carts back and forth through zero velocity
    (Coulomb friction) at many speeds and drives the pendulum near its natural frequency.
    ``prbs``: a random binary signal +-u_max held for at least 1 / band[1] s."""
    if kind not in ("multisine", "prbs"):
        raise ValueError(f"kind must be 'multisine' or 'prbs', got {kind!r}")
    T, dt = _real_setting("T", T), _real_setting("dt", dt)
    if not (math.isfinite(T) and T > 0 and math.isfinite(dt) and 0 < dt <= T / 2):
        raise ValueError(f"need T > 0 and 0 < dt <= T / 2, got T = {T}, dt = {dt}")
    try:
        um = np.broadcast_to(np.asarray(u_max, dtype=np.float64), (2,))
    except (TypeError, ValueError):
        raise ValueError(f"u_max must be a number or a pair of numbers, got {u_max!r}") from None
    if not (np.isfinite(um).all() and (um > 0).all()):
        raise ValueError(f"u_max must be finite and > 0, got {u_max}")
    try:
        f_lo, f_hi = (_real_setting("band", b) for b in band)
    except (TypeError, ValueError):
        raise ValueError(f"band must be a pair (low, high) [Hz], got {band!r}") from None
    if not (0 < f_lo < f_hi <= 0.5 / dt):
        raise ValueError(
            f"band must satisfy 0 < low < high <= the Nyquist frequency {0.5 / dt} Hz, got {band}"
        )
    if kind == "prbs" and seed is not None:
        if isinstance(seed, bool) or not isinstance(seed, numbers.Integral) or seed < 0:
            raise ValueError(f"seed must be None or an integer >= 0, got {seed!r}")
    K = round(T / dt) + 1
    if K > _MAX_EXCITATION_SAMPLES:
        # checked before allocating: T = 1e7 s at 10 ms asked for 24 GB
        raise ValueError(
            f"T / dt = {T / dt:.3g} samples, more than {_MAX_EXCITATION_SAMPLES:.0e}: no "
            "identification run is that long; shorten T or coarsen dt"
        )
    if kind == "multisine":
        n_h = math.floor(f_hi * T) - max(1, math.ceil(f_lo * T)) + 1
        if n_h < 2:
            raise ValueError(f"band {band} holds fewer than two harmonics of 1/T = {1 / T} Hz")
        if n_h * K > _MAX_MULTISINE_TERMS:
            raise ValueError(
                f"band {band} holds {n_h} harmonics of 1/T = {1 / T:g} Hz over {K} samples: "
                f"more than {_MAX_MULTISINE_TERMS:.0e} sine evaluations; narrow the band or "
                "shorten T"
            )
    t = np.arange(K) * dt
    u = np.empty((K, 2))
    if kind == "multisine":
        harmonics = np.arange(max(1, math.ceil(f_lo * T)), math.floor(f_hi * T) + 1)
        # harmonics a chunk at a time: the (K, harmonics) table of all of them took 1.8 TiB
        # for T = 1000 s at dt = 1 ms
        chunk = max(1, 2**22 // K)
        for axis in range(2):
            h = harmonics[axis::2] if harmonics.size >= 4 else harmonics
            n = h.size
            phase = -np.pi * np.arange(1, n + 1) * np.arange(n) / n  # Schroeder
            s = np.zeros(K)
            for i in range(0, n, chunk):
                j = slice(i, i + chunk)
                s += np.sin(2 * np.pi * np.outer(t, h[j] / T) + phase[j]).sum(axis=1)
            # normalised first: u_max * s overflows for u_max near the float range
            u[:, axis] = um[axis] * (s / np.abs(s).max())
    else:
        rng = np.random.default_rng(seed)
        hold = max(1, int(round(1.0 / (f_hi * dt))))
        for axis in range(2):
            levels = rng.choice([-1.0, 1.0], size=K // hold + 1)
            u[:, axis] = um[axis] * np.repeat(levels, hold)[:K]
    return t, u


@dataclass
class IdentificationResult:
    """What ``identify`` found.

    crane: a Crane with the fitted parameters; estimates, std_errors: dicts by parameter
    name (standard errors from the Gauss-Newton covariance s^2 (J'J)^-1 of the weighted
    residuals, s^2 their variance); correlation: (p, p) in the order of ``names``;
    residual_rms: per output, in its unit; noise_std: the standard deviation each output
    was weighted with (given, or estimated from the data); x0, and x0_std_errors by state
    for the fitted ones; y_fit: the model's outputs at the estimate; iterations (Jacobian
    evaluations), wall_time [s], cost (1/2 sum of squared weighted residuals); success,
    message and problems (why a fit is not to be trusted: see ``identify``)."""

    crane: Crane
    names: tuple
    estimates: dict
    std_errors: dict
    correlation: np.ndarray
    residual_rms: dict
    noise_std: dict
    x0: np.ndarray
    x0_std_errors: dict | None
    y_fit: np.ndarray
    data: RunLog
    iterations: int
    evaluations: int
    wall_time: float
    cost: float
    success: bool
    message: str
    start: dict = field(default_factory=dict)
    problems: tuple = ()

    def __repr__(self) -> str:
        est = ", ".join(
            f"{n}={self.estimates[n]:.6g}+-{self.std_errors[n]:.2g}" for n in self.names
        )
        return (
            f"IdentificationResult({est}; success={self.success}, cost={self.cost:.6g}, "
            f"iterations={self.iterations}, evaluations={self.evaluations}, "
            f"{len(self.data)} samples of {', '.join(self.data.outputs)}, "
            f"y_fit {self.y_fit.shape}, message={self.message!r})"
        )

    def relative_std_errors(self) -> dict:
        return {
            n: self.std_errors[n] / abs(v) if v else math.inf for n, v in self.estimates.items()
        }

    def table(self) -> str:
        lines = [
            f"{'parameter':<12} {'start':>12} {'estimate':>12} {'std error':>11} {'relative':>9}"
        ]
        rel = self.relative_std_errors()
        for n in self.names:
            lines.append(
                f"{n:<12} {self.start.get(n, math.nan):>12.6g} {self.estimates[n]:>12.6g}"
                f" {self.std_errors[n]:>11.3g} {rel[n]:>8.2%}"
            )
        return "\n".join(lines)

    def to_dict(self) -> dict:
        return {
            "estimates": self.estimates,
            "std_errors": self.std_errors,
            "relative_std_errors": self.relative_std_errors(),
            "start": self.start,
            "correlation": {"names": list(self.names), "matrix": self.correlation.tolist()},
            "residual_rms": self.residual_rms,
            "noise_std": self.noise_std,
            "x0": self.x0.tolist(),
            "x0_std_errors": self.x0_std_errors,
            "iterations": self.iterations,
            "evaluations": self.evaluations,
            "wall_time": self.wall_time,
            "cost": self.cost,
            "success": self.success,
            "message": self.message,
            "problems": list(self.problems),
            "params": self.crane.params.to_dict(),
            "samples": len(self.data),
            "outputs": list(self.data.outputs),
        }


def _param_bounds(names, start, bounds) -> tuple:
    constraint = {f["name"]: f["constraint"] for f in _core.Params.fields()}
    lo, hi = [], []
    for n in names:
        if n in bounds:
            try:
                a, b = (float(v) for v in bounds[n])
            except (TypeError, ValueError, OverflowError):
                raise ValueError(f"bounds for {n}: need two numbers, got {bounds[n]!r}") from None
            if any(math.isfinite(v) and abs(v) > _MAX_BOUND for v in (a, b)):
                # SciPy's trust region scales its steps by the distance to the bounds: at
                # 1e308 that overflows, and the fit failed inside least_squares
                raise ValueError(
                    f"bounds for {n}: ({a:g}, {b:g}) reaches beyond +-{_MAX_BOUND:g}, no "
                    "physical value; use math.inf for no bound"
                )
            if not (a < b) or math.isnan(a) or math.isnan(b):
                raise ValueError(f"bounds for {n}: need low < high, got ({a}, {b})")
            if constraint[n] == "> 0" and a <= 0:
                raise ValueError(f"bounds for {n}: {n} must stay > 0, so low must be > 0, got {a}")
            if constraint[n] == ">= 0" and a < 0:
                raise ValueError(
                    f"bounds for {n}: {n} must stay >= 0, so low must be >= 0, got {a}"
                )
        else:
            # a positive field may not reach 0; 1e-6 of its start is far below any physical
            # value and keeps the model well defined
            a = 1e-6 * abs(start[n]) if constraint[n] == "> 0" else 0.0
            b = math.inf
        if not (a <= start[n] <= b):
            raise ValueError(f"the start value {n} = {start[n]} lies outside its bounds ({a}, {b})")
        lo.append(a)
        hi.append(b)
    return np.array(lo), np.array(hi)


def _difference_noise(y: np.ndarray, nominal: float) -> float:
    """The standard deviation of white noise on a signal that is smooth at the sample rate,
    from its third differences: they cancel the signal up to its third derivative times
    dt^3 and multiply the noise's variance by 20. The median absolute deviation ignores
    the rare samples where the signal is not smooth (a control step). Floored far below
    any sensor, so that noise-free data get large but finite weights."""
    d3 = np.diff(y, 3)
    if d3.size < 3:
        return nominal
    mad = float(np.median(np.abs(d3 - np.median(d3))))
    return max(1.4826 * mad / math.sqrt(20.0), 1e-9 * nominal)


def _default_x0(data: RunLog) -> np.ndarray:
    """At rest at the first measured position (a log normally starts with the crane
    still; the angles' first samples are noise, not a swing)."""
    x0 = np.zeros(8)
    for i, n in ((0, "x_M"), (1, "y_M")):
        if n in data.outputs:
            x0[i] = data.output(n)[0]
    return x0


def _rank_check(Jw: np.ndarray, names: tuple, what: str):
    """Raises IdentifiabilityError when the columns of the weighted Jacobian are (nearly)
    dependent, naming the parameters that the weakest direction mixes."""
    norms = np.linalg.norm(Jw, axis=0)
    dead = [n for n, v in zip(names, norms) if not v > 0]
    if dead:
        raise IdentifiabilityError(
            f"{what}: the data do not depend on {', '.join(dead)} at all (their columns of the "
            "residual Jacobian are zero): excite the axis they act on, measure the outputs they "
            "move, or leave them out of fit",
            tuple(dead),
        )
    Jn = Jw / norms
    _, s, vt = np.linalg.svd(Jn, full_matrices=False)
    if s[-1] < 1e-7 * s[0]:
        v = vt[-1]
        involved = tuple(n for n, c in zip(names, v) if abs(c) > 0.2)
        cov = np.linalg.pinv(Jn.T @ Jn)
        d = np.sqrt(np.clip(np.diag(cov), 1e-300, None))
        corr = cov / np.outer(d, d)
        raise IdentifiabilityError(
            f"{what}: the data cannot tell apart {', '.join(involved)} (the residual Jacobian is "
            f"rank deficient: singular values {s[0]:.3g} ... {s[-1]:.3g}); fix some of them, "
            "or use an input that excites them differently (crane3d.excitation)",
            involved,
            corr,
        )


def _real_setting(name: str, v) -> float:
    if isinstance(v, bool) or not isinstance(v, (numbers.Real, str)):
        raise TypeError(f"{name} must be a number, got {v!r}")
    try:
        return float(v)
    except ValueError:
        raise ValueError(f"{name} must be a number, got {v!r}") from None


def _positive_int(name: str, v) -> int:
    # bool is an Integral, but True for a count is always a slip; a float never matches
    # SciPy's evaluation counter, so 2.5 would never stop
    if isinstance(v, bool) or not isinstance(v, numbers.Integral):
        raise TypeError(f"{name} must be a positive integer, got {v!r}")
    if v < 1:
        raise ValueError(f"{name} must be >= 1, got {v}")
    return int(v)


def _tolerance(name: str, v) -> float:
    if isinstance(v, bool) or not isinstance(v, numbers.Real):
        raise TypeError(f"{name} must be a number, got {v!r}")
    v = float(v)
    if not (math.isfinite(v) and 0 < v < 1):
        raise ValueError(f"{name} must be finite and in (0, 1), got {v}")
    return v


def _check_bounds_keys(bounds, names) -> dict:
    if bounds is None:
        return {}
    if not isinstance(bounds, dict):
        raise TypeError(f"bounds must be a dict {{name: (low, high)}}, got {type(bounds).__name__}")
    for key, pair in bounds.items():
        if key not in names:
            what = "not a parameter" if key not in Crane.param_names else "not fitted"
            raise ValueError(
                f"bounds: {key!r} is {what}; bounds apply to the fitted parameters: "
                f"{', '.join(names) or 'none'}"
            )
        if isinstance(pair, (str, bytes)) or np.ndim(pair) != 1 or len(pair) != 2:
            raise ValueError(f"bounds for {key}: need a pair (low, high), got {pair!r}")
    return dict(bounds)


def _start_steps(data: RunLog) -> int:
    span = float(data.t[-1] - data.t[0])
    return int(max(_MIN_STEPS, _START_STEPS_PER_SAMPLE * len(data), _START_STEPS_PER_SECOND * span))


def _check_sampling(data: RunLog) -> None:
    with np.errstate(over="ignore"):  # t = (-1e308, 1e308): an infinite interval
        dt = np.diff(data.t)
    k = int(np.argmax(dt))
    if not dt[k] <= _MAX_SAMPLE_INTERVAL:
        raise RunLogError(
            f"t[{k + 1}] - t[{k}] = {dt[k]:g} s: the sample interval must be at most "
            f"{_MAX_SAMPLE_INTERVAL:g} s to show the load's swing (the lab pendulum's period "
            "is 1.4 s); is t in milliseconds, or does the log have a gap (split it there)?",
            column="t",
            row=k + 1,
            value=float(data.t[k + 1]),
        )


def _check_informative(data, names, labels, std, x0, x0_idx):
    """Rejects, before any integration, logs that cannot determine any fitted unknown."""
    n_theta = len(labels)
    K, outputs = len(data), data.outputs
    n_res = K * len(outputs)
    if n_res <= n_theta:
        raise InsufficientDataError(
            f"{K} samples of {len(outputs)} outputs give {n_res} residuals, not more "
            f"than the {n_theta} unknowns",
            labels,
            "too_few_samples",
        )
    if K < max(_MIN_SAMPLES, 2 * n_theta):
        raise InsufficientDataError(
            f"a log of {K} samples is too short to fit {n_theta} unknowns "
            f"({', '.join(labels)}): give at least {max(_MIN_SAMPLES, 2 * n_theta)} samples, "
            "better hundreds over several swings of the load",
            labels,
            "too_few_samples",
        )
    spread = {n: float(np.std(data.y[:, j])) for j, n in enumerate(outputs)}
    if all(spread[n] <= 3.0 * std[n] for n in outputs):
        detail = ", ".join(f"{n} {spread[n]:.3g} {UNITS[n]}" for n in outputs)
        raise InsufficientDataError(
            f"no measured output varies beyond its noise level (spread {detail}): the log "
            "shows no motion to fit the parameters to; check that the crane moved (forces "
            "well above the Coulomb friction) and that the right columns were logged",
            labels,
            "no_variation",
        )
    moving_start = bool(np.any(x0[2:] != 0)) or any(i >= 2 for i in x0_idx)
    if not np.any(data.u) and not moving_start:
        raise InsufficientDataError(
            "the controls are zero throughout and the run starts at rest: the model predicts "
            "no motion for any parameters; log a run with forces (crane3d.excitation), or "
            "fit the initial state (fit_x0=True) of a free swing",
            labels,
            "no_excitation",
        )


def identify(
    crane: Crane,
    data: RunLog,
    fit=DEFAULT_FIT,
    x0=None,
    fit_x0=None,
    noise=None,
    bounds=None,
    method: str = "dop853",
    rtol: float = 1e-8,
    atol: float = 1e-10,
    max_iterations: int = 100,
    xtol: float = 1e-8,
    ftol: float = 1e-8,
    progress=None,
) -> IdentificationResult:
    """Fits the ``Params`` fields named in ``fit`` (one name, or a sequence of names; and
    with ``fit_x0`` the initial state) to a logged run by weighted least squares on the
    outputs at the sample times, starting from ``crane``'s parameters.

    Each output is weighted by 1 / its noise standard deviation: ``noise`` gives it
    ({'pos': 0.5e-3, 'angle': np.deg2rad(0.1)} or by output name, SI units); without it,
    it is estimated from the data's third differences, and where the fit's residuals
    disagree with that by more than a third, re-estimated from them and the fit repeated.
    ``x0`` defaults to rest at the first measured position, with the cart positions of
    the measured axes fitted; ``fit_x0`` = True fits all 8 states of x0, False none, a
    list those state indices (with x0 given the default is none). ``bounds`` ({name: (low,
    high)}, fitted names only) narrow the physical ones (masses > 0, friction >= 0).
    ``max_iterations`` (a positive integer) bounds the evaluations of each pass, and the
    integration work of each evaluation and of the whole fit is bounded by the log's
    length, so that trial parameters that make the model stiff are rejected rather than
    integrated for minutes. ``progress`` is called after every iteration with a dict
    (stage, iteration, cost, params).

    A fit that ends but should not be trusted returns ``success=False``, with the reasons
    in ``message`` and ``problems``: the residuals of an output are more than 3 times the
    noise level it was given or first estimated with (the model does not explain the
    data, e.g. a start in the wrong basin), an unknown ends at a bound (its standard error
    means nothing there), a standard error exceeds its estimate, or the solver stopped
    without converging. Check ``success`` before using ``crane``.

    Raises RunLogError (unusable data, a sample interval above 1 s), TypeError /
    ValueError (unknown or repeated parameter names, bounds for names not fitted, an
    implausible noise level, bad options),
    InsufficientDataError (before any integration: too few samples for the unknowns, no
    output varying beyond its noise, zero controls from rest), IdentifiabilityError (the
    data cannot determine some fitted parameters: says which), IdentificationError (the
    start leaves the model's domain or is too stiff to integrate, the fit used up its
    integration budget)."""
    from scipy.optimize import least_squares

    t_start = time.perf_counter()
    if not isinstance(data, RunLog):
        raise TypeError(f"data must be crane3d.RunLog, got {type(data).__name__}")
    _check_sampling(data)
    names = _name_tuple(fit, "fit")
    known = Crane.param_names
    for n in names:
        if n not in known:
            raise ValueError(f"unknown parameter '{n}' in fit; identifiable: {', '.join(known)}")
    if len(set(names)) != len(names):
        raise ValueError(f"fit lists a parameter twice: {names}")
    if not names and not fit_x0:
        raise ValueError("nothing to fit: give parameter names in fit, or fit_x0=True")
    max_iterations = _positive_int("max_iterations", max_iterations)
    xtol = _tolerance("xtol", xtol)
    ftol = _tolerance("ftol", ftol)
    idx = [known.index(n) for n in names]
    p0 = {n: float(getattr(crane.params, n)) for n in names}
    lo, hi = _param_bounds(names, p0, _check_bounds_keys(bounds, names))
    if fit_x0 is None:
        # the cart's start on a measured axis is as uncertain as that first sample, and a
        # position offset fixed at a noisy sample biases the friction estimates: fit it (it
        # is nearly free, F does not depend on the positions)
        fit_x0 = [i for i, n in ((0, "x_M"), (1, "y_M")) if n in data.outputs] if x0 is None else []
    if progress is not None and not callable(progress):
        raise TypeError(f"progress must be callable or None, got {progress!r}")
    try:
        x0 = _default_x0(data) if x0 is None else np.asarray(x0, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"x0 must be 8 finite numbers, got {x0!r}") from None
    if x0.shape != (8,) or not np.isfinite(x0).all():
        raise ValueError(f"x0 must be 8 finite numbers, got {x0!r}")
    if fit_x0 is True:
        x0_idx = list(range(8))
    elif fit_x0 is False:
        x0_idx = []
    else:
        entries = list(fit_x0) if np.ndim(fit_x0) == 1 else None
        if entries is None or not all(
            isinstance(i, (numbers.Integral, np.integer)) and not isinstance(i, (bool, np.bool_))
            for i in entries
        ):
            raise ValueError(
                f"fit_x0 must be None, True, False or a list of state indices 0..7, got {fit_x0!r}"
            )
        x0_idx = sorted({int(i) for i in entries})
        if any(not 0 <= i < 8 for i in x0_idx):
            raise ValueError(f"fit_x0: state indices must be in 0..7, got {fit_x0}")
    fit_x0 = bool(x0_idx)
    o = _options(method, rtol, atol)
    n_theta = len(names) + len(x0_idx)
    outputs = data.outputs
    n_res = len(data) * len(outputs)
    labels = names + tuple(f"x0[{i}]" for i in x0_idx)

    std = _noise_std(noise, outputs)
    for n, v in std.items():
        if not v > 0:
            raise ValueError(f"noise for {n} is 0: it would weight {n} infinitely")
        if v < 1e-9 * _NOMINAL_STD[n]:
            raise ValueError(
                f"noise for {n} is {v:g} {UNITS[n]}, below {1e-9 * _NOMINAL_STD[n]:g}: no "
                "sensor resolves that, and its weight would swamp every other output; the "
                "noise argument is in SI units, angles in rad"
            )
    given = set(std)
    for j, n in enumerate(outputs):
        if n not in std:
            std[n] = _difference_noise(data.y[:, j], _NOMINAL_STD[n])
    first_std = dict(std)
    _check_informative(data, names, labels, std, x0, x0_idx)

    half_pi = math.pi / 2
    x_lo = np.array([-np.inf, -np.inf, -half_pi, -half_pi] + [-np.inf] * 4)
    lo = np.concatenate([lo, x_lo[x0_idx]])
    hi = np.concatenate([hi, -x_lo[x0_idx]])
    theta0 = np.concatenate([[p0[n] for n in names], x0[x0_idx]])
    # the model is time-invariant: integrate from t = 0, so that a log stamped with a
    # clock far from zero (t[0] = 1e12 s) keeps the resolution of its intervals instead of
    # failing as "too stiff" where its step sizes fall below the spacing of the floats
    t_grid, U = data.t - data.t[0], np.ascontiguousarray(data.u[:-1])

    def x0_of(theta):
        if not x0_idx:
            return x0
        xs = x0.copy()
        xs[x0_idx] = theta[len(names) :]
        return xs

    cache = {}
    counts = {"evaluations": 0, "iterations": 0}
    start_cap = _start_steps(data)
    # set by the first evaluation, from the start's own cost
    budget = {"cap": start_cap, "left": start_cap, "total": None}

    def evaluate(theta, w, jacobian):
        key = (theta.tobytes(), w.tobytes())
        hit = cache.get(key)
        if hit is not None and (hit[2] is not None or not jacobian):
            return hit
        if budget["left"] <= 0:
            raise _BudgetExhausted
        c = crane.with_params(**dict(zip(names, theta[: len(names)].tolist())))
        counts["evaluations"] += 1
        o.max_steps = int(min(budget["cap"], budget["left"]))
        try:
            r, _, J, dr_dx0, dr_dp, stats = _core.measurement_residuals(
                c, x0_of(theta), t_grid, U, t_grid, data.y, list(outputs), w, o, jacobian,
                bool(x0_idx), idx,
            )[:6]  # fmt: skip
        except SolverError:
            budget["left"] -= o.max_steps
            raise
        steps = int(stats.get("steps", 0))
        if budget["total"] is None:
            budget["cap"] = max(_MIN_STEPS, _TRIAL_FACTOR * steps)
            budget["total"] = max(_MIN_BUDGET, _BUDGET_FACTOR * steps)
            budget["left"] = budget["total"]
        budget["left"] -= steps
        jac = None
        if jacobian:
            # the core returns all 16 parameter columns for an empty list: with fit=()
            # none of them is an unknown
            dp = dr_dp[:, : len(names)]
            jac = np.hstack([dp, dr_dx0[:, x0_idx]]) if x0_idx else dp
        cache.clear()
        cache[key] = (r, J, jac)
        return cache[key]

    def solve(theta_start, w, stage):
        def fun(theta):
            # with the Jacobian: trust-region steps are mostly accepted, and the Jacobian
            # asked for next is then at this point (one pass instead of two)
            try:
                return evaluate(theta, w, True)[0].ravel()
            except (DomainError, SolverError):
                # a trial point whose run leaves the domain, defeats the solver or needs
                # more steps than a healthy run by far (stiff): an infinite residual makes
                # the trust region shrink back (SciPy's trf)
                return np.full(n_res, np.inf)

        def jac(theta):
            r, J, Jr = evaluate(theta, w, True)
            counts["iterations"] += 1
            if progress is not None:
                progress(
                    {
                        "stage": stage,
                        "iteration": counts["iterations"],
                        "cost": J,
                        "params": dict(zip(names, theta[: len(names)].tolist())),
                    }
                )
            return Jr

        try:
            _, _, Jr = evaluate(theta_start, w, True)
        except (DomainError, SolverError) as e:
            hint = ""
            if isinstance(e, SolverError) and budget["total"] is None:
                hint = (
                    f" (the start may take {start_cap} integration steps, "
                    f"{_START_STEPS_PER_SAMPLE} per sample: a model this stiff, e.g. a tiny "
                    "rope or huge friction, is far from any real crane)"
                )
            raise IdentificationError(
                f"the starting point cannot be simulated over the log: {type(e).__name__}: "
                f"{e}{hint}"
            ) from e
        _rank_check(Jr, labels, "at the starting point")
        return least_squares(
            fun, theta_start, jac=jac, bounds=(lo, hi), method="trf", x_scale="jac",
            xtol=xtol, ftol=ftol, gtol=1e-10, max_nfev=max_iterations,
        )  # fmt: skip

    w = np.array([1.0 / std[n] for n in outputs])
    try:
        sol = solve(theta0, w, 1)
        if len(given) < len(outputs):
            # the difference estimate misjudges signals that are rough at the sample rate (a
            # PRBS input's steps): where the residuals disagree with it, re-weight with their
            # own spread and refit from the estimate (a few iterations)
            r1 = evaluate(sol.x, w, False)[0] / w
            dof = n_res / (n_res - n_theta)
            changed = False
            for j, n in enumerate(outputs):
                if n in given:
                    continue
                s_res = max(float(np.sqrt(np.mean(r1[:, j] ** 2) * dof)), 1e-9 * _NOMINAL_STD[n])
                if not 0.75 < s_res / std[n] < 1.33:
                    std[n] = s_res
                    changed = True
            if changed:
                w = np.array([1.0 / std[n] for n in outputs])
                sol = solve(sol.x, w, 2)
        r, J, Jr = evaluate(sol.x, w, True)
    except _BudgetExhausted:
        raise IdentificationError(
            f"the fit used up its integration budget ({budget['total']} steps, "
            f"{_BUDGET_FACTOR} times what the start took) after "
            f"{counts['evaluations']} evaluations: its trial parameters make the model stiff "
            "(tiny rope, huge friction); start nearer the truth, narrow bounds=, or check "
            "that the log's units and columns are right"
        ) from None
    _rank_check(Jr, labels, "at the estimate")
    s2 = float(np.sum(r**2)) / (n_res - n_theta)
    cov = s2 * np.linalg.inv(Jr.T @ Jr)
    se = np.sqrt(np.diag(cov))
    corr = cov / np.outer(se, se)
    theta = sol.x
    est = dict(zip(names, theta[: len(names)].tolist()))
    fitted = crane.with_params(**est)
    xs = x0_of(theta).copy()
    resid = r / w
    y_fit = data.y + resid
    residual_rms = {n: float(np.sqrt(np.mean(resid[:, j] ** 2))) for j, n in enumerate(outputs)}
    problems = _fit_problems(
        sol, labels, theta, se, lo, hi, residual_rms, first_std, given, n_res / (n_res - n_theta)
    )
    message = str(sol.message)
    if problems:
        message = "not a trustworthy fit: " + "; ".join(problems) + f" (solver: {message})"
    return IdentificationResult(
        crane=fitted,
        names=names,
        estimates=est,
        std_errors=dict(zip(names, se[: len(names)].tolist())),
        correlation=corr[: len(names), : len(names)],
        residual_rms=residual_rms,
        noise_std=dict(std),
        x0=xs,
        x0_std_errors=dict(zip(labels[len(names) :], se[len(names) :].tolist()))
        if fit_x0
        else None,
        y_fit=y_fit,
        data=data,
        iterations=counts["iterations"],
        evaluations=counts["evaluations"],
        wall_time=time.perf_counter() - t_start,
        cost=float(J),
        success=bool(sol.success) and not problems,
        message=message,
        start=p0,
        problems=tuple(problems),
    )


class _BudgetExhausted(Exception):
    pass


def _fit_problems(sol, labels, theta, se, lo, hi, residual_rms, first_std, given, dof) -> list:
    """Why a fit that ended should not be trusted (empty: no reason found)."""
    problems = []
    if not sol.success:
        problems.append("the solver stopped before converging")
    misfit = False
    for n, rms in residual_rms.items():
        s_res = rms * math.sqrt(dof)
        # residuals below a thousandth of a typical sensor's noise are integration error
        # on noise-free data, not misfit, however small the difference estimate
        ref = first_std[n] if n in given else max(first_std[n], 1e-3 * _NOMINAL_STD[n])
        if s_res > _MISFIT_RATIO * ref:
            how = "given" if n in given else "estimated from the data"
            problems.append(
                f"the residuals of {n} ({s_res:.3g} {UNITS[n]} rms) are {s_res / ref:.3g} times "
                f"its noise level ({ref:.3g} {UNITS[n]}, {how})"
            )
            misfit = True
    if misfit:
        problems.append(
            "the model does not explain the data: a start in the wrong basin, wrong fixed "
            "parameters, or a wrong log"
        )
    for i, n in enumerate(labels):
        tol = 1e-10 * max(1.0, abs(theta[i]))
        at = lo[i] if theta[i] - lo[i] <= tol else (hi[i] if hi[i] - theta[i] <= tol else None)
        if at is None and sol.active_mask[i] != 0:
            at = lo[i] if sol.active_mask[i] < 0 else hi[i]
        if at is not None:
            problems.append(
                f"{n} ends at its bound {at:g}: the data push it beyond, and its standard error "
                "means nothing there"
            )
        elif not (math.isfinite(se[i]) and se[i] <= abs(theta[i])):
            if n.startswith("x0["):
                continue
            problems.append(
                f"{n} = {theta[i]:.6g} has a standard error of {se[i]:.3g}, larger than itself: "
                "the data do not determine it"
            )
    return problems
