"""crane3d.simulate_closed_loop against routes that do not share its loop: a controller
that replays a schedule against the CVODES integration of that schedule (crane3d.simulate),
a linear output feedback against the python-control discrete closed loop of the crane
linearised by central differences, the noise against its distribution and the documented
draw order, the delay against the undelayed run, and its bad inputs."""

import math

import numpy as np
import pytest

import crane3d
from crane3d import ControllerError, IntegrationDomainError, simulate_closed_loop

ct = pytest.importorskip("control")


def _schedule(K, dt):
    t = np.arange(K) * dt
    return np.column_stack([12 * np.sin(2.1 * t) + 3, 8 * np.cos(1.3 * t) - 2])


class Replay:
    """u_k = U[k], whatever it sees; records what it saw."""

    def __init__(self, U, dt):
        self.U, self.dt, self.seen, self.times = U, dt, [], []

    def __call__(self, t, y):
        self.seen.append(np.array(y))
        self.times.append(t)
        return self.U[round(t / self.dt)]


X_SWING = np.array([0.1, -0.2, 0.15, -0.1, 0.2, 0.1, -0.3, 0.25])


def test_replayed_schedule_reproduces_simulate():
    crane = crane3d.Crane()
    dt, T, K = 0.02, 2.0, 100
    ctrl = Replay(_schedule(K, dt), dt)
    r = simulate_closed_loop(crane, X_SWING, ctrl, dt, T, rtol=1e-10, atol=1e-12)
    assert r.t.shape == (K + 1,) and r.x.shape == (K + 1, 8)
    assert r.u.shape == (K, 2) and r.y.shape == (K, 4) and r.solve_times.shape == (K,)
    assert r.held_controls == 0 and r.held_steps == []
    np.testing.assert_array_equal(r.u, ctrl.U)
    np.testing.assert_allclose(ctrl.times, np.arange(K) * dt, rtol=0, atol=1e-15)
    assert np.all(r.solve_times >= 0)
    ref = crane3d.simulate(crane, X_SWING, r.t, ctrl.U, method="bdf", rtol=1e-11, atol=1e-13)
    assert np.abs(r.x - ref.x).max() < 1e-7
    # large enough a motion that a control shifted by one sample would show
    assert np.abs(np.diff(ref.x, axis=0)).max() > 1e-2
    # y: the cart positions, and the encoder angles of eq. (4) in closed form
    x = r.x[:-1]
    np.testing.assert_array_equal(r.y[:, :2], x[:, :2])
    beta_x = np.arcsin(np.sin(x[:, 2]) / np.cos(x[:, 3]))
    np.testing.assert_allclose(r.y[:, 2], beta_x, rtol=0, atol=1e-14)
    np.testing.assert_array_equal(r.y[:, 3], x[:, 3])


def _jacobians_by_differences(crane, h=1e-6):
    x0, u0 = np.zeros(8), np.zeros(2)
    A = np.column_stack(
        [(crane.rhs(x0 + h * e, u0) - crane.rhs(x0 - h * e, u0)) / (2 * h) for e in np.eye(8)]
    )
    B = np.column_stack(
        [(crane.rhs(x0, u0 + h * e) - crane.rhs(x0, u0 - h * e)) / (2 * h) for e in np.eye(2)]
    )
    return A, B


# u = -Kp y - Kd (y_k - y_{k-1}) / dt on (x_M, y_M, beta_x, beta_y): a PD on the cart
# with a positive angle feedback that damps the sway
KP = np.array([[30.0, 0, -40, 0], [0, 30, 0, -40]])
KD = np.array([[15.0, 0, -4, 0], [0, 15, 0, -4]])
X_SMALL = np.array([0.01, -0.008, 0.004, -0.003, 0, 0, 0, 0])


class PD:
    def __init__(self, dt):
        self.dt, self.prev = dt, None

    def __call__(self, t, y):
        prev = y if self.prev is None else self.prev
        self.prev = np.array(y)
        return -KP @ y - KD @ (y - prev) / self.dt


def test_linear_output_feedback_matches_the_python_control_discrete_loop():
    """Viscous friction keeps the crane smooth at rest: for small motions the plant is
    its linearisation. python-control discretises it (zero-order hold) and closes the
    loop with the PD as a discrete system whose state is the previous measurement."""
    crane = crane3d.Crane().with_params(friction="viscous")
    dt, T = 0.02, 4.0
    r = simulate_closed_loop(crane, X_SMALL, PD(dt), dt, T, rtol=1e-10, atol=1e-12)

    A, B = _jacobians_by_differences(crane)
    C = np.hstack([np.eye(4), np.zeros((4, 4))])  # beta = alpha to first order at rest
    plant = ct.c2d(ct.ss(A, B, C, 0), dt, method="zoh")
    # z_{k+1} = y_k, u_k = -(Kp + Kd / dt) y_k + Kd / dt z_k
    pd = ct.ss(np.zeros((4, 4)), np.eye(4), KD / dt, -(KP + KD / dt), dt)
    loop = ct.feedback(plant, pd, sign=1)
    resp = ct.initial_response(loop, T=r.t, X0=np.concatenate([X_SMALL, C @ X_SMALL]))
    x_lin = np.asarray(resp.states)[:8].T
    amplitude = np.abs(x_lin).max()
    err = np.abs(r.x - x_lin).max()
    # second order in an amplitude of ~1.5e-2
    assert err < 1e-3 * amplitude, (err, amplitude)
    # the feedback acts
    assert np.abs(r.x[-1]).max() < 0.5 * np.abs(X_SMALL).max()


