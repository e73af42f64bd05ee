"""Closed-loop simulation: a sampled controller on the crane's encoder measurements.

Every dt the controller is called as ``u = controller(t, y)`` on what the lab crane
measures, y = (x_M, y_M, beta_x, beta_y) (``crane3d.sensor_from_state``, eq. (4)), or on
the true state or an extended Kalman filter's estimate of it (``feedback=``), and the
plant is advanced by the C++ discrete-time model ``Crane.step`` with u held over the
sample: a digital controller with a zero-order hold. The same loop in C++ is
``crane3d::simulateClosedLoop`` (include/crane3d/control/closed_loop.hpp).
"""

from __future__ import annotations

import math
import numbers
import time
import warnings
from dataclasses import dataclass, field

import numpy as np

from ._core import Crane, sensor_from_state
from .errors import ControllerError, DomainError, SolverError
from .integrate import solver_options

__all__ = ["ClosedLoopResult", "ControllerError", "measure", "simulate_closed_loop"]


@dataclass
class ClosedLoopResult:
    """t: sample times (K + 1,); x: states at them (K + 1, 8); u: the controls applied
    (K, 2); y: the measurements the controller was given (K, 4), noise and delay
    included (with ``feedback="state"`` what the encoders read, with "estimate" what the
    filter was given); solve_times: wall time of each controller call (K,) [s], the
    filter's step included; held_controls: how many bad controls were replaced by the
    last good one (``on_bad_control="hold"``), held_steps: at which samples; estimates:
    with ``feedback="estimate"`` the filter's estimates the controller was given (K, 8),
    else None."""

    t: np.ndarray
    x: np.ndarray
    u: np.ndarray
    y: np.ndarray
    solve_times: np.ndarray
    held_controls: int = 0
    held_steps: list = field(default_factory=list)
    estimates: np.ndarray | None = None


def measure(x) -> np.ndarray:
    """The encoder measurements (x_M, y_M, beta_x, beta_y) of a state (8,) or states (N, 8)."""
    x = np.asarray(x, dtype=np.float64)
    return np.concatenate([x[..., :2], sensor_from_state(x[..., 2:4])], axis=-1)


def _samples(dt, T) -> int:
    if isinstance(dt, bool) or not isinstance(dt, (int, float, np.floating, np.integer)):
        raise TypeError(f"dt must be a real number, got {dt!r}")
    if isinstance(T, bool) or not isinstance(T, (int, float, np.floating, np.integer)):
        raise TypeError(f"T must be a real number, got {T!r}")
    dt, T = float(dt), float(T)
    if not (math.isfinite(dt) and dt > 0):
        raise ValueError(f"dt must be finite and > 0, got {dt!r}")
    if not (math.isfinite(T) and T >= dt):
        raise ValueError(f"T must be finite and >= dt = {dt!r}, got {T!r}")
    # T meant as a multiple of dt survives its rounding (6 / 0.05 = 119.99999999999999)
    return int(math.floor(T / dt * (1 + 1e-12)))


# The keys of simulate_run_log's noise dict that the encoders have; groups first.
_NOISE_KEYS = {
    "pos": (0, 1),
    "angle": (2, 3),
    "x_M": (0,),
    "y_M": (1,),
    "beta_x": (2,),
    "beta_y": (3,),
}


def _noise_value(key, v) -> float:
    if isinstance(v, (bool, np.bool_)) or not isinstance(v, numbers.Real):
        raise TypeError(f"measurement_noise[{key!r}] must be a real number, got {v!r}")
    f = float(v)
    if not (math.isfinite(f) and f >= 0):
        raise ValueError(f"measurement_noise[{key!r}] must be finite and >= 0, got {v!r}")
    return f


