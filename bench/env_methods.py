"""The environment's integrator choice, measured: DOP853 against DOPRI5 at the
environment's rtol 1e-6 on random full-range actions (time per 20 ms step of Crane.stepper,
alternating rounds), and the state error over one 500-step episode against a
rtol 1e-12 solution. The figures docs/closed-loop.md quotes.

    .venv/bin/python bench/env_methods.py
"""

from __future__ import annotations

import time

import numpy as np

import crane3d

DT = 0.02


def episode(crane, U, **options) -> np.ndarray:
    step = crane.stepper(DT, **options)
    x = np.zeros(8)
    x[:2] = 0.5
    out = []
    for u in U:
        x = step(x, u)
        out.append(x)
    return np.array(out)


def main() -> None:
    crane = crane3d.Crane()
    U = np.random.default_rng(1).uniform(-30.0, 30.0, (500, 2))
    ref = episode(crane, U, method="dop853", rtol=1e-12, atol=1e-14)
    times = {"dop853": [], "dopri5": []}
    for _ in range(9):  # alternating rounds: a shared machine's load hits both alike
        for m in times:
            t0 = time.perf_counter()
            episode(crane, U, method=m, rtol=1e-6, atol=1e-8)
            times[m].append((time.perf_counter() - t0) / len(U))
    for m, ts in times.items():
        err = np.abs(episode(crane, U, method=m, rtol=1e-6, atol=1e-8) - ref)
        print(
            f"{m}: {np.median(ts) * 1e6:.2f} us a step (median of 9), max error over the "
            f"episode: position {err[:, :2].max():.1e} m, angles {err[:, 2:4].max():.1e} rad"
        )
    print(f"dopri5 / dop853: {np.median(np.array(times['dopri5']) / times['dop853']):.2f}")


if __name__ == "__main__":
    main()
