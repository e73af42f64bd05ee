"""crane3d.casadi: the core as CasADi Functions.

References are independent of the bridge: the crane written symbolically in CasADi
(bench/alternatives.py, CasADi's own AD for every derivative), CasADi's CVODES on it with
exact second-order sensitivities, and crane3d's Python API called directly."""

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ca = pytest.importorskip("casadi")

import crane3d  # noqa: E402
import crane3d.casadi as cc  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "bench"))
sys.path.insert(0, str(ROOT / "examples"))

from alternatives import casadi_symbolic_model  # noqa: E402

X0 = np.array([0.1, 0.2, 0.05, -0.03, 0.3, -0.2, 0.3, 0.1])
U0 = np.array([3.0, -2.0])


@pytest.fixture(scope="module")
def crane():
    return crane3d.Crane()


@pytest.fixture(scope="module")
def symbolic(crane):
    x, u, f = casadi_symbolic_model(ca, crane.params.to_dict())
    return x, u, f, ca.Function("F_sym", [x, u], [f])


def columns(rng, n):
    X = X0[:, None] + 0.05 * rng.standard_normal((8, n))
    U = U0[:, None] + rng.standard_normal((2, n))
    return X, U


def rel(a, b):
    return np.abs(np.asarray(a) - np.asarray(b)).max() / np.abs(np.asarray(b)).max()


# ---- values and first derivatives ---------------------------------------------------------
@pytest.mark.parametrize("n", [1, 3])
def test_rhs_value_and_jacobian_match_symbolic_model(crane, symbolic, n):
    xs, us, fs, Fsym = symbolic
    X, U = columns(np.random.default_rng(n), n)
    F = cc.rhs_function(crane, n)
    Xm, Um = ca.MX.sym("x", 8, n), ca.MX.sym("u", 2, n)
    f = F(Xm, Um)
    jac = ca.Function("j", [Xm, Um], [f, ca.jacobian(f, Xm), ca.jacobian(f, Um)])
    val, Jx, Ju = (np.array(v) for v in jac(X, U))
    Js = ca.Function("js", [xs, us], [ca.jacobian(fs, xs), ca.jacobian(fs, us)])
    for k in range(n):
        np.testing.assert_allclose(val[:, k], np.array(Fsym(X[:, k], U[:, k])).ravel(), rtol=1e-10)
        Ax, Bu = (np.array(v) for v in Js(X[:, k], U[:, k]))
        b = slice(8 * k, 8 * k + 8)
        assert rel(Jx[b, b], Ax) < 1e-10
        assert rel(Ju[b, 2 * k : 2 * k + 2], Bu) < 1e-10
    # the columns do not couple: every off-diagonal block is structurally zero
    off = Jx.copy()
    for k in range(n):
        off[8 * k : 8 * k + 8, 8 * k : 8 * k + 8] = 0
    assert not off.any()


def test_forward_and_reverse_directional_derivatives(crane):
    rng = np.random.default_rng(1)
    X, U = columns(rng, 2)
    F = cc.rhs_function(crane, 2)
    A, B = crane.linearize(X.T, U.T)
    dx, du, lam = (
        rng.standard_normal((8, 2)),
        rng.standard_normal((2, 2)),
        rng.standard_normal((8, 2)),
    )
    fwd = F.forward(1)(X, U, 0, dx, du)
    expect = np.stack([A[k] @ dx[:, k] + B[k] @ du[:, k] for k in range(2)], axis=1)
    np.testing.assert_allclose(np.array(fwd), expect, rtol=1e-13, atol=1e-12)
    ax, au = F.reverse(1)(X, U, 0, lam)
    np.testing.assert_allclose(
        np.array(ax), np.stack([A[k].T @ lam[:, k] for k in range(2)], 1), rtol=1e-13, atol=1e-12
    )
    np.testing.assert_allclose(
        np.array(au), np.stack([B[k].T @ lam[:, k] for k in range(2)], 1), rtol=1e-13, atol=1e-12
    )


def test_step_value_and_jacobian_are_crane_step(crane):
    X, U = columns(np.random.default_rng(2), 3)
    P = cc.step_function(crane, 0.1, n=3)
    Xm, Um = ca.MX.sym("x", 8, 3), ca.MX.sym("u", 2, 3)
    f = P(Xm, Um)
    val, Jx, Ju = (
        np.array(v)
        for v in ca.Function("j", [Xm, Um], [f, ca.jacobian(f, Xm), ca.jacobian(f, Um)])(X, U)
    )
    xp, A, B = crane.step(X.T, U.T, 0.1, sensitivities=True)
    np.testing.assert_array_equal(val, xp.T)
    for k in range(3):
        np.testing.assert_array_equal(Jx[8 * k : 8 * k + 8, 8 * k : 8 * k + 8], A[k])
        np.testing.assert_array_equal(Ju[8 * k : 8 * k + 8, 2 * k : 2 * k + 2], B[k])


