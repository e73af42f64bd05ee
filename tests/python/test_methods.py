"""The integration back ends from Python: every method on the same problem, against BDF
at tight tolerance (an independent algorithm), with the adjoint checked against central
differences, and the errors the back ends raise."""

import numpy as np
import pytest

import crane3d

METHODS = ("bdf", "adams", "dop853", "dopri5")


@pytest.fixture(scope="module")
def transfer():
    return crane3d.transfer_scenario()


@pytest.fixture(scope="module")
def reference(transfer):
    sc = transfer
    return crane3d.cost_gradient(sc.crane, sc.x0, sc.t_grid, sc.U, sc.cost, rtol=1e-12, atol=1e-14)


@pytest.mark.parametrize("method", METHODS)
def test_every_method_agrees_with_tight_bdf(transfer, reference, method):
    sc = transfer
    g = crane3d.cost_gradient(
        sc.crane, sc.x0, sc.t_grid, sc.U, sc.cost, method=method, rtol=1e-10, atol=1e-12
    )
    assert abs(g.J - reference.J) <= 1e-8 * reference.J
    assert np.linalg.norm(g.dJ_dU - reference.dJ_dU) <= 1e-6 * np.linalg.norm(reference.dJ_dU)
    assert np.linalg.norm(g.dJ_dx0 - reference.dJ_dx0) <= 1e-6 * np.linalg.norm(reference.dJ_dx0)
    J = crane3d.evaluate_cost(sc.crane, sc.x0, sc.t_grid, sc.U, sc.cost, method=method)
    assert abs(J - reference.J) <= 1e-7 * reference.J
    r = crane3d.simulate(sc.crane, sc.x0, sc.t_grid, sc.U, t_eval=[0.0, 1.234, 5.0], method=method)
    assert r.x_eval.shape == (3, 8)
    assert np.array_equal(r.x_eval[0], sc.x0)
    np.testing.assert_allclose(r.x_eval[2], r.x[-1], atol=1e-12)
    for key in ("steps", "rhs_evals", "err_test_fails", "restarts", "stiff_steps"):
        assert key in g.stats["forward"] and key in g.stats["backward"]
    assert g.stats["forward"]["restarts"] == len(sc.U)


@pytest.mark.parametrize("method", ("dop853", "dopri5"))
def test_explicit_gradient_matches_central_differences(transfer, method):
    sc = crane3d.transfer_scenario(20, 1.0)
    chk = crane3d.check_gradient(
        sc.crane, sc.x0, sc.t_grid, sc.U, sc.cost, method=method, rtol=1e-11, atol=1e-13
    )
    assert chk.passed, str(chk)


def test_explicit_methods_are_cheaper_in_steps_on_transfer(transfer):
    # the reason they exist: a one-step method restarts for free at every control jump
    sc = transfer
    bdf = crane3d.evaluate_cost(sc.crane, sc.x0, sc.t_grid, sc.U, sc.cost)
    res = crane3d.cost_gradient(sc.crane, sc.x0, sc.t_grid, sc.U, sc.cost, method="dop853")
    res_bdf = crane3d.cost_gradient(sc.crane, sc.x0, sc.t_grid, sc.U, sc.cost)
    assert res.stats["forward"]["steps"] * 4 < res_bdf.stats["forward"]["steps"]
    assert abs(res.J - bdf) < 1e-7 * bdf


@pytest.mark.parametrize(
    "options, field",
    [
        ({"method": "rk4"}, "method"),
        ({"method": "dop853", "rtol": 0.0}, "rtol"),
        ({"method": "dopri5", "atol": -1.0}, "atol"),
        ({"method": "dop853", "max_steps": 0}, "max_steps"),
        ({"method": "dop853", "restart_factor": 2.0}, "restart_factor"),
        ({"method": "dop853", "horizontal_margin": 1.5}, "horizontal_margin"),
        ({"method": "bdf", "memory_limit": -5.0}, "memory_limit"),
    ],
)
def test_bad_options_name_the_field(transfer, options, field):
    sc = transfer
    with pytest.raises(ValueError, match=field):
        crane3d.cost_gradient(sc.crane, sc.x0, sc.t_grid, sc.U, sc.cost, **options)


def test_stiff_problem_says_so_and_names_bdf():
    sc = crane3d.transfer_scenario(10, 0.5)
    stiff = crane3d.Crane(sc.params, v_eps=1e-5)
    with pytest.raises(crane3d.SolverError, match="stiff.*bdf") as e:
        crane3d.simulate(stiff, sc.x0, sc.t_grid, sc.U, method="dop853", max_steps=3000)
    assert e.value.flag_name == "ERK_TOO_MUCH_WORK"
    r = crane3d.simulate(stiff, sc.x0, sc.t_grid, sc.U, method="bdf", max_steps=3000)
    assert np.isfinite(r.x).all()


