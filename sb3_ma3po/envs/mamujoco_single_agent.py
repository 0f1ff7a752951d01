"""Exact, leaner steps of the gymnasium MuJoCo robots MaMuJoCo wraps (Hopper, Walker2d, HalfCheetah, Ant,
Humanoid, HumanoidStandup, all ``v5``).

Gymnasium's ``*_v5.step`` computes several quantities more than once per step and through numpy's Python
wrappers: Hopper evaluates ``is_healthy`` twice (each concatenating ``state_vector``), Ant ``state_vector``,
``is_healthy`` and the clipped ``contact_forces`` twice each, Humanoid ``mass_center`` twice with
``np.einsum``'s Python layer around ``c_einsum``, and every env goes through ``do_simulation``'s
``np.array(ctrl)`` check, the ``dt`` property, ``np.clip`` / ``np.sum`` / ``np.all`` / ``np.linalg.norm``'s
dispatch and, above it, the ``TimeLimit`` / ``OrderEnforcing`` / ``PassiveEnvChecker`` wrappers
``gymnasium.make`` adds. :func:`fast_single_agent_step` returns a callable that does one such step with the
same result, bit for bit and type for type:

- each quantity is computed once per step, by the same numpy function gymnasium's call ends in, on arrays
  of the same shape and layout (``np.sum(x)`` is ``np.add.reduce(x, None)``, ``np.clip(x, lo, hi)`` is the
  ``clip`` ufunc, ``np.einsum(...)`` is ``c_einsum(...)``, ``np.linalg.norm(v, ord=2)`` of a vector is
  ``sqrt(v.dot(v))``), with the same operand types (a Python ``bool`` where gymnasium has one, a
  ``numpy.bool_`` where it has that), so rewards, terminations and every info value keep their values and
  their types;
- three shortcuts that give the same bits and types: Humanoid's mass centre after a step is the next step's
  mass centre before as long as ``body_mass`` and ``xipos`` hold the same bytes (``c_einsum`` of the same
  inputs); ``np.clip`` of a scalar strictly inside float bounds is the scalar; ``numpy.bool_ * float`` (the
  healthy reward) is the Python product of 1.0 or 0.0 and the weight as ``np.float64`` (numpy's own
  multiplication after its cast) — each falls back to numpy outside those cases;
- the env's parameters (``_ctrl_cost_weight``, ``_healthy_z_range``, ``frame_skip``, ``init_qpos``, the
  ``include_*`` / ``exclude_*`` flags, ...) are read from the env on every step, so any value of any of
  the v5 constructor's arguments is supported, also one changed after construction, and ``model.opt.timestep``
  is read through the model on every step as gymnasium's ``dt`` does;
- views of ``MjData`` / ``MjModel`` fields are cached and rebound whenever the env's ``data`` or ``model`` is
  another object (a copied or unpickled env);
- the wrappers are replayed: the step runs the stock chain until every ``OrderEnforcing`` has seen a reset
  and every ``PassiveEnvChecker`` has done its checks (the first two steps), then only what they still do,
  ``TimeLimit``'s step count and ``truncated``; rl_zoo3's ``PatchedTimeLimit`` (importing ``rl_zoo3``
  puts it in place of gymnasium's ``TimeLimit`` for every env made afterwards, so every zoo run has it)
  is replayed with its own rule (an episode that terminates on its last step is not truncated, and
  ``info["TimeLimit.truncated"]`` says whether the limit ended it).

Anything else keeps gymnasium's own step (:func:`fast_single_agent_step` returns ``None`` and the reason): a
robot without a fast step here (Reacher, Swimmer, Pusher, the pendulums, CoupledHalfCheetah), a subclass of
one (it may override anything), a wrapper other than the three pass-through ones (e.g. ``ClipAction``, or
the ``RenderCollection`` of ``render_mode="rgb_array_list"``), ``render_mode="human"``, a model whose sizes
a step indexes out of range, or a stock method replaced on the instance. An action that is not an ``ndarray``
of the action space's shape goes through gymnasium's own ``step`` (which says what is wrong).
``tests/test_envs.py`` steps the fast path in lockstep with Gymnasium-Robotics' stock env, bit for bit,
through terminations, truncations and resets, with non-default values of every argument.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, ClassVar

import gymnasium
import mujoco
import numpy as np
from gymnasium.envs.mujoco.ant_v5 import AntEnv
from gymnasium.envs.mujoco.half_cheetah_v5 import HalfCheetahEnv
from gymnasium.envs.mujoco.hopper_v5 import HopperEnv
from gymnasium.envs.mujoco.humanoid_v5 import HumanoidEnv
from gymnasium.envs.mujoco.humanoidstandup_v5 import HumanoidStandupEnv
from gymnasium.envs.mujoco.walker2d_v5 import Walker2dEnv
from gymnasium.wrappers import OrderEnforcing, PassiveEnvChecker
from gymnasium.wrappers import common as _gymnasium_wrappers

from sb3_ma3po.envs.mamujoco_obs import _clip

StepResult = tuple[np.ndarray, Any, Any, bool, dict[str, Any]]

_mj_step = mujoco.mj_step
_mj_rne_post_constraint = mujoco.mj_rnePostConstraint
_add_reduce = np.add.reduce  # np.sum(x) is np.add.reduce(x, None) for an ndarray
_logical_and_reduce = np.logical_and.reduce  # np.all(x) and x.all() are np.logical_and.reduce(x, None, bool)
_square = np.square
_sqrt = np.sqrt
_isfinite = np.isfinite
_logical_and = np.logical_and
_concatenate = np.concatenate
_bool, _float64, _INF = np.bool_, np.float64, float("inf")
try:  # what np.einsum calls when optimize=False (its default)
    from numpy._core.multiarray import c_einsum as _c_einsum
except ImportError:  # pragma: no cover - numpy < 2
    from numpy.core.multiarray import c_einsum as _c_einsum  # type: ignore[no-redef]  # numpy < 2's path of it


def _np_clip(values: Any, low: Any, high: Any) -> Any:
    """``np.clip(values, low, high)`` of a float array or scalar: the ``clip`` ufunc it dispatches to."""
    if low is None or high is None:  # np.clip's one-sided cases (minimum, maximum, positive)
        return np.clip(values, low, high)
    return _clip(values, low, high)


def _clip_scalar(value: Any, low: Any, high: Any) -> Any:
    """``np.clip`` of a numpy scalar: ``value`` itself when it lies strictly inside float bounds (which is what
    the ufunc returns then, in ``value``'s type), else the ufunc (bounds, NaN, one-sided or array bounds)."""
    if low.__class__ is float and high.__class__ is float and low < value < high:
        return value
    return _np_clip(value, low, high)


def _bool_times(flag: Any, weight: Any) -> Any:
    """``flag * weight`` where gymnasium multiplies a ``numpy.bool_`` by a weight (``is_healthy * healthy_reward``).

    For a finite float weight it is ``np.float64`` of the Python product of 1.0 or 0.0 and the weight: the same
    IEEE multiplication numpy does after casting the flag to float64, without numpy's ~1 µs of mixed-type scalar
    dispatch. Any other flag or weight (an int, a numpy scalar, an infinity, whose product warns) goes to numpy.
    """
    if flag.__class__ is _bool and weight.__class__ is float and -_INF < weight < _INF:
        return _float64((1.0 if flag else 0.0) * weight)
    return flag * weight


def _flat_view(array: np.ndarray) -> np.ndarray:
    """``array`` as a 1-D view of the same memory (the parts of an observation, concatenated each step)."""
    flat = array.reshape(-1)
    if flat.size and not np.shares_memory(flat, array):
        raise _Unsupported("an MjData field is not contiguous")
    return flat


class _Unsupported(Exception):
    """The env cannot take the fast step (the message says why)."""


class RobotStep:
    """One robot's ``step`` without its wrappers: ``step(action)`` returns what ``env.step(action)`` returns.

    :param env: the robot's gymnasium env, an instance of exactly :attr:`robot` (not a subclass)
    :raises _Unsupported: if the env is of another class, overrides a stock method on the instance, or has
        a model the step cannot index as gymnasium's does
    """

    robot: ClassVar[type]
    # stock methods the fast step stands in for: one replaced on the instance keeps the stock step
    replaces: ClassVar[tuple[str, ...]] = ("step", "do_simulation", "_step_mujoco_simulation", "_get_obs", "_get_rew")

    def __init__(self, env: Any) -> None:
        if type(env) is not self.robot:
            raise _Unsupported(f"{type(env).__name__} is not {self.robot.__name__} itself")
        overridden = sorted(set(self.replaces) & set(vars(env)))
        if overridden:
            raise _Unsupported(f"{', '.join(overridden)} replaced on the env instance")
        self.env: Any = env  # one of the robot classes (each step reads its own parameters)
        self._data: Any = None
        self._model: Any = None
        self._bind()

    def _bind(self) -> None:
        """Cache views of the env's current ``data`` and ``model`` (their memory stays in place)."""
        env = self.env
        data, model = env.data, env.model
        self._data, self._model = data, model
        self._opt = model.opt  # follows model.opt.timestep as gymnasium's dt does
        self._qpos, self._qvel, self._ctrl = data.qpos, data.qvel, data.ctrl
        self._action_shape = (model.nu,)
        self._bind_robot(data, model)

    def _bind_robot(self, data: Any, model: Any) -> None:
        """The robot's own cached views (subclasses)."""

    def __getstate__(self) -> dict[str, Any]:
        # views of MjData do not survive a copy (they would become arrays of their own): rebind on first use
        return {"env": self.env, "_data": None, "_model": None}

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)

    def _simulate(self, action: np.ndarray) -> int:
        """``do_simulation(action, frame_skip)`` past its shape check; returns ``frame_skip``."""
        frame_skip = self.env.frame_skip
        self._ctrl[:] = action
        _mj_step(self._model, self._data, nstep=frame_skip)
        _mj_rne_post_constraint(self._model, self._data)
        return frame_skip

    def _ready(self, action: Any) -> bool:
        """Whether the fast step applies: the env's data is bound and ``action`` is an array of the right shape."""
        env = self.env
        if env.data is not self._data or env.model is not self._model:
            self._bind()
        return action.__class__ is np.ndarray and action.shape == self._action_shape

    def step(self, action: Any) -> StepResult:
        """What the robot env's ``step(action)`` returns (subclasses)."""
        raise NotImplementedError


