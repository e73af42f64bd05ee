"""Property-based tests of the array interface: any shape, dtype, layout, aliasing and
extreme value. Every outcome must be a correct result or a named exception (DomainError,
ValueError, TypeError, MemoryError): never a crash, a NaN or a silently truncated
answer. Correct means: equal to the single-row calls on the float64 conversion of the
input (batching, threads, conversion and aliasing change nothing), and, in the domain, to
the independent reference of reference.py."""

import numpy as np
import pytest
import reference
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import crane3d

# Bounded: about 200 examples per test, the whole file well under a minute on 2 cores.
settings.register_profile(
    "crane3d",
    max_examples=200,
    deadline=None,
    database=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)
settings.load_profile("crane3d")

CRANE = crane3d.Crane()
HALF_PI = np.pi / 2
EXTREMES = [
    0.0,
    -0.0,
    5e-324,
    1e-300,
    1.0,
    -1.0,
    HALF_PI,
    np.nextafter(HALF_PI, 0),
    3.0,
    1e15,
    1e308,
    -1e308,
    np.inf,
    -np.inf,
    np.nan,
]
DTYPES = [
    np.float64,
    np.float32,
    np.float16,
    np.longdouble,
    np.int64,
    np.int32,
    np.int8,
    np.uint16,
    np.bool_,
]
LAYOUTS = ["c", "fortran", "strided", "reversed", "list", "readonly", "broadcast"]


def entry(moderate=1.0):
    return st.one_of(
        st.floats(-moderate, moderate),
        st.floats(-moderate, moderate),
        st.sampled_from(EXTREMES),
        st.floats(allow_nan=True, allow_infinity=True),
    )


@st.composite
def values(draw, width, max_rows=10, moderate=1.0, single=None):
    """float64 data of shape (width,) or (n, width)."""
    if single is None:
        single = draw(st.booleans())
    n = 1 if single else draw(st.integers(0, max_rows))
    flat = draw(st.lists(entry(moderate), min_size=n * width, max_size=n * width))
    a = np.array(flat, dtype=np.float64).reshape(n, width)
    return a[0] if single else a


@st.composite
def presented(draw, a):
    """a in some dtype and memory layout, and the float64 array the model must see."""
    dtype = draw(st.sampled_from(DTYPES))
    layout = draw(st.sampled_from(LAYOUTS))
    with np.errstate(all="ignore"):
        typed = a.astype(dtype)
    if layout == "list" and typed.size > 0:  # an empty list has lost its width
        obj = typed.tolist()
    elif layout == "fortran":
        obj = np.asfortranarray(typed)
    elif layout == "strided":
        big = np.zeros(typed.shape[:-1] + (2 * typed.shape[-1],), dtype=dtype)
        big[..., ::2] = typed
        obj = big[..., ::2]
    elif layout == "reversed":
        obj = typed[..., ::-1].copy()[..., ::-1]
    elif layout == "readonly":
        obj = typed.copy()
        obj.flags.writeable = False
    elif layout == "broadcast" and typed.ndim == 2 and typed.shape[0] > 0:
        obj = np.broadcast_to(typed[0], typed.shape)
    else:
        obj = np.ascontiguousarray(typed)
    with np.errstate(all="ignore"):
        seen = np.asarray(obj, dtype=np.float64)
    return obj, seen


def single_outcome(call):
    """A single-row result, or the DomainError's condition."""
    try:
        return call(), None
    except crane3d.DomainError as e:
        assert e.row is None
        return None, e.condition


def check_batch(result_or_error, rows, batch_shape_single):
    """The batch outcome against the per-row outcomes: the first failing row is reported,
    otherwise every row is the single-row result exactly and finite."""
    outcome, err = result_or_error
    first_bad = next((i for i, (_, c) in enumerate(rows) if c is not None), None)
    if first_bad is not None:
        assert err is not None, "a failing row was not reported"
        assert err.condition == rows[first_bad][1]
        assert err.row == (None if batch_shape_single else first_bad)
        return
    assert err is None, f"unexpected {err!r}"
    parts = outcome if isinstance(outcome, tuple) else (outcome,)
    for k, part in enumerate(parts):
        assert part.dtype == np.float64
        expected = [r[k] if isinstance(r, tuple) else r for r, _ in rows]
        if batch_shape_single:
            assert np.array_equal(part, expected[0])
        else:
            assert part.shape[0] == len(rows)
            if rows:
                assert np.array_equal(part, np.stack(expected))
        assert np.all(np.isfinite(part)), "a result that is not finite"


def run(call):
    try:
        return call(), None
    except crane3d.DomainError as e:
        return None, e


METHODS = {
    "rhs": lambda x, u: CRANE.rhs(x, u),
    "jacobian_x": lambda x, u: CRANE.jacobian_x(x, u),
    "jacobian_u": lambda x, u: CRANE.jacobian_u(x, u),
    "jacobian_p": lambda x, u: CRANE.jacobian_p(x, u),
    "linearize": lambda x, u: CRANE.linearize(x, u),
    "hessian": lambda x, u: CRANE.hessian(x, u),
    "payload_position": lambda x, u: CRANE.payload_position(x),
}


