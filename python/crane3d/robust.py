"""Planning and evaluation over what is not known about the crane.

A real crane's rope length and payload are known to within a band, not exactly. The plan of
`optimize_transfer` on the nominal model leaves degrees of sway a few centimetres of rope
away from it; this module plans over a set of models instead, and evaluates any plan over
parameter values (a sensitivity curve), a grid of them, or random samples (Monte Carlo, on
any `concurrent.futures.Executor`, Dask distributed's included).

Every crane of a set runs in one C++ call on several threads (`_core.ensemble_*`): the
scenario set of a plan is a batch of cranes, not a Python loop.
"""

from __future__ import annotations

import concurrent.futures
import itertools
import math
import multiprocessing
import sys
import time
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from . import _core
from ._core import Crane, Params
from .errors import DomainError, ParameterError, SolverError

__all__ = [
    "ScenarioSet",
    "scenario_set",
    "evaluation_grid",
    "RobustnessReport",
    "evaluate_plan",
    "SensitivityCurve",
    "sensitivity_curve",
    "MonteCarloResult",
    "monte_carlo",
    "MinimumTimeResult",
    "minimum_time_transfer",
    "shortest_shaped_transfer",
    "UncertaintyError",
    "PlanningSettingError",
    "ExecutorResultError",
]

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
_MAX_SAMPLES = 10_000_000
# The longest settling window an evaluation takes [s] (as the CLI's --settle).
_MAX_SETTLE = 1.0e3
# Dense-output rows held at once by one evaluation batch (8 doubles each: 128 MB).
_EVAL_ROWS = 2_000_000
# SLSQP iterations of the worst-case refinement: on 21 scenarios at T = 5 s, 60 took the
# largest scenario cost from 2.9 to 1.56 in 6 s, 200 only to 1.46 in 26 s.
_EPIGRAPH_ITERATIONS = 60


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


class ExecutorResultError(ValueError):
    """An executor returned a chunk result that does not match the chunk submitted (too
    few or too many cranes, or not the (sway, final state, messages) triple).
    Attributes: ``chunk`` (its index), ``expected`` and ``received`` (crane counts; the
    latter None when the result has no length)."""

    def __init__(self, message: str, chunk: int, expected: int, received):
        super().__init__(message)
        self.chunk = chunk
        self.expected = expected
        self.received = received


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