class _ForwardRobotStep(RobotStep):
    """Hopper, Walker2d and HalfCheetah: planar robots rewarded for ``qpos[0]``'s velocity."""

    skipped_positions = 1

    def _bind_robot(self, data: Any, model: Any) -> None:
        self._qpos_observed = self._qpos[self.skipped_positions :]

    def _move(self, action: np.ndarray) -> tuple[Any, Any, np.ndarray]:
        """The simulation: ``(x_position_after, x_velocity, the observed qpos)``."""
        qpos = self._qpos
        x_position_before = qpos[0]
        frame_skip = self._simulate(action)
        x_position_after = qpos[0]
        x_velocity = (x_position_after - x_position_before) / (self._opt.timestep * frame_skip)
        position = self._qpos_observed if self.env._exclude_current_positions_from_observation else qpos
        return x_position_after, x_velocity, position


class _HoppingRobotStep(_ForwardRobotStep):
    """Hopper and Walker2d: the same step, reward and info around their own ``is_healthy``."""

    def _bind_robot(self, data: Any, model: Any) -> None:
        super()._bind_robot(data, model)
        if model.nq < 3:
            raise _Unsupported(f"{self.robot.__name__[:-3]} with nq={model.nq} (is_healthy unpacks qpos[1:3])")

    def _health(self, env: Any, qpos: np.ndarray) -> tuple[Any, Any]:
        """``(is_healthy, healthy_reward)`` after the simulation, each of gymnasium's type (subclasses)."""
        raise NotImplementedError

    def step(self, action: Any) -> StepResult:
        if not self._ready(action):
            return self.env.step(action)
        env, qpos = self.env, self._qpos
        x_position_after, x_velocity, position = self._move(action)
        observation = _concatenate((position, _clip(self._qvel, -10, 10)))
        is_healthy, healthy_reward = self._health(env, qpos)
        # _get_rew
        forward_reward = env._forward_reward_weight * x_velocity
        ctrl_cost = env._ctrl_cost_weight * _add_reduce(_square(action), None)
        reward = forward_reward + healthy_reward - ctrl_cost
        terminated = not is_healthy and env._terminate_when_unhealthy
        info = {
            "x_position": x_position_after,
            "z_distance_from_origin": qpos[1] - env.init_qpos[1],
            "x_velocity": x_velocity,
            "reward_forward": forward_reward,
            "reward_ctrl": -ctrl_cost,
            "reward_survive": healthy_reward,
        }
        return observation, reward, terminated, False, info


