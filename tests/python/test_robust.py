"""Planning over what is not known: ensembles of cranes, the robust plan, the EI shaper,
sensitivity curves, Monte Carlo on executors, minimum time."""

import concurrent.futures

import numpy as np
import pytest

import crane3d
from crane3d import _core
from crane3d.robust import _EnsembleLSQ

ROPE = {"rope_length": (0.45, 0.55)}


def _sway_deg(x):
    """Independent of the package: the rope angle from the two angle states (eq. 4's
    geometry), as tests/python/test_transfer.py checks the measured sway."""
    return np.degrees(np.arcsin(np.sqrt(np.sin(x[:, 2]) ** 2 + np.sin(x[:, 3]) ** 2)))


def _effort(plan, weight=1e-4, u_max=30.0):
    # optimize_transfer's effort term, effort_weight * int |u / u_max|^2 dt
    return weight * np.sum(np.diff(plan.t_grid)[:, None] * (plan.U / u_max) ** 2)


def _cranes(lengths):
    return [crane3d.Crane(crane3d.Params(rope_length=v)) for v in lengths]


@pytest.fixture(scope="module")
def transfer():
    sc = crane3d.transfer_scenario(20, 2.0)
    return sc


# ---- the C++ ensembles ---------------------------------------------------------------------
def test_ensemble_cost_is_each_cranes_cost_and_gradient(transfer):
    sc = transfer
    cranes = _cranes([0.4, 0.5, 0.6])
    o = crane3d.solver_options("dop853")
    J, g, xf, fails, steps = _core.ensemble_cost(cranes, sc.x0, sc.t_grid, sc.U, sc.cost, o, True)
    assert fails == [None] * 3 and steps > 0
    for i, c in enumerate(cranes):
        # BDF and its continuous adjoint: another integrator and another adjoint
        ref = crane3d.cost_gradient(c, sc.x0, sc.t_grid, sc.U, sc.cost, rtol=1e-10, atol=1e-12)
        assert J[i] == pytest.approx(ref.J, rel=1e-6)
        assert np.allclose(g[i], ref.dJ_dU, rtol=1e-4, atol=1e-6 * np.abs(ref.dJ_dU).max())
        assert np.allclose(xf[i], ref.x[-1], atol=1e-7)
    # the cranes really differ: the test is not one crane three times
    assert np.ptp(J) > 1e-3 * np.abs(J).max()
    J2, _, _, _, _ = _core.ensemble_cost(cranes, sc.x0, sc.t_grid, sc.U, sc.cost, o, False)
    assert np.allclose(J2, J, rtol=1e-12)


def test_final_jacobian_against_central_differences_of_an_independent_integrator(transfer):
    sc = transfer
    cranes = _cranes([0.42, 0.58])
    o = crane3d.solver_options("dop853", rtol=1e-10, atol=1e-12)
    xf, jac, fails, _ = _core.ensemble_final_jacobian(cranes, sc.x0, sc.t_grid, sc.U, o)
    assert fails == [None, None] and jac.shape == (2, 8, 2 * len(sc.U))
    h = 1e-4
    for i, c in enumerate(cranes):
        ref = crane3d.simulate(c, sc.x0, sc.t_grid, sc.U, rtol=1e-11, atol=1e-13)
        assert np.allclose(xf[i], ref.x[-1], atol=1e-7)
        for col in (0, 7, 2 * len(sc.U) - 1):  # first, a middle one, the last control
            k, j = divmod(col, 2)
            up, dn = sc.U.copy(), sc.U.copy()
            up[k, j] += h
            dn[k, j] -= h
            xp = crane3d.simulate(c, sc.x0, sc.t_grid, up, rtol=1e-11, atol=1e-13).x[-1]
            xm = crane3d.simulate(c, sc.x0, sc.t_grid, dn, rtol=1e-11, atol=1e-13).x[-1]
            fd = (xp - xm) / (2 * h)
            assert np.allclose(jac[i, :, col], fd, atol=1e-6 * max(1.0, np.abs(fd).max()))


