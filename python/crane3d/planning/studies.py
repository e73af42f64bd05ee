"""The studies that `crane3d transfer --robust` / `--T min` and bench/bench_robust.py both
run, written once here:

- robust_comparison: the nominal optimum, the robust optimum (per objective) and the input
  shapers for one request, each evaluated on the same cranes (an evaluation grid of the
  uncertainty box, or the nominal crane);
- minimum_time_study: the shortest T at which the (robust) optimum meets a tolerance over
  those cranes, next to the shortest T at which each shaped move does.
"""

from __future__ import annotations

import statistics
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from .._core import Crane
from .evaluation import RobustnessReport, evaluate_plan
from .minimum_time import MinimumTimeResult, minimum_time_transfer, shortest_shaped_transfer
from .planner import optimize_transfer
from .result import TransferResult
from .scenarios import ScenarioSet, _points, evaluation_grid
from .settings import TransferInfeasibleError
from .shaping import baseline_transfer

SHAPERS = ("zv", "zvd", "ei")
# How far the shapers' durations are searched by default [s]: ZV meets the README's
# tolerances at no T up to it on the lab crane, EI needs 9.8 s.
SHAPED_T_MAX = 12.0


class PlanRow(NamedTuple):
    """One plan of a comparison: its report over the evaluation cranes and its planning
    time [s] (the median of the plan's own wall_time over the repeats)."""

    name: str
    plan: TransferResult
    report: RobustnessReport
    plan_time: float


def robust_table(rows, u_unit: str = "[N]") -> str:
    """The comparison as a text table; rows: PlanRows, or (name, plan, report) triples (the
    planning time is then the plan's wall_time). u_unit: the controls' unit, [N] or [1]."""
    head = (
        f"{'method':<20} {'worst sway [deg]':>16} {'mean sway [deg]':>15} "
        f"{'worst error [mm]':>16} {'mean error [mm]':>15} {'max |u| ' + u_unit:>12} "
        f"{'plan [s]':>9}"
        f" {'failed':>6}"
    )
    lines = [head, "-" * len(head)]
    for name, plan, rep, *timed in rows:
        wall = timed[0] if timed else plan.wall_time
        # a crane whose run failed makes the worst case inf; the means are over the others
        lines.append(
            f"{name:<20} {rep.worst_sway:>16.3g} {rep.mean_sway:>15.3g} "
            f"{1e3 * rep.worst_error:>16.3g} {1e3 * rep.mean_error:>15.3g} "
            f"{np.abs(plan.U).max():>12.3g} {wall:>9.2f} {len(rep.failed):>6d}"
        )
    return "\n".join(lines)


@dataclass
class RobustComparison:
    """rows: the nominal optimum, the robust plans and the shaped moves, in that order;
    points: the cranes they were evaluated on; skipped: the shapers that could not plan
    the request (shaper -> why, e.g. a T shorter than the shaper)."""

    rows: list
    points: ScenarioSet
    skipped: dict = field(default_factory=dict)

    def plans(self) -> dict:
        """name -> TransferResult, in the order of the rows."""
        return {r.name: r.plan for r in self.rows}

    def table(self, u_unit: str = "[N]") -> str:
        return robust_table(self.rows, u_unit)


def _timed(make, repeat: int):
    plans = [make() for _ in range(repeat)]
    return plans[-1], statistics.median(p.wall_time for p in plans)


