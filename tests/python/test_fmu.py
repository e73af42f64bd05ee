"""The FMU export (crane3d.fmu, `crane3d fmu`), checked through fmpy as an FMI host, for
FMI 2.0 and 3.0: its validation, Co-Simulation and Model Exchange against
crane3d.simulate, the parameters and their defaults, directional derivatives against
finite differences of the FMU's own derivatives, and every error through the host's
channel (the error status and the logger)."""

import os
import shutil
import subprocess
import sys
import zipfile
from xml.etree import ElementTree as ET

import numpy as np
import pytest

import crane3d
import crane3d.fmu
import crane3d.fmu.build
from crane3d.cli import main
from crane3d.fmu import STATE_NAMES, FMUBuildError, build_fmu

fmpy = pytest.importorskip("fmpy")
from fmpy import extract, instantiate_fmu, read_model_description, simulate_fmu  # noqa: E402
from fmpy.fmi1 import FMICallException  # noqa: E402
from fmpy.validation import validate_fmu  # noqa: E402

HEAVY = {"m_load": 2.0, "rope_length": 0.8}


@pytest.fixture(scope="session")
def fmu2_file(tmp_path_factory):
    """The lab crane's FMI 2.0 FMU, built once per session."""
    return str(build_fmu(tmp_path_factory.mktemp("fmu") / "crane3d.fmu"))


@pytest.fixture(scope="session")
def fmu3_file(tmp_path_factory):
    """The lab crane's FMI 3.0 FMU, built by the CLI."""
    path = tmp_path_factory.mktemp("fmu") / "crane3d-fmi3.fmu"
    assert main(["fmu", "--fmi-version", "3.0", "--out", str(path)]) == 0
    return str(path)


@pytest.fixture(scope="session", params=["2.0", "3.0"])
def fmu_file(request, fmu2_file, fmu3_file):
    """Each FMI version in turn."""
    return fmu2_file if request.param == "2.0" else fmu3_file


@pytest.fixture(scope="session")
def heavy_fmu(tmp_path_factory):
    """An FMU built by the CLI with other defaults (--set)."""
    path = tmp_path_factory.mktemp("fmu") / "heavy.fmu"
    sets = [a for k, v in HEAVY.items() for a in ("--set", f"{k}={v}")]
    assert main(["fmu", *sets, "--out", str(path)]) == 0
    return str(path)


@pytest.fixture(scope="session")
def unzipped(fmu_file, tmp_path_factory):
    d = tmp_path_factory.mktemp("unzipped")
    return extract(fmu_file, unzipdir=str(d)), read_model_description(fmu_file)


@pytest.fixture(scope="session")
def unzipped2(fmu2_file, tmp_path_factory):
    d = tmp_path_factory.mktemp("unzipped")
    return extract(fmu2_file, unzipdir=str(d)), read_model_description(fmu2_file)


class Log:
    """A logger for fmpy: keeps (status, category, message)."""

    def __init__(self):
        self.messages = []

    def __call__(self, *args):
        # FMI 2.0: (env, instance, status, category, message); FMI 3.0 has no instance
        status, category, message = args[-3:]
        self.messages.append((status, category.decode(), message.decode()))

    def text(self) -> str:
        return "\n".join(m for _, _, m in self.messages)


def instance(unzipped, kind, log=None):
    unzipdir, md = unzipped
    fmu = instantiate_fmu(unzipdir, md, fmi_type=kind, logger=log or Log())
    return Fmi3As2(fmu) if md.fmiVersion.startswith("3") else fmu


class Fmi3As2:
    """fmpy's FMI 3.0 instance behind the FMI 2.0 calls the tests make (the same
    operations under their 3.0 names)."""

    def __init__(self, fmu):
        self._fmu = fmu
        self._start = (None, 0.0)

    def __getattr__(self, name):
        return getattr(self._fmu, name)

    def setupExperiment(self, tolerance=None, startTime=0.0):
        self._start = (tolerance, startTime)

    def enterInitializationMode(self):
        self._fmu.enterInitializationMode(*self._start)

    def enterContinuousTimeMode(self):
        self._fmu.updateDiscreteStates()  # 3.0 leaves initialisation in Event Mode
        self._fmu.enterContinuousTimeMode()

    def getReal(self, refs):
        return self._fmu.getFloat64(refs)

    def setReal(self, refs, values):
        self._fmu.setFloat64(refs, values)

    def getInteger(self, refs):
        return self._fmu.getInt64(refs)

    def setInteger(self, refs, values):
        self._fmu.setInt64(refs, values)

    def getDerivatives(self, dx, n):
        self._fmu.getContinuousStateDerivatives(dx, n)


def binary(md) -> str:
    folder = fmpy.platform if md.fmiVersion == "2.0" else fmpy.platform_tuple
    return f"binaries/{folder}/crane3d.so"


def vr(md, *names):
    by = {v.name: v.valueReference for v in md.modelVariables}
    return [by[n] for n in names]