def test_forward_jacobian_agrees_with_the_discrete_adjoint(transfer):
    # the robust plan's gradient 2 r' dr/dU (forward mode, chained steps) against the
    # whole-trajectory discrete adjoint of cost_gradient: two different derivations
    sc = transfer
    cranes = _cranes([0.45, 0.55])
    xr = np.zeros(8)
    xr[:2] = (1.0, 0.5)
    Qf = np.diag(np.linspace(1.0, 3.0, 8))
    cost = crane3d.QuadraticCost(np.zeros(8), np.zeros(2), Qf, xr)
    o = crane3d.solver_options("dop853", rtol=1e-10, atol=1e-12)
    xf, jac, _, _ = _core.ensemble_final_jacobian(cranes, sc.x0, sc.t_grid, sc.U, o)
    J, g, _, _, _ = _core.ensemble_cost(cranes, sc.x0, sc.t_grid, sc.U, cost, o, True)
    for i in range(2):
        r = xf[i] - xr
        assert J[i] == pytest.approx(r @ Qf @ r, rel=1e-8)
        grad = 2 * (Qf @ r) @ jac[i]
        assert np.allclose(grad, g[i].ravel(), rtol=1e-6, atol=1e-8 * np.abs(grad).max())


def test_a_failing_crane_is_reported_and_the_others_still_run():
    # full force at the pendulum's resonance swings the short rope's load up to the
    # horizontal (the model's coordinate singularity); the long rope stays in the domain
    t = np.linspace(0.0, 6.0, 121)
    w = np.sqrt(9.81 / 0.1)
    U = np.column_stack([30 * np.sign(np.sin(w * t[:-1])), np.zeros(120)])
    cranes = _cranes([0.1, 2.0])
    o = crane3d.solver_options("dop853", max_steps=20_000)
    x, xe, fails = _core.ensemble_simulate(cranes, np.zeros(8), t, U, np.array([6.0]), o)
    assert fails[1] is None and np.all(np.isfinite(x[1]))
    assert fails[0] is not None
    message, flag, when = fails[0]
    assert flag and message and 0.0 < when <= 6.0
    assert np.all(np.isnan(x[0])) and np.all(np.isnan(xe[0]))
    # the single-crane call says the same
    with pytest.raises((crane3d.SolverError, crane3d.DomainError)):
        crane3d.simulate(cranes[0], np.zeros(8), t, U, method="dop853", max_steps=20_000)
    # and an optimiser objective turns the failure into a rejected point, not an error
    prob = _EnsembleLSQ(cranes, np.zeros(8), t, np.zeros(8), np.ones(8), np.full(2, 30.0), 1e-4, o)
    z = (U / 30.0).ravel()
    r = prob.residuals(z, penalty=1e6)
    assert np.all(np.isfinite(r)) and r @ r == pytest.approx(1e6)
    assert prob.rejected == 1 and np.all(prob.jacobian(z) == 0)
    assert np.all(np.isinf(prob.scenario_costs(z)))


def test_bad_ensembles_are_named():
    sc = crane3d.transfer_scenario(10, 1.0)
    o = crane3d.solver_options("dop853")
    with pytest.raises(ValueError, match="at least one crane"):
        _core.ensemble_simulate([], sc.x0, sc.t_grid, sc.U, np.zeros(0), o)
    with pytest.raises(TypeError):
        _core.ensemble_simulate([1.0], sc.x0, sc.t_grid, sc.U, np.zeros(0), o)
    with pytest.raises(ValueError):  # a grid that does not increase, for every crane at once
        _core.ensemble_final_jacobian(_cranes([0.5]), sc.x0, sc.t_grid[::-1], sc.U, o)


# ---- scenario sets ------------------------------------------------------------------------
def test_scenario_set_covers_the_box():
    s = crane3d.scenario_set(crane3d.Crane(), {"rope_length": (0.4, 0.6), "m_load": (0.5, 1.5)})
    assert s.names == ("rope_length", "m_load") and len(s) == 7 * 3
    corners = {(a, b) for a in (0.4, 0.6) for b in (0.5, 1.5)}
    assert corners <= {tuple(np.round(v, 12)) for v in s.values}
    assert np.isclose(s.values[:, 0], 0.5).any() and np.isclose(s.values[:, 1], 1.0).any()
    for c, v in zip(s.cranes, s.values):
        assert c.params.rope_length == v[0] and c.params.m_load == v[1]
        assert c.params.c_x == crane3d.Params().c_x  # the rest stays nominal
    g = crane3d.evaluation_grid(crane3d.Crane(), {"rope_length": (0.4, 0.6), "m_load": (0.5, 1.5)})
    assert len(g) == 25 * 9
    # finer than the scenarios, and with points between them
    assert not np.any(np.all(np.isclose(g.values[:, None, :], s.values[None]), axis=2).all(1))
    assert set(np.round(s.values[:, 0], 12)) <= set(np.round(g.values[:, 0], 12))
    assert crane3d.scenario_set(crane3d.Crane(), ROPE, samples=1).values[0, 0] == 0.5
    assert len(crane3d.scenario_set(crane3d.Crane(), ROPE, samples={"rope_length": 4})) == 4


