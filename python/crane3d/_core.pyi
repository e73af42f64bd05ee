"""
crane3d C++ core (see the crane3d package for the documented API)
"""
from __future__ import annotations
import collections.abc
import numpy
import numpy.typing
import typing
__all__: list[str] = ['Crane', 'Ekf', 'FrozenParams', 'Mpc', 'Params', 'QuadraticCost', 'SolverOptions', 'Stepper', 'cost_gradient', 'ensemble_cost', 'ensemble_final_jacobian', 'ensemble_simulate', 'evaluate_cost', 'get_num_threads', 'measurement_cost_gradient', 'measurement_residuals', 'sensor_from_state', 'sensor_jacobian', 'set_num_threads', 'simulate', 'state_from_sensor', 'transfer_scenario']
class Params:
    """
    Physical parameters of the crane (SI units). Params(**overrides) starts from the
    laboratory defaults; invalid values raise crane3d.ParameterError (a ValueError) naming
    the field, values of the wrong type a TypeError. friction is 'none', 'viscous' or
    'coulomb_viscous'; actuator=True makes the controls normalised motor signals (see
    docs/model.md). Params.fields() describes every field.
    """
    __hash__: typing.ClassVar[None] = None
    param_names: typing.ClassVar[tuple] = ('m_cart', 'm_bridge', 'm_load', 'rope_length', 'c_x', 'c_y', 'fc_x', 'fc_y', 'gain_x', 'gain_y', 'emf_x', 'emf_y', 'inertia_x', 'inertia_y', 'rotor_fc_x', 'rotor_fc_y')
    @staticmethod
    def fields() -> tuple:
        """
        one dict per field: name, default, unit, symbol, doc, constraint, index (its column in jacobian_p, or None)
        """
    @staticmethod
    def from_dict(d: dict) -> Params:
        """
        Params from a dict such as to_dict() gives
        """
    def __eq__(self, arg0: typing.Any) -> bool:
        ...
    def __getstate__(self) -> dict:
        ...
    def __init__(self, **kwargs) -> None:
        ...
    def __ne__(self, arg0: typing.Any) -> bool:
        ...
    def __repr__(self) -> str:
        ...
    def __setstate__(self, arg0: dict) -> None:
        ...
    def copy(self) -> Params:
        """
        a mutable copy
        """
    def to_dict(self) -> dict:
        """
        all fields as a dict
        """
    @property
    def actuator(self) -> bool:
        """
        controls are normalised motor signals when True (a bool)
        """
    @actuator.setter
    def actuator(self, arg1: bool) -> None:
        ...
    @property
    def c_x(self) -> float:
        """
        viscous friction coefficient, x [N s/m], >= 0
        """
    @c_x.setter
    def c_x(self, arg1: float) -> None:
        ...
    @property
    def c_y(self) -> float:
        """
        viscous friction coefficient, y [N s/m], >= 0
        """
    @c_y.setter
    def c_y(self, arg1: float) -> None:
        ...
    @property
    def emf_x(self) -> float:
        """
        actuator back-EMF damping, x [N s/m], >= 0
        """
    @emf_x.setter
    def emf_x(self, arg1: float) -> None:
        ...
    @property
    def emf_y(self) -> float:
        """
        actuator back-EMF damping, y [N s/m], >= 0
        """
    @emf_y.setter
    def emf_y(self, arg1: float) -> None:
        ...
    @property
    def fc_x(self) -> float:
        """
        Coulomb friction level, x [N], >= 0
        """
    @fc_x.setter
    def fc_x(self, arg1: float) -> None:
        ...
    @property
    def fc_y(self) -> float:
        """
        Coulomb friction level, y [N], >= 0
        """
    @fc_y.setter
    def fc_y(self, arg1: float) -> None:
        ...
    @property
    def friction(self) -> str:
        """
        friction law: 'none', 'viscous' or 'coulomb_viscous'
        """
    @friction.setter
    def friction(self, arg1: str) -> None:
        ...
    @property
    def g(self) -> float:
        """
        gravity [m/s^2], > 0
        """
    @g.setter
    def g(self, arg1: float) -> None:
        ...
    @property
    def gain_x(self) -> float:
        """
        actuator stall force at signal 1, x [N], > 0
        """
    @gain_x.setter
    def gain_x(self, arg1: float) -> None:
        ...
    @property
    def gain_y(self) -> float:
        """
        actuator stall force at signal 1, y [N], > 0
        """
    @gain_y.setter
    def gain_y(self, arg1: float) -> None:
        ...
    @property
    def inertia_x(self) -> float:
        """
        reflected rotor inertia J / r^2, x [kg], >= 0
        """
    @inertia_x.setter
    def inertia_x(self, arg1: float) -> None:
        ...
    @property
    def inertia_y(self) -> float:
        """
        reflected rotor inertia J / r^2, y [kg], >= 0
        """
    @inertia_y.setter
    def inertia_y(self, arg1: float) -> None:
        ...
    @property
    def m_bridge(self) -> float:
        """
        bridge, moves along x [kg], > 0
        """
    @m_bridge.setter
    def m_bridge(self, arg1: float) -> None:
        ...
    @property
    def m_cart(self) -> float:
        """
        cart (trolley), moves along x and y [kg], > 0
        """
    @m_cart.setter
    def m_cart(self, arg1: float) -> None:
        ...
    @property
    def m_load(self) -> float:
        """
        payload [kg], > 0
        """
    @m_load.setter
    def m_load(self, arg1: float) -> None:
        ...
    @property
    def rope_length(self) -> float:
        """
        rope length [m], > 0
        """
    @rope_length.setter
    def rope_length(self, arg1: float) -> None:
        ...
    @property
    def rotor_fc_x(self) -> float:
        """
        rotor Coulomb friction, x [N], >= 0
        """
    @rotor_fc_x.setter
    def rotor_fc_x(self, arg1: float) -> None:
        ...
    @property
    def rotor_fc_y(self) -> float:
        """
        rotor Coulomb friction, y [N], >= 0
        """
    @rotor_fc_y.setter
    def rotor_fc_y(self, arg1: float) -> None:
        ...
    @property
    def v_eps(self) -> float:
        """
        Coulomb smoothing speed of tanh(v / v_eps) [m/s], > 0
        """
    @v_eps.setter
    def v_eps(self, arg1: float) -> None:
        ...
