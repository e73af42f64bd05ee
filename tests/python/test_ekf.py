"""crane3d.Ekf against routes that do not share its code: the velocities it infers from
positions and angles alone against the CVODES integration of the same controls
(crane3d.simulate, BDF), its covariance against the errors it actually makes on a plant
whose noise is the one the filter assumes (the normalised estimation error squared, a
chi-square variable), its defaults against the filter inside crane3d.MPC, and its bad
inputs."""

import threading

import numpy as np
import pytest
from scipy import stats

import crane3d
from crane3d import ControllerSettingError, InvalidMeasurementError, _core
from crane3d.closed_loop import measure

X_MOVING = np.array([0.1, -0.2, 0.05, -0.04, 0.3, -0.2, -0.15, 0.1])  # mid-move, swinging


def _controls(K, dt):
    t = np.arange(K) * dt
    return np.column_stack([10 * np.sin(1.7 * t) + 2, 6 * np.cos(2.3 * t) - 1])


def test_noise_free_velocities_converge_to_the_true_ones():
    crane = crane3d.Crane()
    dt, K = 0.02, 150
    U = _controls(K, dt)
    t_grid = np.arange(K + 1) * dt
    ref = crane3d.simulate(
        crane, X_MOVING, t_grid, U, t_eval=t_grid, method="bdf", rtol=1e-10, atol=1e-12
    )
    X = ref.x_eval
    ekf = crane3d.Ekf(crane, dt)
    assert not ekf.initialized
    err = []
    for k in range(K + 1):
        x_hat = ekf.step(measure(X[k]), U[k - 1] if k else np.zeros(2))
        err.append(np.abs(x_hat - X[k]))
    err = np.array(err)
    assert ekf.initialized and ekf.resets == 0
    # at the first measurement the filter knows no velocity: its error is the true one
    np.testing.assert_allclose(err[0, 4:], np.abs(X_MOVING[4:]), rtol=0, atol=1e-12)
    # after a second (50 samples, seven periods of the friction modes, a quarter of the
    # pendulum's) the velocities are found to a few mm/s, then to well under one
    assert err[50:, 4:6].max() < 5e-3 and err[50:, 6:].max() < 5e-3
    assert err[-50:, 4:6].max() < 5e-4 and err[-50:, 6:].max() < 5e-4
    assert err[-50:, :4].max() < 1e-4
    # the filter's own velocity spread has shrunk from its start (0.1 m/s, 0.2 rad/s)
    # to near its floor, the process noise of one interval (5e-3 m/s, 1e-2 rad/s)
    sd = np.sqrt(np.diag(ekf.covariance))
    assert np.all(sd[4:] < 3 * np.array([5e-3, 5e-3, 1e-2, 1e-2]))


def test_estimation_error_is_consistent_with_the_covariance():
    """A plant with exactly the noise the filter assumes (process noise per interval on
    the step, Gaussian sensor noise, the initial spread): the normalised estimation error
    squared e' P^-1 e averaged over M independent runs is chi2(8 M) / M at every sample
    (Bar-Shalom's NEES test)."""
    crane = crane3d.Crane()
    dt, K, M, burn = 0.02, 120, 30, 20
    q = np.array([1e-4, 1e-4, 1e-4, 1e-4, 5e-3, 5e-3, 1e-2, 1e-2])
    r = np.array([5e-4, 5e-4, np.radians(0.1), np.radians(0.1)])
    U = _controls(K, dt)
    rng = np.random.default_rng(20240611)
    nees = np.zeros((M, K + 1))
    for m in range(M):
        x = np.zeros(8)
        x[:2] = rng.uniform(-0.5, 0.5, 2)
        x[4:] = rng.standard_normal(4) * np.array([0.1, 0.1, 0.2, 0.2])  # initial_std
        ekf = crane3d.Ekf(crane, dt, process_std=q, measurement_std=r)
        for k in range(K + 1):
            y = measure(x) + r * rng.standard_normal(4)
            x_hat = ekf.step(y, U[k - 1] if k else np.zeros(2))
            e = x_hat - x
            nees[m, k] = e @ np.linalg.solve(ekf.covariance, e)
            if k < K:
                x = crane.step(x, U[k], dt, method="dop853", rtol=1e-10, atol=1e-12)
                x = x + q * rng.standard_normal(8)
        assert ekf.resets == 0
    mean_k = nees[:, burn:].mean(axis=0)
    lo, hi = stats.chi2.ppf([0.005, 0.995], 8 * M) / M  # 99 % band: 6.2 .. 10.0; measured mean 8.07
    inside = np.mean((mean_k > lo) & (mean_k < hi))
    assert inside > 0.9, (inside, mean_k.min(), mean_k.max())
    # the grand mean averages the per-sample values: its spread is at most theirs
    assert lo < mean_k.mean() < hi, mean_k.mean()


