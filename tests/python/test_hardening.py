"""Regression tests of the Python API's hardening: each test reproduces one defect that
was found (a crash, a NaN, a silent wrong answer, an unnamed error) and fixes what the
interface must do instead."""

import pickle
import re
from pathlib import Path

import numpy as np
import pytest

import crane3d
import crane3d.planning.optimal
import crane3d.planning.result
from crane3d import _core

X1 = np.array([0.1, 0.2, 0.05, -0.03, 0.1, -0.2, 0.3, 0.1])
U1 = np.array([3.0, -2.0])
ROOT = Path(__file__).resolve().parents[2]


# ---- 1: a failed conversion to float64 is NumPy's error, not a crash -----------------
def huge(width):
    # 2**40 rows: a float32 view of one element; converting it needs 8 TiB
    return np.broadcast_to(np.float32(0), (2**40, width))


@pytest.mark.parametrize(
    "call",
    [
        lambda c: c.rhs(huge(8), [0, 0]),
        lambda c: c.rhs(X1, huge(2)),
        lambda c: c.jacobian_x(huge(8), [0, 0]),
        lambda c: c.jacobian_u(huge(8), [0, 0]),
        lambda c: c.jacobian_p(huge(8), [0, 0]),
        lambda c: c.linearize(huge(8), [0, 0]),
        lambda c: c.hessian(huge(8), [0, 0]),
        lambda c: c.payload_position(huge(8)),
        lambda c: c.adjoint_rhs(huge(8), [0, 0], X1),
        lambda c: c.adjoint_rhs(X1, [0, 0], huge(8)),
        lambda c: crane3d.sensor_from_state(huge(2)),
        lambda c: crane3d.sensor_jacobian(huge(2)),
        lambda c: crane3d.state_from_sensor(huge(2)),
    ],
)
def test_failed_conversion_raises_numpys_memory_error(call):
    with pytest.raises(MemoryError):
        call(crane3d.Crane())


def test_conversion_errors_of_numpy_propagate():
    with pytest.raises(ValueError):
        crane3d.Crane().rhs([[0.0] * 8, [0.0] * 7], [0, 0])  # ragged


# ---- 4: sensor angles next to the domain edge ------------------------------------------
def test_sensor_from_state_at_the_domain_edge_is_finite():
    alpha = np.array([0.522241668345064, -1.0485546584498326])
    assert np.sin(alpha[0]) ** 2 + np.sin(alpha[1]) ** 2 < 1  # inside: rhs accepts it
    crane3d.Crane().rhs([0, 0, *alpha, 0, 0, 0, 0], [0, 0])
    beta = crane3d.sensor_from_state(alpha)
    assert np.all(np.isfinite(beta))
    assert np.sin(alpha[0]) == pytest.approx(np.cos(alpha[1]) * np.sin(beta[0]), abs=1e-15)
    assert np.allclose(crane3d.state_from_sensor(beta), alpha, rtol=0, atol=1e-12)


# ---- 5: adjoint_rhs checks lam ----------------------------------------------------------
@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_adjoint_rhs_rejects_a_lam_that_is_not_finite(bad):
    crane = crane3d.Crane()
    lam = np.ones((3, 8))
    lam[1, 5] = bad
    with pytest.raises(crane3d.DomainError, match="lam") as e:
        crane.adjoint_rhs(np.tile(X1, (3, 1)), U1, lam)
    assert e.value.condition == "non_finite_costate" and e.value.row == 1
    assert e.value.values[0] == 5


def test_adjoint_rhs_reports_overflow_instead_of_inf():
    crane = crane3d.Crane()
    with pytest.raises(crane3d.DomainError) as e:
        crane.adjoint_rhs(X1, U1, np.full(8, 1e308))
    assert e.value.condition == "non_finite_result" and e.value.row is None
    lam = np.arange(8.0)
    assert np.allclose(crane.adjoint_rhs(X1, U1, lam), -crane.jacobian_x(X1, U1).T @ lam)


# ---- 6: jacobian_p is checked finite ----------------------------------------------------
def test_jacobian_p_reports_overflow_instead_of_inf():
    crane = crane3d.Crane(rope_length=1e-155)
    x = np.array([0, 0, 0.1, 0.1, 0.1, 0, 0, 0])
    assert np.all(np.isfinite(crane.rhs(x, [1, 0])))
    with pytest.raises(crane3d.DomainError) as e:
        crane.jacobian_p(np.tile(x, (2, 1)), [1, 0])
    assert e.value.condition == "non_finite_result" and e.value.row == 0