# ---- second derivatives -------------------------------------------------------------------
@pytest.mark.parametrize("n", [1, 3])
def test_rhs_hessian_matches_symbolic_model(crane, symbolic, n):
    xs, us, fs, Fsym = symbolic
    rng = np.random.default_rng(10 + n)
    X, U = columns(rng, n)
    L = rng.standard_normal((8, n))
    F = cc.rhs_function(crane, n)
    Xm, Um = ca.MX.sym("x", 8, n), ca.MX.sym("u", 2, n)
    H = ca.Function("H", [Xm, Um], [ca.hessian(ca.dot(L, F(Xm, Um)), ca.veccat(Xm, Um))[0]])
    Xs, Us = ca.SX.sym("x", 8, n), ca.SX.sym("u", 2, n)
    fsym = ca.horzcat(*[Fsym(Xs[:, k], Us[:, k]) for k in range(n)])
    Hs = ca.Function("Hs", [Xs, Us], [ca.hessian(ca.dot(L, fsym), ca.veccat(Xs, Us))[0]])
    # Crane.hessian: AD through the analytic Jacobian, exact to rounding
    assert rel(H(X, U), Hs(X, U)) < 1e-11


def test_crane_hessian_against_symbolic_model_and_differences(crane, symbolic):
    """Crane.hessian (bindings: AD through calcDiff) against CasADi's AD of the symbolic
    model, central differences of crane.linearize, and its own symmetry; batches too."""
    xs, us, fs, _ = symbolic
    z = ca.vertcat(xs, us)
    Hs = ca.Function("Hs", [xs, us], [ca.vertcat(*[ca.hessian(fs[i], z)[0] for i in range(8)])])
    rng = np.random.default_rng(5)
    X, U = columns(rng, 4)
    X[:, 1] = [0.1, 0, 0.2, 0, 0.001, 0, 0, 0]  # on an axis: one angle exactly 0
    H = crane.hessian(X.T, U.T)
    assert H.shape == (4, 8, 10, 10)
    for k in range(4):
        ref = np.array(Hs(X[:, k], U[:, k])).reshape(8, 10, 10)
        assert rel(H[k], ref) < 1e-11
        np.testing.assert_array_equal(H[k], crane.hessian(X[:, k], U[:, k]))
        assert rel(H[k], H[k].transpose(0, 2, 1)) < 1e-12

        def jac(zz):
            A, B = crane.linearize(zz[:8], zz[8:])
            return np.concatenate([A, B], axis=1)

        z0, h = np.concatenate([X[:, k], U[:, k]]), 1e-6
        fd = np.stack([(jac(z0 + h * e) - jac(z0 - h * e)) / (2 * h) for e in np.eye(10)], 2)
        assert rel(H[k], fd) < 1e-6


def test_crane_hessian_at_rest_and_bad_input(crane):
    # at rest with u = 0 (the fallback: central differences of the Jacobian), physics:
    # F is odd, F(-x, -u) = -F(x, u) (friction, gravity and v^2 tan terms all are), so
    # every second derivative vanishes there
    x, u = np.array([0.05, -0.1, 0.2, -0.1, 0.3, 0.1, -0.2, 0.4]), np.array([5.0, -3.0])
    np.testing.assert_allclose(crane.rhs(-x, -u), -crane.rhs(x, u), rtol=1e-14)
    np.testing.assert_allclose(crane.hessian(np.zeros(8), np.zeros(2)), 0.0, atol=1e-12)
    with pytest.raises(crane3d.DomainError, match="angle_out_of_range"):
        crane.hessian([0, 0, 2.0, 0, 0, 0, 0, 0], U0)
    with pytest.raises(crane3d.DomainError, match="row 1"):
        crane.hessian(np.array([X0, [0, 0, np.nan, 0, 0, 0, 0, 0]]), U0)
    with pytest.raises(ValueError, match="shape"):
        crane.hessian(np.zeros(7), U0)


