"""Planning settings that cannot work are named before any work; searches end whatever
their resolution; executors' results are checked; a solver failure at one duration of a
search is that duration not met; the CLI's robust runs report progress and clean up when
stopped by a signal."""

import concurrent.futures
import math
import signal
import subprocess
import sys
import threading

import numpy as np
import pytest

import crane3d
import crane3d.planning.minimum_time
import crane3d.transfer
from crane3d.errors import SolverError
from crane3d.robust import _bisect

ROPE = {"rope_length": (0.45, 0.55)}


class _Sentinel(Exception):
    """Raised by a stand-in for the long work: the request got past its validation."""


def _no_work(*args, **kwargs):
    raise _Sentinel


@pytest.fixture
def refuse_ensemble(monkeypatch):
    # any scenario run of a robust plan means it started working on a bad request
    monkeypatch.setattr(crane3d._core, "ensemble_final_jacobian", _no_work)


def _robust(**kw):
    return crane3d.optimize_transfer(
        crane3d.Crane(), target=(0.5, 0.0), T=3.0, N=10, uncertainty=ROPE, samples=2, **kw
    )


# ---- counts and weights of the robust plan ----------------------------------------------------
@pytest.mark.parametrize("bad", [2.5, 0, -3, True, "10", None, float("nan")])
def test_robust_max_iter_must_be_a_positive_integer(bad, refuse_ensemble):
    # a fractional budget is never equal to SciPy's evaluation count: it ran for ever
    with pytest.raises(crane3d.PlanningSettingError, match="max_iter must be an integer") as e:
        _robust(max_iter=bad)
    assert e.value.field == "max_iter" and e.value.value is bad


def test_check_count_accepts_numpy_integers():
    from crane3d.robust import _check_count

    assert _check_count("max_iter", np.int64(7)) == 7 and type(_check_count("n", 3)) is int
    with pytest.raises(crane3d.PlanningSettingError, match=r"n must be an integer >= 2, got 1"):
        _check_count("n", 1, lo=2)


@pytest.mark.parametrize("bad", [-1, -1e-12, float("nan"), float("inf"), True, "0.1"])
def test_robust_effort_weight_must_be_finite_and_non_negative(bad, refuse_ensemble):
    with pytest.raises(crane3d.PlanningSettingError, match="effort_weight must be finite") as e:
        _robust(effort_weight=bad)
    assert e.value.field == "effort_weight"


def test_robust_plan_with_a_small_budget_runs_and_reports_progress(capsys):
    # a zero effort weight is a valid request; progress shows from the first evaluation
    # on, before the tenth (a short or slow plan printed nothing)
    plan = _robust(max_iter=np.int64(3), effort_weight=0, progress=True)
    err = capsys.readouterr().err
    assert "robust transfer (start): evaluation" in err
    assert "robust transfer (Gauss-Newton done)" in err
    assert plan.function_evals >= 1 and np.all(np.abs(plan.U) <= 30.0)


def test_worst_objective_reports_the_epigraph_iterations(capsys):
    _robust(max_iter=3, objective="worst", progress=True)
    assert "robust transfer (epigraph): evaluation" in capsys.readouterr().err


# ---- bisection and resolution ------------------------------------------------------------------
def test_bisection_ends_at_adjacent_doubles_whatever_the_resolution():
    calls = []

    def met(T):
        calls.append(T)
        if len(calls) > 500:  # 2 x 64 halvings reach any pair of adjacent doubles
            raise AssertionError("the bisection does not end")
        return T >= 1.7

    for resolution in (0.0, 1e-300):
        calls.clear()
        lo, hi = _bisect(met, 0.0, 20.0, resolution, False, "")
        assert lo < 1.7 <= hi and hi == np.nextafter(lo, np.inf)


@pytest.mark.parametrize("resolution", [1e-300, 5e-324, 1e-8])
def test_a_resolution_below_the_floor_is_refused_before_any_work(resolution, monkeypatch):
    monkeypatch.setattr(crane3d.planning.minimum_time, "optimize_transfer", _no_work)
    monkeypatch.setattr(crane3d.planning.minimum_time, "baseline_transfer", _no_work)
    c = crane3d.Crane()
    with pytest.raises(crane3d.PlanningSettingError, match="resolution") as e:
        crane3d.minimum_time_transfer(c, resolution=resolution)
    assert e.value.field == "resolution"
    with pytest.raises(crane3d.PlanningSettingError, match="resolution"):
        crane3d.shortest_shaped_transfer(c, "zv", resolution=resolution)


