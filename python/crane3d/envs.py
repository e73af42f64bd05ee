"""Gymnasium environments of the crane: ``crane3d/Transfer-v0``, registered on import.

    >>> import gymnasium as gym
    >>> import crane3d.envs  # registers crane3d/Transfer-v0
    >>> from crane3d.envs import ENV_ID  # "crane3d/Transfer-v0"
    >>> env = gym.make(ENV_ID)
    >>> obs, info = env.reset(seed=0)
    >>> obs.shape
    (10,)
    >>> envs = gym.make_vec(ENV_ID, num_envs=8, vectorization_mode="vector_entry_point")
    >>> envs.observation_space.shape
    (8, 10)

The task: move the cart to a target and leave the payload hanging still there, as a crane
operator does. The plant is the full model, advanced by the C++ discrete-time model
``Crane.step`` with the action held over each sample (``dt``, 20 ms by default). The
vector environment advances all its sub-environments with one batch call of
``Crane.step`` (rows on several threads, the GIL released). Needs the optional
``gymnasium`` (the ``gym`` extra: ``pip install '.[gym]'`` in a checkout).

**Observation** (10,) float32: what the lab crane's encoders give a controller, plus the
goal. [0:4] the measurement y = (x_M, y_M, beta_x, beta_y) [m, m, rad, rad]: the cart
positions and the encoder angles of eq. (4) (``crane3d.sensor_from_state``); [4:8] its
backward difference (y_k - y_{k-1}) / dt [m/s, rad/s], the rates a controller derives
from encoders, since the crane measures no velocity (zero at reset: the crane starts at
rest); [8:10] the target cart position (x_T, y_T) [m]. With
``measurement_noise={"pos": std [m], "angle": std [rad]}`` (the form of
``simulate_run_log``, or by output name x_M, y_M, beta_x, beta_y; the older pair
(position std, angle std) is the same, and deprecated) the measurement carries Gaussian
noise drawn from the environment's ``np_random``, at most 1 m and 0.5 rad. The measurement
saturates at the observation space's bounds (the cart positions at the rails widened by
1 m, the angles at +-pi/2), so that the observation is always inside ``observation_space``
whatever the noise draws; the rates are differences of saturated readings. The true state is in
``info["state"]``.

**Action** (2,) float32 in [-1, 1]: the normalised forces; the crane receives u = u_max a
(u_max = 30 N for force inputs, ``transfer.default_u_max``). Actions outside the box are
clipped; non-finite ones raise ValueError, non-real ones (complex, bool, strings)
TypeError, a wrong shape ValueError.

**Reward** per step, after the step:
    r = -dt (||p - p_T|| + l ||beta|| + w_u ||a||^2)
with p = (x_M, y_M) the cart position and p_T the target [m], l the rope length (so
l ||beta|| is about how far the payload hangs off the rope's foot, in metres too), beta
the encoder angles [rad], w_u = ``effort_weight`` (0.01). Measured on the true state, not
on the noisy measurement. Leaving the rails (the workspace widened by ``rail_margin``)
ends the episode with an extra -``rail_penalty`` (10).

**Termination**: at the target and still, ||p - p_T|| < 1 cm, both |beta| < 0.2 deg, cart
speed < 1 cm/s and rope rates < 0.02 rad/s (``tolerances``), or off the rails, or at the
model's domain edge: a step whose integration leaves the model's domain (the payload
swung up to a horizontal rope) ends the episode with the reward -``domain_penalty`` (100:
more than the worst whole episode at the defaults, 500 steps of at most 0.054 plus the
rail penalty, so that ending an episode there never pays) and ``info["domain_error"]``
its condition (e.g. ``"rope_horizontal"``); a step the integrator cannot finish there
(its step size collapsing, ``SolverError``) ends the episode the same way, with the
solver's flag (e.g. ``"ERK_STEP_TOO_SMALL"``) as ``info["domain_error"]``; the state
stays the last valid one and the observation holds the last reading (rates zero, no new
noise draw).
**Truncation**: at ``time_limit`` (10 s, 500 steps of 20 ms); the environment applies it
itself, and its ``spec.max_episode_steps`` (from ``gymnasium.make``) states it, with no
TimeLimit wrapper added.

**Reset**: start and target cart positions uniform in the workspace ([0, 1] x [0, 0.8] m
by default) from the seed, rope vertical, at rest; ``options={"start": (x, y),
"target": (x, y)}`` fixes them (in the vector environment either one (x, y) for all or
an array (num_envs, 2), one per sub-environment).

**Vector environment**: ``CraneTransferVectorEnv`` (``gymnasium.make_vec(...,
vectorization_mode="vector_entry_point")``), next-step autoreset
(``AutoresetMode.NEXT_STEP``): a sub-environment that terminated or was truncated is
reset by the following ``step``, whose action for it is ignored and whose reward,
terminated and truncated for it are 0, False, False. ``reset(seed=s)`` seeds sub-
environment i with s + i, as ``SyncVectorEnv`` does, so its trajectories are those of
num_envs single environments seeded s, s + 1, ...; a sub-environment that reaches the
model's domain edge terminates alone and autoresets as any other. Its ``info`` carries
SyncVectorEnv's masks: for every key k a boolean array ``info["_k"]`` saying which
sub-environments set it (``domain_error`` only those that failed; the rest all).

**Settings**: real scalars (Python or NumPy; not bools, strings or complex), finite,
``dt`` in [1 us, 1 s], ``time_limit`` >= dt and at most 1e9 samples, ``workspace`` and
``rail_margin`` within a kilometre, ``effort_weight``, ``rail_penalty`` and
``domain_penalty`` at most 1e9: others raise TypeError or ValueError naming the argument,
at construction.
"""