@pytest.mark.parametrize("method", METHODS)
def test_swing_up_stops_at_the_margin(method):
    sc = crane3d.transfer_scenario(10, 0.5)
    U = sc.U.copy()
    U[:, 1] = 400.0
    with pytest.raises(crane3d.IntegrationDomainError) as e:
        crane3d.cost_gradient(sc.crane, sc.x0, sc.t_grid, U, sc.cost, method=method)
    assert e.value.condition == "rope_horizontal"
    assert "horizontal_margin" in str(e.value)


@pytest.mark.parametrize("method", ("bdf", "dop853"))
def test_memory_limit_is_a_memory_error_before_integrating(transfer, method):
    sc = transfer
    with pytest.raises(MemoryError, match="memory_limit"):
        crane3d.cost_gradient(
            sc.crane, sc.x0, sc.t_grid, sc.U, sc.cost, method=method, memory_limit=1000.0
        )
    with pytest.raises(MemoryError, match="checkpoint_steps"):
        crane3d.cost_gradient(sc.crane, sc.x0, sc.t_grid, sc.U, sc.cost, checkpoint_steps=2**62)


def test_large_n_gradient_stays_inside_its_memory_limit():
    # N = 20,000 intervals with a 6.5 MB limit (5.5 MB go to the interval starts and the
    # outputs, the whole tape would take 3 MB more): the tape is rebuilt in blocks and the
    # gradient equals the unlimited one
    sc = crane3d.transfer_scenario(20000, 5.0)
    kw = dict(method="dop853", param_gradient=False)
    full = crane3d.cost_gradient(sc.crane, sc.x0, sc.t_grid, sc.U, sc.cost, **kw)
    small = crane3d.cost_gradient(
        sc.crane, sc.x0, sc.t_grid, sc.U, sc.cost, memory_limit=6.5 * 2**20, **kw
    )
    assert small.stats["forward"]["recomputed_steps"] > 0
    assert np.array_equal(small.dJ_dU, full.dJ_dU) and small.J == full.J


# ---- the discrete step -----------------------------------------------------------------
X0 = np.array([0.1, -0.2, 0.08, -0.05, 0.3, -0.1, 0.2, 0.4])
U0 = np.array([6.0, -4.0])


@pytest.mark.parametrize("method", ("dop853", "dopri5"))
def test_step_sensitivities_match_central_differences(method):
    crane = crane3d.Crane()
    kw = dict(method=method, rtol=1e-12, atol=1e-14)
    xp, A, B, P = crane.step(X0, U0, 0.02, sensitivities=True, param_sensitivities=True, **kw)
    assert xp.shape == (8,) and A.shape == (8, 8) and B.shape == (8, 2) and P.shape == (8, 16)
    # x+ is the simulation over the same interval
    r = crane3d.simulate(crane, X0, [0.0, 0.02], U0[None, :], **kw)
    np.testing.assert_array_equal(xp, r.x[-1])
    fd_A = np.column_stack(
        [
            (crane.step(X0 + e, U0, 0.02, **kw) - crane.step(X0 - e, U0, 0.02, **kw)) / 2e-6
            for e in 1e-6 * np.eye(8)
        ]
    )
    fd_B = np.column_stack(
        [
            (crane.step(X0, U0 + e, 0.02, **kw) - crane.step(X0, U0 - e, 0.02, **kw)) / 2e-4
            for e in 1e-4 * np.eye(2)
        ]
    )
    base = crane.params.to_dict()
    h = 1e-6 * base["m_load"]
    cp, cm = (
        crane3d.Crane(**{**base, "m_load": base["m_load"] + h}),
        crane3d.Crane(**{**base, "m_load": base["m_load"] - h}),
    )
    fd_P = (cp.step(X0, U0, 0.02, **kw) - cm.step(X0, U0, 0.02, **kw)) / (2 * h)
    scale = np.abs(fd_A).max()
    assert np.abs(A - fd_A).max() < 1e-5 * scale
    assert np.abs(B - fd_B).max() < 1e-5 * np.abs(fd_B).max()
    j = crane3d.Crane.param_names.index("m_load")
    assert np.abs(P[:, j] - fd_P).max() < 1e-5 * np.abs(fd_P).max()