@pytest.mark.parametrize("method", METHODS)
@given(data=st.data())
def test_methods_agree_with_single_rows_for_any_input(method, data):
    f = METHODS[method]
    xa = data.draw(values(8, moderate=1.2))
    x, x64 = data.draw(presented(xa))
    per_row_u = xa.ndim == 2 and data.draw(st.booleans())
    ua = data.draw(values(2, moderate=30.0, single=not per_row_u, max_rows=0))
    if per_row_u:
        ua = np.array(
            [data.draw(values(2, moderate=30.0, single=True)) for _ in range(xa.shape[0])]
        ).reshape(xa.shape[0], 2)
    u, u64 = data.draw(presented(ua))
    single = x64.ndim == 1
    xs = [x64] if single else list(x64)
    us = [u64] * len(xs) if u64.ndim == 1 else list(u64)
    rows = [single_outcome(lambda xi=xi, ui=ui: f(xi.copy(), ui.copy())) for xi, ui in zip(xs, us)]
    check_batch(run(lambda: f(x, u)), rows, single)


@given(data=st.data())
def test_adjoint_rhs_agrees_with_single_rows_and_rejects_bad_lam(data):
    xa = data.draw(values(8, moderate=1.2))
    x, x64 = data.draw(presented(xa))
    la = data.draw(values(8, moderate=1e3, single=xa.ndim == 1, max_rows=0))
    if xa.ndim == 2:
        la = np.array(
            [data.draw(values(8, moderate=1e3, single=True)) for _ in range(xa.shape[0])]
        ).reshape(xa.shape[0], 8)
    lam, l64 = data.draw(presented(la))
    u = np.array([3.0, -2.0])
    single = x64.ndim == 1
    xs, ls = ([x64], [l64]) if single else (list(x64), list(l64))
    rows = [
        single_outcome(lambda xi=xi, li=li: CRANE.adjoint_rhs(xi.copy(), u, li.copy()))
        for xi, li in zip(xs, ls)
    ]
    check_batch(run(lambda: CRANE.adjoint_rhs(x, u, lam)), rows, single)
    for (r, c), xi, li in zip(rows, xs, ls):
        if c is None:  # the single rows themselves: -(dF/dx)^T lam
            J = CRANE.jacobian_x(xi, u)
            with np.errstate(all="ignore"):
                ref = -J.T @ li
                bound = 1e-13 * (np.abs(J.T) @ np.abs(li))
            if np.all(np.isfinite(ref)) and np.all(np.isfinite(bound)):
                assert np.all(np.abs(r - ref) <= bound)
        elif (
            not np.all(np.isfinite(li))
            and single_outcome(lambda xi=xi: CRANE.rhs(xi, u))[1] is None
        ):
            assert c == "non_finite_costate"  # x is fine: the error is about lam


@pytest.mark.parametrize("which", ["sensor_from_state", "state_from_sensor", "sensor_jacobian"])
@given(data=st.data())
def test_sensor_conversions_for_any_input(which, data):
    f = getattr(crane3d, which)
    aa = data.draw(values(2, moderate=1.6))
    a, a64 = data.draw(presented(aa))
    single = a64.ndim == 1
    rows = [single_outcome(lambda r=r: f(r.copy())) for r in ([a64] if single else list(a64))]
    check_batch(run(lambda: f(a)), rows, single)
    for (r, c), ang in zip(rows, [a64] if single else list(a64)):
        if c is None and which == "sensor_from_state":  # eq. (4)
            assert np.sin(ang[0]) == pytest.approx(np.cos(ang[1]) * np.sin(r[0]), abs=1e-14)


@given(
    ay=st.floats(-1.5707963267948966, 1.5707963267948966, exclude_max=True, exclude_min=True),
    steps=st.integers(0, 8),
    sign=st.sampled_from([1.0, -1.0]),
)
def test_sensor_angles_at_the_domain_edge_are_finite_or_rejected(ay, steps, sign):
    ax = np.arcsin(np.cos(ay))
    for _ in range(steps):
        ax = np.nextafter(ax, 0.0)
    ax *= sign
    try:
        beta = crane3d.sensor_from_state([ax, ay])
    except crane3d.DomainError as e:
        assert e.condition in ("rope_horizontal", "angle_out_of_range")
        return
    assert np.all(np.isfinite(beta)) and abs(beta[0]) < HALF_PI
    assert np.sin(ax) == pytest.approx(np.cos(ay) * np.sin(beta[0]), abs=1e-15)
    back = crane3d.state_from_sensor(beta)  # accepted: the conversions compose
    assert abs(back[0] - ax) < 1e-7 and back[1] == ay


BAD_SHAPES = [(), (7,), (9,), (0,), (3, 7), (2, 8, 1), (1, 1, 8), (8, 2)]


