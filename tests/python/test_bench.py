"""The benchmark suite's quick mode runs and writes well-formed results (no timing is
asserted: speed lives in the benchmarks, not in the tests)."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.skipif(
    not (ROOT / "build" / "bench" / "crane3d_bench_model").exists(),
    reason="C++ benchmarks not built (bash .ci/build.sh)",
)
def test_quick_mode_writes_results(tmp_path):
    readme = (ROOT / "README.md").read_text()
    r = subprocess.run(
        [sys.executable, str(ROOT / "bench" / "run.py"), "--quick", "--out", str(tmp_path)],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert r.returncode == 0, r.stderr[-2000:]
    latest = tmp_path / "latest"
    res = json.loads((latest / "results.json").read_text())
    assert res["quick"] is True
    for key in ("machine", "cpp", "python", "env", "alternatives", "scaling", "identify"):
        assert res[key], key
    for name in (
        "BM_F",
        "BM_F_dFdx_dFdu_fused",
        "BM_transfer_J/method:0/fixed:1/atol:10",
        "BM_transfer_J/method:2/fixed:1/atol:10",
    ):
        assert res["cpp"][name]["time_ns"] > 0
    assert {a["name"] for a in res["alternatives"]} >= {"SciPy solve_ivp LSODA, NumPy F"}
    for a in res["alternatives"]:
        if "rel_diff" in a:
            assert isinstance(a["agrees"], bool)
    md = (latest / "results.md").read_text()
    assert "| comparison (same run) |" in md and "Machine:" in md
    assert "`crane3d/Transfer-v0` vectorised" in md and "batch `Crane.step`" in md
    assert "identification fit" in md and {r["variant"] for r in res["identify"]} >= {
        "crane3d.identify (analytic Jacobian, DOP853)"
    }
    assert (latest / "scaling.png").read_bytes()[:4] == b"\x89PNG"
    assert (ROOT / "README.md").read_text() == readme  # quick mode leaves the README alone