@pytest.mark.parametrize(
    "unc, samples, match",
    [
        ({"rope_lenght": (0.4, 0.6)}, None, "unknown parameter 'rope_lenght'"),
        ({"friction": (0.4, 0.6)}, None, "unknown parameter"),
        ({"rope_length": (0.6, 0.4)}, None, "inverted"),
        ({"rope_length": (0.5, 0.5)}, None, "empty"),
        ({"rope_length": (0.4, float("nan"))}, None, "not finite"),
        ({"rope_length": 0.5}, None, "pair"),
        ({}, None, "non-empty"),
        ({"rope_length": (0.4, 0.6)}, 0, ">= 1"),
        ({"rope_length": (0.4, 0.6)}, {"m_load": 3}, "outside the set"),
        ({"rope_length": (0.4, 0.6), "m_load": (1, 2), "c_x": (90, 110)}, 11, "more than"),
        ({"rope_length": (-0.1, 0.5)}, None, r"invalid crane \(rope_length = -0.1\)"),
    ],
)
def test_bad_uncertainty_is_named(unc, samples, match):
    with pytest.raises(crane3d.UncertaintyError, match=match):
        crane3d.scenario_set(crane3d.Crane(), unc, samples)


def test_robust_plan_rejects_bad_requests_before_any_work():
    c = crane3d.Crane()
    with pytest.raises(crane3d.UncertaintyError, match="inverted"):
        crane3d.optimize_transfer(c, uncertainty={"rope_length": (0.6, 0.4)})
    with pytest.raises(ValueError, match="objective"):
        crane3d.optimize_transfer(c, uncertainty=ROPE, objective="median")
    with pytest.raises(ValueError, match="samples applies"):
        crane3d.optimize_transfer(c, samples=3)


# ---- shapers ---------------------------------------------------------------------------------
def _vibration(amps, delays, w):
    # residual vibration of an impulse sequence on an undamped oscillator of frequency w
    return abs(np.sum(amps * np.exp(1j * w * delays)))


def test_ei_shaper_has_its_tolerance_at_the_design_frequency():
    from crane3d.transfer import EI_VIBRATION, _shaper

    w = np.sqrt(9.81 / 0.5)
    for kind, at_design in (("zv", 0.0), ("zvd", 0.0), ("ei", EI_VIBRATION)):
        amps, delays = _shaper(kind, w)
        assert amps.sum() == pytest.approx(1.0)
        assert _vibration(amps, delays, w) == pytest.approx(at_design, abs=1e-12)
    # EI: vibration below its tolerance over a wider band than ZVD's (its purpose)
    band = w * np.linspace(0.75, 1.25, 201)
    ei = np.array([_vibration(*_shaper("ei", w), v) for v in band])
    zvd = np.array([_vibration(*_shaper("zvd", w), v) for v in band])
    assert np.mean(ei <= 0.05 + 1e-12) > np.mean(zvd <= 0.05)
    assert ei.max() <= 0.16


def test_shaped_moves_on_the_nominal_crane():
    c = crane3d.Crane()
    plain = crane3d.baseline_transfer(c, T=6.0, N=60)
    ei = crane3d.baseline_transfer(c, T=6.0, N=60, shaper="ei")
    assert ei.method == "EI shaped"
    assert ei.residual_sway < 0.5 * plain.residual_sway
    assert ei.final_error < 0.01
    with pytest.raises(ValueError, match="'ei'"):
        crane3d.baseline_transfer(c, shaper="zvdd")


# ---- the robust plan ---------------------------------------------------------------------------
@pytest.fixture(scope="module")
def plans():
    c = crane3d.Crane()
    kw = dict(T=5.0, N=40, u_max=30.0, settle=3.0)
    nominal = crane3d.optimize_transfer(c, **kw)
    robust = crane3d.optimize_transfer(c, uncertainty=ROPE, samples=3, **kw)
    worst = crane3d.optimize_transfer(c, uncertainty=ROPE, samples=3, objective="worst", **kw)
    return c, nominal, robust, worst