def robust_comparison(
    crane: Crane,
    uncertainty: dict | None = None,
    start=(0.0, 0.0),
    target=(1.0, 0.5),
    T: float = 5.0,
    N: int | None = None,
    u_max=None,
    samples=None,
    objectives=("mean",),
    shapers=SHAPERS,
    settle: float = 5.0,
    repeat: int = 1,
    points: ScenarioSet | None = None,
    progress: bool = False,
) -> RobustComparison:
    """The nominal optimum, the robust optimum for each of `objectives` (with uncertainty)
    and the moves shaped by each of `shapers`, for one request (N: 20 intervals per second
    by default), each evaluated on `points` (default: evaluation_grid(crane, uncertainty,
    samples), or the nominal crane without uncertainty). The nominal and the mean plans
    are made `repeat` times for their planning time; the worst-case plan once (its
    epigraph refinement takes tens of seconds)."""
    if N is None:
        N = max(2, int(round(T * 20)))
    if points is None:
        points = (
            evaluation_grid(crane, uncertainty, samples)
            if uncertainty is not None
            else _points(crane, None, None)
        )
    request = (crane, start, target, T, N, u_max)
    made = [
        (
            "nominal optimum",
            *_timed(lambda: optimize_transfer(*request, settle=settle, progress=progress), repeat),
        )
    ]
    for objective in objectives if uncertainty is not None else ():
        plan, wall = _timed(
            lambda objective=objective: optimize_transfer(
                *request,
                settle=settle,
                uncertainty=uncertainty,
                samples=samples,
                objective=objective,
                progress=progress,
            ),
            1 if objective == "worst" else repeat,
        )
        made.append((plan.method, plan, wall))
    skipped = {}
    for shaper in shapers:
        try:
            plan = baseline_transfer(*request, shaper=shaper, settle=settle)
        except TransferInfeasibleError as e:
            skipped[shaper] = " ".join(str(e).split())
            continue
        made.append((plan.method, plan, plan.wall_time))
    rows = [
        PlanRow(name, plan, evaluate_plan(plan, crane, points, settle), wall)
        for name, plan, wall in made
    ]
    return RobustComparison(rows, points, skipped)


@dataclass
class MinimumTimeStudy:
    """optimum: the (robust) optimum's shortest T; shaped: shaper -> its shortest T, or
    None where no T up to shaped_T_max meets the tolerances; robust: planned over an
    uncertainty box."""

    optimum: MinimumTimeResult
    shaped: dict
    robust: bool
    shaped_T_max: float = SHAPED_T_MAX

    def rows(self) -> list:
        """(name, MinimumTimeResult or None), the optimum first."""
        first = ("robust optimum" if self.robust else "optimum", self.optimum)
        return [first, *((f"{k.upper()} shaped", m) for k, m in self.shaped.items())]

    def table(self) -> str:
        head = (
            f"{'method':<16} {'shortest T [s]':>14} {'worst sway [deg]':>16} "
            f"{'worst error [mm]':>16} {'search [s]':>10}"
        )
        lines = [head, "-" * len(head)]
        for name, m in self.rows():
            if m is None:
                lines.append(f"{name:<16} {'> ' + format(self.shaped_T_max, 'g'):>14}")
                continue
            # bracket[0] is None when the shortest T tried already met: it is an upper bound
            shortest = f"{m.T:.3f}" if m.bracket[0] is not None else f"<= {m.T:.3f}"
            lines.append(
                f"{name:<16} {shortest:>14} {m.report.worst_sway:>16.3g} "
                f"{1e3 * m.report.worst_error:>16.3g} {m.wall_time:>10.1f}"
            )
        return "\n".join(lines)


def minimum_time_study(
    crane: Crane,
    uncertainty: dict | None = None,
    start=(0.0, 0.0),
    target=(1.0, 0.5),
    u_max=None,
    sway_tol: float = 0.1,
    error_tol: float = 2e-3,
    shaped_tol: tuple | None = None,
    samples=None,
    objective: str = "mean",
    settle: float = 5.0,
    shapers=SHAPERS,
    shaped_T_min: float = 1.0,
    shaped_T_max: float = SHAPED_T_MAX,
    progress: bool = False,
) -> MinimumTimeStudy:
    """minimum_time_transfer within sway_tol [deg] and error_tol [m], and
    shortest_shaped_transfer for each of `shapers` within shaped_tol (sway [deg], error
    [m]; default the same tolerances) searched over [shaped_T_min, shaped_T_max] s, all
    over the same evaluation cranes."""
    sway_shaped, error_shaped = (sway_tol, error_tol) if shaped_tol is None else shaped_tol
    optimum = minimum_time_transfer(
        crane,
        start,
        target,
        u_max,
        sway_tol,
        error_tol,
        uncertainty=uncertainty,
        samples=samples,
        objective=objective,
        settle=settle,
        progress=progress,
    )
    shaped = {}
    for shaper in shapers:
        try:
            shaped[shaper] = shortest_shaped_transfer(
                crane,
                shaper,
                start,
                target,
                u_max,
                sway_shaped,
                error_shaped,
                uncertainty=uncertainty,
                samples=samples,
                settle=settle,
                T_min=shaped_T_min,
                T_max=shaped_T_max,
                progress=progress,
            )
        except TransferInfeasibleError:
            shaped[shaper] = None
    return MinimumTimeStudy(optimum, shaped, uncertainty is not None, shaped_T_max)