def input_table(t_grid, U):
    rows = []
    for k in range(len(U)):
        rows += [(t_grid[k], *U[k]), (t_grid[k + 1], *U[k])]
    return np.array(rows, dtype=[("time", float), ("u_x", float), ("u_y", float)])


def run(fmu, kind, sc, **kwargs):
    """simulate_fmu of a scenario, U held per interval; the states at the grid points."""
    res = simulate_fmu(
        fmu,
        fmi_type=kind,
        start_time=0.0,
        stop_time=float(sc.t_grid[-1]),
        output_interval=float(sc.t_grid[1] - sc.t_grid[0]),
        relative_tolerance=1e-8,
        input=input_table(sc.t_grid, sc.U),
        output=[*STATE_NAMES, "beta_x", "beta_y"],
        **kwargs,
    )
    idx = [int(np.argmin(np.abs(res["time"] - t))) for t in sc.t_grid]
    assert np.allclose(res["time"][idx], sc.t_grid, atol=1e-9)
    return res[idx]


def states(rec):
    return np.column_stack([rec[n] for n in STATE_NAMES])


def reference(crane, sc):
    """crane3d.simulate with CVODES BDF (not the FMU's integrator) at tight tolerances."""
    return crane3d.simulate(crane, sc.x0, sc.t_grid, sc.U, rtol=1e-12, atol=1e-14).x


# ---- the FMU as a file ------------------------------------------------------------------------
def test_passes_fmpy_validation(fmu_file, heavy_fmu):
    assert validate_fmu(fmu_file) == []
    assert validate_fmu(heavy_fmu) == []
    with zipfile.ZipFile(fmu_file) as z:
        names = set(z.namelist())
    assert names == {"modelDescription.xml", binary(read_model_description(fmu_file))}


def test_variables_and_defaults(fmu_file, heavy_fmu):
    md = read_model_description(fmu_file)
    assert md.fmiVersion in ("2.0", "3.0") and md.modelExchange and md.coSimulation
    with zipfile.ZipFile(fmu_file) as z:  # fmpy reads only the 2.0 spelling of the flag
        root = ET.fromstring(z.read("modelDescription.xml"))
    flag = "providesDirectionalDerivative" + ("s" if md.fmiVersion == "3.0" else "")
    assert root.find("ModelExchange").get(flag) == root.find("CoSimulation").get(flag) == "true"
    by = {v.name: v for v in md.modelVariables}
    assert [v.name for v in md.modelVariables if v.causality == "input"] == ["u_x", "u_y"]
    outputs = [v.name for v in md.modelVariables if v.causality == "output"]
    assert outputs == ["x_M", "y_M", "beta_x", "beta_y"]  # the measurement CSV's names
    assert [d.variable.name for d in md.derivatives] == [f"der({n})" for n in STATE_NAMES]
    params = [v.name for v in md.modelVariables if v.causality == "parameter"]
    assert params == [f["name"] for f in crane3d.Params.fields()]
    assert set(crane3d.Crane.param_names) <= set(params)
    lab = crane3d.Params().to_dict()
    for f in crane3d.Params.fields():
        if f["name"] not in ("friction", "actuator"):
            assert float(by[f["name"]].start) == f["default"] == lab[f["name"]]
    assert by["friction"].type == "Enumeration" and by["friction"].start == "2"
    assert by["actuator"].type == "Boolean" and by["actuator"].start == "false"
    heavy = {v.name: v for v in read_model_description(heavy_fmu).modelVariables}
    for name, value in HEAVY.items():
        assert float(heavy[name].start) == value
    assert float(heavy["m_cart"].start) == lab["m_cart"]
    assert read_model_description(heavy_fmu).guid != md.guid


def test_binary_defaults_match_the_model_description(unzipped, heavy_fmu, tmp_path):
    """The defaults compiled into the library are those the XML declares (a host that sets
    no start values gets the crane the FMU was built for)."""
    for unzipdir, md in (unzipped, (extract(heavy_fmu, str(tmp_path)), None)):
        md = md or read_model_description(unzipdir)
        fmu = instance((unzipdir, md), "CoSimulation")
        reals = [
            v for v in md.modelVariables if v.type in ("Real", "Float64") and v.start is not None
        ]
        got = fmu.getReal([v.valueReference for v in reals])
        assert got == [float(v.start) for v in reals]
        (friction,) = [v for v in md.modelVariables if v.name == "friction"]
        assert fmu.getInteger([friction.valueReference]) == [int(friction.start)]
        fmu.freeInstance()


# ---- simulation against crane3d.simulate ------------------------------------------------------
def test_cosimulation_matches_simulate(fmu_file):
    sc = crane3d.transfer_scenario()
    rec = run(fmu_file, "CoSimulation", sc)
    x = states(rec)
    # BDF (CVODES) is an independent integrator; DOP853 is the FMU's own, so it agrees to
    # rounding (the controller's step is carried between communication steps as between
    # control intervals)
    dop = crane3d.simulate(sc.crane, sc.x0, sc.t_grid, sc.U, method="dop853")
    assert np.max(np.abs(x - reference(sc.crane, sc))) < 1e-6
    assert np.max(np.abs(x - dop.x)) < 1e-12
    assert np.max(np.abs(x[-1, :2] - [0.0, 0.0])) > 0.01  # it moved
    # the outputs: eq. (4) written out, sin(a_x) = cos(a_y) sin(b_x), b_y = a_y
    ax, ay = x[:, 2], x[:, 3]
    assert np.allclose(rec["beta_x"], np.arcsin(np.sin(ax) / np.cos(ay)), rtol=0, atol=1e-13)
    assert np.array_equal(rec["beta_y"], ay)
    assert np.abs(rec["beta_x"]).max() > 0.01


