"""SciPy-compatible callables: fun(t, y) and jac(t, y) for scipy.integrate.solve_ivp."""

from __future__ import annotations

from typing import Callable

import numpy as np

from ._core import Crane

__all__ = ["ivp_functions", "piecewise_constant"]


def piecewise_constant(t_grid, U) -> Callable[[float], np.ndarray]:
    """u(t) = U[k] for t_grid[k] <= t < t_grid[k + 1] (the last row holds up to t_grid[-1])."""
    t = np.asarray(t_grid, dtype=float)
    u = np.ascontiguousarray(U, dtype=float)
    if t.ndim != 1 or u.ndim != 2 or u.shape != (t.size - 1, 2) or t.size < 2:
        raise ValueError(f"need t_grid (N + 1,) and U (N, 2); got {t.shape} and {u.shape}")
    # searchsorted needs a sorted grid: a NaN or a step back would pick wrong intervals
    if not np.all(np.isfinite(t)) or not np.all(np.diff(t) > 0):
        raise ValueError("t_grid must be finite and strictly increasing")

    def control(time: float) -> np.ndarray:
        k = int(np.clip(np.searchsorted(t, time, side="right") - 1, 0, u.shape[0] - 1))
        return u[k]

    return control


def ivp_functions(crane: Crane, control) -> tuple[Callable, Callable]:
    """(fun, jac) for solve_ivp: fun(t, y) = F(y, u(t)), jac(t, y) = dF/dx(y, u(t)).

    control is a callable u(t) -> (2,), a constant (2,) (any sequence of two numbers,
    a tuple included), or a pair (t_grid, U) of a grid (N + 1,) and controls (N, 2). With
    piecewise-constant controls, integrate interval by interval (F jumps at the
    breakpoints), as crane3d.simulate does."""
    if (
        isinstance(control, tuple)
        and len(control) == 2
        and np.ndim(control[0]) == 1
        and np.ndim(control[1]) == 2
    ):
        control = piecewise_constant(*control)
    elif not callable(control):
        const = np.ascontiguousarray(control, dtype=float)
        if const.shape != (2,):
            raise ValueError(f"a constant control must have shape (2,), got {const.shape}")

        def control(_t, _c=const):
            return _c

    def fun(t, y):
        return crane.rhs(y, control(t))

    def jac(t, y):
        return crane.jacobian_x(y, control(t))

    return fun, jac