# ---- evaluating a plan over many cranes ------------------------------------------------------
def _run_set(base, names, values, start, t_grid, U, settle, method, threads=None):
    """Residual sway [deg], final error vector and failure message per row of values: the
    plan over [0, T], then free motion (u = 0) over the settling window, in one ensemble
    call. Module-level and on plain data, so that an executor can ship it to a process."""
    from .transfer import _rope_angle_deg  # the sway as every TransferResult measures it

    if threads is not None:
        _core.set_num_threads(threads)
    values = np.asarray(values, dtype=float).reshape(len(values), -1)
    rows = max(1, _EVAL_ROWS // (int(math.ceil(200 * settle)) + 1))
    if len(values) > rows:  # bounded memory: the dense output of a batch at a time
        parts = [
            _run_set(base, names, values[i : i + rows], start, t_grid, U, settle, method)
            for i in range(0, len(values), rows)
        ]
        return (
            np.concatenate([p[0] for p in parts]),
            np.vstack([p[1] for p in parts]),
            [m for p in parts for m in p[2]],
        )
    cranes = _cranes(base, names, values)
    T = float(t_grid[-1])
    # the settling window as one interval: u = 0 throughout, and the one-step methods
    # would restart at every breakpoint of a finer grid (27% of a run's time, measured)
    grid = np.append(t_grid, T + settle)
    controls = np.vstack([U, np.zeros((1, 2))])
    # the rope angle at 200 Hz: its maximum to 1e-4 relative at the pendulum's 0.7 Hz
    t_eval = np.linspace(T, T + settle, int(math.ceil(200 * settle)) + 1)
    x0 = np.zeros(8)
    x0[:2] = start
    opts = _core.SolverOptions()
    opts.method = method
    x, xe, fails = _core.ensemble_simulate(cranes, x0, grid, controls, t_eval, opts)
    N = len(U)
    sway = np.full(len(cranes), np.nan)
    for i, c in enumerate(cranes):
        if fails[i] is None:
            sway[i] = _rope_angle_deg(c, xe[i]).max()
    msgs = [None if f is None else f[0] for f in fails]
    return sway, x[:, N, :2], msgs


def _worst(v: np.ndarray, failed) -> float:
    ok = v[np.isfinite(v)]
    return math.inf if failed or ok.size == 0 else float(ok.max())


def _mean(v: np.ndarray) -> float:
    ok = v[np.isfinite(v)]
    return float(ok.mean()) if ok.size else math.nan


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


@dataclass
class RobustnessReport:
    """A plan evaluated over a set of cranes: per point (rows of `values`, columns
    `names`) the residual sway [deg] over the settling window and the final error [m];
    `failed` lists the points whose run failed (their entries are NaN)."""

    names: tuple
    values: np.ndarray
    residual_sway: np.ndarray
    final_error: np.ndarray
    failed: list

    # A failed point is outside any tolerance: the worst case is then inf; the means are
    # over the points that ran (NaN when none did).
    @property
    def worst_sway(self) -> float:
        return _worst(self.residual_sway, self.failed)

    @property
    def mean_sway(self) -> float:
        return _mean(self.residual_sway)

    @property
    def worst_error(self) -> float:
        return _worst(self.final_error, self.failed)

    @property
    def mean_error(self) -> float:
        return _mean(self.final_error)

    def meets(self, sway_tol: float, error_tol: float) -> bool:
        """Every point within both tolerances (a failed point never is)."""
        return not self.failed and self.worst_sway <= sway_tol and self.worst_error <= error_tol


def _plan_arrays(plan, t_grid=None, start=None, target=None):
    from .transfer import TransferResult

    if isinstance(plan, TransferResult):
        if t_grid is not None or start is not None or target is not None:
            raise TypeError("a TransferResult carries its t_grid, start and target: give none")
        return (
            np.asarray(plan.t_grid, float),
            np.asarray(plan.U, float),
            np.asarray(plan.run.x[0, :2], float),
            np.asarray(plan.target, float),
        )
    U = np.asarray(plan, dtype=float)
    if U.ndim != 2 or U.shape[1] != 2 or U.shape[0] < 1:
        raise ValueError(f"U must have shape (N, 2), got {U.shape}")
    if t_grid is None or target is None:
        raise TypeError("with controls U, give t_grid and target too (or pass a TransferResult)")
    t = np.asarray(t_grid, dtype=float)
    if t.shape != (len(U) + 1,):
        raise ValueError(f"t_grid must have shape ({len(U) + 1},), got {t.shape}")
    if not np.all(np.isfinite(t)) or np.any(np.diff(t) <= 0):
        raise ValueError("t_grid must be finite and strictly increasing")
    if not np.all(np.isfinite(U)):
        raise ValueError("U must be finite")
    s = np.zeros(2) if start is None else _check_target(start)
    return t, U, s, _check_target(target)


def evaluate_plan(plan, crane, points=None, settle: float = 5.0, method: str = "dop853", **plan_kw):
    """Residual sway and final error of one plan (a TransferResult, or controls U with
    t_grid= and target=) on every crane of `points` (a ScenarioSet, e.g. an
    evaluation_grid of crane), or on `crane` alone when points is None."""
    if points is None:
        points = _points(crane, None, None)
    if not isinstance(points, ScenarioSet):
        raise TypeError(f"points must be a ScenarioSet, got {type(points).__name__}")
    settle = _check_settle(settle)
    t_grid, U, start, target = _plan_arrays(plan, **plan_kw)
    sway, xf, msgs = _run_set(
        points.base, points.names, points.values, start, t_grid, U, settle, method
    )
    err = np.hypot(*(xf - target).T)
    failed = [i for i, m in enumerate(msgs) if m is not None]
    return RobustnessReport(points.names, points.values, sway, err, failed)


@dataclass
class SensitivityCurve:
    """Residual sway [deg] and final error [m] against one parameter, one row per plan
    (keys of `residual_sway` / `final_error`: the plans' names)."""

    param: str
    values: np.ndarray
    residual_sway: dict
    final_error: dict

    def plot(self, path=None, title: str | None = None, tolerance: float | None = None):
        from .plots import plot_sensitivity_curve

        return plot_sensitivity_curve(self, path, title=title, tolerance=tolerance)


def sensitivity_curve(
    results, param: str = "rope_length", values=None, crane=None, settle: float = 5.0
) -> SensitivityCurve:
    """Residual vibration against a parameter's error, the figure input shaping is judged
    by: each plan in `results` (a TransferResult, a list, or a dict name -> result, such as
    TransferComparison.results) run on the crane with `param` set to each of `values`
    (default: +-20% of its nominal value in 41 points), every other parameter nominal.
    crane: the nominal crane (default: the one the first plan was measured on)."""
    from .transfer import TransferResult

    if isinstance(results, TransferResult):
        results = {results.method: results}
    elif isinstance(results, (list, tuple)):
        results = dict(enumerate(results))
    if not isinstance(results, Mapping) or not results:
        raise TypeError("results must be a TransferResult, a non-empty list or dict of them")
    for r in results.values():
        if not isinstance(r, TransferResult):
            raise TypeError(f"results must hold TransferResults, got {type(r).__name__}")
    if all(isinstance(k, int) for k in results):  # from a list: named by their methods
        named = {}
        for r in results.values():
            name, k = r.method, 2
            while name in named:
                name, k = f"{r.method} ({k})", k + 1
            named[name] = r
        results = named
    _check_name(param)
    settle = _check_settle(settle)
    if crane is not None:
        base = _base_params(crane)
    else:
        measured = [r.params for r in results.values()]
        if any(m != measured[0] for m in measured[1:]):
            raise ValueError(
                "the plans were measured on different cranes: give crane= (the nominal one)"
            )
        base = dict(measured[0] or Params().to_dict())
    if values is None:
        values = np.linspace(0.8, 1.2, 41) * base[param]
    v = np.asarray(values, dtype=float).ravel()
    if v.size < 1 or not np.all(np.isfinite(v)):
        raise UncertaintyError(f"values must be non-empty and finite, got {values!r}")
    sway, error = {}, {}
    for name, r in results.items():
        points = ScenarioSet((param,), v[:, None], _cranes(base, (param,), v[:, None]), base)
        rep = evaluate_plan(r, base, points, settle)
        sway[name], error[name] = rep.residual_sway, rep.final_error
    return SensitivityCurve(param, v, sway, error)


# ---- Monte Carlo ------------------------------------------------------------------------------
@dataclass
class MonteCarloResult:
    """n random cranes: samples (n, d) in the columns `names`, their residual sway [deg]
    and final error [m] (NaN where the run failed; `failures` holds (index, message))."""

    names: tuple
    samples: np.ndarray
    residual_sway: np.ndarray
    final_error: np.ndarray
    failures: list
    wall_time: float = 0.0

    def quantile(self, q) -> dict:
        """Quantiles of sway [deg] and final error [m] over the runs that did not fail."""
        return {
            "residual_sway": np.nanquantile(self.residual_sway, q),
            "final_error": np.nanquantile(self.final_error, q),
        }

    def fraction_within(self, sway_tol: float, error_tol: float) -> float:
        ok = (self.residual_sway <= sway_tol) & (self.final_error <= error_tol)
        return float(np.mean(ok))


def _draw(distribution, n: int, rng: np.random.Generator):
    if not isinstance(distribution, Mapping) or not distribution:
        raise UncertaintyError(
            "distribution must be a non-empty dict {parameter: (low, high) | "
            "scipy.stats distribution | callable(rng, n)}"
        )
    names, cols = [], []
    for name, d in distribution.items():
        _check_name(name)
        if hasattr(d, "rvs"):
            col = np.asarray(d.rvs(size=n, random_state=rng), dtype=float)
        elif callable(d):
            col = np.asarray(d(rng, n), dtype=float)
        else:
            lo, hi = _check_uncertainty({name: d})[name]
            col = rng.uniform(lo, hi, n)
        if col.shape != (n,) or not np.all(np.isfinite(col)):
            raise UncertaintyError(
                f"the distribution of {name!r} must give {n} finite values, got shape {col.shape}"
            )
        names.append(name)
        cols.append(col)
    return tuple(names), np.column_stack(cols)


def _default_executor():
    # 'spawn': the parent holds threads (the C++ pool, BLAS); forking those is unsafe
    ctx = multiprocessing.get_context("spawn")
    workers = _core.get_num_threads()
    return concurrent.futures.ProcessPoolExecutor(max_workers=workers, mp_context=ctx)


def monte_carlo(
    U,
    t_grid=None,
    distribution=None,
    n: int = 1000,
    executor: concurrent.futures.Executor | None = None,
    crane=None,
    target=None,
    start=None,
    settle: float = 5.0,
    seed=None,
    chunk: int = 250,
    progress: bool = False,
    method: str = "dop853",
) -> MonteCarloResult:
    """Residual sway and final error of a plan on n cranes drawn at random.

    U: controls (N, 2) on t_grid with target= (and start=), or a TransferResult.
    distribution: {parameter: (low, high) (uniform) | a scipy.stats frozen distribution |
    callable(rng, n) -> (n,)}; the other parameters are crane's (default: the lab crane, or
    the one the TransferResult was measured on). The samples are drawn here, from
    numpy.random.default_rng(seed), so the result does not depend on the executor.

    executor: any concurrent.futures.Executor (for many machines, Dask distributed's
    `Client.get_executor()`); default: processes on this machine, one per core, started
    with 'spawn', so a script must call this under `if __name__ == "__main__":` (as for
    any ProcessPoolExecutor). Chunks of `chunk` cranes are one task each, every chunk one
    C++ call over threads. A task that raises ends the study with that error (the chunks
    not started are cancelled; nothing partial is returned); so does a task whose result
    does not hold one entry per crane submitted (ExecutorResultError, naming the chunk)."""
    from .transfer import TransferResult

    plan = U
    t_grid, U, start, target = _plan_arrays(U, t_grid, start, target)
    if not isinstance(n, (int, np.integer)) or isinstance(n, bool) or not 1 <= n <= _MAX_SAMPLES:
        raise UncertaintyError(f"n must be an integer in [1, {_MAX_SAMPLES:,}], got {n!r}")
    if not isinstance(chunk, (int, np.integer)) or isinstance(chunk, bool) or chunk < 1:
        raise UncertaintyError(f"chunk must be an integer >= 1, got {chunk!r}")
    settle = _check_settle(settle)
    if crane is None and isinstance(plan, TransferResult):
        crane = plan.params
    base = _base_params(crane if crane is not None else Params())
    rng = np.random.default_rng(seed)
    names, samples = _draw(distribution, n, rng)
    # fail before any work on an invalid crane in the draw, naming it
    _cranes(base, names, samples, where="the distribution drew")
    own = executor is None
    ex = _default_executor() if own else executor
    t0 = time.perf_counter()
    sway = np.full(n, np.nan)
    err = np.full(n, np.nan)
    failures = []
    futures = {}
    try:
        for lo in range(0, n, chunk):
            hi = min(n, lo + chunk)
            fut = ex.submit(
                _run_set,
                base,
                names,
                samples[lo:hi],
                start,
                t_grid,
                U,
                settle,
                method,
                1 if own else None,
            )
            futures[fut] = (len(futures), lo, hi)
        done = 0
        for fut in concurrent.futures.as_completed(futures):
            k, lo, hi = futures[fut]
            s, xf, msgs = _check_chunk(fut.result(), k, lo, hi)
            sway[lo:hi] = s
            err[lo:hi] = np.hypot(*(xf - target).T)
            failures += [(lo + i, m) for i, m in enumerate(msgs) if m is not None]
            done += len(s)
            if progress:
                _progress("monte carlo", done, n, time.perf_counter() - t0)
    except BaseException:
        for fut in futures:  # the chunks not started yet, on the caller's executor too
            fut.cancel()
        raise
    finally:
        if own:
            ex.shutdown(cancel_futures=True)
    if progress:
        print(file=sys.stderr, flush=True)
    failures.sort()
    return MonteCarloResult(names, samples, sway, err, failures, time.perf_counter() - t0)


def _check_chunk(result, k: int, lo: int, hi: int):
    """A chunk's (sway, final positions, messages) as _run_set returns them, one entry per
    crane submitted: an executor that loses or adds results, or returns something else,
    would otherwise leave NaN rows that look like neither a success nor a failure."""
    n = hi - lo
    where = f"chunk {k} (cranes {lo} to {hi - 1})"
    if not isinstance(result, tuple) or len(result) != 3:
        raise ExecutorResultError(
            f"the executor returned {type(result).__name__} for {where}, not the "
            f"(sway, final state, messages) triple of {n} cranes",
            k,
            n,
            None,
        )
    s, xf, msgs = result
    try:
        s = np.asarray(s, dtype=float)
        xf = np.asarray(xf, dtype=float)
        msgs = list(msgs)
    except (TypeError, ValueError):
        raise ExecutorResultError(
            f"the executor returned a malformed result for {where}", k, n, None
        ) from None
    got = len(s) if s.ndim == 1 else None
    if got != n or xf.shape != (n, 2) or len(msgs) != n:
        raise ExecutorResultError(
            f"the executor returned {got if got is not None else 'no list of'} sway values, "
            f"final states of shape {xf.shape} and {len(msgs)} messages for {where}: "
            f"expected {n} of each",
            k,
            n,
            got,
        )
    ran = np.array([m is None for m in msgs], dtype=bool)
    bad = [m for m in msgs if m is not None and not isinstance(m, str)]
    if bad or not np.all(np.isfinite(s[ran])) or not np.all(np.isfinite(xf[ran])):
        raise ExecutorResultError(
            f"the executor returned non-finite results for runs of {where} that did not "
            f"fail, or messages that are not text",
            k,
            n,
            n,
        )
    return s, xf, msgs


def _progress(what: str, done: int, total: int, elapsed: float) -> None:
    width = 30
    k = int(width * done / total)
    bar = "#" * k + "." * (width - k)
    print(
        f"\r  {what}: [{bar}] {done}/{total} ({elapsed:.1f} s)",
        end="",
        file=sys.stderr,
        flush=True,
    )


# ---- the robust plan ---------------------------------------------------------------------------
class _EnsembleLSQ:
    """Scaled terminal residuals of every scenario and their Jacobian in z = U / u_max,
    from one ensemble call per new z. A scenario whose run fails makes the point a
    rejected trial (`failed`), never the end of the optimisation."""

    def __init__(self, cranes, x0, t_grid, x_ref, scale, u_max, effort_weight, options):
        self.cranes = cranes
        self.x0 = x0
        self.t_grid = t_grid
        self.x_ref = x_ref
        self.scale = scale
        self.u_max = u_max
        N = len(t_grid) - 1
        # effort: effort_weight * int |u / u_max|^2 dt, as residuals sqrt(w dt_k) z_k
        dt = np.repeat(np.diff(t_grid), 2)
        self.effort = np.sqrt(effort_weight * dt)
        self.col_scale = np.tile(u_max, N)
        self.options = options
        self.evals = 0
        self.rejected = 0
        self._key = None

    @classmethod
    def started(
        cls, cranes, x0, t_grid, x_ref, scale, u_max, effort_weight, z0, method, rtol, atol
    ):
        """The problem with DOP853-style options (method, rtol, atol; the step budget of
        every planner) and the start least_squares will use: z0 strictly inside the bounds
        (it moves a control at a bound in by 1e-10). Returns (problem, z0); a start at
        which a crane's run fails is a TransferInfeasibleError."""
        from .transfer import TransferInfeasibleError

        opts = _core.SolverOptions()
        opts.method = method
        opts.rtol = rtol
        opts.atol = atol
        opts.max_steps = 200_000
        prob = cls(cranes, x0, t_grid, x_ref, scale, u_max, effort_weight, opts)
        z0 = np.clip(z0, -1.0 + 1e-10, 1.0 - 1e-10)
        _, _, failed = prob.raw(z0)
        if failed:
            raise TransferInfeasibleError(
                f"the initial controls fail on {len(failed)} of {len(cranes)} cranes "
                f"(first: {failed[0][0]}); start from other controls"
            )
        return prob, z0

    def raw(self, z):
        key = z.tobytes()
        if key != self._key:
            self.evals += 1
            U = z.reshape(-1, 2) * self.u_max
            xf, jac, fails, _ = _core.ensemble_final_jacobian(
                self.cranes, self.x0, self.t_grid, U, self.options
            )
            failed = [f for f in fails if f is not None]
            if failed:
                self.rejected += 1
            R = (xf - self.x_ref) / self.scale
            D = jac / self.scale[None, :, None] * self.col_scale[None, None, :]
            self._key, self._val = key, (R, D, failed)
        return self._val

    def scenario_costs(self, z) -> np.ndarray:
        R, _, failed = self.raw(z)
        return np.full(len(self.cranes), np.inf) if failed else np.sum(R**2, axis=1)

    def residuals(self, z, penalty: float):
        R, _, failed = self.raw(z)
        S = len(self.cranes)
        if failed:
            # larger than anything the trust region has seen: the step is refused
            return np.full(R.size + z.size, math.sqrt(penalty / (R.size + z.size)))
        return np.concatenate([R.ravel() / math.sqrt(S), self.effort * z])

    def jacobian(self, z):
        R, D, failed = self.raw(z)
        S = len(self.cranes)
        if failed:  # never an accepted point; a zero Jacobian keeps it out of the model
            return np.zeros((R.size + z.size, z.size))
        return np.vstack([D.reshape(R.size, -1) / math.sqrt(S), np.diag(self.effort)])


def robust_plan(
    scenarios: ScenarioSet,
    x0,
    t_grid,
    x_ref,
    scale,
    u_max,
    z0,
    effort_weight: float,
    objective: str,
    max_iter: int,
    rtol: float,
    progress: bool,
):
    """z = U / u_max minimising the scenarios' terminal costs J_s (their mean, or their
    maximum) plus the effort. Returns (z, info).

    mean: Gauss-Newton with bounds (SciPy's trust-region reflective least_squares) on all
    scenarios' residuals stacked: the cost is a sum of squares, and with the Jacobian of
    every terminal state (one ensemble call) it needs far fewer evaluations than L-BFGS-B
    on the summed gradient (measured, rope 0.4-0.6 m x payload 0.5-1.5 kg, T = 5 s: 95
    evaluations for 21 scenarios at N = 100, where L-BFGS-B had not converged after 1,000
    iterations, 92 s, for 15 scenarios at N = 50). max_iter bounds its evaluations.
    worst: the mean solution, then the epigraph form min t s.t. J_s <= t for every s
    (SLSQP with the exact constraint gradients 2 r_s' dr_s/dz, at most 60 iterations more),
    which lowers the largest scenario cost where the mean leaves it (measured: 2.9 ->
    1.6). J and J_initial include the effort term, as optimize_transfer's J does."""
    from scipy.optimize import least_squares, minimize
    from threadpoolctl import threadpool_limits

    max_iter, effort_weight = _check_plan_settings(max_iter, effort_weight)
    from .transfer import TransferInfeasibleError

    t_start = time.perf_counter()
    prob, z0 = _EnsembleLSQ.started(
        scenarios.cranes,
        x0,
        t_grid,
        x_ref,
        scale,
        u_max,
        effort_weight,
        z0,
        "dop853",
        rtol,
        rtol * 1e-2,
    )
    first = prob.scenario_costs(z0)
    penalty = [1e3 * (1.0 + np.mean(first))]
    shown = [0]

    def report(phase: str, J, bound=None) -> None:
        # the epigraph's iterates carry their bound t >= every J_s: no extra evaluation
        costs = (
            f"worst J <= {bound:.6g}"
            if J is None
            else f"mean J = {np.mean(J):.6g}  worst J = {np.max(J):.6g}"
        )
        print(
            f"  robust transfer ({phase}): evaluation {prob.evals:4d}  {costs}  "
            f"({time.perf_counter() - t_start:.1f} s)",
            file=sys.stderr,
            flush=True,
        )

    if progress:  # at once: one evaluation of a large set can take seconds
        report("start", first)

    def fun(z):
        r = prob.residuals(z, penalty[0])
        # every 10th new point; prob.evals counts distinct points, fun may see one twice
        if progress and prob.evals // 10 > shown[0]:
            shown[0] = prob.evals // 10
            report("Gauss-Newton", prob.scenario_costs(z))
        return r

    # the Jacobians are small (8 S x 2 N): threaded BLAS only contends with the ensemble's
    # own threads (measured: a 220 x 100 SVD took 0.29 s under load instead of 1 ms)
    with threadpool_limits(limits=1, user_api="blas"):
        res = least_squares(
            fun,
            z0,
            jac=prob.jacobian,
            bounds=(-1.0, 1.0),
            method="trf",
            # stop when an iteration lowers the cost by less than 3e-5 of it: past that
            # the valley is long and flat, and where a tight xtol happened to stop it moved
            # with rounding-level changes of the sensitivities (94 or 400 evaluations).
            # Measured on the box of docs/robust.md: ftol 1e-3 stopped after 37
            # evaluations at 0.116 deg worst sway, 1e-4 after 68 at 0.0956 deg, 3e-5
            # after 105 (3.5 s) at 0.0913 deg; 400 evaluations reach 0.0879 deg in 14 s
            ftol=3e-5,
            xtol=1e-10,
            gtol=1e-10,
            max_nfev=max_iter,
        )
        z = res.x
        message = str(res.message)
        iterations = int(res.nfev)
        if progress:
            report("Gauss-Newton done", prob.scenario_costs(z))
        if objective == "worst":
            z, msg, nit = _epigraph(
                prob, z, effort_weight, t_grid, max_iter, minimize, report if progress else None
            )
            message += f"; epigraph (SLSQP): {msg}"
            iterations += nit
    J = prob.scenario_costs(z)
    _, _, failed = prob.raw(z)
    if failed:  # never accepted by either solver; kept as a guard against a silent inf
        raise TransferInfeasibleError(
            f"the robust plan ended on controls that fail on {len(failed)} scenarios "
            f"(first: {failed[0][0]})"
        )
    if prob.rejected:
        message += f" ({prob.rejected} rejected trial points)"
    w = prob.effort**2

    def total(costs, zz):  # as optimize_transfer's J: terminal cost plus effort
        head = np.mean(costs) if objective == "mean" else np.max(costs)
        return float(head + np.sum(w * zz**2))

    return z, {
        "iterations": iterations,
        "function_evals": prob.evals,
        "rejected_trials": prob.rejected,
        "scenario_J": J,
        "J": total(J, z),
        "J_initial": total(first, z0),
        "message": message,
        "wall_time": time.perf_counter() - t_start,
    }


def _epigraph(prob: _EnsembleLSQ, z, effort_weight, t_grid, max_iter, minimize, report=None):
    n = z.size
    w = prob.effort**2

    def cons(v):
        R, _, failed = prob.raw(v[:n])
        if failed:  # a rejected trial: as violated as the start was, many times over
            return np.full(len(prob.cranes), -1e3 * (1.0 + abs(v[n])))
        return v[n] - np.sum(R**2, axis=1)

    def cons_jac(v):
        R, D, failed = prob.raw(v[:n])
        G = np.zeros((len(prob.cranes), n)) if failed else -2.0 * np.einsum("si,sij->sj", R, D)
        return np.hstack([G, np.ones((len(prob.cranes), 1))])

    J0 = prob.scenario_costs(z)
    v0 = np.append(z, 1.01 * np.max(J0))
    res = minimize(
        lambda v: v[n] + np.sum(w * v[:n] ** 2),
        v0,
        jac=lambda v: np.append(2.0 * w * v[:n], 1.0),
        method="SLSQP",
        constraints=[{"type": "ineq", "fun": cons, "jac": cons_jac}],
        bounds=[(-1.0, 1.0)] * n + [(0.0, None)],
        options={"maxiter": min(_EPIGRAPH_ITERATIONS, max_iter), "ftol": 1e-10},
        callback=None if report is None else lambda v: report("epigraph", None, v[n]),
    )
    zz = np.clip(res.x[:n], -1.0, 1.0)
    # keep the refinement only if it lowered the worst scenario (SLSQP may stop anywhere)
    if np.max(prob.scenario_costs(zz)) < np.max(J0):
        return zz, str(res.message), int(res.nit)
    return z, f"{res.message} (kept the mean solution)", int(res.nit)


# ---- minimum time ------------------------------------------------------------------------------
@dataclass
class MinimumTimeResult:
    """The shortest duration found: plan (a TransferResult at T) meets the tolerances on
    every point of `report` (the evaluation set: the nominal crane, or an evaluation_grid
    of the uncertainty); history lists every (T, met, worst sway [deg], worst error [m])
    tried, in order; `bracket` is (longest T that failed, T); `failures` lists (T,
    message) for the trials whose planning or measurement failed in the solver (counted
    as not met, with inf in history)."""

    T: float
    plan: object
    report: RobustnessReport
    history: list
    bracket: tuple
    wall_time: float = 0.0
    failures: list = field(default_factory=list)


def _points(crane, uncertainty, samples):
    if uncertainty is None:
        base = _base_params(crane)
        return ScenarioSet((), np.zeros((1, 0)), [Crane(Params.from_dict(base))], base)
    return evaluation_grid(crane, uncertainty, samples)


def _resample(U: np.ndarray, N_new: int) -> np.ndarray:
    """Controls over [0, T_old] stretched onto N_new intervals of a new duration: the same
    shape in normalised time (a warm start for the neighbouring T)."""
    s_old = (np.arange(len(U)) + 0.5) / len(U)
    s_new = (np.arange(N_new) + 0.5) / N_new
    return np.column_stack([np.interp(s_new, s_old, U[:, j]) for j in range(2)])


def _bisect(met, T_lo, T_hi, resolution, progress, what):
    """Shortest T in (T_lo, T_hi] with met(T), T_hi known to meet and T_lo not."""
    while T_hi - T_lo > resolution:
        T = 0.5 * (T_lo + T_hi)
        if not T_lo < T < T_hi:  # adjacent doubles: no T left between them
            break
        if met(T):
            T_hi = T
        else:
            T_lo = T
        if progress:
            print(f"  {what}: bracket [{T_lo:.3f}, {T_hi:.3f}] s", file=sys.stderr, flush=True)
    return T_lo, T_hi


class _Trials:
    """The durations a search tried: make(T, N) plans a move of length T, then it is
    measured on the evaluation points; a request no admissible control meets counts as
    not met. Keeps every plan (for warm starts and the answer) and the history."""

    def __init__(
        self, crane, points, settle, sway_tol, error_tol, per_second, progress=False,
        what="minimum time",
    ):  # fmt: skip
        self.crane, self.points, self.settle = crane, points, settle
        self.tol = (sway_tol, error_tol)
        self.per_second = per_second
        self.progress, self.what = progress, what
        self.history, self.plans, self.failures = [], {}, []

    def met(self, T: float, make) -> bool:
        from .transfer import TransferInfeasibleError

        N = max(2, int(round(self.per_second * T)))
        try:
            plan = make(T, N)
        except TransferInfeasibleError:
            self.history.append((T, False, math.inf, math.inf))
            return False
        except (SolverError, DomainError) as e:
            return self._failed(T, e)
        try:
            rep = evaluate_plan(plan, self.crane, self.points, self.settle)
        except (SolverError, DomainError) as e:
            return self._failed(T, e)
        ok = rep.meets(*self.tol)
        self.history.append((T, ok, rep.worst_sway, rep.worst_error))
        self.plans[T] = plan
        if self.progress:
            print(
                f"  {self.what}: T = {T:.3f} s  worst sway {rep.worst_sway:.3g} deg, "
                f"worst error {1e3 * rep.worst_error:.3g} mm -> {'met' if ok else 'not met'}",
                file=sys.stderr,
                flush=True,
            )
        return ok

    def _failed(self, T: float, e: Exception) -> bool:
        # a solver that gives up at one T says nothing about the others: that T is not met
        msg = " ".join(str(e).split())
        self.history.append((T, False, math.inf, math.inf))
        self.failures.append((T, msg))
        if self.progress:
            print(
                f"  {self.what}: T = {T:.3f} s  failed ({msg}) -> not met",
                file=sys.stderr,
                flush=True,
            )
        return False

    def result(self, T_lo, T_hi, t0) -> MinimumTimeResult:
        plan = self.plans[T_hi]
        rep = evaluate_plan(plan, self.crane, self.points, self.settle)
        return MinimumTimeResult(
            T_hi,
            plan,
            rep,
            self.history,
            (T_lo, T_hi),
            wall_time=time.perf_counter() - t0,
            failures=self.failures,
        )

    def note(self) -> str:
        """The last solver failure, for the message of a search that met nothing."""
        if not self.failures:
            return ""
        T, msg = self.failures[-1]
        return f"; {len(self.failures)} trials failed in the solver (last, T = {T:g} s: {msg})"


def _check_search(crane, start, target, u_max, per_second, settle, **positive):
    """The arguments of a duration search, before any work: the move itself (bounds,
    finite and distinct ends), the grid density and every positive quantity by name."""
    from .transfer import TransferInfeasibleError, _bounds

    _bounds(crane, u_max)
    a, b = _check_target(start), _check_target(target)
    if np.array_equal(a, b):
        raise TransferInfeasibleError(f"start and target are the same point {tuple(a)}")
    if not isinstance(per_second, (int, np.integer)) or isinstance(per_second, bool):
        raise TypeError(f"per_second must be an integer, got {per_second!r}")
    if not 1 <= per_second <= 1000:
        raise ValueError(f"per_second must be in [1, 1000], got {per_second!r}")
    _check_settle(settle)
    _check_tolerances(**positive)


def _check_tolerances(**values):
    for name, v in values.items():
        if not (
            isinstance(v, (int, float, np.integer, np.floating))
            and not isinstance(v, bool)
            and math.isfinite(v)
            and v > 0
        ):
            raise PlanningSettingError(f"{name} must be finite and > 0, got {v!r}", name, v)


# The finest search resolution, relative to the longest duration searched: a bisection
# takes log2(T_max / resolution) trials, each a full plan; 1e-6 is 20 halvings, already
# far below what N = per_second * T control intervals can resolve.
_MIN_RELATIVE_RESOLUTION = 1e-6
# The most durations a shaped-move scan may try (each one a plan and an evaluation).
_MAX_SCAN_POINTS = 1000
# The most control intervals of a trial plan (as the CLI's --N bound).
_MAX_TRIAL_INTERVALS = 10_000
# How far beyond what the move needs a search may start or reach: T_guess and T_max are
# limited to this many times (twice the time full force takes to cover the move along
# its slower axis, plus four pendulum periods). A rest-to-rest move needs about one
# period more than the full-force time; on the lab crane (1 m, 0.5 m at 30 N) the limit
# is about 140 s, where the minimum-time search starting at 500 s ran for 150 s.
_HORIZON_FACTOR = 10.0
# Durations up to the default T_max are always allowed, however small the move: 400
# intervals at the default density, a plan of seconds.
_HORIZON_FLOOR = 20.0


def _check_resolution(resolution, T_max: float) -> float:
    floor = _MIN_RELATIVE_RESOLUTION * T_max
    if resolution < floor:
        raise PlanningSettingError(
            f"resolution = {resolution!r} s is below {floor:.3g} s "
            f"({_MIN_RELATIVE_RESOLUTION:g} of T_max = {T_max:g} s): a bisection could not "
            f"resolve it",
            "resolution",
            resolution,
        )
    return float(resolution)


def _check_horizon(crane, start, target, u_max, per_second, **durations) -> None:
    """Durations (T_guess, T_max, ...) within _HORIZON_FACTOR of what the move needs, and
    control grids of at most _MAX_TRIAL_INTERVALS intervals: a search from an absurd
    horizon plans dozens of long moves before it comes near the answer. Up to
    _HORIZON_FLOOR is always within."""
    _check_horizon_to_move(crane, start, target, u_max, **durations)
    for name, T in durations.items():
        if per_second * T > _MAX_TRIAL_INTERVALS:
            raise PlanningSettingError(
                f"{name} = {T:g} s at per_second = {per_second} makes "
                f"{per_second * T:.0f} control intervals, more than {_MAX_TRIAL_INTERVALS}",
                name,
                T,
            )


def _check_horizon_to_move(crane, start, target, u_max, **durations) -> None:
    from .integrate import simulate
    from .transfer import _bounds

    longest = max(durations.values())
    if longest <= _HORIZON_FLOOR:
        return
    p = crane.params
    period = 2.0 * math.pi * math.sqrt(p.rope_length / p.g)
    # reach time needed for `longest` to be within the limit; shorter ones need no run
    need = 0.5 * (longest / _HORIZON_FACTOR - 4.0 * period)
    if need <= 0:
        return
    u = _bounds(crane, u_max)
    d = np.asarray(target, float) - np.asarray(start, float)
    reach = 0.0
    for axis in range(2):
        if d[axis] == 0:
            continue
        t = _full_force_time(crane, axis, abs(d[axis]), u[axis], need, period, simulate)
        if t is None:  # full force needs longer than `need`: the horizon is not absurd
            return
        reach = max(reach, t)
    limit = max(_HORIZON_FLOOR, _HORIZON_FACTOR * (2.0 * reach + 4.0 * period))
    for name, T in durations.items():
        if T > limit:
            raise PlanningSettingError(
                f"{name} = {T:g} s is more than {_HORIZON_FACTOR:g} times what the move "
                f"needs (full force covers it in {reach:.3g} s, the pendulum period is "
                f"{period:.3g} s): give {name} <= {limit:.3g} s",
                name,
                T,
            )


def _full_force_time(crane, axis, dist, u, horizon, period, simulate):
    """When full force along `axis` from rest first covers dist [m], at a resolution of a
    quarter period; None if not within horizon, or if the run leaves the model first."""
    H = period
    while True:
        H = min(H, horizon)
        k = max(1, int(math.ceil(4.0 * H / period)))
        U = np.zeros((k, 2))
        U[:, axis] = u
        try:
            x = simulate(crane, np.zeros(8), np.linspace(0.0, H, k + 1), U).x
        except (SolverError, DomainError):
            return None
        hit = np.nonzero(np.abs(x[:, axis]) >= dist)[0]
        if hit.size:
            return H * hit[0] / k
        if H >= horizon:
            return None
        H *= 2.0


def minimum_time_transfer(
    crane: Crane,
    start=(0.0, 0.0),
    target=(1.0, 0.5),
    u_max=None,
    sway_tol: float = 0.1,
    error_tol: float = 2e-3,
    uncertainty: dict | None = None,
    samples=None,
    objective: str = "mean",
    T_guess: float = 5.0,
    T_max: float = 20.0,
    resolution: float = 0.05,
    per_second: int = 20,
    settle: float = 5.0,
    progress: bool = False,
) -> MinimumTimeResult:
    """The shortest transfer time T whose optimal (robust, with uncertainty) plan leaves at
    most sway_tol [deg] of residual sway and error_tol [m] of final error on every crane of
    the evaluation set (the nominal crane, or evaluation_grid(crane, uncertainty, samples):
    finer than the scenarios and between them).

    A bracketing search on T: from T_guess, T shrinks (or grows) by 15% until the
    tolerances flip, then bisection down to `resolution` [s]; every plan is warm-started
    from the plan of the nearest T tried so far, stretched to its T. A T at which no
    admissible control reaches the target counts as not met, and so does one whose plan or
    measurement fails in the solver (listed in `failures`). Raises
    TransferInfeasibleError if not even T_max meets the tolerances. N = per_second * T
    control intervals. Before any planning, PlanningSettingError refuses a resolution
    below 1e-6 T_max, more than 10,000 intervals, and a T_guess or T_max more than 10
    times what the move needs (twice the full-force time along its slower axis plus four
    pendulum periods; 20 s is always allowed)."""
    from .transfer import TransferInfeasibleError, optimize_transfer

    _check_search(crane, start, target, u_max, per_second, settle, sway_tol=sway_tol,
                  error_tol=error_tol, resolution=resolution, T_guess=T_guess,
                  T_max=T_max)  # fmt: skip
    if T_guess > T_max:
        raise ValueError(f"T_guess = {T_guess:g} s is beyond T_max = {T_max:g} s")
    if objective not in ("mean", "worst"):
        raise ValueError(f"objective must be 'mean' or 'worst', got {objective!r}")
    _check_resolution(resolution, T_max)
    _check_horizon(crane, start, target, u_max, per_second, T_guess=T_guess, T_max=T_max)
    points = _points(crane, uncertainty, samples)
    t0 = time.perf_counter()
    trials = _Trials(crane, points, settle, sway_tol, error_tol, per_second, progress)
    history = trials.history

    def plan(T: float, N: int):
        warm = None
        if trials.plans:
            near = min(trials.plans, key=lambda k: abs(k - T))
            warm = _resample(trials.plans[near].U, N)
        return optimize_transfer(
            crane,
            start,
            target,
            T,
            N,
            u_max,
            settle=settle,
            initial=warm,
            uncertainty=uncertainty,
            samples=samples,
            objective=objective,
        )

    def met(T: float) -> bool:
        return trials.met(T, plan)

    T = float(T_guess)
    if met(T):
        T_hi = T
        while True:
            T = 0.85 * T
            if T < resolution:  # met down to the resolution: nothing shorter to find
                T_lo = 0.0
                break
            if not met(T):
                T_lo = T
                break
            T_hi = T
    else:
        T_lo = T
        while True:
            T = min(T_max, T / 0.85)
            if met(T):
                T_hi = T
                break
            T_lo = T
            if T >= T_max:
                raise TransferInfeasibleError(
                    f"no T <= T_max = {T_max:g} s meets {sway_tol:g} deg and "
                    f"{1e3 * error_tol:g} mm over the set (last: {history[-1][2]:.3g} deg, "
                    f"{1e3 * history[-1][3]:.3g} mm){trials.note()}"
                )
    T_lo, T_hi = _bisect(met, T_lo, T_hi, resolution, progress, "minimum time")
    return trials.result(T_lo, T_hi, t0)


def shortest_shaped_transfer(
    crane: Crane,
    shaper: str,
    start=(0.0, 0.0),
    target=(1.0, 0.5),
    u_max=None,
    sway_tol: float = 0.25,
    error_tol: float = 3e-3,
    uncertainty: dict | None = None,
    samples=None,
    T_min: float = 1.0,
    T_max: float = 12.0,
    scan: float = 0.5,
    resolution: float = 0.05,
    per_second: int = 20,
    settle: float = 5.0,
    progress: bool = False,
) -> MinimumTimeResult:
    """The shortest T at which the `shaper`-shaped move (baseline_transfer: None, 'zv',
    'zvd' or 'ei', tuned to the nominal rope) meets the tolerances over the evaluation set,
    as minimum_time_transfer's counterpart. A shaped move's sway need not fall steadily
    with T, so T is scanned on a `scan` [s] grid from T_min up and only the first crossing
    is refined by bisection. If T_min already meets, the answer is T_min and bracket[0] is
    None (nothing shorter was tried). Raises TransferInfeasibleError if nothing up to T_max
    meets, PlanningSettingError for a scan of more than 1000 durations or a resolution
    below 1e-6 T_max. progress=True prints every T tried to stderr."""
    from .transfer import TransferInfeasibleError, baseline_transfer

    _check_search(crane, start, target, u_max, per_second, settle, sway_tol=sway_tol,
                  error_tol=error_tol, resolution=resolution, T_min=T_min, T_max=T_max,
                  scan=scan)  # fmt: skip
    if T_min >= T_max:
        raise ValueError(f"T_min = {T_min:g} s must be below T_max = {T_max:g} s")
    steps = (T_max - T_min) / scan  # inf for a subnormal scan: compared before rounding
    if not steps < _MAX_SCAN_POINTS:
        raise PlanningSettingError(
            f"scan = {scan!r} s over [{T_min:g}, {T_max:g}] s is {steps + 1:.3g} durations, "
            f"more than {_MAX_SCAN_POINTS}: use a coarser scan",
            "scan",
            scan,
        )
    scans = math.floor(steps + 1e-9) + 1
    _check_resolution(resolution, T_max)
    if per_second * T_max > _MAX_TRIAL_INTERVALS:
        raise PlanningSettingError(
            f"T_max = {T_max:g} s at per_second = {per_second} makes "
            f"{per_second * T_max:.0f} control intervals, more than {_MAX_TRIAL_INTERVALS}",
            "T_max",
            T_max,
        )
    what = f"shortest {shaper or 'unshaped'} move"
    trials = _Trials(crane, _points(crane, uncertainty, samples), settle, sway_tol, error_tol,
                     per_second, progress, what)  # fmt: skip
    t0 = time.perf_counter()

    def met(T: float) -> bool:
        return trials.met(
            T,
            lambda T, N: baseline_transfer(
                crane, start, target, T, N, u_max, shaper, settle=settle
            ),
        )

    T_lo = None
    for T in T_min + scan * np.arange(scans):
        if met(float(T)):
            T_hi = float(T)
            break
        T_lo = float(T)
    else:
        raise TransferInfeasibleError(
            f"the {shaper or 'unshaped'} move meets {sway_tol:g} deg and {1e3 * error_tol:g} mm "
            f"at no T in [{T_min:g}, {T_max:g}] s{trials.note()}"
        )
    if T_lo is not None:
        T_lo, T_hi = _bisect(met, T_lo, T_hi, resolution, progress, what)
    return trials.result(T_lo, T_hi, t0)
