"""check_gradient: the adjoint gradient against central differences of the integrated cost."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ._core import Crane
from .integrate import QuadraticCost, cost_gradient, evaluate_cost

__all__ = ["GradientCheck", "check_gradient"]


@dataclass
class GradientCheck:
    """rows: (name, adjoint, finite difference, |difference|); rel_error: the norm-wise
    relative error per block, max |adjoint - fd| / max |fd| (the components differ by
    orders of magnitude); passed: every block within tol."""

    rows: list
    rel_error: dict
    tol: float

    @property
    def passed(self) -> bool:
        return all(e <= self.tol for e in self.rel_error.values())

    def __str__(self) -> str:
        lines = [f"{'component':<16} {'adjoint':>16} {'central diff.':>16} {'|diff|':>10}"]
        for name, a, f, d in self.rows:
            lines.append(f"{name:<16} {a:>16.9g} {f:>16.9g} {d:>10.2e}")
        for block, e in self.rel_error.items():
            lines.append(f"{block}: relative error {e:.2e} ({'ok' if e <= self.tol else 'FAIL'})")
        return "\n".join(lines)


def check_gradient(
    crane: Crane,
    x0,
    t_grid,
    U,
    cost: QuadraticCost,
    controls=None,
    states=range(8),
    params=("m_cart", "m_load", "rope_length", "c_x", "fc_y"),
    step_u: float = 1e-3,
    step_x: float = 1e-5,
    step_p: float = 1e-4,
    rtol: float = 1e-10,
    atol: float = 1e-12,
    fd_rtol: float = 1e-12,
    fd_atol: float = 1e-14,
    tol: float = 1e-6,
    method: str = "bdf",
) -> GradientCheck:
    """Compare cost_gradient (at rtol/atol) with central differences of J (at the tighter
    fd_rtol/fd_atol, so the integration noise of J stays below the step's effect).

    controls: (k, j) pairs of U entries to check (default: six spread over the horizon);
    states: indices of x0; params: names from Crane.param_names. Steps: absolute for U
    and x0, relative for parameters."""
    for name, h in (("step_u", step_u), ("step_x", step_x), ("step_p", step_p)):
        real = isinstance(h, (int, float, np.integer, np.floating)) and not isinstance(h, bool)
        if not (real and np.isfinite(h) and h > 0):
            raise ValueError(f"{name} must be a finite number > 0, got {h!r}")
    U = np.ascontiguousarray(U, dtype=float)
    N = U.shape[0]
    if controls is None:
        ks = sorted({0, N // 5, N // 2, (4 * N) // 5, N - 1})
        controls = [(k, j) for k in ks for j in (0, 1)]
    x0 = np.asarray(x0, dtype=float)
    g = cost_gradient(crane, x0, t_grid, U, cost, method=method, rtol=rtol, atol=atol)

    def J(c=crane, x=x0, u=U):
        return evaluate_cost(c, x, t_grid, u, cost, method=method, rtol=fd_rtol, atol=fd_atol)

    rows, blocks = [], {}

    def add(block, name, adj, fd):
        rows.append((name, adj, fd, abs(adj - fd)))
        diff, norm = blocks.get(block, (0.0, 0.0))
        blocks[block] = (max(diff, abs(adj - fd)), max(norm, abs(fd)))

    for k, j in controls:
        up, um = U.copy(), U.copy()
        up[k, j] += step_u
        um[k, j] -= step_u
        add("dJ_dU", f"U[{k},{j}]", g.dJ_dU[k, j], (J(u=up) - J(u=um)) / (2 * step_u))
    for i in states:
        xp, xm = x0.copy(), x0.copy()
        xp[i] += step_x
        xm[i] -= step_x
        add("dJ_dx0", f"x0[{i}]", g.dJ_dx0[i], (J(x=xp) - J(x=xm)) / (2 * step_x))
    base = crane.params.to_dict()
    for name in params:
        if name not in Crane.param_names:
            raise ValueError(f"unknown parameter '{name}'; known: {Crane.param_names}")
        h = step_p * abs(base[name]) if base[name] != 0 else step_p
        cp = Crane(**{**base, name: base[name] + h})
        cm = Crane(**{**base, name: base[name] - h})
        add("dJ_dp", name, g.dJ_dp[name], (J(c=cp) - J(c=cm)) / (2 * h))
    rel = {b: (d / n if n > 0 else d) for b, (d, n) in blocks.items()}
    return GradientCheck(rows=rows, rel_error=rel, tol=tol)
