"""Identification from sampled measurements (crane3d.identify): recovery of known
parameters from data made by an independent integrator (CVODES BDF at tight tolerance,
its dense output and the sensor map), estimates within their standard errors on noisy
data, standard errors against the spread over repeated noise draws, subsets of outputs,
the data files, the CLI, and every bad input the issue names."""

import json

import numpy as np
import pytest

import crane3d
from crane3d import (
    IdentifiabilityError,
    IdentificationError,
    RunLog,
    RunLogError,
    excitation,
    identify,
    load_run_log,
    simulate_run_log,
)
from crane3d.cli import main

TRUTH = {"m_load": 1.4, "c_x": 120.0, "c_y": 70.0, "fc_x": 4.0, "fc_y": 9.0}
FIT = tuple(TRUTH)
NOISE = {"pos": 0.5e-3, "angle": np.deg2rad(0.1)}


def bdf_log(crane, t, u, outputs=("x_M", "y_M", "beta_x", "beta_y"), x0=None):
    """Noise-free outputs at t from CVODES BDF (rtol 1e-12) on the grid t with u held, and
    (4) from crane3d.sensor_from_state: a route that shares no integrator with identify."""
    x0 = np.zeros(8) if x0 is None else x0
    r = crane3d.simulate(crane, x0, t, u[:-1], t_eval=t, method="bdf", rtol=1e-12, atol=1e-14)
    beta = crane3d.sensor_from_state(r.x_eval[:, 2:4])
    cols = {"x_M": r.x_eval[:, 0], "y_M": r.x_eval[:, 1], "xdot_M": r.x_eval[:, 4]}
    cols.update(ydot_M=r.x_eval[:, 5], beta_x=beta[:, 0], beta_y=beta[:, 1])
    return RunLog(t, u, np.column_stack([cols[n] for n in outputs]), outputs)


@pytest.fixture(scope="module")
def truth():
    return crane3d.Crane().with_params(**TRUTH)


@pytest.fixture(scope="module")
def run10():
    return excitation(T=10.0, dt=0.01)


def test_noise_free_data_recover_the_parameters(truth, run10):
    t, u = run10
    data = bdf_log(truth, t, u)
    res = identify(crane3d.Crane(), data, fit=FIT)
    for n, v in TRUTH.items():
        assert res.estimates[n] == pytest.approx(v, rel=1e-6), n
    assert res.success
    # the fitted crane is the start with the estimates, nothing else changed
    assert res.crane.params.m_cart == crane3d.Crane().params.m_cart
    assert res.crane.params.m_load == res.estimates["m_load"]
    assert max(res.residual_rms.values()) < 1e-7


def test_noisy_data_within_three_standard_errors(truth, run10):
    t, u = run10
    data = simulate_run_log(truth, t, u, noise=NOISE, seed=7)
    res = identify(crane3d.Crane(), data, fit=FIT)
    for n, v in TRUTH.items():
        assert abs(res.estimates[n] - v) <= 3 * res.std_errors[n], n
        assert abs(res.estimates[n] - v) <= 0.01 * v, n
    # the estimated noise levels are those put in (1,000 samples: to a few per cent)
    for n in ("x_M", "y_M"):
        assert res.noise_std[n] == pytest.approx(NOISE["pos"], rel=0.15)
        assert res.residual_rms[n] == pytest.approx(NOISE["pos"], rel=0.1)
    for n in ("beta_x", "beta_y"):
        assert res.residual_rms[n] == pytest.approx(NOISE["angle"], rel=0.1)
    assert res.correlation.shape == (5, 5)
    assert np.allclose(np.diag(res.correlation), 1.0)
    assert np.allclose(res.correlation, res.correlation.T)


def test_standard_errors_match_the_spread_over_noise_draws(truth):
    # 30 draws on a 5 s log: the sample standard deviation of each estimate carries a
    # sampling error of about 13%, the test allows 30%
    t, u = excitation(T=5.0, dt=0.01, seed=0)
    clean = simulate_run_log(truth, t, u)
    rng = np.random.default_rng(11)
    est, se = [], []
    for _ in range(30):
        y = clean.y + rng.normal(0.0, 1.0, clean.y.shape) * np.array(
            [NOISE["pos"], NOISE["pos"], NOISE["angle"], NOISE["angle"]]
        )
        res = identify(crane3d.Crane(), RunLog(t, u, y, clean.outputs), fit=FIT)
        est.append([res.estimates[n] for n in FIT])
        se.append([res.std_errors[n] for n in FIT])
    spread = np.std(est, axis=0, ddof=1)
    predicted = np.mean(se, axis=0)
    for n, s, p in zip(FIT, spread, predicted):
        assert 0.7 < s / p < 1.3, (n, s, p)


