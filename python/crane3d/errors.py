"""Exceptions raised by crane3d. Every one carries the data that explains it."""

from __future__ import annotations


class ParameterError(ValueError):
    """A model parameter is invalid. Attributes: ``field``, ``value``."""

    field: str
    value: float


class DomainError(ValueError):
    """A state or control is outside the model's domain.

    Attributes: ``condition`` (e.g. ``"angle_out_of_range"``, ``"rope_horizontal"``,
    ``"degenerate_system"``, ``"non_finite_state"``), ``values`` (the offending numbers,
    meaning per condition, see docs/model.md) and ``row`` (the batch row, or None).
    """

    condition: str
    values: tuple
    row: int | None


class SolverError(RuntimeError):
    """The integrator failed: CVODES (``flag_name`` e.g. ``"CV_TOO_MUCH_WORK"``) or an
    explicit method (e.g. ``"ERK_STEP_TOO_SMALL"``). Attributes: ``flag``, ``flag_name``,
    ``time`` (reached when it stopped), ``solver_message``."""

    flag: int
    flag_name: str
    time: float
    solver_message: str


class IntegrationDomainError(SolverError, DomainError):
    """The state left the model's domain during integration: a SolverError with the
    DomainError's ``condition`` and ``values``, at ``time``."""


class ControllerError(ValueError):
    """A closed-loop controller returned no usable control: not two finite numbers.

    Attributes: ``step`` (sample index k), ``time`` (t_k [s]) and ``value`` (what it
    returned, as given)."""

    def __init__(self, message: str, step: int, time: float, value):
        super().__init__(message)
        self.step = step
        self.time = time
        self.value = value


class ControllerSettingError(ValueError):
    """A controller or estimator setting that cannot work (horizon < 1, dt <= 0,
    u_min > u_max, a non-finite or negative weight). Attributes: ``field``, ``value``."""

    field: str
    value: float


class InvalidMeasurementError(ValueError):
    """A measurement y = (x_M, y_M, beta_x, beta_y) given to a controller is unusable: NaN,
    Inf, or an encoder angle outside |beta| < pi/2. Attributes: ``index``, ``value``."""

    index: int
    value: float
