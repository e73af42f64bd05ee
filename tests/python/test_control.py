"""crane3d.control: python-control systems of the crane.

References: the classical linear crane written from physics (rope vertical, small
angles), eq. (4) written here in its closed form asin(sin a_x / cos a_y), and crane3d's
own simulate (another integrator) for the nonlinear system."""

import warnings

import numpy as np
import pytest

ct = pytest.importorskip("control")

import crane3d  # noqa: E402
import crane3d.control as cctl  # noqa: E402


@pytest.fixture(scope="module")
def crane():
    return crane3d.Crane()


def test_names_and_shapes(crane):
    sys = cctl.linear_system(crane, coulomb="smoothed")
    assert isinstance(sys, ct.StateSpace)
    assert sys.state_labels == list(cctl.STATE_NAMES)
    assert sys.input_labels == ["u_x", "u_y"]
    assert sys.output_labels == ["x_M", "y_M", "beta_x", "beta_y"]
    assert sys.A.shape == (8, 8) and sys.B.shape == (8, 2) and sys.C.shape == (4, 8)
    assert not sys.D.any()
    assert sys.isctime()


def test_at_rest_equals_the_linear_crane_from_physics(crane):
    """Rope vertical, small angles: C1 x'' = u_x + b'(0) x' + m g a_x (the rope pulls the
    cart), l a_x'' = -x'' - g a_x; the same along y with C2. b'(0) = -c with viscous
    friction only, -(c + fc / v_eps) with the smoothed Coulomb slope."""
    p = crane.params
    C1, C2, m, g, rope = p.m_cart + p.m_bridge, p.m_cart, p.m_load, p.g, p.rope_length
    for coulomb, bx, by in (
        ("viscous", -p.c_x, -p.c_y),
        ("smoothed", -(p.c_x + p.fc_x / p.v_eps), -(p.c_y + p.fc_y / p.v_eps)),
    ):
        A = np.zeros((8, 8))
        B = np.zeros((8, 2))
        A[0:4, 4:8] = np.eye(4)
        for ax, C, b in ((0, C1, bx), (1, C2, by)):
            v, a = 4 + ax, 2 + ax
            A[v, v], A[v, a], B[v, ax] = b / C, m * g / C, 1 / C
            A[6 + ax] = -A[v] / rope
            A[6 + ax, a] -= g / rope
            B[6 + ax, ax] = -1 / (C * rope)
        sys = cctl.linear_system(crane, coulomb=coulomb)
        np.testing.assert_allclose(sys.A, A, rtol=1e-10, atol=1e-10)
        np.testing.assert_allclose(sys.B, B, rtol=1e-10, atol=1e-12)
    # the figures of the issue: -179 with the smoothed slope, -30 with viscous only
    assert round(cctl.linear_system(crane, coulomb="smoothed").A[4, 4]) == -179
    assert round(cctl.linear_system(crane, coulomb="viscous").A[4, 4]) == -30


def test_default_warns_about_the_coulomb_slope(crane):
    with pytest.warns(cctl.CoulombSlopeWarning, match="coulomb='viscous'"):
        sys = cctl.linear_system(crane)
    np.testing.assert_array_equal(sys.A, cctl.linear_system(crane, coulomb="smoothed").A)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        cctl.linear_system(crane, coulomb="smoothed")
        cctl.linear_system(crane, coulomb="viscous")
        cctl.linear_system(crane.with_params(friction="viscous"))  # nothing to warn about
        # moving much faster than v_eps: the tanh is flat, the slope does not matter
        cctl.linear_system(crane, [0, 0, 0, 0, 0.5, 0.5, 0, 0], [60.0, 50.0])


def test_sensor_output_rows_follow_eq4():
    crane = crane3d.Crane()
    x = np.array([0.1, -0.2, 0.3, -0.4, 0.05, 0.02, 0.1, -0.1])

    def beta(a):  # eq. (4), closed form
        return np.array([np.arcsin(np.sin(a[0]) / np.cos(a[1])), a[1]])

    h = 1e-6
    J = np.array([(beta(x[2:4] + h * e) - beta(x[2:4] - h * e)) / (2 * h) for e in np.eye(2)]).T
    sys = cctl.linear_system(
        crane, x, [1.0, 2.0], outputs=["beta_x", "beta_y", "x_M", "alphadot_y"], coulomb="smoothed"
    )
    np.testing.assert_allclose(sys.C[0:2, 2:4], J, rtol=1e-8)
    assert not sys.C[0:2, [0, 1, 4, 5, 6, 7]].any()
    np.testing.assert_array_equal(sys.C[2], np.eye(8)[0])
    np.testing.assert_array_equal(sys.C[3], np.eye(8)[7])
    np.testing.assert_allclose(sys.y0, [*beta(x[2:4]), x[0], x[7]], rtol=1e-12)
    np.testing.assert_array_equal(sys.f0, crane.rhs(x, [1.0, 2.0]))
    A, B = crane.linearize(x, [1.0, 2.0])
    np.testing.assert_array_equal(sys.A, A)
    np.testing.assert_array_equal(sys.B, B)