def test_step_hessian_matches_cvodes_second_order_sensitivities(crane, symbolic):
    xs, us, fs, _ = symbolic
    dt = 0.1
    integ = ca.integrator(
        "I", "cvodes", {"x": xs, "p": us, "ode": fs}, 0.0, dt, {"abstol": 1e-13, "reltol": 1e-13}
    )
    Xm, Um = ca.MX.sym("x", 8), ca.MX.sym("u", 2)
    lam = ca.DM(np.arange(1.0, 9.0))
    ref = ca.Function(
        "Href", [Xm, Um], [ca.hessian(ca.dot(lam, integ(x0=Xm, p=Um)["xf"]), ca.vertcat(Xm, Um))[0]]
    )
    P = cc.step_function(crane, dt, rtol=1e-10, atol=1e-12)
    H = ca.Function("H", [Xm, Um], [ca.hessian(ca.dot(lam, P(Xm, Um)), ca.vertcat(Xm, Um))[0]])
    assert rel(H(X0, U0), ref(X0, U0)) < 1e-7


def test_second_order_false_is_an_error_not_a_silent_approximation(crane):
    F = cc.rhs_function(crane, second_order=False)
    Xm, Um = ca.MX.sym("x", 8), ca.MX.sym("u", 2)
    f = F(Xm, Um)
    ca.Function("J", [Xm, Um], [ca.jacobian(f, Xm)])  # first derivatives still work
    with pytest.raises(RuntimeError, match="second derivatives are off"):
        ca.Function("H", [Xm, Um], [ca.hessian(ca.sum1(f), Xm)[0]])


# ---- CasADi's tools on top ----------------------------------------------------------------
def test_cvodes_integrator_on_rhs_function_with_sensitivities(crane, symbolic):
    """Multiple shooting through CasADi's own integrator: it asks for the Jacobian of F
    and for derivatives of its forward derivative (the Jacobian's Jacobian)."""
    xs, us, fs, _ = symbolic
    F = cc.rhs_function(crane)
    x, u = ca.MX.sym("x", 8), ca.MX.sym("u", 2)
    opts = {"abstol": 1e-12, "reltol": 1e-12}
    ours = ca.integrator("I1", "cvodes", {"x": x, "p": u, "ode": F(x, u)}, 0.0, 0.1, opts)
    theirs = ca.integrator("I2", "cvodes", {"x": xs, "p": us, "ode": fs}, 0.0, 0.1, opts)

    def jac(integ):
        xf = integ(x0=x, p=u)["xf"]
        return ca.Function("j", [x, u], [xf, ca.jacobian(xf, ca.vertcat(x, u))])

    a, Ja = jac(ours)(X0, U0)
    b, Jb = jac(theirs)(X0, U0)
    np.testing.assert_allclose(np.array(a), np.array(b), rtol=1e-9, atol=1e-11)
    assert rel(Ja, Jb) < 1e-8
    np.testing.assert_allclose(
        np.array(a).ravel(), crane.step(X0, U0, 0.1, rtol=1e-12, atol=1e-14), rtol=1e-9, atol=1e-11
    )


def test_inside_sx_graphs(crane):
    """SX expressions (what do-mpc builds by default) can call the function; their
    derivatives go through the same analytic Jacobian and Crane.hessian."""
    F = cc.rhs_function(crane)
    x, u = ca.SX.sym("x", 8), ca.SX.sym("u", 2)
    f = F(x, u)
    g = ca.Function("g", [x, u], [f, ca.jacobian(f, x), ca.hessian(ca.sum1(f), x)[0]])
    v, J, H = (np.array(a) for a in g(X0, U0))
    np.testing.assert_array_equal(v.ravel(), crane.rhs(X0, U0))
    np.testing.assert_array_equal(J, crane.jacobian_x(X0, U0))
    np.testing.assert_allclose(H, crane.hessian(X0, U0)[:, :8, :8].sum(0), rtol=1e-13, atol=1e-13)
    integ = ca.integrator(
        "I", "cvodes", {"x": x, "p": u, "ode": f}, 0.0, 0.1, {"abstol": 1e-12, "reltol": 1e-12}
    )
    np.testing.assert_allclose(
        np.array(integ(x0=X0, p=U0)["xf"]).ravel(),
        crane.step(X0, U0, 0.1, rtol=1e-12, atol=1e-14),
        rtol=1e-9,
        atol=1e-11,
    )


def test_opti_finds_the_equilibrium_force(crane):
    """Opti with IPOPT (exact Hessian through the second derivatives): the force holding
    the cart at 0.2 m/s along x against friction, with the rope vertical."""
    F = cc.rhs_function(crane)
    opti = ca.Opti()
    u = opti.variable(2)
    x = ca.DM([0, 0, 0, 0, 0.2, 0, 0, 0])
    opti.minimize(ca.sumsqr(F(x, u)[4:6]))
    opti.solver("ipopt", {"print_time": False}, {"print_level": 0, "sb": "yes"})
    sol = opti.solve()
    p = crane.params
    expect = p.c_x * 0.2 + p.fc_x * np.tanh(0.2 / p.v_eps)  # from physics: force = friction
    np.testing.assert_allclose(sol.value(u), [expect, 0.0], atol=1e-8)


