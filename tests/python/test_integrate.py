"""simulate / cost_gradient from Python: against SciPy's solve_ivp with the SciPy
callables, the adjoint gradient against central differences, errors, and threads."""

import threading
import time

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import crane3d


@pytest.fixture(scope="module")
def transfer():
    return crane3d.transfer_scenario()


def test_simulate_agrees_with_solve_ivp(transfer):
    sc = transfer
    crane = sc.crane
    r = crane3d.simulate(crane, sc.x0, sc.t_grid, sc.U, rtol=1e-10, atol=1e-12)
    assert r.x.shape == (101, 8) and r.stats["steps"] > 0
    # solve_ivp (Radau, analytic Jacobian through the SciPy callables), interval by interval
    x = sc.x0.copy()
    for k in range(len(sc.U)):
        fun, jac = crane3d.ivp_functions(crane, (sc.t_grid, sc.U))
        sol = solve_ivp(
            fun,
            (sc.t_grid[k], sc.t_grid[k + 1]),
            x,
            method="Radau",
            jac=jac,
            rtol=1e-11,
            atol=1e-13,
        )
        assert sol.success
        x = sol.y[:, -1]
    assert np.max(np.abs(x - r.x[-1])) < 1e-7


def test_dense_output_and_methods(transfer):
    sc = transfer
    te = np.linspace(0, 5, 11)
    r = crane3d.simulate(sc.crane, sc.x0, sc.t_grid, sc.U, t_eval=te, rtol=1e-11, atol=1e-13)
    assert np.allclose(r.x_eval[::2], r.x[::20], atol=1e-9)
    a = crane3d.simulate(sc.crane, sc.x0, sc.t_grid, sc.U, method="adams", rtol=1e-11, atol=1e-13)
    assert np.max(np.abs(a.x - r.x)) < 1e-8


def test_cost_gradient_passes_check_gradient(transfer):
    sc = transfer
    check = crane3d.check_gradient(sc.crane, sc.x0, sc.t_grid, sc.U, sc.cost)
    assert check.passed, str(check)
    assert set(check.rel_error) == {"dJ_dU", "dJ_dx0", "dJ_dp"}
    g = crane3d.cost_gradient(sc.crane, sc.x0, sc.t_grid, sc.U, sc.cost)
    assert g.dJ_dU.shape == (100, 2) and g.dJ_dx0.shape == (8,)
    assert list(g.dJ_dp) == list(crane3d.Crane.param_names)
    J = crane3d.evaluate_cost(sc.crane, sc.x0, sc.t_grid, sc.U, sc.cost)
    assert abs(J - g.J) < 1e-6 * J
    assert g.stats["forward"]["steps"] > 0 and g.stats["backward"]["steps"] > 0


def test_quadratic_cost_shapes():
    c = crane3d.QuadraticCost(np.ones(8), 1e-3, 100.0, np.zeros(8))
    assert np.array_equal(c.Q, np.eye(8)) and np.array_equal(c.R, 1e-3 * np.eye(2))
    with pytest.raises(ValueError, match="Q must be"):
        crane3d.QuadraticCost(np.ones(7), 1, 1, np.zeros(8))
    with pytest.raises(ValueError, match="x_ref"):
        crane3d.QuadraticCost(1, 1, 1, np.zeros(7))


def test_errors(transfer):
    sc = transfer
    crane = sc.crane
    with pytest.raises(crane3d.SolverError) as e:
        crane3d.simulate(crane, sc.x0, sc.t_grid, sc.U, max_steps=10)
    assert e.value.flag_name == "CV_TOO_MUCH_WORK" and e.value.time > 0
    assert isinstance(e.value, RuntimeError)
    with pytest.raises(crane3d.IntegrationDomainError) as e:
        crane3d.simulate(crane, sc.x0, sc.t_grid, np.full_like(sc.U, 5e3))
    assert e.value.condition in ("angle_out_of_range", "rope_horizontal")
    assert isinstance(e.value, crane3d.SolverError) and isinstance(e.value, crane3d.DomainError)
    assert 0 < e.value.time < 5
    t_bad = sc.t_grid.copy()
    t_bad[5] = t_bad[4]
    with pytest.raises(ValueError, match="strictly increasing"):
        crane3d.simulate(crane, sc.x0, t_bad, sc.U)
    U_nan = sc.U.copy()
    U_nan[7, 0] = np.nan
    with pytest.raises(ValueError, match=r"U\[7, 0\] is not finite"):
        crane3d.cost_gradient(crane, sc.x0, sc.t_grid, U_nan, sc.cost)
    with pytest.raises(ValueError, match=r"U must have shape \(N, 2\)"):
        crane3d.simulate(crane, sc.x0, sc.t_grid, sc.U[:, 0])
    with pytest.raises(ValueError, match="rtol"):
        crane3d.simulate(crane, sc.x0, sc.t_grid, sc.U, rtol=0)
    with pytest.raises(TypeError, match="unknown solver option"):
        crane3d.simulate(crane, sc.x0, sc.t_grid, sc.U, stepsize=1)
    with pytest.raises(ValueError, match="method"):
        crane3d.simulate(crane, sc.x0, sc.t_grid, sc.U, method="rk45")
    x_bad = sc.x0.copy()
    x_bad[3] = 2.0
    with pytest.raises(crane3d.DomainError, match="angle_out_of_range"):
        crane3d.simulate(crane, x_bad, sc.t_grid, sc.U)


def test_parallel_simulations_are_identical_and_release_the_gil(transfer):
    sc = transfer
    crane = sc.crane
    ref = crane3d.simulate(crane, sc.x0, sc.t_grid, sc.U)
    results = [None] * 4

    def work(i):
        results[i] = crane3d.simulate(crane, sc.x0, sc.t_grid, sc.U).x

    threads = [threading.Thread(target=work, args=(i,)) for i in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    for x in results:
        assert np.array_equal(x, ref.x)

    # While one thread is inside a long C++ call, this thread keeps running Python code
    # only if the call released the GIL.
    long_grid = np.linspace(0, 50, 1001)
    long_U = np.tile(sc.U, (10, 1))
    done = threading.Event()
    started = threading.Event()

    def long_call():
        started.set()
        crane3d.cost_gradient(crane, sc.x0, long_grid, long_U, sc.cost)
        done.set()

    t = threading.Thread(target=long_call)
    t.start()
    started.wait()
    time.sleep(0.01)  # let it enter C++
    spins = 0
    while not done.is_set():
        spins += 1
    t.join()
    assert spins > 10000, f"only {spins} iterations ran beside the C++ call: GIL not released"
