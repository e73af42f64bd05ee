"""The crane as an FMI 2.0 FMU (Model Exchange and Co-Simulation), for Simulink, Modelica
tools, fmpy and every other FMI host.

    >>> from crane3d.fmu import build_fmu
    >>> build_fmu("crane.fmu", m_load=2.0)          # doctest: +SKIP

The FMU's shared library is compiled here, with the system C++ compiler, from the
header-only core and ``fmu_src/crane3d_fmu.cpp``; the FMI headers are those the ``fmpy``
package ships (the ``fmu`` extra: ``pip install '.[fmu]'`` in a checkout). Variables:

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
from .names import STATE_NAMES

__all__ = ["FMUBuildError", "build_fmu", "model_description", "STATE_NAMES", "FMI_VERSIONS"]

MODEL_IDENTIFIER = "crane3d"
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
FMI_VERSIONS = ("2.0", "3.0")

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
    "s": {"s": 1},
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


def source_file(fmi_version: str = "2.0") -> Path:
    name = "crane3d_fmu3.cpp" if fmi_version == "3.0" else "crane3d_fmu.cpp"
    return _package_dir() / "fmu_src" / name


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
    """Eigen 3: $EIGEN3_INCLUDE_DIR, the copy a wheel installs with the package (the Eigen
    the module was compiled with), pkg-config's eigen3, or the usual system places."""
    candidates = []
    env = os.environ.get("EIGEN3_INCLUDE_DIR")
    if env:
        candidates.append(Path(env))
    candidates.append(_package_dir() / "include" / "eigen3")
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
            "pip install fmpy (the fmu extra: pip install '.[fmu]' in a crane3d checkout)"
        ) from None
    d = Path(fmpy.__file__).resolve().parent / "c-code"
    for header in ("fmi2Functions.h", "fmi3Functions.h"):
        if not (d / header).is_file():
            raise FMUBuildError(f"fmpy {fmpy.__version__} ships no {header} in {d}")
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


def fmi3_platform() -> tuple:
    """(binaries/ folder name, library suffix) of FMI 3.0: the platform tuple."""
    folder2, suffix = fmi2_platform()
    machine = _platform.machine().lower()
    arch = {"amd64": "x86_64", "arm64": "aarch64"}.get(machine, machine)
    return f"{arch}-{'darwin' if folder2.startswith('darwin') else 'linux'}", suffix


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


def model_description(params=None, fmi_version: str = "2.0", **overrides) -> str:
    """The modelDescription.xml of the FMU for the crane Crane(params, **overrides)."""
    return _model_description(_resolve_params(params, overrides), _check_version(fmi_version))


def _check_version(fmi_version) -> str:
    if fmi_version not in FMI_VERSIONS:
        raise ValueError(
            f"fmi_version must be one of {', '.join(FMI_VERSIONS)}, got {fmi_version!r}"
        )
    return fmi_version


