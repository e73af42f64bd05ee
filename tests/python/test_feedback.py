"""simulate_closed_loop(feedback=...): what a state-feedback controller is handed. The
measurement default against a loop written here from Crane.step and the documented noise
draws; the true state against the plant's own trajectory; an LQR designed on the
zero-order hold of the linearisation at the target (its closed-loop eigenvalues checked
inside the unit circle) run on the true state and on the filter's estimate from noisy
sensors; the estimates against the true states; bad settings."""

import math

import numpy as np
import pytest

import crane3d
from crane3d import simulate_closed_loop
from crane3d.closed_loop import measure

ct = pytest.importorskip("control")
import crane3d.control  # noqa: E402  (needs python-control)

DT = 0.02
TARGET = np.array([0.5, 0.3, 0, 0, 0, 0, 0, 0])
NOISE = {"pos": 5e-4, "angle": math.radians(0.1)}


def _lqr(crane):
    """The discrete LQR about the target on the lab crane's zero-order hold there (the
    smoothed Coulomb slope: near the target the cart moves slower than v_eps), and the
    closed-loop matrices of that model and of the viscous slope (the moving cart's)."""
    lab = crane3d.control.linear_system(crane, x=TARGET, dt=DT, coulomb="smoothed")
    Q = np.diag([1e4, 1e4, 1e4, 1e4, 10, 10, 100, 100])
    K, _, _ = ct.dlqr(lab.A, lab.B, Q, 1e-2 * np.eye(2))
    moving = crane3d.control.linear_system(crane, x=TARGET, dt=DT, coulomb="viscous")
    return K, lab.A - lab.B @ K, moving.A - moving.B @ K


class StateFeedback:
    def __init__(self, K, u_max=30.0):
        self.K, self.u_max, self.seen = K, u_max, []

    def __call__(self, t, x):
        self.seen.append(np.array(x))
        return np.clip(-self.K @ (x - TARGET), -self.u_max, self.u_max)


def test_measurement_is_the_default_and_the_loop_is_unchanged():
    crane = crane3d.Crane()
    gain = np.array([[-40.0, 0, 60.0, 0], [0, -40.0, 0, 60.0]])

    def ctrl(t, y):
        return gain @ (y - [0.5, 0.3, 0, 0])

    x0 = np.array([0.0, 0.0, 0.02, 0.0, 0.0, 0.0, 0.0, 0.0])
    a = simulate_closed_loop(crane, x0, ctrl, DT, 1.0, measurement_noise=NOISE, seed=4)
    b = simulate_closed_loop(
        crane, x0, ctrl, DT, 1.0, measurement_noise=NOISE, seed=4, feedback="measurement"
    )
    # the loop of the docstring, written out: noise draws in the order of y
    rng = np.random.default_rng(4)
    std = np.array([5e-4, 5e-4, math.radians(0.1), math.radians(0.1)])
    x, xs = x0.copy(), [x0]
    for _ in range(50):
        y = measure(x) + std * rng.standard_normal(4)
        x = crane.step(x, ctrl(0.0, y), DT, method="dop853", rtol=1e-8, atol=1e-10)
        xs.append(x)
    for r in (a, b):
        np.testing.assert_array_equal(r.x, np.array(xs))
        assert r.estimates is None
    np.testing.assert_array_equal(a.y, b.y)


def test_state_feedback_sees_the_true_state_with_the_delay():
    crane = crane3d.Crane()
    K, _, _ = _lqr(crane)
    for d in (0, 2):
        c = StateFeedback(K)
        r = simulate_closed_loop(crane, np.zeros(8), c, DT, 0.5, delay_steps=d, feedback="state")
        seen = np.array(c.seen)
        k = np.maximum(np.arange(len(seen)) - d, 0)
        np.testing.assert_array_equal(seen, r.x[k])
        # y still logs what the encoders read
        np.testing.assert_allclose(r.y, measure(r.x[k]), rtol=0, atol=1e-15)


