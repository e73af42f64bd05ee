"""The CLI on bad input: every user error is one line on stderr, exit code 2 (usage) or 1
(the run failed), no traceback, nothing computed before the input is accepted and no file
left behind."""

import os
import subprocess
import sys

import pytest

import crane3d
import crane3d.cli.transfer
import crane3d.integrate
import crane3d.planning.studies
from crane3d.cli import main

DIR = object()  # a directory instead of a file
DEEP_JSON = "[" * 100_000 + "]" * 100_000
DEEP_TOML = "x = " + "[" * 100_000 + "]" * 100_000
GRID4 = "t_grid = [0.0, 1.0, 2.0, 3.0, 4.0]\n"


def sim(*args):
    return ["simulate", "--T", "0.2", "--N", "2", "--samples", "5", "--no-plot", *args]


def cfg(name, text, *args):
    """simulate with the config file `name` holding `text` (T and N from the file)."""
    return (
        ["simulate", "--config", "{d}/" + name, "--samples", "5", "--no-plot", *args],
        {name: text},
    )


def tr(*args):
    return ["transfer", "--T", "1", "--N", "4", "--settle", "0.5", "--quiet", "--no-plot", *args]


# (id, argv or (argv, files), exit code, text the message must contain)
CASES = [
    # the command line itself
    ("no-command", [], 2, "command is required"),
    ("unknown-command", ["bogus"], 2, "invalid choice"),
    ("unknown-top-option", ["--bogus"], 2, "unrecognized arguments"),
    ("unknown-option", sim("--bogus"), 2, "unrecognized arguments"),
    ("T-no-value", ["simulate", "--T"], 2, "expected one argument"),
    ("T-text", sim("--T", "abc"), 2, "not a number"),
    ("T-inf", sim("--T", "inf"), 2, "--T must be finite"),
    ("T-minus-inf", sim("--T=-inf"), 2, "--T must be finite"),
    ("T-nan", sim("--T", "nan"), 2, "--T must be finite"),
    ("T-zero", sim("--T", "0"), 2, "--T must be > 0"),
    ("T-negative", sim("--T", "-1"), 2, "--T must be > 0"),
    ("T-huge", sim("--T", "1e9"), 2, "--T must be <="),
    ("N-text", sim("--N", "abc"), 2, "not an integer"),
    ("N-fraction", sim("--N", "1.5"), 2, "not an integer"),
    ("N-zero", sim("--N", "0"), 2, "--N must be between"),
    ("N-negative", sim("--N", "-3"), 2, "--N must be between"),
    ("N-int32-overflow", sim("--N", "2147483648"), 2, "--N must be between"),
    ("N-too-many", sim("--N", "100001"), 2, "--N must be between"),
    ("samples-zero", sim("--samples", "0"), 2, "--samples must be between"),
    ("samples-one", sim("--samples", "1"), 2, "--samples must be between"),
    ("samples-negative", sim("--samples", "-5"), 2, "--samples must be between"),
    ("samples-huge", sim("--samples", "100000000"), 2, "--samples must be between"),
    ("samples-text", sim("--samples", "many"), 2, "not an integer"),
    ("rtol-zero", sim("--rtol", "0"), 2, "--rtol must be > 0"),
    ("rtol-negative", sim("--rtol", "-1"), 2, "--rtol must be > 0"),
    ("rtol-nan", sim("--rtol", "nan"), 2, "--rtol must be finite"),
    ("rtol-one", sim("--rtol", "1"), 2, "--rtol must be <="),
    ("rtol-tiny", sim("--rtol", "1e-20"), 2, "rtol must be >= 1e-14"),
    ("atol-zero", sim("--atol", "0"), 2, "--atol must be > 0"),
    ("atol-inf", sim("--atol", "inf"), 2, "--atol must be finite"),
    ("atol-negative", sim("--atol=-1e-3"), 2, "--atol must be > 0"),
    ("atol-big", sim("--atol", "2"), 2, "--atol must be <="),
    ("method-unknown", sim("--method", "rk4"), 2, "invalid choice"),
    ("format-unknown", sim("--format", "xls"), 2, "invalid choice"),
    # --set
    ("set-no-equals", sim("--set", "m_load"), 2, "NAME=VALUE"),
    ("set-no-name", sim("--set", "=3"), 2, "NAME=VALUE"),
    ("set-negative-mass", sim("--set", "m_load=-1"), 2, "m_load"),
    ("set-zero-mass", sim("--set", "m_load=0"), 2, "'m_load' = 0 must be > 0"),
    ("set-nan", sim("--set", "m_load=nan"), 2, "m_load must be finite"),
    ("set-inf", sim("--set", "m_cart=inf"), 2, "m_cart must be finite"),
    ("set-text", sim("--set", "m_load=heavy"), 2, "m_load must be a number"),
    ("set-unknown", sim("--set", "bogus=1"), 2, "unknown crane parameter"),
    ("set-typo", sim("--set", "mload=1"), 2, "did you mean 'm_load'"),
    ("set-friction-unknown", sim("--set", "friction=coulomb"), 2, "friction must be one of"),
    ("set-friction-number", sim("--set", "friction=5"), 2, "friction must be one of"),
    ("set-actuator-yes", sim("--set", "actuator=yes"), 2, "actuator must be true or false"),
    ("set-actuator-one", sim("--set", "actuator=1"), 2, "actuator must be true or false"),
    ("set-actuator-default-U", sim("--set", "actuator=true"), 2, "normalised"),
    ("set-rope-zero", sim("--set", "rope_length=0"), 2, "'rope_length' = 0 must be > 0"),
    ("set-g-negative", sim("--set", "g=-9.81"), 2, "'g' = -9.81"),
    ("set-v-eps-zero", sim("--set", "v_eps=0"), 2, "v_eps"),
    ("set-c-negative", sim("--set", "c_x=-1"), 2, "c_x"),
    ("set-gain-zero", sim("--set", "gain_x=0"), 2, "gain_x"),
    # --format measurements
    (
        "excitation-too-short",
        sim(
            "--format", "measurements", "--excitation", "multisine", "--T", "0.01", "--samples", "3"
        ),
        2,
        "--excitation multisine over --T 0.01 s with --samples 3",
    ),  # fmt: skip
    (
        "excitation-too-coarse",
        sim("--format", "measurements", "--excitation", "prbs", "--T", "10", "--samples", "11"),
        2,
        "a sample every 0.25 s or less",
    ),
    # the config file
    ("config-missing", sim("--config", "{d}/none.toml"), 2, "does not exist"),
    ("config-directory", (sim("--config", "{d}/dir.toml"), {"dir.toml": DIR}), 2, "directory"),
    ("config-suffix", (sim("--config", "{d}/c.yaml"), {"c.yaml": "T: 1"}), 2, ".toml or .json"),
    ("json-syntax", cfg("c.json", '{"T": 1,'), 2, "not valid JSON"),
    ("toml-syntax", cfg("c.toml", "T = = 1"), 2, "not valid TOML"),
    ("json-list", cfg("c.json", "[1, 2]"), 2, "got a list"),
    ("json-number", cfg("c.json", "5"), 2, "got a int"),
    ("json-string", cfg("c.json", '"T"'), 2, "got a str"),
    ("json-deep", cfg("c.json", DEEP_JSON), 2, "nested too deeply"),
    ("toml-deep", cfg("c.toml", DEEP_TOML), 2, "nested too deeply"),
    ("json-nan", cfg("c.json", '{"T": NaN}'), 2, "not valid JSON"),
    ("not-utf8", cfg("c.toml", b"T = 1 # \xff\xfe"), 2, "cannot read config"),
    ("key-Tt", cfg("c.toml", "Tt = 5"), 2, "unknown config key 'Tt' (did you mean 'T'?)"),
    ("key-x_0", cfg("c.toml", "x_0 = [0]"), 2, "unknown config key 'x_0'"),
    ("key-bogus", cfg("c.json", '{"bogus": 1}'), 2, "unknown config key 'bogus'"),
    ("T-string", cfg("c.toml", 'T = "5"'), 2, "T must be a number, got '5'"),
    ("T-bool", cfg("c.toml", "T = true"), 2, "T must be a number"),
    ("T-list", cfg("c.toml", "T = [5]"), 2, "T must be a number"),
    ("T-zero-cfg", cfg("c.toml", "T = 0"), 2, "T must be > 0"),
    ("T-negative-cfg", cfg("c.toml", "T = -1.0"), 2, "T must be > 0"),
    ("T-nan-cfg", cfg("c.toml", "T = nan"), 2, "T must be finite"),
    ("T-inf-cfg", cfg("c.toml", "T = inf"), 2, "T must be finite"),
    ("T-overflow-json", cfg("c.json", '{"T": 1e400}'), 2, "T must be finite"),
    ("N-fraction-cfg", cfg("c.toml", "N = 1.7"), 2, "N must be an integer, got 1.7"),
    ("N-float-cfg", cfg("c.toml", "N = 2.0"), 2, "N must be an integer"),
    ("N-string-cfg", cfg("c.toml", 'N = "10"'), 2, "N must be an integer"),
    ("N-bool-cfg", cfg("c.toml", "N = true"), 2, "N must be an integer"),
    ("N-zero-cfg", cfg("c.toml", "N = 0"), 2, "N must be between"),
    ("N-huge-cfg", cfg("c.json", '{"N": 1000000000000}'), 2, "N must be between"),
    ("t_grid-scalar", cfg("c.toml", "t_grid = 5.0"), 2, "t_grid must be a list"),
    ("t_grid-empty", cfg("c.toml", "t_grid = []"), 2, "t_grid must have between 2"),
    ("t_grid-one", cfg("c.toml", "t_grid = [0.0]"), 2, "t_grid must have between 2"),
    ("t_grid-decreasing", cfg("c.toml", "t_grid = [0, 2, 1]"), 2, "strictly increasing"),
    ("t_grid-repeated", cfg("c.toml", "t_grid = [0, 1, 1]"), 2, "strictly increasing"),
    ("t_grid-string", cfg("c.toml", 't_grid = [0, "1"]'), 2, "t_grid must hold numbers"),
    ("t_grid-nan", cfg("c.toml", "t_grid = [0, nan]"), 2, "t_grid must be finite"),
    ("t_grid-nested", cfg("c.toml", "t_grid = [[0, 1]]"), 2, "t_grid must hold numbers"),
    ("t_grid-huge", cfg("c.toml", "t_grid = [0, 1e9]"), 2, "t_grid must span at most"),
    ("T-vs-t_grid", cfg("c.toml", "T = 2\n" + GRID4), 2, "T = 2 s but t_grid spans 4 s"),
    ("flag-T-vs-t_grid", cfg("c.toml", GRID4, "--T", "2"), 2, "--T = 2 s but t_grid spans 4"),
    ("N-vs-t_grid", cfg("c.toml", "N = 3\n" + GRID4), 2, "t_grid has 5 times but N = 3"),
    ("flag-N-vs-t_grid", cfg("c.toml", GRID4, "--N", "3"), 2, "t_grid has 5 times"),
    ("U-width", cfg("c.json", '{"U": [[1, 2, 3]]}'), 2, "U must be a list of rows"),
    ("U-scalar", cfg("c.json", '{"U": 5}'), 2, "U must be a list of rows"),
    ("U-flat", cfg("c.json", '{"U": [1, 2]}'), 2, "U must be a list of rows"),
    ("U-empty", cfg("c.json", '{"U": []}'), 2, "U must have between 1"),
    ("U-string", cfg("c.json", '{"U": [[1, "a"]]}'), 2, "U must hold numbers"),
    ("U-bool", cfg("c.json", '{"U": [[1, true]]}'), 2, "U must hold numbers"),
    ("U-inf", cfg("c.toml", "U = [[1, inf]]"), 2, "U must be finite"),
    ("U-vs-N", cfg("c.json", '{"N": 3, "U": [[1, 2], [3, 4]]}'), 2, "U has 2 rows but N = 3"),
    ("U-vs-flag-N", cfg("c.json", '{"U": [[1, 2], [3, 4]]}', "--N", "3"), 2, "but --N = 3"),
    ("U-vs-t_grid", cfg("c.json", '{"U": [[1, 2]], "t_grid": [0, 1, 2]}'), 2, "t_grid has 3"),
    ("x0-length", cfg("c.toml", "x0 = [0, 0]"), 2, "x0 must have 8 entries"),
    ("x0-string", cfg("c.toml", 'x0 = ["0", 0, 0, 0, 0, 0, 0, 0]'), 2, "x0 must hold numbers"),
    ("x0-scalar", cfg("c.toml", "x0 = 5"), 2, "x0 must be a list"),
    ("x0-nan", cfg("c.toml", "x0 = [0, 0, nan, 0, 0, 0, 0, 0]"), 2, "x0 must be finite"),
    ("x0-angle", cfg("c.toml", "x0 = [0, 0, 1.6, 0, 0, 0, 0, 0]"), 2, "outside the model's"),
    ("x0-horizontal", cfg("c.toml", "x0 = [0, 0, 1.2, 1.2, 0, 0, 0, 0]"), 2, "rope_horizontal"),
    ("params-scalar", cfg("c.toml", "params = 5"), 2, "params in the config must be a table"),
    ("params-unknown", cfg("c.toml", "[params]\nmass = 1"), 2, "unknown crane parameter"),
    ("params-string", cfg("c.toml", '[params]\nm_load = "1"'), 2, "m_load must be a number"),
    ("params-negative", cfg("c.toml", "[params]\nm_load = -1"), 2, "'m_load' = -1 must be"),
    ("params-bool-mass", cfg("c.toml", "[params]\nm_load = true"), 2, "m_load must be a number"),
    ("params-friction-5", cfg("c.toml", "[params]\nfriction = 5"), 2, "friction must be one"),
    ("params-actuator-1", cfg("c.toml", "[params]\nactuator = 1"), 2, "actuator must be true"),
    ("params-actuator-U", cfg("c.toml", "[params]\nactuator = true"), 2, "normalised"),
    ("method-cfg", cfg("c.toml", 'method = "rk4"'), 2, "method must be one of"),
    ("method-number", cfg("c.toml", "method = 5"), 2, "method must be one of"),
    ("rtol-string", cfg("c.toml", 'rtol = "1e-8"'), 2, "rtol must be a number"),
    ("rtol-zero-cfg", cfg("c.toml", "rtol = 0"), 2, "rtol must be > 0"),
    ("atol-negative-cfg", cfg("c.toml", "atol = -1.0"), 2, "atol must be > 0"),
    ("x_ref", cfg("c.toml", "x_ref = [1, 0, 0, 0, 0, 0, 0, 0]"), 2, "'x_ref' does not apply"),
    ("json-empty-file", cfg("c.json", ""), 2, "not valid JSON"),
    ("config-empty-name", sim("--config", ""), 2, ".toml or .json"),
    ("set-empty-value", sim("--set", "m_load="), 2, "m_load must be a number"),
    ("set-bool-mass", sim("--set", "m_load=true"), 2, "m_load must be a number"),
    ("N-negative-cfg", cfg("c.toml", "N = -4"), 2, "N must be between"),
    ("x0-ragged-U", cfg("c.json", '{"U": [[1, 2], [3]]}'), 2, "U must be a list of rows"),
    # where the outputs go
    ("out-is-file", (sim("--out", "{d}/f"), {"f": "x"}), 2, "exists and is not a directory"),
    ("out-under-file", (sim("--out", "{d}/f/sub"), {"f": "x"}), 2, "is not a directory"),
    ("out-proc", sim("--out", "/proc/crane3d-test/out"), 2, "is not writable"),
    ("out-empty", sim("--out", ""), 2, "--out must be a directory name"),
    ("out-dev-null", sim("--out", "/dev/null"), 2, "exists and is not a directory"),
    # transfer
    ("tr-T-zero", tr("--T", "0"), 2, "--T must be > 0"),
    ("tr-T-inf", tr("--T", "inf"), 2, "--T must be finite"),
    ("tr-T-huge", tr("--T", "1e4"), 2, "--T must be <="),
    ("tr-N-too-many", tr("--N", "10001"), 2, "--N must be between 2 and 10000"),
    ("tr-N-one", tr("--N", "1"), 2, "--N must be between 2"),
    ("tr-N-overflow", tr("--N", "2147483648"), 2, "--N must be between"),
    ("tr-N-text", tr("--N", "ten"), 2, "not an integer"),
    ("tr-settle-zero", tr("--settle", "0"), 2, "--settle must be > 0"),
    ("tr-settle-negative", tr("--settle", "-1"), 2, "--settle must be > 0"),
    ("tr-settle-nan", tr("--settle", "nan"), 2, "--settle must be finite"),
    ("tr-settle-huge", tr("--settle", "1e6"), 2, "--settle must be <="),
    ("tr-u-max-zero", tr("--u-max", "0"), 2, "--u-max must be > 0"),
    ("tr-u-max-negative", tr("--u-max", "-5"), 2, "--u-max must be > 0"),
    ("tr-u-max-inf", tr("--u-max", "inf"), 2, "--u-max must be finite"),
    ("tr-start-one-value", ["transfer", "--start", "0"], 2, "expected 2 arguments"),
    ("tr-start-nan", tr("--start", "nan", "0"), 2, "--start must be finite"),
    ("tr-target-inf", tr("--target", "inf", "0"), 2, "--target must be finite"),
    ("tr-set-mass", tr("--set", "m_load=-1"), 2, "'m_load' = -1 must be"),
    ("tr-set-friction", tr("--set", "friction=coulomb"), 2, "friction must be one of"),
    ("tr-set-unknown", tr("--set", "Tt=1"), 2, "unknown crane parameter"),
    ("tr-out-is-file", (tr("--out", "{d}/f"), {"f": "x"}), 2, "exists and is not a directory"),
    ("tr-out-proc", tr("--out", "/proc/crane3d-test/out"), 2, "is not writable"),
    ("tr-animation-no-animation", tr("--animation", "mp4", "--no-animation"), 2, "cannot apply"),
    ("tr-animation-no-plot", tr("--animation", "gif"), 2, "cannot apply with --no-plot"),
    ("tr-animation-unknown", tr("--animation", "avi"), 2, "invalid choice"),
    ("tr-robust-syntax", tr("--robust", "rope_length=0.4"), 2, "--robust expects NAME=LO:HI"),
    ("tr-robust-text", tr("--robust", "m_load=a:b"), 2, "needs numbers"),
    ("tr-robust-unknown", tr("--robust", "rope=0.4:0.6"), 2, "unknown parameter 'rope'"),
    ("tr-robust-inverted", tr("--robust", "rope_length=0.6:0.4"), 2, "inverted"),
    ("tr-robust-invalid", tr("--robust", "m_load=-1:1"), 2, "invalid crane"),
    ("tr-robust-samples-zero", tr("--robust", "m_load=1:2", "--samples", "0"), 2, "--samples"),
    ("tr-samples-alone", tr("--samples", "3"), 2, "--samples applies with --robust only"),
    ("tr-objective-alone", tr("--objective", "worst"), 2, "applies with --robust only"),
    ("tr-objective-unknown", tr("--objective", "median"), 2, "invalid choice"),
    ("tr-T-min-typo", tr("--T", "mini"), 2, "not a number"),
    ("tr-sway-tol-zero", tr("--T", "min", "--sway-tol", "0"), 2, "--sway-tol must be > 0"),
    ("tr-error-tol-nan", tr("--T", "min", "--error-tol", "nan"), 2, "--error-tol must be"),
    ("tr-robust-twice", tr("--robust", "m_load=1:2,m_load=1:3"), 2, "names 'm_load' twice"),
    ("tr-T-min-N", ["transfer", "--T", "min", "--N", "40", "--quiet"], 2, "--N does not apply"),
    ("tr-T-min-samples", ["transfer", "--T", "min", "--samples", "3"], 2, "with --robust only"),
    ("tr-robust-cap", tr("--robust", "m_load=1:2,c_x=90:99", "--samples", "50"), 2, "more than"),
    # failures of the run itself: the input was fine
    ("run-leaves-domain", cfg("c.json", '{"T": 1, "U": [[1e6, 1e6]]}'), 1, "left the model's"),
    (
        "run-leaves-domain-plot",
        (
            ["simulate", "--config", "{d}/c.json", "--out", "{d}/new/out"],
            {"c.json": '{"T": 1, "U": [[1e6, 1e6]]}'},
        ),
        1,
        "rope_horizontal",
    ),
    ("tr-infeasible", tr("--T", "0.5"), 1, "not possible"),
]