def test_robust_plan_is_robust_where_the_nominal_one_is_not(plans):
    c, nominal, robust, worst = plans
    grid = crane3d.evaluation_grid(c, ROPE, samples=3)
    rn = crane3d.evaluate_plan(nominal, c, grid, settle=3.0)
    rr = crane3d.evaluate_plan(robust, c, grid, settle=3.0)
    assert rr.failed == [] and len(rr.residual_sway) == 9
    # the nominal optimum is fragile off its model; the robust one holds over the band
    assert rn.worst_sway > 3 * rr.worst_sway
    assert rr.worst_sway < 0.3 and rr.worst_error < 2e-3
    assert np.all(np.abs(robust.U) <= 30.0 + 1e-12)
    assert robust.method == "robust (mean)" and robust.scenarios is not None
    assert robust.scenario_J.shape == (3,)
    assert robust.J == pytest.approx(robust.scenario_J.mean() + _effort(robust))
    assert robust.J < robust.J_initial and robust.rejected_trials == 0
    # measured on the nominal crane, by the same route as every other plan
    assert robust.params == c.params.to_dict()
    assert robust.residual_sway == pytest.approx(_sway_deg(robust.settle.x_eval).max())


def test_worst_case_objective_lowers_the_largest_scenario_cost(plans):
    _, _, robust, worst = plans
    assert worst.method == "robust (worst)"
    assert worst.scenario_J.max() <= robust.scenario_J.max() + 1e-9
    assert worst.J == pytest.approx(worst.scenario_J.max() + _effort(worst))


def test_robust_plan_is_a_minimum_of_the_mean_cost(plans):
    # first-order check by an independent route: the mean of the scenarios' terminal cost
    # from BDF simulations does not fall along random feasible directions
    c, _, robust, _ = plans
    scale = np.array([1e-3] * 6 + [5e-3] * 2)
    xr = np.zeros(8)
    xr[:2] = (1.0, 0.5)

    def mean_cost(U):
        J = 0.0
        for cr in robust.scenarios.cranes:
            x = crane3d.simulate(cr, np.zeros(8), robust.t_grid, U, rtol=1e-10, atol=1e-12).x
            J += np.sum(((x[-1] - xr) / scale) ** 2)
        dt = np.diff(robust.t_grid)[:, None]
        return J / len(robust.scenarios) + 1e-4 * np.sum(dt * (U / 30.0) ** 2)

    base = mean_cost(robust.U)
    rng = np.random.default_rng(3)
    for _ in range(3):
        d = rng.normal(size=robust.U.shape)
        trial = np.clip(robust.U + 0.05 * d, -30.0, 30.0)
        assert mean_cost(trial) >= base * (1 - 1e-3)


def test_initial_controls_that_fail_are_a_named_error():
    t = np.linspace(0.0, 6.0, 121)
    w = np.sqrt(9.81 / 0.1)
    U = np.column_stack([30 * np.sign(np.sin(w * t[:-1])), np.zeros(120)])
    with pytest.raises(crane3d.TransferInfeasibleError, match="initial controls fail"):
        crane3d.optimize_transfer(
            crane3d.Crane(crane3d.Params(rope_length=0.1)),
            target=(0.2, 0.0),
            T=6.0,
            N=120,
            initial=U,
            uncertainty={"rope_length": (0.1, 0.12)},
            samples=2,
        )


# ---- sensitivity curves and Monte Carlo ----------------------------------------------------------
@pytest.fixture(scope="module")
def zv():
    return crane3d.baseline_transfer(crane3d.Crane(), T=5.0, N=50, shaper="zv", settle=3.0)


def test_sensitivity_curve_of_a_zv_move(zv):
    values = np.linspace(0.4, 0.6, 9)
    curve = crane3d.sensitivity_curve({"ZV": zv}, "rope_length", values, settle=3.0)
    s = curve.residual_sway["ZV"]
    assert s.shape == (9,) and np.all(np.isfinite(s))
    # least sway near the rope the shaper is tuned to, more either side
    assert abs(values[np.argmin(s)] - 0.5) <= 0.05 + 1e-12
    assert s[0] > 2 * s.min() and s[-1] > 2 * s.min()
    # each point is the plan run on that crane: against the BDF measurement of one of them
    c = crane3d.Crane(crane3d.Params(rope_length=0.6))
    m = crane3d.measure_transfer(c, zv, settle=3.0)
    assert s[-1] == pytest.approx(m.residual_sway, rel=2e-3)
    assert curve.final_error["ZV"][-1] == pytest.approx(m.final_error, rel=1e-3, abs=1e-6)
    # the default: +-20% of the nominal value
    default = crane3d.sensitivity_curve(zv, settle=3.0)
    assert default.values[0] == pytest.approx(0.4) and default.values[-1] == pytest.approx(0.6)
    with pytest.raises(crane3d.UncertaintyError, match="unknown parameter"):
        crane3d.sensitivity_curve(zv, "rope")
    with pytest.raises(TypeError):
        crane3d.sensitivity_curve([1, 2])


