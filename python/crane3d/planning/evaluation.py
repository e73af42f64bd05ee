"""A plan evaluated over many cranes: a set of them (a scenario set or an evaluation grid),
a sensitivity curve along one parameter, or random samples (Monte Carlo, on any
concurrent.futures.Executor, Dask distributed's included).

Every crane of a set runs in one C++ call on several threads (`_core.ensemble_simulate`).
"""

from __future__ import annotations

import concurrent.futures
import math
import multiprocessing
import sys
import time
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from .. import _core
from .._core import Params
from .result import TransferResult, _rope_angle_deg
from .scenarios import ScenarioSet, _base_params, _check_name, _check_uncertainty, _cranes, _points
from .settings import UncertaintyError, _check_settle, _check_target

_MAX_SAMPLES = 10_000_000
# Dense-output rows held at once by one evaluation batch (8 doubles each: 128 MB).
_EVAL_ROWS = 2_000_000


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


def _run_set(base, names, values, start, t_grid, U, settle, method, threads=None):
    """Residual sway [deg], final error vector and failure message per row of values: the
    plan over [0, T], then free motion (u = 0) over the settling window, in one ensemble
    call. Module-level and on plain data, so that an executor can ship it to a process."""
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
        from ..plots import plot_sensitivity_curve

        return plot_sensitivity_curve(self, path, title=title, tolerance=tolerance)


def sensitivity_curve(
    results, param: str = "rope_length", values=None, crane=None, settle: float = 5.0
) -> SensitivityCurve:
    """Residual vibration against a parameter's error, the figure input shaping is judged
    by: each plan in `results` (a TransferResult, a list, or a dict name -> result, such as
    TransferComparison.results) run on the crane with `param` set to each of `values`
    (default: +-20% of its nominal value in 41 points), every other parameter nominal.
    crane: the nominal crane (default: the one the first plan was measured on)."""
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
