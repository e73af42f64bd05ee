"""The command line: help, the default scenario, config files, errors."""

import csv
import json
import subprocess
import sys

import numpy as np

from crane3d.cli import main


def test_help_lists_commands(capsys):
    try:
        main(["--help"])
    except SystemExit as e:
        assert e.code == 0
    out = capsys.readouterr().out
    assert "simulate" in out


def test_simulate_writes_trajectory_and_plot(tmp_path, capsys):
    assert main(["simulate", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "final cart position" in out
    rows = list(csv.reader((tmp_path / "trajectory.csv").open()))
    assert rows[0][:3] == ["t", "x_M", "y_M"] and len(rows) == 502
    data = np.array(rows[1:], dtype=float)
    assert data.shape[1] == 11 and np.all(np.isfinite(data))
    png = (tmp_path / "trajectory.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 10000


def test_config_file_and_npz(tmp_path):
    cfg = {
        "T": 2.0,
        "N": 20,
        "params": {"m_load": 0.5},
        "x0": [0, 0, 0.1, 0, 0, 0, 0, 0],
        "U": [[1.0, -1.0]] * 20,
    }
    path = tmp_path / "scenario.json"
    path.write_text(json.dumps(cfg))
    assert (
        main(
            [
                "simulate",
                "--config",
                str(path),
                "--out",
                str(tmp_path),
                "--format",
                "npz",
                "--no-plot",
            ]
        )
        == 0
    )
    z = np.load(tmp_path / "trajectory.npz")
    assert z["x"].shape == (501, 8) and z["t"][-1] == 2.0 and z["x"][0, 2] == 0.1


def test_bad_input_is_an_error_message(tmp_path, capsys):
    assert main(["simulate", "--set", "m_load=-1", "--out", str(tmp_path)]) == 2
    assert "m_load" in capsys.readouterr().err


def test_module_entry_point(tmp_path):
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "crane3d",
            "simulate",
            "--out",
            str(tmp_path),
            "--no-plot",
            "--T",
            "1",
            "--N",
            "10",
        ],
        capture_output=True,
        text=True,
    )
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "trajectory.csv").exists()


def test_transfer_prints_the_table_and_writes_pictures(tmp_path, capsys):
    assert main(["transfer", "--out", str(tmp_path), "--settle", "1", "--quiet"]) == 0
    out = capsys.readouterr().out
    for name in ("bang-coast-bang", "ZV shaped", "ZVD shaped", "optimal (SQP)"):
        assert name in out
    assert (tmp_path / "transfer.png").read_bytes()[:4] == b"\x89PNG"
    gif = (tmp_path / "transfer.gif").read_bytes()
    assert gif[:6] in (b"GIF89a", b"GIF87a")


def test_transfer_infeasible_is_an_error_message(tmp_path, capsys):
    assert main(["transfer", "--T", "0.5", "--out", str(tmp_path), "--no-plot", "--quiet"]) == 1
    assert "not possible" in capsys.readouterr().err


def test_transfer_robust_compares_the_plans_over_the_set(tmp_path, capsys):
    argv = ["transfer", "--robust", "rope_length=0.45:0.55", "--samples", "3", "--T", "5",
            "--N", "40", "--settle", "2", "--quiet", "--out", str(tmp_path)]  # fmt: skip
    assert main(argv) == 0
    out = capsys.readouterr().out
    assert "over 9 cranes of rope_length in [0.45, 0.55]" in out
    for name in ("nominal optimum", "robust (mean)", "ZV shaped", "ZVD shaped", "EI shaped"):
        assert name in out
    rows = (tmp_path / "robust_controls.csv").read_text().splitlines()
    data = np.array([r.split(",") for r in rows[3:]], dtype=float)
    assert rows[2] == "t,u_x,u_y" and data.shape == (40, 3)
    assert np.all(np.abs(data[:, 1:]) <= 30.0)
    for png in ("sensitivity.png", "transfer.png"):
        assert (tmp_path / png).read_bytes()[:4] == b"\x89PNG"


def test_transfer_minimum_time(tmp_path, capsys):
    argv = ["transfer", "--T", "min", "--target", "0.5", "0", "--sway-tol", "0.3",
            "--error-tol", "3", "--settle", "2", "--quiet", "--no-plot",
            "--out", str(tmp_path)]  # fmt: skip
    assert main(argv) == 0
    out = capsys.readouterr().out
    assert "shortest T with <= 0.3 deg" in out
    lines = {ln.split()[0]: ln.split() for ln in out.splitlines() if ln.strip()}
    T_opt = float(lines["optimum"][1])
    # the optimum is never slower than a shaped move that meets the same tolerances
    for shaper in ("ZV", "ZVD", "EI"):
        cells = lines[shaper]
        if cells[2] != ">":
            assert T_opt <= float(cells[2]) + 0.05
    assert (tmp_path / "min_time_controls.csv").exists()