from __future__ import annotations

import dataclasses
import math
import numbers
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from ._args import real_array as _real_array
from ._args import unmasked as _unmasked
from ._core import Crane, sensor_from_state
from .closed_loop import _noise_std
from .errors import DomainError, SolverError
from .planning.settings import default_u_max

__all__ = ["CraneTransferEnv", "CraneTransferVectorEnv", "ENV_ID"]

ENV_ID = "crane3d/Transfer-v0"

_DEFAULT_TOLERANCES = {
    "position": 0.01,  # m
    "sway": math.radians(0.2),  # rad
    "speed": 0.01,  # m/s
    "rope_rate": 0.02,  # rad/s
}


# Settings beyond these mean nothing for a crane and would only overflow the float32
# observation: a sample period at most 1 s (the lab pendulum's period is 1.4 s) and at
# least 1 us, at most 1e9 samples an episode, coordinates within a kilometre, noise that
# does not hide the workspace (1 m) or the swing (0.5 rad).
_DT_RANGE = (1e-6, 1.0)
_MAX_STEPS = 10**9
_MAX_COORD = 1e3
_MAX_NOISE = (1.0, 0.5)
# Weights and penalties beyond this would only overflow the reward (effort_weight = 1e308
# made it -inf): a billion times the distance term is far past any useful shaping.
_MAX_WEIGHT = 1e9


def _real(name: str, v) -> float:
    """v as a float: a Python or NumPy real scalar (a 0-d array too), not a bool."""
    if isinstance(v, np.ndarray) and v.ndim == 0:
        v = v[()]
    if isinstance(v, (bool, np.bool_)) or not isinstance(v, numbers.Real):
        raise TypeError(f"{name} must be a real number, got {v!r}")
    return float(v)


def _setting(name: str, v, lo: float, hi: float = math.inf, lo_open: bool = False) -> float:
    f = _real(name, v)
    if not (math.isfinite(f) and (f > lo if lo_open else f >= lo) and f <= hi):
        bound = f"> {lo:g}" if lo_open else f">= {lo:g}"
        if hi != math.inf:
            bound += f" and <= {hi:g}"
        raise ValueError(f"{name} must be a finite number {bound}, got {v!r}")
    return f


def _seed(v, name: str = "seed"):
    if v is None:
        return None
    if isinstance(v, (bool, np.bool_)) or not isinstance(v, (int, np.integer)):
        raise TypeError(f"{name} must be None or an integer >= 0, got {v!r}")
    if v < 0:
        raise ValueError(f"{name} must be an integer >= 0, got {v!r}")
    return int(v)