def _noise_std(noise, stacklevel: int = 3) -> np.ndarray | None:
    """The standard deviations (4,) on (x_M, y_M, beta_x, beta_y), or None for no noise,
    from the dict form every noise argument takes (simulate_run_log's: {'pos': m,
    'angle': rad}, or by output name) or the older (position std, angle std) pair, which
    warns (DeprecationWarning; stacklevel: the caller to point at, counted from here)."""
    if noise is None:
        return None
    if isinstance(noise, dict):
        std = np.zeros(4)
        for key, v in noise.items():
            if key not in _NOISE_KEYS:
                raise ValueError(
                    f"measurement_noise: unknown key {key!r}; the encoders give "
                    f"{', '.join(_NOISE_KEYS)} (no velocities: the crane measures none)"
                )
            std[list(_NOISE_KEYS[key])] = _noise_value(key, v)
        return std
    arr = np.asarray(noise) if np.ndim(noise) == 1 else None
    if arr is None or arr.shape != (2,) or arr.dtype.kind not in "iuf":
        raise ValueError(
            "measurement_noise must be a dict {'pos': std [m], 'angle': std [rad]} (or by "
            "output name: x_M, y_M, beta_x, beta_y) or a pair (position std [m], angle std "
            f"[rad]), got {noise!r}"
        )
    for key, v in zip(("pos", "angle"), arr.tolist()):
        _noise_value(key, v)
    pos, angle = arr.tolist()
    warnings.warn(
        f"measurement_noise as a pair is deprecated: give the dict "
        f"{{'pos': {pos!r}, 'angle': {angle!r}}} (the form of every noise argument)",
        DeprecationWarning,
        stacklevel=stacklevel,
    )
    return np.repeat(arr.astype(np.float64), 2)


def _control(out) -> np.ndarray | str:
    """The control as (2,) float64, or the reason it is not one."""
    try:
        u = np.asarray(out, dtype=np.float64)
    except (TypeError, ValueError):
        return f"returned {out!r}, not two numbers"
    if u.shape != (2,):
        return f"returned shape {u.shape}, expected (2,) (u_x, u_y)"
    if not np.all(np.isfinite(u)):
        return f"returned a non-finite control u = {u.tolist()}"
    return u


def _feedback(feedback, estimator, std, plant, dt):
    """The filter of feedback="estimate" (None for the others), after the checks."""
    if not isinstance(feedback, str) or feedback not in ("measurement", "state", "estimate"):
        raise ValueError(f"feedback must be 'measurement', 'state' or 'estimate', got {feedback!r}")
    if feedback != "estimate":
        if estimator is not None:
            raise ValueError(f"estimator is used only with feedback='estimate', not {feedback!r}")
        if feedback == "state" and std is not None and np.any(std > 0):
            raise ValueError(
                "measurement_noise has no effect with feedback='state' (the controller gets "
                "the true state); use feedback='estimate' for a filter on noisy measurements"
            )
        return None
    from .ekf import Ekf

    if estimator is None:
        return Ekf(plant, dt)
    if not isinstance(estimator, Ekf):
        raise TypeError(f"estimator must be a crane3d.Ekf, got {type(estimator).__name__}")
    if estimator.dt != dt:
        raise ValueError(f"estimator has dt = {estimator.dt!r}, the loop samples at dt = {dt!r}")
    return estimator


