"""The model from Python: against the independent NumPy reference, every shape, every
error, the parameters object."""

import pickle

import numpy as np
import pytest
import reference

import crane3d

PARAM_SETS = {
    "lab": {},
    "frictionless": {"friction": "none"},
    "viscous": {"friction": "viscous"},
    "heavy payload": {"m_load": 2 * 1.155},
    "rope 2 m": {"rope_length": 2.0},
    "actuator": {"actuator": True},
}


@pytest.mark.parametrize("name", PARAM_SETS)
def test_rhs_matches_independent_reference(name):
    crane = crane3d.Crane(**PARAM_SETS[name])
    p = crane.params.to_dict()
    rng = np.random.default_rng(1)
    x, u = reference.random_states(rng, 200, max_angle=0.6, umax=1.0 if p["actuator"] else 30)
    f = crane.rhs(x, u)
    ref = np.array([reference.rhs(p, xi, ui) for xi, ui in zip(x, u)])
    scale = np.maximum(np.abs(ref), 1.0)
    assert np.max(np.abs(f - ref) / scale) < 1e-10


def test_jacobians_match_central_differences_of_the_reference():
    crane = crane3d.Crane()
    p = crane.params.to_dict()
    rng = np.random.default_rng(2)
    x, u = reference.random_states(rng, 10, max_angle=0.6)
    h = 1e-6
    for xi, ui in zip(x, u):
        A, B = crane.linearize(xi, ui)
        for j in range(8):
            e = np.zeros(8)
            e[j] = h
            fd = (reference.rhs(p, xi + e, ui) - reference.rhs(p, xi - e, ui)) / (2 * h)
            assert np.allclose(A[:, j], fd, rtol=1e-5, atol=1e-5 * np.abs(A).max())
        for j in range(2):
            e = np.zeros(2)
            e[j] = h
            fd = (reference.rhs(p, xi, ui + e) - reference.rhs(p, xi, ui - e)) / (2 * h)
            assert np.allclose(B[:, j], fd, rtol=1e-5, atol=1e-8)


def test_shapes_single_and_batch():
    crane = crane3d.Crane()
    x1 = np.array([0.1, 0.2, 0.05, -0.03, 0.1, -0.2, 0.3, 0.1])
    u1 = np.array([3.0, -2.0])
    X = np.tile(x1, (5, 1))
    U = np.tile(u1, (5, 1))
    assert crane.rhs(x1, u1).shape == (8,)
    assert crane.rhs(X, U).shape == (5, 8)
    assert crane.rhs(X, u1).shape == (5, 8)  # one control for all rows
    assert crane.jacobian_x(x1, u1).shape == (8, 8)
    assert crane.jacobian_x(X, U).shape == (5, 8, 8)
    assert crane.jacobian_u(X, U).shape == (5, 8, 2)
    assert crane.jacobian_p(x1, u1).shape == (8, 16)
    assert crane.jacobian_p(X, U).shape == (5, 8, 16)
    assert crane.adjoint_rhs(X, U, X).shape == (5, 8)
    A, B = crane.linearize(X, U)
    assert A.shape == (5, 8, 8) and B.shape == (5, 8, 2)
    assert crane.payload_position(X).shape == (5, 3)
    assert crane.payload_position(x1).shape == (3,)
    # batch rows equal single calls, and lists work
    assert np.array_equal(crane.rhs(X, U)[3], crane.rhs(list(x1), list(u1)))
    assert np.array_equal(crane.jacobian_x(X, U)[2], crane.jacobian_x(x1, u1))
    lam = np.arange(8.0)
    assert np.allclose(crane.adjoint_rhs(x1, u1, lam), -crane.jacobian_x(x1, u1).T @ lam)
    assert crane.rhs(np.zeros((0, 8)), u1).shape == (0, 8)


def test_large_batches_use_both_threads_and_agree():
    crane = crane3d.Crane()
    rng = np.random.default_rng(3)
    x, u = reference.random_states(rng, 20000, max_angle=0.5)
    f = crane.rhs(x, u)
    for i in (0, 9999, 10000, 19999):
        assert np.array_equal(f[i], crane.rhs(x[i], u[i]))


def test_other_dtypes_and_layouts_are_converted():
    crane = crane3d.Crane()
    x = np.zeros((4, 8))
    ref = crane.rhs(x, [1.0, 2.0])
    assert np.array_equal(crane.rhs(x.astype(np.float32), [1, 2]), ref)
    assert np.array_equal(crane.rhs(np.asfortranarray(x), [1.0, 2.0]), ref)
    assert np.array_equal(crane.rhs(np.zeros((8, 4)).T, [1.0, 2.0]), ref)