class FrozenParams(Params):
    """
    The parameters of a Crane (Crane.params): a Params whose fields cannot be set, because the
    crane would never see the change. crane.with_params(**changes) makes a changed crane;
    .copy() gives a mutable Params.
    """
    def __reduce__(self) -> tuple[typing.Any, tuple]:
        ...
    @property
    def actuator(self) -> bool:
        """
        controls are normalised motor signals when True (read-only)
        """
    @actuator.setter
    def actuator(self, arg1: bool) -> None:
        ...
    @property
    def c_x(self) -> float:
        """
        viscous friction coefficient, x [N s/m], >= 0 (read-only)
        """
    @c_x.setter
    def c_x(self, arg1: float) -> None:
        ...
    @property
    def c_y(self) -> float:
        """
        viscous friction coefficient, y [N s/m], >= 0 (read-only)
        """
    @c_y.setter
    def c_y(self, arg1: float) -> None:
        ...
    @property
    def emf_x(self) -> float:
        """
        actuator back-EMF damping, x [N s/m], >= 0 (read-only)
        """
    @emf_x.setter
    def emf_x(self, arg1: float) -> None:
        ...
    @property
    def emf_y(self) -> float:
        """
        actuator back-EMF damping, y [N s/m], >= 0 (read-only)
        """
    @emf_y.setter
    def emf_y(self, arg1: float) -> None:
        ...
    @property
    def fc_x(self) -> float:
        """
        Coulomb friction level, x [N], >= 0 (read-only)
        """
    @fc_x.setter
    def fc_x(self, arg1: float) -> None:
        ...
    @property
    def fc_y(self) -> float:
        """
        Coulomb friction level, y [N], >= 0 (read-only)
        """
    @fc_y.setter
    def fc_y(self, arg1: float) -> None:
        ...
    @property
    def friction(self) -> str:
        """
        friction law: 'none', 'viscous' or 'coulomb_viscous' (read-only)
        """
    @friction.setter
    def friction(self, arg1: str) -> None:
        ...
    @property
    def g(self) -> float:
        """
        gravity [m/s^2], > 0 (read-only)
        """
    @g.setter
    def g(self, arg1: float) -> None:
        ...
    @property
    def gain_x(self) -> float:
        """
        actuator stall force at signal 1, x [N], > 0 (read-only)
        """
    @gain_x.setter
    def gain_x(self, arg1: float) -> None:
        ...
    @property
    def gain_y(self) -> float:
        """
        actuator stall force at signal 1, y [N], > 0 (read-only)
        """
    @gain_y.setter
    def gain_y(self, arg1: float) -> None:
        ...
    @property
    def inertia_x(self) -> float:
        """
        reflected rotor inertia J / r^2, x [kg], >= 0 (read-only)
        """
    @inertia_x.setter
    def inertia_x(self, arg1: float) -> None:
        ...
    @property
    def inertia_y(self) -> float:
        """
        reflected rotor inertia J / r^2, y [kg], >= 0 (read-only)
        """
    @inertia_y.setter
    def inertia_y(self, arg1: float) -> None:
        ...
    @property
    def m_bridge(self) -> float:
        """
        bridge, moves along x [kg], > 0 (read-only)
        """
    @m_bridge.setter
    def m_bridge(self, arg1: float) -> None:
        ...
    @property
    def m_cart(self) -> float:
        """
        cart (trolley), moves along x and y [kg], > 0 (read-only)
        """
    @m_cart.setter
    def m_cart(self, arg1: float) -> None:
        ...
    @property
    def m_load(self) -> float:
        """
        payload [kg], > 0 (read-only)
        """
    @m_load.setter
    def m_load(self, arg1: float) -> None:
        ...
    @property
    def rope_length(self) -> float:
        """
        rope length [m], > 0 (read-only)
        """
    @rope_length.setter
    def rope_length(self, arg1: float) -> None:
        ...
    @property
    def rotor_fc_x(self) -> float:
        """
        rotor Coulomb friction, x [N], >= 0 (read-only)
        """
    @rotor_fc_x.setter
    def rotor_fc_x(self, arg1: float) -> None:
        ...
    @property
    def rotor_fc_y(self) -> float:
        """
        rotor Coulomb friction, y [N], >= 0 (read-only)
        """
    @rotor_fc_y.setter
    def rotor_fc_y(self, arg1: float) -> None:
        ...
    @property
    def v_eps(self) -> float:
        """
        Coulomb smoothing speed of tanh(v / v_eps) [m/s], > 0 (read-only)
        """
    @v_eps.setter
    def v_eps(self, arg1: float) -> None:
        ...