def test_a_fine_resolution_above_the_floor_is_accepted(monkeypatch):
    monkeypatch.setattr(crane3d.planning.minimum_time, "optimize_transfer", _no_work)
    monkeypatch.setattr(crane3d.planning.minimum_time, "baseline_transfer", _no_work)
    c = crane3d.Crane()
    # 2e-5 s over T_max = 12 (or 20) s: above 1e-6 of the longest duration searched
    with pytest.raises(_Sentinel):
        crane3d.minimum_time_transfer(c, resolution=2e-5)
    with pytest.raises(_Sentinel):
        crane3d.shortest_shaped_transfer(c, "zv", resolution=2e-5)


@pytest.mark.parametrize("scan", [1e-300, 5e-324, 1e-3])
def test_a_scan_of_too_many_durations_is_refused_before_any_work(scan, monkeypatch):
    monkeypatch.setattr(crane3d.planning.minimum_time, "baseline_transfer", _no_work)
    # [1, 12] s at 1 ms is 11,001 durations, more than the 1000 a scan may try
    with pytest.raises(crane3d.PlanningSettingError, match="scan") as e:
        crane3d.shortest_shaped_transfer(crane3d.Crane(), "zv", scan=scan)
    assert e.value.field == "scan" and e.value.value == scan


def test_the_scan_tries_the_durations_of_its_grid(monkeypatch):
    tried = []

    def record(crane, start, target, T, N, *a, **k):
        tried.append(T)
        raise crane3d.TransferInfeasibleError("not at this T")

    monkeypatch.setattr(crane3d.planning.minimum_time, "baseline_transfer", record)
    with pytest.raises(crane3d.TransferInfeasibleError, match="at no T in"):
        crane3d.shortest_shaped_transfer(crane3d.Crane(), "zv", T_min=1.0, T_max=3.0, scan=0.5)
    assert tried == pytest.approx([1.0, 1.5, 2.0, 2.5, 3.0], abs=1e-12)


# ---- long horizons and solver failures ----------------------------------------------------------
def test_an_absurd_horizon_is_refused_before_any_planning(monkeypatch):
    monkeypatch.setattr(crane3d.planning.minimum_time, "optimize_transfer", _no_work)
    c = crane3d.Crane()
    with pytest.raises(crane3d.PlanningSettingError, match="times what the move needs") as e:
        crane3d.minimum_time_transfer(c, T_guess=500.0, T_max=1e4)
    assert e.value.field in ("T_guess", "T_max")
    # the pendulum period of the lab crane is 2 pi sqrt(0.5 / 9.81) = 1.42 s: 100 s (70
    # periods) is long for a 1 m move but not absurd, and passes to the planning
    with pytest.raises(_Sentinel):
        crane3d.minimum_time_transfer(c, T_guess=100.0, T_max=100.0)


def test_the_default_horizon_is_allowed_for_a_tiny_move(monkeypatch):
    # a 1 mm move on a 1 cm rope (period 0.2 s) needs far less than T_max = 20 s, the
    # default: the search may still go there
    monkeypatch.setattr(crane3d.planning.minimum_time, "optimize_transfer", _no_work)
    c = crane3d.Crane(crane3d.Params(rope_length=0.01))
    with pytest.raises(_Sentinel):
        crane3d.minimum_time_transfer(c, target=(1e-3, 0.0), T_guess=1.0)
    with pytest.raises(crane3d.PlanningSettingError, match="T_max = 21 s"):
        crane3d.minimum_time_transfer(c, target=(1e-3, 0.0), T_guess=1.0, T_max=21.0)


def test_too_many_control_intervals_are_refused(monkeypatch):
    monkeypatch.setattr(crane3d.planning.minimum_time, "optimize_transfer", _no_work)
    monkeypatch.setattr(crane3d.planning.minimum_time, "baseline_transfer", _no_work)
    c = crane3d.Crane()
    # 1000 intervals per second over 20 s: 20,000 intervals per plan
    with pytest.raises(crane3d.PlanningSettingError, match="control intervals"):
        crane3d.minimum_time_transfer(c, per_second=1000)
    with pytest.raises(crane3d.PlanningSettingError, match="control intervals"):
        crane3d.shortest_shaped_transfer(c, "zv", per_second=1000)


