"""What the CLI and the result objects show a user: short reprs, units on plots and in
table headers, progress on stderr, where outputs go by default."""

import numpy as np
import pytest

import crane3d
from crane3d.transfer import TransferComparison


@pytest.fixture(scope="module")
def zv():
    crane = crane3d.Crane()
    return crane3d.baseline_transfer(crane, (0, 0), (0.5, 0.2), 4.0, 20, 30.0, shaper="zv")


def test_transfer_result_repr_is_short_and_names_the_units(zv):
    text = repr(zv)
    assert len(text) < 400, len(text)
    assert "ZV shaped" in text and "N = 20" in text and "T = 4 s" in text
    assert "m," in text and "deg" in text
    assert "array" not in text and "\n" not in text


def test_transfer_comparison_repr_is_short(zv):
    cmp = TransferComparison(results={"ZV shaped": zv, "again": zv})
    text = repr(cmp)
    assert len(text) < 200, text
    assert "2 transfers" in text and "'ZV shaped'" in text and "'again'" in text


def _example(name):
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parents[2] / "examples" / f"{name}.py"
    spec = importlib.util.spec_from_file_location(f"example_{name}", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_mpc_example_writes_where_it_is_told(tmp_path, monkeypatch, capsys):
    from pathlib import Path

    example = _example("mpc_transfer")
    tracked = Path(example.__file__).resolve().parents[1] / "docs" / "images" / "mpc_transfer.png"
    before = tracked.read_bytes() if tracked.exists() else None
    run = tmp_path / "run"
    run.mkdir()
    monkeypatch.chdir(run)  # not the repository root: a relative docs/ path would not exist
    example.main(["--T", "0.5"])
    assert (run / "mpc_transfer.png").read_bytes()[:4] == b"\x89PNG"
    example.main(["--T", "0.5", "--plot", str(tmp_path / "elsewhere.png")])
    assert (tmp_path / "elsewhere.png").read_bytes()[:4] == b"\x89PNG"
    assert sorted(p.name for p in run.iterdir()) == ["mpc_transfer.png"]
    assert (tracked.read_bytes() if tracked.exists() else None) == before
    with pytest.raises(SystemExit):
        example.main(["--T", "0.5", "--plot", str(tmp_path / "missing" / "p.png")])
    assert "does not exist" in capsys.readouterr().err


def test_transfer_says_on_stderr_what_it_is_doing(tmp_path, monkeypatch, capsys):
    import crane3d.plots
    from crane3d.cli import ANIMATION_DPI, ANIMATION_FPS, main

    calls = {}

    def fake(name):
        # the pictures' content is tested elsewhere; here only what is said about them
        def write(*args, **kwargs):
            calls[name] = kwargs
            with open(args[1] if name == "plot" else args[2], "wb") as f:
                f.write(b"x")

        return write

    monkeypatch.setattr(crane3d.plots, "plot_trajectory", fake("plot"))
    monkeypatch.setattr(crane3d.plots, "animate_transfer", fake("animation"))
    argv = ["transfer", "--T", "2", "--target", "0.3", "0.1", "--settle", "0.5"]
    assert main([*argv, "--out", str(tmp_path)]) == 0
    captured = capsys.readouterr()
    steps = [ln for ln in captured.err.splitlines() if ln.startswith("crane3d transfer: ")]
    assert "optimising 20 controls" in steps[0] and "simulating" in steps[0]
    assert f"writing the plot to {tmp_path / 'transfer.png'}" in steps[1]
    assert f"writing the animation to {tmp_path / 'transfer.gif'}" in steps[2]
    assert f"({int(np.ceil(2.5 * ANIMATION_FPS))} frames" in steps[2]
    assert calls["animation"] == {"fps": ANIMATION_FPS, "dpi": ANIMATION_DPI}
    assert "writing the" not in captured.out  # the results stay on stdout, alone
    assert main([*argv, "--quiet", "--out", str(tmp_path / "q")]) == 0
    assert capsys.readouterr().err == ""


def test_each_subcommand_has_its_own_default_output_folder(tmp_path, monkeypatch, capsys):
    from pathlib import Path

    from crane3d.cli import build_parser, main

    monkeypatch.chdir(tmp_path)
    assert main(["simulate", "--T", "0.2", "--N", "2", "--samples", "5", "--no-plot"]) == 0
    assert sorted(p.relative_to(tmp_path).as_posix() for p in tmp_path.rglob("*")) == [
        "crane3d-out",
        "crane3d-out/simulate",
        "crane3d-out/simulate/trajectory.csv",
    ]
    parser = build_parser()
    argv = {"simulate": [], "transfer": [], "identify": ["log.csv"]}
    outs = {cmd: Path(parser.parse_args([cmd, *rest]).out) for cmd, rest in argv.items()}
    assert all(out == Path("crane3d-out") / cmd for cmd, out in outs.items())
    for cmd in argv:
        assert main([cmd, "--help"]) == 0
        assert f"default crane3d-out/{cmd}" in " ".join(capsys.readouterr().out.split())


def test_default_methods_are_stated_where_they_apply(capsys):
    import inspect
    import re
    from pathlib import Path

    import crane3d.casadi  # noqa: F401  (step_function is named in the README)
    from crane3d.cli import main

    readme = " ".join((Path(__file__).resolve().parents[2] / "README.md").read_text().split())
    said = re.search(r"The default method depends on the surface: (.*?) chooses\.", readme)
    assert said, "the README no longer says which surface defaults to which method"
    parts = re.split(r" use `\"(\w+)\"`", said.group(1))
    groups = list(zip(parts[0:-1:2], parts[1::2]))
    assert {m for _, m in groups} == {"bdf", "dop853"}
    checked = 0
    for names, method in groups:
        for name in re.findall(r"`([\w.]+)`", names):  # not `crane3d simulate`: the CLI
            obj = crane3d
            for part in name.split("."):
                obj = getattr(obj, part)
            default = inspect.signature(obj).parameters["method"].default
            assert default == method, (name, default, method)
            checked += 1
    assert checked >= 10
    assert 'method defaults to "bdf"' in crane3d.simulate.__doc__
    assert inspect.signature(crane3d.simulate).parameters["method"].default == "bdf"
    assert main(["simulate", "--help"]) == 0
    text = " ".join(capsys.readouterr().out.split())
    assert "default dop853" in text and "crane3d.simulate in Python defaults to bdf" in text


UNIT = r"\[(N|1|m|deg|s|kg|N s/m|m/s|mm|mm/s)\]"


def _labels(fig):
    for ax in fig.axes:
        labels = [ax.get_xlabel(), ax.get_ylabel()]
        if hasattr(ax, "get_zlabel"):
            labels.append(ax.get_zlabel())
        yield from (text for text in labels if text)


def test_every_plot_axis_carries_its_unit(zv):
    import re

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from crane3d.plots import CraneScene, plot_sensitivity_curve, plot_trajectory
    from crane3d.robust import sensitivity_curve

    fig = plot_trajectory({"zv": zv.run})
    labels = list(_labels(fig))
    assert len(labels) == 4 and all(re.search(UNIT, t) for t in labels), labels
    assert "control u [N]" in labels
    assert "control u [1]" in list(_labels(plot_trajectory(zv.run, u_unit="[1]")))
    for param, unit in (("m_load", "[kg]"), ("c_x", "[N s/m]")):
        base = zv.params[param]
        curve = sensitivity_curve({"zv": zv}, param, [0.9 * base, 1.1 * base], settle=0.5)
        labels = list(_labels(plot_sensitivity_curve(curve)))
        assert labels[0] == f"{param} {unit}" and all(re.search(UNIT, t) for t in labels)
    fig = plt.figure()
    CraneScene(fig.add_subplot(projection="3d"), 0.0, 1.0, 0.5)
    labels = list(_labels(fig))
    assert len(labels) == 3 and all(re.search(UNIT, t) for t in labels), labels
    plt.close("all")


def test_cli_options_with_a_unit_say_it(capsys):

    from crane3d.cli import build_parser

    # the options that carry a physical quantity, and how each states its unit
    expected = {
        "simulate": {"--T": "[s]", "--u-max": "[N]", "--atol": "m, rad", "--noise": "[rad]",
                     "--set": "SI unit", "--rtol": "[1]"},
        "transfer": {"--T": "[s]", "--u-max": "[N]", "--start": "[m]", "--target": "[m]",
                     "--settle": "[s]", "--sway-tol": "[deg]", "--error-tol": "[mm]",
                     "--set": "SI unit"},
        "identify": {"--noise": "[rad]", "--atol": "m, rad", "--set": "SI unit"},
        "fmu": {"--set": "SI unit"},
    }  # fmt: skip
    sub = build_parser()._subparsers._group_actions[0].choices
    for cmd, options in expected.items():
        helps = {a.option_strings[0]: a.help for a in sub[cmd]._actions if a.option_strings}
        for opt, unit in options.items():
            assert unit in helps[opt], (cmd, opt, helps[opt])


def test_noise_takes_si_values_and_angle_suffixes():
    import math

    from crane3d.cli import UsageError
    from crane3d.cli.args import _parse_noise

    noise = _parse_noise("pos=0.5e-3,angle=0.1deg,beta_y=0.002rad,vel=1e-3")
    assert noise == {"pos": 0.5e-3, "angle": math.pi * 0.1 / 180, "beta_y": 0.002, "vel": 1e-3}
    with pytest.raises(UsageError, match="'rad' applies to angles only"):
        _parse_noise("pos=0.1rad")


def test_robust_table_headers_carry_units(zv):
    from crane3d.planning.studies import robust_table as _robust_table
    from crane3d.robust import evaluate_plan

    crane = crane3d.Crane()
    rep = evaluate_plan(zv, crane, settle=0.5)
    head = _robust_table([("zv", zv, rep)]).splitlines()[0]
    assert "max |u| [N]" in head and "[deg]" in head and "[mm]" in head and "plan [s]" in head
    assert "max |u| [1]" in _robust_table([("zv", zv, rep)], "[1]")
