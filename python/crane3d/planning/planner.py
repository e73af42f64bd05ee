"""optimize_transfer, the one entry to the planners with the signature it always had: the
nominal optimum (optimal_transfer), or with uncertainty= the robust one (robust_transfer),
each of which takes only the arguments that apply to it; and compare_transfers, the
optimum next to the baselines."""

from __future__ import annotations

import numpy as np

from .._core import Crane
from .optimal import optimal_transfer
from .result import TransferComparison, TransferResult
from .robust import robust_transfer
from .settings import _bounds, _check_effort, _check_settings
from .shaping import baseline_transfer


def optimize_transfer(
    crane: Crane,
    start=(0.0, 0.0),
    target=(1.0, 0.5),
    T: float = 5.0,
    N: int = 50,
    u_max=None,
    settle: float = 5.0,
    initial: np.ndarray | None = None,
    max_iter: int = 400,
    tol: float = 1e-10,
    effort_weight: float = 1e-4,
    progress: bool = False,
    rtol: float | None = None,
    atol: float = 1e-10,
    method: str = "dop853",
    uncertainty: dict | None = None,
    samples=None,
    objective: str = "mean",
) -> TransferResult:
    """Optimal anti-sway transfer over N piecewise-constant controls within |u| <= u_max.

    Minimises J = sum_i ((x_i(T) - x_target_i) / s_i)^2 + effort_weight * int |u / u_max|^2 dt
    with s = (1 mm, 1 mm, 1 mrad, 1 mrad, 1 mm/s, 1 mm/s, 5 mrad/s, 5 mrad/s): a load at
    rest over the target at T, so it stays still afterwards. SQP on U / u_max (SLSQP with
    the terminal state as an equality constraint), then Gauss-Newton with bounds on J
    itself, both on the terminal state's forward sensitivities, to J's optimum whatever
    machine it runs on (see _nominal_plan); it stops when an iteration lowers J by less
    than tol of it, or after max_iter evaluations; starts from the unshaped baseline
    unless `initial` is given. progress=True prints one line per evaluation to stderr. `method`
    integrates J and the terminal state's sensitivities: DOP853 by default (the fastest
    that meets rtol on the lab crane, see docs/integration.md); the result is measured
    with BDF, a second, independent integrator.

    Robust planning: with uncertainty={"rope_length": (0.4, 0.6), "m_load": (0.5, 1.5)}
    (any real Params fields), J is taken on every crane of a scenario set over that box
    (crane3d.scenario_set(crane, uncertainty, samples): a grid with the corners, 7 levels
    of rope length and 3 of anything else by default) and objective="mean" minimises their
    mean, "worst" their maximum. The scenarios run in parallel in C++; the optimiser is
    Gauss-Newton with bounds (then SLSQP on the epigraph form for "worst"), which the
    stacked least-squares structure allows (see crane3d.planning.robust.robust_plan); max_iter
    bounds its Gauss-Newton evaluations, rtol the scenarios' DOP853 tolerance (default 1e-6
    there, 1e-8 for the nominal plan); method, atol and tol apply to the nominal plan only.
    The default start is the ZVD-shaped move, itself robust to the rope length. A trial
    point at which any scenario fails (the load swung towards
    the horizontal, a solver giving up) is rejected like a step that raised the cost. The
    result is measured on `crane` (the nominal one), and carries the scenario set.

    crane3d.planning.optimal_transfer and robust_transfer are the two planners with only
    the arguments each takes; this facade checks what both share and hands on."""
    _check_settings(T, N, settle)
    _check_effort(max_iter, tol, effort_weight)
    _bounds(crane, u_max)
    if objective not in ("mean", "worst"):
        raise ValueError(f"objective must be 'mean' or 'worst', got {objective!r}")
    if uncertainty is not None:
        return robust_transfer(
            crane, uncertainty, start, target, T, N, u_max, settle, initial, samples, objective,
            max_iter, effort_weight, 1e-6 if rtol is None else rtol, progress,
        )  # fmt: skip
    if samples is not None or objective != "mean":
        which = "samples" if samples is not None else "objective"
        raise ValueError(f"{which} applies to a robust plan only: give uncertainty too")
    return optimal_transfer(
        crane, start, target, T, N, u_max, settle, initial, max_iter, tol, effort_weight,
        progress, 1e-8 if rtol is None else rtol, atol, method,
    )  # fmt: skip


def compare_transfers(
    crane: Crane,
    start=(0.0, 0.0),
    target=(1.0, 0.5),
    T: float = 5.0,
    N: int = 50,
    u_max=None,
    settle: float = 5.0,
    progress: bool = False,
) -> TransferComparison:
    """The optimum and the baselines (unshaped, ZV, ZVD) for the same request."""
    _check_settings(T, N, settle)
    out = {}
    for shaper in (None, "zv", "zvd"):
        r = baseline_transfer(crane, start, target, T, N, u_max, shaper=shaper, settle=settle)
        out[r.method] = r
    opt = optimize_transfer(
        crane,
        start,
        target,
        T,
        N,
        u_max,
        settle=settle,
        initial=out["bang-coast-bang"].U,
        progress=progress,
    )
    out[opt.method] = opt
    return TransferComparison(results=out)