def test_solver_failures_at_every_duration_end_the_search_as_not_met(monkeypatch):
    def fail(crane, start, target, T, *a, **k):
        raise SolverError(f"CV_TOO_MUCH_WORK at t = {0.5 * T:g}")

    monkeypatch.setattr(crane3d.planning.minimum_time, "optimize_transfer", fail)
    with pytest.raises(crane3d.TransferInfeasibleError, match="failed in the solver") as e:
        crane3d.minimum_time_transfer(crane3d.Crane(), T_guess=4.0, T_max=5.0)
    assert "CV_TOO_MUCH_WORK" in str(e.value)


def test_a_solver_failure_at_one_duration_is_recorded_as_not_met(monkeypatch):
    real = crane3d.transfer.baseline_transfer

    def flaky(crane, start, target, T, *a, **k):
        if T < 2.5:
            raise SolverError("CV_TOO_MUCH_WORK")
        return real(crane, start, target, T, *a, **k)

    monkeypatch.setattr(crane3d.planning.minimum_time, "baseline_transfer", flaky)
    kw = dict(target=(0.5, 0.0), sway_tol=0.5, error_tol=5e-3, scan=1.0, per_second=10)
    s = crane3d.shortest_shaped_transfer(
        crane3d.Crane(), "zv", T_min=2.0, resolution=0.25, settle=3.0, **kw
    )
    assert s.history[0] == (2.0, False, math.inf, math.inf)
    assert s.failures[0] == (2.0, "CV_TOO_MUCH_WORK")
    assert s.T >= 2.5 and s.report.meets(0.5, 5e-3)
    assert all(T >= 2.5 for T, ok, _, _ in s.history if ok)


# ---- Monte Carlo on executors that lose results --------------------------------------------------
DIST = {"rope_length": (0.45, 0.55)}


@pytest.fixture(scope="module")
def zv():
    return crane3d.baseline_transfer(crane3d.Crane(), T=5.0, N=50, shaper="zv", settle=2.0)


class _Tampering(concurrent.futures.Executor):
    """Runs each task at once; the result of the `which`-th submitted task is altered."""

    def __init__(self, alter, which=1):
        self.alter, self.which, self.count = alter, which, 0

    def submit(self, fn, *args, **kwargs):
        f = concurrent.futures.Future()
        r = fn(*args, **kwargs)
        f.set_result(self.alter(r) if self.count == self.which else r)
        self.count += 1
        return f


def _short(r):
    s, xf, msgs = r
    return s[:-1], xf[:-1], msgs[:-1]


def _long(r):
    s, xf, msgs = r
    return np.append(s, 0.1), np.vstack([xf, xf[-1:]]), [*msgs, None]


def _nan_sway(r):
    s, xf, msgs = r
    return np.full_like(s, np.nan), xf, msgs


@pytest.mark.parametrize(
    "alter, received, match",
    [
        (_short, 4, r"4 sway values.*chunk 1 \(cranes 5 to 9\).*expected 5"),
        (_long, 6, r"6 sway values.*chunk 1.*expected 5"),
        (lambda r: None, None, "returned NoneType for chunk 1"),
        (lambda r: r[:2], None, "returned tuple for chunk 1"),
        (_nan_sway, 5, "non-finite results for runs of chunk 1"),
    ],
)
def test_monte_carlo_checks_every_chunk(zv, alter, received, match):
    # before: a short chunk left NaN sways, no failures and fraction_within 0.2
    with pytest.raises(crane3d.ExecutorResultError, match=match) as e:
        crane3d.monte_carlo(
            zv, distribution=DIST, n=15, chunk=5, seed=3, executor=_Tampering(alter)
        )
    assert (e.value.chunk, e.value.expected, e.value.received) == (1, 5, received)


def test_monte_carlo_on_an_honest_executor_still_runs(zv):
    mc = crane3d.monte_carlo(
        zv, distribution=DIST, n=15, chunk=5, seed=3, executor=_Tampering(lambda r: r, 99)
    )
    assert mc.failures == [] and np.all(np.isfinite(mc.residual_sway))