def test_nonlinear_system_matches_simulate(crane):
    nl = cctl.nonlinear_system(crane, outputs=["x_M", "y_M", "beta_x", "alpha_y"])
    assert isinstance(nl, ct.NonlinearIOSystem)
    assert nl.state_labels == list(cctl.STATE_NAMES)
    t = np.linspace(0.0, 2.0, 41)
    u = np.array([8.0, -6.0])
    r = ct.input_output_response(
        nl,
        t,
        np.tile(u[:, None], (1, t.size)),
        np.zeros(8),
        solve_ivp_kwargs={"rtol": 1e-10, "atol": 1e-12},
    )
    ref = crane3d.simulate(
        crane, np.zeros(8), [0.0, 2.0], u[None, :], t_eval=t, rtol=1e-10, atol=1e-12
    )
    np.testing.assert_allclose(r.states.T, ref.x_eval, rtol=1e-6, atol=1e-8)
    np.testing.assert_allclose(r.outputs[0], ref.x_eval[:, 0], atol=1e-8)
    np.testing.assert_allclose(
        r.outputs[2], crane3d.sensor_from_state(ref.x_eval[:, 2:4])[:, 0], atol=1e-8
    )
    np.testing.assert_allclose(r.outputs[3], ref.x_eval[:, 3], atol=1e-8)


def test_lqr_on_the_linearisation_stabilises_the_nonlinear_crane():
    """interconnect: the full model under u = -K x, K an LQR gain designed on
    linear_system; from a (0.3 m, -0.2 m) offset the cart returns and the swing dies out.
    Viscous friction: with Coulomb friction a linear feedback leaves a dead band."""
    crane = crane3d.Crane(friction="viscous")
    lin = cctl.linear_system(crane)
    K, _, _ = ct.lqr(lin, np.diag([1e4, 1e4, 10, 10, 1, 1, 1, 1]), np.eye(2))
    plant = cctl.nonlinear_system(crane, outputs=list(cctl.STATE_NAMES))
    ctrl = ct.ss([], [], [], -K, inputs=list(cctl.STATE_NAMES), outputs=["u_x", "u_y"], name="lqr")
    loop = ct.interconnect([plant, ctrl], inputs=[], outputs=list(cctl.STATE_NAMES))
    t = np.linspace(0.0, 10.0, 201)
    x0 = np.array([0.3, -0.2, 0, 0, 0, 0, 0, 0])
    r = ct.input_output_response(loop, t, 0, x0)
    assert np.abs(r.outputs[:2, -1]).max() < 5e-3  # cart back at the origin
    sway = np.abs(r.outputs[2:4])
    assert sway[:, -20:].max() < 0.5 * sway.max()  # and the (lightly damped) swing decaying
    # the nonlinear loop follows the linear one (swings of 0.13 rad: within 20 mrad)
    lin_loop = ct.ss(lin.A - lin.B @ K, np.zeros((8, 1)), np.eye(8), 0)
    rl = ct.initial_response(lin_loop, t, x0)
    np.testing.assert_allclose(r.outputs[:4], rl.outputs[:4], atol=0.03)


def test_sensor_jacobian_is_the_derivative_of_eq4():
    """crane3d.sensor_jacobian (bindings) against central differences of eq. (4) in its
    closed form, on random angles inside the domain, one row and a batch."""
    rng = np.random.default_rng(3)
    A = rng.uniform(-0.7, 0.7, size=(20, 2))

    def beta(a):
        return np.array([np.arcsin(np.sin(a[0]) / np.cos(a[1])), a[1]])

    h = 1e-6
    ref = np.array(
        [np.array([(beta(a + h * e) - beta(a - h * e)) / (2 * h) for e in np.eye(2)]).T for a in A]
    )
    J = crane3d.sensor_jacobian(A)
    assert J.shape == (20, 2, 2)
    np.testing.assert_allclose(J, ref, rtol=1e-8, atol=1e-9)
    np.testing.assert_array_equal(crane3d.sensor_jacobian(A[4]), J[4])
    np.testing.assert_array_equal(crane3d.sensor_jacobian([0.0, 0.0]), np.eye(2))
    with pytest.raises(crane3d.DomainError, match="rope_horizontal"):
        crane3d.sensor_jacobian([1.0, 1.0])


