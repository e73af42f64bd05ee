"""Nonlinear model predictive control of the crane from its sensors.

`MPC` is a controller(t, y) -> u for y = (x_M, y_M, beta_x, beta_y): an extended Kalman
filter on the discrete step infers the velocities, and box-constrained DDP over the full
model (include/crane3d/control/mpc.hpp, where the method and its choice are described) plans N
intervals of dt ahead from the estimate. Everything runs in C++ with the GIL released.

    >>> import crane3d
    >>> mpc = crane3d.MPC(crane3d.Crane(), dt=0.05, horizon=25, target=(1.0, 0.5), u_max=30.0)
    >>> u = mpc(0.0, [0.0, 0.0, 0.0, 0.0])             # (2,) forces [N]
"""

from __future__ import annotations

import numbers
from dataclasses import dataclass

import numpy as np

from . import _core
from ._args import real_array
from ._core import Crane
from .errors import ControllerSettingError

__all__ = ["MPC", "MPCStats"]

_DEG = np.pi / 180.0


@dataclass(frozen=True)
class MPCStats:
    """One entry per control step: t [s] the call's time, iterations (DDP), cost (J of the
    applied plan, NaN on a fallback) and cost_initial (of the warm start), solve_time [s]
    (estimator and solve, wall clock, measured in C++) and solve_cpu_time [s] (the same in
    CPU time of the thread: without what the OS gave to other processes), converged,
    fallback (the shifted previous plan was applied), failed_trials (rollouts that left
    the model's domain), estimator_resets (the filter restarted from the measurement) and
    integrator_steps."""

    t: np.ndarray
    iterations: np.ndarray
    cost: np.ndarray
    cost_initial: np.ndarray
    solve_time: np.ndarray
    solve_cpu_time: np.ndarray
    converged: np.ndarray
    fallback: np.ndarray
    failed_trials: np.ndarray
    estimator_resets: np.ndarray
    integrator_steps: np.ndarray


def _real(v, name: str) -> float:
    """v as a float, if it is a real number: float("a") or float(1j) would name neither
    the argument nor what it must be, and float(True) would pass."""
    if isinstance(v, np.ndarray) and v.ndim == 0:
        v = v[()]
    if isinstance(v, (bool, np.bool_)) or not isinstance(v, numbers.Real):
        raise TypeError(f"{name} must be a real number, got {v!r}")
    return float(v)


def _vec(v, size: int, name: str, default=None) -> np.ndarray:
    if v is None:
        v = default
    a = real_array(name, v, copy=True)
    if a.ndim == 0:
        a = np.full(size, float(a))
    if a.shape != (size,):
        raise ControllerSettingError(
            f"{name} must be a scalar or have shape ({size},), got shape {a.shape}"
        )
    return a


def _setting_error(message: str, field: str, value) -> ControllerSettingError:
    """The error the C++ controller raises for a setting, with its field and value."""
    e = ControllerSettingError(message)
    e.field = field
    e.value = value
    return e


def _target_state(target) -> np.ndarray:
    t = real_array("target", target)
    if t.shape == (2,):
        x = np.zeros(8)
        x[:2] = t
        return x
    if t.shape == (8,):
        return t.copy()
    raise ControllerSettingError(
        f"target must be a cart position (2,) or a state (8,), got shape {t.shape}"
    )