def test_transfer_ocp_reaches_optimize_transfer_optimum(crane):
    from casadi_transfer_ocp import transfer_ocp

    N, T = 50, 5.0
    # the step at rtol 1e-12: at its default 1e-8 the optimum of the discretised NLP lies
    # ~2e-6 above the continuous problem's (measured: 4.948673e-4 against 4.948665e-4)
    step = cc.step_function(crane, T / N, n=N, rtol=1e-12, atol=1e-14)
    U, X, J, stats = transfer_ocp(step, crane, T=T, N=N, hessian="exact", tol=1e-12)
    assert stats["success"], stats
    assert stats["max_gap"] < 1e-8
    ref = crane3d.optimize_transfer(crane, T=T, N=N)
    # two algorithms (multiple shooting + interior point, single shooting + SQP) on one
    # optimum; neither can be below the other's by more than the tolerances allow
    assert abs(J - ref.J) / ref.J < 1e-6
    assert ref.J <= J * (1 + 1e-9)
    # the optimum, simulated by BDF (another integrator), lands on the target at rest
    sim = crane3d.simulate(crane, X[0], np.linspace(0, T, N + 1), U, rtol=1e-10, atol=1e-12)
    assert np.abs(sim.x[-1, :2] - [1.0, 0.5]).max() < 1e-5
    assert np.abs(sim.x[-1, 2:]).max() < 1e-4


def test_optimize_transfer_stops_at_the_optimum_whatever_its_tolerance(crane):
    # the default stop and a tight one land on the same J: the result does not depend on
    # where a stopping test happens to fire (with L-BFGS-B they were 1e-3 apart)
    a = crane3d.optimize_transfer(crane)
    b = crane3d.optimize_transfer(crane, tol=1e-16, max_iter=3000)
    assert abs(a.J - b.J) / b.J < 1e-9
    # and the integrator's tolerance does not move it either
    c = crane3d.optimize_transfer(crane, rtol=1e-11, atol=1e-13)
    assert abs(a.J - c.J) / c.J < 1e-9