def test_discrete_linearisation_is_the_jacobian_of_the_step_at_rest(crane):
    """At rest (an equilibrium) the zero-order hold of A, B is the Jacobian of the
    model's step over dt: the reference is central differences of Crane.step (which
    refines its steps once x moves), at rtol 1e-12."""
    dt = 0.05
    cont = cctl.linear_system(crane, coulomb="viscous")
    disc = cctl.linear_system(crane, coulomb="viscous", dt=dt)
    assert disc.dt == dt and disc.isdtime()
    visc = crane.with_params(fc_x=0.0, fc_y=0.0, rotor_fc_x=0.0, rotor_fc_y=0.0)
    h, z = 1e-6, np.zeros(10)

    def step(z):
        return visc.step(z[:8], z[8:], dt, rtol=1e-12, atol=1e-14)

    fd = np.array([(step(z + h * e) - step(z - h * e)) / (2 * h) for e in np.eye(10)]).T
    np.testing.assert_allclose(disc.A, fd[:, :8], rtol=1e-7, atol=1e-9)
    np.testing.assert_allclose(disc.B, fd[:, 8:], rtol=1e-7, atol=1e-10)
    np.testing.assert_array_equal(disc.C, cont.C)
    np.testing.assert_allclose(disc.f0, np.zeros(8), atol=1e-15)  # rest stays rest


def test_discrete_nonlinear_system_steps_the_model(crane):
    dt = 0.1
    nl = cctl.nonlinear_system(crane, outputs=["x_M", "beta_y"], dt=dt)
    assert nl.isdtime() and nl.dt == dt
    t = np.arange(0, 21) * dt
    U = np.vstack([np.where(t < 1.0, 10.0, 0.0), np.full(t.size, -4.0)])
    r = ct.input_output_response(nl, t, U, np.zeros(8))
    # the reference: simulate under the same held controls, by BDF
    ref = crane3d.simulate(crane, np.zeros(8), t, U[:, :-1].T, rtol=1e-11, atol=1e-13)
    np.testing.assert_allclose(r.states.T, ref.x, rtol=1e-7, atol=1e-9)
    np.testing.assert_allclose(r.outputs[1], ref.x[:, 3], atol=1e-9)


@pytest.mark.parametrize(
    "kwargs, err, match",
    [
        ({"x": np.zeros(7)}, ValueError, r"shape \(8,\)"),
        ({"x": [0, 0, np.nan, 0, 0, 0, 0, 0]}, ValueError, "finite"),
        ({"u": [0, 0, 0]}, ValueError, r"shape \(2,\)"),
        ({"outputs": ["x_M", "z"]}, ValueError, "'z'"),
        ({"outputs": []}, ValueError, "non-empty"),
        ({"coulomb": "tanh"}, ValueError, "'tanh'"),
        ({"dt": 0.0}, ValueError, "dt must be finite and > 0"),
        ({"dt": "0.1"}, TypeError, "dt must be a number"),
        ({"x": [0, 0, 2.0, 0, 0, 0, 0, 0]}, crane3d.DomainError, "angle_out_of_range"),
    ],
)
def test_bad_input(crane, kwargs, err, match):
    with pytest.raises(err, match=match):
        cctl.linear_system(crane, **{"coulomb": "smoothed", **kwargs})


def test_not_a_crane():
    with pytest.raises(TypeError, match="crane3d.Crane"):
        cctl.linear_system(None)
    with pytest.raises(TypeError, match="crane3d.Crane"):
        cctl.nonlinear_system(42)
    with pytest.raises(ValueError, match="'q'"):
        cctl.nonlinear_system(crane3d.Crane(), outputs="q")


def test_docs_page_example_runs(capsys):
    import re
    from pathlib import Path

    text = (Path(__file__).resolve().parents[2] / "docs" / "control.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", text, re.S)
    assert len(blocks) == 1
    exec(compile(blocks[0], "docs/control.md", "exec"), {})
    assert "-29.8" in capsys.readouterr().out