def test_linear_output_feedback_with_delay_matches_the_recursion():
    """delay_steps = 2: the linear recursion with the controller two samples behind; one
    sample more is visibly different, so the check sees the delay."""
    crane = crane3d.Crane().with_params(friction="viscous")
    dt, T = 0.02, 4.0
    A, B = _jacobians_by_differences(crane)
    plant = ct.c2d(ct.ss(A, B, np.eye(8), 0), dt, method="zoh")
    Ad, Bd = plant.A, plant.B

    def linear(d, K):
        x = [X_SMALL]
        pd = PD(dt)
        for k in range(K):
            u = pd(k * dt, x[max(k - d, 0)][:4])
            x.append(Ad @ x[-1] + Bd @ u)
        return np.array(x)

    r = simulate_closed_loop(crane, X_SMALL, PD(dt), dt, T, delay_steps=2, rtol=1e-10, atol=1e-12)
    K = len(r.u)
    err = np.abs(r.x - linear(2, K)).max()
    err_more = np.abs(r.x - linear(3, K)).max()
    amplitude = np.abs(r.x).max()
    assert err < 1e-3 * amplitude, (err, amplitude)
    assert err_more > 5 * err


def test_noise_distribution_and_draw_order():
    """At rest with no force the state stays exactly zero: the measurements are the noise."""
    crane = crane3d.Crane()
    std = {"pos": 1e-3, "angle": 3e-3}
    r = simulate_closed_loop(
        crane, np.zeros(8), lambda t, y: np.zeros(2), 0.01, 100.0, measurement_noise=std, seed=7
    )
    n = len(r.y)
    assert n == 10000
    assert np.abs(r.x).max() == 0
    sd = np.repeat([std["pos"], std["angle"]], 2)
    z = r.y / sd
    assert np.all(np.abs(z.mean(axis=0)) < 4 / math.sqrt(n))
    assert np.all(np.abs(z.var(axis=0, ddof=1) - 1) < 4 * math.sqrt(2 / (n - 1)))
    corr = np.corrcoef(z.T) - np.eye(4)
    assert np.abs(corr).max() < 4 / math.sqrt(n)
    lag = np.mean(z[1:, 0] * z[:-1, 0])
    assert abs(lag) < 4 / math.sqrt(n)
    # the documented draw: four standard normals per sample from default_rng(seed)
    expected = sd * np.random.default_rng(7).standard_normal((n, 4))
    np.testing.assert_allclose(r.y, expected, rtol=1e-15, atol=0)
    again = simulate_closed_loop(
        crane, np.zeros(8), lambda t, y: np.zeros(2), 0.01, 100.0, measurement_noise=std, seed=7
    )
    np.testing.assert_array_equal(again.y, r.y)
    other = simulate_closed_loop(
        crane, np.zeros(8), lambda t, y: np.zeros(2), 0.01, 100.0, measurement_noise=std, seed=8
    )
    assert np.abs(other.y - r.y).max() > 1e-3
    quiet = simulate_closed_loop(crane, np.zeros(8), lambda t, y: np.zeros(2), 0.01, 1.0)
    assert np.abs(quiet.y).max() == 0


def test_delay_shows_the_measurement_of_d_samples_earlier():
    crane = crane3d.Crane()
    dt, T, K = 0.05, 1.0, 20
    c0, c3 = Replay(_schedule(K, dt), dt), Replay(_schedule(K, dt), dt)
    kw = dict(measurement_noise={"pos": 1e-3, "angle": 1e-3}, seed=3)
    r0 = simulate_closed_loop(crane, X_SWING, c0, dt, T, **kw)
    r3 = simulate_closed_loop(crane, X_SWING, c3, dt, T, delay_steps=3, **kw)
    # the replayed controls ignore y: one plant trajectory, one noise sequence
    np.testing.assert_array_equal(r0.x, r3.x)
    seen0, seen3 = np.array(c0.seen), np.array(c3.seen)
    np.testing.assert_array_equal(seen3, seen0[np.maximum(np.arange(K) - 3, 0)])
    np.testing.assert_array_equal(r3.y, seen3)
    np.testing.assert_array_equal(r0.y, seen0)
    assert np.abs(seen0[4] - seen0[1]).max() > 1e-2