def test_model_exchange_matches_simulate(fmu_file):
    sc = crane3d.transfer_scenario()
    x = states(run(fmu_file, "ModelExchange", sc))  # fmpy's CVODE on the FMU's derivatives
    assert np.max(np.abs(x - reference(sc.crane, sc))) < 1e-6  # measured 6e-8


def test_other_defaults_and_start_values(fmu_file, heavy_fmu):
    """--set bakes defaults in; start values change them in the host; both are the crane
    crane3d.simulate sees with the same parameters."""
    sc = crane3d.transfer_scenario()
    baked = states(run(heavy_fmu, "CoSimulation", sc))
    started = states(run(fmu_file, "CoSimulation", sc, start_values=HEAVY))
    assert np.max(np.abs(baked - reference(sc.crane.with_params(**HEAVY), sc))) < 1e-6
    assert np.array_equal(baked, started)
    lab = states(run(fmu_file, "CoSimulation", sc))
    assert np.max(np.abs(baked - lab)) > 1e-3  # the parameters matter


@pytest.mark.parametrize(
    "start, params, scale",
    [
        ({"friction": 0}, {"friction": "none"}, 1.0),
        ({"friction": 1, "c_x": 50.0}, {"friction": "viscous", "c_x": 50.0}, 1.0),
        ({"actuator": True}, {"actuator": True}, 1 / 30),
    ],
)
def test_settings_as_start_values(fmu_file, start, params, scale):
    sc = crane3d.transfer_scenario()
    sc.U = sc.U * scale  # with the actuator the controls are signals in about [-1, 1]
    x = states(run(fmu_file, "CoSimulation", sc, start_values=start))
    assert np.max(np.abs(x - reference(sc.crane.with_params(**params), sc))) < 1e-6


def test_initial_state_from_start_values(fmu_file):
    sc = crane3d.transfer_scenario(N=20, T=1.0)
    x0 = np.array([0.1, -0.2, 0.3, -0.2, 0.5, 0.1, -0.4, 0.6])
    sc.x0 = x0
    x = states(run(fmu_file, "CoSimulation", sc, start_values=dict(zip(STATE_NAMES, x0))))
    assert np.max(np.abs(x - reference(sc.crane, sc))) < 1e-6


# ---- directional derivatives -----------------------------------------------------------------
def _me_at(fmu, md, x, u):
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    fmu.enterContinuousTimeMode()
    set_state(fmu, x)
    fmu.setReal(vr(md, "u_x", "u_y"), list(u))


def set_state(fmu, x):
    from ctypes import c_double

    fmu.setContinuousStates((c_double * 8)(*x), 8)


def derivatives(fmu):
    from ctypes import c_double

    dx = (c_double * 8)()
    fmu.getDerivatives(dx, 8)
    return np.array(dx)


@pytest.mark.parametrize(
    "x, u",
    [
        ([0.1, -0.2, 0.3, -0.2, 0.5, -0.3, -0.4, 0.6], [5.0, -2.0]),
        ([0.0, 0.4, -0.6, 0.5, -0.2, 0.7, 1.1, -0.3], [-12.0, 20.0]),
    ],
)
def test_directional_derivatives_match_finite_differences(unzipped, x, u):
    _, md = unzipped
    fmu = instance(unzipped, "ModelExchange")
    _me_at(fmu, md, x, u)
    der = vr(md, *(f"der({n})" for n in STATE_NAMES))
    outs = vr(md, "x_M", "y_M", "beta_x", "beta_y")
    knowns = vr(md, *STATE_NAMES, "u_x", "u_y")

    def unknowns_at(z):
        set_state(fmu, z[:8])
        fmu.setReal(knowns[8:], list(z[8:]))
        return np.concatenate([derivatives(fmu), fmu.getReal(outs)])

    z0 = np.array([*x, *u], dtype=float)
    h = 1e-6
    for j, known in enumerate(knowns):
        e = np.zeros(10)
        e[j] = h
        fd = (unknowns_at(z0 + e) - unknowns_at(z0 - e)) / (2 * h)
        unknowns_at(z0)
        analytic = np.array(fmu.getDirectionalDerivative(der + outs, [known], [1.0]))
        scale = max(1.0, np.abs(fd).max())
        assert np.max(np.abs(analytic - fd)) < 1e-6 * scale, (STATE_NAMES + ("u_x", "u_y"))[j]
    # a combination of knowns is the matching combination of columns
    seed = np.linspace(-1, 1, 10)
    both = fmu.getDirectionalDerivative(der + outs, knowns, list(seed))
    cols = np.column_stack([fmu.getDirectionalDerivative(der + outs, [k], [1.0]) for k in knowns])
    assert np.allclose(both, cols @ seed, rtol=1e-12, atol=1e-12)
    fmu.terminate()
    fmu.freeInstance()


