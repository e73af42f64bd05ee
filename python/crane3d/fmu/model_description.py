"""modelDescription.xml, FMI 2.0 and 3.0, from the layout of crane3d.fmu.layout: every
variable with its value reference, unit and start value, and the model structure."""

from __future__ import annotations

import hashlib
import uuid
from xml.etree import ElementTree as ET

from .. import _core
from ..names import STATE_NAMES
from .layout import (
    BETA,
    DEFAULT_TOLERANCE,
    DER,
    FMI_VERSIONS,
    FRICTIONS,
    INPUT,
    MODEL_IDENTIFIER,
    PARAM,
    STATE,
    _real_fields,
)
from .toolchain import source_file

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
            STATE + i,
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
            DER + i,
            "real",
            "local",
            "continuous",
            f"time derivative of {name}",
            unit=_DER_UNITS[i],
            derivative_of=STATE + i,
        )
    u_unit = "1" if actuator else "N"
    u_doc = "normalised motor signal" if actuator else "force"
    for i, axis in enumerate("xy"):
        add(
            f"u_{axis}",
            INPUT + i,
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
        add(f"beta_{axis}", BETA + i, "real", "output", "continuous", beta_docs[i], unit="rad")
    fields = _real_fields()
    for i, f in enumerate(fields):
        doc = f"{f['doc']} (constraint {f['constraint']})"
        add(
            f["name"],
            PARAM + i,
            "real",
            "parameter",
            "fixed",
            doc,
            _num(values[f["name"]]),
            _UNIT_NAMES.get(f["unit"], f["unit"]),
            "exact",
        )
    vr = PARAM + len(fields)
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


# Which states (_X) and inputs (_U) each unknown depends on, from the sparsity of dF/dx,
# dF/du and of eq. (4); test_fmu.py checks them against the Jacobian.
_X = tuple(STATE + i for i in range(len(STATE_NAMES)))
_U = (INPUT, INPUT + 1)
_OUTPUT_DEPS = {_X[0]: (_X[0],), _X[1]: (_X[1],), BETA: (_X[2], _X[3]), BETA + 1: (_X[3],)}
_DERIVATIVE_DEPS = {
    DER + 0: (_X[4],),
    DER + 1: (_X[5],),
    DER + 2: (_X[6],),
    DER + 3: (_X[7],),
    DER + 4: (*_X[2:6], *_U),
    DER + 5: (*_X[2:6], *_U),
    DER + 6: (*_X[2:7], *_U),
    DER + 7: (*_X[2:6], _X[7], *_U),
}
_INITIAL_UNKNOWNS = (*_DERIVATIVE_DEPS, BETA, BETA + 1)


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