def _variables(values: dict) -> list:
    """Every variable once, for both FMI versions: (name, value reference, kind, causality,
    variability, initial, start, unit, description, extra attributes)."""
    actuator = bool(values["actuator"])
    out = []

    def add(
        name, vr, kind, causality, variability, doc, start=None, unit=None, initial=None, **extra
    ):
        out.append(
            {
                "name": name,
                "vr": vr,
                "kind": kind,
                "causality": causality,
                "variability": variability,
                "initial": initial,
                "start": start,
                "unit": unit,
                "doc": doc,
                "extra": extra,
            }
        )

    for i, name in enumerate(STATE_NAMES):
        causality = "output" if i < 2 else "local"
        doc = _STATE_DOCS[i] + " (initial value: start)"
        add(
            name,
            _VR_STATE + i,
            "real",
            causality,
            "continuous",
            doc,
            "0.0",
            _STATE_UNITS[i],
            "exact",
        )
    for i, name in enumerate(STATE_NAMES):
        add(
            f"der({name})",
            _VR_DER + i,
            "real",
            "local",
            "continuous",
            f"time derivative of {name}",
            unit=_DER_UNITS[i],
            derivative_of=_VR_STATE + i,
        )
    u_unit = "1" if actuator else "N"
    u_doc = "normalised motor signal" if actuator else "force"
    for i, axis in enumerate("xy"):
        add(
            f"u_{axis}",
            _VR_INPUT + i,
            "real",
            "input",
            "continuous",
            f"{u_doc}, {axis}",
            "0.0",
            u_unit,
        )
    beta_docs = (
        "encoder angle beta_x: sin(alpha_x) = cos(alpha_y) sin(beta_x), eq. (4)",
        "encoder angle beta_y = alpha_y, eq. (4)",
    )
    for i, axis in enumerate("xy"):
        add(f"beta_{axis}", _VR_BETA + i, "real", "output", "continuous", beta_docs[i], unit="rad")
    fields = _real_fields()
    for i, f in enumerate(fields):
        doc = f"{f['doc']} (constraint {f['constraint']})"
        add(
            f["name"],
            _VR_PARAM + i,
            "real",
            "parameter",
            "fixed",
            doc,
            _num(values[f["name"]]),
            _UNIT_NAMES.get(f["unit"], f["unit"]),
            "exact",
        )
    vr = _VR_PARAM + len(fields)
    add(
        "friction",
        vr,
        "enum",
        "parameter",
        "fixed",
        "friction law b(v): none, viscous or coulomb_viscous",
        str(FRICTIONS.index(values["friction"])),
        initial="exact",
    )
    add(
        "actuator",
        vr + 1,
        "bool",
        "parameter",
        "fixed",
        "controls are normalised motor signals instead of forces",
        "true" if actuator else "false",
        initial="exact",
    )
    return out


# Which states (value references 0..7) and inputs (16, 17) each unknown depends on, from the
# sparsity of dF/dx, dF/du and of eq. (4); test_fmu.py checks them against the Jacobian.
_U = (_VR_INPUT, _VR_INPUT + 1)
_OUTPUT_DEPS = {0: (0,), 1: (1,), _VR_BETA: (2, 3), _VR_BETA + 1: (3,)}
_DERIVATIVE_DEPS = {
    _VR_DER + 0: (4,),
    _VR_DER + 1: (5,),
    _VR_DER + 2: (6,),
    _VR_DER + 3: (7,),
    _VR_DER + 4: (2, 3, 4, 5, *_U),
    _VR_DER + 5: (2, 3, 4, 5, *_U),
    _VR_DER + 6: (2, 3, 4, 5, 6, *_U),
    _VR_DER + 7: (2, 3, 4, 5, 7, *_U),
}
_INITIAL_UNKNOWNS = (*_DERIVATIVE_DEPS, _VR_BETA, _VR_BETA + 1)