def test_sensitivity_curve_plot(zv, tmp_path):
    curve = crane3d.sensitivity_curve(zv, values=np.linspace(0.45, 0.55, 5), settle=3.0)
    path = tmp_path / "s.png"
    curve.plot(path, tolerance=0.1)
    assert path.stat().st_size > 5000


DIST = {"rope_length": (0.4, 0.6), "m_load": (0.5, 1.5)}


def test_monte_carlo_is_the_plan_run_on_each_sample(zv):
    with concurrent.futures.ThreadPoolExecutor(2) as ex:
        mc = crane3d.monte_carlo(zv, distribution=DIST, n=40, executor=ex, seed=7, chunk=15)
    assert mc.samples.shape == (40, 2) and mc.failures == []
    assert np.all((mc.samples[:, 0] >= 0.4) & (mc.samples[:, 0] <= 0.6))
    # the same draw from the same seed, evaluated point by point by measure_transfer (BDF)
    for i in (0, 17, 39):
        rope, m = mc.samples[i]
        c = crane3d.Crane(crane3d.Params(rope_length=rope, m_load=m))
        ref = crane3d.measure_transfer(c, zv, settle=5.0)
        assert mc.residual_sway[i] == pytest.approx(ref.residual_sway, rel=2e-3)
        assert mc.final_error[i] == pytest.approx(ref.final_error, rel=1e-3, abs=1e-6)
    q = mc.quantile([0.0, 1.0])
    assert q["residual_sway"][1] == pytest.approx(mc.residual_sway.max())
    assert 0.0 <= mc.fraction_within(0.5, 0.01) <= 1.0


def test_monte_carlo_does_not_depend_on_the_executor(zv):
    a = crane3d.monte_carlo(zv, distribution=DIST, n=24, seed=11, chunk=10)  # processes
    with concurrent.futures.ThreadPoolExecutor(1) as ex:
        b = crane3d.monte_carlo(zv, distribution=DIST, n=24, seed=11, executor=ex, chunk=7)
    assert np.array_equal(a.samples, b.samples)
    assert np.allclose(a.residual_sway, b.residual_sway, rtol=1e-12)
    assert np.allclose(a.final_error, b.final_error, rtol=1e-12)


def test_monte_carlo_on_a_dask_cluster(zv):
    distributed = pytest.importorskip("distributed")
    with (
        distributed.LocalCluster(
            n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
        ) as cluster,
        distributed.Client(cluster) as client,
    ):
        mc = crane3d.monte_carlo(
            zv, distribution=DIST, n=30, seed=5, chunk=8, executor=client.get_executor()
        )
    ref = crane3d.monte_carlo(zv, distribution=DIST, n=30, seed=5, chunk=30)
    assert np.allclose(mc.residual_sway, ref.residual_sway, rtol=1e-12)


def test_monte_carlo_distributions(zv):
    from scipy import stats

    dist = {
        "rope_length": stats.norm(0.5, 0.01),
        "m_load": lambda rng, n: rng.choice([0.8, 1.2], n),
    }
    with concurrent.futures.ThreadPoolExecutor(1) as ex:
        mc = crane3d.monte_carlo(zv, distribution=dist, n=6, seed=1, executor=ex)
    assert set(mc.samples[:, 1]) <= {0.8, 1.2}
    assert np.all(np.abs(mc.samples[:, 0] - 0.5) < 0.06)


class _Broken(concurrent.futures.Executor):
    def submit(self, fn, *args, **kwargs):
        f = concurrent.futures.Future()
        f.set_exception(RuntimeError("worker lost"))
        return f