def simulate_closed_loop(
    plant: Crane,
    x0,
    controller,
    dt: float,
    T: float,
    measurement_noise=None,
    delay_steps: int = 0,
    seed=None,
    method: str = "dop853",
    rtol: float = 1e-8,
    atol: float = 1e-10,
    on_bad_control: str = "raise",
    feedback: str = "measurement",
    estimator=None,
) -> ClosedLoopResult:
    """Run ``controller`` in closed loop with ``plant`` for K = floor(T / dt) samples.

    At t_k = k dt the controller is called as ``controller(t_k, y)`` with y (4,) =
    (x_M, y_M, beta_x, beta_y) [m, m, rad, rad] and must return u (2,) [the plant's
    control units]; u is held while ``plant.step`` (``method``, ``rtol``, ``atol``)
    advances the state to t_{k+1}.

    measurement_noise: None, or the standard deviations as simulate_run_log takes
    them, ``{'pos': m, 'angle': rad}`` or by output name (``x_M``, ``y_M``, ``beta_x``,
    ``beta_y``; a key left out is noise-free); the older pair (position std [m], angle
    std [rad]) is the same as ``{'pos': ..., 'angle': ...}`` and deprecated
    (DeprecationWarning). Each sample draws Gaussian
    noise for (x_M, y_M, beta_x, beta_y) from ``numpy.random.default_rng(seed)`` (four
    standard normals per sample, in that order, whichever form).

    delay_steps d >= 0: at sample k the controller sees the (noisy) measurement of sample
    k - d; during the first d samples it sees that of sample 0, as a sensor buffer filled
    with the first reading would give it.

    on_bad_control: "raise" (a control that is not two finite numbers raises
    ControllerError with the step, time and value) or "hold" (the last good control is
    applied instead, zero force before the first one; counted in ``held_controls``).

    feedback: what the controller is called with as its second argument.
    "measurement" (default): y above. "state": the true state x_{k-d} (8,), what a
    state-feedback design (an LQR) assumes; the state has no sensor noise, so
    measurement_noise is refused. "estimate": the estimate (8,) of an extended Kalman
    filter run on the noisy, delayed measurements, ``x_hat = estimator.step(y, u_prev)``
    with u_prev the control applied over the previous sample; ``estimator`` is a
    ``crane3d.Ekf`` with sampling dt (its model need not be the plant), by default
    ``crane3d.Ekf(plant, dt)``, and is reset before the run. The filter does not know the
    delay. The estimates are in ``result.estimates``; ``solve_times`` include the filter.

    Raises TypeError/ValueError for bad dt, T, noise, delay, feedback or option,
    DomainError for an x0 outside the domain; an exception raised by the controller (or
    the filter) propagates with a note naming the step; a SolverError or
    IntegrationDomainError of the plant (the state left the domain) propagates with
    ``step`` set and the step named in its message.
    """
    if not isinstance(plant, Crane):
        raise TypeError(f"plant must be a crane3d.Crane, got {type(plant).__name__}")
    if not callable(controller):
        raise TypeError(f"controller must be callable as controller(t, y), got {controller!r}")
    K = _samples(dt, T)
    dt = float(dt)
    std = _noise_std(measurement_noise)
    if isinstance(delay_steps, bool) or not isinstance(delay_steps, (int, np.integer)):
        raise TypeError(f"delay_steps must be an integer, got {delay_steps!r}")
    if delay_steps < 0:
        raise ValueError(f"delay_steps must be >= 0, got {delay_steps}")
    if on_bad_control not in ("raise", "hold"):
        raise ValueError(f"on_bad_control must be 'raise' or 'hold', got {on_bad_control!r}")
    ekf = _feedback(feedback, estimator, std, plant, dt)
    x = np.asarray(x0, dtype=np.float64)
    if x.shape != (8,):
        raise ValueError(f"x0 must have shape (8,), got {x.shape}")
    step = plant.stepper(dt, method=method, rtol=rtol, atol=atol)  # options checked once
    plant.rhs(x, np.zeros(2))  # DomainError (from the model's own check) for a bad x0
    solver_options(method, rtol, atol)  # ValueError for a bad method, before any step
    for name, v in (("rtol", rtol), ("atol", atol)):
        if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
            raise ValueError(f"{name} must be finite and > 0, got {v!r}")
    rng = np.random.default_rng(seed)

    t = np.arange(K + 1, dtype=np.float64) * dt
    xs = np.empty((K + 1, 8))
    us = np.empty((K, 2))
    taken = np.empty((K, 4))
    seen = np.empty((K, 4))
    solve = np.empty(K)
    u_last = np.zeros(2)
    held: list = []
    estimates = np.empty((K, 8)) if ekf is not None else None
    if ekf is not None:
        ekf.reset()
    xs[0] = x
    for k in range(K):
        tk = float(t[k])
        y = measure(xs[k])
        if std is not None:
            y = y + std * rng.standard_normal(4)
        taken[k] = y
        seen[k] = taken[max(k - delay_steps, 0)]
        start = time.perf_counter()
        if feedback == "measurement":
            yk = seen[k].copy()  # the controller may keep or modify what it is given
        elif feedback == "state":
            yk = xs[max(k - delay_steps, 0)].copy()
        else:
            try:
                estimates[k] = ekf.step(seen[k], u_last)
            except Exception as e:
                if hasattr(e, "add_note"):
                    e.add_note(f"raised by the estimator at closed-loop step {k} (t = {tk!r})")
                raise
            yk = estimates[k].copy()
        try:
            out = controller(tk, yk)
        except Exception as e:
            if hasattr(e, "add_note"):
                e.add_note(f"raised by the controller at closed-loop step {k} (t = {tk!r})")
            raise
        solve[k] = time.perf_counter() - start
        u = _control(out)
        if isinstance(u, str):
            if on_bad_control == "raise":
                raise ControllerError(
                    f"controller at step {k} (t = {tk!r}) {u}",
                    step=k,
                    time=tk,
                    value=out,
                )
            u = u_last
            held.append(k)
        u_last = u
        us[k] = u
        try:
            xs[k + 1] = step(xs[k], u)
        except (SolverError, DomainError) as e:
            e.step = k
            e.args = (f"closed-loop step {k} (t = {tk!r}, u = {u.tolist()}): {e}",)
            raise
    return ClosedLoopResult(
        t=t,
        x=xs,
        u=us,
        y=seen,
        solve_times=solve,
        held_controls=len(held),
        held_steps=held,
        estimates=estimates,
    )