class HopperStep(_HoppingRobotStep):
    """``HopperEnv.step`` with ``is_healthy`` (and its ``state_vector``) once instead of twice."""

    robot = HopperEnv
    replaces = (*RobotStep.replaces, "control_cost", "state_vector")

    def _bind_robot(self, data: Any, model: Any) -> None:
        super()._bind_robot(data, model)
        self._state_tail = (self._qpos[2:], self._qvel)  # state_vector()[2:]

    def _health(self, env: Any, qpos: np.ndarray) -> tuple[bool, float]:
        state = _concatenate(self._state_tail)
        min_state, max_state = env._healthy_state_range
        min_z, max_z = env._healthy_z_range
        min_angle, max_angle = env._healthy_angle_range
        healthy_state = _logical_and_reduce(_logical_and(min_state < state, state < max_state), None, bool)
        healthy_z = min_z < qpos[1] < max_z
        healthy_angle = min_angle < qpos[2] < max_angle
        is_healthy = all((healthy_state, healthy_z, healthy_angle))  # a Python bool, as in gymnasium
        return is_healthy, is_healthy * env._healthy_reward


class Walker2dStep(_HoppingRobotStep):
    """``Walker2dEnv.step`` with ``is_healthy`` once instead of twice."""

    robot = Walker2dEnv
    replaces = (*RobotStep.replaces, "control_cost")

    def _health(self, env: Any, qpos: np.ndarray) -> tuple[Any, Any]:
        min_z, max_z = env._healthy_z_range
        min_angle, max_angle = env._healthy_angle_range
        is_healthy = (min_z < qpos[1] < max_z) and (min_angle < qpos[2] < max_angle)  # numpy.bool_, as in gymnasium
        return is_healthy, _bool_times(is_healthy, env._healthy_reward)


