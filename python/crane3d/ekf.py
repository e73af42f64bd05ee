"""The extended Kalman filter of the crane on its own: the state from the sensors.

The crane measures y = (x_M, y_M, beta_x, beta_y) and no velocity; a state-feedback
controller (an LQR, crane3d.control) needs all eight states. `Ekf` is the filter inside
`crane3d.MPC` (include/crane3d/control/ekf.hpp): predict on the discrete step x+ = Phi(x, u, dt)
with its sensitivities, update with the measurement Jacobian of eq. (4), Joseph form.

    >>> import crane3d
    >>> ekf = crane3d.Ekf(crane3d.Crane(), dt=0.05)
    >>> x_hat = ekf.step([0.0, 0.0, 0.0, 0.0], u_prev=[0.0, 0.0])  # (8,)
"""

from __future__ import annotations

import math
import numbers

import numpy as np

from . import _core
from ._core import Crane
from .mpc import _vec

__all__ = ["Ekf"]

_DEG = np.pi / 180.0
# The MPC's filter defaults (crane3d.MPC, crane3d::EkfOptions): the process noise per
# interval sits on the velocities, where a heavier payload or a longer rope shows; the
# sensors are 0.5 mm encoders on the cart and 0.1 deg on the rope.
PROCESS_STD = (1e-4, 1e-4, 1e-4, 1e-4, 5e-3, 5e-3, 1e-2, 1e-2)
MEASUREMENT_STD = (5e-4, 5e-4, 0.1 * _DEG, 0.1 * _DEG)
INITIAL_STD = (1e-3, 1e-3, 2e-3, 2e-3, 0.1, 0.1, 0.2, 0.2)


class Ekf:
    """Extended Kalman filter of `crane` (the filter's model) sampled every dt [s].

    Noise levels, each a scalar or a vector: process_std (8,) the standard deviation of
    the process noise per interval [state units], measurement_std (4,) that of y [m, m,
    rad, rad], initial_std (8,) at the first measurement (positions and rope angles are
    taken from it, velocities 0). The defaults are those of crane3d.MPC's filter. The
    predict step is `method` at rtol/atol (DOP853 at 1e-6 / 1e-9, as the MPC's).

    Every dt, in order: ``x_hat = ekf.step(y, u_prev)`` with u_prev the control held over
    the interval that ends at y (or `predict(u_prev)` then `update(y)`). The first update,
    and the first after the estimate left the model's domain, initialises from y; `resets`
    counts the restarts since construction or `reset()`. `predict` before the first
    update does nothing.

    Raises ControllerSettingError for a setting that cannot work (dt <= 0, a std <= 0,
    a vector of the wrong length), ValueError for a bad method or tolerance, y or u of
    the wrong shape or a non-finite u, InvalidMeasurementError for a NaN, Inf or
    out-of-range measurement (the filter is left as it was)."""

    def __init__(
        self,
        crane: Crane,
        dt: float,
        *,
        process_std=None,
        measurement_std=None,
        initial_std=None,
        method: str = "dop853",
        rtol: float = 1e-6,
        atol: float = 1e-9,
    ):
        if not isinstance(crane, Crane):
            raise TypeError(f"crane must be a crane3d.Crane, got {type(crane).__name__}")
        for name, v in (("dt", dt), ("rtol", rtol), ("atol", atol)):
            if isinstance(v, (bool, np.bool_)) or not isinstance(v, numbers.Real):
                raise TypeError(f"{name} must be a real number, got {v!r}")
        if not isinstance(method, str):
            raise TypeError(f"method must be a string, got {method!r}")
        for name, v in (("rtol", rtol), ("atol", atol)):
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be finite and > 0, got {v!r}")
        self.crane = crane
        self.__dict__["_core"] = _core.Ekf(
            crane,
            float(dt),
            _vec(process_std, 8, "process_std", PROCESS_STD),
            _vec(measurement_std, 4, "measurement_std", MEASUREMENT_STD),
            _vec(initial_std, 8, "initial_std", INITIAL_STD),
            method,
            float(rtol),
            float(atol),
        )

    @property
    def _f(self):
        try:
            return self.__dict__["_core"]
        except KeyError:
            raise TypeError(
                "Ekf object is not initialised (created by __new__ without __init__)"
            ) from None

    @staticmethod
    def _y(y) -> np.ndarray:
        a = np.asarray(y, dtype=np.float64)
        if a.shape != (4,):
            raise ValueError(f"y must have shape (4,) (x_M, y_M, beta_x, beta_y), got {a.shape}")
        return a

    @staticmethod
    def _u(u, name: str) -> np.ndarray:
        a = np.asarray(u, dtype=np.float64)
        if a.shape != (2,):
            raise ValueError(f"{name} must have shape (2,) (u_x, u_y), got {a.shape}")
        return a

    def predict(self, u) -> None:
        """x <- Phi(x, u, dt), P <- A P A' + Q, with u (2,) held over the interval."""
        self._f.predict(self._u(u, "u"))

    def update(self, y) -> np.ndarray:
        """The measurement update with y (4,) (or the initialisation); returns the estimate."""
        return self._f.update(self._y(y))

    def step(self, y, u_prev) -> np.ndarray:
        """predict(u_prev) then update(y), under one lock; returns the estimate (8,)."""
        f = self._f
        return f.step(self._y(y), self._u(u_prev, "u_prev"))

    def reset(self) -> None:
        """Forget the estimate: the next update initialises again; resets back to 0."""
        self._f.reset()

    @property
    def dt(self) -> float:
        return self._f.dt

    @property
    def state(self) -> np.ndarray:
        """The estimate x_hat (8,); zeros before the first update."""
        return self._f.state

    @property
    def covariance(self) -> np.ndarray:
        """P (8, 8), the covariance of the estimation error the filter assumes."""
        return self._f.covariance

    @property
    def initialized(self) -> bool:
        return self._f.initialized

    @property
    def resets(self) -> int:
        """Restarts from a measurement (the estimate left the model's domain)."""
        return self._f.resets

    def __repr__(self) -> str:
        f = self.__dict__.get("_core")
        if f is None:
            return "Ekf(<not initialised>)"
        if not f.initialized:
            return f"Ekf(dt={f.dt:g} s, not initialised, resets={f.resets})"
        x = f.state
        return (
            f"Ekf(dt={f.dt:g} s, x_M={x[0]:.4g} m, y_M={x[1]:.4g} m, "
            f"speed={math.hypot(x[4], x[5]):.3g} m/s, resets={f.resets})"
        )