class _Task:
    """The settings and the arithmetic both environments share: spaces, reset draws,
    observations, rewards and episode ends (on (n, .) arrays for the vector environment,
    on Python floats for the single one)."""

    def __init__(
        self,
        crane: Crane | None,
        dt: float,
        time_limit: float,
        u_max: float | None,
        workspace,
        measurement_noise,
        effort_weight: float,
        rail_margin: float,
        rail_penalty: float,
        tolerances: dict | None,
        method: str,
        rtol: float,
        atol: float,
        domain_penalty: float = 100.0,
    ):
        self.crane = Crane() if crane is None else crane
        if not isinstance(self.crane, Crane):
            raise TypeError(f"crane must be a crane3d.Crane, got {type(crane).__name__}")
        dt = _setting("dt", dt, *_DT_RANGE)
        time_limit = _setting("time_limit", time_limit, dt)
        self.dt = dt
        self.max_steps = max(1, int(math.floor(time_limit / dt * (1 + 1e-12))))
        if self.max_steps > _MAX_STEPS:
            raise ValueError(
                f"time_limit / dt must be at most {_MAX_STEPS:.0e} samples, got "
                f"time_limit = {time_limit!r}, dt = {dt!r}"
            )
        if u_max is None:
            self.u_max = float(default_u_max(self.crane))
        else:
            self.u_max = _setting("u_max", u_max, 0.0, lo_open=True)
        ws = _real_array("workspace", workspace)
        if (
            ws.shape != (2, 2)
            or not np.all(np.isfinite(ws))
            or np.any(np.abs(ws) > _MAX_COORD)
            or np.any(ws[:, 1] <= ws[:, 0])
        ):
            raise ValueError(
                "workspace must be ((x_min, x_max), (y_min, y_max)) [m] with min < max, "
                f"within +-{_MAX_COORD:g} m, got {workspace!r}"
            )
        self.workspace = ws
        self.noise = _noise_std(measurement_noise, stacklevel=4)  # the environment's caller
        if self.noise is not None:
            for j, name in enumerate(("position", "angle")):
                if self.noise[2 * j : 2 * j + 2].max() > _MAX_NOISE[j]:
                    unit = ("m", "rad")[j]
                    raise ValueError(
                        f"measurement_noise: the {name} std must be at most "
                        f"{_MAX_NOISE[j]:g} {unit}, got {measurement_noise!r}"
                    )
            self.noise_list = self.noise.tolist()
        self.effort_weight = _setting("effort_weight", effort_weight, 0.0, _MAX_WEIGHT)
        rail_margin = _setting("rail_margin", rail_margin, 0.0, _MAX_COORD)
        self.rails = ws + np.array([-rail_margin, rail_margin])
        self.rails_list = self.rails.tolist()
        self.rail_penalty = _setting("rail_penalty", rail_penalty, 0.0, _MAX_WEIGHT)
        self.domain_penalty = _setting("domain_penalty", domain_penalty, 0.0, _MAX_WEIGHT)
        tol = dict(_DEFAULT_TOLERANCES)
        if tolerances is not None and not isinstance(tolerances, dict):
            raise TypeError(f"tolerances must be a dict or None, got {tolerances!r}")
        for k, v in (tolerances or {}).items():
            if k not in tol:
                raise ValueError(f"unknown tolerance {k!r}; known: {', '.join(tol)}")
            tol[k] = _setting(f"tolerance {k!r}", v, 0.0, lo_open=True)
        self.tolerances = tol
        if not isinstance(method, str):
            raise TypeError(f"method must be a string, got {method!r}")
        # named here: the stepper's own refusal of a string would list its overloads
        rtol = _setting("rtol", rtol, 0.0, lo_open=True)
        atol = _setting("atol", atol, 0.0, lo_open=True)
        self.step_options = dict(method=method, rtol=rtol, atol=atol)
        self.rope = self.crane.params.rope_length
        # dt and the options checked here, once (a bad method or tolerance fails now, not
        # in the first step); the stepper takes (x, u) only
        self.step = self.crane.stepper(self.dt, **self.step_options)
        # Tolerances that pass the stepper's checks can still defeat every step (atol =
        # 1e-300: the error test drives the step size to 0 at t = 0). One step from the
        # workspace's centre with a moderate force shows it now, naming the settings,
        # instead of a SolverError out of the first env.step.
        f = 0.5 * min(self.u_max, float(default_u_max(self.crane)))
        try:
            self.step(_start_state(ws.mean(axis=1)), np.array([f, f]))
        except SolverError as e:
            raise ValueError(
                f"method {method!r} with rtol = {rtol!r}, atol = {atol!r} cannot take one "
                f"step of dt = {dt!r} from rest: {e}"
            ) from None
        except DomainError:
            pass  # a crane whose domain ends that soon: every episode says so itself

        # Bounds that hold by construction: the cart within a metre of the rails (an
        # episode ends on leaving them, and a sample moves it far less), the angles
        # below pi/2, the rates the differences of values within those bounds.
        pos_lo, pos_hi = self.rails[:, 0] - 1.0, self.rails[:, 1] + 1.0
        rate = np.concatenate([(pos_hi - pos_lo), [np.pi, np.pi]]) / self.dt
        half_pi = [np.pi / 2] * 2
        lo = np.concatenate([pos_lo, np.negative(half_pi), -rate, ws[:, 0]])
        hi = np.concatenate([pos_hi, half_pi, rate, ws[:, 1]])
        self.observation_space = spaces.Box(
            lo.astype(np.float32), hi.astype(np.float32), dtype=np.float32
        )
        # The measurement saturates at these bounds (Gaussian noise has no bound, nor has
        # a cart that a huge force throws far in one sample); its differences over dt are
        # then within theirs as well.
        self.y_lo, self.y_hi = lo[:4], hi[:4]
        self.y_lo_list, self.y_hi_list = self.y_lo.tolist(), self.y_hi.tolist()
        self.action_space = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)

    def draw_start(self, rng: np.random.Generator, options: dict | None, i: int | None = None):
        """(start (2,), target (2,)): uniform in the workspace, or from options."""
        lo, hi = self.workspace[:, 0], self.workspace[:, 1]
        start = rng.uniform(lo, hi)
        target = rng.uniform(lo, hi)
        options = options or {}
        unknown = set(options) - {"start", "target"}
        if unknown:
            raise ValueError(f"unknown reset options {sorted(unknown)}; known: 'start', 'target'")
        for key in ("start", "target"):
            if key in options:
                v = _real_array(f"reset option {key!r}", options[key])
                if i is not None and v.ndim == 2:
                    v = v[i]
                box = self.workspace if key == "target" else self.rails
                if (
                    v.shape != (2,)
                    or not np.all(np.isfinite(v))
                    or np.any(v < box[:, 0])
                    or np.any(v > box[:, 1])
                ):
                    where = "the workspace" if key == "target" else "the rails"
                    raise ValueError(
                        f"reset option {key!r} must be (x, y) [m] within {where} "
                        f"{box.tolist()}, got {options[key]!r}"
                    )
                if key == "start":
                    start = v
                else:
                    target = v
        return start, target

    # The single environment runs on Python floats (numpy's per-call cost on (1, .)
    # arrays would be most of its step), the vector environment on (n, .) arrays. The
    # two do the same IEEE operations in the same order, so their trajectories agree to
    # the bit (tests/python/test_envs.py holds them to it).
    def measure(self, x: np.ndarray, rngs) -> tuple:
        """(y (n, 4), beta (n, 2)) of states (n, 8): the measurements, with the noise of
        each row's generator, and the noise-free encoder angles."""
        beta = sensor_from_state(x[:, 2:4])
        y = np.concatenate([x[:, :2], beta], axis=1)
        if self.noise is not None:
            y += self.noise * np.stack([r.standard_normal(4) for r in rngs])
        np.clip(y, self.y_lo, self.y_hi, out=y)
        return y, beta

    def measure1(self, x: np.ndarray, rng) -> tuple:
        beta = sensor_from_state(x[2:4]).tolist()  # an array converts faster than a list
        y = [float(x[0]), float(x[1])] + beta
        if self.noise is not None:
            z = rng.standard_normal(4).tolist()
            y = [y[i] + self.noise_list[i] * z[i] for i in range(4)]
        lo, hi = self.y_lo_list, self.y_hi_list
        y = [min(max(y[i], lo[i]), hi[i]) for i in range(4)]
        return y, beta

    def observe(self, y: np.ndarray, y_prev: np.ndarray, target: np.ndarray) -> np.ndarray:
        return np.concatenate([y, (y - y_prev) / self.dt, target], axis=1).astype(np.float32)

    def observe1(self, y: list, y_prev: list, target: list) -> np.ndarray:
        dt = self.dt
        return np.array(y + [(y[i] - y_prev[i]) / dt for i in range(4)] + target, np.float32)

    def force(self, action) -> np.ndarray:
        a = _real_array("actions", action)
        if not np.all(np.isfinite(a)):
            raise ValueError(f"actions must be finite, got {a.tolist()}")
        return np.clip(a, -1.0, 1.0)

    def outcome(self, x, beta, a, target, steps):
        """(reward, terminated, truncated, at_target, distance) of rows x (n, 8) after
        the step, with their encoder angles beta (n, 2)."""
        dist = _distance(x, target)
        sway = np.sqrt(beta[:, 0] * beta[:, 0] + beta[:, 1] * beta[:, 1])
        effort = a[:, 0] * a[:, 0] + a[:, 1] * a[:, 1]
        reward = -self.dt * (dist + self.rope * sway + self.effort_weight * effort)
        tol = self.tolerances
        at_target = (
            (dist < tol["position"])
            & (np.maximum(np.abs(beta[:, 0]), np.abs(beta[:, 1])) < tol["sway"])
            & (np.sqrt(x[:, 4] * x[:, 4] + x[:, 5] * x[:, 5]) < tol["speed"])
            & (np.maximum(np.abs(x[:, 6]), np.abs(x[:, 7])) < tol["rope_rate"])
        )
        off_rails = np.any((x[:, :2] < self.rails[:, 0]) | (x[:, :2] > self.rails[:, 1]), axis=1)
        reward[off_rails] -= self.rail_penalty
        terminated = at_target | off_rails
        truncated = (steps >= self.max_steps) & ~terminated
        return reward, terminated, truncated, at_target, dist

    def outcome1(self, x: list, beta: list, a: list, target: list, steps: int):
        dx, dy = x[0] - target[0], x[1] - target[1]
        dist = math.sqrt(dx * dx + dy * dy)
        sway = math.sqrt(beta[0] * beta[0] + beta[1] * beta[1])
        effort = a[0] * a[0] + a[1] * a[1]
        reward = -self.dt * (dist + self.rope * sway + self.effort_weight * effort)
        tol = self.tolerances
        at_target = (
            dist < tol["position"]
            and max(abs(beta[0]), abs(beta[1])) < tol["sway"]
            and math.sqrt(x[4] * x[4] + x[5] * x[5]) < tol["speed"]
            and max(abs(x[6]), abs(x[7])) < tol["rope_rate"]
        )
        (x_lo, x_hi), (y_lo, y_hi) = self.rails_list
        off_rails = not (x_lo <= x[0] <= x_hi and y_lo <= x[1] <= y_hi)
        if off_rails:
            reward -= self.rail_penalty
        terminated = at_target or off_rails
        truncated = steps >= self.max_steps and not terminated
        return reward, terminated, truncated, at_target, dist


