"""The baselines: what is done without a model. A rest-to-rest bang-coast-bang move,
unshaped or convolved with a ZV / ZVD / EI input shaper tuned to the pendulum frequency
sqrt(g / l), turned into forces by feedforward of the cart's own dynamics."""

from __future__ import annotations

import time

import numpy as np

from .._core import Crane
from .result import TransferResult, _check_request, _measure
from .settings import TransferInfeasibleError, _bounds, _check_settings

# The vibration an EI shaper tolerates at the design frequency (the usual 5%).
EI_VIBRATION = 0.05


def _shaper(kind: str | None, omega: float):
    half = np.pi / omega
    if kind is None or kind == "none":
        return np.array([1.0]), np.array([0.0])
    if kind == "zv":
        return np.array([0.5, 0.5]), np.array([0.0, half])
    if kind == "zvd":
        return np.array([0.25, 0.5, 0.25]), np.array([0.0, half, 2 * half])
    if kind == "ei":
        # extra-insensitive (Singhose, Seering and Singer 1994) for a tolerable vibration
        # V = 5%: the undamped pendulum's impulses at 0, T/2 and T
        V = EI_VIBRATION
        return np.array([(1 + V) / 4, (1 - V) / 2, (1 + V) / 4]), np.array([0.0, half, 2 * half])
    raise ValueError(f"shaper must be None, 'zv', 'zvd' or 'ei', got {kind!r}")


def _trapezoid(t: np.ndarray, dist: float, D: float, ta: float):
    """Rest-to-rest bang-coast-bang: acceleration +a on [0, ta], 0, -a on [D - ta, D]."""
    vc = dist / (D - ta)
    a = vc / ta
    acc = np.where(t < ta, a, 0.0) - np.where((t >= D - ta) & (t < D), a, 0.0)
    acc = np.where((t < 0) | (t >= D), 0.0, acc)
    vel = np.clip(t, 0, ta) * a - np.clip(t - (D - ta), 0, ta) * a
    vel = np.where(t < 0, 0.0, vel)
    return acc, vel


def baseline_transfer(
    crane: Crane,
    start=(0.0, 0.0),
    target=(1.0, 0.5),
    T: float = 5.0,
    N: int = 50,
    u_max=None,
    shaper: str | None = None,
    settle: float = 5.0,
) -> TransferResult:
    """A bang-coast-bang move (shaper=None) or its ZV / ZVD-shaped version.

    The reference is planned per axis as a rest-to-rest trapezoid lasting T minus the
    shaper's duration, convolved with the shaper's impulses (tuned to sqrt(g / l)), and
    turned into controls by feedforward through the model with the rope vertical: there
    the cart acceleration is affine in u, so u = (a_ref - X(v_ref, u=0)) / (dX/du). The
    acceleration phase is the shortest (of 2% to 50% of the move) whose controls fit the
    bound; what cannot fit is clipped (and said in .message)."""
    _check_settings(T, N, settle)
    u_max = _bounds(crane, u_max)
    start, target = _check_request(crane, start, target, T, N, u_max)
    t0 = time.perf_counter()
    p = crane.params
    omega = np.sqrt(p.g / p.rope_length)
    amps, delays = _shaper(shaper, omega)
    D = T - delays[-1]
    if D <= 0:
        raise TransferInfeasibleError(
            f"T = {T:g} s is shorter than the shaper ({delays[-1]:.3g} s)"
        )
    t_grid = np.linspace(0.0, T, N + 1)
    sub = 16
    ts = (t_grid[:-1, None] + (np.arange(sub) + 0.5)[None, :] * (T / N / sub)).ravel()
    d = target - start
    best = None
    # "bang": the shortest acceleration phase whose feedforward fits the bound
    for frac in (0.02, 0.03, 0.05, 0.075, 0.1, 0.15, 0.2, 0.3, 0.4, 0.5):
        ta = frac * D
        acc = np.zeros((ts.size, 2))
        vel = np.zeros((ts.size, 2))
        for axis in range(2):
            if d[axis] == 0:
                continue
            for A, tau in zip(amps, delays):
                a_i, v_i = _trapezoid(ts - tau, d[axis], D, ta)
                acc[:, axis] += A * a_i
                vel[:, axis] += A * v_i
        xs = np.zeros((ts.size, 8))
        xs[:, 4:6] = vel
        free = crane.rhs(xs, np.zeros(2))[:, 4:6]  # X, Y with u = 0
        gain = np.einsum("nii->ni", crane.jacobian_u(xs, np.zeros(2))[:, 4:6, :])
        u = (acc - free) / gain
        U = u.reshape(N, sub, 2).mean(axis=1)
        peak = np.max(np.abs(U) / u_max)
        if best is None or peak < best[0]:
            best = (peak, U, frac)
        if peak <= 1.0:
            break
    peak, U, frac = best
    note = f"accel. phase {frac:.2f} of the move"
    if peak > 1.0:
        U = np.clip(U, -u_max, u_max)
        note += f"; feedforward clipped to the bound (needed {peak:.2f} x u_max)"
    name = "bang-coast-bang" if shaper in (None, "none") else f"{shaper.upper()} shaped"
    return _measure(
        crane,
        name,
        start,
        target,
        t_grid,
        U,
        settle,
        wall_time=time.perf_counter() - t0,
        message=note,
    )