def test_step_batch_equals_rows_and_handles_errors():
    crane = crane3d.Crane()
    rng = np.random.default_rng(3)
    X = X0 + 0.05 * rng.standard_normal((70, 8))
    U = U0 + rng.standard_normal((70, 2))
    xp, A, B = crane.step(X, U, 0.05, sensitivities=True)
    for i in (0, 33, 69):
        xi, Ai, Bi = crane.step(X[i], U[i], 0.05, sensitivities=True)
        np.testing.assert_array_equal(xp[i], xi)
        np.testing.assert_array_equal(A[i], Ai)
        np.testing.assert_array_equal(B[i], Bi)
    np.testing.assert_array_equal(crane.step(X, U0, 0.05)[5], crane.step(X[5], U0, 0.05))
    bad = X.copy()
    bad[41, 2] = 2.0
    with pytest.raises(crane3d.DomainError) as e:
        crane.step(bad, U, 0.05)
    assert e.value.row == 41
    with pytest.raises(ValueError, match="dt"):
        crane.step(X0, U0, 0.0)
    with pytest.raises(ValueError, match="u has 3 rows"):
        crane.step(X, np.zeros((3, 2)), 0.05)
    # BDF's CVODES forward sensitivities against DOP853's forward mode, tight tolerances
    tight = {"rtol": 1e-12, "atol": 1e-14}
    got = crane.step(X0, U0, 0.05, param_sensitivities=True, method="bdf", **tight)
    ref = crane.step(X0, U0, 0.05, param_sensitivities=True, **tight)
    for g, r in zip(got, ref):
        np.testing.assert_allclose(g, r, rtol=0, atol=1e-7 * np.abs(r).max())
    np.testing.assert_allclose(
        crane.step(X0, U0, 0.05, method="bdf", rtol=1e-12, atol=1e-14),
        crane.step(X0, U0, 0.05, rtol=1e-12, atol=1e-14),
        atol=1e-9,
    )


def test_stepper_is_step_with_the_options_fixed():
    crane = crane3d.Crane()
    rng = np.random.default_rng(5)
    X = X0 + 0.05 * rng.standard_normal((40, 8))
    U = U0 + rng.standard_normal((40, 2))
    opts = {"method": "dopri5", "rtol": 1e-7, "atol": 1e-9}
    plain = crane.stepper(0.03, **opts)
    assert (plain.dt, plain.method, plain.rtol, plain.atol) == (0.03, "dopri5", 1e-7, 1e-9)
    assert not plain.sensitivities and "dopri5" in repr(plain)
    np.testing.assert_array_equal(plain(X0, U0), crane.step(X0, U0, 0.03, **opts))
    np.testing.assert_array_equal(plain(X, U), crane.step(X, U, 0.03, **opts))
    sens = crane.stepper(0.03, param_sensitivities=True, **opts)
    assert sens.param_sensitivities
    for got, ref in zip(sens(X, U0), crane.step(X, U0, 0.03, param_sensitivities=True, **opts)):
        np.testing.assert_array_equal(got, ref)
    # bad settings fail when the stepper is made, bad inputs when it is called
    for kw, what in (({"method": "rk4"}, "method"), ({"rtol": 0.0}, "rtol")):
        with pytest.raises(ValueError, match=what):
            crane.stepper(0.03, **kw)
    for dt in (0.0, -1.0, float("nan")):
        with pytest.raises(ValueError, match="dt"):
            crane.stepper(dt)
    bad = X.copy()
    bad[7, 3] = 2.0
    with pytest.raises(crane3d.DomainError) as e:
        plain(bad, U)
    assert e.value.row == 7
    with pytest.raises(ValueError, match="u has 3 rows"):
        plain(X, np.zeros((3, 2)))
    with pytest.raises(TypeError, match="not initialised"):
        crane3d._core.Stepper.__new__(crane3d._core.Stepper)(X0, U0)


def test_a_stepper_shared_by_threads_steps_each_call_on_its_own():
    # a stepper keeps its integrator between calls; a call that finds it in use by another
    # thread (the GIL released) steps with a copy: every thread gets Crane.step's numbers
    from concurrent.futures import ThreadPoolExecutor

    crane = crane3d.Crane()
    rng = np.random.default_rng(11)
    X = X0 + 0.05 * rng.standard_normal((64, 8))
    U = U0 + 3.0 * rng.standard_normal((64, 2))
    step = crane.stepper(0.02, sensitivities=True, rtol=1e-7, atol=1e-9)
    ref = [crane.step(x, u, 0.02, sensitivities=True, rtol=1e-7, atol=1e-9) for x, u in zip(X, U)]

    def run(i):
        return [step(X[j], U[j]) for j in range(i % 4, 64, 4)], i % 4

    with ThreadPoolExecutor(4) as pool:
        for got, first in pool.map(run, range(16)):
            for k, j in enumerate(range(first, 64, 4)):
                for a, b in zip(got[k], ref[j]):
                    np.testing.assert_array_equal(a, b)
    # and a batch through the stepper splits over threads with a copy for each
    for a, b in zip(step(X, U), crane.step(X, U, 0.02, sensitivities=True, rtol=1e-7, atol=1e-9)):
        np.testing.assert_array_equal(a, b)