def _distance(x: np.ndarray, target: np.ndarray) -> np.ndarray:
    dx, dy = x[:, 0] - target[:, 0], x[:, 1] - target[:, 1]
    return np.sqrt(dx * dx + dy * dy)


def _start_state(start) -> np.ndarray:
    x = np.zeros(8)
    x[:2] = start
    return x


class _Renderer:
    """An off-screen figure with the crane's 3D drawing (plots.CraneScene), one per
    environment, turned into (H, W, 3) uint8 frames."""

    def __init__(self, task: _Task, size: tuple = (4.0, 4.0), dpi: int = 80):
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure

        from .plots import CraneScene

        self.fig = Figure(figsize=size, dpi=dpi)
        FigureCanvasAgg(self.fig)
        ax = self.fig.add_subplot(1, 1, 1, projection="3d")
        lo = float(task.rails.min())
        hi = float(task.rails.max())
        self.scene = CraneScene(ax, lo, hi, task.rope, "crane3d/Transfer-v0")
        self.crane = task.crane
        self.trail: list = []

    def frame(self, x: np.ndarray, target: np.ndarray, t: float, new_episode: bool) -> np.ndarray:
        if new_episode:
            self.trail = []
        self.trail.append(self.crane.payload_position(x))
        self.scene.set_target(target)
        self.scene.draw(x[0], x[1], np.array(self.trail), f"t = {t:4.2f} s")
        self.fig.canvas.draw()
        return np.asarray(self.fig.canvas.buffer_rgba())[..., :3].copy()