def _expand(case):
    argv, files = case if isinstance(case, tuple) else (case, {})
    return argv, files


def _snapshot(root):
    return sorted(
        os.path.relpath(os.path.join(d, f), root)
        for d, dirs, fs in os.walk(root)
        for f in fs + dirs
    )


@pytest.fixture
def no_compute(monkeypatch):
    """Fails the test if the CLI starts computing (it must validate first)."""

    def refuse(*args, **kwargs):
        raise AssertionError("the CLI computed before rejecting its input")

    monkeypatch.setattr(crane3d.integrate, "simulate", refuse)
    monkeypatch.setattr(crane3d.cli.transfer, "compare_transfers", refuse)
    monkeypatch.setattr(crane3d.planning.studies, "optimize_transfer", refuse)
    monkeypatch.setattr(crane3d.planning.studies, "minimum_time_transfer", refuse)


@pytest.mark.parametrize("name, case, code, text", CASES, ids=[c[0] for c in CASES])
def test_bad_input(name, case, code, text, tmp_path, monkeypatch, capsys, request):
    argv, files = _expand(case)
    for fname, content in files.items():
        p = tmp_path / fname
        if content is DIR:
            p.mkdir()
        elif isinstance(content, bytes):
            p.write_bytes(content)
        else:
            p.write_text(content)
    argv = [a.replace("{d}", str(tmp_path)) for a in argv]
    if argv and argv[0] in ("simulate", "transfer") and "--out" not in argv:
        argv += ["--out", str(tmp_path / "out")]
    if code == 2:
        request.getfixturevalue("no_compute")
    monkeypatch.chdir(tmp_path)  # a default --out would land here
    before = _snapshot(tmp_path)
    assert main(argv) == code
    err = capsys.readouterr().err
    assert "Traceback" not in err
    assert err.startswith("crane3d: error: ") and err.endswith("\n")
    assert err.count("\n") == 1, err
    assert text in err
    assert _snapshot(tmp_path) == before
    assert not os.path.exists("/proc/crane3d-test")


