"""What a user would do without crane3d, timed on the same `transfer` problem.

- SciPy solve_ivp (LSODA, DOP853, BDF) with a NumPy right-hand side written here from the
  seed (the corrected closed form), the running cost as a ninth state, restarted at every
  control breakpoint as crane3d does;
- the gradient by central differences of crane3d's own J;
- CasADi (optional, `pip install casadi`): the same model built symbolically here, its
  generated C code for F, and its CVODES integrator with the reverse-mode gradient.

Every alternative's J is compared with crane3d's in the same run; a row that disagrees by
more than 1e-6 relative says so.
"""

from __future__ import annotations

import time

import numpy as np
from scipy.integrate import solve_ivp

import crane3d


# ---- a NumPy model, as a user would write it from the seed -------------------------------
def numpy_model(p: dict):
    m, g, rope = p["m_load"], p["g"], p["rope_length"]
    C1, C2 = p["m_cart"] + p["m_bridge"], p["m_cart"]

    def F(x, u):
        s3, s4 = np.sin(x[2]), np.sin(x[3])
        S = np.sqrt(s3 * s3 + s4 * s4)
        T = np.sqrt(1.0 - s3 * s3 - s4 * s4)
        bx = -(p["c_x"] * x[4] + p["fc_x"] * np.tanh(x[4] / p["v_eps"]))
        by = -(p["c_y"] * x[5] + p["fc_y"] * np.tanh(x[5] / p["v_eps"]))
        A1 = u[0] + m * g * s3 * T + bx
        A2 = u[1] + m * g * s4 * T + by
        B1, B2 = m * s3 * S, m * s4 * S
        N1 = -(A1 * B1 * C2**2 + A2 * B2 * C1**2)
        N2 = A1**2 * C2**2 + A2**2 * C1**2 - (A1 * B2 - A2 * B1) ** 2
        D = B1**2 * C2**2 + B2**2 * C1**2 - C1**2 * C2**2
        R = (N1 - C1 * C2 * np.sqrt(N2)) / D  # (28), corrected
        X, Y = (A1 + B1 * R) / C1, (A2 + B2 * R) / C2
        G = g * T + S * R
        a7 = x[6] ** 2 * s3 / np.cos(x[2]) - (X + s3 * G) / (rope * np.cos(x[2]))
        a8 = x[7] ** 2 * s4 / np.cos(x[3]) - (Y + s4 * G) / (rope * np.cos(x[3]))
        return np.array([x[4], x[5], x[6], x[7], X, Y, a7, a8])

    return F


def scipy_J(sc, method: str, rtol: float, atol: float):
    F = numpy_model(sc.params.to_dict())
    Q, R, Qf, ref = sc.cost.Q, sc.cost.R, sc.cost.Qf, sc.cost.x_ref[0]

    def rhs(t, z, u):
        x = z[:8]
        e = x - ref
        return np.concatenate([F(x, u), [e @ Q @ e + u @ R @ u]])

    z = np.concatenate([sc.x0, [0.0]])
    nfev = 0
    for k in range(len(sc.U)):
        sol = solve_ivp(
            rhs,
            (sc.t_grid[k], sc.t_grid[k + 1]),
            z,
            method=method,
            rtol=rtol,
            atol=atol,
            args=(sc.U[k],),
        )
        if not sol.success:
            raise RuntimeError(f"solve_ivp {method} failed: {sol.message}")
        nfev += sol.nfev
        z = sol.y[:, -1]
    e = z[:8] - sc.cost.x_ref[-1]
    return z[8] + e @ Qf @ e, nfev


def timed(fn, repeat: int):
    times, out = [], None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return float(np.median(times)), out


def agreement(J: float, J_ref: float) -> dict:
    rel = abs(J - J_ref) / abs(J_ref)
    return {"J": J, "rel_diff": rel, "agrees": bool(rel <= 1e-6)}