class HalfCheetahStep(_ForwardRobotStep):
    """``HalfCheetahEnv.step`` past gymnasium's wrappers and numpy's dispatch (it computes nothing twice)."""

    robot = HalfCheetahEnv
    replaces = (*RobotStep.replaces, "control_cost")

    def step(self, action: Any) -> StepResult:
        if not self._ready(action):
            return self.env.step(action)
        env = self.env
        x_position_after, x_velocity, position = self._move(action)
        observation = _concatenate((position, self._qvel))
        forward_reward = env._forward_reward_weight * x_velocity
        ctrl_cost = env._ctrl_cost_weight * _add_reduce(_square(action), None)
        reward = forward_reward - ctrl_cost
        info = {
            "x_position": x_position_after,
            "x_velocity": x_velocity,
            "reward_forward": forward_reward,
            "reward_ctrl": -ctrl_cost,
        }
        return observation, reward, False, False, info


class AntStep(RobotStep):
    """``AntEnv.step`` with ``state_vector``, ``is_healthy`` and the clipped ``contact_forces`` once each."""

    robot = AntEnv
    replaces = (*RobotStep.replaces, "control_cost", "state_vector")

    def _bind_robot(self, data: Any, model: Any) -> None:
        if model.nq < 3:
            raise _Unsupported(f"Ant with nq={model.nq} (is_healthy reads state_vector()[2])")
        self._qpos_observed = self._qpos[2:]
        self._qpos_xy = self._qpos[0:2]
        self._cfrc_ext = data.cfrc_ext
        self._main_body_key: Any = self  # no body bound yet (nothing is this object)
        self._main_xy: np.ndarray | None = None

    def _main_body_xy(self, main_body: Any) -> np.ndarray:
        """A view of ``data.body(main_body).xpos[:2]`` (looked up again when ``_main_body`` changes)."""
        if main_body is not self._main_body_key:
            self._main_xy = self._data.body(main_body).xpos[:2]
            self._main_body_key = main_body
        return self._main_xy  # type: ignore[return-value]

    def step(self, action: Any) -> StepResult:
        if not self._ready(action):
            return self.env.step(action)
        env, qpos = self.env, self._qpos
        main_xy = self._main_body_xy(env._main_body)
        x_before, y_before = main_xy[0], main_xy[1]  # xpos[:2].copy(), as scalars
        frame_skip = self._simulate(action)
        dt = self._opt.timestep * frame_skip
        # (xy_after - xy_before) / dt, element by element (the same IEEE operations as the 2-vector's)
        x_velocity = (main_xy[0] - x_before) / dt
        y_velocity = (main_xy[1] - y_before) / dt
        min_force, max_force = env._contact_force_range
        contact_forces = _np_clip(self._cfrc_ext, min_force, max_force)
        position = self._qpos_observed if env._exclude_current_positions_from_observation else qpos
        if env._include_cfrc_ext_in_observation:
            observation = _concatenate((position, self._qvel, contact_forces[1:].reshape(-1)))
        else:
            observation = _concatenate((position, self._qvel))
        state = _concatenate((qpos, self._qvel))  # state_vector()
        min_z, max_z = env._healthy_z_range
        is_healthy = _logical_and_reduce(_isfinite(state), None, bool) and min_z <= state[2] <= max_z
        forward_reward = x_velocity * env._forward_reward_weight
        healthy_reward = _bool_times(is_healthy, env._healthy_reward)
        ctrl_cost = env._ctrl_cost_weight * _add_reduce(_square(action), None)
        contact_cost = env._contact_cost_weight * _add_reduce(_square(contact_forces), None)
        reward = forward_reward + healthy_reward - (ctrl_cost + contact_cost)
        terminated = not is_healthy and env._terminate_when_unhealthy
        xy = self._qpos_xy
        info = {
            "x_position": qpos[0],
            "y_position": qpos[1],
            "distance_from_origin": _sqrt(xy.dot(xy)),  # np.linalg.norm(qpos[0:2], ord=2)
            "x_velocity": x_velocity,
            "y_velocity": y_velocity,
            "reward_forward": forward_reward,
            "reward_ctrl": -ctrl_cost,
            "reward_contact": -contact_cost,
            "reward_survive": healthy_reward,
        }
        return observation, reward, terminated, False, info