def test_defaults_are_those_of_the_mpc_filter():
    """Fed the same measurements and the controls the MPC applied, the filter with its
    defaults gives the MPC's estimate."""
    crane = crane3d.Crane()
    mpc = crane3d.MPC(crane, dt=0.05, horizon=5, target=(0.3, 0.1))
    ekf = crane3d.Ekf(crane, 0.05)
    x, u = X_MOVING.copy(), np.zeros(2)
    for k in range(20):
        y = measure(x)
        x_hat = ekf.step(y, u)
        u = mpc(0.05 * k, y)
        np.testing.assert_array_equal(x_hat, mpc.estimate)
        np.testing.assert_array_equal(ekf.covariance, mpc.covariance)
        x = crane.step(x, u, 0.05)


def test_predict_then_update_is_step():
    crane = crane3d.Crane()
    a, b = crane3d.Ekf(crane, 0.02), crane3d.Ekf(crane, 0.02)
    x = X_MOVING.copy()
    U = _controls(10, 0.02)
    b.predict(U[0])  # before the first update: nothing to predict
    assert not b.initialized
    for k in range(10):
        y = measure(x)
        xa = a.step(y, U[k - 1] if k else np.zeros(2))
        if k:
            b.predict(U[k - 1])
        xb = b.update(y)
        np.testing.assert_array_equal(xa, xb)
        np.testing.assert_array_equal(b.state, xb)
        x = crane.step(x, U[k], 0.02)


def test_reset_and_restarts():
    crane = crane3d.Crane()
    ekf = crane3d.Ekf(crane, 0.5)
    ekf.update([0.0, 0.0, 0.0, 0.0])
    # 1e5 N for half a second throws the rope over the horizontal: the predict fails and
    # the filter restarts from the next measurement
    ekf.predict([1e5, 0.0])
    assert not ekf.initialized and ekf.resets == 1
    x_hat = ekf.update([0.2, 0.1, 0.01, 0.0])
    assert ekf.initialized and ekf.resets == 1
    np.testing.assert_allclose(x_hat[:2], [0.2, 0.1])
    np.testing.assert_array_equal(x_hat[4:], 0.0)
    ekf.reset()
    assert not ekf.initialized and ekf.resets == 0
    np.testing.assert_array_equal(ekf.state, np.zeros(8))
    np.testing.assert_allclose(
        np.diag(ekf.covariance), np.square([1e-3, 1e-3, 2e-3, 2e-3, 0.1, 0.1, 0.2, 0.2])
    )


def test_bad_measurements_are_named_and_change_nothing():
    ekf = crane3d.Ekf(crane3d.Crane(), 0.02)
    ekf.update([0.1, 0.2, 0.01, -0.01])
    x0, P0 = ekf.state.copy(), ekf.covariance.copy()
    for y, index in (
        ([np.nan, 0.2, 0.0, 0.0], 0),
        ([0.1, np.inf, 0.0, 0.0], 1),
        ([0.1, 0.2, 1.6, 0.0], 2),  # beyond the encoder range |beta| < pi/2
        ([0.1, 0.2, 0.0, -np.pi / 2], 3),
        ([1e300, 0.2, 0.0, 0.0], 0),
    ):
        for call in (lambda y=y: ekf.update(y), lambda y=y: ekf.step(y, [1.0, 0.0])):
            with pytest.raises(InvalidMeasurementError) as e:
                call()
            assert e.value.index == index
            assert np.isnan(e.value.value) or e.value.value == y[index]
            np.testing.assert_array_equal(ekf.state, x0)
            np.testing.assert_array_equal(ekf.covariance, P0)
    with pytest.raises(ValueError, match=r"y must have shape \(4,\)"):
        ekf.update(np.zeros(3))
    with pytest.raises(ValueError, match=r"y must have shape \(4,\)"):
        ekf.step(np.zeros((1, 4)), np.zeros(2))
    with pytest.raises(ValueError, match=r"u_prev must have shape \(2,\)"):
        ekf.step(np.zeros(4), np.zeros(3))
    with pytest.raises(ValueError, match=r"u must have shape \(2,\)"):
        ekf.predict(1.0)
    for u in ([np.nan, 0.0], [0.0, 1e300]):
        with pytest.raises(ValueError, match=r"u\[\d\] = .* must be finite"):
            ekf.predict(u)
        with pytest.raises(ValueError, match=r"u_prev\[\d\] = .* must be finite"):
            ekf.step([0.1, 0.2, 0.0, 0.0], u)
    np.testing.assert_array_equal(ekf.state, x0)
    assert ekf.initialized and ekf.resets == 0