@pytest.mark.parametrize(
    "outputs,fit",
    [
        (("beta_x", "beta_y"), ("m_load", "c_x", "c_y")),  # angle sensors only
        (("x_M", "beta_x"), ("m_load", "c_x", "fc_x")),  # one axis
        (("xdot_M", "ydot_M"), ("c_x", "c_y", "fc_x", "fc_y")),  # tachometers
    ],
)
def test_subsets_of_outputs(truth, run10, outputs, fit):
    t, u = run10
    data = bdf_log(truth, t, u, outputs=outputs)
    nominal = crane3d.Crane().params
    start = truth.with_params(**{n: getattr(nominal, n) for n in fit})  # the rest is known
    res = identify(start, data, fit=fit)
    assert set(res.residual_rms) == set(outputs)
    for n in fit:
        assert res.estimates[n] == pytest.approx(TRUTH[n], rel=1e-6), n


@pytest.mark.parametrize("method", ["bdf", "dopri5"])
def test_other_integrators_recover_the_parameters(truth, method):
    # BDF differentiates by CVODES' forward sensitivity equations, DOPRI5 by its own
    # forward mode: both find the truth on data from BDF at rtol 1e-12
    t, u = excitation(T=4.0, dt=0.01)
    data = bdf_log(truth, t, u)
    res = identify(crane3d.Crane(), data, fit=FIT, method=method, rtol=1e-10, atol=1e-12)
    for n, v in TRUTH.items():
        assert res.estimates[n] == pytest.approx(v, rel=1e-5), (method, n)


def test_initial_state_is_fitted_on_request(truth, run10):
    t, u = run10
    x0 = np.array([0.01, -0.02, 0.03, -0.01, 0.0, 0.0, 0.05, 0.0])
    data = bdf_log(truth, t, u, x0=x0)
    start = truth.with_params(m_load=1.0, c_x=100.0)
    res = identify(start, data, fit=("m_load", "c_x"), fit_x0=True)
    assert np.allclose(res.x0, x0, atol=1e-8)
    assert set(res.x0_std_errors) == {f"x0[{i}]" for i in range(8)}
    # the default (rest at the first measured position) cannot explain a swinging start
    bad = identify(start, data, fit=("m_load", "c_x"))
    assert bad.residual_rms["beta_x"] > 100 * res.residual_rms["beta_x"]


def test_progress_and_results(truth, run10):
    t, u = run10
    data = simulate_run_log(truth, t, u, noise=NOISE, seed=2)
    seen = []
    res = identify(crane3d.Crane(), data, fit=FIT, noise=NOISE, progress=seen.append)
    assert [s["iteration"] for s in seen] == list(range(1, res.iterations + 1))
    assert seen[0]["params"] == {n: getattr(crane3d.Crane().params, n) for n in FIT}
    assert seen[-1]["cost"] <= seen[0]["cost"]
    assert res.noise_std["x_M"] == NOISE["pos"]  # given, not estimated
    d = json.loads(json.dumps(res.to_dict()))
    assert d["estimates"] == res.estimates and d["samples"] == len(data)
    assert "m_load" in res.table() and res.wall_time > 0


