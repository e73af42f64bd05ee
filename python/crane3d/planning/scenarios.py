"""Sets of cranes that differ from a base crane in some parameters: the scenarios a robust
plan is optimised over, and the finer grids it is evaluated on."""

from __future__ import annotations

import itertools
import math
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from .._core import Crane, Params
from ..errors import ParameterError
from .settings import UncertaintyError

# Params fields that a set may vary: the real-valued ones (friction and actuator pick a
# model, they are not a quantity with an error band).
_NUMERIC = tuple(k for k, v in Params().to_dict().items() if isinstance(v, float))
# The pendulum frequency sqrt(g / l) sets how the residual sway varies along the rope
# length, and a plan swings most between its scenarios: over rope 0.4-0.6 m x payload
# 0.5-1.5 kg (T = 5 s, N = 100) 5 levels left 0.098 deg at worst, 7 levels 0.095 deg.
_DEFAULT_LEVELS = {"rope_length": 7}
_OTHER_LEVELS = 3
_MAX_SCENARIOS = 1000
# Evaluation sets are cheaper per crane (one simulation) and run in bounded batches.
_MAX_EVALUATION = 20_000


def _base_params(crane) -> dict:
    if isinstance(crane, Crane):
        return crane.params.to_dict()
    if isinstance(crane, Params):
        return crane.to_dict()
    if isinstance(crane, Mapping):
        return {**Params().to_dict(), **crane}
    raise TypeError(f"crane must be a Crane, Params or dict, got {type(crane).__name__}")


def _check_name(name) -> str:
    if not isinstance(name, str) or name not in _NUMERIC:
        raise UncertaintyError(
            f"unknown parameter {name!r} in the uncertainty set; known: {', '.join(_NUMERIC)}"
        )
    return name


def _check_uncertainty(uncertainty) -> dict:
    if not isinstance(uncertainty, Mapping) or not uncertainty:
        raise UncertaintyError(
            f"uncertainty must be a non-empty dict {{parameter: (low, high)}}, got {uncertainty!r}"
        )
    out = {}
    for name, band in uncertainty.items():
        _check_name(name)
        try:
            if isinstance(band, (str, bytes)):
                raise TypeError
            lo, hi = (float(v) for v in band)
        except (TypeError, ValueError):
            raise UncertaintyError(
                f"uncertainty[{name!r}] must be a (low, high) pair of numbers, got {band!r}"
            ) from None
        if not (math.isfinite(lo) and math.isfinite(hi)):
            raise UncertaintyError(f"uncertainty[{name!r}] = ({lo:g}, {hi:g}) is not finite")
        if not lo < hi:
            raise UncertaintyError(
                f"uncertainty[{name!r}] = ({lo:g}, {hi:g}) is empty or inverted: need low < high"
            )
        out[name] = (lo, hi)
    return out


def _cranes(base: dict, names, values, where: str = "the uncertainty set holds") -> list:
    """One Crane per row of values; a row the model rejects is named with its values."""
    out = []
    for row in values:
        change = dict(zip(names, (float(v) for v in row)))
        try:
            out.append(Crane(Params.from_dict({**base, **change})))
        except ParameterError as e:
            at = ", ".join(f"{k} = {v:g}" for k, v in change.items())
            raise UncertaintyError(f"{where} an invalid crane ({at}): {e}") from e
    return out


@dataclass
class ScenarioSet:
    """Cranes that differ from a base crane in `names`: values[i] is crane i's (one column
    per name); `cranes` are built, validated models."""

    names: tuple
    values: np.ndarray
    cranes: list
    base: dict = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.cranes)


def _levels(uncertainty: dict, samples) -> dict:
    if samples is None:
        out = {n: _DEFAULT_LEVELS.get(n, _OTHER_LEVELS) for n in uncertainty}
    elif isinstance(samples, Mapping):
        unknown = set(samples) - set(uncertainty)
        if unknown:
            raise UncertaintyError(f"samples names parameters outside the set: {sorted(unknown)}")
        given = dict(samples)
        out = {n: given.get(n, _DEFAULT_LEVELS.get(n, _OTHER_LEVELS)) for n in uncertainty}
    else:
        out = {n: samples for n in uncertainty}
    for n, k in out.items():
        if not isinstance(k, (int, np.integer)) or isinstance(k, bool) or k < 1:
            raise UncertaintyError(f"samples for {n!r} must be an integer >= 1, got {k!r}")
    return {n: int(k) for n, k in out.items()}


def _grid(crane, unc: dict, levels: dict, limit: int, what: str) -> ScenarioSet:
    count = math.prod(levels.values())
    if count > limit:
        raise UncertaintyError(
            f"{count} {what} ({' x '.join(map(str, levels.values()))} levels) is more than "
            f"{limit}: use fewer levels or parameters"
        )
    axes = []
    for n, (lo, hi) in unc.items():
        k = levels[n]
        axes.append(np.array([0.5 * (lo + hi)]) if k == 1 else np.linspace(lo, hi, k))
    values = np.array(list(itertools.product(*axes)), dtype=float)
    base = _base_params(crane)
    return ScenarioSet(tuple(unc), values, _cranes(base, tuple(unc), values), base)


def scenario_set(crane, uncertainty: dict, samples=None) -> ScenarioSet:
    """The models a robust plan is optimised over: a tensor grid of evenly spaced levels
    per parameter, both ends included, so it covers the box's corners, edges and interior.

    samples: levels per parameter, an int for all or a dict per name; by default 7 for
    rope_length (the sway is most sensitive to it: it sets the pendulum frequency) and 3
    for any other. Raises UncertaintyError for unknown names, empty or inverted intervals,
    levels < 1, more than 1000 models, or an invalid model in the set (naming it)."""
    unc = _check_uncertainty(uncertainty)
    return _grid(crane, unc, _levels(unc, samples), _MAX_SCENARIOS, "scenarios")


def evaluation_grid(crane, uncertainty: dict, samples=None) -> ScenarioSet:
    """A grid four times finer than the scenario set of the same arguments (4 (k - 1) + 1
    levels per parameter, 5 for a parameter with one level): it holds the scenario points
    and three points between each pair of neighbours, where a plan that only fits its
    scenarios would show it. At most 20,000 points."""
    unc = _check_uncertainty(uncertainty)
    levels = _levels(unc, samples)
    finer = {n: 4 * (k - 1) + 1 if k > 1 else 5 for n, k in levels.items()}
    return _grid(crane, unc, finer, _MAX_EVALUATION, "evaluation points")


def _points(crane, uncertainty, samples):
    if uncertainty is None:
        base = _base_params(crane)
        return ScenarioSet((), np.zeros((1, 0)), [Crane(Params.from_dict(base))], base)
    return evaluation_grid(crane, uncertainty, samples)