class _HumanoidLikeStep(RobotStep):
    """Humanoid and HumanoidStandup: the same observation, of six optional parts."""

    replaces = (*RobotStep.replaces, "control_cost")

    def _bind_robot(self, data: Any, model: Any) -> None:
        if model.nq < 3:
            raise _Unsupported(f"{self.robot.__name__} with nq={model.nq} (its step reads qpos[2])")
        self._position_parts = (self._qpos[2:], self._qpos)  # exclude_current_positions_from_observation or not
        self._optional_parts = tuple(
            _flat_view(part) for part in (data.cinert[1:], data.cvel[1:], data.qfrc_actuator[6:], data.cfrc_ext[1:])
        )
        self._qpos_xy = self._qpos[0:2]
        self._cfrc_ext = data.cfrc_ext
        self._ten_length, self._ten_velocity = data.ten_length, data.ten_velocity
        self._observation_key: tuple | None = None
        self._observation_parts: tuple[np.ndarray, ...] = ()

    def _observation(self) -> np.ndarray:
        """``_get_obs()``: one concatenation of views of the parts the env's flags include."""
        env = self.env
        key = (
            bool(env._exclude_current_positions_from_observation),
            env._include_cinert_in_observation is True,  # gymnasium tests these flags with `is True`
            env._include_cvel_in_observation is True,
            env._include_qfrc_actuator_in_observation is True,
            env._include_cfrc_ext_in_observation is True,
        )
        if key != self._observation_key:
            position = self._position_parts[0] if key[0] else self._position_parts[1]
            optional = tuple(part for part, included in zip(self._optional_parts, key[1:]) if included)
            self._observation_parts = (position, self._qvel, *optional)
            self._observation_key = key
        return _concatenate(self._observation_parts)