def test_enough_cases():
    assert len(CASES) >= 100


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes anywhere")
def test_unwritable_out(tmp_path, capsys):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        assert main(["simulate", "--T", "0.2", "--N", "2", "--out", str(ro / "out")]) == 2
        assert "is not writable" in capsys.readouterr().err
        assert list(ro.iterdir()) == []
    finally:
        ro.chmod(0o700)


def test_failure_while_writing_leaves_nothing(tmp_path, monkeypatch, capsys):
    import crane3d.plots

    def broken(*args, **kwargs):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(crane3d.plots, "plot_trajectory", broken)
    out = tmp_path / "a" / "b"
    assert main(["simulate", "--T", "0.2", "--N", "2", "--samples", "5", "--out", str(out)]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "No space left" in err
    assert list(tmp_path.iterdir()) == []


def test_success_writes_only_the_final_files(tmp_path, capsys):
    (tmp_path / "trajectory.csv").write_text("old")
    assert (
        main(["simulate", "--T", "0.2", "--N", "2", "--samples", "5", "--out", str(tmp_path)]) == 0
    )
    assert sorted(p.name for p in tmp_path.iterdir()) == ["trajectory.csv", "trajectory.png"]
    assert (tmp_path / "trajectory.csv").read_text().startswith("t,x_M")
    mode = (tmp_path / "trajectory.csv").stat().st_mode & 0o777
    umask = os.umask(0)
    os.umask(umask)
    assert mode == 0o666 & ~umask
    assert "wrote" in capsys.readouterr().out


def test_actuator_with_signals_is_accepted(tmp_path):
    cfgfile = tmp_path / "a.toml"
    cfgfile.write_text("T = 0.2\nU = [[0.5, -0.5], [0.2, 0.1]]\n[params]\nactuator = true\n")
    argv = ["simulate", "--config", str(cfgfile), "--samples", "5", "--no-plot"]
    assert main([*argv, "--out", str(tmp_path / "o")]) == 0


def test_version_and_help(capsys):
    assert main(["--version"]) == 0
    assert capsys.readouterr().out.strip() == f"crane3d {crane3d.__version__}"
    for cmd in ("simulate", "transfer"):
        assert main([cmd, "--help"]) == 0
        out = capsys.readouterr().out
        assert "(default: " not in out  # each default stated once, in the help text
        assert "(default 5)" in out
        assert all(line.count("default") <= 1 for line in out.splitlines())


def _run(*argv, cwd):
    return subprocess.run(
        [sys.executable, "-m", "crane3d", *argv], capture_output=True, text=True, cwd=cwd
    )


@pytest.mark.parametrize(
    "argv, code, text",
    [
        ([], 2, "command is required"),
        (["simulate", "--T", "inf"], 2, "--T must be finite"),
        (["simulate", "--config", "missing.toml"], 2, "does not exist"),
        (["transfer", "--out", "file", "--quiet"], 2, "not a directory"),
        (["simulate", "--config", "big.json", "--no-plot", "--out", "o"], 1, "left the model"),
    ],
)
def test_exit_codes_end_to_end(argv, code, text, tmp_path):
    (tmp_path / "file").write_text("x")
    (tmp_path / "big.json").write_text('{"T": 1, "U": [[1e6, 1e6]]}')
    r = _run(*argv, cwd=tmp_path)
    assert r.returncode == code
    assert "Traceback" not in r.stderr and r.stderr.count("\n") == 1 and text in r.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["big.json", "file"]


def test_version_end_to_end(tmp_path):
    r = _run("--version", cwd=tmp_path)
    assert r.returncode == 0 and r.stdout.strip() == f"crane3d {crane3d.__version__}"