class Crane:
    """
    The crane model. Crane(params=None, **overrides). Every evaluation takes one state x (8,)
    with u (2,), or a batch x (N, 8) with u (N, 2) or (2,), and returns the matching shapes.
    Inputs of any real dtype and layout are converted to float64. States outside the model's
    domain raise crane3d.DomainError naming the condition and row. out= (rhs, jacobian_x,
    jacobian_u) writes into a C-contiguous float64 array of the result's shape; if it shares
    memory with x or u the result is computed first and then copied, so it is the same as
    without out=.
    """
    param_names: typing.ClassVar[tuple] = ('m_cart', 'm_bridge', 'm_load', 'rope_length', 'c_x', 'c_y', 'fc_x', 'fc_y', 'gain_x', 'gain_y', 'emf_x', 'emf_y', 'inertia_x', 'inertia_y', 'rotor_fc_x', 'rotor_fc_y')
    def __getstate__(self) -> dict:
        ...
    def __init__(self, params: Params | None = None, **kwargs) -> None:
        ...
    def __repr__(self) -> str:
        ...
    def __setstate__(self, arg0: dict) -> None:
        ...
    def adjoint_rhs(self, x: numpy.typing.ArrayLike, u: numpy.typing.ArrayLike, lam: numpy.typing.ArrayLike) -> numpy.typing.NDArray[numpy.float64]:
        """
        -(dF/dx)^T lam: (8,) or (N, 8); a lam that is not finite, or one so large that the result overflows, is a DomainError (non_finite_costate / non_finite_result)
        """
    def hessian(self, x: numpy.typing.ArrayLike, u: numpy.typing.ArrayLike) -> numpy.typing.NDArray[numpy.float64]:
        """
        second derivatives d2F_i / dz_j dz_k, z = (x, u): (8, 10, 10) or (N, 8, 10, 10); forward-mode AD through the analytic Jacobian, at rest (both rope angles 0) central differences of it
        """
    def jacobian_p(self, x: numpy.typing.ArrayLike, u: numpy.typing.ArrayLike) -> numpy.typing.NDArray[numpy.float64]:
        """
        dF/dp: (8, 16) or (N, 8, 16), columns Crane.param_names
        """
    def jacobian_u(self, x: numpy.typing.ArrayLike, u: numpy.typing.ArrayLike, out: numpy.typing.NDArray[numpy.float64] | None = None) -> numpy.typing.NDArray[numpy.float64]:
        """
        dF/du: (8, 2) or (N, 8, 2)
        """
    def jacobian_x(self, x: numpy.typing.ArrayLike, u: numpy.typing.ArrayLike, out: numpy.typing.NDArray[numpy.float64] | None = None) -> numpy.typing.NDArray[numpy.float64]:
        """
        dF/dx: (8, 8) or (N, 8, 8)
        """
    def linearize(self, x: numpy.typing.ArrayLike, u: numpy.typing.ArrayLike) -> tuple[numpy.typing.NDArray[numpy.float64], numpy.typing.NDArray[numpy.float64]]:
        """
        (A, B) = (dF/dx, dF/du) from one evaluation: the linearisation x' ~ A dx + B du
        """
    def payload_position(self, x: numpy.typing.ArrayLike) -> numpy.typing.NDArray[numpy.float64]:
        """
        payload position in world coordinates [m]: (3,) or (N, 3)
        """
    def rhs(self, x: numpy.typing.ArrayLike, u: numpy.typing.ArrayLike, out: numpy.typing.NDArray[numpy.float64] | None = None) -> numpy.typing.NDArray[numpy.float64]:
        """
        F(x, u): (8,) or (N, 8)
        """
    def step(self, x: numpy.typing.ArrayLike, u: numpy.typing.ArrayLike, dt: typing.SupportsFloat | typing.SupportsIndex, *, sensitivities: bool = False, param_sensitivities: bool = False, method: str = 'dop853', rtol: typing.SupportsFloat | typing.SupportsIndex = 1e-08, atol: typing.SupportsFloat | typing.SupportsIndex = 1e-10, max_steps: typing.SupportsInt | typing.SupportsIndex = 100000) -> typing.Any:
        """
        The discrete-time model x+ = Phi(x, u, dt): u held over dt from x.
        
        x (8,) with u (2,), or a batch x (N, 8) with u (N, 2) or (2,) (rows on several threads,
        the GIL released). Returns x+, or with sensitivities=True the tuple (x+, dx+/dx, dx+/du)
        ((8, 8) and (8, 2), with a leading N for a batch), and with param_sensitivities=True also
        dx+/dp (columns Crane.param_names). The sensitivities are the forward mode of the
        explicit Runge-Kutta method (exact for the computed x+) or, with 'bdf' and 'adams',
        CVODES forward sensitivities under the same error control as x+ (to the tolerance).
        """
    def stepper(self, dt: typing.SupportsFloat | typing.SupportsIndex, *, sensitivities: bool = False, param_sensitivities: bool = False, method: str = 'dop853', rtol: typing.SupportsFloat | typing.SupportsIndex = 1e-08, atol: typing.SupportsFloat | typing.SupportsIndex = 1e-10, max_steps: typing.SupportsInt | typing.SupportsIndex = 100000) -> Stepper:
        """
        Crane.step(x, u, dt, **options) as a callable of (x, u) with dt and the options checked once (the same errors as Crane.step, raised here): for loops that step every few microseconds.
        """
    def with_params(self, **kwargs) -> Crane:
        """
        a new Crane with these parameters changed: crane.with_params(m_load=3.0)
        """
    @property
    def params(self) -> FrozenParams:
        """
        the parameters, read-only (see with_params)
        """
