"""crane3d.MPC: first-order optimality of its solve against central differences of a cost
written here on BDF trajectories (crane3d.simulate), the filter's velocities on a
noise-free plant, exact bounds, the closed loop reaching the target, bad input, and the
README example in its short form."""

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import crane3d

ROOT = Path(__file__).resolve().parents[2]
Q = np.array([100, 100, 10, 10, 1, 1, 0.1, 0.1])  # not the defaults: passed explicitly
R = np.array([1e-4, 1e-4])


def independent_cost(crane, mpc, x0, xr, U, dt, a_max, w):
    """The MPC objective from a BDF trajectory of the piecewise-constant U."""
    N = len(U)
    tr = crane3d.simulate(crane, x0, np.arange(N + 1) * dt, U, method="bdf", rtol=1e-12, atol=1e-13)
    s2 = np.sin(a_max) ** 2
    e = (np.sin(tr.x[:, 2]) ** 2 + np.sin(tr.x[:, 3]) ** 2 - s2) / s2
    pen = w * np.where(e > 0, e, 0.0) ** 2
    d = tr.x - xr
    J = np.sum(d[:N] ** 2 * Q) + np.sum(U**2 * R) + pen.sum()
    return J + d[N] @ mpc.terminal_weight @ d[N]


def test_solution_satisfies_box_kkt_conditions():
    crane = crane3d.Crane()
    dt, N, a_max, w = 0.05, 8, np.radians(1.5), 1e3
    u_min, u_max = np.array([-10.0, -20.0]), np.array([10.0, 6.0])
    mpc = crane3d.MPC(
        crane, dt, N, target=(0.3, -0.25), u_max=u_max, u_min=u_min, max_iterations=300,
        max_rollouts=3000, tolerance=1e-14, rtol=1e-11, atol=1e-13,
        max_rope_angle_deg=np.degrees(a_max), rope_angle_weight=w, q=Q, r=R,
    )  # fmt: skip
    x0 = np.array([0, 0, 0.01, 0, 0, 0.05, 0, 0])
    xr = np.zeros(8)
    xr[:2] = (0.3, -0.25)
    mpc.solve_from_state(0.0, x0)
    assert mpc.stats.converged[-1]
    U = mpc.plan
    J = independent_cost(crane, mpc, x0, xr, U, dt, a_max, w)
    assert mpc.stats.cost[-1] == pytest.approx(J, rel=1e-8)
    h = 1e-3  # J is nearly quadratic in U: the truncation error is far below the noise

    def grad(V):
        g = np.empty_like(V)
        for k in range(N):
            for j in range(2):
                Vp, Vm = V.copy(), V.copy()
                Vp[k, j] += h
                Vm[k, j] -= h
                g[k, j] = (
                    independent_cost(crane, mpc, x0, xr, Vp, dt, a_max, w)
                    - independent_cost(crane, mpc, x0, xr, Vm, dt, a_max, w)
                ) / (2 * h)
        return g

    g = grad(U)
    scale = np.abs(grad(np.zeros_like(U))).max()
    assert scale > 1e-2
    at_max, at_min = U == u_max, U == u_min
    free = ~(at_max | at_min)
    assert at_max.sum() + at_min.sum() >= 2 and free.sum() >= 2  # both kinds exercised
    assert np.all(U <= u_max) and np.all(U >= u_min)
    assert np.all(g[at_max] <= 1e-3 * scale)
    assert np.all(g[at_min] >= -1e-3 * scale)
    assert np.abs(g[free]).max() <= 1e-3 * scale


def run_loop(plant, mpc, T, noise=None):
    return crane3d.simulate_closed_loop(
        plant, np.zeros(8), mpc, mpc.dt, T, measurement_noise=noise, seed=3
    )


def test_filter_infers_the_velocities_mid_move():
    crane = crane3d.Crane()
    mpc = crane3d.MPC(crane, 0.05, 25, target=(1.0, 0.5), u_max=30.0)
    r = run_loop(crane, mpc, 1.0)
    x_at_last_call = r.x[-2]
    assert np.abs(x_at_last_call[4:6]).max() > 0.1  # moving fast
    err = np.abs(mpc.estimate - x_at_last_call)
    assert err[:4].max() < 1e-4
    assert err[4:6].max() < 2e-3
    assert err[6:].max() < 1e-2


