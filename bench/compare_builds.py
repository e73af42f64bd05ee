"""Compare two builds of the C++ benchmarks in one run: a refactoring's speed gate.

    python bench/compare_builds.py OLD_BUILD NEW_BUILD [--rounds 5] [--filter REGEX]

OLD_BUILD and NEW_BUILD are CMake build directories with `bench/crane3d_bench_model` and
`bench/crane3d_bench_integration` (for instance the previous commit in a git worktree and
this one). The two builds run alternately, round after round, so that the machine's load
drifts over both alike; the table gives each benchmark's median time per build and the
ratio new / old of the medians (CPU time: the benchmarks are single-threaded). Exits with
status 1 when a ratio exceeds --limit. --filter replaces the default set by the
crane3d_bench_integration benchmarks it matches (for instance the CVODES rows,
'^BM_transfer_J(_and_gradient)?/method:[01]/fixed:1/atol:10$').
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
from pathlib import Path

# The benchmarks a change to the core must not slow down (F, J, J + gradient, the step
# with sensitivities, the MPC step).
DEFAULT = {
    "crane3d_bench_model": r"^BM_F$|^BM_F_dFdx_dFdu_fused$",
    "crane3d_bench_integration": (
        r"^BM_transfer_J/method:2/fixed:1/atol:10$"
        r"|^BM_transfer_J_and_gradient/method:2/fixed:1/atol:10$"
        r"|^BM_step/method:2/sens:1/rtol:8$|^BM_stepper/method:2/sens:1/rtol:8$"
        r"|^BM_mpc_step/method:2$"
    ),
}


def run(binary: Path, pattern: str, min_time: float) -> dict[str, float]:
    out = subprocess.run(
        [
            str(binary),
            f"--benchmark_filter={pattern}",
            "--benchmark_format=json",
            f"--benchmark_min_time={min_time}",  # a plain double: Debian 12's Google Benchmark
        ],
        check=True,
        capture_output=True,
        text=True,
    ).stdout
    times = {}
    for b in json.loads(out)["benchmarks"]:
        scale = {"ns": 1e-9, "us": 1e-6, "ms": 1e-3, "s": 1.0}[b["time_unit"]]
        # CPU time: these benchmarks run on one thread, and on a shared machine the wall
        # clock also counts the other processes' turns
        times[b["name"]] = b["cpu_time"] * scale
    return times


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("old", type=Path)
    ap.add_argument("new", type=Path)
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--min-time", type=float, default=0.3, help="seconds per benchmark run")
    ap.add_argument("--limit", type=float, default=1.03, help="largest accepted new / old")
    ap.add_argument(
        "--filter", help="a Google Benchmark regex over crane3d_bench_integration instead"
    )
    args = ap.parse_args(argv)
    sets = {"crane3d_bench_integration": args.filter} if args.filter else DEFAULT
    samples: dict[tuple[str, str], list[float]] = {}
    for r in range(args.rounds):
        for label, build in (("old", args.old), ("new", args.new)):
            for exe, pattern in sets.items():
                for name, t in run(build / "bench" / exe, pattern, args.min_time).items():
                    samples.setdefault((name, label), []).append(t)
        print(f"round {r + 1}/{args.rounds} done", file=sys.stderr, flush=True)
    names = sorted({n for n, _ in samples})
    worst = 0.0
    print(f"{'benchmark':46s} {'old [us]':>10s} {'new [us]':>10s} {'new/old':>8s}")
    for n in names:
        old = statistics.median(samples[(n, "old")])
        new = statistics.median(samples[(n, "new")])
        worst = max(worst, new / old)
        print(f"{n:46s} {old * 1e6:10.3f} {new * 1e6:10.3f} {new / old:8.3f}")
    print(f"largest ratio {worst:.3f} (limit {args.limit})")
    return 0 if worst <= args.limit else 1


if __name__ == "__main__":
    sys.exit(main())
