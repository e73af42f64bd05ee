"""The crane as an FMI 2.0 FMU (Model Exchange and Co-Simulation), for Simulink, Modelica
tools, fmpy and every other FMI host.

    >>> from crane3d.fmu import build_fmu
    >>> build_fmu("crane.fmu", m_load=2.0)          # doctest: +SKIP

The FMU's shared library is compiled here, with the system C++ compiler, from the
header-only core and ``fmu_src/crane3d_fmu.cpp``; the FMI headers are those the ``fmpy``
package ships (``pip install crane3d[fmu]``). Variables:

- inputs ``u_x``, ``u_y`` (forces [N], or normalised motor signals with ``actuator``);
- outputs ``x_M``, ``y_M`` (cart position, also states) and ``beta_x``, ``beta_y`` (the
  encoder angles of eq. 4), the names of the measurement CSV;
- the 8 states ``x_M, y_M, alpha_x, alpha_y, xdot_M, ydot_M, alphadot_x, alphadot_y``
  (start values: the initial state) and their derivatives ``der(...)``;
- every ``Params`` field as a fixed parameter under its own name, with the defaults of the
  crane it was built for (``friction`` an enumeration, ``actuator`` a Boolean).

Co-Simulation steps with the core's DOP853 at the experiment's tolerance (default rtol
1e-8, atol = rtol / 100), the input held over each communication step. Directional
derivatives come from the analytic Jacobian. Invalid parameters and states outside the
model's domain are ``fmi2Error`` with the reason sent to the host's logger.
"""

from __future__ import annotations

import hashlib
import os
import platform as _platform
import shutil
import subprocess
import sys
import tempfile
import uuid
import zipfile
from pathlib import Path
from xml.etree import ElementTree as ET

from . import _core

__all__ = ["FMUBuildError", "build_fmu", "model_description", "STATE_NAMES"]

MODEL_IDENTIFIER = "crane3d"
STATE_NAMES = (
    "x_M",
    "y_M",
    "alpha_x",
    "alpha_y",
    "xdot_M",
    "ydot_M",
    "alphadot_x",
    "alphadot_y",
)
_STATE_UNITS = ("m", "m", "rad", "rad", "m/s", "m/s", "rad/s", "rad/s")
_DER_UNITS = ("m/s", "m/s", "rad/s", "rad/s", "m/s2", "m/s2", "rad/s2", "rad/s2")
_STATE_DOCS = (
    "cart position, x (bridge)",
    "cart position, y (along the bridge)",
    "rope angle alpha_x (state, eq. 31)",
    "rope angle alpha_y (state, eq. 31)",
    "cart velocity, x",
    "cart velocity, y",
    "angular velocity of alpha_x",
    "angular velocity of alpha_y",
)
FRICTIONS = ("none", "viscous", "coulomb_viscous")  # the values of crane3d::FrictionKind
DEFAULT_TOLERANCE = 1e-8

# Value references: the layout crane3d_fmu.cpp fixes (see its header comment).
_VR_STATE, _VR_DER, _VR_INPUT, _VR_BETA, _VR_PARAM = 0, 8, 16, 18, 20

# SI base-unit exponents of every unit the modelDescription uses (Modelica unit syntax).
_UNITS = {
    "m": {"m": 1},
    "rad": {"rad": 1},
    "m/s": {"m": 1, "s": -1},
    "rad/s": {"rad": 1, "s": -1},
    "m/s2": {"m": 1, "s": -2},
    "rad/s2": {"rad": 1, "s": -2},
    "kg": {"kg": 1},
    "N": {"kg": 1, "m": 1, "s": -2},
    "N.s/m": {"kg": 1, "s": -1},
    "1": {},
}
# The core's unit strings (params.hpp) in the modelDescription's syntax.
_UNIT_NAMES = {"m/s^2": "m/s2", "N s/m": "N.s/m"}


class FMUBuildError(RuntimeError):
    """The FMU could not be built: no C++ compiler, Eigen, FMI headers or crane3d headers
    found, or the compiler failed (its output is in the message)."""


