"""crane3d.planning is built bottom-up: no module imports one of a later layer (or the
CLI, or the old module paths that re-export it), at module level or inside a function,
and each one imports on its own in a fresh interpreter."""

import ast
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import crane3d.planning
from crane3d.planning import LAYERS

PACKAGE = Path(crane3d.planning.__file__).parent
ROOT = PACKAGE.parent  # python/crane3d
# modules of crane3d that import crane3d.planning: a planning module importing one of them
# would close a circle
ABOVE = {"cli", "robust", "transfer"}


def _imports(path: Path) -> list:
    """(line, what) for every crane3d module path imports, anywhere in the file: a
    planning module as "planning.<name>", another as its name."""
    out = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.ImportFrom):
            if node.level == 1:  # from .x import ..., from . import x
                if node.module:
                    out.append((node.lineno, "planning." + node.module.split(".")[0]))
                else:
                    out += [(node.lineno, "planning." + a.name) for a in node.names]
            elif node.level == 2:  # from ..x import ..., from .. import x
                if node.module:
                    parts = node.module.split(".")
                    name = ".".join(parts[:2]) if parts[0] == "planning" else parts[0]
                    out.append((node.lineno, name))
                else:
                    out += [(node.lineno, a.name) for a in node.names]
            elif node.level == 0 and (node.module or "").startswith("crane3d"):
                out.append((node.lineno, (node.module or "").removeprefix("crane3d.")))
        elif isinstance(node, ast.Import):
            out += [(node.lineno, a.name.removeprefix("crane3d.")) for a in node.names
                    if a.name.startswith("crane3d")]  # fmt: skip
    return out


def test_every_planning_module_has_a_layer():
    modules = {p.stem for p in PACKAGE.glob("*.py") if p.stem != "__init__"}
    assert modules == set(LAYERS)


@pytest.mark.parametrize("module", LAYERS)
def test_a_layer_imports_only_the_layers_below_it(module):
    below = {"planning." + m for m in LAYERS[: LAYERS.index(module)]}
    for line, name in _imports(PACKAGE / f"{module}.py"):
        where = f"planning/{module}.py:{line} imports {name}"
        if name.startswith("planning."):
            assert name in below, where
        else:
            assert name.split(".")[0] not in ABOVE | {"planning"}, where


def test_the_old_module_paths_only_re_export():
    # crane3d.transfer and crane3d.robust hold no code of their own: a definition there
    # would be a second home for something crane3d.planning has
    for name in ("transfer", "robust"):
        tree = ast.parse((ROOT / f"{name}.py").read_text(encoding="utf-8"))
        defined = [n for n in tree.body if isinstance(n, (ast.FunctionDef, ast.ClassDef))]
        assert defined == [], name
        for line, imported in _imports(ROOT / f"{name}.py"):
            assert imported.startswith("planning."), f"{name}.py:{line} imports {imported}"


def test_the_old_module_paths_keep_their_names():
    import crane3d.robust
    import crane3d.transfer

    for module in (crane3d.transfer, crane3d.robust):
        for name in module.__all__:
            assert getattr(module, name) is getattr(crane3d.planning, name), name
    assert crane3d.transfer.optimize_transfer is crane3d.optimize_transfer


@pytest.mark.parametrize("module", LAYERS)
def test_each_layer_imports_in_a_fresh_interpreter(module):
    r = subprocess.run(
        [sys.executable, "-c", f"import crane3d.planning.{module}"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 0, r.stderr


def test_the_facade_is_the_two_planners():
    # optimize_transfer keeps its signature over optimal_transfer and robust_transfer,
    # which take only their own arguments: the same plans, to the bit
    from crane3d.planning import optimal_transfer, optimize_transfer, robust_transfer

    crane = crane3d.Crane()
    kw = dict(target=(0.3, 0.0), T=2.0, N=10, settle=0.5)
    a, b = optimize_transfer(crane, **kw), optimal_transfer(crane, **kw)
    assert a.method == b.method == "optimal (SQP)"
    assert np.array_equal(a.U, b.U) and a.J == b.J
    rope = {"rope_length": (0.45, 0.55)}
    a = optimize_transfer(crane, **kw, uncertainty=rope, samples=2, objective="worst")
    b = robust_transfer(crane, rope, **kw, samples=2, objective="worst")
    assert a.method == b.method == "robust (worst)" and len(b.scenarios) == 2
    assert np.array_equal(a.U, b.U) and np.array_equal(a.scenario_J, b.scenario_J)
    with pytest.raises(TypeError):
        robust_transfer(crane, rope, tol=1e-6)  # the nominal plan's setting is not taken