# ---- the command line ------------------------------------------------------------------------
def _robust_argv(out):
    return ["transfer", "--robust", "rope_length=0.45:0.55", "--samples", "2", "--T", "3",
            "--target", "0.5", "0", "--N", "20", "--settle", "1", "--no-plot",
            "--out", str(out)]  # fmt: skip


def test_cli_robust_transfer_reports_progress_unless_quiet(tmp_path, capsys):
    from crane3d.cli import main

    assert main(_robust_argv(tmp_path / "a")) == 0
    err = capsys.readouterr().err
    assert "robust transfer (start)" in err and "  transfer: SQP evaluation" in err
    assert main([*_robust_argv(tmp_path / "b"), "--quiet"]) == 0
    assert capsys.readouterr().err == ""


def _leftovers(root):
    return sorted(str(p.relative_to(root)) for p in root.rglob("*"))


@pytest.mark.skipif(not hasattr(signal, "SIGHUP"), reason="POSIX signals")
def test_cli_robust_transfer_stopped_by_sigterm_leaves_nothing(tmp_path):
    # the output folder is made when the run starts: it must go with the temporaries
    out = tmp_path / "new" / "out"
    argv = [a for a in _robust_argv(out) if a != "--no-plot"]  # plots: more work after
    proc = subprocess.Popen(
        [sys.executable, "-m", "crane3d", *argv],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
        cwd=tmp_path,
    )
    # a slow machine only makes the wait longer; a hung run is killed, failing the test
    watchdog = threading.Timer(300, proc.kill)
    watchdog.start()
    try:
        seen = []
        for line in proc.stderr:
            seen.append(line)
            if "robust transfer (" in line:  # planning over the scenarios
                proc.send_signal(signal.SIGTERM)
                break
        err = "".join(seen) + proc.stderr.read()
        code = proc.wait()
    finally:
        watchdog.cancel()
        proc.kill()
    assert code == 128 + signal.SIGTERM, err
    assert err.rstrip().endswith("crane3d: error: stopped by SIGTERM") and "Traceback" not in err
    assert _leftovers(tmp_path) == []


@pytest.mark.skipif(not hasattr(signal, "SIGHUP"), reason="POSIX signals")
@pytest.mark.parametrize("name, ignored", [("SIGHUP", False), ("SIGTERM", False), ("SIGHUP", True)])
def test_cli_stopped_after_staging_an_output_removes_it(tmp_path, name, ignored):
    # the signal arrives right after robust_controls.csv was staged, deterministically;
    # under nohup (SIGHUP ignored) the run goes on and writes its outputs
    script = f"""
import os, signal, sys
import crane3d.cli
import crane3d.cli.transfer as command
if {ignored}:
    signal.signal(signal.{name}, signal.SIG_IGN)

write = command._write_controls

def write_then_stop(path, plan):
    write(path, plan)
    assert path.exists()
    os.kill(os.getpid(), signal.{name})

command._write_controls = write_then_stop
sys.exit(crane3d.cli.main(sys.argv[1:]))
"""
    out = tmp_path / "out"
    r = subprocess.run(
        [sys.executable, "-c", script, *_robust_argv(out), "--quiet"],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        timeout=300,
    )
    if ignored:
        assert r.returncode == 0, r.stderr
        assert _leftovers(tmp_path) == ["out", "out/robust_controls.csv"]
        return
    assert r.returncode == 128 + getattr(signal, name), r.stderr
    assert r.stderr == f"crane3d: error: stopped by {name}\n"
    assert _leftovers(tmp_path) == []


# ---- the documentation ---------------------------------------------------------------------
def test_docs_start_clusters_only_under_the_main_guard():
    # Dask's and spawn's worker processes import the script again: a cluster started at
    # its top level starts again in every worker ("Nanny failed to start")
    import re
    from pathlib import Path

    page = Path(__file__).resolve().parents[2] / "docs" / "robust.md"
    blocks = re.findall(r"```python\n(.*?)```", page.read_text(), flags=re.S)
    starting = [b for b in blocks if "LocalCluster(" in b]
    assert starting
    for block in starting:
        guard = block.index('if __name__ == "__main__":\n')
        body = block[guard:].splitlines()[1:]
        assert block.index("LocalCluster(n_workers") > guard
        assert all(line.startswith("    ") for line in body if line.strip())