class HumanoidStep(_HumanoidLikeStep):
    """``HumanoidEnv.step`` with ``is_healthy`` once and ``mass_center`` once: its value after a step is the next
    step's value before, as long as ``body_mass`` and ``xipos`` hold the same bytes (a reset, ``set_state`` or
    a changed mass recomputes it); its einsum is ``c_einsum``, what ``np.einsum`` calls."""

    robot = HumanoidEnv

    def _bind_robot(self, data: Any, model: Any) -> None:
        super()._bind_robot(data, model)
        self._body_mass, self._xipos = model.body_mass, data.xipos
        self._mass_bytes: bytes | None = None  # body_mass when self._mass was summed
        self._mass: Any = None
        self._center_bytes: bytes | None = None  # xipos when self._center was computed (with self._mass)
        self._center: tuple[Any, Any] = (None, None)

    def _mass_center(self) -> tuple[Any, Any]:
        """``mass_center(model, data)``: ``(num / denom)[0:2]`` element by element, as two numpy scalars."""
        num = _c_einsum("b,bj->j", self._body_mass, self._xipos)
        return num[0] / self._mass, num[1] / self._mass

    def step(self, action: Any) -> StepResult:
        if not self._ready(action):
            return self.env.step(action)
        env, qpos = self.env, self._qpos
        mass_bytes = self._body_mass.tobytes()
        if mass_bytes != self._mass_bytes:
            self._mass = _add_reduce(self._body_mass, None)  # body_mass.sum()
            self._mass_bytes, self._center_bytes = mass_bytes, None
        if self._xipos.tobytes() == self._center_bytes:
            x_before, y_before = self._center  # the last step's value after: the same inputs, bit for bit
        else:
            x_before, y_before = self._mass_center()
        frame_skip = self._simulate(action)
        x_after, y_after = self._center = self._mass_center()
        self._center_bytes = self._xipos.tobytes()
        dt = self._opt.timestep * frame_skip
        x_velocity = (x_after - x_before) / dt  # (xy_after - xy_before) / dt, element by element
        y_velocity = (y_after - y_before) / dt
        observation = self._observation()
        min_z, max_z = env._healthy_z_range
        is_healthy = min_z < qpos[2] < max_z
        forward_reward = env._forward_reward_weight * x_velocity
        healthy_reward = _bool_times(is_healthy, env._healthy_reward)
        ctrl_cost = env._ctrl_cost_weight * _add_reduce(_square(self._ctrl), None)
        min_cost, max_cost = env._contact_cost_range
        contact_cost = _clip_scalar(env._contact_cost_weight * _add_reduce(_square(self._cfrc_ext), None), min_cost, max_cost)
        reward = forward_reward + healthy_reward - (ctrl_cost + contact_cost)
        terminated = not is_healthy and env._terminate_when_unhealthy
        xy = self._qpos_xy
        info = {
            "x_position": qpos[0],
            "y_position": qpos[1],
            "tendon_length": self._ten_length.copy(),
            "tendon_velocity": self._ten_velocity.copy(),
            "distance_from_origin": _sqrt(xy.dot(xy)),  # np.linalg.norm(qpos[0:2], ord=2)
            "x_velocity": x_velocity,
            "y_velocity": y_velocity,
            "reward_survive": healthy_reward,
            "reward_forward": forward_reward,
            "reward_ctrl": -ctrl_cost,
            "reward_contact": -contact_cost,
        }
        return observation, reward, terminated, False, info