class SolverOptions:
    carry_step: bool
    fixed_kernels: bool
    param_gradient: bool
    def __init__(self) -> None:
        ...
    @property
    def atol(self) -> float:
        ...
    @atol.setter
    def atol(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
    @property
    def atol_state(self) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"] | None:
        ...
    @atol_state.setter
    def atol_state(self, arg0: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[m, 1]"] | None) -> None:
        ...
    @property
    def checkpoint_steps(self) -> int:
        ...
    @checkpoint_steps.setter
    def checkpoint_steps(self, arg0: typing.SupportsInt | typing.SupportsIndex) -> None:
        ...
    @property
    def h_init(self) -> float:
        ...
    @h_init.setter
    def h_init(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
    @property
    def h_max(self) -> float:
        ...
    @h_max.setter
    def h_max(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
    @property
    def horizontal_margin(self) -> float:
        ...
    @horizontal_margin.setter
    def horizontal_margin(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
    @property
    def max_steps(self) -> int:
        ...
    @max_steps.setter
    def max_steps(self, arg0: typing.SupportsInt | typing.SupportsIndex) -> None:
        ...
    @property
    def memory_limit(self) -> float:
        ...
    @memory_limit.setter
    def memory_limit(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
    @property
    def method(self) -> str:
        """
        'bdf', 'adams' (CVODES) or 'dop853', 'dopri5' (explicit Runge-Kutta)
        """
    @method.setter
    def method(self, arg1: str) -> None:
        ...
    @property
    def restart_factor(self) -> float:
        ...
    @restart_factor.setter
    def restart_factor(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
    @property
    def rtol(self) -> float:
        ...
    @rtol.setter
    def rtol(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
    @property
    def stability_bound(self) -> float:
        ...
    @stability_bound.setter
    def stability_bound(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
class QuadraticCost:
    """
    g = (x - r_k)^T Q (x - r_k) + u^T R u, phi = (x - r_f)^T Qf (x - r_f). x_ref: one state
    (8,), one per interval (N, 8) or per interval plus the terminal one (N + 1, 8).
    """
    def __getstate__(self) -> tuple[typing.Annotated[numpy.typing.NDArray[numpy.float64], "[8, 8]"], typing.Annotated[numpy.typing.NDArray[numpy.float64], "[2, 2]"], typing.Annotated[numpy.typing.NDArray[numpy.float64], "[8, 8]"], typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 8]"]]:
        ...
    def __init__(self, Q: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[8, 8]"], R: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[2, 2]"], Qf: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[8, 8]"], x_ref: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[m, 8]"]) -> None:
        ...
    def __setstate__(self, arg0: tuple) -> None:
        ...
    @property
    def Q(self) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[8, 8]"]:
        ...
    @property
    def Qf(self) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[8, 8]"]:
        ...
    @property
    def R(self) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[2, 2]"]:
        ...
    @property
    def x_ref(self) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 8]"]:
        ...
class Stepper:
    """
    Crane.step with dt and the options fixed: stepper(x, u) is crane.step(x, u, dt, **options), bit for bit. Made by Crane.stepper.
    """
    def __call__(self, x: numpy.typing.ArrayLike, u: numpy.typing.ArrayLike) -> typing.Any:
        """
        x+ (or the tuple with the sensitivities) for x (8,) or (N, 8) and u (2,) or (N, 2)
        """
    def __repr__(self) -> str:
        ...
    @property
    def atol(self) -> float:
        ...
    @property
    def dt(self) -> float:
        ...
    @property
    def method(self) -> str:
        ...
    @property
    def param_sensitivities(self) -> bool:
        ...
    @property
    def rtol(self) -> float:
        ...
    @property
    def sensitivities(self) -> bool:
        ...
class Mpc:
    """
    Nonlinear MPC with an EKF (see crane3d.MPC for the documented API)
    """
    def __call__(self, t: typing.SupportsFloat | typing.SupportsIndex, y: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[4, 1]"]) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[2, 1]"]:
        ...
    def __init__(self, crane: Crane, dt: typing.SupportsFloat | typing.SupportsIndex, horizon: typing.SupportsInt | typing.SupportsIndex, target: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[8, 1]"], u_min: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[2, 1]"], u_max: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[2, 1]"], q: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[8, 1]"], r: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[2, 1]"], q_terminal: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[8, 1]"] | None, max_rope_angle: typing.SupportsFloat | typing.SupportsIndex, rope_angle_weight: typing.SupportsFloat | typing.SupportsIndex, max_iterations: typing.SupportsInt | typing.SupportsIndex, max_rollouts: typing.SupportsInt | typing.SupportsIndex, tolerance: typing.SupportsFloat | typing.SupportsIndex, method: str, rtol: typing.SupportsFloat | typing.SupportsIndex, atol: typing.SupportsFloat | typing.SupportsIndex, process_std: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[8, 1]"], measurement_std: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[4, 1]"], initial_std: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[8, 1]"], history_capacity: typing.SupportsInt | typing.SupportsIndex = 12000) -> None:
        ...
    def cost(self, t: typing.SupportsFloat | typing.SupportsIndex, x0: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[8, 1]"], U: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[m, 2]"]) -> float:
        ...
    def history(self) -> dict:
        ...
    def reset(self) -> None:
        ...
    def set_reference(self, x_ref: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[m, 8]"], u_ref: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[m, 2]"]) -> None:
        ...
    def set_target(self, target: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[8, 1]"]) -> None:
        ...
    def solve_from_state(self, t: typing.SupportsFloat | typing.SupportsIndex, x: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[8, 1]"]) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[2, 1]"]:
        ...
    @property
    def calls(self) -> int:
        ...
    @property
    def covariance(self) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[8, 8]"]:
        ...
    @property
    def estimate(self) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[8, 1]"]:
        ...
    @property
    def plan(self) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 2]"]:
        ...
    @property
    def predicted(self) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 8]"]:
        ...
    @property
    def terminal_weight(self) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[8, 8]"]:
        ...