def test_measurement_files_round_trip(tmp_path, truth, run10):
    t, u = run10
    data = simulate_run_log(truth, t, u, noise=NOISE, seed=1)
    for name in ("log.csv", "log.npz"):
        path = (
            data.to_csv(tmp_path / name) if name.endswith("csv") else data.to_npz(tmp_path / name)
        )
        back = load_run_log(path)
        assert back.outputs == data.outputs
        assert np.array_equal(back.t, data.t) and np.array_equal(back.y, data.y)
        assert np.array_equal(back.u, data.u)
    # extra columns are ignored, missing outputs allowed, column order free
    rows = ["u_y,t,note,beta_y,u_x"] + [
        f"{float(u[k, 1])!r},{float(t[k])!r},x,{float(data.output('beta_y')[k])!r},"
        f"{float(u[k, 0])!r}"
        for k in range(len(t))
    ]
    (tmp_path / "sub.csv").write_text("\n".join(rows) + "\n")
    sub = load_run_log(tmp_path / "sub.csv")
    assert sub.outputs == ("beta_y",) and np.array_equal(
        sub.output("beta_y"), data.output("beta_y")
    )
    assert np.array_equal(sub.u, data.u)


def write(tmp_path, text, name="bad.csv"):
    p = tmp_path / name
    p.write_text(text)
    return p


@pytest.mark.parametrize(
    "text,match",
    [
        ("t,u_x,u_y,x_M\n0,0,0,0\n0.1,0,0,0\n0.1,0,0,0\n", r"strictly increasing: t\[2\]"),
        ("t,u_x,u_y,x_M\n0,0,0,0\n0.1,0,nan,0\n", r"u is not finite at row 1, column u_y"),
        ("t,u_x,u_y,x_M\n0,0,0,0\n0.1,0,0,inf\n", r"y is not finite at row 1, column x_M"),
        ("t,u_x,x_M\n0,0,0\n0.1,0,0\n", r"missing column\(s\) u_y"),
        ("time,u_x,u_y,x_M\n0,0,0,0\n0.1,0,0,0\n", r"missing column\(s\) t\b"),
        ("t,u_x,u_y,alpha\n0,0,0,0\n0.1,0,0,0\n", r"no output columns"),
        ("t,u_x,u_y,x_M\n0,0,0,0\n0.1,0,zero,0\n", r"line 3, column u_y: not a number"),
        ("t,u_x,u_y,x_M\n0,0,0,0\n0.1,0,0\n", r"line 3: 3 fields"),
        ("t,u_x,u_y,x_M\n0,0,0,0\n", r"fewer than two samples"),
        ("", r"empty file"),
    ],
)
def test_bad_files_are_named_errors(tmp_path, text, match):
    with pytest.raises(RunLogError, match=match):
        load_run_log(write(tmp_path, text))


def test_bad_arguments(truth, run10):
    t, u = run10
    data = bdf_log(truth, t[:200], u[:200])
    with pytest.raises(ValueError, match="unknown parameter 'm_lode'"):
        identify(truth, data, fit=("m_lode",))
    with pytest.raises(ValueError, match="twice"):
        identify(truth, data, fit=("c_x", "c_x"))
    with pytest.raises(ValueError, match="method"):
        identify(truth, data, fit=("c_x",), method="rk4")
    with pytest.raises(ValueError, match="noise for x_M is 0"):
        identify(truth, data, fit=("c_x",), noise={"x_M": 0.0})
    with pytest.raises(ValueError, match="must stay > 0"):
        identify(truth, data, fit=("m_load",), bounds={"m_load": (-1.0, 5.0)})
    with pytest.raises(RunLogError, match="shape"):
        RunLog(t, u[:-1], data.y, data.outputs)
    with pytest.raises(RunLogError, match="unknown output 'alpha_x'"):
        RunLog(t[:2], u[:2], np.zeros((2, 1)), ("alpha_x",))
    few = RunLog(t[:3], u[:3], np.zeros((3, 1)), ("x_M",))
    with pytest.raises(IdentificationError, match="3 residuals, not more than the 5 unknowns"):
        identify(truth, few, fit=FIT, fit_x0=False)


def test_undeterminable_parameters_are_named(truth):
    t, u = excitation(T=4.0, dt=0.01)
    u[:, 1] = 0.0  # the cart never moves along y
    data = bdf_log(truth, t, u, outputs=("x_M", "beta_x"))
    with pytest.raises(IdentifiabilityError, match="c_y") as e:
        identify(truth, data, fit=("c_x", "c_y"))
    assert e.value.parameters == ("c_y",)
    # along x alone, cart and bridge only ever appear as their sum C1 = m_cart + m_bridge
    with pytest.raises(IdentifiabilityError, match="cannot tell apart m_cart, m_bridge") as e:
        identify(truth, data, fit=("m_cart", "m_bridge", "c_x"))
    assert set(e.value.parameters) == {"m_cart", "m_bridge"}


