"""identify and the measurement logs on bad input: arguments that would loop or be
misread, logs that cannot determine anything (rejected before any integration), fits
that end but must not be trusted, unreadable files, and the CLI from a log through
identify to a transfer with the identified crane. Short logs keep every fit fast."""

import importlib
import json
import zipfile

import numpy as np
import pytest

import crane3d
import crane3d.cli.transfer
from crane3d import (
    IdentificationError,
    InsufficientDataError,
    RunLog,
    RunLogError,
    excitation,
    identify,
    load_run_log,
    simulate_run_log,
)
from crane3d.cli import main

# the module, not the function crane3d.identify that the package exports under its name
ident = importlib.import_module("crane3d.identify")
NOISE = {"pos": 0.5e-3, "angle": np.deg2rad(0.1)}


@pytest.fixture(scope="module")
def log():
    """3 s at 50 Hz of the lab crane under a multisine, with sensor noise."""
    t, u = excitation(T=3.0, dt=0.02)
    return simulate_run_log(crane3d.Crane(), t, u, noise=NOISE, seed=3)


@pytest.fixture
def no_integration(monkeypatch):
    """Fails the test if identify integrates at all."""

    def boom(*args, **kwargs):
        raise AssertionError("identify integrated before rejecting the log")

    monkeypatch.setattr(ident._core, "measurement_residuals", boom)


# ---- arguments ----------------------------------------------------------------------------
@pytest.mark.parametrize("bad", [2.5, 3.0, True, "10", None])
def test_max_iterations_must_be_an_integer(log, bad):
    # SciPy's evaluation counter never equals 2.5: without the check the fit never stops
    with pytest.raises(TypeError, match=r"max_iterations must be a positive integer"):
        identify(crane3d.Crane(), log, fit="m_load", max_iterations=bad)


def test_max_iterations_range_and_numpy_integers(log):
    with pytest.raises(ValueError, match="max_iterations must be >= 1, got 0"):
        identify(crane3d.Crane(), log, fit="m_load", max_iterations=0)
    res = identify(crane3d.Crane(), log, fit="m_load", max_iterations=np.int64(1))
    assert res.evaluations <= 3  # one per pass, and the final point


def test_a_single_name_is_one_name(log):
    res = identify(crane3d.Crane(), log, fit="m_load")
    assert res.names == ("m_load",)
    one = RunLog(log.t, log.u, log.output("x_M"), outputs="x_M")
    assert one.outputs == ("x_M",) and one.y.shape == (len(log), 1)
    assert log.select("beta_x").outputs == ("beta_x",)
    with pytest.raises(TypeError, match="fit must hold names"):
        identify(crane3d.Crane(), log, fit=("m_load", 3))


def test_bounds_keys_must_name_fitted_parameters(log):
    with pytest.raises(ValueError, match=r"bounds: 'm_lod' is not a parameter.*m_load, c_x"):
        identify(crane3d.Crane(), log, fit=("m_load", "c_x"), bounds={"m_lod": (0.5, 2.0)})
    with pytest.raises(ValueError, match=r"bounds: 'c_y' is not fitted.*m_load"):
        identify(crane3d.Crane(), log, fit="m_load", bounds={"c_y": (10.0, 200.0)})
    with pytest.raises(ValueError, match=r"bounds for m_load: need a pair"):
        identify(crane3d.Crane(), log, fit="m_load", bounds={"m_load": 2.0})


@pytest.mark.parametrize(
    "noise,error,match",
    [
        ({"pos": 1e300}, ValueError, r"noise: pos = 1e\+300 m is no sensor's noise"),
        ({"angle": 5.0}, ValueError, r"noise: angle = 5 rad is no sensor's noise"),
        ({"x_M": 1e-300}, ValueError, r"noise for x_M is 1e-300 m, below"),
        ({"pos": "0.5mm"}, TypeError, r"noise: pos must be a number"),
        ({"pos": float("nan")}, ValueError, r"noise: pos must be finite"),
        ([0.5e-3], TypeError, r"noise must be a dict"),
    ],
)
def test_noise_argument_is_checked_itself(log, no_integration, noise, error, match):
    with pytest.raises(error, match=match):
        identify(crane3d.Crane(), log, fit="m_load", noise=noise)


# ---- logs that cannot determine anything --------------------------------------------------
def test_constant_forces_and_still_outputs_are_rejected_up_front(no_integration):
    # 5 N against the lab crane's Coulomb friction of 5 N / 7.5 N: nothing moves
    t = np.arange(501) * 0.02
    u = np.full((501, 2), 5.0)
    still = RunLog(t, u, np.zeros((501, 4)), ("x_M", "y_M", "beta_x", "beta_y"))
    with pytest.raises(InsufficientDataError, match="no measured output varies") as e:
        identify(crane3d.Crane(), still)
    assert e.value.reason == "no_variation"
    assert e.value.parameters[:5] == ("m_load", "c_x", "c_y", "fc_x", "fc_y")
    # the same with sensor noise on top: still no motion beyond the noise
    rng = np.random.default_rng(0)
    noisy = RunLog(t, u, rng.normal(0.0, 1e-3, (501, 4)), still.outputs)
    with pytest.raises(InsufficientDataError, match="no measured output varies"):
        identify(crane3d.Crane(), noisy)