def test_lqr_on_the_true_state_reaches_the_target():
    crane = crane3d.Crane()
    K, Acl_rest, Acl_moving = _lqr(crane)
    # physics: the sampled linear loop is stable at both friction slopes, the steep one of
    # the smoothed Coulomb friction at v = 0 and the viscous one of the moving cart
    assert np.abs(np.linalg.eigvals(Acl_rest)).max() < 0.98
    assert np.abs(np.linalg.eigvals(Acl_moving)).max() < 1
    r = simulate_closed_loop(crane, np.zeros(8), StateFeedback(K), DT, 8.0, feedback="state")
    err = np.hypot(*(r.x[-1, :2] - TARGET[:2]))
    sway = np.degrees(np.abs(r.x[-50:, 2:4]).max())
    assert err < 1e-3 and sway < 0.05, (err, sway)
    assert np.abs(r.u).max() <= 30.0


def test_lqr_on_the_estimate_from_noisy_sensors_reaches_the_target():
    crane = crane3d.Crane()
    K, _, _ = _lqr(crane)
    r = simulate_closed_loop(
        crane,
        np.zeros(8),
        StateFeedback(K),
        DT,
        8.0,
        measurement_noise=NOISE,
        seed=7,
        feedback="estimate",
    )
    assert r.estimates.shape == (400, 8)
    err = np.hypot(*(r.x[-1, :2] - TARGET[:2]))
    sway = np.degrees(np.abs(r.x[-50:, 2:4]).max())
    assert err < 2e-3 and sway < 0.2, (err, sway)  # 0.33 mm, 0.07 deg
    # what the controller was given tracks the true state, velocities included
    e = np.abs(r.estimates[50:] - r.x[50:-1])
    assert e[:, :2].max() < 2e-3 and e[:, 4:6].max() < 0.01, e.max(axis=0)


def test_the_estimator_can_be_given_and_is_reset():
    crane = crane3d.Crane()
    K, _, _ = _lqr(crane)
    # a filter on a model that is not the plant (a 30 % heavier payload in the plant)
    plant = crane.with_params(m_load=1.3 * crane.params.m_load)
    ekf = crane3d.Ekf(crane, DT)
    ekf.update([1.0, 1.0, 0.0, 0.0])  # state from elsewhere, forgotten by the run
    kw = dict(measurement_noise=NOISE, seed=3, feedback="estimate")
    a = simulate_closed_loop(plant, np.zeros(8), StateFeedback(K), DT, 2.0, estimator=ekf, **kw)
    b = simulate_closed_loop(plant, np.zeros(8), StateFeedback(K), DT, 2.0, **kw)
    c = simulate_closed_loop(
        plant, np.zeros(8), StateFeedback(K), DT, 2.0, estimator=crane3d.Ekf(plant, DT), **kw
    )
    np.testing.assert_array_equal(b.x, c.x)  # the default is Ekf(plant, dt)
    assert not np.array_equal(a.x, b.x)
    np.testing.assert_array_equal(ekf.state, a.estimates[-1])


def test_bad_feedback_settings_are_named():
    crane = crane3d.Crane()

    def ctrl(t, y):
        return np.zeros(2)

    x0 = np.zeros(8)
    with pytest.raises(ValueError, match="feedback must be"):
        simulate_closed_loop(crane, x0, ctrl, DT, 0.1, feedback="observer")
    with pytest.raises(ValueError, match="feedback must be"):
        simulate_closed_loop(crane, x0, ctrl, DT, 0.1, feedback=None)
    with pytest.raises(ValueError, match="measurement_noise has no effect"):
        simulate_closed_loop(crane, x0, ctrl, DT, 0.1, measurement_noise=NOISE, feedback="state")
    with pytest.raises(ValueError, match="estimator is used only"):
        simulate_closed_loop(crane, x0, ctrl, DT, 0.1, estimator=crane3d.Ekf(crane, DT))
    with pytest.raises(ValueError, match="dt = 0.05"):
        simulate_closed_loop(
            crane, x0, ctrl, DT, 0.1, feedback="estimate", estimator=crane3d.Ekf(crane, 0.05)
        )
    with pytest.raises(TypeError, match="crane3d.Ekf"):
        simulate_closed_loop(crane, x0, ctrl, DT, 0.1, feedback="estimate", estimator=object())