class Ekf:
    """
    Extended Kalman filter (see crane3d.Ekf for the documented API)
    """
    def __init__(self, crane: Crane, dt: typing.SupportsFloat | typing.SupportsIndex, process_std: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[8, 1]"], measurement_std: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[4, 1]"], initial_std: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[8, 1]"], method: str, rtol: typing.SupportsFloat | typing.SupportsIndex, atol: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
    def predict(self, u: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[2, 1]"]) -> None:
        ...
    def reset(self) -> None:
        ...
    def step(self, y: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[4, 1]"], u_prev: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[2, 1]"]) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[8, 1]"]:
        ...
    def update(self, y: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[4, 1]"]) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[8, 1]"]:
        ...
    @property
    def covariance(self) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[8, 8]"]:
        ...
    @property
    def dt(self) -> float:
        ...
    @property
    def initialized(self) -> bool:
        ...
    @property
    def resets(self) -> int:
        ...
    @property
    def state(self) -> typing.Annotated[numpy.typing.NDArray[numpy.float64], "[8, 1]"]:
        ...
def cost_gradient(crane: Crane, x0: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[8, 1]"], t_grid: typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"], U: typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 2]", "flags.c_contiguous"], cost: QuadraticCost, options: SolverOptions) -> tuple[float, typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 2]"], typing.Annotated[numpy.typing.NDArray[numpy.float64], "[8, 1]"], typing.Annotated[numpy.typing.NDArray[numpy.float64], "[16, 1]"], typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 8]"], dict, dict]:
    ...