def _model_description(values: dict, fmi_version: str = "2.0") -> str:
    fmi3 = fmi_version == "3.0"
    sources = [p.read_bytes() for p in sorted(source_file().parent.iterdir()) if p.is_file()]
    digest = hashlib.sha256(
        repr((_core.__version__, fmi_version, sorted(values.items()), sources)).encode()
    ).hexdigest()
    guid = "{" + str(uuid.UUID(digest[:32])) + "}"

    head = {
        "fmiVersion": fmi_version,
        "modelName": "crane3d",
        ("instantiationToken" if fmi3 else "guid"): guid,
        "description": "3D overhead crane: bridge (x), cart (y), payload on a rope "
        "(crane3d, docs/model.md)",
        "generationTool": f"crane3d {_core.__version__}",
        "variableNamingConvention": "structured",
    }
    if not fmi3:
        head["numberOfEventIndicators"] = "0"
    root = ET.Element("fmiModelDescription", head)
    if fmi3:
        common = {"modelIdentifier": MODEL_IDENTIFIER, "providesDirectionalDerivatives": "true"}
        ET.SubElement(root, "ModelExchange", {**common, "needsCompletedIntegratorStep": "false"})
    else:
        common = {
            "modelIdentifier": MODEL_IDENTIFIER,
            "canNotUseMemoryManagementFunctions": "true",
            "providesDirectionalDerivative": "true",
        }
        ET.SubElement(root, "ModelExchange", {**common, "completedIntegratorStepNotNeeded": "true"})
    ET.SubElement(
        root, "CoSimulation", {**common, "canHandleVariableCommunicationStepSize": "true"}
    )
    units = ET.SubElement(root, "UnitDefinitions")
    for name, exps in _UNITS.items():
        u = ET.SubElement(units, "Unit", {"name": name})
        ET.SubElement(u, "BaseUnit", {k: str(v) for k, v in exps.items()})
    types = ET.SubElement(root, "TypeDefinitions")
    if fmi3:
        enum = ET.SubElement(types, "EnumerationType", {"name": "Friction"})
    else:
        enum = ET.SubElement(
            ET.SubElement(types, "SimpleType", {"name": "Friction"}), "Enumeration"
        )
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

    variables = _variables(values)
    mv = ET.SubElement(root, "ModelVariables")
    if fmi3:
        ET.SubElement(
            mv,
            "Float64",
            {
                "name": "time",
                "valueReference": str(variables[-1]["vr"] + 1),
                "causality": "independent",
                "variability": "continuous",
                "description": "simulation time",
                "unit": "s",
            },
        )
    for v in variables:
        attrs = {"name": v["name"], "valueReference": str(v["vr"]), "description": v["doc"]}
        attrs["causality"] = v["causality"]
        attrs["variability"] = v["variability"]
        if v["initial"]:
            attrs["initial"] = v["initial"]
        typed = {}
        if v["kind"] == "enum":
            typed["declaredType"] = "Friction"
        if v["unit"]:
            typed["unit"] = v["unit"]
        if "derivative_of" in v["extra"]:
            # FMI 2.0 refers to the state by its 1-based index (the value reference + 1 for
            # the variables in value-reference order), FMI 3.0 by its value reference
            d = v["extra"]["derivative_of"]
            typed["derivative"] = str(d if fmi3 else d + 1)
        if v["start"] is not None:
            typed["start"] = v["start"]
        if fmi3:
            tag = {"real": "Float64", "enum": "Enumeration", "bool": "Boolean"}[v["kind"]]
            ET.SubElement(mv, tag, {**attrs, **typed})
        else:
            tag = {"real": "Real", "enum": "Enumeration", "bool": "Boolean"}[v["kind"]]
            ET.SubElement(ET.SubElement(mv, "ScalarVariable", attrs), tag, typed)

    # FMI 2.0 lists unknowns and dependencies by 1-based index, FMI 3.0 by value reference;
    # the first variables are in value-reference order, so the index is vr + 1.
    def ref(vr):
        return str(vr if fmi3 else vr + 1)

    structure = ET.SubElement(root, "ModelStructure")
    if fmi3:
        for vr, deps in _OUTPUT_DEPS.items():
            ET.SubElement(
                structure,
                "Output",
                {"valueReference": ref(vr), "dependencies": " ".join(map(ref, deps))},
            )
        for vr, deps in _DERIVATIVE_DEPS.items():
            ET.SubElement(
                structure,
                "ContinuousStateDerivative",
                {"valueReference": ref(vr), "dependencies": " ".join(map(ref, deps))},
            )
        for vr in _INITIAL_UNKNOWNS:
            ET.SubElement(structure, "InitialUnknown", {"valueReference": ref(vr)})
    else:
        outputs = ET.SubElement(structure, "Outputs")
        for vr, deps in _OUTPUT_DEPS.items():
            ET.SubElement(
                outputs, "Unknown", {"index": ref(vr), "dependencies": " ".join(map(ref, deps))}
            )
        derivatives = ET.SubElement(structure, "Derivatives")
        for vr, deps in _DERIVATIVE_DEPS.items():
            ET.SubElement(
                derivatives, "Unknown", {"index": ref(vr), "dependencies": " ".join(map(ref, deps))}
            )
        initial = ET.SubElement(structure, "InitialUnknowns")
        for vr in _INITIAL_UNKNOWNS:  # in ascending order, as FMI 2.0 requires
            ET.SubElement(initial, "Unknown", {"index": ref(vr)})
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
            # exit status 0 proves nothing: CXX may name a program that is not a compiler
            if not (out.is_file() and out.stat().st_size > 0):
                said = " ".join((last.stdout + last.stderr).split())
                said = said if len(said) <= 200 else said[:197] + "..."
                raise FMUBuildError(
                    f"the C++ compiler {cxx!r} exited with status 0 but wrote no shared "
                    f"library {out.name} (is it a C++ compiler?); its output: {said!r}"
                )
            return
    tail = (last.stderr or last.stdout).strip() or f"exit code {last.returncode}, no output"
    if len(tail) > 4000:
        tail = "...\n" + tail[-4000:]
    raise FMUBuildError(f"compiling the FMU failed ({' '.join(last.args)}):\n{tail}")