def run(quick: bool = False) -> list:
    sc = crane3d.transfer_scenario()
    crane = sc.crane
    rep = 1 if quick else 3
    t_ref, J_ref = timed(
        lambda: crane3d.evaluate_cost(crane, sc.x0, sc.t_grid, sc.U, sc.cost), 5 if quick else 9
    )
    t_grad, g = timed(
        lambda: crane3d.cost_gradient(crane, sc.x0, sc.t_grid, sc.U, sc.cost), 5 if quick else 9
    )
    t_erk, J_erk = timed(
        lambda: crane3d.evaluate_cost(crane, sc.x0, sc.t_grid, sc.U, sc.cost, method="dop853"),
        5 if quick else 9,
    )
    t_erk_grad, g_erk = timed(
        lambda: crane3d.cost_gradient(crane, sc.x0, sc.t_grid, sc.U, sc.cost, method="dop853"),
        5 if quick else 9,
    )
    rows = [
        {
            "name": "crane3d J (CVODES BDF, C++)",
            "kind": "J",
            "time_s": t_ref,
            **agreement(J_ref, J_ref),
        },
        {
            "name": "crane3d J + gradient (CVODES adjoint)",
            "kind": "J+grad",
            "time_s": t_grad,
            **agreement(g.J, J_ref),
        },
        {
            "name": "crane3d J (DOP853, C++)",
            "kind": "J",
            "time_s": t_erk,
            **agreement(J_erk, J_ref),
        },
        {
            "name": "crane3d J + gradient (DOP853 discrete adjoint)",
            "kind": "J+grad",
            "time_s": t_erk_grad,
            **agreement(g_erk.J, J_ref),
        },
    ]
    for method in ("LSODA", "DOP853", "BDF"):
        t, (J, nfev) = timed(lambda m=method: scipy_J(sc, m, sc.rtol, sc.atol), rep)
        rows.append(
            {
                "name": f"SciPy solve_ivp {method}, NumPy F",
                "kind": "J",
                "time_s": t,
                "rhs_evals": nfev,
                **agreement(J, J_ref),
            }
        )
    # central differences of J over all of U and x0: 2 (2N + 8) evaluations; in quick mode
    # 12 of them are timed and the rest extrapolated (said in the row)
    comps = [(k, j) for k in range(len(sc.U)) for j in range(2)]
    n_total = 2 * (len(comps) + 8)
    n_timed = 12 if quick else n_total
    t0 = time.perf_counter()
    for i in range(n_timed // 2):
        k, j = comps[i % len(comps)]
        for sign in (1, -1):
            U = sc.U.copy()
            U[k, j] += sign * 1e-4
            crane3d.evaluate_cost(crane, sc.x0, sc.t_grid, U, sc.cost)
    t_fd = (time.perf_counter() - t0) * n_total / n_timed
    rows.append(
        {
            "name": "central-difference gradient of crane3d J",
            "kind": "J+grad",
            "time_s": t_fd,
            "evaluations": n_total,
            "note": "" if n_timed == n_total else f"extrapolated from {n_timed} evaluations",
            **agreement(J_ref, J_ref),
        }
    )
    rows += casadi_rows(sc, J_ref, quick)
    return rows


# ---- CasADi (optional) -----------------------------------------------------------------------
def casadi_symbolic_model(ca, p: dict):
    """The crane model written symbolically in CasADi from the seed (corrected closed form,
    force inputs, Coulomb + viscous friction), as a user would: (x, u, f) SX expressions.
    Shared by the benchmarks here and in ocp_casadi.py, and the independent reference of
    tests/python/test_casadi.py."""
    x = ca.SX.sym("x", 8)
    u = ca.SX.sym("u", 2)
    m, g, rope = p["m_load"], p["g"], p["rope_length"]
    C1, C2 = p["m_cart"] + p["m_bridge"], p["m_cart"]
    s3, s4 = ca.sin(x[2]), ca.sin(x[3])
    # CasADi differentiates sqrt at 0 to NaN (the 0/0 of the seed's (35), (43)), which
    # stops its CVODES at rest; a 1e-300 guard inside each root keeps the values and makes
    # the derivatives finite.
    tiny = 1e-300
    S = ca.sqrt(s3**2 + s4**2 + tiny)
    T = ca.sqrt(1 - s3**2 - s4**2)
    A1 = u[0] + m * g * s3 * T - (p["c_x"] * x[4] + p["fc_x"] * ca.tanh(x[4] / p["v_eps"]))
    A2 = u[1] + m * g * s4 * T - (p["c_y"] * x[5] + p["fc_y"] * ca.tanh(x[5] / p["v_eps"]))
    B1, B2 = m * s3 * S, m * s4 * S
    N1 = -(A1 * B1 * C2**2 + A2 * B2 * C1**2)
    N2 = A1**2 * C2**2 + A2**2 * C1**2 - (A1 * B2 - A2 * B1) ** 2
    D = B1**2 * C2**2 + B2**2 * C1**2 - C1**2 * C2**2
    R = (N1 - C1 * C2 * ca.sqrt(N2 + tiny)) / D
    X, Y = (A1 + B1 * R) / C1, (A2 + B2 * R) / C2
    G = g * T + S * R
    a7 = x[6] ** 2 * s3 / ca.cos(x[2]) - (X + s3 * G) / (rope * ca.cos(x[2]))
    a8 = x[7] ** 2 * s4 / ca.cos(x[3]) - (Y + s4 * G) / (rope * ca.cos(x[3]))
    return x, u, ca.vertcat(x[4], x[5], x[6], x[7], X, Y, a7, a8)


def casadi_rows(sc, J_ref: float, quick: bool) -> list:
    try:
        import casadi as ca
    except ImportError:
        return [
            {
                "name": "CasADi",
                "kind": "skipped",
                "note": "casadi not installed (pip install 'crane3d[bench]' or pip install casadi)",
            }
        ]
    x, u, f = casadi_symbolic_model(ca, sc.params.to_dict())
    Ffun = ca.Function("F", [x, u], [f])
    rows = []
    xs = np.array([0.1, 0.2, 0.05, -0.03, 0.1, -0.2, 0.3, 0.1])
    us = np.array([3.0, -2.0])
    n = 2000
    t, _ = timed(lambda: [Ffun(xs, us) for _ in range(n)], 3)
    rows.append(
        {"name": "CasADi Function F, one call from Python", "kind": "call", "time_s": t / n}
    )
    rows += casadi_codegen_rows(
        ca, Ffun, ca.Function("FJ", [x, u], [f, ca.jacobian(f, x), ca.jacobian(f, u)])
    )
    # CVODES integrator over the grid with the running cost as quadrature
    Q, Rw, Qf = sc.cost.Q, sc.cost.R, sc.cost.Qf
    ref = sc.cost.x_ref[0]
    e = x - ref
    dae = {"x": x, "p": u, "ode": f, "quad": ca.mtimes([e.T, Q, e]) + ca.mtimes([u.T, Rw, u])}
    dt = float(sc.t_grid[1] - sc.t_grid[0])
    step = ca.integrator("I", "cvodes", dae, 0.0, dt, {"abstol": sc.atol, "reltol": sc.rtol})
    Uc = ca.MX.sym("U", 2, len(sc.U))
    xk = ca.MX(sc.x0)
    Jsym = 0
    for k in range(len(sc.U)):
        res = step(x0=xk, p=Uc[:, k])
        xk = res["xf"]
        Jsym = Jsym + res["qf"]
    ef = xk - sc.cost.x_ref[-1]
    Jsym = Jsym + ca.mtimes([ef.T, Qf, ef])
    Jfun = ca.Function("J", [Uc], [Jsym])
    Gfun = ca.Function("G", [Uc], [Jsym, ca.gradient(Jsym, Uc)])
    Uval = sc.U.T
    t_J, Jv = timed(lambda: float(Jfun(Uval)), 1 if quick else 3)
    rows.append(
        {
            "name": "CasADi CVODES integrator J",
            "kind": "J",
            "time_s": t_J,
            "note": "sqrt guards, see the code",
            **agreement(Jv, J_ref),
        }
    )
    t_G, (Jg, _) = timed(lambda: Gfun(Uval), 1 if quick else 3)
    rows.append(
        {
            "name": "CasADi CVODES J + reverse-mode gradient",
            "kind": "J+grad",
            "time_s": t_G,
            **agreement(float(Jg), J_ref),
        }
    )
    return rows


_HARNESS = r"""
/* Times CasADi's generated functions the way crane3d's bench_model times its own: a ring
   of 256 in-domain inputs, the function in its own translation unit (not inlined, no
   loop-invariant hoisting), medians over 7 repetitions. */
#include <stdio.h>
#include <stdlib.h>
#include <time.h>
typedef long long int casadi_int;
typedef double casadi_real;
int F(const casadi_real** arg, casadi_real** res, casadi_int* iw, casadi_real* w, int mem);
int FJ(const casadi_real** arg, casadi_real** res, casadi_int* iw, casadi_real* w, int mem);
static double now(void) {
  struct timespec ts;
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return ts.tv_sec + 1e-9 * ts.tv_nsec;
}
static int cmp(const void* a, const void* b) {
  double d = *(const double*)a - *(const double*)b;
  return (d > 0) - (d < 0);
}
static double X[256][8], U[256][2];
static double uni(unsigned long long* s, double a) {
  *s = *s * 6364136223846793005ULL + 1442695040888963407ULL;
  return a * (2.0 * ((*s >> 11) * (1.0 / 9007199254740992.0)) - 1.0);
}
typedef int (*fun_t)(const casadi_real**, casadi_real**, casadi_int*, casadi_real*, int);
static double bench(fun_t f) {
  static casadi_int iw[256];
  static casadi_real w[8192], out[88];
  casadi_real* res[3] = {out, out + 8, out + 72};
  double times[7];
  for (int rep = 0; rep < 7; ++rep) {
    const long n = 400000;
    double t0 = now(), acc = 0;
    for (long i = 0; i < n; ++i) {
      const casadi_real* arg[2] = {X[i & 255], U[i & 255]};
      f(arg, res, iw, w, 0);
      acc += out[4];
    }
    times[rep] = (now() - t0) / n;
    if (acc == 12345.678) printf("!");
  }
  qsort(times, 7, sizeof(double), cmp);
  return times[3];
}
int main(void) {
  unsigned long long s = 1;
  for (int k = 0; k < 256; ++k) {
    X[k][0] = uni(&s, 1); X[k][1] = uni(&s, 1); X[k][2] = uni(&s, 0.5); X[k][3] = uni(&s, 0.5);
    for (int j = 4; j < 8; ++j) X[k][j] = uni(&s, 1);
    U[k][0] = uni(&s, 20); U[k][1] = uni(&s, 20);
  }
  printf("F %.3f\n", bench(F) * 1e9);
  printf("FJ %.3f\n", bench(FJ) * 1e9);
  return 0;
}
"""


def casadi_codegen_rows(ca, F, FJ) -> list:
    """CasADi's generated C for F and for F with dF/dx, dF/du, compiled with gcc -O3 (the
    flags of crane3d's Release build) and timed by a C loop: no Python in the figure."""
    import shutil
    import subprocess
    import tempfile
    from pathlib import Path

    cc = shutil.which("gcc") or shutil.which("cc")
    if cc is None:
        return [{"name": "CasADi generated C", "kind": "skipped", "note": "no C compiler"}]
    with tempfile.TemporaryDirectory() as tmp:
        cg = ca.CodeGenerator("generated.c")
        cg.add(F)
        cg.add(FJ)
        cg.generate(tmp + "/")
        Path(tmp, "harness.c").write_text(_HARNESS)
        exe = str(Path(tmp, "harness"))
        subprocess.run(
            [cc, "-O3", "-DNDEBUG", "-c", "generated.c"], cwd=tmp, check=True, capture_output=True
        )
        subprocess.run(
            [cc, "-O3", "-DNDEBUG", "harness.c", "generated.o", "-o", exe, "-lm"],
            cwd=tmp,
            check=True,
            capture_output=True,
        )
        out = subprocess.run([exe], capture_output=True, text=True, check=True).stdout.split()
    ns = dict(zip(out[::2], map(float, out[1::2])))
    return [
        {"name": "CasADi generated C: F", "kind": "kernel", "time_s": ns["F"] * 1e-9},
        {
            "name": "CasADi generated C: F + dF/dx + dF/du",
            "kind": "kernel",
            "time_s": ns["FJ"] * 1e-9,
        },
    ]