# ---- 7: out= that shares memory with an input -------------------------------------------
def states(n, seed=0):
    rng = np.random.default_rng(seed)
    x = np.zeros((n, 8))
    x[:, 2:4] = rng.uniform(-0.4, 0.4, (n, 2))
    x[:, 4:] = rng.uniform(-1, 1, (n, 4))
    return x


def test_out_overlapping_u_gives_the_result_without_out():
    crane = crane3d.Crane()
    x = states(4)
    buf = np.zeros((4, 8))
    u = buf[0, :2]
    u[:] = [5.0, -3.0]
    expected = crane.rhs(x, u.copy())
    r = crane.rhs(x, u, out=buf)
    assert np.shares_memory(r, buf)
    assert np.array_equal(buf, expected)


@pytest.mark.parametrize("shift", [1, -1])
def test_out_partly_overlapping_x_gives_the_result_without_out(shift):
    crane = crane3d.Crane()
    buf = np.zeros((6, 8))
    buf[:] = states(6, seed=1)
    x = buf[1:5]
    out = buf[1 + shift : 5 + shift]
    expected = crane.rhs(x.copy(), U1)
    crane.rhs(x, U1, out=out)
    assert np.array_equal(out, expected)


def test_jacobian_out_overlapping_x():
    crane = crane3d.Crane()
    out = np.zeros((3, 8, 8))
    x = out.reshape(-1)[8:32].reshape(3, 8)
    x[:] = states(3, seed=2)
    expected = crane.jacobian_x(x.copy(), U1)
    crane.jacobian_x(x, U1, out=out)
    assert np.array_equal(out, expected)
    outu = np.zeros((3, 8, 2))
    x = outu.reshape(-1)[:24].reshape(3, 8)
    x[:] = states(3, seed=3)
    expected = crane.jacobian_u(x.copy(), U1)
    crane.jacobian_u(x, U1, out=outu)
    assert np.array_equal(outu, expected)


@pytest.mark.parametrize("n", [3, 20000])  # one thread and several
def test_out_is_x_runs_in_place(n):
    crane = crane3d.Crane()
    x = states(n, seed=4)
    expected = crane.rhs(x, U1)
    r = crane.rhs(x, U1, out=x)
    assert np.shares_memory(r, x) and np.array_equal(x, expected)
    x1 = X1.copy()
    crane.rhs(x1, U1, out=x1)
    assert np.array_equal(x1, crane.rhs(X1, U1))


# ---- 8: objects made by __new__ alone ---------------------------------------------------
def test_objects_without_init_raise_type_error():
    c = crane3d.Crane.__new__(crane3d.Crane)
    p = crane3d.Params.__new__(crane3d.Params)
    for call in (
        lambda: c.rhs(X1, U1),
        lambda: c.params,
        lambda: repr(c),
        lambda: pickle.dumps(c),
        lambda: p.m_load,
        lambda: p.to_dict(),
        lambda: repr(p),
        lambda: p == crane3d.Params(),
        lambda: crane3d.Params() == p,
        lambda: crane3d.Crane(p),
        lambda: crane3d.simulate(c, np.zeros(8), [0.0, 1.0], np.zeros((1, 2))),
        lambda: crane3d.FrozenParams.__new__(crane3d.FrozenParams).m_load,
        lambda: crane3d.SolverOptions.__new__(crane3d.SolverOptions).rtol,
        lambda: _core.QuadraticCost.__new__(_core.QuadraticCost).Q,
    ):
        with pytest.raises(TypeError, match="not initialised"):
            call()
    with pytest.raises(TypeError):
        crane3d.FrozenParams()  # only Crane.params makes one


# ---- 12: named errors, consistent types, read-only crane parameters ---------------------
@pytest.mark.parametrize(
    "kwargs, error, pattern",
    [
        ({"friction": 5}, TypeError, "friction"),
        ({"friction": None}, TypeError, "friction"),
        ({"m_load": 10**400}, crane3d.ParameterError, "m_load"),
        ({"c_x": -(10**400)}, crane3d.ParameterError, "c_x"),
        ({"actuator": 1}, TypeError, "actuator"),
        ({"actuator": None}, TypeError, "actuator"),
        ({"g": "9.81"}, TypeError, "'g'"),
    ],
)
def test_bad_parameter_values_are_named(kwargs, error, pattern):
    with pytest.raises(error, match=pattern):
        crane3d.Params(**kwargs)
    with pytest.raises(error, match=pattern):
        crane3d.Crane(**kwargs)
    with pytest.raises(error, match=pattern):
        crane3d.Params.from_dict(kwargs)