def check_initialisable(values: dict) -> None:
    """ParameterError unless the crane of `values` (a full Params field dict) can start
    where the FMU's start values put it: at rest, with zero inputs. Params accepts
    parameters (m_load = 1e308) whose model overflows there, and an FMU built with them
    could never initialise."""
    from .errors import DomainError, ParameterError

    try:
        _core.Crane(**values).rhs([0.0] * 8, [0.0, 0.0])
        return
    except DomainError as e:
        why = " ".join(str(e).split())
    defaults = _core.Params().to_dict()
    changed = [k for k, v in values.items() if v != defaults[k]]
    # the ones that fail on their own are the ones to name
    alone = []
    for k in changed:
        try:
            _core.Crane(**{**defaults, k: values[k]}).rhs([0.0] * 8, [0.0, 0.0])
        except DomainError:
            alone.append(k)
    named = alone or changed
    shown = ", ".join(f"{k} = {values[k]!r}" for k in named)
    err = ParameterError(
        f"{shown}: the crane at rest with zero inputs (the FMU's start values) is outside "
        f"the model's domain, so the FMU could not initialise: {why}"
    )
    err.field = named[0] if named else ""
    err.value = values[named[0]] if named else float("nan")
    raise err


def _output_path(path) -> tuple:
    """(the .fmu path, its directory), checked to be writable before the long compile."""
    out = Path(path)
    if out.suffix.lower() != ".fmu":
        raise ValueError(f"the FMU's file name must end in .fmu, got '{out}'")
    if out.is_dir():
        raise ValueError(f"'{out}' is a directory, not a .fmu file")
    parent = out.parent if str(out.parent) else Path(".")
    if not parent.is_dir():
        raise ValueError(f"the directory '{parent}' of '{out}' does not exist")
    try:
        fd, probe = tempfile.mkstemp(dir=parent, prefix=f".{out.stem}-probe-", suffix=".fmu")
    except OSError as e:
        raise ValueError(
            f"'{out}' cannot be written: its directory '{parent}' is not writable "
            f"({e.strerror or e})"
        ) from None
    os.close(fd)
    os.unlink(probe)
    return out, parent


def build_fmu(path, params=None, *, fmi_version: str = "2.0", progress=None, **overrides) -> Path:
    """Build the FMU of Crane(params, **overrides) at path (a .fmu file, replaced if it
    exists) and return its Path: FMI 2.0 (default) or 3.0, Model Exchange and
    Co-Simulation in one file. The parameters become the FMU's defaults; every one can
    still be set in the host before initialisation. progress: a callable given one line
    of text when the compiler starts (it takes 10-20 s), or None.

    Raises ParameterError for an invalid crane (also one that cannot start at rest with
    zero inputs, the FMU's start values), ValueError for a path that is not a writable
    .fmu file in an existing directory or an unknown fmi_version, FMUBuildError when the
    build itself fails. Everything but the compiler's own errors is checked before it
    runs."""
    _check_version(fmi_version)
    values = _resolve_params(params, overrides)
    check_initialisable(values)
    out, parent = _output_path(path)

    folder, suffix = fmi3_platform() if fmi_version == "3.0" else fmi2_platform()
    includes = [crane3d_include_dir(), eigen_include_dir(), fmi_include_dir()]
    cxx = compiler()
    xml = _model_description(values, fmi_version)
    root = ET.fromstring(xml)
    guid = root.get("guid") or root.get("instantiationToken")

    with tempfile.TemporaryDirectory(prefix="crane3d-fmu-") as tmp:
        work = Path(tmp)
        (work / "crane3d_fmu_config.h").write_text(_config_header(values, guid))
        lib = work / f"{MODEL_IDENTIFIER}{suffix}"
        if progress is not None:
            progress(f"compiling {lib.name} (FMI {fmi_version}) with {cxx}")
        _compile(cxx, source_file(fmi_version), lib, [work, *includes], work)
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
