"""The FMU export against crane3d.simulate on `transfer`, in one run: agreement of the
Co-Simulation FMU (through fmpy's simulate_fmu) with crane3d.simulate, and its time; the
FMI 2.0 FMU throughout, the FMI 3.0 one for agreement and the first row's time.

    .venv/bin/python bench/fmu_bench.py [--quick] [--json FILE]

Times are medians of repeated runs, interleaved: crane3d.simulate (DOP853, the FMU's
integrator, and BDF, the default), fmpy's simulate_fmu from the .fmu file (unzip, parse,
load, simulate, remove: what a user's first call costs), from the unpacked folder (parse,
load, simulate), on a kept instance (reset between runs, as in a parameter study), a plain
fmi2DoStep loop through fmpy's FMU2Slave, and the unzip + removal alone (file-system
bound: on this machine 1 ms when the disk is idle, 12 ms while other builds write).
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # see bench_python.py

import argparse  # noqa: E402
import json  # noqa: E402
import shutil  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

import crane3d  # noqa: E402
from crane3d.fmu import STATE_NAMES, build_fmu  # noqa: E402


def input_table(t_grid: np.ndarray, U: np.ndarray) -> np.ndarray:
    """U held on [t_k, t_k+1): each jump as a repeated time point, which fmpy applies as a
    step (the value after the jump from t_k on)."""
    rows = []
    for k in range(len(U)):
        rows.append((t_grid[k], U[k, 0], U[k, 1]))
        rows.append((t_grid[k + 1], U[k, 0], U[k, 1]))
    return np.array(rows, dtype=[("time", np.float64), ("u_x", np.float64), ("u_y", np.float64)])


def simulate_cs(fmu, sc, **kwargs):
    from fmpy import simulate_fmu

    return simulate_fmu(
        fmu,
        fmi_type="CoSimulation",
        start_time=float(sc.t_grid[0]),
        stop_time=float(sc.t_grid[-1]),
        output_interval=float(sc.t_grid[1] - sc.t_grid[0]),
        relative_tolerance=sc.rtol,
        input=input_table(sc.t_grid, sc.U),
        output=list(STATE_NAMES),
        **kwargs,
    )


def states_at_grid(res, t_grid) -> np.ndarray:
    """The recorded states at the grid points (fmpy records each communication point)."""
    t = res["time"]
    idx = [int(np.argmin(np.abs(t - tk))) for tk in t_grid]
    assert np.allclose(t[idx], t_grid, rtol=0, atol=1e-9), "a grid point was not recorded"
    return np.column_stack([res[n][idx] for n in STATE_NAMES])


def medians(fs: dict, repeat: int) -> dict:
    """Median time of each callable, the callables interleaved in every round so that a
    change of the machine's load affects them all alike."""
    times = {k: [] for k in fs}
    for _ in range(repeat):
        for k, f in fs.items():
            t0 = time.perf_counter()
            f()
            times[k].append(time.perf_counter() - t0)
    return {k: float(np.median(v)) for k, v in times.items()}


def unpack_and_clean(fmu: str):
    """What simulate_fmu spends on the file alone: unzip to a fresh folder, remove it."""
    from fmpy import extract

    shutil.rmtree(extract(fmu), ignore_errors=True)


