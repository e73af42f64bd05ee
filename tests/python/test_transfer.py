"""The anti-sway transfer: the optimum against the baselines on the full model."""

import numpy as np
import pytest

import crane3d


@pytest.fixture(scope="module")
def comparison():
    return crane3d.compare_transfers(crane3d.Crane())  # defaults: (0,0) -> (1, 0.5) in 5 s


def test_optimum_meets_the_targets_and_beats_the_baselines(comparison):
    res = comparison.results
    opt = res["optimal (SQP)"]
    assert opt.J < opt.J_initial
    assert opt.residual_sway <= 0.5
    assert opt.final_error <= 0.01
    for name in ("bang-coast-bang", "ZV shaped", "ZVD shaped"):
        assert opt.residual_sway < res[name].residual_sway, name
    # the unshaped move really does swing: the comparison is not against a strawman at rest
    assert res["bang-coast-bang"].residual_sway > 1.0
    for r in res.values():
        assert np.all(np.abs(r.U) <= 30.0 + 1e-9), r.method
        assert r.U.shape == (50, 2)
    assert opt.iterations > 0 and opt.function_evals >= opt.iterations and opt.wall_time > 0
    text = comparison.table()
    assert "residual sway" in text and "ZV shaped" in text


def test_measurements_come_from_the_simulated_motion(comparison):
    opt = comparison.results["optimal (SQP)"]
    # the settling window starts where the move ends, with the controls off
    assert np.allclose(opt.settle.x[0], opt.run.x[-1])
    assert np.all(opt.settle.U == 0)
    x = opt.settle.x_eval
    sway = np.degrees(np.arcsin(np.sqrt(np.sin(x[:, 2]) ** 2 + np.sin(x[:, 3]) ** 2)))
    assert sway.max() == pytest.approx(opt.residual_sway)
    assert np.hypot(*(opt.run.x[-1, :2] - [1.0, 0.5])) == pytest.approx(opt.final_error)


def test_a_plan_measured_on_another_crane(comparison):
    opt = comparison.results["optimal (SQP)"]
    # on its own crane: the plan's own figures, since it is the same simulation
    same = crane3d.measure_transfer(crane3d.Crane(), opt)
    assert same.final_error == pytest.approx(opt.final_error, rel=1e-9, abs=1e-12)
    assert same.residual_sway == pytest.approx(opt.residual_sway, rel=1e-9, abs=1e-12)
    assert np.array_equal(same.U, opt.U) and np.array_equal(same.target, opt.target)
    # a heavier payload swings the pendulum at the same frequency (sqrt(g/l)) but loads the
    # carts differently: the plan no longer stops it, and the run shows the model's motion
    other = crane3d.Crane(m_load=2.0)
    heavy = crane3d.measure_transfer(other, opt)
    assert heavy.residual_sway > 100 * opt.residual_sway
    ref = crane3d.simulate(other, np.zeros(8), opt.t_grid, opt.U)
    assert heavy.final_error == pytest.approx(np.hypot(*(ref.x[-1, :2] - [1.0, 0.5])), rel=1e-6)
    longer = crane3d.measure_transfer(other, opt, settle=2.0)
    assert longer.settle.t[-1] == pytest.approx(opt.t_grid[-1] + 2.0)
    with pytest.raises(TypeError, match="TransferResult"):
        crane3d.measure_transfer(other, opt.U)


def test_actuator_signals_are_bounded():
    crane = crane3d.Crane(actuator=True)
    opt = crane3d.optimize_transfer(crane, target=(0.6, 0.3), T=5.0, N=50, u_max=0.8)
    assert np.all(np.abs(opt.U) <= 0.8 + 1e-12)
    assert opt.residual_sway <= 0.5 and opt.final_error <= 0.01


def test_infeasible_requests_are_explained():
    crane = crane3d.Crane()
    with pytest.raises(crane3d.TransferInfeasibleError, match="not possible") as e:
        crane3d.optimize_transfer(crane, T=0.5, N=5)
    assert "raise T or u_max" in str(e.value)
    assert isinstance(e.value, ValueError)
    with pytest.raises(crane3d.TransferInfeasibleError, match="u_max"):
        crane3d.optimize_transfer(crane, u_max=-1.0)
    with pytest.raises(crane3d.TransferInfeasibleError, match="u_max"):
        crane3d.baseline_transfer(crane, u_max=float("nan"))
    with pytest.raises(crane3d.TransferInfeasibleError, match="N must be"):
        crane3d.optimize_transfer(crane, N=1)
    with pytest.raises(crane3d.TransferInfeasibleError, match="shorter than the shaper"):
        crane3d.baseline_transfer(crane, target=(0.001, 0.0), T=1.0, N=10, shaper="zvd")


@pytest.mark.parametrize(
    "kw",
    [
        {"max_iter": 2.5},  # a non-integer bound never matched SciPy's counter: it ran forever
        {"max_iter": -5},  # returned the start as the optimum
        {"max_iter": 0},
        {"max_iter": True},
        {"tol": 0.0},
        {"tol": float("nan")},
        {"effort_weight": -1.0},
    ],
)
def test_optimiser_settings_are_named_errors_before_any_work(kw):
    crane = crane3d.Crane()
    with pytest.raises(crane3d.PlanningSettingError, match=next(iter(kw))):
        crane3d.optimize_transfer(crane, **kw)