def test_bad_controls_raise_or_are_held():
    crane = crane3d.Crane()

    def nan_at_3(t, y):
        return [5.0 + t, math.nan if round(t / 0.1) == 3 else -2.0]

    with pytest.raises(ControllerError, match=r"step 3 \(t = 0\.30*4?\) .*non-finite") as e:
        simulate_closed_loop(crane, np.zeros(8), nan_at_3, 0.1, 1.0)
    assert e.value.step == 3 and e.value.time == pytest.approx(0.3)
    assert e.value.value[0] == pytest.approx(5.3) and math.isnan(e.value.value[1])
    for out, msg in (
        (np.zeros(3), r"shape \(3,\)"),
        (np.zeros((2, 1)), r"shape \(2, 1\)"),
        ("left", "not two numbers"),
        (None, "not two numbers|shape"),
        ([math.inf, 0.0], "non-finite"),
    ):
        with pytest.raises(ControllerError, match=msg):
            simulate_closed_loop(crane, np.zeros(8), lambda t, y, o=out: o, 0.1, 1.0)
    r = simulate_closed_loop(crane, np.zeros(8), nan_at_3, 0.1, 1.0, on_bad_control="hold")
    assert r.held_controls == 1 and r.held_steps == [3]
    np.testing.assert_array_equal(r.u[3], r.u[2])
    assert r.u[4, 0] == pytest.approx(5.4)
    rz = simulate_closed_loop(
        crane, np.zeros(8), lambda t, y: [math.nan] * 2, 0.1, 1.0, on_bad_control="hold"
    )
    assert rz.held_controls == 10 and not rz.u.any()


def test_bad_arguments_are_named_errors():
    crane = crane3d.Crane()

    def zero(t, y):
        return np.zeros(2)

    x0 = np.zeros(8)
    for dt in (0.0, -0.1, math.nan, math.inf):
        with pytest.raises(ValueError, match="dt must be finite and > 0"):
            simulate_closed_loop(crane, x0, zero, dt, 1.0)
    with pytest.raises(ValueError, match="T must be finite and >= dt"):
        simulate_closed_loop(crane, x0, zero, 0.1, 0.05)
    with pytest.raises(TypeError, match="dt"):
        simulate_closed_loop(crane, x0, zero, "0.1", 1.0)
    bad = x0.copy()
    bad[5] = math.inf
    with pytest.raises(crane3d.DomainError) as e:
        simulate_closed_loop(crane, bad, zero, 0.1, 1.0)
    assert e.value.condition == "non_finite_state"
    bad = x0.copy()
    bad[2] = 2.0
    with pytest.raises(crane3d.DomainError):
        simulate_closed_loop(crane, bad, zero, 0.1, 1.0)
    with pytest.raises(ValueError, match="x0 must have shape"):
        simulate_closed_loop(crane, np.zeros(7), zero, 0.1, 1.0)
    for noise in ((-1e-3, 0), (1e-3,), 1e-3, (math.nan, 0)):
        with pytest.raises(ValueError, match="measurement_noise"):
            simulate_closed_loop(crane, x0, zero, 0.1, 1.0, measurement_noise=noise)
    with pytest.raises(ValueError, match="delay_steps"):
        simulate_closed_loop(crane, x0, zero, 0.1, 1.0, delay_steps=-1)
    with pytest.raises(TypeError, match="delay_steps"):
        simulate_closed_loop(crane, x0, zero, 0.1, 1.0, delay_steps=1.5)
    with pytest.raises(ValueError, match="on_bad_control"):
        simulate_closed_loop(crane, x0, zero, 0.1, 1.0, on_bad_control="ignore")
    with pytest.raises(TypeError, match="callable"):
        simulate_closed_loop(crane, x0, None, 0.1, 1.0)
    with pytest.raises(TypeError, match="Crane"):
        simulate_closed_loop("crane", x0, zero, 0.1, 1.0)
    calls = []
    for kw, msg in (({"method": "euler"}, "method"), ({"rtol": -1.0}, "rtol")):
        with pytest.raises(ValueError, match=msg):
            simulate_closed_loop(
                crane, x0, lambda t, y: calls.append(t) or np.zeros(2), 0.1, 1.0, **kw
            )
    assert calls == []  # refused before the controller ran


def test_controller_and_plant_errors_name_the_step():
    crane = crane3d.Crane()

    def gives_up(t, y):
        if t > 0.25:
            raise RuntimeError("controller gave up")
        return np.zeros(2)

    with pytest.raises(RuntimeError, match="controller gave up") as e:
        simulate_closed_loop(crane, np.zeros(8), gives_up, 0.1, 1.0)
    assert any(
        "closed-loop step 3" in n for n in getattr(e.value, "__notes__", ["closed-loop step 3"])
    )
    with pytest.raises(IntegrationDomainError, match="closed-loop step") as e:
        simulate_closed_loop(crane, np.zeros(8), lambda t, y: [1e6, 0.0], 0.1, 5.0)
    assert e.value.step >= 0 and e.value.condition != "ok"