@pytest.mark.parametrize("K", [2, 3, 9])
def test_too_few_samples_are_rejected_up_front(log, no_integration, K):
    short = RunLog(log.t[:K], log.u[:K], log.y[:K], log.outputs)
    with pytest.raises(InsufficientDataError, match="too short|not more than") as e:
        identify(crane3d.Crane(), short, fit="m_load")
    assert e.value.reason == "too_few_samples"


def test_too_few_samples_for_many_unknowns(log, no_integration):
    short = RunLog(log.t[:12], log.u[:12], log.y[:12], log.outputs)
    # 5 parameters and 8 initial states: 13 unknowns need more than 12 samples
    with pytest.raises(InsufficientDataError, match="12 samples is too short to fit 13"):
        identify(crane3d.Crane(), short, fit_x0=True)


def test_zero_controls_from_rest_are_rejected_up_front(no_integration):
    t = np.arange(201) * 0.02
    y = np.column_stack([0.1 * np.sin(t), np.zeros_like(t)])  # moves, but nothing drives it
    data = RunLog(t, np.zeros((201, 2)), y, ("x_M", "beta_x"))
    with pytest.raises(InsufficientDataError, match="controls are zero throughout") as e:
        identify(crane3d.Crane(), data, fit="c_x")
    assert e.value.reason == "no_excitation"


def test_the_integration_work_is_bounded(log, monkeypatch):
    # the budget, shrunk to the start's own evaluation: the fit stops with a named error
    # instead of integrating on (in real use: trial parameters that make the model stiff)
    monkeypatch.setattr(ident, "_BUDGET_FACTOR", 1)
    monkeypatch.setattr(ident, "_MIN_BUDGET", 1)
    start = crane3d.Crane().with_params(m_load=3.0)
    with pytest.raises(IdentificationError, match="used up its integration budget"):
        identify(start, log, fit="m_load")
    # a start that needs more steps than any crane: named, not integrated for minutes
    monkeypatch.setattr(ident, "_START_STEPS_PER_SAMPLE", 1)
    monkeypatch.setattr(ident, "_START_STEPS_PER_SECOND", 1)
    monkeypatch.setattr(ident, "_MIN_STEPS", 10)
    with pytest.raises(IdentificationError, match="starting point cannot be simulated.*stiff"):
        identify(start, log, fit="m_load")


# ---- fits that end but must not be trusted ------------------------------------------------
def test_a_misfit_is_not_a_success(log):
    # a start far below the true rope length (0.5 m) ends in a wrong basin; its residuals
    # on the angles are tens of times the noise, which the second pass would otherwise
    # absorb by re-estimating the noise from them
    res = identify(crane3d.Crane(rope_length=0.05), log, fit="rope_length")
    assert abs(res.estimates["rope_length"] - 0.5) > 0.1
    assert res.success is False
    assert "the residuals of beta_x" in res.message and "does not explain" in res.message
    assert res.problems and res.to_dict()["problems"] == list(res.problems)
    good = identify(crane3d.Crane(), log, fit="rope_length")
    assert good.success and good.problems == ()
    assert abs(good.estimates["rope_length"] - 0.5) < 3 * good.std_errors["rope_length"]


def test_residuals_far_above_the_stated_noise_are_not_a_success(log):
    # noise stated ten times below the real one: the fit cannot be trusted as stated
    res = identify(
        crane3d.Crane(), log, fit="m_load", noise={"pos": 0.5e-4, "angle": np.deg2rad(0.01)}
    )
    assert not res.success and "given" in res.message
    assert identify(crane3d.Crane(), log, fit="m_load", noise=NOISE).success


def test_an_estimate_at_its_bound_is_not_a_success(log):
    # the truth is 1 kg; a lower bound of 1.5 kg pins the estimate there
    res = identify(crane3d.Crane(m_load=2.0), log, fit="m_load", bounds={"m_load": (1.5, 5.0)})
    assert res.estimates["m_load"] == pytest.approx(1.5)
    assert not res.success and "m_load ends at its bound 1.5" in res.message


# ---- logs checked on construction ---------------------------------------------------------
def test_encoder_angles_outside_the_domain(log):
    y = log.y.copy()
    y[7, 2] = 3.0  # degrees logged as radians, or a corrupt cell
    with pytest.raises(RunLogError, match=r"row 7, column beta_x is 3.*\(-pi/2, pi/2\)") as e:
        RunLog(log.t, log.u, y, log.outputs)
    assert (e.value.column, e.value.row, e.value.value) == ("beta_x", 7, 3.0)