def ensemble_cost(cranes: collections.abc.Sequence, x0: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[8, 1]"], t_grid: typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"], U: typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 2]", "flags.c_contiguous"], cost: QuadraticCost, options: SolverOptions, gradient: bool) -> tuple[typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"], numpy.typing.NDArray[numpy.float64], typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 8]"], list, int]:
    """
    (J (S,), dJ/dU (S, N, 2), x(t_N) (S, 8), failures, steps): one run per crane on threads; failures[i] is None or (message, flag name, t), with NaN in its rows
    """
def ensemble_final_jacobian(cranes: collections.abc.Sequence, x0: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[8, 1]"], t_grid: typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"], U: typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 2]", "flags.c_contiguous"], options: SolverOptions) -> tuple[typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 8]"], numpy.typing.NDArray[numpy.float64], list, int]:
    """
    (x(t_N) (S, 8), dx(t_N)/dU (S, 8, 2 N) in U's row-major order, failures, steps): chained step() sensitivities per crane on threads (the forward mode of the explicit methods; CVODES forward sensitivities with bdf and adams)
    """
def ensemble_simulate(cranes: collections.abc.Sequence, x0: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[8, 1]"], t_grid: typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"], U: typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 2]", "flags.c_contiguous"], t_eval: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[m, 1]"], options: SolverOptions) -> tuple[numpy.typing.NDArray[numpy.float64], numpy.typing.NDArray[numpy.float64], list]:
    """
    (x (S, N + 1, 8), x at t_eval (S, K, 8), failures): one simulation per crane on threads; failures[i] is None or (message, flag name, t), with NaN in its rows
    """
