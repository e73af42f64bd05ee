"""The FMU's interface in one table: its identifier, the value reference of every variable
and the enumerations. modelDescription.xml takes them from here, and so does the C++ core:
build_fmu writes them into the crane3d_fmu_config.h it compiles against (cpp_layout), where
static_asserts hold the core's contiguous ranges to this order.

Value references, in this order:
  STATE..   the 8 states x_M, y_M, alpha_x, alpha_y, xdot_M, ydot_M, alphadot_x, alphadot_y
            (x_M, y_M are outputs as well)
  DER..     their derivatives der(...)
  INPUT..   the inputs u_x, u_y
  BETA..    the outputs beta_x, beta_y (the encoder angles of eq. 4)
  PARAM..   the real Params fields, in the order of crane3d.Params.fields()
  then      friction (enumeration), actuator (Boolean) and, in FMI 3.0, time
"""

from __future__ import annotations

from .. import _core
from ..names import INPUT_NAMES, SENSOR_NAMES, STATE_NAMES

MODEL_IDENTIFIER = "crane3d"
FMI_VERSIONS = ("2.0", "3.0")
FRICTIONS = ("none", "viscous", "coulomb_viscous")  # the values of crane3d::FrictionKind
DEFAULT_TOLERANCE = 1e-8
BETA_NAMES = SENSOR_NAMES[2:]  # the sensor outputs that are not states

STATE = 0
DER = STATE + len(STATE_NAMES)
INPUT = DER + len(STATE_NAMES)
BETA = INPUT + len(INPUT_NAMES)
PARAM = BETA + len(BETA_NAMES)


def _real_fields() -> list:
    """The real Params fields, in value-reference order (friction and actuator follow)."""
    return [f for f in _core.Params.fields() if f["name"] not in ("friction", "actuator")]


def value_references(n_params: int | None = None) -> dict:
    """Every range's first value reference, by the name the C++ core knows it under."""
    n = len(_real_fields()) if n_params is None else n_params
    friction = PARAM + n
    return {
        "kVrState": STATE,
        "kVrDer": DER,
        "kVrInput": INPUT,
        "kVrBeta": BETA,
        "kVrParam": PARAM,
        "kVrFriction": friction,
        "kVrActuator": friction + 1,
        "kVrTime": friction + 2,  # FMI 3.0 only
    }


def cpp_layout() -> str:
    """The layout as C++ constants (and the state names the core's messages use)."""
    refs = "".join(f"constexpr unsigned {k} = {v};\n" for k, v in value_references().items())
    names = ", ".join(f'"{n}"' for n in STATE_NAMES)
    return (
        f"{refs}constexpr int kLayoutStates = {len(STATE_NAMES)};\n"
        f"constexpr int kLayoutInputs = {len(INPUT_NAMES)};\n"
        f"static const char* const kStateNames[] = {{{names}}};\n"
    )
