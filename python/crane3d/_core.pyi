"""Type stubs of the C++ module crane3d._core (shapes in the docstrings)."""

from typing import Any, ClassVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

Array = NDArray[np.float64]

class Params:
    """Crane parameters (SI units); Params(**overrides) starts from the lab defaults."""

    m_cart: float  # [kg]
    m_bridge: float  # [kg]
    m_load: float  # [kg]
    rope_length: float  # [m]
    g: float  # [m/s^2]
    c_x: float  # [N s/m]
    c_y: float  # [N s/m]
    fc_x: float  # [N]
    fc_y: float  # [N]
    v_eps: float  # [m/s]
    gain_x: float  # [N]
    gain_y: float  # [N]
    emf_x: float  # [N s/m]
    emf_y: float  # [N s/m]
    inertia_x: float  # [kg]
    inertia_y: float  # [kg]
    rotor_fc_x: float  # [N]
    rotor_fc_y: float  # [N]
    friction: str  # 'none' | 'viscous' | 'coulomb_viscous'
    actuator: bool
    param_names: ClassVar[tuple[str, ...]]
    def __init__(self, **overrides: Any) -> None: ...
    def to_dict(self) -> dict[str, Any]: ...
    @staticmethod
    def from_dict(d: dict[str, Any]) -> Params: ...
    def copy(self) -> Params: ...

class Crane:
    """The model. x: (8,) or (N, 8); u: (2,) or (N, 2)."""

    param_names: ClassVar[tuple[str, ...]]
    def __init__(self, params: Params | None = None, **overrides: Any) -> None: ...
    @property
    def params(self) -> Params: ...
    def rhs(self, x: ArrayLike, u: ArrayLike) -> Array:
        """F(x, u): (8,) or (N, 8)."""
    def jacobian_x(self, x: ArrayLike, u: ArrayLike) -> Array:
        """dF/dx: (8, 8) or (N, 8, 8)."""
    def jacobian_u(self, x: ArrayLike, u: ArrayLike) -> Array:
        """dF/du: (8, 2) or (N, 8, 2)."""
    def jacobian_p(self, x: ArrayLike, u: ArrayLike) -> Array:
        """dF/dp: (8, 16) or (N, 8, 16), columns Crane.param_names."""
    def adjoint_rhs(self, x: ArrayLike, u: ArrayLike, lam: ArrayLike) -> Array:
        """-(dF/dx)^T lam: (8,) or (N, 8)."""
    def linearize(self, x: ArrayLike, u: ArrayLike) -> tuple[Array, Array]:
        """(dF/dx, dF/du)."""
    def payload_position(self, x: ArrayLike) -> Array:
        """(3,) or (N, 3) [m]."""

def sensor_from_state(alpha: ArrayLike) -> Array:
    """(alpha_x, alpha_y) -> (beta_x, beta_y): (2,) or (N, 2)."""

def state_from_sensor(beta: ArrayLike) -> Array:
    """(beta_x, beta_y) -> (alpha_x, alpha_y): (2,) or (N, 2)."""

class SolverOptions:
    method: str
    rtol: float
    atol: float
    atol_state: Array | None
    max_steps: int
    carry_step: bool
    h_init: float
    h_max: float
    checkpoint_steps: int
    param_gradient: bool
    fixed_kernels: bool
    def __init__(self) -> None: ...

class QuadraticCost:
    def __init__(self, Q: ArrayLike, R: ArrayLike, Qf: ArrayLike, x_ref: ArrayLike) -> None: ...
    @property
    def Q(self) -> Array: ...
    @property
    def R(self) -> Array: ...
    @property
    def Qf(self) -> Array: ...
    @property
    def x_ref(self) -> Array: ...

def simulate(
    crane: Crane, x0: Array, t_grid: Array, U: Array, t_eval: Array, options: SolverOptions
) -> tuple[Array, Array, dict[str, int]]: ...
def evaluate_cost(
    crane: Crane, x0: Array, t_grid: Array, U: Array, cost: QuadraticCost, options: SolverOptions
) -> tuple[float, Array, dict[str, int]]: ...
def cost_gradient(
    crane: Crane, x0: Array, t_grid: Array, U: Array, cost: QuadraticCost, options: SolverOptions
) -> tuple[float, Array, Array, Array, Array, dict[str, int], dict[str, int]]: ...
def transfer_scenario(
    N: int = 100, T: float = 5.0
) -> tuple[Params, Array, Array, Array, QuadraticCost, SolverOptions]: ...