def test_bad_settings_are_named():
    crane = crane3d.Crane()
    with pytest.raises(ControllerSettingError, match="dt") as e:
        crane3d.Ekf(crane, 0.0)
    assert e.value.field == "dt"
    with pytest.raises(ControllerSettingError) as e:
        crane3d.Ekf(crane, 0.02, process_std=[1e-4] * 4 + [5e-3, -1.0, 1e-2, 1e-2])
    assert e.value.field == "process_std[5]" and e.value.value == -1.0
    with pytest.raises(ControllerSettingError, match="measurement_std"):
        crane3d.Ekf(crane, 0.02, measurement_std=[1e-3, 1e-3])
    with pytest.raises(ControllerSettingError) as e:
        crane3d.Ekf(crane, 0.02, initial_std=np.nan)
    assert e.value.field == "initial_std[0]"
    with pytest.raises(ValueError, match="method"):
        crane3d.Ekf(crane, 0.02, method="euler")
    with pytest.raises(ValueError, match="rtol"):
        crane3d.Ekf(crane, 0.02, rtol=-1.0)
    with pytest.raises(TypeError, match="dt"):
        crane3d.Ekf(crane, "0.02")
    with pytest.raises(TypeError, match="crane"):
        crane3d.Ekf(crane.params, 0.02)


def test_uninitialised_objects_are_type_errors_not_crashes():
    bare = crane3d.Ekf.__new__(crane3d.Ekf)
    core = _core.Ekf.__new__(_core.Ekf)
    for call in (
        lambda: bare.update(np.zeros(4)),
        lambda: bare.step(np.zeros(4), np.zeros(2)),
        lambda: bare.state,
        bare.reset,
        lambda: core.update(np.zeros(4)),
        lambda: core.predict(np.zeros(2)),
        lambda: core.covariance,
        lambda: core.resets,
        core.reset,
    ):
        with pytest.raises(TypeError, match="not initialised"):
            call()
    assert "not initialised" in repr(bare)


def test_repr_is_short():
    ekf = crane3d.Ekf(crane3d.Crane(), 0.02)
    assert repr(ekf) == "Ekf(dt=0.02 s, not initialised, resets=0)"
    ekf.update([0.25, -0.5, 0.0, 0.0])
    r = repr(ekf)
    assert r.startswith("Ekf(dt=0.02 s, x_M=0.25 m, y_M=-0.5 m") and len(r) < 100


def test_threads_on_one_filter_do_not_corrupt_it():
    """Calls from several threads (the GIL released inside) are serialised: the filter
    ends where one thread's sequence of the same calls would leave it."""
    crane = crane3d.Crane()
    y = measure(X_MOVING)
    shared, alone = crane3d.Ekf(crane, 0.02), crane3d.Ekf(crane, 0.02)
    shared.update(y)
    alone.update(y)
    n, threads = 25, 4

    def work():
        for _ in range(n):
            shared.predict([1.0, -1.0])

    ts = [threading.Thread(target=work) for _ in range(threads)]
    for t in ts:
        t.start()
    for t in ts:
        t.join()
    for _ in range(n * threads):
        alone.predict([1.0, -1.0])
    np.testing.assert_array_equal(shared.state, alone.state)
    np.testing.assert_array_equal(shared.covariance, alone.covariance)