def run(quick: bool = False) -> dict:
    from fmpy import extract, instantiate_fmu, read_model_description
    from fmpy.validation import validate_fmu

    repeat = 5 if quick else 21
    sc = crane3d.transfer_scenario()
    work = Path(tempfile.mkdtemp(prefix="crane3d-fmu-bench-"))
    try:
        t0 = time.perf_counter()
        fmu = str(build_fmu(work / "crane.fmu"))
        build_s = time.perf_counter() - t0
        problems = validate_fmu(fmu)
        fmu3 = str(build_fmu(work / "crane-fmi3.fmu", fmi_version="3.0"))
        problems3 = validate_fmu(fmu3)

        def ours(method):
            return crane3d.simulate(
                sc.crane, sc.x0, sc.t_grid, sc.U, method=method, rtol=sc.rtol, atol=sc.atol
            )

        ref_dop, ref_bdf = ours("dop853"), ours("bdf")
        x_fmu = states_at_grid(simulate_cs(fmu, sc), sc.t_grid)
        x_fmu3 = states_at_grid(simulate_cs(fmu3, sc), sc.t_grid)

        md = read_model_description(fmu)
        unzipdir = extract(fmu)
        inst = instantiate_fmu(unzipdir, md, fmi_type="CoSimulation")

        def warm():
            inst.reset()
            return simulate_cs(unzipdir, sc, model_description=md, fmu_instance=inst)

        x_warm = states_at_grid(warm(), sc.t_grid)

        # the bare host loop: what any FMI host adds to the FMU's own work
        vr_u = [v.valueReference for v in md.modelVariables if v.name in ("u_x", "u_y")]
        vr_x = [v.valueReference for v in md.modelVariables if v.name in STATE_NAMES]
        h = float(sc.t_grid[1] - sc.t_grid[0])

        def loop():
            inst.reset()
            inst.setupExperiment(tolerance=sc.rtol, startTime=0.0)
            inst.enterInitializationMode()
            inst.exitInitializationMode()
            out = np.empty((len(sc.U) + 1, 8))
            out[0] = inst.getReal(vr_x)
            for k, u in enumerate(sc.U):
                inst.setReal(vr_u, list(u))
                inst.doStep(currentCommunicationPoint=float(sc.t_grid[k]), communicationStepSize=h)
                out[k + 1] = inst.getReal(vr_x)
            inst.terminate()
            return out

        x_loop = loop()

        m = medians(
            {
                "dop853": lambda: ours("dop853"),
                "bdf": lambda: ours("bdf"),
                "cold": lambda: simulate_cs(fmu, sc),
                "cold3": lambda: simulate_cs(fmu3, sc),
                "unpacked": lambda: simulate_cs(unzipdir, sc),
                "unpack": lambda: unpack_and_clean(fmu),
                "warm": warm,
                "loop": loop,
            },
            repeat,
        )
        t_dop, t_bdf, t_cold, t_warm, t_loop = (
            m[k] for k in ("dop853", "bdf", "cold", "warm", "loop")
        )
        inst.freeInstance()
        shutil.rmtree(unzipdir, ignore_errors=True)

        def err(x, ref):
            return float(np.max(np.abs(x - ref.x)))

        return {
            "build_s": build_s,
            "validation_problems": len(problems),
            "validation_problems_fmi3": len(problems3),
            "max_abs_diff_fmi3_vs_dop853": err(x_fmu3, ref_dop),
            "simulate_fmu3_cold_s": m["cold3"],
            "cold3_over_dop853": m["cold3"] / t_dop,
            "max_abs_diff_vs_dop853": err(x_fmu, ref_dop),
            "max_abs_diff_vs_bdf": err(x_fmu, ref_bdf),
            "max_abs_diff_warm_vs_dop853": err(x_warm, ref_dop),
            "max_abs_diff_loop_vs_dop853": err(x_loop, ref_dop),
            "simulate_dop853_s": t_dop,
            "simulate_bdf_s": t_bdf,
            "simulate_fmu_cold_s": t_cold,
            "unpack_and_clean_s": m["unpack"],
            "simulate_fmu_unpacked_s": m["unpacked"],
            "simulate_fmu_warm_s": t_warm,
            "dostep_loop_s": t_loop,
            "cold_over_dop853": t_cold / t_dop,
            "unpacked_over_dop853": m["unpacked"] / t_dop,
            "warm_over_dop853": t_warm / t_dop,
            "loop_over_dop853": t_loop / t_dop,
            "cold_over_bdf": t_cold / t_bdf,
            "repeat": repeat,
        }
    finally:
        shutil.rmtree(work, ignore_errors=True)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer repetitions")
    ap.add_argument("--json", help="write the figures to this file")
    args = ap.parse_args(argv)
    r = run(args.quick)
    for k, v in r.items():
        print(f"{k:32s} {v:.4g}")
    if args.json:
        Path(args.json).write_text(json.dumps(r, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
