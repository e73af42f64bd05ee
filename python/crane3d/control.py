"""python-control systems of the crane (optional extra: ``control``).

    >>> import crane3d, crane3d.control
    >>> sys = crane3d.control.linear_system(crane3d.Crane())   # at rest, u = 0
    >>> sys.output_labels
    ['x_M', 'y_M', 'beta_x', 'beta_y']

linear_system: the analytic linearisation (Crane.linearize) as a control.StateSpace with
named states, inputs and outputs; nonlinear_system: the full model (Crane.rhs) as a
control.NonlinearIOSystem for input_output_response and interconnect.

Outputs are what a crane measures: the cart positions x_M, y_M and the encoder angles
beta_x, beta_y of eq. (4) (crane3d.sensor_from_state), or any state by its name.

Coulomb friction at rest: the model smooths Coulomb friction as fc tanh(v / v_eps), so at
v = 0 its slope is fc / v_eps (500 N s/m along x on the lab crane, against the viscous
c_x = 100 N s/m): the linearisation at rest sees a far more damped cart than any motion
larger than v_eps does. linear_system says so with a CoulombSlopeWarning unless told which
one is wanted: coulomb="smoothed" (the model's own derivative) or coulomb="viscous" (the
Coulomb terms dropped, viscous friction only).
"""

from __future__ import annotations

import warnings

import control as ct
import numpy as np
from scipy.linalg import expm

from ._core import Crane, sensor_from_state, sensor_jacobian
from .names import INPUT_NAMES, SENSOR_NAMES, STATE_NAMES

__all__ = [
    "STATE_NAMES",
    "INPUT_NAMES",
    "OUTPUT_NAMES",
    "CoulombSlopeWarning",
    "linear_system",
    "nonlinear_system",
]

# beta_x, beta_y: the encoder angles of eq. (4); every state is an output too
OUTPUT_NAMES = STATE_NAMES + ("beta_x", "beta_y")
DEFAULT_OUTPUTS = SENSOR_NAMES


class CoulombSlopeWarning(UserWarning):
    """The linearisation took the slope of the smoothed Coulomb friction (fc / v_eps at
    v = 0), which changes A by more than 1 %: choose coulomb='smoothed' or 'viscous'."""


def _check_crane(crane) -> None:
    if not isinstance(crane, Crane):
        raise TypeError(f"crane must be a crane3d.Crane, got {type(crane).__name__}")


def _vector(v, size: int, name: str) -> np.ndarray:
    a = np.asarray(v, dtype=float)
    if a.shape != (size,):
        raise ValueError(f"{name} must have shape ({size},), got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must be finite, got {a.tolist()}")
    return a


def _outputs(outputs) -> tuple:
    if isinstance(outputs, str):
        outputs = (outputs,)
    outputs = tuple(outputs)
    bad = [o for o in outputs if o not in OUTPUT_NAMES]
    if bad or not outputs:
        raise ValueError(
            f"outputs must be a non-empty list of names from {list(OUTPUT_NAMES)}, "
            f"got {list(outputs)}"
        )
    return outputs


def _coulomb_free(crane: Crane) -> Crane:
    return crane.with_params(fc_x=0.0, fc_y=0.0, rotor_fc_x=0.0, rotor_fc_y=0.0)


def _sampling(dt):
    if dt is None:
        return None
    if not isinstance(dt, (int, float, np.integer, np.floating)) or isinstance(dt, bool):
        raise TypeError(f"dt must be a number of seconds or None, got {type(dt).__name__}")
    if not (np.isfinite(dt) and dt > 0):
        raise ValueError(f"dt must be finite and > 0 [s], got {dt!r}")
    return float(dt)