@given(
    shape=st.sampled_from(BAD_SHAPES),
    method=st.sampled_from(sorted(METHODS) + ["adjoint_rhs"]),
    which=st.sampled_from(["x", "u"]),
)
def test_wrong_shapes_are_value_errors(shape, method, which):
    x = np.zeros(8) if which == "u" else np.zeros(shape)
    u = np.zeros(shape) if which == "u" else np.zeros(2)
    if method == "payload_position" and which == "u":
        return
    with pytest.raises(ValueError, match=which):
        if method == "adjoint_rhs":
            CRANE.adjoint_rhs(x, u, np.zeros(8) if which == "u" else np.zeros_like(x))
        else:
            METHODS[method](x, u)


@given(
    kind=st.sampled_from(["complex", "str", "object", "datetime", "bytes"]),
    method=st.sampled_from(sorted(METHODS)),
)
def test_non_real_inputs_are_type_errors(kind, method):
    bad = {
        "complex": np.zeros(8, dtype=complex),
        "str": np.array(["0"] * 8),
        "object": np.array([object()] * 8, dtype=object),
        "datetime": np.zeros(8, dtype="datetime64[s]"),
        "bytes": np.array([b"0"] * 8),
    }[kind]
    with pytest.raises(TypeError, match="real numbers"):
        METHODS[method](bad, [0.0, 0.0])


@st.composite
def aliased(draw):
    """x, u and out as views into one buffer, overlapping or not."""
    n = draw(st.integers(1, 6))
    method = draw(st.sampled_from(["rhs", "jacobian_x", "jacobian_u"]))
    width = {"rhs": 8, "jacobian_x": 64, "jacobian_u": 16}[method]
    size = n * width + n * 8 + n * 2 + 16
    buf = np.zeros(size)
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    buf[:] = rng.uniform(-0.3, 0.3, size)
    o0 = draw(st.integers(0, size - n * width))
    x0 = draw(st.integers(0, size - n * 8))
    per_row_u = draw(st.booleans())
    u_len = n * 2 if per_row_u else 2
    u0 = draw(st.integers(0, size - u_len))
    if draw(st.booleans()) and method == "rhs":
        x0 = o0  # out=x exactly
    out = buf[o0 : o0 + n * width].reshape((n,) + {8: (8,), 64: (8, 8), 16: (8, 2)}[width])
    x = buf[x0 : x0 + n * 8].reshape(n, 8)
    u = buf[u0 : u0 + u_len].reshape(n, 2) if per_row_u else buf[u0 : u0 + 2]
    return method, x, u, out


@given(case=aliased())
def test_out_gives_the_result_of_out_none_whatever_it_aliases(case):
    method, x, u, out = case
    f = getattr(CRANE, method)
    try:
        expected = f(x.copy(), u.copy())
    except crane3d.DomainError as e:
        with pytest.raises(crane3d.DomainError) as got:
            f(x, u, out=out)
        assert got.value.row == e.row and got.value.condition == e.condition
        return
    r = f(x, u, out=out)
    assert np.shares_memory(r, out)
    assert np.array_equal(out, expected)


@settings(max_examples=60)  # the reference solves (18) with fsolve: milliseconds per row
@given(
    data=st.data(),
    friction=st.sampled_from(["none", "viscous", "coulomb_viscous"]),
    actuator=st.booleans(),
)
def test_rhs_matches_the_independent_reference_in_the_domain(data, friction, actuator):
    crane = crane3d.Crane(friction=friction, actuator=actuator)
    p = crane.params.to_dict()
    angle = st.floats(-1.0, 1.0)
    x = np.array(
        [
            data.draw(st.floats(-5, 5)),
            data.draw(st.floats(-5, 5)),
            data.draw(angle),
            data.draw(angle),
            data.draw(st.floats(-2, 2)),
            data.draw(st.floats(-2, 2)),
            data.draw(st.floats(-4, 4)),
            data.draw(st.floats(-4, 4)),
        ]
    )
    umax = 1.0 if actuator else 30.0
    u = np.array([data.draw(st.floats(-umax, umax)), data.draw(st.floats(-umax, umax))])
    if np.sin(x[2]) ** 2 + np.sin(x[3]) ** 2 > 0.9:
        return  # the reference's Newton solve is not trusted that close to the edge
    f = crane.rhs(x, u)
    ref = reference.rhs(p, x, u)
    assert np.max(np.abs(f - ref) / np.maximum(np.abs(ref), 1.0)) < 1e-9


@given(
    name=st.sampled_from([f["name"] for f in crane3d.Params.fields()][:18]),
    value=st.one_of(
        st.floats(allow_nan=True, allow_infinity=True),
        st.integers(-(2**1100), 2**1100),
        st.sampled_from([0, -0.0, 5e-324, True, None, "1.0", 1j]),
    ),
)
def test_any_parameter_value_is_accepted_exactly_or_rejected_by_name(name, value):
    try:
        p = crane3d.Params(**{name: value})
    except crane3d.ParameterError as e:
        assert e.field == name
        return
    except TypeError as e:
        assert name in str(e)
        assert not isinstance(value, (int, float)) or isinstance(value, bool)
        return
    assert getattr(p, name) == float(value)  # no truncation or rounding beyond float64's
    assert crane3d.Params.from_dict(p.to_dict()) == p