@pytest.mark.parametrize(
    "kw, err, match",
    [
        (dict(distribution=DIST, n=0), crane3d.UncertaintyError, "n must be"),
        (dict(distribution={"rope": (0.4, 0.6)}, n=3), crane3d.UncertaintyError, "unknown"),
        (dict(distribution={"m_load": (-1.0, 0.5)}, n=50), crane3d.UncertaintyError, "invalid"),
        (dict(distribution={"m_load": lambda r, n: np.ones(n + 1)}, n=3), ValueError, "shape"),
        (dict(distribution=DIST, n=3, executor=_Broken()), RuntimeError, "worker lost"),
        (dict(distribution=DIST, n=3, settle=-1.0), crane3d.UncertaintyError, "settle"),
    ],
)
def test_monte_carlo_bad_input(zv, kw, err, match):
    with pytest.raises(err, match=match):
        crane3d.monte_carlo(zv, **kw)


def test_monte_carlo_with_bare_controls(zv):
    with pytest.raises(TypeError, match="t_grid and target"):
        crane3d.monte_carlo(zv.U, distribution=DIST, n=2)
    with concurrent.futures.ThreadPoolExecutor(1) as ex:
        mc = crane3d.monte_carlo(zv.U, zv.t_grid, DIST, n=4, target=(1.0, 0.5), executor=ex, seed=2)
    assert mc.final_error.shape == (4,)


# ---- minimum time -------------------------------------------------------------------------
def test_minimum_time_brackets_the_shortest_duration():
    c = crane3d.Crane()
    kw = dict(target=(0.5, 0.0), sway_tol=0.2, error_tol=3e-3, resolution=0.2, per_second=10)
    r = crane3d.minimum_time_transfer(c, T_guess=4.0, settle=3.0, **kw)
    T_lo, T_hi = r.bracket
    assert T_hi == r.T and T_hi - T_lo <= 0.2 + 1e-12
    assert r.report.meets(0.2, 3e-3)
    # what was tried is consistent: every T that met is >= the answer, every one that
    # did not is <= the bracket's low end
    for T, ok, _, _ in r.history:
        assert (T >= r.T - 1e-12) if ok else (T <= T_lo + 1e-12)
    # the plan at T is a real plan of that length, measured on the crane
    assert r.plan.t_grid[-1] == pytest.approx(r.T)
    assert r.plan.residual_sway <= 0.2 and r.plan.final_error <= 3e-3


def test_shortest_shaped_move():
    c = crane3d.Crane()
    s = crane3d.shortest_shaped_transfer(
        c,
        "zv",
        target=(0.5, 0.0),
        sway_tol=0.5,
        error_tol=5e-3,
        T_min=2.0,
        scan=1.0,
        resolution=0.25,
        per_second=10,
        settle=3.0,
    )
    assert s.report.meets(0.5, 5e-3) and s.plan.method == "ZV shaped"
    T_lo, T_hi = s.bracket
    assert T_lo is None or T_hi - T_lo <= 0.25 + 1e-12
    with pytest.raises(ValueError, match="sway_tol"):
        crane3d.shortest_shaped_transfer(c, "zv", sway_tol=0.0)


def test_dense_output_at_a_time_within_roundoff_of_a_breakpoint():
    # an output grid that meets a control breakpoint up to the last bit (as
    # linspace(0, T, k N + 1) against linspace(0, T, N + 1) does for some T): CVODES
    # refuses such a tout (CV_TOO_CLOSE); the value there is the breakpoint's state
    c = crane3d.Crane()
    t = np.linspace(0.0, 4.8125, 97)
    U = np.tile([5.0, -3.0], (96, 1))
    te = np.array([np.nextafter(t[9], 1.0), 1.0, np.nextafter(t[40], 10.0)])
    for method in ("bdf", "adams", "dop853"):
        r = crane3d.simulate(c, np.zeros(8), t, U, t_eval=te, method=method)
        assert np.allclose(r.x_eval[0], r.x[9], atol=1e-12)
        assert np.allclose(r.x_eval[2], r.x[40], atol=1e-12)