def test_bounds_hold_exactly_and_the_loop_reaches_the_target():
    crane = crane3d.Crane()
    u_min, u_max = np.array([-20.0, -25.0]), np.array([25.0, 15.0])
    mpc = crane3d.MPC(crane, 0.05, 25, target=(-0.6, 0.4), u_max=u_max, u_min=u_min)
    r = run_loop(crane, mpc, 8.0)
    assert np.all(r.u >= u_min) and np.all(r.u <= u_max)
    assert np.any(r.u == u_max) and np.any(r.u == u_min)  # the bounds were active
    err = np.hypot(r.x[:, 0] + 0.6, r.x[:, 1] - 0.4)
    assert err[-1] < 0.01
    st = mpc.stats
    assert st.solve_time.shape == (160,) and not st.fallback.any()
    assert np.all(st.iterations >= 1)
    mpc.reset()
    assert mpc.stats.t.shape == (0,)


def test_bad_settings_and_measurements():
    crane = crane3d.Crane()
    for kw, field in [
        ({"dt": 0.0}, "dt"),
        ({"dt": -0.05}, "dt"),
        ({"horizon": 0}, "horizon"),
        ({"u_max": [5.0, 4.0], "u_min": [0.0, 4.5]}, "u_min[1]"),
        ({"u_max": [np.nan, 1.0], "u_min": [-1.0, -1.0]}, "u_max[0]"),
        ({"r": [0.0, 1.0]}, "r[0]"),
        ({"max_iterations": 0}, "max_iterations"),
    ]:
        with pytest.raises(crane3d.ControllerSettingError) as e:
            crane3d.MPC(crane, **{"dt": 0.05, "horizon": 10, **kw})
        assert e.value.field == field
    with pytest.raises(crane3d.ControllerSettingError):
        crane3d.MPC(crane, 0.05, 10, target=[1.0, 2.0, 3.0])
    with pytest.raises(TypeError):
        crane3d.MPC("crane", 0.05, 10)
    with pytest.raises(TypeError):
        crane3d.MPC(crane, 0.05, 2.5)
    mpc = crane3d.MPC(crane, 0.05, 10, target=(0.5, 0.0))
    with pytest.raises(crane3d.InvalidMeasurementError) as e:
        mpc(0.0, [0.0, np.nan, 0.0, 0.0])
    assert e.value.index == 1 and np.isnan(e.value.value)
    with pytest.raises(crane3d.InvalidMeasurementError) as e:
        mpc(0.0, [0.0, 0.0, 2.0, 0.0])
    assert e.value.index == 2 and e.value.value == 2.0
    with pytest.raises(ValueError):
        mpc(0.0, [0.0, 0.0, 0.0])
    assert len(mpc.stats.t) == 0  # nothing was solved


def test_a_solve_that_leaves_the_domain_falls_back_to_the_shifted_plan():
    crane = crane3d.Crane()
    mpc = crane3d.MPC(crane, 0.05, 10, target=(0.5, 0.0))
    mpc.solve_from_state(0.0, np.zeros(8))
    plan = mpc.plan.copy()
    u = mpc.solve_from_state(0.05, [0, 0, 1.5, 0, 0, 0, 40.0, 0])  # flung over the top
    st = mpc.stats
    assert st.fallback[-1] and st.failed_trials[-1] >= 1 and np.isnan(st.cost[-1])
    np.testing.assert_array_equal(u, plan[1])


def test_example_runs_short():
    out = subprocess.run(
        [sys.executable, str(ROOT / "examples" / "mpc_transfer.py"), "--quick"],
        capture_output=True, text=True, check=True, cwd=ROOT,
    ).stdout  # fmt: skip
    assert "| MPC (N = 25" in out and "| LQR" in out
    assert "0 fallbacks" in out