def test_huge_ints_are_a_parameter_error_with_the_field():
    with pytest.raises(crane3d.ParameterError) as e:
        crane3d.Params(m_load=10**400)
    assert e.value.field == "m_load" and e.value.value == np.inf


def test_non_str_keys_and_params_are_type_errors():
    with pytest.raises(TypeError, match="parameter names must be str"):
        crane3d.Params.from_dict({1: 2.0})
    with pytest.raises(TypeError, match="params must be a crane3d.Params"):
        crane3d.Crane(params=5)
    with pytest.raises(TypeError, match="params must be a crane3d.Params"):
        crane3d.Crane({"m_load": 2.0})


@pytest.mark.parametrize("value", [None, 0.5, 1, 0, "yes", np.float64(1.0)])
def test_actuator_is_bool_only_when_set_too(value):
    p = crane3d.Params()
    with pytest.raises(TypeError, match="actuator"):
        p.actuator = value
    assert p.actuator is False
    p.actuator = True
    assert p.actuator is True and crane3d.Params(actuator=True) == p


def test_friction_setter_names_the_parameter():
    p = crane3d.Params()
    with pytest.raises(TypeError, match="friction"):
        p.friction = 5
    with pytest.raises(crane3d.ParameterError, match="friction"):
        p.friction = "sticky"
    assert p.friction == "coulomb_viscous"


def test_crane_params_are_read_only():
    crane = crane3d.Crane(m_load=2.0)
    with pytest.raises(AttributeError, match="with_params"):
        crane.params.m_load = 3
    with pytest.raises(AttributeError, match="with_params"):
        crane.params.friction = "none"
    with pytest.raises(AttributeError, match="with_params"):
        crane.params.actuator = True
    assert crane.params.m_load == 2.0
    assert isinstance(crane.params, crane3d.Params)
    assert crane.params == crane3d.Params(m_load=2.0)
    heavier = crane.with_params(m_load=3.0)
    assert heavier.params.m_load == 3.0 and crane.params.m_load == 2.0
    assert heavier.params.friction == crane.params.friction
    with pytest.raises(crane3d.ParameterError):
        crane.with_params(m_load=-1.0)
    p = crane.params.copy()
    p.m_load = 3.0  # a copy is an ordinary, mutable Params
    assert type(p) is crane3d.Params and crane3d.Crane(p).params == heavier.params
    back = pickle.loads(pickle.dumps(crane.params))
    assert type(back) is crane3d.Params and back == crane.params


@pytest.mark.parametrize("arg", ["step_u", "step_x", "step_p"])
@pytest.mark.parametrize("value", [0, -1e-3, float("nan"), float("inf"), True])
def test_check_gradient_steps_are_validated(arg, value):
    s = crane3d.transfer_scenario(N=4, T=0.5)
    with pytest.raises(ValueError, match=arg):
        crane3d.check_gradient(s.crane, s.x0, s.t_grid, s.U, s.cost, **{arg: value})


@pytest.fixture
def no_work(monkeypatch):
    def boom(*args, **kwargs):
        raise AssertionError("validation must come before any simulation or optimisation")

    monkeypatch.setattr(crane3d.planning.result, "simulate", boom)
    monkeypatch.setattr(crane3d.planning.optimal, "_nominal_plan", boom)


@pytest.mark.parametrize("fn", ["optimize_transfer", "baseline_transfer", "compare_transfers"])
@pytest.mark.parametrize(
    "kwargs, error, pattern",
    [
        ({"settle": 0.0}, crane3d.TransferInfeasibleError, "settle"),
        ({"settle": float("nan")}, crane3d.TransferInfeasibleError, "settle"),
        ({"settle": "5"}, TypeError, "settle"),
        ({"T": -1.0}, crane3d.TransferInfeasibleError, "T must"),
        ({"T": float("inf")}, crane3d.TransferInfeasibleError, "T must"),
        ({"T": None}, TypeError, "T must"),
        ({"N": 1}, crane3d.TransferInfeasibleError, "N must"),
        ({"N": 2.5}, TypeError, "N must"),
        ({"N": "50"}, TypeError, "N must"),
    ],
)
def test_transfer_arguments_are_checked_before_any_work(no_work, fn, kwargs, error, pattern):
    with pytest.raises(error, match=pattern):
        getattr(crane3d, fn)(crane3d.Crane(), **kwargs)


def test_transfer_with_an_absurd_bound_is_infeasible_not_a_domain_error():
    with pytest.raises(crane3d.TransferInfeasibleError, match="u_max"):
        crane3d.optimize_transfer(crane3d.Crane(), u_max=1e300)