# ---- what the FMU is made of ------------------------------------------------------------------
def _package_dir() -> Path:
    return Path(__file__).resolve().parent


def source_file() -> Path:
    return _package_dir() / "fmu_src" / "crane3d_fmu.cpp"


def crane3d_include_dir() -> Path:
    """The directory holding crane3d/model.hpp: the copy installed with the package (a
    wheel), else the source tree's include/ (an editable install), else $CRANE3D_INCLUDE."""
    candidates = []
    env = os.environ.get("CRANE3D_INCLUDE")
    if env:
        candidates.append(Path(env))
    candidates += [_package_dir() / "include", _package_dir().parents[1] / "include"]
    for c in candidates:
        if (c / "crane3d" / "model.hpp").is_file():
            return c
    raise FMUBuildError(
        "the crane3d C++ headers were not found (looked in "
        + ", ".join(str(c) for c in candidates)
        + "): reinstall crane3d, or set CRANE3D_INCLUDE to the directory holding crane3d/"
    )


def eigen_include_dir() -> Path:
    """Eigen 3: $EIGEN3_INCLUDE_DIR, pkg-config's eigen3, or the usual system places."""
    candidates = []
    env = os.environ.get("EIGEN3_INCLUDE_DIR")
    if env:
        candidates.append(Path(env))
    if shutil.which("pkg-config"):
        try:
            out = subprocess.run(
                ["pkg-config", "--cflags-only-I", "eigen3"],
                capture_output=True,
                text=True,
                timeout=30,
            )
            candidates += [Path(f[2:]) for f in out.stdout.split() if f.startswith("-I")]
        except (OSError, subprocess.SubprocessError):
            pass
    prefixes = [sys.prefix, "/usr", "/usr/local", "/opt/homebrew", "/opt/local"]
    candidates += [Path(p) / "include" / "eigen3" for p in prefixes]
    for c in candidates:
        if (c / "Eigen" / "Core").is_file():
            return c
    raise FMUBuildError(
        "Eigen 3 (the core's one dependency) was not found (looked in "
        + ", ".join(str(c) for c in candidates)
        + "): install it (Debian: apt-get install libeigen3-dev) or set EIGEN3_INCLUDE_DIR"
    )


def fmi_include_dir() -> Path:
    try:
        import fmpy
    except ImportError:
        raise FMUBuildError(
            "building an FMU needs the FMI headers of the fmpy package: "
            "pip install 'crane3d[fmu]' (or pip install fmpy)"
        ) from None
    d = Path(fmpy.__file__).resolve().parent / "c-code"
    if not (d / "fmi2Functions.h").is_file():
        raise FMUBuildError(f"fmpy {fmpy.__version__} ships no fmi2Functions.h in {d}")
    return d


def compiler() -> str:
    """$CXX, else c++, g++ or clang++ on the PATH."""
    env = os.environ.get("CXX")
    if env:
        found = shutil.which(env.split()[0])
        if not found:
            raise FMUBuildError(f"the C++ compiler CXX={env!r} was not found on the PATH")
        return env
    for name in ("c++", "g++", "clang++"):
        if shutil.which(name):
            return name
    raise FMUBuildError(
        "no C++ compiler found (c++, g++ or clang++ on the PATH, or $CXX): the FMU's "
        "library is compiled from the core at build time (Debian: apt-get install g++)"
    )


def fmi2_platform() -> tuple:
    """(binaries/ folder name, library suffix) of FMI 2.0 for this machine."""
    bits = 64 if sys.maxsize > 2**32 else 32
    system = _platform.system()
    if system == "Linux":
        return f"linux{bits}", ".so"
    if system == "Darwin":
        return f"darwin{bits}", ".dylib"
    raise FMUBuildError(
        f"building an FMU is supported on Linux and macOS, not on {system} "
        "(the library is compiled with a GCC- or Clang-compatible compiler)"
    )


# ---- the model description --------------------------------------------------------------------
def _real_fields() -> list:
    return [f for f in _core.Params.fields() if f["name"] not in ("friction", "actuator")]