class MPC:
    """Nonlinear MPC of `crane` (the controller's model) with sampling dt [s] over
    `horizon` intervals, tracking `target` (a cart position (2,) or a state (8,)) or a
    `reference`: an (M, 8) array of states at t = 0, dt, 2 dt, ... (the last row holds
    afterwards), with `u_reference` (M, 2) the matching controls, or a TransferResult
    (crane3d.optimize_transfer), resampled at dt on `crane`.

    Cost per interval |x - r|_q^2 + |u - v|_r^2 with diagonal weights q (8,) and r (2,),
    terminal |x_N - r_N|_Qf^2 with Qf = diag(q_terminal) or, by default, the discrete
    Riccati cost-to-go at the target; a soft bound on the rope angle, weight
    rope_angle_weight, beyond max_rope_angle_deg. Bounds u_min <= u <= u_max hold exactly
    (u_min defaults to -u_max; u_max to 30 N, or 1 for actuator signals). The inner
    step is `method` at rtol/atol. The filter's noise levels: process_std (8,) per
    interval, measurement_std (4,) of y, initial_std (8,) at the first measurement.

    Call it as controller(t, y) every dt, in order: it predicts with the control it
    returned last. `stats` holds the statistics of the latest `history_capacity` calls (a
    ring allocated once, so a loop that runs for hours does no heap work for it),
    `reset()` starts over.
    Raises ControllerSettingError for a setting that cannot work, TypeError naming the
    argument for one that is not a real number (a string, complex, a bool) and
    InvalidMeasurementError for a NaN, Inf or out-of-range measurement."""

    def __init__(
        self,
        crane: Crane,
        dt: float = 0.05,
        horizon: int = 25,
        target=(0.0, 0.0),
        u_max=None,
        *,
        u_min=None,
        reference=None,
        u_reference=None,
        q=None,
        r=None,
        q_terminal=None,
        max_rope_angle_deg: float = 10.0,
        rope_angle_weight: float = 1e3,
        max_iterations: int = 1,
        max_rollouts: int = 2,
        tolerance: float = 1e-6,
        method: str = "dop853",
        rtol: float = 1e-6,
        atol: float = 1e-9,
        process_std=None,
        measurement_std=None,
        initial_std=None,
        history_capacity: int = 12000,
    ):
        if not isinstance(crane, Crane):
            raise TypeError(f"crane must be a crane3d.Crane, got {type(crane).__name__}")
        if not isinstance(horizon, (int, np.integer)) or isinstance(horizon, bool):
            raise TypeError(f"horizon must be an integer >= 1, got {type(horizon).__name__}")
        for name, v in (
            ("max_iterations", max_iterations),
            ("max_rollouts", max_rollouts),
            ("history_capacity", history_capacity),
        ):
            if not isinstance(v, (int, np.integer)) or isinstance(v, bool):
                raise TypeError(f"{name} must be an integer, got {v!r}")
        # the C++ options are ints: a value past their range is the named error of the
        # controller's own check, not a failed conversion
        for name, v, lo, hi in (
            ("horizon", horizon, 1, 100_000),
            ("max_iterations", max_iterations, 1, 2**31 - 1),
            ("max_rollouts", max_rollouts, 1, 2**31 - 1),
            ("history_capacity", history_capacity, 0, 1_000_000),
        ):
            if not lo <= int(v) <= hi:
                raise _setting_error(f"{name} must be in [{lo}, {hi}], got {int(v)}", name, int(v))
        default_max = 1.0 if crane.params.actuator else 30.0
        u_max = _vec(u_max, 2, "u_max", default_max)
        if u_min is None:
            if not np.all(u_max > 0):
                i = int(np.argmin(u_max > 0))
                raise _setting_error(
                    f"u_max must be > 0 when u_min is not given (the bounds are then "
                    f"-u_max..u_max), got {u_max.tolist()}",
                    f"u_max[{i}]",
                    float(u_max[i]),
                )
            u_min = -u_max
        else:
            u_min = _vec(u_min, 2, "u_min")
        if not isinstance(method, str):
            raise TypeError(f"method must be a string, got {method!r}")
        dt = _real(dt, "dt")
        scalars = {
            name: _real(v, name)
            for name, v in (
                ("max_rope_angle_deg", max_rope_angle_deg),
                ("rope_angle_weight", rope_angle_weight),
                ("tolerance", tolerance),
                ("rtol", rtol),
                ("atol", atol),
            )
        }
        self.crane = crane
        self.dt = dt
        self.horizon = int(horizon)
        self.u_min, self.u_max = u_min, u_max
        self._core = _core.Mpc(
            crane,
            float(dt),
            int(horizon),
            _target_state(target),
            u_min,
            u_max,
            _vec(q, 8, "q", [2000, 2000, 1e4, 1e4, 1, 1, 50, 50]),
            _vec(r, 2, "r", 1e-3),
            None if q_terminal is None else _vec(q_terminal, 8, "q_terminal"),
            scalars["max_rope_angle_deg"] * _DEG,
            scalars["rope_angle_weight"],
            int(max_iterations),
            int(max_rollouts),
            scalars["tolerance"],
            method,
            scalars["rtol"],
            scalars["atol"],
            _vec(process_std, 8, "process_std", [1e-4] * 4 + [5e-3, 5e-3, 1e-2, 1e-2]),
            _vec(measurement_std, 4, "measurement_std", [5e-4, 5e-4, 0.1 * _DEG, 0.1 * _DEG]),
            _vec(initial_std, 8, "initial_std", [1e-3, 1e-3, 2e-3, 2e-3, 0.1, 0.1, 0.2, 0.2]),
            int(history_capacity),
        )
        self._target = np.array(_target_state(target)[:2])
        if reference is not None:
            self.set_reference(reference, u_reference)

    def __call__(self, t: float, y) -> np.ndarray:
        y = real_array("y", y)
        if y.shape != (4,):
            raise ValueError(f"y must have shape (4,) (x_M, y_M, beta_x, beta_y), got {y.shape}")
        return self._core(_real(t, "t"), y)

    def solve_from_state(self, t: float, x) -> np.ndarray:
        """The solve alone from a known state x (8,), bypassing the filter."""
        x = real_array("x", x)
        if x.shape != (8,):
            raise ValueError(f"x must have shape (8,), got {x.shape}")
        return self._core.solve_from_state(_real(t, "t"), x)

    def set_target(self, target) -> None:
        self._core.set_target(_target_state(target))
        self._target = np.array(_target_state(target)[:2])

    def __repr__(self) -> str:
        t = ", ".join(f"{v:g}" for v in self._target)
        lo = ", ".join(f"{v:g}" for v in self.u_min)
        hi = ", ".join(f"{v:g}" for v in self.u_max)
        return (
            f"MPC(dt={self.dt:g} s, horizon={self.horizon}, target=({t}) m, "
            f"u in [({lo}), ({hi})] N, calls={self._core.calls})"
        )

    def set_reference(self, reference, u_reference=None) -> None:
        """See the class: an (M, 8) array (u_reference (M, 2) or None) or a TransferResult."""
        from .integrate import simulate
        from .planning.result import TransferResult

        if isinstance(reference, TransferResult):
            plan = reference
            T = float(plan.t_grid[-1])
            te = np.arange(0.0, T + 0.5 * self.dt, self.dt)
            te = te[te <= T]
            run = simulate(self.crane, plan.run.x[0], plan.t_grid, plan.U, t_eval=te)
            k = np.minimum(np.searchsorted(plan.t_grid, te, side="right") - 1, len(plan.U) - 1)
            x_ref = np.vstack([run.x_eval, run.x[-1]])
            x_ref[-1, :2] = plan.target
            x_ref[-1, 2:] = 0.0
            u_ref = np.vstack([plan.U[k], np.zeros((1, 2))])
        else:
            x_ref = real_array("reference", reference)
            if x_ref.ndim != 2 or x_ref.shape[1] != 8 or len(x_ref) < 1:
                raise ControllerSettingError(
                    f"reference must be an (M, 8) array of states, got shape {x_ref.shape}"
                )
            if u_reference is None:
                u_ref = np.zeros((len(x_ref), 2))
            else:
                u_ref = real_array("u_reference", u_reference)
                if u_ref.shape != (len(x_ref), 2):
                    raise ControllerSettingError(
                        f"u_reference must have shape ({len(x_ref)}, 2), got {u_ref.shape}"
                    )
        self._core.set_reference(np.ascontiguousarray(x_ref), np.ascontiguousarray(u_ref))

    def reset(self) -> None:
        """Forget the plan, the estimate and the statistics."""
        self._core.reset()

    def cost(self, t: float, x0, U) -> float:
        """The objective the solve minimises, for controls U (horizon, 2) from x0 at t."""
        return self._core.cost(_real(t, "t"), real_array("x0", x0), real_array("U", U))

    @property
    def stats(self) -> MPCStats:
        return MPCStats(**self._core.history())

    @property
    def plan(self) -> np.ndarray:
        """The controls (horizon, 2) of the last solve."""
        return self._core.plan

    @property
    def predicted(self) -> np.ndarray:
        """The predicted states (horizon + 1, 8) of the last plan."""
        return self._core.predicted

    @property
    def estimate(self) -> np.ndarray:
        """The filter's state estimate (8,)."""
        return self._core.estimate

    @property
    def covariance(self) -> np.ndarray:
        return self._core.covariance

    @property
    def terminal_weight(self) -> np.ndarray:
        """Qf (8, 8): diag(q_terminal), or the Riccati cost-to-go at the target."""
        return self._core.terminal_weight
