"""The shortest transfer time that meets a sway and position tolerance: for the optimal
(or robust) plan by a bracketing search, for a shaped move by a scan and bisection."""

from __future__ import annotations

import math
import sys
import time
from dataclasses import dataclass, field

import numpy as np

from .._core import Crane
from ..errors import DomainError, SolverError
from ..integrate import simulate
from .evaluation import RobustnessReport, evaluate_plan
from .planner import optimize_transfer
from .scenarios import _points
from .settings import (
    PlanningSettingError,
    TransferInfeasibleError,
    _bounds,
    _check_settle,
    _check_target,
    _check_tolerances,
)
from .shaping import baseline_transfer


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