def linear_system(
    crane: Crane,
    x=None,
    u=None,
    outputs=DEFAULT_OUTPUTS,
    *,
    coulomb: str | None = None,
    dt: float | None = None,
    name: str = "crane",
) -> ct.StateSpace:
    """The linearisation dx' = A dx + B du, dy = C dx + D du at (x, u) as a StateSpace.

    x (8,), u (2,): the operating point, the crane at rest with u = 0 by default. A, B are
    the core's analytic Jacobians (Crane.linearize); C, D pick the outputs: any state by
    its name (STATE_NAMES) and the encoder angles beta_x, beta_y (eq. 4, their
    derivative at the operating point). The operating point (x, u, F(x, u) and the
    outputs there) is kept in the attributes x0, u0, f0, y0 of the result.

    coulomb: 'smoothed' linearises the model as it is, with the slope fc / v_eps of its
    smoothed Coulomb friction near v = 0; 'viscous' linearises it with the Coulomb terms
    removed (fc_x = fc_y = rotor_fc_x = rotor_fc_y = 0: at v = 0 that is exactly dropping
    the slope, the other entries of A are unchanged). None (the default) is 'smoothed',
    with a CoulombSlopeWarning if that slope changes A by more than 1 %.

    dt: a sampling time [s] gives the discrete-time system dx+ = A_d dx + B_d du instead,
    the zero-order hold of A, B (u held over dt): exp([[A, B], [0, 0]] dt). At an
    equilibrium that is the Jacobian of the model's step over dt; f0 is then the step's
    x+ (Crane.step, DOP853 at rtol 1e-10).
    Out-of-domain or non-finite points raise crane3d.DomainError / ValueError."""
    _check_crane(crane)
    if coulomb not in (None, "smoothed", "viscous"):
        raise ValueError(f"coulomb must be None, 'smoothed' or 'viscous', got {coulomb!r}")
    x = np.zeros(8) if x is None else _vector(x, 8, "x")
    u = np.zeros(2) if u is None else _vector(u, 2, "u")
    outputs = _outputs(outputs)
    if not isinstance(name, str):
        raise TypeError(f"name must be a string, got {type(name).__name__}")
    dt = _sampling(dt)
    model = _coulomb_free(crane) if coulomb == "viscous" else crane
    A, B = model.linearize(x, u)
    if coulomb is None:
        A_visc, _ = _coulomb_free(crane).linearize(x, u)
        dev = np.abs(A - A_visc)
        if np.any(dev > 0.01 * np.abs(A_visc)):
            p = crane.params
            warnings.warn(
                "the linearisation takes the slope of the smoothed Coulomb friction "
                f"fc tanh(v / v_eps) (fc_x / v_eps = {p.fc_x / p.v_eps:g} N s/m at v = 0): "
                f"A[4,4] = {A[4, 4]:.4g}, A[5,5] = {A[5, 5]:.4g}, against {A_visc[4, 4]:.4g}, "
                f"{A_visc[5, 5]:.4g} with viscous friction only; pass coulomb='smoothed' to "
                "keep it or coulomb='viscous' to drop it",
                CoulombSlopeWarning,
                stacklevel=2,
            )
    C = np.zeros((len(outputs), 8))
    y0 = np.zeros(len(outputs))
    beta = sensor_from_state(x[2:4])
    J_beta = None
    for r, o in enumerate(outputs):
        if o in STATE_NAMES:
            C[r, STATE_NAMES.index(o)] = 1.0
            y0[r] = x[STATE_NAMES.index(o)]
        else:
            if J_beta is None:
                J_beta = sensor_jacobian(x[2:4])
            k = 0 if o == "beta_x" else 1
            C[r, 2:4] = J_beta[k]
            y0[r] = beta[k]
    D = np.zeros((len(outputs), 2))
    timebase = {}
    if dt is None:
        f0 = model.rhs(x, u)
    else:
        # Not the step's own sensitivities: at an equilibrium the step is not refined (x
        # does not move), and its sensitivities are one Runge-Kutta step over dt.
        M = np.zeros((10, 10))
        M[:8, :8], M[:8, 8:] = A, B
        E = expm(M * dt)
        A, B = E[:8, :8], E[:8, 8:]
        f0 = model.step(x, u, dt, rtol=1e-10, atol=1e-12)
        timebase = {"dt": dt}
    sys = ct.ss(
        A,
        B,
        C,
        D,
        states=list(STATE_NAMES),
        inputs=list(INPUT_NAMES),
        outputs=list(outputs),
        name=name,
        **timebase,
    )
    sys.x0, sys.u0, sys.y0, sys.f0 = x, u, y0, f0
    return sys


def nonlinear_system(
    crane: Crane, outputs=DEFAULT_OUTPUTS, *, dt: float | None = None, name: str = "crane"
) -> ct.NonlinearIOSystem:
    """The full model x' = F(x, u) (Crane.rhs) with the outputs as in linear_system, as a
    control.NonlinearIOSystem (continuous time) for control.input_output_response and
    control.interconnect. dt: a sampling time [s] gives the discrete-time system
    x+ = Crane.step(x, u, dt) (u held over dt, DOP853 at rtol 1e-10). A state leaving the
    model's domain raises crane3d.DomainError from inside the simulation."""
    _check_crane(crane)
    outputs = _outputs(outputs)
    if not isinstance(name, str):
        raise TypeError(f"name must be a string, got {type(name).__name__}")
    state_rows = [r for r, o in enumerate(outputs) if o in STATE_NAMES]
    idx = [STATE_NAMES.index(outputs[r]) for r in state_rows]
    beta_rows = [
        (r, 0 if o == "beta_x" else 1) for r, o in enumerate(outputs) if r not in state_rows
    ]

    dt = _sampling(dt)

    def updfcn(t, x, u, params):
        if dt is None:
            return crane.rhs(x, u)
        return crane.step(x, u, dt, rtol=1e-10, atol=1e-12)

    def outfcn(t, x, u, params):
        x = np.asarray(x, dtype=float)
        y = np.empty(len(outputs))
        y[state_rows] = x[idx]
        if beta_rows:
            beta = sensor_from_state(x[2:4])
            for r, k in beta_rows:
                y[r] = beta[k]
        return y

    return ct.nlsys(
        updfcn,
        outfcn,
        states=list(STATE_NAMES),
        inputs=list(INPUT_NAMES),
        outputs=list(outputs),
        name=name,
        **({} if dt is None else {"dt": dt}),
    )
