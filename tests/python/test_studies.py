"""The studies crane3d transfer --robust / --T min and bench/bench_robust.py share
(crane3d.planning.studies): which plans they make, on which cranes they judge them, and
that their figures are those of an independent simulation of each plan."""

import numpy as np
import pytest

import crane3d
import crane3d.planning.studies as studies

ROPE = {"rope_length": (0.45, 0.55)}
REQUEST = dict(start=(0.0, 0.0), target=(0.5, 0.0), T=3.0, N=20)


def _sway_deg(x):
    # the rope angle from the two angle states (eq. 4's geometry), not the package's code
    return np.degrees(np.arcsin(np.sqrt(np.sin(x[:, 2]) ** 2 + np.sin(x[:, 3]) ** 2)))


@pytest.fixture(scope="module")
def comparison():
    return studies.robust_comparison(
        crane3d.Crane(), ROPE, **REQUEST, samples=2, objectives=("mean", "worst"), settle=1.0
    )


def test_the_comparison_makes_each_plan_once_in_order(comparison):
    names = [r.name for r in comparison.rows]
    assert names == [
        "nominal optimum", "robust (mean)", "robust (worst)", "ZV shaped", "ZVD shaped",
        "EI shaped",
    ]  # fmt: skip
    assert comparison.skipped == {}
    plans = comparison.plans()
    assert list(plans) == names and plans["robust (mean)"].scenarios is not None
    # the scenario set is the 2-level grid; the evaluation grid is finer and holds it
    assert len(plans["robust (mean)"].scenarios) == 2 and len(comparison.points) == 5
    for r in comparison.rows:
        assert r.plan_time == r.plan.wall_time  # repeat=1: the one plan's own time


def test_each_report_is_an_independent_simulation_of_its_plan(comparison):
    # every evaluation crane, run with BDF over the plan and a settling window of 1 s:
    # another integrator than the ensemble's DOP853, and the sway from the states
    row = comparison.rows[1]
    plan, rep = row.plan, row.report
    for i, rope in enumerate(comparison.points.values[:, 0]):
        crane = crane3d.Crane(crane3d.Params(rope_length=rope))
        run = crane3d.simulate(crane, np.zeros(8), plan.t_grid, plan.U, rtol=1e-10, atol=1e-12)
        free = crane3d.simulate(
            crane, run.x[-1], [3.0, 4.0], np.zeros((1, 2)), t_eval=np.linspace(3.0, 4.0, 201),
            rtol=1e-10, atol=1e-12,
        )  # fmt: skip
        assert rep.final_error[i] == pytest.approx(
            np.hypot(*(run.x[-1, :2] - (0.5, 0.0))), abs=1e-7
        )
        assert rep.residual_sway[i] == pytest.approx(_sway_deg(free.x_eval).max(), abs=1e-5)


def test_the_table_has_a_row_per_plan_and_the_robust_plan_wins(comparison):
    lines = comparison.table().splitlines()
    assert len(lines) == 2 + len(comparison.rows) and "plan [s]" in lines[0]
    worst = {r.name: r.report.worst_sway for r in comparison.rows}
    assert worst["robust (mean)"] < worst["nominal optimum"]


def test_a_shaper_longer_than_the_move_is_skipped_with_the_reason():
    # ZVD and EI last one pendulum period (1.42 s on the lab crane): a 1.2 s move cannot
    # hold them, ZV (half a period) fits
    cmp = studies.robust_comparison(
        crane3d.Crane(), None, (0.0, 0.0), (0.1, 0.0), T=1.2, N=12, settle=0.5
    )
    assert [r.name for r in cmp.rows] == ["nominal optimum", "ZV shaped"]
    assert set(cmp.skipped) == {"zvd", "ei"} and "shorter than the shaper" in cmp.skipped["ei"]
    assert len(cmp.points) == 1  # no uncertainty: the nominal crane alone


def test_repeated_plans_report_the_median_of_their_times(monkeypatch):
    times = iter([3.0, 1.0, 2.0])
    real = studies.optimize_transfer

    def timed(*a, **k):
        plan = real(*a, **k)
        plan.wall_time = next(times)
        return plan

    monkeypatch.setattr(studies, "optimize_transfer", timed)
    cmp = studies.robust_comparison(
        crane3d.Crane(), None, **REQUEST, shapers=(), repeat=3, settle=0.5
    )
    assert [r.name for r in cmp.rows] == ["nominal optimum"] and cmp.rows[0].plan_time == 2.0


def test_the_minimum_time_study_searches_each_with_its_own_tolerances(monkeypatch):
    seen = []

    def fake_optimum(crane, start, target, u_max, sway_tol, error_tol, **k):
        seen.append(("optimum", sway_tol, error_tol, k["uncertainty"]))
        return "optimum"

    def fake_shaped(crane, shaper, start, target, u_max, sway_tol, error_tol, **k):
        seen.append((shaper, sway_tol, error_tol, k["T_min"], k["T_max"]))
        if shaper == "zv":
            raise crane3d.TransferInfeasibleError("no T")
        return shaper

    monkeypatch.setattr(studies, "minimum_time_transfer", fake_optimum)
    monkeypatch.setattr(studies, "shortest_shaped_transfer", fake_shaped)
    s = studies.minimum_time_study(
        crane3d.Crane(), ROPE, sway_tol=0.1, error_tol=2e-3, shaped_tol=(0.25, 3e-3),
        shaped_T_min=3.0,
    )  # fmt: skip
    assert seen == [
        ("optimum", 0.1, 2e-3, ROPE),
        ("zv", 0.25, 3e-3, 3.0, 12.0),
        ("zvd", 0.25, 3e-3, 3.0, 12.0),
        ("ei", 0.25, 3e-3, 3.0, 12.0),
    ]
    assert s.rows() == [
        ("robust optimum", "optimum"), ("ZV shaped", None), ("ZVD shaped", "zvd"),
        ("EI shaped", "ei"),
    ]  # fmt: skip
