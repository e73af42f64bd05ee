"""An independent NumPy reference of the seed model, written from the seed's equations
(34), (18), (16)-(17) and solved without the closed form: (18) is handed to a Newton
solver in (X, Y). It shares no code with crane3d."""

from __future__ import annotations

import numpy as np
from scipy.optimize import fsolve


def friction(kind: str, v: float, c: float, fc: float, v_eps: float) -> float:
    if kind == "none":
        return 0.0
    if kind == "viscous":
        return -c * v
    return -(c * v + fc * np.tanh(v / v_eps))


def rhs(p: dict, x, u) -> np.ndarray:
    """F(x, u) for the parameters p (a Params.to_dict())."""
    x = np.asarray(x, dtype=float)
    u = np.asarray(u, dtype=float)
    sx, sy = np.sin(x[2]), np.sin(x[3])
    S = np.sqrt(sx**2 + sy**2)
    T = np.sqrt(1 - sx**2 - sy**2)
    fx = u[0] + friction(p["friction"], x[4], p["c_x"], p["fc_x"], p["v_eps"])
    fy = u[1] + friction(p["friction"], x[5], p["c_y"], p["fc_y"], p["v_eps"])
    C1 = p["m_cart"] + p["m_bridge"]
    C2 = p["m_cart"]
    if p["actuator"]:
        th = np.tanh(x[4] / p["v_eps"]), np.tanh(x[5] / p["v_eps"])
        fx += (p["gain_x"] - 1) * u[0] - p["emf_x"] * x[4] - p["rotor_fc_x"] * th[0]
        fy += (p["gain_y"] - 1) * u[1] - p["emf_y"] * x[5] - p["rotor_fc_y"] * th[1]
        C1 += p["inertia_x"]
        C2 += p["inertia_y"]
    m, g, rope = p["m_load"], p["g"], p["rope_length"]
    A1 = fx + m * g * sx * T
    A2 = fy + m * g * sy * T
    B1 = m * sx * S
    B2 = m * sy * S

    def residual(z):
        R = np.hypot(z[0], z[1])
        return [A1 + B1 * R - C1 * z[0], A2 + B2 * R - C2 * z[1]]

    (X, Y), _, _, _ = fsolve(residual, [A1 / C1, A2 / C2], xtol=1e-13, full_output=True)
    scale = abs(A1) + abs(A2) + C1 * abs(X) + C2 * abs(Y) + 1e-300
    if max(abs(r) for r in residual([X, Y])) > 1e-12 * scale:
        raise RuntimeError(f"the reference solution of (18) did not converge at x = {x}")
    R = np.hypot(X, Y)
    G = g * T + S * R
    ax = (rope * x[6] ** 2 * sx - X - sx * G) / (rope * np.cos(x[2]))  # (16)
    ay = (rope * x[7] ** 2 * sy - Y - sy * G) / (rope * np.cos(x[3]))  # (17)
    return np.array([x[4], x[5], x[6], x[7], X, Y, ax, ay])


def random_states(rng, n: int, max_angle: float = 1.0, umax: float = 30.0):
    xs, us = [], []
    while len(xs) < n:
        x = np.concatenate(
            [
                rng.uniform(-2, 2, 2),
                rng.uniform(-max_angle, max_angle, 2),
                rng.uniform(-1.5, 1.5, 2),
                rng.uniform(-4, 4, 2),
            ]
        )
        if np.sin(x[2]) ** 2 + np.sin(x[3]) ** 2 > 0.9:
            continue
        xs.append(x)
        us.append(rng.uniform(-umax, umax, 2))
    return np.array(xs), np.array(us)