def test_cosimulation_output_derivatives(unzipped):
    """In Co-Simulation the outputs depend on the state, not directly on the inputs."""
    _, md = unzipped
    fmu = instance(unzipped, "CoSimulation")
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.setReal(vr(md, "alpha_x", "alpha_y"), [0.3, -0.2])
    fmu.exitInitializationMode()
    outs = vr(md, "x_M", "y_M", "beta_x", "beta_y")
    assert fmu.getDirectionalDerivative(outs, vr(md, "u_x", "u_y"), [1.0, 1.0]) == [0.0] * 4
    d = fmu.getDirectionalDerivative(outs, vr(md, "alpha_x"), [1.0])
    # d(beta_x)/d(alpha_x) = cos(a_x) / sqrt(cos^2 a_y - sin^2 a_x), from eq. (4)
    expected = np.cos(0.3) / np.sqrt(np.cos(-0.2) ** 2 - np.sin(0.3) ** 2)
    assert d[:2] == [0.0, 0.0] and d[3] == 0.0 and abs(d[2] - expected) < 1e-14
    fmu.terminate()
    fmu.freeInstance()


# ---- bad input: fmi2Error and a logged message, never a crash ---------------------------------
def expect_error(call, log, *words):
    with pytest.raises(FMICallException) as e:
        call()
    assert e.value.status == 3  # fmi2Error, fmi3Error
    text = log.text()
    for w in words:
        assert w in text, (w, text)
    return text


@pytest.mark.parametrize(
    "start, words",
    [
        ({"m_load": -1.0}, ["m_load", "-1", "> 0"]),
        ({"rope_length": 0.0}, ["rope_length", "> 0"]),
        ({"c_x": -5.0}, ["c_x", ">= 0"]),
        ({"v_eps": float("nan")}, ["v_eps", "finite"]),
        ({"friction": 7}, ["friction = 7"]),
        ({"alpha_x": 2.0}, ["angle_out_of_range", "alpha_x = 2"]),
        ({"alpha_x": 0.9, "alpha_y": 0.9}, ["rope_horizontal"]),
        # inside the domain, but within crane3d.simulate's margin from the horizontal rope
        ({"alpha_x": np.pi / 2 - 5e-4}, ["initial state", "horizontal_margin"]),
        ({"xdot_M": float("inf")}, ["xdot_M", "finite"]),
    ],
)
@pytest.mark.parametrize("kind", ["CoSimulation", "ModelExchange"])
def test_invalid_parameters_and_states(fmu_file, kind, start, words, capfd):
    log = Log()
    sc = crane3d.transfer_scenario(N=4, T=0.2)
    expect_error(lambda: run(fmu_file, kind, sc, start_values=start, logger=log), log, *words)
    assert all(s == 3 and c == "logStatusError" for s, c, _ in log.messages)
    assert capfd.readouterr().err == ""  # the host's channel only


def test_state_leaving_the_domain_in_do_step(unzipped):
    _, md = unzipped
    log = Log()
    fmu = instance(unzipped, "CoSimulation", log)
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    # a force far beyond the actuators throws the rope towards the horizontal
    fmu.setReal(vr(md, "u_x"), [5e4])
    text = expect_error(lambda: fmu.doStep(0.0, 1.0), log, "DoStep", "domain")
    assert "rope_horizontal" in text or "degenerate_system" in text
    # the instance refuses to go on, and can be reset and used again
    n = len(log.messages)
    expect_error(lambda: fmu.doStep(1.0, 0.1), log, "phase error")
    assert len(log.messages) == n + 1
    fmu.reset()
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    fmu.doStep(0.0, 0.1)
    assert fmu.getReal(vr(md, "xdot_M")) == [0.0]  # no input: the crane stays at rest
    fmu.terminate()
    fmu.freeInstance()


def test_model_exchange_state_outside_domain(unzipped):
    _, md = unzipped
    log = Log()
    fmu = instance(unzipped, "ModelExchange", log)
    _me_at(fmu, md, [0.0] * 8, [0.0, 0.0])
    set_state(fmu, [0, 0, 1.2, 1.2, 0, 0, 0, 0])
    expect_error(lambda: derivatives(fmu), log, "Derivatives", "rope_horizontal")
    expect_error(lambda: fmu.getReal(vr(md, "beta_x")), log, "beta_x", "rope_horizontal")
    expect_error(
        lambda: fmu.getDirectionalDerivative(vr(md, "der(xdot_M)"), vr(md, "u_x"), [1.0]),
        log,
        "GetDirectionalDerivative",
    )
    set_state(fmu, [0, 0, float("nan"), 0, 0, 0, 0, 0])
    expect_error(lambda: derivatives(fmu), log, "non_finite_state")
    fmu.freeInstance()


