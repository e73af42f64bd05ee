"""The planners' errors and the checks of their arguments, before any work is done.

The lowest layer of crane3d.planning: everything above it takes its errors from here.
"""

from __future__ import annotations

import math

import numpy as np

from .._core import Crane


class TransferInfeasibleError(ValueError):
    """The requested transfer cannot be met: bad bounds, or a target that no admissible
    control reaches in time T."""


class UncertaintyError(ValueError):
    """An uncertainty set, a distribution or a sample count that cannot be used."""


class PlanningSettingError(ValueError):
    """A planner setting that cannot work: an iteration count that is not a positive
    integer, a negative or non-finite weight, a search resolution or scan step that would
    never end or not fit in memory, a horizon far beyond what the move needs.
    Attributes: ``field`` (the argument's name), ``value`` (as given)."""

    def __init__(self, message: str, field: str, value):
        super().__init__(message)
        self.field = field
        self.value = value


# The longest settling window an evaluation takes [s] (as the CLI's --settle).
_MAX_SETTLE = 1.0e3


def default_u_max(crane: Crane) -> float:
    """30 N for force inputs; 1.0 for normalised actuator signals."""
    return 1.0 if crane.params.actuator else 30.0


def _bounds(crane: Crane, u_max) -> np.ndarray:
    b = default_u_max(crane) if u_max is None else u_max
    b = np.broadcast_to(np.asarray(b, dtype=float), (2,)).copy()
    if not np.all(np.isfinite(b)) or np.any(b <= 0):
        raise TransferInfeasibleError(f"u_max must be finite and > 0 per axis, got {u_max!r}")
    return b


def _is_real(v) -> bool:
    return isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, bool)


def _check_settings(T, N, settle) -> None:
    """The scalar arguments, before any work is done (a bad settle would otherwise surface
    only after the optimisation)."""
    for name, v, unit in (("T", T, " [s]"), ("settle", settle, " [s]")):
        if not _is_real(v):
            raise TypeError(f"{name} must be a real number{unit}, got {type(v).__name__}")
        if not (np.isfinite(v) and v > 0):
            raise TransferInfeasibleError(f"{name} must be finite and > 0{unit}, got {v!r}")
    if not isinstance(N, (int, np.integer)) or isinstance(N, bool):
        raise TypeError(f"N must be an integer >= 2, got {type(N).__name__}")
    if N < 2:
        raise TransferInfeasibleError(f"N must be an integer >= 2, got {N!r}")


def _check_effort(max_iter, tol, effort_weight) -> None:
    """The optimiser's settings, nominal and robust alike: a non-integer evaluation bound
    never matches SciPy's counter (it ran forever), a negative one returned the start as
    the optimum."""
    _check_plan_settings(max_iter, effort_weight)
    if (
        not isinstance(tol, (int, float, np.integer, np.floating))
        or isinstance(tol, bool)
        or not (np.isfinite(tol) and 0 < tol < 1)
    ):
        raise PlanningSettingError(f"tol must be a real number in (0, 1), got {tol!r}", "tol", tol)


def _check_count(name: str, value, lo: int = 1) -> int:
    """An iteration or evaluation count: an integer >= lo (bool, a float such as 2.5, or
    a numeric string are refused: SciPy compares counts with ==, so a fractional budget
    is never reached and the solver runs on for ever)."""
    if not isinstance(value, (int, np.integer)) or isinstance(value, bool) or value < lo:
        raise PlanningSettingError(f"{name} must be an integer >= {lo}, got {value!r}", name, value)
    return int(value)


def _check_plan_settings(max_iter, effort_weight) -> tuple:
    """optimize_transfer's robust settings, before its cost is built or anything runs."""
    return _check_count("max_iter", max_iter), _check_weight("effort_weight", effort_weight)


def _check_weight(name: str, value) -> float:
    """A cost weight: a finite real >= 0."""
    if (
        not isinstance(value, (int, float, np.integer, np.floating))
        or isinstance(value, bool)
        or not (math.isfinite(value) and value >= 0)
    ):
        raise PlanningSettingError(f"{name} must be finite and >= 0, got {value!r}", name, value)
    return float(value)


def _check_settle(settle) -> float:
    if (
        not isinstance(settle, (int, float, np.integer, np.floating))
        or isinstance(settle, bool)
        or not (math.isfinite(settle) and 0 < settle <= _MAX_SETTLE)
    ):
        raise UncertaintyError(f"settle must be in (0, {_MAX_SETTLE:g}] s, got {settle!r}")
    return float(settle)


def _check_target(target) -> np.ndarray:
    t = np.asarray(target, dtype=float)
    if t.shape != (2,) or not np.all(np.isfinite(t)):
        raise ValueError(f"target must be a finite (x, y) pair [m], got {target!r}")
    return t


def _check_tolerances(**values):
    for name, v in values.items():
        if not (
            isinstance(v, (int, float, np.integer, np.floating))
            and not isinstance(v, bool)
            and math.isfinite(v)
            and v > 0
        ):
            raise PlanningSettingError(f"{name} must be finite and > 0, got {v!r}", name, v)
