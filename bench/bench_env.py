"""Closed-loop benchmarks: the discrete step from Python (single and batch, with
sensitivities), the closed-loop simulation's cost per sample, and the Gymnasium
environment crane3d/Transfer-v0 (single and vectorised). Medians of repeated timings.

    .venv/bin/python bench/bench_env.py [--quick] [--json FILE]
"""

from __future__ import annotations

import os

# as in bench_python.py: OpenBLAS's idle threads would take a core from the batch threads
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse  # noqa: E402
import importlib.util  # noqa: E402
import json  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
import timeit  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

import crane3d  # noqa: E402

DT = 0.02
N_BATCH = 4096


def median_time(stmt, number: int, repeat: int) -> float:
    return float(np.median(timeit.repeat(stmt, number=number, repeat=repeat)) / number)


def swinging_states(n: int, seed: int = 0) -> tuple:
    """Moving, swinging states and controls, as a batch of running environments has them."""
    rng = np.random.default_rng(seed)
    X = np.column_stack(
        [
            rng.uniform(0, 1, (n, 2)),
            rng.uniform(-0.2, 0.2, (n, 2)),
            rng.uniform(-0.3, 0.3, (n, 2)),
            rng.uniform(-0.5, 0.5, (n, 2)),
        ]
    )
    return X, rng.uniform(-20, 20, (n, 2))


def step_figures(rep: int) -> dict:
    crane = crane3d.Crane()
    X, U = swinging_states(N_BATCH)
    res = {}
    x, u = X[0], U[0]
    res["step_single_s"] = median_time(lambda: crane.step(x, u, DT), 2000, rep)
    res["step_single_sens_s"] = median_time(
        lambda: crane.step(x, u, DT, sensitivities=True), 2000, rep
    )
    res["step_batch_n"] = N_BATCH
    res["step_batch_steps_per_s"] = N_BATCH / median_time(lambda: crane.step(X, U, DT), 1, rep)
    res["step_batch_sens_steps_per_s"] = N_BATCH / median_time(
        lambda: crane.step(X, U, DT, sensitivities=True), 1, rep
    )
    return res


def closed_loop_figures(rep: int) -> dict:
    """simulate_closed_loop with a linear feedback: its cost per sample, step included."""
    crane = crane3d.Crane()
    K = 500

    def law(t, y):
        return [-20.0 * (y[0] - 0.5) + 10.0 * y[2], -20.0 * (y[1] - 0.3) + 10.0 * y[3]]

    t = median_time(
        lambda: crane3d.simulate_closed_loop(crane, np.zeros(8), law, DT, K * DT), 1, rep
    )
    return {"closed_loop_per_sample_s": t / K}


def env_figures(rep: int, quick: bool) -> dict:
    import gymnasium as gym

    import crane3d.envs as envs

    res = {}
    env = envs.CraneTransferEnv()
    rng = np.random.default_rng(0)
    steps = 1000 if quick else 5000
    A = rng.uniform(-1, 1, (steps, 2)).astype(np.float32)

    def episode_run():
        env.reset(seed=0)
        t0 = time.perf_counter()
        for a in A:
            _, _, term, trunc, _ = env.step(a)
            if term or trunc:
                env.reset()
        return (time.perf_counter() - t0) / steps

    res["env_step_single_s"] = float(np.median([episode_run() for _ in range(rep)]))
    # the same run's Crane.step calls alone, on the states and forces the episodes had:
    # what is left is the environment's own cost per step
    env.reset(seed=0)
    pairs = []
    for a in A:
        x = env.unwrapped._x
        pairs.append((x, env.task.u_max * np.clip(a.astype(np.float64), -1, 1)))
        _, _, term, trunc, _ = env.step(a)
        if term or trunc:
            env.reset()
    stepper = env.task.step

    def steps_only():
        t0 = time.perf_counter()
        for x, u in pairs:
            stepper(x, u)
        return (time.perf_counter() - t0) / steps

    res["env_crane_step_single_s"] = float(np.median([steps_only() for _ in range(rep)]))
    vec = gym.make_vec(
        envs.ENV_ID, num_envs=N_BATCH, vectorization_mode="vector_entry_point"
    ).unwrapped
    vec.reset(seed=0)
    # a new random action every step, as exploration has it: constant forces would keep
    # the carts clear of v = 0, where the friction is stiff and a step costs most
    n_steps = 10 if quick else 25
    AV = rng.uniform(-1, 1, (n_steps, N_BATCH, 2)).astype(np.float32)
    for a in AV[:5]:  # into the running regime: moving cranes
        vec.step(a)
    res["env_vector_n"] = N_BATCH
    res["env_vector_steps_per_s"] = (
        N_BATCH * n_steps / median_time(lambda: [vec.step(a) for a in AV], 1, rep)
    )
    return res


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer repetitions")
    ap.add_argument("--json", help="write the results to this file")
    args = ap.parse_args(argv)
    rep = 3 if args.quick else 7
    res = step_figures(rep)
    res.update(closed_loop_figures(rep))
    if importlib.util.find_spec("gymnasium") is not None:
        res.update(env_figures(rep, args.quick))
    res["threads"] = crane3d.get_num_threads()
    for k, v in res.items():
        print(f"{k:34s} {v:.4g}")
    if args.json:
        Path(args.json).write_text(json.dumps(res, indent=2))
    return res


if __name__ == "__main__":
    sys.exit(0 if main() else 1)