_DOC_ARGS = """
    crane: the plant (a crane3d.Crane; the lab crane by default). dt: sampling period [s].
    time_limit: episode length [s]. u_max: force of a full action (30 N). workspace:
    ((x_min, x_max), (y_min, y_max)) [m] of starts and targets. measurement_noise: None or
    {"pos": std [m], "angle": std [rad]} (the older pair (position std, angle std) warns).
    effort_weight, rail_margin [m], rail_penalty, domain_penalty, tolerances ({"position",
    "sway", "speed", "rope_rate"}): see the module docstring.
    method, rtol, atol: of Crane.step (DOPRI5 at rtol 1e-6 by default). render_mode: None
    or "rgb_array".
"""


class _OwnTimeLimit:
    """The spec of an environment that applies its own time limit (self.task.max_steps):
    gymnasium.make records the spec with max_episode_steps=None, as no TimeLimit wrapper is
    needed, and the spec then states the limit the environment applies."""

    _spec = None

    @property
    def spec(self):
        return self._spec

    @spec.setter
    def spec(self, value):
        self._spec = _with_limit(value, self.task.max_steps)


class CraneTransferEnv(_OwnTimeLimit, gym.Env):
    __doc__ = "Move the cart to a target, the payload still (crane3d/Transfer-v0).\n" + _DOC_ARGS

    metadata = {"render_modes": ["rgb_array"], "render_fps": 25}

    def __init__(
        self,
        crane: Crane | None = None,
        dt: float = 0.02,
        time_limit: float = 10.0,
        u_max: float | None = None,
        workspace=((0.0, 1.0), (0.0, 0.8)),
        measurement_noise=None,
        effort_weight: float = 0.01,
        rail_margin: float = 0.2,
        rail_penalty: float = 10.0,
        tolerances: dict | None = None,
        domain_penalty: float = 100.0,
        # DOPRI5: at rtol 1e-6 on random actions it needs 103 F evaluations per 20 ms
        # step against DOP853's 137, and the environment step is 12% faster; its state
        # error over a 10 s episode stays below 1e-6 m (DOP853's: 1.3e-7), far under any
        # measurement or tolerance here
        method: str = "dopri5",
        rtol: float = 1e-6,
        atol: float = 1e-8,
        render_mode: str | None = None,
    ):
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        self.task = _Task(
            crane,
            dt,
            time_limit,
            u_max,
            workspace,
            measurement_noise,
            effort_weight,
            rail_margin,
            rail_penalty,
            tolerances,
            method,
            rtol,
            atol,
            domain_penalty,
        )
        self.render_mode = render_mode
        self.observation_space = self.task.observation_space
        self.action_space = self.task.action_space
        self._x = None
        self._u = np.zeros(2)  # the force of a step, reused (a list converts slower)
        self._renderer = None

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=_seed(seed))
        start, target = self.task.draw_start(self.np_random, options)
        self._target = target.tolist()
        self._x = _start_state(start)
        self._steps = 0
        self._new_episode = True
        self._y, _ = self.task.measure1(self._x, self.np_random)
        obs = self.task.observe1(self._y, self._y, self._target)
        dx, dy = start[0] - target[0], start[1] - target[1]
        return obs, self._info(math.sqrt(dx * dx + dy * dy), False)

    def step(self, action):
        if self._x is None:
            raise RuntimeError("call reset() before step()")
        _unmasked("action", action)
        a = np.asarray(action)
        if a.dtype.kind not in "iuf":
            raise TypeError(f"action must be real numbers, got {action!r}")
        if a.shape != (2,):
            raise ValueError(f"action must have shape (2,), got {a.shape}")
        a0, a1 = a.astype(np.float64, copy=False).tolist()
        if not (math.isfinite(a0) and math.isfinite(a1)):
            raise ValueError(f"actions must be finite, got {[a0, a1]}")
        a0, a1 = min(max(a0, -1.0), 1.0), min(max(a1, -1.0), 1.0)
        task = self.task
        u_max = task.u_max
        u = self._u
        u[0], u[1] = u_max * a0, u_max * a1
        try:
            self._x = task.step(self._x, u)
        except (DomainError, SolverError) as e:
            # a step the integrator cannot finish (its step size collapsing near the
            # domain's edge: a heavy load on a short rope thrown about) ends the episode
            # as leaving the domain does, instead of raising out of a training loop
            return self._domain_failure(e)
        self._steps += 1
        x = self._x.tolist()
        y, beta = task.measure1(self._x, self.np_random)
        obs = task.observe1(y, self._y, self._target)
        self._y = y
        reward, term, trunc, at_target, dist = task.outcome1(
            x, beta, [a0, a1], self._target, self._steps
        )
        return obs, reward, term, trunc, self._info(dist, at_target)

    def _domain_failure(self, e: DomainError):
        """The step that would leave the model's domain ends the episode: the state stays
        the last valid one, the encoders' last reading is held (rates zero, no new noise
        draw), the reward is -domain_penalty."""
        self._steps += 1
        obs = self.task.observe1(self._y, self._y, self._target)
        x = self._x
        dx, dy = x[0] - self._target[0], x[1] - self._target[1]
        info = self._info(math.sqrt(dx * dx + dy * dy), False)
        info["domain_error"] = _condition(e)
        return obs, -self.task.domain_penalty, True, False, info

    def _info(self, dist: float, at_target: bool) -> dict:
        return {
            "state": self._x.copy(),
            "target": np.array(self._target),
            "distance": dist,
            "at_target": at_target,
        }

    def render(self):
        if self.render_mode is None:
            gym.logger.warn(
                'render_mode is None: make the environment with render_mode="rgb_array"'
            )
            return None
        if self._x is None:
            raise RuntimeError("call reset() before render()")
        if self._renderer is None:
            self._renderer = _Renderer(self.task)
        frame = self._renderer.frame(
            self._x, np.array(self._target), self._steps * self.task.dt, self._new_episode
        )
        self._new_episode = False
        return frame

    def close(self):
        self._renderer = None