def _num(v: float) -> str:
    return repr(float(v))


def _resolve_params(params, overrides: dict) -> dict:
    """The full field dict of a valid crane (ParameterError / TypeError otherwise)."""
    if params is not None and not isinstance(params, (_core.Params, _core.FrozenParams)):
        raise TypeError(f"params must be a crane3d.Params, got {type(params).__name__}")
    crane = _core.Crane(params, **overrides) if params is not None else _core.Crane(**overrides)
    return crane.params.to_dict()


def model_description(params=None, **overrides) -> str:
    """The modelDescription.xml of the FMU for the crane Crane(params, **overrides)."""
    return _model_description(_resolve_params(params, overrides))


def _model_description(values: dict) -> str:
    fields = _real_fields()
    actuator = bool(values["actuator"])
    sources = [p.read_bytes() for p in sorted(source_file().parent.iterdir()) if p.is_file()]
    digest = hashlib.sha256(
        repr((_core.__version__, sorted(values.items()), sources)).encode()
    ).hexdigest()
    guid = "{" + str(uuid.UUID(digest[:32])) + "}"

    root = ET.Element(
        "fmiModelDescription",
        {
            "fmiVersion": "2.0",
            "modelName": "crane3d",
            "guid": guid,
            "description": "3D overhead crane: bridge (x), cart (y), payload on a rope "
            "(crane3d, docs/model.md)",
            "generationTool": f"crane3d {_core.__version__}",
            "variableNamingConvention": "structured",
            "numberOfEventIndicators": "0",
        },
    )
    common = {
        "modelIdentifier": MODEL_IDENTIFIER,
        "canNotUseMemoryManagementFunctions": "true",
        "providesDirectionalDerivative": "true",
    }
    ET.SubElement(root, "ModelExchange", {**common, "completedIntegratorStepNotNeeded": "true"})
    ET.SubElement(
        root,
        "CoSimulation",
        {**common, "canHandleVariableCommunicationStepSize": "true"},
    )
    units = ET.SubElement(root, "UnitDefinitions")
    for name, exps in _UNITS.items():
        u = ET.SubElement(units, "Unit", {"name": name})
        ET.SubElement(u, "BaseUnit", {k: str(v) for k, v in exps.items()})
    types = ET.SubElement(root, "TypeDefinitions")
    enum = ET.SubElement(ET.SubElement(types, "SimpleType", {"name": "Friction"}), "Enumeration")
    for i, name in enumerate(FRICTIONS):
        ET.SubElement(enum, "Item", {"name": name, "value": str(i)})
    cats = ET.SubElement(root, "LogCategories")
    ET.SubElement(cats, "Category", {"name": "logStatusError", "description": "errors"})
    ET.SubElement(cats, "Category", {"name": "logStatusWarning", "description": "warnings"})
    ET.SubElement(cats, "Category", {"name": "logAll", "description": "every message"})
    ET.SubElement(
        root,
        "DefaultExperiment",
        {"startTime": "0.0", "stopTime": "5.0", "tolerance": _num(DEFAULT_TOLERANCE)},
    )

    variables = ET.SubElement(root, "ModelVariables")

    def add(name, vr, causality, variability, doc, real=None, initial=None, tag="Real"):
        attrs = {"name": name, "valueReference": str(vr), "description": doc}
        attrs["causality"] = causality
        attrs["variability"] = variability
        if initial:
            attrs["initial"] = initial
        sv = ET.SubElement(variables, "ScalarVariable", attrs)
        ET.SubElement(sv, tag, real or {})

    for i, name in enumerate(STATE_NAMES):  # indices 1..8
        causality = "output" if i < 2 else "local"
        add(
            name,
            _VR_STATE + i,
            causality,
            "continuous",
            _STATE_DOCS[i] + " (initial value: start)",
            {"unit": _STATE_UNITS[i], "start": "0.0"},
            initial="exact",
        )
    for i, name in enumerate(STATE_NAMES):  # 9..16
        add(
            f"der({name})",
            _VR_DER + i,
            "local",
            "continuous",
            f"time derivative of {name}",
            {"unit": _DER_UNITS[i], "derivative": str(i + 1)},
        )
    u_unit = "1" if actuator else "N"
    u_doc = "normalised motor signal" if actuator else "force"
    for i, axis in enumerate("xy"):  # 17, 18
        add(
            f"u_{axis}",
            _VR_INPUT + i,
            "input",
            "continuous",
            f"{u_doc}, {axis}",
            {"unit": u_unit, "start": "0.0"},
        )
    beta_docs = (
        "encoder angle beta_x: sin(alpha_x) = cos(alpha_y) sin(beta_x), eq. (4)",
        "encoder angle beta_y = alpha_y, eq. (4)",
    )
    for i, axis in enumerate("xy"):  # 19, 20
        add(f"beta_{axis}", _VR_BETA + i, "output", "continuous", beta_docs[i], {"unit": "rad"})
    for i, f in enumerate(fields):  # 21..
        unit = _UNIT_NAMES.get(f["unit"], f["unit"])
        doc = f"{f['doc']} (constraint {f['constraint']})"
        add(
            f["name"],
            _VR_PARAM + i,
            "parameter",
            "fixed",
            doc,
            {"unit": unit, "start": _num(values[f["name"]])},
            initial="exact",
        )
    vr_friction = _VR_PARAM + len(fields)
    add(
        "friction",
        vr_friction,
        "parameter",
        "fixed",
        "friction law b(v): none, viscous or coulomb_viscous",
        {"declaredType": "Friction", "start": str(FRICTIONS.index(values["friction"]))},
        initial="exact",
        tag="Enumeration",
    )
    add(
        "actuator",
        vr_friction + 1,
        "parameter",
        "fixed",
        "controls are normalised motor signals instead of forces",
        {"start": "true" if actuator else "false"},
        initial="exact",
        tag="Boolean",
    )

    # Structure (1-based indices into ModelVariables): which states and inputs each
    # unknown depends on, from the sparsity of dF/dx, dF/du and of eq. (4).
    i_u = "17 18"
    structure = ET.SubElement(root, "ModelStructure")
    outputs = ET.SubElement(structure, "Outputs")
    for index, deps in (("1", "1"), ("2", "2"), ("19", "3 4"), ("20", "4")):
        ET.SubElement(outputs, "Unknown", {"index": index, "dependencies": deps})
    derivatives = ET.SubElement(structure, "Derivatives")
    der_deps = (
        "5",
        "6",
        "7",
        "8",
        f"3 4 5 6 {i_u}",
        f"3 4 5 6 {i_u}",
        f"3 4 5 6 7 {i_u}",
        f"3 4 5 6 8 {i_u}",
    )
    for i, deps in enumerate(der_deps):
        ET.SubElement(derivatives, "Unknown", {"index": str(9 + i), "dependencies": deps})
    initial = ET.SubElement(structure, "InitialUnknowns")
    for index in [str(9 + i) for i in range(8)] + ["19", "20"]:
        ET.SubElement(initial, "Unknown", {"index": index})
    # InitialUnknowns must be in ascending index order
    ET.indent(root, space="  ")
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="unicode") + "\n"


