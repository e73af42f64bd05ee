"""The crane as an FMI 2.0 or 3.0 FMU (Model Exchange and Co-Simulation), for Simulink,
Modelica tools, fmpy and every other FMI host.

    >>> from crane3d.fmu import build_fmu
    >>> build_fmu("crane.fmu", m_load=2.0)          # doctest: +SKIP

The FMU's shared library is compiled here, with the system C++ compiler, from the
header-only core and the FMU's sources in ``src/`` (``fmi2.cpp`` or ``fmi3.cpp`` over the
core both share, ``crane3d_fmu_core.hpp``); the FMI headers are those the ``fmpy``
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
model's domain are ``fmi2Error`` / ``fmi3Error`` with the reason sent to the host's logger.

Modules: layout (the value references and enumerations, the one table the XML and the
C++ take them from), model_description, toolchain (compiler, headers, platforms), build.
"""

from ..names import STATE_NAMES
from .build import _output_path as _output_path  # the CLI checks --out with it
from .build import build_fmu, check_initialisable
from .layout import DEFAULT_TOLERANCE, FMI_VERSIONS, FRICTIONS, MODEL_IDENTIFIER
from .model_description import model_description
from .toolchain import (
    FMUBuildError,
    compiler,
    crane3d_include_dir,
    eigen_include_dir,
    fmi2_platform,
    fmi3_platform,
    fmi_include_dir,
    source_file,
)

__all__ = [
    "FMUBuildError",
    "build_fmu",
    "model_description",
    "STATE_NAMES",
    "FMI_VERSIONS",
    "FRICTIONS",
    "DEFAULT_TOLERANCE",
    "MODEL_IDENTIFIER",
    "check_initialisable",
    "compiler",
    "crane3d_include_dir",
    "eigen_include_dir",
    "fmi_include_dir",
    "fmi2_platform",
    "fmi3_platform",
    "source_file",
]