def test_bad_inputs_raise_clear_errors():
    crane = crane3d.Crane()
    x = np.zeros(8)
    with pytest.raises(ValueError, match=r"shape \(8,\) or \(N, 8\)"):
        crane.rhs(np.zeros(7), [0, 0])
    with pytest.raises(ValueError, match=r"u has 3 rows but x has 2"):
        crane.rhs(np.zeros((2, 8)), np.zeros((3, 2)))
    with pytest.raises(TypeError, match="real numbers"):
        crane.rhs(np.array(["a"] * 8), [0, 0])
    with pytest.raises(TypeError, match="real numbers"):
        crane.rhs(np.zeros(8, dtype=complex), [0, 0])
    bad = np.zeros((3, 8))
    bad[2, 4] = np.nan
    with pytest.raises(crane3d.DomainError) as e:
        crane.rhs(bad, [0, 0])
    assert e.value.condition == "non_finite_state" and e.value.row == 2
    assert isinstance(e.value, ValueError)
    with pytest.raises(crane3d.DomainError) as e:
        crane.jacobian_x(x, [np.inf, 0])
    assert e.value.condition == "non_finite_control" and e.value.row is None
    swung = x.copy()
    swung[2] = 1.7
    with pytest.raises(crane3d.DomainError, match="angle_out_of_range") as e:
        crane.rhs(swung, [0, 0])
    assert e.value.values[0] == 1.7
    swung[2] = swung[3] = 0.8
    with pytest.raises(crane3d.DomainError) as e:
        crane.payload_position(swung)
    assert e.value.condition == "rope_horizontal"
    heavy = crane3d.Crane(m_load=2 * 1.155)
    y = x.copy()
    y[3] = 0.9
    with pytest.raises(crane3d.DomainError) as e:
        heavy.rhs(y, [0, -20])
    assert e.value.condition == "degenerate_system"
    with pytest.raises(crane3d.DomainError) as e:
        heavy.rhs(y, [100, 0])
    assert e.value.condition == "negative_discriminant"


def test_sensor_conversions_invert_each_other():
    alpha = np.array([[0.2, -0.1], [0.0, 0.3], [-0.5, 0.4]])
    beta = crane3d.sensor_from_state(alpha)
    assert np.allclose(np.sin(alpha[:, 0]), np.cos(alpha[:, 1]) * np.sin(beta[:, 0]))  # (4)
    assert np.allclose(crane3d.state_from_sensor(beta), alpha)
    assert crane3d.sensor_from_state(alpha[0]).shape == (2,)
    with pytest.raises(crane3d.DomainError) as e:
        crane3d.sensor_from_state([[0.1, 0.1], [0.8, 0.8]])
    assert e.value.row == 1


def test_params_object():
    p = crane3d.Params(m_load=2.0, friction="viscous")
    assert p.m_load == 2.0 and p.friction == "viscous" and p.m_cart == 1.155
    assert "m_load=2.0" in repr(p)
    assert p == crane3d.Params.from_dict(p.to_dict())
    assert p != crane3d.Params()
    assert pickle.loads(pickle.dumps(p)) == p
    assert crane3d.Params.param_names == crane3d.Crane.param_names
    assert len(crane3d.Crane.param_names) == 16
    with pytest.raises(crane3d.ParameterError, match="m_cart") as e:
        crane3d.Params(m_cart=0)
    assert e.value.field == "m_cart" and isinstance(e.value, ValueError)
    with pytest.raises(crane3d.ParameterError, match="rope_length"):
        crane3d.Params(rope_length=float("nan"))
    with pytest.raises(crane3d.ParameterError, match="friction"):
        crane3d.Params(friction="sticky")
    with pytest.raises(TypeError, match="unknown parameter 'mass'"):
        crane3d.Params(mass=1)
    with pytest.raises(TypeError, match="real number"):
        crane3d.Params(m_load="heavy")
    q = crane3d.Params()
    with pytest.raises(crane3d.ParameterError):
        q.v_eps = -1.0
    assert q.v_eps == 0.01  # a rejected value leaves the object as it was
    crane = crane3d.Crane(p, rope_length=1.0)
    assert crane.params.rope_length == 1.0 and crane.params.m_load == 2.0
    with pytest.raises(crane3d.ParameterError):
        crane3d.Crane(m_bridge=-2)


def test_out_argument_writes_in_place():
    crane = crane3d.Crane()
    x = np.zeros((3, 8))
    out = np.empty((3, 8))
    r = crane.rhs(x, [1.0, 0.0], out=out)
    assert r is out or np.shares_memory(r, out)
    assert np.array_equal(out, crane.rhs(x, [1.0, 0.0]))
    J = np.empty((3, 8, 8))
    crane.jacobian_x(x, [1.0, 0.0], out=J)
    assert np.array_equal(J, crane.jacobian_x(x, [1.0, 0.0]))
    with pytest.raises(ValueError, match="shape"):
        crane.rhs(x, [1.0, 0.0], out=np.empty((3, 7)))
    with pytest.raises(TypeError, match="float64"):
        crane.rhs(x, [1.0, 0.0], out=np.empty((3, 8), dtype=np.float32))


def test_crane_and_cost_pickle():
    crane = crane3d.Crane(m_load=2.0, friction="viscous")
    back = pickle.loads(pickle.dumps(crane))
    assert back.params == crane.params
    x = np.array([0.1, 0.2, 0.05, -0.03, 0.1, -0.2, 0.3, 0.1])
    assert np.array_equal(back.rhs(x, [1.0, 2.0]), crane.rhs(x, [1.0, 2.0]))
    cost = crane3d.QuadraticCost(np.arange(1.0, 9.0), 1e-3, 100.0, np.ones(8))
    c2 = pickle.loads(pickle.dumps(cost))
    assert isinstance(c2, crane3d.QuadraticCost) and np.array_equal(c2.Q, cost.Q)


def test_c_contiguous_float64_batches_are_not_copied():
    import tracemalloc

    crane = crane3d.Crane()
    X = np.zeros((100_000, 8))
    U = np.zeros((100_000, 2))
    out = np.empty((100_000, 8))

    def peak(x):
        tracemalloc.start()
        crane.rhs(x, U, out=out)
        _, p = tracemalloc.get_traced_memory()
        tracemalloc.stop()
        return p

    assert peak(X) < X.nbytes / 10  # used in place
    assert peak(np.asfortranarray(X)) >= X.nbytes  # the check can tell: this one is copied