def _config_header(values: dict, guid: str) -> str:
    fields = _real_fields()
    names = ", ".join(f'"{f["name"]}"' for f in fields)
    defaults = ", ".join(_num(values[f["name"]]) for f in fields)
    return (
        "// generated by crane3d.fmu: the defaults of this build's modelDescription.xml\n"
        "#pragma once\n"
        f'static const char kGuid[] = "{guid}";\n'
        f"static const char* const kParamNames[] = {{{names}}};\n"
        f"static const double kParamDefaults[] = {{{defaults}}};\n"
        f"static const int kFrictionDefault = {FRICTIONS.index(values['friction'])};\n"
        f"static const int kActuatorDefault = {1 if values['actuator'] else 0};\n"
        f"static const double kDefaultTolerance = {_num(DEFAULT_TOLERANCE)};\n"
    )


# ---- the build --------------------------------------------------------------------------------
def _compile(cxx: str, src: Path, out: Path, includes: list, workdir: Path):
    base = cxx.split() + ["-std=c++17", "-O2", "-DNDEBUG", "-fPIC", "-shared"]
    base += ["-fvisibility=hidden", "-fvisibility-inlines-hidden"]
    base += [f"-I{d}" for d in includes]
    base += [str(src), "-o", str(out)]
    # A static C++ runtime keeps the FMU loadable by hosts that bring their own libstdc++
    # (MATLAB), and --exclude-libs keeps its symbols out of the FMU's exports; compilers
    # without the static library get the shared one.
    static = ["-static-libstdc++", "-static-libgcc", "-Wl,--exclude-libs,ALL"]
    # unreferenced code dropped and the symbol table stripped (the exports stay): half the
    # size, and a host unpacks and loads the FMU faster
    small = ["-s", "-ffunction-sections", "-fdata-sections", "-Wl,--gc-sections"]
    attempts = [base + static + small, base + small]
    if _platform.system() == "Darwin":
        attempts = [base + ["-Wl,-dead_strip"]]
    last = None
    for cmd in attempts:
        try:
            last = subprocess.run(cmd, capture_output=True, text=True, cwd=workdir, timeout=900)
        except OSError as e:
            raise FMUBuildError(f"cannot run the C++ compiler {cxx!r}: {e}") from None
        except subprocess.TimeoutExpired:
            raise FMUBuildError(f"the C++ compiler {cxx!r} took more than 900 s") from None
        if last.returncode == 0:
            return
    tail = (last.stderr or last.stdout).strip() or f"exit code {last.returncode}, no output"
    if len(tail) > 4000:
        tail = "...\n" + tail[-4000:]
    raise FMUBuildError(f"compiling the FMU failed ({' '.join(last.args)}):\n{tail}")