@pytest.mark.parametrize("column,value", [(0, 1e300), (1, -2e4)])
def test_non_physical_positions(log, column, value):
    y = log.y.copy()
    y[4, column] = value
    with pytest.raises(RunLogError, match="no crane reaches that") as e:
        RunLog(log.t, log.u, y, log.outputs)
    assert (e.value.column, e.value.row) == (log.outputs[column], 4)


def test_non_physical_controls(log):
    u = log.u.copy()
    u[2, 1] = 1e300
    with pytest.raises(RunLogError, match="row 2, column u_y") as e:
        RunLog(log.t, u, log.y, log.outputs)
    assert e.value.column == "u_y"


def test_a_bad_cell_in_a_file_names_the_file(tmp_path, log):
    y = log.y.copy()
    path = log.to_csv(tmp_path / "log.csv")
    text = path.read_text().splitlines()
    cells = text[5].split(",")
    cells[5] = "3.0"  # beta_x of sample 4
    text[5] = ",".join(cells)
    path.write_text("\n".join(text) + "\n")
    with pytest.raises(RunLogError, match=r"log\.csv: .*row 4, column beta_x") as e:
        load_run_log(path)
    assert e.value.row == 4 and e.value.column == "beta_x"
    del y


# ---- reprs --------------------------------------------------------------------------------
def test_short_reprs(log):
    res = identify(crane3d.Crane(), log, fit="m_load", noise=NOISE)
    text = repr(res)
    assert "array(" not in text and len(text) < 400
    assert "m_load=" in text and "success=True" in text and "151 samples" in text
    assert repr(log) == (
        "RunLog(151 samples over 0 .. 3 s, u (K, 2), outputs x_M, y_M, beta_x, beta_y)"
    )


# ---- files --------------------------------------------------------------------------------
def _csv_text(log):
    rows = ["t,u_x,u_y," + ",".join(log.outputs)]
    rows += [",".join(repr(float(v)) for v in (t, *u, *y)) for t, u, y in zip(log.t, log.u, log.y)]
    return "\n".join(rows) + "\n"


@pytest.mark.parametrize(
    "name,make",
    [
        ("bom.csv", lambda text: ("\ufeff" + text).encode("utf-8")),
        ("utf16.csv", lambda text: text.encode("utf-16")),
        ("comment.csv", lambda text: ("# logged on the lab crane, 50 Hz\n" + text).encode()),
        ("savetxt.csv", lambda text: ("# " + text).encode()),  # np.savetxt's header style
    ],
)
def test_legitimate_csv_variants_are_read(tmp_path, log, name, make):
    path = tmp_path / name
    path.write_bytes(make(_csv_text(log)))
    back = load_run_log(path)
    assert back.outputs == log.outputs
    assert np.array_equal(back.t, log.t) and np.array_equal(back.y, log.y)


def _npz_object(path):
    np.savez(path, t=np.array([0.0, 1.0], dtype=object), u_x=np.zeros(2), u_y=np.zeros(2))


BAD_FILES = [
    (
        "latin1.csv",
        lambda log, p: p.write_bytes("t,u_x,u_y,x_M,note\n0,0,0,0,caf\xe9\n".encode("latin-1")),
        "not UTF-8 text",
    ),  # noqa: E501
    ("binary.csv", lambda log, p: p.write_bytes(bytes(range(256)) * 4), "a binary file"),
    ("text.npz", lambda log, p: p.write_text(_csv_text(log)), "not an .npz archive"),
    ("truncated.npz", lambda log, p: p.write_bytes(log.to_npz(p).read_bytes()[:700]), "npz"),
    ("objects.npz", lambda log, p: _npz_object(p), "Python objects"),
    ("renamed.npz", lambda log, p: p.write_bytes(_npy_bytes(p)), "a single .npy array"),
    ("npy.csv", lambda log, p: p.write_bytes(_npy_bytes(p)), "a NumPy file"),
    ("zip.npz", lambda log, p: zipfile.ZipFile(p, "w").close(), "missing column"),
]


def _npy_bytes(p):
    q = p.with_name("x.npy")
    np.save(q, np.zeros((3, 4)))
    return q.read_bytes()


