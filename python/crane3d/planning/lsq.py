"""The least-squares problem both planners solve: the request as states and grids
(TransferProblem), and the scaled terminal residuals of a set of cranes (one crane for the
nominal plan) with their Jacobian in z = U / u_max, from one ensemble call per new z."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .. import _core
from .._core import Crane
from .result import _check_request
from .settings import TransferInfeasibleError
from .shaping import baseline_transfer

# The terminal state's scale in J: 1 mm, 1 mrad, 1 mm/s on positions, angles and
# velocities, 5 mrad/s on the rope's angular velocities (a load at rest over the target).
SCALE = np.array([1e-3, 1e-3, 1e-3, 1e-3, 1e-3, 1e-3, 5e-3, 5e-3])


@dataclass
class TransferProblem:
    """A checked request as the planners take it: the cart's start and target [m], the
    control grid, the start and target states, the bound per axis and the start z0 =
    U / u_max (N * 2,)."""

    start: np.ndarray
    target: np.ndarray
    t_grid: np.ndarray
    x0: np.ndarray
    x_ref: np.ndarray
    u_max: np.ndarray
    z0: np.ndarray

    @property
    def N(self) -> int:
        return len(self.t_grid) - 1

    def controls(self, z) -> np.ndarray:
        return z.reshape(self.N, 2) * self.u_max


def transfer_problem(
    crane: Crane, start, target, T: float, N: int, u_max: np.ndarray, initial, shaper=None
) -> TransferProblem:
    """The request checked against the model (TransferInfeasibleError if no admissible
    control reaches the target in T), and the start: `initial` (N, 2), else the baseline
    shaped by `shaper` (unshaped where T is shorter than the shaper)."""
    start, target = _check_request(crane, start, target, T, N, u_max)
    t_grid = np.linspace(0.0, T, N + 1)
    x0 = np.zeros(8)
    x0[:2] = start
    x_ref = np.zeros(8)
    x_ref[:2] = target
    if initial is None:
        try:
            initial = baseline_transfer(crane, start, target, T, N, u_max, shaper, settle=0.1).U
        except TransferInfeasibleError:  # T shorter than the shaper: start unshaped
            initial = baseline_transfer(crane, start, target, T, N, u_max, settle=0.1).U
    initial = np.asarray(initial, dtype=float)
    if initial.shape != (N, 2):
        raise ValueError(f"initial must have shape ({N}, 2), got {initial.shape}")
    z0 = np.clip(initial / u_max, -1.0, 1.0).ravel()
    return TransferProblem(start, target, t_grid, x0, x_ref, u_max, z0)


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