def test_example_script_runs():
    r = subprocess.run(
        [sys.executable, str(ROOT / "examples" / "casadi_transfer_ocp.py")],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert r.returncode == 0, r.stderr[-2000:]
    rel_diff = float(r.stdout.split("relative difference: ")[1].split()[0])
    assert rel_diff < 1e-6
    assert r.stderr == ""


# ---- bad input --------------------------------------------------------------------------
def test_domain_errors_are_casadi_exceptions_and_print_nothing(crane, capfd):
    F = cc.rhs_function(crane)
    with pytest.raises(RuntimeError, match="angle_out_of_range"):
        F([0, 0, 2.0, 0, 0, 0, 0, 0], U0)
    with pytest.raises(RuntimeError, match="non_finite_state"):
        F([0, 0, np.nan, 0, 0, 0, 0, 0], U0)
    with pytest.raises(RuntimeError, match="is not finite"):
        cc.step_function(crane, 0.1)(X0, [np.nan, 0])
    out = capfd.readouterr()
    assert out.err == "" and out.out == ""
    # inside a CasADi expression graph, CasADi itself prints the failing call's inputs to
    # stderr (its behaviour for any function); no Python traceback comes with them
    J = F.jacobian()
    with pytest.raises(RuntimeError, match="non_finite_state"):
        J([0, 0, np.inf, 0, 0, 0, 0, 0], U0, 0)
    out = capfd.readouterr()
    assert "Traceback" not in out.err


def ipopt_through_the_domain_edge(F):
    """IPOPT's first trial point is alpha_x = 2.4 rad, outside the domain: a failed
    evaluation it must back off from."""
    a = ca.MX.sym("a")
    x = ca.vertcat(0, 0, a, 0, 0, 0, 0, 0)
    nlp = {"x": a, "f": (a - 1.2) ** 2 + 1e-6 * ca.sumsqr(F(x, ca.DM.zeros(2)))}
    opts = {"print_time": False, "ipopt.print_level": 0, "ipopt.sb": "yes"}
    opts["ipopt.hessian_approximation"] = "limited-memory"
    solver = ca.nlpsol("s", "ipopt", nlp, opts)
    sol = solver(x0=0.0)
    return solver.stats(), float(sol["x"])


def test_on_error_fail_is_a_silent_failed_evaluation(crane, capfd):
    F = cc.rhs_function(crane, on_error="fail")
    stats, a = ipopt_through_the_domain_edge(F)
    assert stats["success"] and abs(a - 1.2) < 1e-2
    out = capfd.readouterr()
    assert out.err == "" and out.out == ""
    with pytest.raises(RuntimeError, match="Evaluation failed"):
        F([0, 0, 2.0, 0, 0, 0, 0, 0], U0)
    x = ca.MX.sym("x", 8)
    nested = ca.Function("nested", [x], [2 * F(x, U0)])
    with pytest.raises(RuntimeError, match="Evaluation failed"):
        nested([0, 0, 2.0, 0, 0, 0, 0, 0])
    assert capfd.readouterr().err == ""


def test_on_error_raise_inside_ipopt_is_a_rejected_trial_point(crane, capfd):
    stats, a = ipopt_through_the_domain_edge(cc.rhs_function(crane))
    assert stats["success"] and abs(a - 1.2) < 1e-2
    err = capfd.readouterr().err
    assert "angle_out_of_range" in err  # CasADi's warning carries crane3d's message
    assert "Traceback" not in err


def test_wrong_dimensions_are_casadi_exceptions(crane):
    F = cc.rhs_function(crane, 2)
    with pytest.raises(RuntimeError):
        F(np.zeros(7), np.zeros(2))  # needs (8, 2) (or a column to repeat) and (2, 2)
    with pytest.raises(RuntimeError):
        F(np.zeros((8, 3)), np.zeros((2, 2)))
    with pytest.raises(RuntimeError):
        F(ca.MX.sym("x", 7, 2), ca.MX.sym("u", 2, 2))


def test_null_outputs_are_not_written(crane, monkeypatch):
    """CasADi passes NULL for outputs nobody needs; the callbacks skip them. Here only
    the u-block of the Jacobian is used, so jac_x arrives as NULL."""
    seen = []
    original = cc._writable

    def spy(buf):
        out = original(buf)
        seen.append(None if out is None else out.size)
        return out

    monkeypatch.setattr(cc, "_writable", spy)
    F = cc.rhs_function(crane)
    x, u = ca.MX.sym("x", 8), ca.MX.sym("u", 2)
    Jx, Ju = F.jacobian()(x, u, 0)
    only_u = ca.Function("only_u", [x, u], [Ju])
    np.testing.assert_array_equal(np.array(only_u(X0, U0)), crane.jacobian_u(X0, U0))
    assert seen == [None, 16]
    seen.clear()
    both = ca.Function("both", [x, u], [Jx, Ju])
    Ax, Bu = both(X0, U0)
    np.testing.assert_array_equal(np.array(Ax), crane.jacobian_x(X0, U0))
    assert seen == [64, 16]


@pytest.mark.parametrize(
    "kwargs, err",
    [
        ({"dt": 0.0}, ValueError),
        ({"dt": float("nan")}, ValueError),
        ({"dt": 0.1, "n": 0}, ValueError),
        ({"dt": 0.1, "method": "bdf"}, ValueError),
        ({"dt": 0.1, "rtol": -1.0}, ValueError),
        ({"dt": 0.1, "on_error": "ignore"}, ValueError),
    ],
)
def test_bad_construction_arguments(crane, kwargs, err):
    with pytest.raises(err):
        cc.step_function(crane, **kwargs)


def test_a_function_dropped_after_use_keeps_working(crane):
    """CasADi links Python callbacks weakly; the functions are kept alive here."""
    import gc

    x, u = ca.MX.sym("x", 8), ca.MX.sym("u", 2)
    f = ca.Function("f", [x, u], [cc.rhs_function(crane)(x, u)])
    g = ca.Function("g", [x, u], [ca.jacobian(f(x, u), x)])
    gc.collect()
    np.testing.assert_array_equal(np.array(f(X0, U0)).ravel(), crane.rhs(X0, U0))
    np.testing.assert_array_equal(np.array(g(X0, U0)), crane.jacobian_x(X0, U0))


def test_not_a_crane():
    with pytest.raises(TypeError, match="crane3d.Crane"):
        cc.rhs_function("crane")


def test_docs_page_examples_run(capsys):
    import re

    text = (ROOT / "docs" / "casadi.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", text, re.S)
    assert len(blocks) == 2
    for i, code in enumerate(blocks):
        exec(compile(code, f"docs/casadi.md block {i}", "exec"), {})
    out = capsys.readouterr().out
    J = float(re.search(r"J = ([0-9.e-]+)", out).group(1))
    ref = crane3d.optimize_transfer(crane3d.Crane())
    assert abs(J - ref.J) / ref.J < 1e-6