def build_fmu(path, params=None, **overrides) -> Path:
    """Build the FMU of Crane(params, **overrides) at path (a .fmu file, replaced if it
    exists) and return its Path. The parameters become the FMU's defaults; every one can
    still be set in the host before initialisation.

    Raises ParameterError for an invalid crane, ValueError for a path that is not a .fmu
    file in an existing directory, FMUBuildError when the build itself fails."""
    out = Path(path)
    if out.suffix.lower() != ".fmu":
        raise ValueError(f"the FMU's file name must end in .fmu, got '{out}'")
    if out.is_dir():
        raise ValueError(f"'{out}' is a directory, not a .fmu file")
    parent = out.parent if str(out.parent) else Path(".")
    if not parent.is_dir():
        raise ValueError(f"the directory '{parent}' of '{out}' does not exist")
    values = _resolve_params(params, overrides)

    folder, suffix = fmi2_platform()
    includes = [crane3d_include_dir(), eigen_include_dir(), fmi_include_dir()]
    cxx = compiler()
    xml = _model_description(values)
    guid = ET.fromstring(xml).get("guid")

    with tempfile.TemporaryDirectory(prefix="crane3d-fmu-") as tmp:
        work = Path(tmp)
        (work / "crane3d_fmu_config.h").write_text(_config_header(values, guid))
        lib = work / f"{MODEL_IDENTIFIER}{suffix}"
        _compile(cxx, source_file(), lib, [work, *includes], work)
        fd, staged = tempfile.mkstemp(dir=parent, prefix=f".{out.stem}-", suffix=".fmu")
        os.close(fd)
        try:
            with zipfile.ZipFile(staged, "w", zipfile.ZIP_DEFLATED) as z:
                z.writestr("modelDescription.xml", xml)
                # stored, not deflated: hosts unpack the FMU on every load
                z.write(lib, f"binaries/{folder}/{MODEL_IDENTIFIER}{suffix}", zipfile.ZIP_STORED)
            umask = os.umask(0)
            os.umask(umask)
            os.chmod(staged, 0o666 & ~umask)
            os.replace(staged, out)
        except BaseException:
            Path(staged).unlink(missing_ok=True)
            raise
    return out