def test_ivp_functions_reads_a_constant_pair_as_a_constant():
    crane = crane3d.Crane()
    fun, jac = crane3d.ivp_functions(crane, (5.0, -2.0))
    assert np.array_equal(fun(0.3, X1), crane.rhs(X1, [5.0, -2.0]))
    assert np.array_equal(jac(0.3, X1), crane.jacobian_x(X1, [5.0, -2.0]))
    # a (t_grid, U) pair still means piecewise-constant controls
    fun, _ = crane3d.ivp_functions(crane, ([0.0, 1.0, 2.0], [[1.0, 0.0], [0.0, 2.0]]))
    assert np.array_equal(fun(1.5, X1), crane.rhs(X1, [0.0, 2.0]))


@pytest.mark.parametrize(
    "grid", [[0.0, float("nan"), 2.0], [0.0, 2.0, 1.0], [0.0, 1.0, 1.0], [0.0, float("inf"), 2.0]]
)
def test_piecewise_constant_needs_an_increasing_finite_grid(grid):
    with pytest.raises(ValueError, match="t_grid"):
        crane3d.piecewise_constant(grid, np.zeros((2, 2)))


# ---- structure: one version, a thread setting, one field table --------------------------
def test_one_version_string():
    from importlib.metadata import version

    cmake = (ROOT / "CMakeLists.txt").read_text()
    v = re.search(r"project\(crane3d VERSION ([0-9.]+)", cmake).group(1)
    assert crane3d.__version__ == _core.__version__ == v == version("crane3d")


def test_thread_count_is_a_setting_and_results_do_not_depend_on_it():
    crane = crane3d.Crane()
    x = states(40000, seed=5)
    bad = x.copy()
    bad[[25000, 31000], 2] = 2.0  # two failing rows in the later chunks
    before = crane3d.get_num_threads()
    try:
        results = []
        for n in (1, 2, 3, 7):
            crane3d.set_num_threads(n)
            assert crane3d.get_num_threads() == n
            results.append(crane.jacobian_x(x, U1))
            with pytest.raises(crane3d.DomainError) as e:
                crane.rhs(bad, U1)
            assert e.value.row == 25000
        for r in results[1:]:
            assert np.array_equal(r, results[0])
        crane3d.set_num_threads(0)
        assert crane3d.get_num_threads() >= 1
        with pytest.raises(ValueError):
            crane3d.set_num_threads(-1)
    finally:
        crane3d.set_num_threads(before)


def test_field_table_drives_properties_dicts_and_names():
    fields = crane3d.Params.fields()
    names = [f["name"] for f in fields]
    p = crane3d.Params()
    assert names == list(p.to_dict())
    indexed = sorted((f["index"], f["name"]) for f in fields if f["index"] is not None)
    assert [n for _, n in indexed] == list(crane3d.Crane.param_names)
    assert [i for i, _ in indexed] == list(range(16))
    for f in fields:
        assert getattr(p, f["name"]) == f["default"]
        doc = getattr(crane3d.Params, f["name"]).__doc__
        if f["unit"]:
            assert f"[{f['unit']}]" in doc
        if f["constraint"] in ("> 0", ">= 0"):
            bad = 0.0 if f["constraint"] == "> 0" else -1.0
            with pytest.raises(crane3d.ParameterError) as e:
                crane3d.Params(**{f["name"]: bad})
            assert e.value.field == f["name"]


def test_docs_parameter_table_is_generated_from_the_field_table():
    from crane3d import _docgen

    text = (ROOT / "docs" / "model.md").read_text()
    assert _docgen.update(text) == text, "run: python -m crane3d._docgen docs/model.md"


# ---- a tolerance no step can meet ------------------------------------------------------
@pytest.mark.parametrize("method", ["dop853", "dopri5", "bdf"])
def test_a_relative_tolerance_below_double_precision_is_named_before_any_step(method):
    crane = crane3d.Crane()
    for call in (
        lambda: crane.step(np.zeros(8), np.array([5.0, 0.0]), 0.02, method=method, rtol=1e-300),
        lambda: crane3d.simulate(
            crane, np.zeros(8), np.linspace(0, 1, 3), np.ones((2, 2)), method=method, rtol=1e-17
        ),
    ):
        with pytest.raises(ValueError, match=r"rtol must be >= 1e-15"):
            call()
    # the floor itself is a tolerance the methods meet
    x1 = crane.step(np.zeros(8), np.array([5.0, 0.0]), 0.02, method=method, rtol=1e-15)
    assert np.all(np.isfinite(x1))