class CraneTransferVectorEnv(_OwnTimeLimit, VectorEnv):
    __doc__ = (
        "num_envs crane3d/Transfer-v0 environments advanced by one batch Crane.step call,\n"
        "with next-step autoreset.\n" + _DOC_ARGS
    )

    metadata = {
        "render_modes": ["rgb_array"],
        "render_fps": 25,
        "autoreset_mode": AutoresetMode.NEXT_STEP,
    }

    def __init__(self, num_envs: int = 1, render_mode: str | None = None, **kwargs):
        if (
            isinstance(num_envs, bool)
            or not isinstance(num_envs, (int, np.integer))
            or num_envs < 1
        ):
            raise ValueError(f"num_envs must be an integer >= 1, got {num_envs!r}")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        defaults = dict(
            crane=None,
            dt=0.02,
            time_limit=10.0,
            u_max=None,
            workspace=((0.0, 1.0), (0.0, 0.8)),
            measurement_noise=None,
            effort_weight=0.01,
            rail_margin=0.2,
            rail_penalty=10.0,
            tolerances=None,
            domain_penalty=100.0,
            method="dopri5",  # as the single environment's
            rtol=1e-6,
            atol=1e-8,
        )
        unknown = set(kwargs) - set(defaults)
        if unknown:
            raise TypeError(f"unknown arguments {sorted(unknown)}")
        defaults.update(kwargs)
        self.task = _Task(**defaults)
        self.num_envs = int(num_envs)
        self.render_mode = render_mode
        self.single_observation_space = self.task.observation_space
        self.single_action_space = self.task.action_space
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self._rngs = [seeding.np_random()[0] for _ in range(self.num_envs)]
        self._x = None
        self._renderers = None

    def _reset_rows(self, rows, options=None):
        for i in rows:
            start, self._target[i] = self.task.draw_start(self._rngs[i], options, i)
            self._x[i] = _start_state(start)
        self._steps[rows] = 0
        self._new_episode[rows] = True
        y, _ = self.task.measure(self._x[rows], [self._rngs[i] for i in rows])
        self._y[rows] = y
        return y

    def reset(self, *, seed=None, options: dict[str, Any] | None = None):
        n = self.num_envs
        if seed is not None:
            if isinstance(seed, (list, tuple)):
                if len(seed) != n:
                    raise ValueError(f"seed must be an int or {n} seeds, got {len(seed)}")
                seeds = [_seed(s, f"seed[{i}]") for i, s in enumerate(seed)]
            else:
                s0 = _seed(seed)
                seeds = [s0 + i for i in range(n)]
            super().reset(seed=seeds[0])
            self._rngs = [seeding.np_random(s)[0] for s in seeds]
        self._check_options(options)
        self._x = np.zeros((n, 8))
        self._target = np.zeros((n, 2))
        self._y = np.zeros((n, 4))
        self._steps = np.zeros(n, dtype=np.int64)
        self._new_episode = np.ones(n, dtype=bool)
        self._prev_done = np.zeros(n, dtype=bool)
        rows = np.arange(n)
        y = self._reset_rows(rows, options)
        obs = self.task.observe(y, y, self._target)
        dist = _distance(self._x, self._target)
        return obs, self._info(dist, np.zeros(n, dtype=bool))

    def _check_options(self, options) -> None:
        """A start or target for all: (2,), or one per sub-environment: (num_envs, 2)."""
        for key in ("start", "target"):
            if options and key in options:
                shape = _real_array(f"reset option {key!r}", options[key]).shape
                if shape not in ((2,), (self.num_envs, 2)):
                    raise ValueError(
                        f"reset option {key!r} must have shape (2,) or ({self.num_envs}, 2) "
                        f"(one (x, y) per sub-environment), got {shape}"
                    )

    def _step_rows(self, u, live) -> tuple:
        """(x+, failed rows' conditions): the rows of live one by one, after the batch call
        failed, so that a row that leaves the model's domain ends its own episode only."""
        x_new = self._x.copy()
        failed = {}
        for i in np.flatnonzero(live):
            try:
                x_new[i] = self.task.step(self._x[i], u[i])
            except (DomainError, SolverError) as e:
                failed[int(i)] = _condition(e)
        return x_new, failed

    def step(self, actions):
        if self._x is None:
            raise RuntimeError("call reset() before step()")
        a = self.task.force(actions)
        if a.shape != (self.num_envs, 2):
            raise ValueError(f"actions must have shape ({self.num_envs}, 2), got {a.shape}")
        done = self._prev_done
        live = ~done
        y_prev = self._y.copy()
        u = self.task.u_max * a
        # one C++ call for every sub-environment; those resetting are stepped too (their
        # result is discarded) so that the batch keeps its shape and needs no gather
        try:
            x_new = self.task.step(self._x, u)
            failed = {}
        except (DomainError, SolverError):
            x_new, failed = self._step_rows(u, live)
        if failed:
            bad = np.zeros(self.num_envs, dtype=bool)
            bad[list(failed)] = True
            measured = live & ~bad
        else:
            measured = live
        self._x[measured] = x_new[measured]
        self._steps[live] += 1
        if failed or done.any():
            rows = np.flatnonzero(measured)
            y = self._y.copy()  # a failed row holds its last reading
            beta = np.zeros((self.num_envs, 2))
            if rows.size:
                y[measured], beta[measured] = self.task.measure(
                    self._x[measured], [self._rngs[i] for i in rows]
                )
        else:
            y, beta = self.task.measure(self._x, self._rngs)
        self._y[live] = y[live]
        reward, term, trunc, at_target, dist = self.task.outcome(
            self._x, beta, a, self._target, self._steps
        )
        if failed:
            y_prev[bad] = y[bad]
            reward[bad] = -self.task.domain_penalty
            term[bad] = True
            trunc[bad] = False
            at_target[bad] = False
        if done.any():
            rows = np.flatnonzero(done)
            y[done] = self._reset_rows(rows)
            y_prev[done] = y[done]
            reward[done] = 0.0
            term[done] = False
            trunc[done] = False
            at_target[done] = False
            dist[done] = _distance(self._x[done], self._target[done])
        self._prev_done = term | trunc
        obs = self.task.observe(y, y_prev, self._target)
        info = self._info(dist, at_target)
        if failed:
            info["domain_error"] = np.full(self.num_envs, None, dtype=object)
            for i, condition in failed.items():
                info["domain_error"][i] = condition
            info["_domain_error"] = bad
        return obs, reward, term, trunc, info

    def _info(self, dist, at_target) -> dict:
        # with SyncVectorEnv's masks: every sub-environment gives these keys every step
        n = self.num_envs
        return {
            "state": self._x.copy(),
            "target": self._target.copy(),
            "distance": dist,
            "at_target": at_target,
            "_state": np.ones(n, dtype=bool),
            "_target": np.ones(n, dtype=bool),
            "_distance": np.ones(n, dtype=bool),
            "_at_target": np.ones(n, dtype=bool),
        }

    def render(self):
        if self.render_mode is None:
            gym.logger.warn(
                'render_mode is None: make the environments with render_mode="rgb_array"'
            )
            return None
        if self._x is None:
            raise RuntimeError("call reset() before render()")
        if self._renderers is None:
            self._renderers = [_Renderer(self.task) for _ in range(self.num_envs)]
        frames = tuple(
            r.frame(
                self._x[i], self._target[i], self._steps[i] * self.task.dt, self._new_episode[i]
            )
            for i, r in enumerate(self._renderers)
        )
        self._new_episode[:] = False
        return frames

    def close_extras(self, **kwargs):
        self._renderers = None


def _condition(e: Exception) -> str:
    """The DomainError's condition, else the SolverError's flag (ERK_STEP_TOO_SMALL)."""
    return getattr(e, "condition", None) or getattr(e, "flag_name", None) or type(e).__name__


def _with_limit(spec, max_steps: int):
    if spec is not None and spec.max_episode_steps is None:
        return dataclasses.replace(spec, max_episode_steps=max_steps)
    return spec


def _register() -> None:
    if ENV_ID not in gym.registry:
        gym.register(
            id=ENV_ID,
            entry_point="crane3d.envs:CraneTransferEnv",
            vector_entry_point="crane3d.envs:CraneTransferVectorEnv",
        )


_register()