class HumanoidStandupStep(_HumanoidLikeStep):
    """``HumanoidStandupEnv.step`` past gymnasium's wrappers and numpy's dispatch."""

    robot = HumanoidStandupEnv

    def step(self, action: Any) -> StepResult:
        if not self._ready(action):
            return self.env.step(action)
        env, qpos = self.env, self._qpos
        self._simulate(action)
        pos_after = qpos[2]
        uph_cost = (pos_after - 0) / self._opt.timestep
        quad_ctrl_cost = env._ctrl_cost_weight * _add_reduce(_square(self._ctrl), None)
        quad_impact_cost = env._impact_cost_weight * _add_reduce(_square(self._cfrc_ext), None)
        min_impact_cost, max_impact_cost = env._impact_cost_range
        quad_impact_cost = _clip_scalar(quad_impact_cost, min_impact_cost, max_impact_cost)
        reward = uph_cost - quad_ctrl_cost - quad_impact_cost + 1
        info = {
            "x_position": qpos[0],
            "y_position": qpos[1],
            "z_distance_from_origin": qpos[2] - env.init_qpos[2],
            "tendon_length": self._ten_length.copy(),
            "tendon_velocity": self._ten_velocity.copy(),
            "reward_linup": uph_cost,
            "reward_quadctrl": -quad_ctrl_cost,
            "reward_impact": -quad_impact_cost,
        }
        return self._observation(), reward, False, False, info


ROBOT_STEPS: dict[type, type[RobotStep]] = {
    step.robot: step for step in (HopperStep, Walker2dStep, HalfCheetahStep, AntStep, HumanoidStep, HumanoidStandupStep)
}


def _stock_time_limit() -> type:
    """Gymnasium's own ``TimeLimit`` class, also after rl_zoo3 has put its subclass in its place."""
    for cls in _gymnasium_wrappers.TimeLimit.__mro__:
        if cls.__name__ == "TimeLimit" and cls.__module__.startswith("gymnasium."):
            return cls
    raise ImportError("gymnasium.wrappers.common.TimeLimit is neither gymnasium's TimeLimit nor a subclass of it")


TimeLimit = _stock_time_limit()


def _is_zoo_time_limit(cls: type) -> bool:
    """Whether ``cls`` is rl_zoo3's ``PatchedTimeLimit`` (``rl_zoo3/gym_patches.py``), replayed by its rule."""
    return cls.__name__ == "PatchedTimeLimit" and cls.__module__ == "rl_zoo3.gym_patches" and cls.__bases__ == (TimeLimit,)


def is_pass_through_wrapper(cls: type) -> bool:
    """Whether a wrapper of this class hands the robot env's step through with only what ``gymnasium.make``'s
    wrappers add (``TimeLimit``, rl_zoo3's ``PatchedTimeLimit``, ``OrderEnforcing``, ``PassiveEnvChecker``)."""
    return cls is TimeLimit or cls is OrderEnforcing or cls is PassiveEnvChecker or _is_zoo_time_limit(cls)