@pytest.mark.parametrize(
    "kw, err, match",
    [
        (dict(T_guess=0.0), ValueError, "T_guess must be finite and > 0"),
        (dict(T_guess=float("nan")), ValueError, "T_guess"),
        (dict(T_guess=30.0), ValueError, "beyond T_max"),
        (dict(per_second=0), ValueError, "per_second"),
        (dict(target=(0.0, 0.0)), crane3d.TransferInfeasibleError, "same point"),
        (dict(target=(float("nan"), 0.0)), ValueError, "target must be a finite"),
        (dict(u_max=-1.0), crane3d.TransferInfeasibleError, "u_max"),
        (dict(settle=0.0), crane3d.UncertaintyError, "settle"),
        (dict(objective="median"), ValueError, "objective"),
    ],
)
def test_minimum_time_rejects_bad_requests_before_any_work(kw, err, match, monkeypatch):
    import crane3d.planning.minimum_time

    def refuse(*a, **k):
        raise AssertionError("planned before rejecting the request")

    monkeypatch.setattr(crane3d.planning.minimum_time, "optimize_transfer", refuse)
    with pytest.raises(err, match=match):
        crane3d.minimum_time_transfer(crane3d.Crane(), **kw)


def test_shortest_shaped_bad_scan():
    with pytest.raises(ValueError, match="scan"):
        crane3d.shortest_shaped_transfer(crane3d.Crane(), "zv", scan=0.0)
    with pytest.raises(ValueError, match="below T_max"):
        crane3d.shortest_shaped_transfer(crane3d.Crane(), "zv", T_min=12.0, T_max=5.0)


def test_failed_points_make_the_worst_case_infinite():
    # full force at the 0.1 m rope's resonance swings its load up to the horizontal (as in
    # test_a_failing_crane_is_reported...); the 2 m rope runs: the report must not hide the
    # failure behind the other crane's figures
    t = np.linspace(0.0, 6.0, 121)
    w = np.sqrt(9.81 / 0.1)
    U = np.column_stack([30 * np.sign(np.sin(w * t[:-1])), np.zeros(120)])
    c = crane3d.Crane()
    pts = crane3d.scenario_set(c, {"rope_length": (0.1, 2.0)}, samples=2)
    rep = crane3d.evaluate_plan(U, c, pts, settle=1.0, t_grid=t, target=(1.0, 0.0))
    assert rep.failed == [0]
    assert rep.worst_sway == np.inf and rep.worst_error == np.inf
    assert rep.mean_sway == pytest.approx(rep.residual_sway[1]) and np.isfinite(rep.mean_sway)
    assert not rep.meets(90.0, 10.0)
    # and with every point failing: inf and NaN, without a warning on stderr
    report = crane3d.RobustnessReport(("m",), np.zeros((2, 1)), np.full(2, np.nan),
                                      np.full(2, np.nan), [0, 1])  # fmt: skip
    assert report.worst_sway == np.inf and np.isnan(report.mean_sway)


def test_rejected_trials_are_counted_and_the_plan_still_converges(monkeypatch):
    # every third new trial point "fails" as a swing-up would: the optimiser must refuse
    # those steps and still finish on a point where every scenario runs
    real = _core.ensemble_final_jacobian
    calls = [0]

    def flaky(cranes, x0, t, U, o):
        calls[0] += 1
        xf, jac, fails, steps = real(cranes, x0, t, U, o)
        if calls[0] > 2 and calls[0] % 3 == 0:
            fails = [("rope_horizontal: injected", "ERK_DOMAIN_FAIL", 1.0)] + fails[1:]
        return xf, jac, fails, steps

    monkeypatch.setattr(_core, "ensemble_final_jacobian", flaky)
    r = crane3d.optimize_transfer(
        crane3d.Crane(), T=5.0, N=30, settle=2.0, uncertainty=ROPE, samples=2, max_iter=60
    )
    assert r.rejected_trials > 0 and "rejected trial points" in r.message
    assert np.all(np.isfinite(r.scenario_J)) and r.J < r.J_initial


def test_sensitivity_curve_names_and_cranes(zv):
    other = crane3d.baseline_transfer(crane3d.Crane(), T=5.5, N=55, shaper="zv", settle=3.0)
    curve = crane3d.sensitivity_curve([zv, other], values=[0.5], settle=3.0)
    assert set(curve.residual_sway) == {"ZV shaped", "ZV shaped (2)"}
    heavy = crane3d.measure_transfer(crane3d.Crane(crane3d.Params(m_load=1.5)), zv, settle=3.0)
    with pytest.raises(ValueError, match="different cranes"):
        crane3d.sensitivity_curve([zv, heavy], values=[0.5])
    both = crane3d.sensitivity_curve([zv, heavy], values=[0.5], crane=crane3d.Crane())
    assert len(both.residual_sway) == 2