def test_calls_the_fmu_refuses(unzipped):
    _, md = unzipped
    log = Log()
    fmu = instance(unzipped, "CoSimulation", log)
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    expect_error(lambda: fmu.setReal(vr(md, "m_load"), [2.0]), log, "m_load", "fixed parameter")
    expect_error(lambda: fmu.setReal(vr(md, "x_M"), [1.0]), log, "x_M is a state")
    expect_error(lambda: fmu.setReal(vr(md, "beta_x"), [1.0]), log, "beta_x is an output")
    expect_error(lambda: fmu.setReal(vr(md, "u_y"), [float("nan")]), log, "u_y", "finite")
    expect_error(lambda: fmu.getReal([999]), log, "value reference 999")
    expect_error(lambda: fmu.setInteger([999], [1]), log, "value reference 999")
    expect_error(lambda: fmu.doStep(0.0, -0.1), log, "communicationStepSize")
    expect_error(
        lambda: fmu.getDirectionalDerivative(vr(md, "beta_x"), vr(md, "m_load"), [1.0]),
        log,
        "neither a state nor an input",
    )
    fmu.freeInstance()  # after errors too: no crash, nothing leaked to stderr


def test_guid_mismatch_is_refused(unzipped):
    unzipdir, md = unzipped
    log = Log()
    md = read_model_description(unzipdir)
    md.guid = "{00000000-0000-0000-0000-000000000000}"
    with pytest.raises(Exception, match="[Ii]nstantiate"):
        instantiate_fmu(unzipdir, md, fmi_type="CoSimulation", logger=log)
    assert "GUID" in log.text() or "instantiationToken" in log.text()


# ---- building: the command and its errors ------------------------------------------------------
def test_cli_help():
    r = subprocess.run(
        [sys.executable, "-m", "crane3d", "fmu", "--help"], capture_output=True, text=True
    )
    assert r.returncode == 0 and "--set" in r.stdout and "FMI 2.0" in r.stdout


@pytest.mark.parametrize(
    "args, code, words",
    [
        (["--set", "m_load=-2"], 2, "'m_load' = -2 must be > 0"),
        (["--set", "bogus=1"], 2, "unknown crane parameter"),
        (["--set", "m_load"], 2, "NAME=VALUE"),
        (["--set", "friction=dry"], 2, "friction must be one of"),
        (["--out", "{d}/crane.zip"], 2, "ending in .fmu"),
        (["--out", ""], 2, "ending in .fmu"),
        (["--out", "{d}/missing/crane.fmu"], 2, "does not exist"),
        (["--out", "{d}/dir.fmu"], 2, "is a directory"),
        (["--bogus"], 2, "unrecognized arguments"),
    ],
)
def test_cli_bad_input(tmp_path, capsys, args, code, words):
    (tmp_path / "dir.fmu").mkdir()
    argv = ["fmu", *(a.replace("{d}", str(tmp_path)) for a in args)]
    if "--out" not in args:
        argv += ["--out", str(tmp_path / "crane.fmu")]
    assert main(argv) == code
    err = capsys.readouterr().err
    assert err.startswith("crane3d: error:") and err.count("\n") == 1 and words in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["dir.fmu"]  # nothing left behind


def test_the_value_references_come_from_the_layout_table():
    from crane3d.fmu import layout

    refs = layout.value_references()
    for version in ("2.0", "3.0"):
        root = ET.fromstring(crane3d.fmu.model_description(fmi_version=version))
        tag = "ScalarVariable" if version == "2.0" else "*"
        vr = {
            v.get("name"): int(v.get("valueReference"))
            for v in root.find("ModelVariables").findall(tag)
        }
        assert [vr[n] for n in STATE_NAMES] == list(range(refs["kVrState"], refs["kVrDer"]))
        assert vr["der(x_M)"] == refs["kVrDer"] and vr["u_x"] == refs["kVrInput"]
        assert vr["beta_x"] == refs["kVrBeta"] and vr["m_cart"] == refs["kVrParam"]
        assert vr["friction"] == refs["kVrFriction"] and vr["actuator"] == refs["kVrActuator"]
        assert vr.get("time", refs["kVrTime"]) == refs["kVrTime"]


@pytest.mark.parametrize(
    "name, wrong, says",
    [("kVrDer", 9, "states, then derivatives"), ("kVrFriction", 37, "then friction")],
)
def test_the_core_refuses_a_layout_it_was_not_written_for(tmp_path, name, wrong, says):
    # the C++ core relies on contiguous ranges in layout.py's order: a table that breaks
    # them must stop the build, not make an FMU that reads the wrong variables
    from crane3d.fmu import toolchain
    from crane3d.fmu.build import _config_header
    from crane3d.fmu.model_description import _resolve_params

    header = _config_header(_resolve_params(None, {}), "{0}")
    line = next(ln for ln in header.splitlines() if f" {name} = " in ln)
    (tmp_path / "crane3d_fmu_config.h").write_text(
        header.replace(line, f"constexpr unsigned {name} = {wrong};")
    )
    includes = [tmp_path, toolchain.crane3d_include_dir(), toolchain.eigen_include_dir()]
    cmd = [*toolchain.compiler().split(), "-std=c++17", "-fsyntax-only"]
    cmd += [f"-I{d}" for d in [*includes, toolchain.fmi_include_dir()]]
    r = subprocess.run([*cmd, str(toolchain.source_file("2.0"))], capture_output=True, text=True)
    assert r.returncode != 0 and says in r.stderr