class SingleAgentStep:
    """``env.step`` of a robot under ``gymnasium.make``'s wrappers, by :class:`RobotStep` once the wrappers
    have done their one-off checks; build it with :func:`fast_single_agent_step`.

    :param env: the robot env with its wrappers (only ``TimeLimit`` (gymnasium's or rl_zoo3's),
        ``OrderEnforcing``, ``PassiveEnvChecker``)
    :param robot: the fast step of ``env.unwrapped``
    """

    def __init__(self, env: gymnasium.Env, robot: RobotStep) -> None:
        self.env = env
        self.robot = robot
        wrappers = []
        while isinstance(env, gymnasium.Wrapper):
            wrappers.append(env)
            env = env.env
        # innermost first, each with whether it is rl_zoo3's PatchedTimeLimit (Any: gymnasium types the
        # wrapper's _elapsed_steps as None, its value before the first reset):
        self._time_limits: list[tuple[Any, bool]] = [
            (w, _is_zoo_time_limit(type(w))) for w in reversed(wrappers) if isinstance(w, TimeLimit)
        ]
        self._order_enforcers = [w for w in wrappers if type(w) is OrderEnforcing]
        self._checkers = [w for w in wrappers if type(w) is PassiveEnvChecker]
        self._checked = False

    def _wrappers_checked(self) -> bool:
        """Whether every wrapper has done its one-off work: a reset seen, the first steps' API checks done."""
        if all(w._has_reset for w in self._order_enforcers) and all(
            w.checked_step and w.checked_data_reuse for w in self._checkers
        ):
            self._checked = True  # neither flag is ever cleared
        return self._checked

    def __call__(self, action: Any) -> StepResult:
        """What ``env.step(action)`` returns, bit for bit."""
        if not self._checked and not self._wrappers_checked():
            return self.env.step(action)  # the stock chain: ResetNeeded, or the checker's first two steps
        observation, reward, terminated, truncated, info = self.robot.step(action)
        for limit, zoo_rule in self._time_limits:
            limit._elapsed_steps += 1
            if limit._elapsed_steps >= limit._max_episode_steps:
                if zoo_rule:  # rl_zoo3's PatchedTimeLimit.step
                    episode_truncated = not (truncated or terminated) or info.get("TimeLimit.truncated", False)
                    info["TimeLimit.truncated"] = episode_truncated
                    truncated = truncated or episode_truncated
                else:
                    truncated = True
        return observation, reward, terminated, truncated, info


def fast_single_agent_step(env: gymnasium.Env) -> tuple[Callable[[Any], StepResult] | None, str | None]:
    """The exact fast step of a gymnasium MuJoCo robot env, or ``None`` and why it keeps the stock step.

    :param env: the single-agent env (as ``gymnasium.make`` returns it, or the bare robot env)
    :return: ``(step, None)`` where ``step(action)`` returns what ``env.step(action)`` would, with the same
        effect on the env and its wrappers, or ``(None, reason)``
    """
    inner = env
    while isinstance(inner, gymnasium.Wrapper):
        if not is_pass_through_wrapper(type(inner)):
            return None, f"the single-agent env has the wrapper {type(inner).__name__}"
        inner = inner.env
    robot_step = ROBOT_STEPS.get(type(inner))
    if robot_step is None:
        base = next((cls for cls in ROBOT_STEPS if isinstance(inner, cls)), None)
        if base is not None:
            return None, f"{type(inner).__name__} is a subclass of {base.__name__} (it may override what the step replaces)"
        return None, f"{type(inner).__name__} has no fast step (only {', '.join(c.__name__ for c in ROBOT_STEPS)})"
    if getattr(inner, "render_mode", None) == "human":
        return None, "render_mode='human' (gymnasium's step renders every frame)"
    try:
        robot = robot_step(inner)
    except _Unsupported as error:
        return None, str(error)
    return SingleAgentStep(env, robot), None