def test_a_start_outside_the_domain_is_a_named_error(truth, run10):
    t, u = run10
    data = bdf_log(truth, t, 3 * u)
    # no friction and almost no gravity: the start swings the rope up to the horizontal
    loose = crane3d.Crane().with_params(c_x=0.0, c_y=0.0, fc_x=0.0, fc_y=0.0, g=0.2)
    with pytest.raises(IdentificationError, match="starting point cannot be simulated.*rope"):
        identify(loose, data, fit=("m_load",))


def test_excitation_is_bounded_and_exciting():
    t, u = excitation(T=10.0, dt=0.01, u_max=(10.0, 20.0))
    assert t.shape == (1001,) and u.shape == (1001, 2)
    assert np.abs(u[:, 0]).max() == pytest.approx(10.0) and np.abs(u[:, 1]).max() <= 20.0 + 1e-12
    # interleaved harmonics: the two axes are uncorrelated, neither has a mean
    assert abs(np.corrcoef(u[:, 0], u[:, 1])[0, 1]) < 0.05
    assert abs(u.mean(axis=0)).max() < 0.05 * 20
    t2, p = excitation(T=10.0, dt=0.01, kind="prbs", seed=3)
    assert set(np.unique(p[:, 0])) == {-15.0, 15.0}
    with pytest.raises(ValueError, match="band"):
        excitation(band=(2.0, 1.0))
    with pytest.raises(ValueError, match="kind"):
        excitation(kind="chirp")


def test_cli_simulate_then_identify(tmp_path, capsys):
    data_dir, fit_dir = tmp_path / "data", tmp_path / "fit"
    sets = [f"--set={k}={v}" for k, v in TRUTH.items()]
    assert main(["simulate", "--format", "measurements", "--excitation", "multisine", "--T", "10",
                 "--samples", "1001", "--noise", "pos=0.5e-3,angle=0.1deg", "--seed", "5",
                 "--out", str(data_dir), "--no-plot", *sets]) == 0  # fmt: skip
    log = load_run_log(data_dir / "measurements.csv")
    assert log.outputs == ("x_M", "y_M", "beta_x", "beta_y") and len(log) == 1001
    assert main(["identify", str(data_dir / "measurements.csv"), "--out", str(fit_dir)]) == 0
    captured = capsys.readouterr()
    # progress on stderr, the results on stdout
    assert "iteration   1" in captured.err and "pass 1 iteration" not in captured.out
    assert "std error" in captured.out
    res = json.loads((fit_dir / "identification.json").read_text())
    for n, v in TRUTH.items():
        assert abs(res["estimates"][n] - v) <= 3 * res["std_errors"][n], n
    assert (fit_dir / "identification.png").read_bytes()[:4] == b"\x89PNG"


@pytest.mark.parametrize(
    "args,code,match",
    [
        (["--fit", "m_lod"], 2, "did you mean 'm_load'"),
        (["--fit", ""], 2, "at least one parameter"),
        (["--noise", "pos=abc"], 2, "not a number"),
        (["--noise", "pos=1deg"], 2, "angles only"),
        (["--noise", "pos=0"], 2, "must be > 0"),
        (["--rtol", "-1"], 2, "rtol"),
    ],
)
def test_cli_identify_bad_arguments(tmp_path, capsys, truth, args, code, match):
    path = simulate_run_log(truth, *excitation(T=2.0)).to_csv(tmp_path / "log.csv")
    out = tmp_path / "out"
    assert main(["identify", str(path), "--out", str(out), *args]) == code
    assert match in capsys.readouterr().err
    assert not out.exists()


def test_cli_identify_bad_data_writes_nothing(tmp_path, capsys):
    path = write(tmp_path, "t,u_x,u_y,x_M\n0,0,0,0\n0,0,0,0\n")
    out = tmp_path / "out"
    assert main(["identify", str(path), "--out", str(out)]) == 2  # bad input
    assert "strictly increasing" in capsys.readouterr().err
    assert not out.exists()
    assert main(["simulate", "--noise", "pos=1e-3", "--out", str(out)]) == 2
    assert "--format measurements only" in capsys.readouterr().err