def evaluate_cost(crane: Crane, x0: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[8, 1]"], t_grid: typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"], U: typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 2]", "flags.c_contiguous"], cost: QuadraticCost, options: SolverOptions) -> tuple[float, typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 8]"], dict]:
    ...
def get_num_threads() -> int:
    """
    threads a large batch is split over (it is split only when each gets enough rows)
    """
def measurement_cost_gradient(crane: Crane, x0: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[8, 1]"], t_grid: typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"], U: typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 2]", "flags.c_contiguous"], t: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[m, 1]"], y: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[m, n]"], outputs: collections.abc.Sequence[str], weights: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[m, 1]"], options: SolverOptions) -> tuple[float, typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 2]"], typing.Annotated[numpy.typing.NDArray[numpy.float64], "[8, 1]"], typing.Annotated[numpy.typing.NDArray[numpy.float64], "[16, 1]"], typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 8]"], dict, dict]:
    """
    (J, dJ/dU, dJ/dx0, dJ/dp, x, forward stats, backward stats) for J = 1/2 |r|^2, by the discrete adjoint
    """
def measurement_residuals(crane: Crane, x0: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[8, 1]"], t_grid: typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"], U: typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 2]", "flags.c_contiguous"], t: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[m, 1]"], y: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[m, n]"], outputs: collections.abc.Sequence[str], weights: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[m, 1]"], options: SolverOptions, jacobian: bool, x0_columns: bool = True, params: collections.abc.Sequence[typing.SupportsInt | typing.SupportsIndex] = []) -> tuple[typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, n]"], typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 8]"], float, typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, n]"], typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, n]"], dict]:
    """
    (r (K, m), x (K, 8), J, dr/dx0 (K m, 8), dr/dp (K m, len(params) or 16), stats): residuals w (h(x(t_k)) - y_k) at the measurement times; params: column indices into Crane.param_names (empty: all)
    """
def sensor_from_state(alpha: numpy.typing.ArrayLike) -> numpy.typing.NDArray[numpy.float64]:
    """
    rope angles (alpha_x, alpha_y) -> encoder angles (beta_x, beta_y), eq. (4)
    """
def sensor_jacobian(alpha: numpy.typing.ArrayLike) -> numpy.typing.NDArray[numpy.float64]:
    """
    d(beta)/d(alpha) of eq. (4) at the rope angles alpha: (2, 2) or (N, 2, 2)
    """
def set_num_threads(n: typing.SupportsInt | typing.SupportsIndex) -> None:
    """
    threads for large batches of the Crane methods: n >= 1, or 0 for the hardware's concurrency (the default)
    """
def simulate(crane: Crane, x0: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[8, 1]"], t_grid: typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"], U: typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 2]", "flags.c_contiguous"], t_eval: typing.Annotated[numpy.typing.ArrayLike, numpy.float64, "[m, 1]"], options: SolverOptions) -> tuple[typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 8]"], typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 8]"], dict]:
    ...
def state_from_sensor(beta: numpy.typing.ArrayLike) -> numpy.typing.NDArray[numpy.float64]:
    """
    encoder angles (beta_x, beta_y) -> rope angles (alpha_x, alpha_y), eq. (4)
    """
def transfer_scenario(N: typing.SupportsInt | typing.SupportsIndex = 100, T: typing.SupportsFloat | typing.SupportsIndex = 5.0) -> tuple[Params, typing.Annotated[numpy.typing.NDArray[numpy.float64], "[8, 1]"], typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 1]"], typing.Annotated[numpy.typing.NDArray[numpy.float64], "[m, 2]"], QuadraticCost, SolverOptions]:
    ...
__version__: str = '0.1.0'