@pytest.mark.parametrize("name,make,match", BAD_FILES, ids=[b[0] for b in BAD_FILES])
def test_unreadable_files_are_measurement_errors(tmp_path, log, capsys, name, make, match):
    path = tmp_path / name
    make(log, path)
    with pytest.raises(RunLogError, match=match) as e:
        load_run_log(path)
    assert name in str(e.value)
    out = tmp_path / "out"
    assert main(["identify", str(path), "--out", str(out), "--quiet", "--no-plot"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("crane3d: error: ") and err.count("\n") == 1 and name in err
    assert not out.exists()


def test_a_directory_is_named_as_such(tmp_path):
    with pytest.raises(RunLogError, match="a directory, not a log file"):
        load_run_log(tmp_path)
    with pytest.raises(RunLogError, match="no such file"):
        load_run_log(tmp_path / "missing.csv")


def test_cli_rejects_an_unexcited_log_as_bad_input(tmp_path, capsys):
    t = np.arange(301) * 0.02
    still = RunLog(t, np.full((301, 2), 5.0), np.zeros((301, 4)), crane3d.SENSOR_NAMES)
    path = still.to_csv(tmp_path / "still.csv")
    out = tmp_path / "out"
    assert main(["identify", str(path), "--out", str(out), "--no-plot"]) == 2
    assert "no measured output varies" in capsys.readouterr().err
    assert not out.exists()


# ---- the CLI chain: a log, identify, then a transfer with the identified crane -----------
class _Captured(Exception):
    pass


@pytest.fixture
def capture_transfer_crane(monkeypatch):
    seen = {}

    def compare(crane, *args, **kwargs):
        seen["crane"] = crane
        raise _Captured

    monkeypatch.setattr(crane3d.cli.transfer, "compare_transfers", compare)
    return seen


def _transfer(*args):
    return ["transfer", "--T", "1", "--N", "4", "--settle", "0.5", "--quiet", "--no-plot", *args]


def test_cli_identify_then_transfer_and_simulate(tmp_path, capsys, capture_transfer_crane):
    data, fit = tmp_path / "data", tmp_path / "fit"
    assert main(["simulate", "--format", "measurements", "--excitation", "multisine", "--T", "3",
                 "--samples", "151", "--noise", "pos=0.5e-3,angle=0.1deg", "--seed", "2",
                 "--set", "m_load=1.4", "--set", "rope_length=0.6", "--out", str(data),
                 "--no-plot"]) == 0  # fmt: skip
    assert main(["identify", str(data / "measurements.csv"), "--fit", "m_load", "--set",
                 "rope_length=0.6", "--out", str(fit), "--no-plot", "--quiet"]) == 0  # fmt: skip
    result = json.loads((fit / "identification.json").read_text())
    m_load = result["estimates"]["m_load"]
    assert abs(m_load - 1.4) < 3 * result["std_errors"]["m_load"]
    params = fit / "identification.json"
    with pytest.raises(_Captured):
        main(_transfer("--params", str(params)))
    crane = capture_transfer_crane["crane"]
    # the estimate, and the fixed parameters the fit was made with
    assert crane.params.m_load == m_load and crane.params.rope_length == 0.6
    with pytest.raises(_Captured):
        main(_transfer("--params", str(params), "--set", "m_load=2"))
    assert capture_transfer_crane["crane"].params.m_load == 2.0  # --set wins
    # simulate with --params runs the crane that --set with the same values gives
    capsys.readouterr()
    sim = ["simulate", "--T", "1", "--N", "10", "--samples", "11", "--no-plot"]
    assert main([*sim, "--params", str(params), "--out", str(tmp_path / "a")]) == 0
    assert main([*sim, "--set", f"m_load={m_load!r}", "--set", "rope_length=0.6",
                 "--out", str(tmp_path / "b")]) == 0  # fmt: skip
    a = (tmp_path / "a" / "trajectory.csv").read_text()
    assert a == (tmp_path / "b" / "trajectory.csv").read_text()


def test_cli_params_plain_object_and_errors(tmp_path, capsys, capture_transfer_crane):
    plain = tmp_path / "plain.json"
    plain.write_text(json.dumps({"m_load": 2.5, "rope_length": 0.7, "friction": "viscous"}))
    with pytest.raises(_Captured):
        main(_transfer("--params", str(plain)))
    p = capture_transfer_crane["crane"].params
    assert (p.m_load, p.rope_length, p.friction) == (2.5, 0.7, "viscous")
    cases = [
        ({"m_lod": 2.0}, "did you mean 'm_load'"),
        ({"m_load": "heavy"}, "m_load must be a number"),
        ([1, 2], "must hold a JSON object"),
        ({"estimates": {"m_load": 1.2}, "success": False, "message": "x"}, "did not succeed"),
    ]
    for obj, match in cases:
        plain.write_text(json.dumps(obj))
        assert main(_transfer("--params", str(plain))) == 2
        assert match in capsys.readouterr().err
    plain.write_text("{not json")
    assert main(_transfer("--params", str(plain))) == 2
    assert "not valid JSON" in capsys.readouterr().err
    assert main(_transfer("--params", str(tmp_path / "none.json"))) == 2
    assert "does not exist" in capsys.readouterr().err