def test_build_errors_name_the_missing_piece(tmp_path, monkeypatch, capsys):
    out = tmp_path / "crane.fmu"
    monkeypatch.setenv("CXX", "no-such-compiler-crane3d")
    with pytest.raises(FMUBuildError, match="CXX='no-such-compiler-crane3d' was not found"):
        build_fmu(out)
    monkeypatch.setenv("CXX", shutil.which("false"))
    assert main(["fmu", "--out", str(out)]) == 1
    assert "compiling the FMU failed" in capsys.readouterr().err
    monkeypatch.delenv("CXX")
    monkeypatch.setitem(sys.modules, "fmpy", None)  # as if it were not installed
    with pytest.raises(FMUBuildError, match=r"pip install fmpy .*'\.\[fmu\]'"):
        build_fmu(out)
    with pytest.raises(crane3d.ParameterError, match="m_cart"):
        build_fmu(out, m_cart=0.0)
    assert list(tmp_path.iterdir()) == []


@pytest.fixture
def no_compile(monkeypatch):
    """Fails the test if the compiler is started: these errors must come before it."""

    def refuse(*args, **kwargs):
        raise AssertionError("compiled before rejecting the input")

    monkeypatch.setattr(crane3d.fmu.build, "_compile", refuse)


@pytest.mark.skipif(not os.path.isdir("/proc/self"), reason="needs Linux's /proc")
def test_unwritable_out_is_refused_before_compiling(no_compile, capsys):
    with pytest.raises(ValueError, match=r"'/proc/crane3d-test\.fmu' cannot be written"):
        build_fmu("/proc/crane3d-test.fmu")
    assert main(["fmu", "--out", "/proc/crane3d-test.fmu"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "/proc/crane3d-test.fmu" in err and "not writable" in err
    assert "crane3d-fmu-" not in err  # the path given, not a temporary one


def test_parameters_the_fmu_cannot_start_with_are_refused_before_compiling(
    no_compile, tmp_path, capsys
):
    # valid Params, but the model overflows at rest: the FMU could never initialise
    out = tmp_path / "crane.fmu"
    with pytest.raises(crane3d.ParameterError, match="m_load = 1e[+]308") as info:
        build_fmu(out, m_load=1e308, c_x=50.0)
    assert info.value.field == "m_load" and info.value.value == 1e308
    assert main(["fmu", "--set", "m_load=1e308", "--set", "c_x=50", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--set m_load = 1e+308" in err and "c_x" not in err
    assert "initialise" in err
    assert list(tmp_path.iterdir()) == []


def test_a_compiler_that_writes_no_library_is_named(tmp_path, monkeypatch, capsys):
    echo = shutil.which("echo")
    monkeypatch.setenv("CXX", echo)
    out = tmp_path / "crane.fmu"
    with pytest.raises(FMUBuildError, match="wrote no shared library crane3d") as info:
        build_fmu(out)
    assert echo in str(info.value) and "-std=c++17" in str(info.value)  # what echo printed
    assert main(["fmu", "--out", str(out)]) == 1
    err = capsys.readouterr().err.splitlines()
    assert err[0].startswith("crane3d fmu: compiling crane3d.so (FMI 2.0) with ")
    assert len(err) == 2 and "wrote no shared library" in err[1] and echo in err[1]
    assert "cannot write the output" not in err[1]
    assert list(tmp_path.iterdir()) == []


def test_progress_goes_to_stderr_and_quiet_silences_it(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("CXX", shutil.which("false"))
    out = str(tmp_path / "crane.fmu")
    assert main(["fmu", "--fmi-version", "3.0", "--out", out]) == 1
    captured = capsys.readouterr()
    assert captured.out == ""
    assert captured.err.startswith("crane3d fmu: compiling crane3d.so (FMI 3.0) with ")
    assert main(["fmu", "--quiet", "--out", out]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("crane3d: error: compiling the FMU failed")


def test_model_description_is_well_formed(fmu2_file):
    with zipfile.ZipFile(fmu2_file) as z:
        root = ET.fromstring(z.read("modelDescription.xml"))
    n = len(root.find("ModelVariables"))
    for unknown in root.find("ModelStructure").iter("Unknown"):
        assert 1 <= int(unknown.get("index")) <= n
        for d in (unknown.get("dependencies") or "").split():
            assert 1 <= int(d) <= n


def test_docs_example_runs(tmp_path, monkeypatch, capsys):
    """The Python example of docs/fmu.md, as written (it builds its own FMU)."""
    import re
    from pathlib import Path

    doc = (Path(__file__).resolve().parents[2] / "docs" / "fmu.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", doc, flags=re.S)
    assert len(blocks) == 1
    monkeypatch.chdir(tmp_path)
    exec(compile(blocks[0], "docs/fmu.md", "exec"), {"__name__": "__docs__"})
    first = capsys.readouterr().out.split()[0]
    assert float(first) == 0.0  # the example's claim: bit for bit


def test_declared_dependencies_cover_the_jacobian(fmu_file):
    """ModelStructure's dependencies contain every entry of dF/dx, dF/du and d(beta)/dx
    that is non-zero somewhere (random states, every friction law, with the actuator)."""
    md = read_model_description(fmu_file)
    index = {v.name: i for i, v in enumerate(md.modelVariables)}
    known = [index[n] for n in (*STATE_NAMES, "u_x", "u_y")]
    declared = {}
    for u in md.derivatives + md.outputs:
        deps = {index[d.name] for d in u.dependencies}
        declared[u.variable.name] = [k in deps for k in known]
    rng = np.random.default_rng(3)
    seen = np.zeros((8, 10), bool)
    for settings in ({}, {"friction": "viscous"}, {"friction": "none"}, {"actuator": True}):
        crane = crane3d.Crane(**settings)
        for _ in range(20):
            x = rng.uniform(-0.5, 0.5, 8)
            u = rng.uniform(-10, 10, 2) if not settings.get("actuator") else rng.uniform(-1, 1, 2)
            seen |= np.hstack([crane.jacobian_x(x, u), crane.jacobian_u(x, u)]) != 0
    for i, name in enumerate(STATE_NAMES):
        row = declared[f"der({name})"]
        missing = [k for k in range(10) if seen[i, k] and not row[k]]
        assert not missing, (name, missing)
    # outputs: x_M = x_1, y_M = x_2; beta_x depends on both angles, beta_y = alpha_y
    expect = {"x_M": {0}, "y_M": {1}, "beta_x": {2, 3}, "beta_y": {3}}
    for name, cols in expect.items():
        assert {k for k in range(10) if declared[name][k]} == cols


def test_random_call_sequences_never_crash(unzipped):
    """Calls in any order with hostile values, and NULL arrays straight through the C
    interface: each one returns a status (fmi2Error with a message when it is refused); the
    process survives. (Run once under ASan + UBSan too: no report, no leak in the FMU.)"""
    import ctypes
    import math
    import random

    unzipdir, md = unzipped
    fmi3 = md.fmiVersion == "3.0"
    log = Log()
    rng = random.Random(1)
    bad = [math.nan, math.inf, -math.inf, 1e308, -1e308, 5e-324, 0.0, -1.0, 1e6, 1.5]
    refs = [*range(40), 999, 2**32 - 1]
    P, N = ctypes.c_void_p, ctypes.c_size_t

    def raw(fmu, name, *argtypes):
        # a function object of our own: fmpy's carry its argtypes, and ints need a type
        f = getattr(ctypes.CDLL(fmu.dll._name), name)
        f.argtypes, f.restype = [P, *argtypes], ctypes.c_int
        return f

    calls = 0
    for _ in range(60):
        kind = rng.choice(["ModelExchange", "CoSimulation"])
        fmu = instance(unzipped, kind, log)
        for _ in range(40):
            op = rng.randrange(12)
            try:
                if op == 0:
                    fmu.setReal([rng.choice(refs)], [rng.choice([*bad, rng.uniform(-2, 2)])])
                elif op == 1:
                    fmu.getReal([rng.choice(refs)])
                elif op == 2:
                    tol = rng.choice([None, 1e-8, 0.0, -1.0, math.nan, 1e-20])
                    fmu.setupExperiment(tolerance=tol, startTime=0.0)
                elif op == 3:
                    fmu.enterInitializationMode()
                elif op == 4:
                    fmu.exitInitializationMode()
                elif op == 5 and kind == "CoSimulation":
                    h = rng.choice([0.05, 1.0, -1.0, 0.0, math.inf, 1e-300])
                    fmu.doStep(rng.choice([0.0, 1.0, math.nan]), h)
                elif op == 6:
                    fmu.getDirectionalDerivative(
                        [rng.choice(refs)], [rng.choice(refs)], [rng.choice(bad)]
                    )
                elif op == 7:
                    fmu.reset()
                elif op == 8:
                    fmu.terminate()
                elif op == 9:
                    fmu.setInteger([rng.choice([38, 0, 999])], [rng.choice([-1, 0, 2, 3])])
                elif op == 10 and kind == "ModelExchange":
                    x = [rng.choice([*bad, rng.uniform(-1, 1)]) for _ in range(8)]
                    fmu.setContinuousStates((ctypes.c_double * 8)(*x), rng.choice([8, 7, 0]))
                    fmu.getDerivatives((ctypes.c_double * 9)(), rng.choice([8, 9]))
                elif op == 11 and fmi3:
                    c = fmu.component
                    assert raw(fmu, "fmi3GetFloat64", P, N, P, N)(c, None, 3, None, 3) == 3
                    assert raw(fmu, "fmi3SetFloat64", P, N, P, N)(c, None, 2, None, 2) == 3
                    assert (
                        raw(fmu, "fmi3GetFloat64", P, N, P, N)(
                            c, (ctypes.c_uint * 1)(0), 1, None, 2
                        )
                        == 3
                    )
                    deriv = raw(fmu, "fmi3GetContinuousStateDerivatives", P, N)
                    assert deriv(c, None, 8) == 3
                    assert raw(fmu, "fmi3GetFloat64", P, N, P, N)(None, None, 0, None, 0) == 3
                    dd = raw(fmu, "fmi3GetDirectionalDerivative", P, N, P, N, P, N, P, N)
                    assert dd(c, None, 1, None, 1, None, 1, None, 1) == 3
                    step = raw(
                        fmu,
                        "fmi3DoStep",
                        ctypes.c_double,
                        ctypes.c_double,
                        ctypes.c_bool,
                        P,
                        P,
                        P,
                        P,
                    )
                    assert step(c, 0.0, 0.1, True, None, None, None, None) == 3
                elif op == 11:
                    c = fmu.component
                    assert raw(fmu, "fmi2GetReal", P, N, P)(c, None, 3, None) == 3
                    assert raw(fmu, "fmi2SetReal", P, N, P)(c, None, 2, None) == 3
                    assert raw(fmu, "fmi2GetDerivatives", P, N)(c, None, 8) == 3
                    assert raw(fmu, "fmi2NewDiscreteStates", P)(c, None) == 3
                    assert raw(fmu, "fmi2GetReal", P, N, P)(None, None, 0, None) == 3
                    dd = raw(fmu, "fmi2GetDirectionalDerivative", P, N, P, N, P, P)
                    assert dd(c, None, 1, None, 1, None, None) == 3
                calls += 1
            except FMICallException as e:
                assert e.status == 3
        fmu.freeInstance()
    assert calls > 1000 and len(log.messages) > 100
    assert all(s == 3 and m for s, _, m in log.messages)


def test_instances_are_independent(unzipped):
    """Two instances stepped in turn, with different parameters and inputs, give what each
    gives alone: no state is shared between instances."""
    _, md = unzipped

    def start(m_load):
        fmu = instance(unzipped, "CoSimulation")
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
        fmu.setReal(vr(md, "m_load"), [m_load])
        fmu.exitInitializationMode()
        return fmu

    def step(fmu, k, u):
        fmu.setReal(vr(md, "u_x", "u_y"), u)
        fmu.doStep(0.1 * k, 0.1)
        return fmu.getReal(vr(md, *STATE_NAMES))

    a, b = start(1.0), start(2.5)
    together = [(step(a, k, [5.0, 1.0]), step(b, k, [-3.0, 2.0])) for k in range(10)]
    for fmu in (a, b):
        fmu.freeInstance()
    a = start(1.0)
    alone_a = [step(a, k, [5.0, 1.0]) for k in range(10)]
    a.freeInstance()
    b = start(2.5)
    alone_b = [step(b, k, [-3.0, 2.0]) for k in range(10)]
    b.freeInstance()
    assert [t[0] for t in together] == alone_a and [t[1] for t in together] == alone_b
    assert alone_a != alone_b


def test_plain_c_host(unzipped2, tmp_path):
    """The FMU in a C program that loads it as FMI tools do (dlopen, a printf-style
    logger): the exported ABI alone, with no Python and no C++ runtime in the host."""
    from pathlib import Path

    from crane3d.fmu import fmi_include_dir

    cc = shutil.which("cc") or shutil.which("gcc")
    if cc is None:
        pytest.skip("no C compiler")
    unzipdir, md = unzipped2
    host = tmp_path / "host"
    src = Path(__file__).with_name("fmu_c_host.c")
    subprocess.run(
        [cc, "-std=c99", "-O1", f"-I{fmi_include_dir()}", str(src), "-o", str(host), "-ldl"],
        check=True,
    )
    sc = crane3d.transfer_scenario()
    h = float(sc.t_grid[1] - sc.t_grid[0])
    controls = f"{len(sc.U)} {h!r}\n" + "".join(f"{float(u)!r} {float(v)!r}\n" for u, v in sc.U)
    lib = Path(unzipdir) / "binaries" / fmpy.platform / "crane3d.so"
    r = subprocess.run(
        [str(host), str(lib), md.guid], input=controls, capture_output=True, text=True
    )
    assert r.returncode == 0 and r.stderr == "", r.stderr
    lines = r.stdout.splitlines()
    x = np.array([[float(v) for v in ln.split()] for ln in lines[: len(sc.U) + 1]])
    dop = crane3d.simulate(sc.crane, sc.x0, sc.t_grid, sc.U, method="dop853")
    assert np.max(np.abs(x - dop.x)) < 1e-10
    logs = [ln for ln in lines if ln.startswith("LOG ")]
    assert logs == ["LOG 3 logStatusError fmi2SetReal: parameter 'm_load' = -1 must be > 0"]
    assert lines[-1] == "STATUS 3"