def test_tracking_a_planned_transfer_follows_the_plan():
    """The reference of optimize_transfer, tracked on its own crane: the loop stays near the
    plan's trajectory (resampled here independently, by BDF) and ends at rest on target."""
    crane = crane3d.Crane()
    plan = crane3d.optimize_transfer(crane, (0, 0), (0.6, 0.3), T=4.0, N=40, u_max=30.0)
    mpc = crane3d.MPC(crane, 0.05, 25, target=(0.6, 0.3), reference=plan)
    r = run_loop(crane, mpc, 6.0)
    t = r.t[r.t <= 4.0]
    ref = crane3d.simulate(crane, np.zeros(8), plan.t_grid, plan.U, t_eval=t, method="bdf")
    dev = np.hypot(*(r.x[: len(t), :2] - ref.x_eval[:, :2]).T)
    assert dev.max() < 0.02  # metres off the planned path
    assert np.hypot(r.x[-1, 0] - 0.6, r.x[-1, 1] - 0.3) < 0.005
    with pytest.raises(crane3d.ControllerSettingError):
        mpc.set_reference(np.zeros((5, 7)))
    with pytest.raises(crane3d.ControllerSettingError):
        mpc.set_reference(np.zeros((5, 8)), np.zeros((4, 2)))


def test_an_uninitialised_core_controller_is_a_type_error_not_a_crash():
    from crane3d import _core

    bare = _core.Mpc.__new__(_core.Mpc)
    for call in (
        bare.reset,
        lambda: bare(0.0, np.zeros(4)),
        lambda: bare.plan,
        bare.history,
        lambda: bare.calls,
    ):
        with pytest.raises(TypeError, match="not initialised"):
            call()


def test_the_history_keeps_the_latest_calls_and_does_not_grow():
    mpc = crane3d.MPC(crane3d.Crane(), horizon=4, target=(0.1, 0.0), history_capacity=5)
    for k in range(12):
        mpc.solve_from_state(0.05 * k, np.zeros(8))
    st = mpc.stats
    assert len(st.t) == 5
    np.testing.assert_array_equal(st.t, 0.05 * np.arange(7, 12))  # oldest first
    assert "calls=12" in repr(mpc)
    mpc.reset()
    assert len(mpc.stats.t) == 0


def test_settings_out_of_range_are_named_errors():
    crane = crane3d.Crane()
    err = crane3d.ControllerSettingError
    with pytest.raises(err, match="horizon must be in"):
        crane3d.MPC(crane, horizon=2**31)
    with pytest.raises(err, match="history_capacity"):
        crane3d.MPC(crane, history_capacity=-1)
    # a negative bound without u_min: the error is about u_max, the argument given
    with pytest.raises(err, match="u_max must be > 0"):
        crane3d.MPC(crane, u_max=-30.0)


def test_absurd_magnitudes_are_rejected_not_turned_into_nan_costs():
    crane = crane3d.Crane()
    with pytest.raises(crane3d.ControllerSettingError, match="target"):
        crane3d.MPC(crane, target=(1e300, 0.5))
    mpc = crane3d.MPC(crane, horizon=5, target=(0.5, 0.0))
    with pytest.raises(crane3d.InvalidMeasurementError, match="1e6 m"):
        mpc(0.0, [1e300, 0.0, 0.0, 0.0])
    with pytest.raises(crane3d.ControllerSettingError, match="x0"):
        mpc.solve_from_state(0.0, [1e300, 0, 0, 0, 0, 0, 0, 0])
    assert len(mpc.stats.t) == 0  # nothing was solved
    # the controller still works after the refusals
    u = mpc(0.0, [0.0, 0.0, 0.0, 0.0])
    assert np.all(np.isfinite(u))
    r = repr(mpc)
    assert r.startswith("MPC(dt=0.05 s, horizon=5, target=(0.5, 0) m") and len(r) < 200


def test_settings_refused_in_python_carry_field_and_value_as_the_core_does():
    crane = crane3d.Crane()
    for kw, field, value in [
        ({"horizon": 2**31}, "horizon", 2**31),
        ({"history_capacity": -1}, "history_capacity", -1),
        ({"u_max": [30.0, -1.0]}, "u_max[1]", -1.0),
    ]:
        with pytest.raises(crane3d.ControllerSettingError) as e:
            crane3d.MPC(crane, **kw)
        assert (e.value.field, e.value.value) == (field, value)
