"""Env ids and the continuous predator-prey of FACMAC."""

from __future__ import annotations

import collections
import copy
import functools
import warnings

import gymnasium
import mujoco
import numpy as np
import pytest
from gymnasium.envs.mujoco.hopper_v5 import HopperEnv
from gymnasium.envs.registration import parse_env_id
from gymnasium.error import ResetNeeded
from gymnasium.wrappers import OrderEnforcing, PassiveEnvChecker
from gymnasium_robotics import mamujoco_v1
from gymnasium_robotics.envs.multiagent_mujoco.mujoco_multi import MultiAgentMujocoEnv
from gymnasium_robotics.envs.multiagent_mujoco.obsk import Node, get_parts_and_edges

from sb3_ma3po import make_ma_vec_env
from sb3_ma3po.envs import (
    THESIS_ENV_IDS,
    PredatorPreyEnv,
    make_parallel_env,
    parse_mamujoco_id,
    register_env,
    registered_env_ids,
)
from sb3_ma3po.envs.mamujoco_env import MaMuJoCoEnv
from sb3_ma3po.envs.mamujoco_single_agent import TimeLimit as _STOCK_TIME_LIMIT
from sb3_ma3po.envs.mamujoco_single_agent import _bool_times, _clip_scalar, fast_single_agent_step
from sb3_ma3po.envs.testing import MultiAgentTestEnv


# --- ids --------------------------------------------------------------------------------------------
def test_thesis_ids_are_valid_gymnasium_ids():
    for env_id in THESIS_ENV_IDS:
        parse_env_id(env_id)  # raises on malformed ids
    with pytest.raises(Exception, match="Malformed"):
        parse_env_id("MaMuJoCo-Humanoid-9|8")  # why the partition is written 9_8


def test_mamujoco_ids_parse_any_partition():
    assert parse_mamujoco_id("MaMuJoCo-Humanoid-9_8") == ("Humanoid", "9|8")
    assert parse_mamujoco_id("MaMuJoCo-Ant-2x4d") == ("Ant", "2x4d")
    env = make_parallel_env("MaMuJoCo-Ant-2x4d")
    assert len(env.possible_agents) == 2
    assert set(registered_env_ids()) >= set(THESIS_ENV_IDS)


def test_mamujoco_kwargs_pass_through():
    obsk0 = make_parallel_env("MaMuJoCo-Hopper-3x1", agent_obsk=0)
    obsk1 = make_parallel_env("MaMuJoCo-Hopper-3x1")
    assert obsk1.agent_obsk == 1 and obsk0.agent_obsk == 0
    assert obsk0.observation_space("agent_1").shape[0] < obsk1.observation_space("agent_1").shape[0]
    assert make_parallel_env("MaMuJoCo-Hopper-3x1", render_mode="rgb_array").render_mode == "rgb_array"


def test_register_env():
    register_env("TeamTest-v0", MultiAgentTestEnv, overwrite=True)
    assert make_parallel_env("TeamTest-v0", obs_dims=(2, 2, 2)).possible_agents == ["agent_0", "agent_1", "agent_2"]
    with pytest.raises(ValueError, match="already registered"):
        register_env("TeamTest-v0", MultiAgentTestEnv)
    with pytest.raises(ValueError, match="reserved"):
        register_env("MaMuJoCo-Mine-1x1", MultiAgentTestEnv)
    with pytest.raises(ValueError, match="not a valid gymnasium id"):
        register_env("bad|id", MultiAgentTestEnv)


# --- MaMuJoCo: our env against Gymnasium-Robotics' own, in lockstep --------------------------------
def assert_bit_identical(ours, reference, what: str) -> None:
    ours, reference = np.asarray(ours), np.asarray(reference)
    assert ours.dtype == reference.dtype and ours.shape == reference.shape, what
    np.testing.assert_array_equal(ours, reference, err_msg=what)
    assert ours.tobytes() == reference.tobytes(), f"{what}: equal values, different bits (signed zeros or NaN payloads)"


def assert_same_value(ours, reference, what: str) -> None:
    """The same type and the same bits (arrays: dtype, shape and bytes; numpy scalars: bytes; others: ==)."""
    assert type(ours) is type(reference), f"{what}: {type(ours).__name__} instead of {type(reference).__name__}"
    if isinstance(reference, (np.ndarray, np.generic)):
        assert_bit_identical(ours, reference, what)
    else:
        assert ours == reference or (ours != ours and reference != reference), f"{what}: {ours!r} != {reference!r}"


def assert_same_infos(ours: dict, reference: dict) -> None:
    """Every agent's info: the same keys in the same order, each value of the same type with the same bits."""
    assert list(ours) == list(reference)
    for agent in reference:
        assert list(ours[agent]) == list(reference[agent]), f"info keys of {agent}"
        for key, value in reference[agent].items():
            assert_same_value(ours[agent][key], value, f"info[{agent!r}][{key!r}]")


def assert_same_agent_values(ours: dict, reference: dict, what: str) -> None:
    assert list(ours) == list(reference), what
    for agent, value in reference.items():
        assert_same_value(ours[agent], value, f"{what} of {agent}")


def pin_tie_order(reference: MultiAgentMujocoEnv, ours: MultiAgentMujocoEnv) -> None:
    """Give the reference env our env's order of equally named nodes.

    Gymnasium-Robotics' ``get_joints_at_kdist`` sorts a set of nodes by name, so nodes with the same name
    (Pusher's shoulder pan and lift are both called ``"r_wrist_roll_joint"``) come in set order, which
    depends on object ids: two stock Pusher envs disagree about agent 0's observation about half the
    time. Our env observes in its own instance's order, exactly as the stock code does on it; this makes the
    reference use the same order (a no-op wherever names are unique).
    """

    def key(node):
        return node.label, node.qpos_ids, node.qvel_ids, node.act_ids

    for ref_k_dict, our_k_dict in zip(reference.k_dicts, ours.k_dicts):
        for depth, nodes in our_k_dict.items():
            by_key = {key(node): node for node in ref_k_dict[depth]}
            ref_k_dict[depth] = [by_key[key(node)] for node in nodes]


def random_actions(env: MultiAgentMujocoEnv, rng: np.random.Generator) -> dict[str, np.ndarray]:
    return {a: rng.uniform(-1.0, 1.0, env.action_space(a).shape).astype(np.float32) for a in env.agents}


def assert_same_reset(ours: MaMuJoCoEnv, reference: MultiAgentMujocoEnv, seed: int | None, what: str) -> None:
    observations, infos = ours.reset(seed=seed)
    ref_observations, ref_infos = reference.reset(seed=seed)
    for agent in reference.possible_agents:
        assert_bit_identical(observations[agent], ref_observations[agent], f"{what}: observation of {agent}")
    assert_same_infos(infos, ref_infos)
    assert_bit_identical(ours.state(), reference.state(), f"{what}: state()")


def assert_same_step(ours: MaMuJoCoEnv, reference: MultiAgentMujocoEnv, actions: dict, what: str) -> str | None:
    """Step both with ``actions``; everything they return (and ``state()``) must be bit-identical, of the same
    types. Returns how the episode ended ("terminated", "truncated") or ``None``."""
    observations, rewards, terminations, truncations, infos = ours.step(actions)
    ref_observations, ref_rewards, ref_terminations, ref_truncations, ref_infos = reference.step(actions)
    for agent in reference.possible_agents:
        assert_bit_identical(observations[agent], ref_observations[agent], f"{what}: observation of {agent}")
    assert_same_agent_values(rewards, ref_rewards, f"{what}: reward")
    assert_same_agent_values(terminations, ref_terminations, f"{what}: termination")
    assert_same_agent_values(truncations, ref_truncations, f"{what}: truncation")
    assert_same_infos(infos, ref_infos)
    assert_bit_identical(ours.state(), reference.state(), f"{what}: state()")
    assert ours.agents == reference.agents
    if reference.agents:
        return None
    return "terminated" if any(ref_terminations.values()) else "truncated"


def run_lockstep(ours: MaMuJoCoEnv, reference: MultiAgentMujocoEnv, n_steps: int, seed: int = 3) -> collections.Counter:
    """Step both envs with the same seeds and actions through episode ends; everything they return must be
    bit-identical. Returns how many episodes ended by termination and by truncation."""
    assert ours.possible_agents == reference.possible_agents
    for agent in reference.possible_agents:
        assert ours.observation_space(agent) == reference.observation_space(agent)
        assert ours.action_space(agent) == reference.action_space(agent)
    if reference.agent_obsk is not None:
        pin_tie_order(reference, ours)
    rng = np.random.default_rng(seed)
    ends: collections.Counter = collections.Counter()
    for episode_seed in (seed, None):
        assert_same_reset(ours, reference, episode_seed, "reset")
        for t in range(n_steps):
            end = assert_same_step(ours, reference, random_actions(reference, rng), f"step {t}")
            if end is not None:
                ends[end] += 1
                assert_same_reset(ours, reference, None, f"reset after step {t}")
    return ends


# Every scenario and partition Gymnasium-Robotics 1.4 ships (ManySegment* at two sizes each). With random
# actions Hopper, Walker2d, Humanoid and Ant fall over within ~150 steps (terminations); the others never
# terminate and get a 20-step time limit (truncations).
_FALLING = {"Hopper", "Walker2d", "Humanoid", "Ant"}
_SHIPPED = [
    ("Ant", "2x4"), ("Ant", "2x4d"), ("Ant", "4x2"), ("HalfCheetah", "2x3"), ("HalfCheetah", "6x1"), ("Hopper", "3x1"),
    ("Humanoid", "9|8"), ("HumanoidStandup", "9|8"), ("Reacher", "2x1"), ("Pusher", "3p"), ("Swimmer", "2x1"),
    ("Walker2d", "2x3"), ("ManySegmentSwimmer", "3x2"), ("ManySegmentSwimmer", "5x1"), ("ManySegmentAnt", "2x2"),
    ("ManySegmentAnt", "3x1"),
]  # fmt: skip
_UPSTREAM_BROKEN = pytest.mark.xfail(
    raises=IndexError,
    strict=True,
    reason="Gymnasium-Robotics' CoupledHalfCheetah indexes data.ten_J as a dense (ntendon, nv) matrix; MuJoCo 4 "
    "stores it sparse (shape (6,)), so the stock env fails to build. When this passes, it is covered.",
)
# The robots whose single-agent step is sb3_ma3po's exact fast one (ManySegmentAnt is Ant-v5 on another model).
_FAST_STEP = {"Hopper", "Walker2d", "HalfCheetah", "Ant", "Humanoid", "HumanoidStandup", "ManySegmentAnt"}
_LOCKSTEP_CASES = [
    *(pytest.param(s, c, k, id=f"{s}-{c}-obsk{k}") for s, c in _SHIPPED for k in (0, 1, 2)),
    *(
        pytest.param(s, c, None, id=f"{s}-{c}-obskNone")
        for s, c in (("Hopper", "3x1"), ("Ant", "4x2"), ("Reacher", "2x1"), ("Walker2d", "2x3"), ("Humanoid", "9|8"))
    ),
    *(
        pytest.param(s, None, 1, id=f"{s}-single-agent")
        for s in ("Ant", "HalfCheetah", "Hopper", "Humanoid", "HumanoidStandup", "Reacher", "Pusher", "Swimmer", "Walker2d")
    ),
    *(pytest.param("CoupledHalfCheetah", "1p1", k, id=f"CoupledHalfCheetah-1p1-k{k}", marks=_UPSTREAM_BROKEN) for k in (0, 1)),
    pytest.param("CoupledHalfCheetah", None, 1, id="CoupledHalfCheetah-single-agent", marks=_UPSTREAM_BROKEN),
]


@pytest.mark.parametrize("scenario, agent_conf, agent_obsk", _LOCKSTEP_CASES)
def test_mamujoco_lockstep_with_gymnasium_robotics(scenario, agent_conf, agent_obsk):
    """Observations, state(), rewards, ends, infos and spaces equal the stock env's bit for bit, across episode ends."""
    falls = scenario in _FALLING
    kwargs = {} if falls else {"max_episode_steps": 20}
    reference = mamujoco_v1.parallel_env(scenario, agent_conf, agent_obsk=agent_obsk, **kwargs)
    ours = MaMuJoCoEnv(scenario, agent_conf, agent_obsk=agent_obsk, **kwargs)
    if ours.agent_obsk is not None:
        assert ours.observation_builder is not None, ours.observation_fallback_reason
    if scenario in _FAST_STEP:
        assert ours.single_agent_step is not None, ours.single_agent_step_fallback_reason
    else:
        assert ours.single_agent_step is None and "has no fast step" in ours.single_agent_step_fallback_reason
    ends = run_lockstep(ours, reference, n_steps=150 if falls else 45)
    assert ends["terminated" if falls else "truncated"] >= 1, ends


# --- the single-agent robots' exact fast step (sb3_ma3po/envs/mamujoco_single_agent.py) ---------------------
@pytest.fixture(autouse=True)
def _gymnasiums_own_time_limit(monkeypatch):
    """Every test here makes its envs under gymnasium's own ``TimeLimit``, also when a test that imported rl_zoo3
    (which puts its ``PatchedTimeLimit`` in its place for good) ran first in this process."""
    monkeypatch.setattr(gymnasium.wrappers, "TimeLimit", _STOCK_TIME_LIMIT)  # what gymnasium.make wraps envs in


@pytest.mark.parametrize("scenario, agent_conf", [("Hopper", "3x1"), ("Walker2d", "2x3"), ("HalfCheetah", "2x3")])
def test_fast_step_under_rl_zoos_patched_time_limit(monkeypatch, scenario, agent_conf):
    """Importing rl_zoo3 (every zoo run does) makes gymnasium.make wrap envs in its PatchedTimeLimit: the fast step
    keeps working and replays its rule, also for an episode that terminates on its last allowed step (then
    truncated is False and info["TimeLimit.truncated"] False, where gymnasium's TimeLimit says truncated)."""
    from rl_zoo3.gym_patches import PatchedTimeLimit

    monkeypatch.setattr(gymnasium.wrappers, "TimeLimit", PatchedTimeLimit)
    if scenario in _FALLING:  # the first episode's termination step with run_lockstep's seed and actions
        probe = mamujoco_v1.parallel_env(scenario, agent_conf)
        probe.reset(seed=3)
        rng = np.random.default_rng(3)
        limit = 1
        while not any(probe.step(random_actions(probe, rng))[2].values()):
            limit += 1
    else:
        limit = 20
    reference = mamujoco_v1.parallel_env(scenario, agent_conf, max_episode_steps=limit)
    ours = MaMuJoCoEnv(scenario, agent_conf, max_episode_steps=limit)
    assert type(ours.single_agent_env.env) is PatchedTimeLimit and ours._state_from_step
    assert ours.single_agent_step is not None, ours.single_agent_step_fallback_reason
    assert_same_reset(ours, reference, 3, "reset")
    rng = np.random.default_rng(3)
    for t in range(limit - 1):
        assert assert_same_step(ours, reference, random_actions(reference, rng), f"step {t}") is None
    _, _, terminations, truncations, infos = assert_same_step_returning(ours, reference, random_actions(reference, rng))
    assert not ours.agents
    assert all(terminations.values()) == (scenario in _FALLING)
    assert not any(truncations.values()) if scenario in _FALLING else all(truncations.values())
    assert all(info["TimeLimit.truncated"] == (scenario not in _FALLING) for info in infos.values())


# Gymnasium-Robotics maps the single-agent observation onto the agents' categories when it builds the env; that
# mapping fails for the default categories once cinert / cvel / qfrc_actuator / cfrc_ext are left out of the
# single-agent observation, so those cases observe qpos and qvel only.
_QPOS_QVEL = [["qpos", "qvel"], ["qpos"], ["qpos"]]
# Every argument of the six v5 robots at a value other than its default, over two or three cases per robot and
# every agent_obsk; the ints, the np.float32, a one-sided clip range and a body named by string or number also
# check that the fast step's values keep gymnasium's types. (scenario, agent_conf, agent_obsk, how episodes end, kwargs)
_FAST_KWARGS = [
    ("Hopper", "3x1", 0, "terminated", dict(
        forward_reward_weight=2, ctrl_cost_weight=0.5, healthy_reward=3, healthy_state_range=(-5.0, 5.0),
        healthy_z_range=(0.9, 1.5), healthy_angle_range=(-0.3, 0.3), reset_noise_scale=0.1, frame_skip=2)),
    ("Hopper", "3x1", 2, "truncated", dict(
        terminate_when_unhealthy=False, exclude_current_positions_from_observation=False, max_episode_steps=60,
        disable_env_checker=True)),
    ("Hopper", "3x1", None, "terminated", dict(healthy_reward=0.5, ctrl_cost_weight=np.float32(0.01))),
    ("Walker2d", "2x3", 1, "terminated", dict(
        forward_reward_weight=0.5, ctrl_cost_weight=np.float32(0.01), healthy_reward=2, healthy_z_range=(0.9, 1.8),
        healthy_angle_range=(-0.5, 0.5), reset_noise_scale=0.05, frame_skip=3)),
    ("Walker2d", "2x3", None, "truncated", dict(
        terminate_when_unhealthy=False, exclude_current_positions_from_observation=False, max_episode_steps=60)),
    ("HalfCheetah", "6x1", 2, "truncated", dict(
        forward_reward_weight=3.0, ctrl_cost_weight=0.2, reset_noise_scale=0.3, frame_skip=3, max_episode_steps=30)),
    ("HalfCheetah", "2x3", 0, "truncated", dict(exclude_current_positions_from_observation=False, max_episode_steps=30)),
    ("Ant", "4x2", 1, "terminated", dict(
        forward_reward_weight=2, ctrl_cost_weight=0.1, contact_cost_weight=5e-3, healthy_reward=2, main_body="torso",
        healthy_z_range=(0.3, 0.9), contact_force_range=(-0.5, 0.5), reset_noise_scale=0.2)),
    ("Ant", "2x4", 2, "truncated", dict(
        contact_force_range=(-0.5, None), main_body=2, terminate_when_unhealthy=False,
        exclude_current_positions_from_observation=False, max_episode_steps=60)),
    ("Ant", "4x2", 0, "terminated", dict(include_cfrc_ext_in_observation=False, local_categories=_QPOS_QVEL[:1])),
    ("Humanoid", "9|8", 0, "terminated", dict(
        forward_reward_weight=2.0, ctrl_cost_weight=0.2, contact_cost_weight=5e-5, contact_cost_range=(-np.inf, 0.05),
        healthy_reward=3.0, healthy_z_range=(1.1, 1.9), reset_noise_scale=0.05)),
    ("Humanoid", "9|8", 2, "truncated", dict(
        terminate_when_unhealthy=False, exclude_current_positions_from_observation=False,
        include_cinert_in_observation=False, include_cvel_in_observation=False, include_qfrc_actuator_in_observation=False,
        include_cfrc_ext_in_observation=False, local_categories=_QPOS_QVEL, max_episode_steps=40)),
    ("HumanoidStandup", "9|8", 1, "truncated", dict(
        uph_cost_weight=2.0, ctrl_cost_weight=0.2, impact_cost_weight=5e-5, impact_cost_range=(-np.inf, 0.05),
        reset_noise_scale=0.05, max_episode_steps=30)),
    ("HumanoidStandup", "9|8", None, "truncated", dict(
        exclude_current_positions_from_observation=False, include_cinert_in_observation=False,
        include_cvel_in_observation=False, include_qfrc_actuator_in_observation=False,
        include_cfrc_ext_in_observation=False, frame_skip=3, max_episode_steps=30)),
]  # fmt: skip


@pytest.mark.parametrize(
    "scenario, agent_conf, agent_obsk, ending, kwargs",
    [pytest.param(*case, id=f"{case[0]}-{case[1]}-obsk{case[2]}-{i}") for i, case in enumerate(_FAST_KWARGS)],
)
def test_fast_step_lockstep_with_non_default_arguments(scenario, agent_conf, agent_obsk, ending, kwargs):
    """The fast step reads every argument from the env: with any of them changed it still returns gymnasium's
    rewards, ends, infos and observation bit for bit (and type for type)."""
    ours = MaMuJoCoEnv(scenario, agent_conf, agent_obsk=agent_obsk, **kwargs)
    assert ours.single_agent_step is not None, ours.single_agent_step_fallback_reason
    reference = mamujoco_v1.parallel_env(scenario, agent_conf, agent_obsk=agent_obsk, **kwargs)
    ends = run_lockstep(ours, reference, n_steps=70)
    assert ends[ending] >= 1 and sum(ends.values()) == ends[ending], ends


def _change_the_robot(env: MultiAgentMujocoEnv) -> None:
    """What a user may change between steps: a parameter, the time step, a body's mass, the state, the main body."""
    robot = env.single_agent_env.unwrapped
    robot._ctrl_cost_weight = 0.3
    robot._forward_reward_weight = 0.7
    robot.model.opt.timestep *= 0.5
    robot.model.body_mass[2] *= 1.5
    robot.set_state(robot.data.qpos + 0.01, robot.data.qvel - 0.1)
    if hasattr(robot, "_main_body"):
        robot._main_body = 3  # aux_1, a body off the torso's centre
    if hasattr(robot, "_contact_force_range"):
        robot._contact_force_range = (-0.3, 0.2)
    if hasattr(robot, "_include_cvel_in_observation"):
        robot._include_cvel_in_observation = False


@pytest.mark.parametrize("scenario, agent_conf", [("Humanoid", "9|8"), ("Ant", "4x2"), ("Hopper", "3x1")])
def test_fast_step_follows_changes_between_steps(scenario, agent_conf):
    """Parameters are read every step, MjModel's time step through the model, and Humanoid's mass centre (kept
    from one step to the next) is recomputed once its inputs' bytes change: after the change both envs agree."""
    ours, reference = MaMuJoCoEnv(scenario, agent_conf), mamujoco_v1.parallel_env(scenario, agent_conf)
    pin_tie_order(reference, ours)
    rng = np.random.default_rng(0)
    assert_same_reset(ours, reference, 0, "reset")
    for t in range(8):
        assert assert_same_step(ours, reference, random_actions(reference, rng), f"step {t}") is None
    before = ours.step(random_actions(reference, np.random.default_rng(1)))  # what the unchanged robot does
    reference.step(random_actions(reference, np.random.default_rng(1)))
    _change_the_robot(ours)
    _change_the_robot(reference)
    after = assert_same_step_returning(ours, reference, random_actions(reference, np.random.default_rng(1)))
    info_before, info_after = before[4]["agent_0"], after[4]["agent_0"]
    assert info_after["x_velocity"] != info_before["x_velocity"] and info_after["reward_ctrl"] != info_before["reward_ctrl"]
    for t in range(5):
        assert_same_step(ours, reference, random_actions(reference, rng), f"step {t} after the change")


def assert_same_step_returning(ours: MaMuJoCoEnv, reference: MultiAgentMujocoEnv, actions: dict) -> tuple:
    """Like :func:`assert_same_step` (same checks), returning our env's step result."""
    step = ours.step

    def recorded(actions):
        recorded.result = step(actions)
        return recorded.result

    ours.step = recorded
    try:
        assert_same_step(ours, reference, actions, "the changed step")
    finally:
        del ours.step
    return recorded.result


class _OwnHopper(HopperEnv):
    """A subclass: it may override anything, so it keeps gymnasium's step."""


def _own_hopper():
    return _STOCK_TIME_LIMIT(OrderEnforcing(PassiveEnvChecker(_OwnHopper())), max_episode_steps=1000)


def _hopper_without_control_cost():
    env = gymnasium.make("Hopper-v5")
    env.unwrapped.control_cost = lambda action: 0.0  # replaced on the instance: the stock step calls it
    return env


@pytest.mark.parametrize(
    "make_gym_env, reason",
    [
        (_own_hopper, "_OwnHopper is a subclass of HopperEnv"),
        (lambda: gymnasium.wrappers.ClipAction(gymnasium.make("Hopper-v5")), "wrapper ClipAction"),
        (_hopper_without_control_cost, "control_cost replaced on the env instance"),
    ],
)
def test_fast_step_falls_back_to_gymnasiums_step(make_gym_env, reason):
    ours = MaMuJoCoEnv("Hopper", "3x1", gym_env=make_gym_env())
    assert ours.single_agent_step is None and reason in ours.single_agent_step_fallback_reason
    reference = mamujoco_v1.parallel_env("Hopper", "3x1", gym_env=make_gym_env())
    assert run_lockstep(ours, reference, n_steps=100)["terminated"] >= 1
    if make_gym_env is _hopper_without_control_cost:  # the replaced method is what both envs used
        assert ours.step(random_actions(ours, np.random.default_rng(0)))[4]["agent_0"]["reward_ctrl"] == -0.0


def test_fast_step_falls_back_for_human_rendering_and_other_robots():
    human = MaMuJoCoEnv("Hopper", "3x1", render_mode="human")  # no window opens before the first render
    assert human.single_agent_step is None and "render_mode='human'" in human.single_agent_step_fallback_reason
    step, reason = fast_single_agent_step(gymnasium.make("InvertedPendulum-v5"))
    assert step is None and "InvertedPendulumEnv has no fast step" in reason


def test_fast_step_keeps_the_wrappers_checks_and_gymnasiums_handling_of_other_actions():
    """Before a reset it raises OrderEnforcing's ResetNeeded, the first two steps are the PassiveEnvChecker's, an
    action that is not an array of the right shape goes to gymnasium's step, which accepts lists and tuples and
    says what is wrong with a wrong size; TimeLimit truncates as it does."""
    ours, stock = gymnasium.make("Walker2d-v5", max_episode_steps=7), gymnasium.make("Walker2d-v5", max_episode_steps=7)
    step, reason = fast_single_agent_step(ours)
    assert reason is None
    with pytest.raises(ResetNeeded):
        step(np.zeros(6))
    for env in (ours, stock):
        env.reset(seed=0)
    actions = [np.full(6, 0.5), np.zeros(6, np.float32), [0.1, -0.2, 0.3, 0.0, 0.5, -1.0], (0.3,) * 6, np.ones(6)]
    for t, action in enumerate(actions * 2):
        result, expected = step(action), stock.step(action)
        for what, value, reference in zip(("observation", "reward", "terminated", "truncated"), result, expected):
            assert_same_value(value, reference, f"step {t}: {what}")
        assert_same_infos({"": result[4]}, {"": expected[4]})
        assert result[3] == (t == 6)
        if t == 6:
            for env in (ours, stock):
                env.reset()
    for env_step in (step, stock.step):
        with pytest.raises(ValueError, match=r"Action dimension mismatch. Expected \(6,\), found \(5,\)"):
            env_step(np.zeros(5))


def test_fast_step_of_a_copied_env_steps_the_copy():
    """Its cached views of MjData are rebound in a copy (views of the original's memory would step the original)."""
    ours, reference = MaMuJoCoEnv("Humanoid", "9|8"), mamujoco_v1.parallel_env("Humanoid", "9|8")
    rng = np.random.default_rng(0)
    assert_same_reset(ours, reference, 1, "reset")
    for t in range(3):
        assert_same_step(ours, reference, random_actions(reference, rng), f"step {t}")
    ours_copy, reference_copy = copy.deepcopy(ours), copy.deepcopy(reference)
    for t in range(10):
        assert_same_step(ours_copy, reference_copy, random_actions(reference, rng), f"copy's step {t}")
    for t in range(3):  # the originals did not move meanwhile, and go on alike
        assert_same_step(ours, reference, random_actions(reference, rng), f"original's step {t}")


def _result_and_warnings(compute):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        result = compute()
    return result, [w.category for w in caught]


@pytest.mark.parametrize("flag", [np.True_, np.False_, True, False])
@pytest.mark.parametrize("weight", [5.0, -2.0, 0.0, -0.0, np.inf, -np.inf, np.nan, 3, np.float32(1.5), np.float64(2.0)])
def test_fast_steps_healthy_reward_product_is_numpys(flag, weight):
    """``numpy.bool_ * float`` as a Python product: numpy's result, type and warnings, for any flag and weight."""
    ours, our_warnings = _result_and_warnings(lambda: _bool_times(flag, weight))
    expected, expected_warnings = _result_and_warnings(lambda: flag * weight)
    assert_same_value(ours, expected, f"{flag!r} * {weight!r}")
    assert our_warnings == expected_warnings


@pytest.mark.parametrize("value", [-1.0, 0.0, -0.0, 0.05, 10.0, 11.0, np.nan, np.inf, -np.inf])
@pytest.mark.parametrize("low, high", [(-np.inf, 10.0), (0.0, 10.0), (-1, 10), (None, 10.0), (0.0, None)])
def test_fast_steps_scalar_clip_is_numpys(value, low, high):
    """The clip of the contact / impact cost: ``np.clip``'s result and type (a float32 cost too)."""
    for scalar in (np.float64(value), np.float32(value)):
        ours, our_warnings = _result_and_warnings(lambda s=scalar: _clip_scalar(s, low, high))
        expected, expected_warnings = _result_and_warnings(lambda s=scalar: np.clip(s, low, high))
        assert_same_value(ours, expected, f"clip({scalar!r}, {low!r}, {high!r})")
        assert our_warnings == expected_warnings


# --- step_padded: what make_ma_vec_env's copies call ---------------------------------------------------------
class _HalvedActionsHopper(MaMuJoCoEnv):
    """A subclass with its own action map: step_padded must go through it (as step does)."""

    def map_local_actions_to_global_action(self, actions):
        return 0.5 * super().map_local_actions_to_global_action(actions)


@pytest.mark.parametrize(
    "env_class, scenario, agent_conf",
    [
        (MaMuJoCoEnv, "Hopper", "3x1"),
        (MaMuJoCoEnv, "Humanoid", "9|8"),
        (MaMuJoCoEnv, "Ant", "2x4d"),
        (_HalvedActionsHopper, "Hopper", "3x1"),
    ],
)
def test_step_padded_is_step_with_rows(env_class, scenario, agent_conf):
    """step_padded takes the global action from padded rows and gathers the observations into rows, zero-padded:
    the same step as step with the rows' actions, bit for bit (a subclass's overrides included)."""
    by_rows, by_dicts = env_class(scenario, agent_conf), env_class(scenario, agent_conf)
    agents = by_rows.possible_agents
    act_sizes = [by_rows.action_space(a).shape[0] for a in agents]
    obs_sizes = [by_rows.observation_space(a).shape[0] for a in agents]
    rng = np.random.default_rng(0)
    by_rows.reset(seed=0)
    by_dicts.reset(seed=0)
    ends = 0
    for t in range(80):
        action_rows = rng.uniform(-1.0, 1.0, (len(agents), max(act_sizes) + 1)).astype(np.float32)
        for k, n in enumerate(act_sizes):
            action_rows[k, n:] = 7.0  # padding, which must not reach the env
        observation_rows = np.full((len(agents), max(obs_sizes) + 2), np.nan)  # float64: compared bit for bit
        result = by_rows.step_padded(action_rows, observation_rows)
        observations, *expected = by_dicts.step({a: action_rows[k, :n] for k, (a, n) in enumerate(zip(agents, act_sizes))})
        for k, (agent, m) in enumerate(zip(agents, obs_sizes)):
            assert_bit_identical(observation_rows[k, :m], observations[agent], f"step {t}: row of {agent}")
            assert not observation_rows[k, m:].any()
        for what, ours, reference in zip(("reward", "termination", "truncation"), result, expected):
            assert_same_agent_values(ours, reference, f"step {t}: {what}")
        assert_same_infos(result[3], expected[3])
        assert_bit_identical(by_rows.state(), by_dicts.state(), f"step {t}: state()")
        if not by_dicts.agents:
            assert not by_rows.agents
            ends += 1
            by_rows.reset()
            by_dicts.reset()
    if env_class is MaMuJoCoEnv and scenario != "Ant":  # (Ant rarely falls in 80 steps, a halved Hopper neither)
        assert ends >= 1


_ROBOT_IDS = [
    "MaMuJoCo-Hopper-3x1", "MaMuJoCo-Walker2d-2x3", "MaMuJoCo-HalfCheetah-2x3", "MaMuJoCo-Ant-4x2",
    "MaMuJoCo-Humanoid-9_8", "MaMuJoCo-HumanoidStandup-9_8",
]  # fmt: skip


@pytest.mark.parametrize("env_id", _ROBOT_IDS)
def test_make_ma_vec_env_is_the_stock_env_in_float32_rows(env_id):
    """make_ma_vec_env against Gymnasium-Robotics' own env, bit for bit: each row is the stock agent's observation
    cast to float32 and zero-padded, its reward the stock reward in float32, its info the stock info (plus ours),
    the states the stock state() in float32, also at and after episode ends."""
    scenario, agent_conf = parse_mamujoco_id(env_id)
    limit = {"max_episode_steps": 50}  # the robots that fall (Hopper, Walker2d, Humanoid) mostly terminate before
    n_envs, seed = 2, 5
    vec_env = make_ma_vec_env(env_id, n_envs=n_envs, seed=seed, **limit)
    refs = [mamujoco_v1.parallel_env(scenario, agent_conf, **limit) for _ in range(n_envs)]
    for ref, env in zip(refs, vec_env._vec.envs):
        pin_tie_order(ref, env)
    names, n, obs_dim = vec_env.agent_names, vec_env.n_agents, vec_env.padding.obs_dim
    act_dims = vec_env.padding.act_dims

    def rows_of(observations):
        rows = np.zeros((n, obs_dim), dtype=np.float32)
        for k, agent in enumerate(names):
            rows[k, : observations[agent].shape[0]] = observations[agent]
        return rows

    obs = vec_env.reset()
    ref_obs = [ref.reset(seed=seed + c)[0] for c, ref in enumerate(refs)]
    rng = np.random.default_rng(0)
    kinds: collections.Counter = collections.Counter()  # episode ends by truncation (True) and termination (False)
    for t in range(120):
        for c, ref in enumerate(refs):
            assert_bit_identical(obs[c * n : (c + 1) * n], rows_of(ref_obs[c]), f"step {t}: rows of copy {c}")
            assert_bit_identical(vec_env.states[c], ref.state().astype(np.float32), f"step {t}: state of copy {c}")
        actions = rng.uniform(-1.0, 1.0, (vec_env.num_envs, vec_env.action_space.shape[0])).astype(np.float32)
        obs, rewards, dones, infos = vec_env.step(actions)
        for c, ref in enumerate(refs):
            ref_obs[c], ref_rewards, ref_terms, ref_truncs, ref_infos = ref.step(
                {a: actions[c * n + k, : act_dims[k]] for k, a in enumerate(names)}
            )
            for k, agent in enumerate(names):
                row = c * n + k
                assert_bit_identical(rewards[row], np.float32(ref_rewards[agent]), f"step {t}: reward of row {row}")
                assert dones[row] == (not ref.agents)
                for key, value in ref_infos[agent].items():
                    assert_same_value(infos[row][key], value, f"step {t}: info[{key!r}] of row {row}")
            if not ref.agents:
                terminal = rows_of(ref_obs[c])
                for k, agent in enumerate(names):
                    info = infos[c * n + k]
                    assert_bit_identical(info["terminal_observation"], terminal[k], f"step {t}: terminal row {k}")
                    assert_bit_identical(info["terminal_state"], ref.state().astype(np.float32), "terminal state")
                    assert info["TimeLimit.truncated"] == (ref_truncs[agent] and not ref_terms[agent])
                ref_obs[c] = ref.reset()[0]
                kinds[ref_truncs[names[0]] and not ref_terms[names[0]]] += 1
    assert sum(kinds.values()) >= 2 and kinds[scenario not in _FALLING] >= 1, kinds  # terminations where robots fall


_CUSTOM_CATEGORIES = [
    # body categories at depth > 0 (deduplicated across depths), reordered categories, globals reordered
    ("Humanoid", "9|8", 1, [["cfrc_ext", "qpos"], ["cinert", "qvel", "cfrc_ext"]], ("qvel", "qpos")),
    # (Ant's cvel/cinert are not in its observation_structure, so the stock env cannot be built with them)
    ("Ant", "4x2", 2, [["qpos", "qvel", "cfrc_ext"], ["qpos", "cfrc_ext"], ["qvel"]], ("qvel", "cfrc_ext", "qpos")),
    ("Hopper", "3x1", 1, [["qvel", "qfrc_actuator", "qpos"], ["qvel"]], ("qvel",)),
    ("ManySegmentAnt", "2x2", 1, [["cfrc_ext", "qpos"], ["cfrc_ext", "qvel"]], ("qpos",)),
    ("Walker2d", "2x3", 0, [["qpos", "qvel", "qfrc_actuator"]], ()),
]


@pytest.mark.parametrize("scenario, agent_conf, agent_obsk, local_categories, global_categories", _CUSTOM_CATEGORIES)
def test_mamujoco_custom_categories_lockstep(scenario, agent_conf, agent_obsk, local_categories, global_categories):
    kwargs = dict(agent_obsk=agent_obsk, local_categories=local_categories, global_categories=global_categories)
    kwargs["max_episode_steps"] = 20
    ours = MaMuJoCoEnv(scenario, agent_conf, **kwargs)
    assert ours.observation_builder is not None and not ours.observation_builder.opaque_pieces
    assert sum(run_lockstep(ours, mamujoco_v1.parallel_env(scenario, agent_conf, **kwargs), n_steps=45).values()) >= 2


def _humanoid_with_a_torso_global():
    """Humanoid 9|8 with one more global node that has a body: global categories then read that body's rows."""
    parts, edges, globals_ = get_parts_and_edges("Humanoid", "9|8")
    return {"partition": parts, "edges": edges, "globals": [*globals_, Node("torso", None, None, None, bodies=(1,))]}


def test_mamujoco_global_body_rows_of_a_custom_factorization():
    """Global categories other than qpos/qvel read the rows of the global nodes' bodies (unclipped here).

    (Only fields of the single-agent env's ``observation_structure`` work: the stock env maps its
    observations on an index structure of those when it is built.)
    """
    factorization = _humanoid_with_a_torso_global()
    kwargs = dict(agent_factorization=factorization, global_categories=("cinert", "cvel", "cfrc_ext"), max_episode_steps=20)
    ours = MaMuJoCoEnv("Humanoid", "9|8", **kwargs)
    assert ours.observation_builder is not None and not ours.observation_builder.opaque_pieces
    assert ours.observation_space("agent_0").shape == (242 - 5 - 6 + 10 + 6 + 6,)  # root's qpos, qvel -> torso's rows
    assert sum(run_lockstep(ours, mamujoco_v1.parallel_env("Humanoid", "9|8", **kwargs), n_steps=45).values()) >= 2


def _hopper_with_a_tricky_global():
    """Hopper 3x1 with a global velocity piece that looks like a clip on the probes and is not one."""
    parts, edges, globals_ = get_parts_and_edges("Hopper", "3x1")
    tricky = Node(
        "tricky",
        None,
        None,
        None,
        extra_obs={
            "qpos": lambda data: np.array([]),
            "qvel": lambda data: np.where(np.abs(data.qvel[:3]) > 1.0, 0.0, data.qvel[:3]),
        },
    )
    return {"partition": parts, "edges": edges, "globals": [*globals_, tricky]}


def test_mamujoco_pieces_that_are_not_gathers_are_computed_every_step():
    """A piece reading like ``clip(x, 0, 0)`` on the infinity probes but not on random data is called each
    step instead (and the observations stay exact); Reacher's sin/cos are computed the same way."""
    factorization = _hopper_with_a_tricky_global()
    ours = MaMuJoCoEnv("Hopper", "3x1", agent_factorization=factorization)
    assert ours.observation_builder.opaque_pieces == ["global tricky.qvel"]
    assert run_lockstep(ours, mamujoco_v1.parallel_env("Hopper", "3x1", agent_factorization=factorization), n_steps=100)
    reacher = MaMuJoCoEnv("Reacher", "2x1")
    assert {label.split(" ")[0] for label in reacher.observation_builder.opaque_pieces} == {
        "joint0.qpos",
        "joint1.qpos",
        "joint1.fingertip_dist",
    }


@pytest.mark.parametrize(
    "scenario, agent_conf, clipped",
    [("Hopper", "3x1", [("qvel", -10.0, 10.0)]), ("Ant", "4x2", [("cfrc_ext", -1.0, 1.0)]), ("Humanoid", "9|8", [])],
)
def test_mamujoco_thesis_envs_are_pure_gathers(scenario, agent_conf, clipped):
    """No piece of the thesis' envs is called per step: one concatenation, the clips Gymnasium-Robotics applies
    (Hopper's velocities to ±10, Ant's contact forces to ±1, one ufunc call each), one take."""
    builder = MaMuJoCoEnv(scenario, agent_conf).observation_builder
    assert builder.opaque_pieces == [] and builder.clipped_fields == clipped


def test_mamujoco_observations_follow_the_data():
    """Observations read the data as it is (cached views of MjData, no stale copy), like build_obs."""
    ours = MaMuJoCoEnv("Ant", "4x2")
    first, _ = ours.reset(seed=0)
    mujoco_env = ours.single_agent_env.unwrapped
    mujoco_env.set_state(mujoco_env.init_qpos + 0.3, mujoco_env.init_qvel - 2.0)
    mujoco.mj_rnePostConstraint(mujoco_env.model, mujoco_env.data)
    observations = ours._get_obs()
    for agent, reference in MultiAgentMujocoEnv._get_obs(ours).items():  # Gymnasium-Robotics' build_obs
        assert_bit_identical(observations[agent], reference, agent)
        assert not np.array_equal(observations[agent], first[agent])


def test_mamujoco_copies_observe_their_own_data():
    ours = MaMuJoCoEnv("Hopper", "3x1")
    ours.reset(seed=0)
    copied = copy.deepcopy(ours)
    for _ in range(5):
        observations = copied.step({a: np.ones(1, np.float32) for a in copied.possible_agents})[0]
    for agent, reference in MultiAgentMujocoEnv._get_obs(copied).items():
        assert_bit_identical(observations[agent], reference, agent)
    for agent, reference in MultiAgentMujocoEnv._get_obs(ours).items():  # the original did not move
        assert_bit_identical(ours._get_obs()[agent], reference, agent)
        assert not np.array_equal(ours._get_obs()[agent], observations[agent])


def _hopper_with_a_growing_global():
    """Hopper 3x1 with a global piece that returns one more number once the torso is below 1.2 (it starts at 1.25)."""
    parts, edges, globals_ = get_parts_and_edges("Hopper", "3x1")
    growing = Node(
        "growing",
        None,
        None,
        None,
        extra_obs={"qpos": lambda data: np.array([]), "qvel": lambda data: data.qvel[: 1 + int(data.qpos[1] < 1.2)]},
    )
    return {"partition": parts, "edges": edges, "globals": [*globals_, growing]}


def test_mamujoco_falls_back_when_a_computed_piece_changes_length():
    factorization = _hopper_with_a_growing_global()
    ours = MaMuJoCoEnv("Hopper", "3x1", agent_factorization=factorization)
    reference = mamujoco_v1.parallel_env("Hopper", "3x1", agent_factorization=factorization)
    assert ours.observation_builder.opaque_pieces == ["global growing.qvel"]
    with pytest.warns(RuntimeWarning, match="growing.qvel returned 2 values"):
        run_lockstep(ours, reference, n_steps=100)
    assert ours.observation_builder is None


def test_mamujoco_falls_back_to_build_obs_for_what_a_gather_cannot_express():
    """ManySegmentAnt's global contact force is a (1, 6) array, so build_obs returns 2-D observations: the
    builder declines (with a warning) and the env keeps Gymnasium-Robotics' path, with the same results."""
    kwargs = dict(agent_obsk=0, local_categories=[[]], global_categories=("cfrc_ext",), max_episode_steps=10)
    with pytest.warns(RuntimeWarning, match="build_obs"):
        ours = MaMuJoCoEnv("ManySegmentAnt", "2x2", **kwargs)
    assert ours.observation_builder is None and "shape (1, 6)" in ours.observation_fallback_reason
    reference = mamujoco_v1.parallel_env("ManySegmentAnt", "2x2", **kwargs)
    assert sum(run_lockstep(ours, reference, n_steps=25).values()) >= 2
    assert ours.reset(seed=0)[0]["agent_0"].shape == (1, 6)


class _Doubled(gymnasium.ObservationWrapper):
    def observation(self, observation):
        return 2.0 * observation


@pytest.mark.parametrize("agent_conf", ["3x1", None])
def test_mamujoco_state_is_the_mujoco_envs_own_under_observation_wrappers(agent_conf):
    """Given a single-agent env whose wrappers change its observation, state() (and the single agent's
    observation) stay the MuJoCo env's own, as in Gymnasium-Robotics; served from the step's observation
    they would be doubled."""

    def doubled_hopper():
        return _Doubled(gymnasium.make("Hopper-v5", max_episode_steps=30))

    ours = MaMuJoCoEnv("Hopper", agent_conf, gym_env=doubled_hopper())
    reference = mamujoco_v1.parallel_env("Hopper", agent_conf, gym_env=doubled_hopper())
    run_lockstep(ours, reference, n_steps=40)


@pytest.mark.parametrize("agent_conf", ["3x1", None])
def test_mamujoco_state_and_the_single_agents_observation_are_fresh_arrays(agent_conf):
    """Both are served from the single-agent env's last observation; changing one must not change the other."""
    ours = MaMuJoCoEnv("Hopper", agent_conf)
    observations, _ = ours.reset(seed=0)
    expected = ours.state().copy()
    ours.state()[:] = 0.0
    observations["agent_0"][:] = 0.0
    np.testing.assert_array_equal(ours.state(), expected)


@pytest.mark.parametrize(
    "kwargs, argument",
    [
        (dict(agent_obsk=-1), "agent_obsk"),
        (dict(agent_obsk=1.5), "agent_obsk"),
        (dict(agent_obsk=2, local_categories=[["qpos"], ["qpos"]]), "local_categories"),
        (dict(local_categories="qpos"), "local_categories"),
        (dict(local_categories=[["qpos", 3]]), "local_categories"),
        (dict(global_categories="qpos"), "global_categories"),
    ],
)
def test_bad_mamujoco_arguments(kwargs, argument):
    with pytest.raises(ValueError, match=argument):
        MaMuJoCoEnv("Hopper", "3x1", **kwargs)


def test_mamujoco_action_map_accepts_what_gymnasium_robotics_accepts():
    """Longer actions use their first entries, shorter ones fail, as in Gymnasium-Robotics' loop."""
    ours, stock = MaMuJoCoEnv("Ant", "4x2"), mamujoco_v1.parallel_env("Ant", "4x2")
    rng = np.random.default_rng(0)
    longer = {a: rng.uniform(-1, 1, 3).astype(np.float32) for a in ours.possible_agents}
    np.testing.assert_array_equal(
        ours.map_local_actions_to_global_action(longer), stock.map_local_actions_to_global_action(longer)
    )
    listed = {a: [0.1, -0.2] for a in ours.possible_agents}
    np.testing.assert_array_equal(
        ours.map_local_actions_to_global_action(listed), stock.map_local_actions_to_global_action(listed)
    )
    shorter = {**longer, "agent_2": np.zeros(1, np.float32)}
    with pytest.raises(IndexError):
        stock.map_local_actions_to_global_action(shorter)
    with pytest.raises(IndexError):
        ours.map_local_actions_to_global_action(shorter)


# --- predator-prey ----------------------------------------------------------------------------------
def place(env: PredatorPreyEnv, predators, prey, landmarks=((5.0, 5.0), (-5.0, 5.0))) -> None:
    for agent, pos in zip(env.world.agents, [*predators, prey]):
        agent.state.p_pos = np.array(pos, dtype=np.float64)
        agent.state.p_vel = np.zeros(2)
    for landmark, pos in zip(env.world.landmarks, landmarks):
        landmark.state.p_pos = np.array(pos, dtype=np.float64)


def test_spaces_and_team():
    env = PredatorPreyEnv()
    assert env.possible_agents == ["predator_0", "predator_1", "predator_2"]  # only the predators act
    assert env.observation_space("predator_0").shape == (16,) and env.state_space.shape == (48,)
    assert env.action_space("predator_0").shape == (2,)


def test_state_is_every_predators_view_of_the_world_after_the_step():
    """The state, computed here from the entities' positions and velocities after a step (not from the env's
    observations), is each predator's own velocity and position, the landmarks, the other agents (the
    prey last) relative to it, and the prey's velocity."""
    env = PredatorPreyEnv(view_radius=None)
    env.reset(seed=0)
    place(env, predators=[(0.0, 0.0), (0.0, 1.4), (2.0, 2.0)], prey=(-1.2, -1.2))
    env.step({a: np.array([0.5, -0.5], np.float32) for a in env.possible_agents})
    *predators, prey = env.world.agents
    expected = []
    for i, predator in enumerate(predators):
        own = predator.state.p_pos
        landmarks = [landmark.state.p_pos - own for landmark in env.world.landmarks]
        others = [agent.state.p_pos - own for j, agent in enumerate(env.world.agents) if j != i]
        expected += [predator.state.p_vel, own, *landmarks, *others, prey.state.p_vel]
    assert np.linalg.norm(prey.state.p_vel) > 0  # the step moved the world, so a stale state would differ
    np.testing.assert_allclose(env.state(), np.concatenate(expected), rtol=1e-6, atol=1e-7)


@pytest.mark.parametrize("score_function", ["min", "sum"])
def test_prey_moves_away_from_its_closest_predator(score_function):
    env = PredatorPreyEnv(score_function=score_function)
    env.reset(seed=0)
    closest = np.array([0.3, 0.0])
    place(env, predators=[closest, (-1.8, 1.7), (1.7, -1.8)], prey=(0.0, 0.0))
    prey = env.world.agents[-1]
    for _ in range(20):
        move = env._prey_action(prey, env.world).u / env.prey_force_scale
        assert 0.0 < np.linalg.norm(move) <= 1.0
        assert np.linalg.norm(prey.state.p_pos + move - closest) > np.linalg.norm(prey.state.p_pos - closest)
        assert move[0] < 0.0  # away from the predator on its right


def test_prey_picks_the_point_farthest_from_its_closest_predator():
    env = PredatorPreyEnv(score_function="min", n_prey_samples=2000)
    env.reset(seed=1)
    place(env, predators=[(0.5, 0.0), (-1.0, 1.0), (0.0, -1.2)], prey=(0.0, 0.0))
    prey = env.world.agents[-1]
    move = env._prey_action(prey, env.world).u / env.prey_force_scale
    # With 2000 samples the best point is close to the disc edge straight away from (0.5, 0).
    assert np.linalg.norm(move) > 0.95 and move[0] < -0.9


def test_prey_stays_put_when_every_path_is_blocked():
    env = PredatorPreyEnv(n_predators=8)
    env.reset(seed=0)
    ring = [(0.1 * np.cos(a), 0.1 * np.sin(a)) for a in np.linspace(0, 2 * np.pi, 8, endpoint=False)]
    place(env, predators=ring, prey=(0.0, 0.0))
    prey = env.world.agents[-1]
    np.testing.assert_array_equal(env._prey_action(prey, env.world).u, [0.0, 0.0])


def test_entities_outside_the_view_radius_read_as_zeros():
    env = PredatorPreyEnv(view_radius=1.5)
    env.reset(seed=0)
    place(
        env,
        predators=[(0.0, 0.0), (0.0, 1.4), (2.0, 2.0)],
        prey=(-1.2, -1.2),  # 1.70 away from predator 0
        landmarks=((1.0, 0.0), (1.6, 0.0)),
    )
    env.world.agents[-1].state.p_vel = np.array([0.3, -0.2])
    obs = env._observe()["predator_0"]
    expected = [0, 0, 0, 0, 1.0, 0.0, 0, 0, 0.0, 1.4, 0, 0, 0, 0, 0, 0]
    np.testing.assert_allclose(obs, expected, atol=1e-6)
    full = PredatorPreyEnv(view_radius=None)
    full.reset(seed=0)
    place(full, predators=[(0.0, 0.0), (0.0, 1.4), (2.0, 2.0)], prey=(-1.2, -1.2), landmarks=((1.0, 0.0), (1.6, 0.0)))
    full.world.agents[-1].state.p_vel = np.array([0.3, -0.2])
    np.testing.assert_allclose(
        full._observe()["predator_0"], [0, 0, 0, 0, 1, 0, 1.6, 0, 0, 1.4, 2, 2, -1.2, -1.2, 0.3, -0.2], atol=1e-6
    )


@pytest.mark.parametrize("n_touching", [1, 2])
def test_a_collision_pays_ten_to_every_predator(n_touching):
    env = PredatorPreyEnv()
    env.reset(seed=0)
    predators = [(0.05, 0.0), (-0.05, 0.0), (1.5, 1.5)]
    if n_touching == 1:
        predators[1] = (-1.5, -1.5)
    place(env, predators=predators, prey=(0.0, 0.0))
    _, rewards, terminations, truncations, _ = env.step({a: np.zeros(2, dtype=np.float32) for a in env.possible_agents})
    assert rewards == dict.fromkeys(env.possible_agents, 10.0 * n_touching)
    assert not any(terminations.values()) and not any(truncations.values())
    far = PredatorPreyEnv()
    far.reset(seed=0)
    place(far, predators=[(1.0, 1.0), (-1.0, 1.0), (1.0, -1.0)], prey=(0.0, 0.0))
    assert set(far.step({a: np.zeros(2, dtype=np.float32) for a in far.possible_agents})[1].values()) == {0.0}


def test_episode_is_truncated_after_25_steps():
    env = PredatorPreyEnv()
    env.reset(seed=0)
    for t in range(1, 26):
        _, _, terminations, truncations, _ = env.step({a: np.zeros(2, dtype=np.float32) for a in env.agents})
        assert all(truncations.values()) == (t == 25) and not any(terminations.values())
    assert env.agents == []


def test_prey_force_follows_facmac_unless_scaled():
    for scale, expected in ((False, 1.0), (True, 4.0)):
        env = PredatorPreyEnv(scale_prey_force=scale)
        env.reset(seed=0)
        place(env, predators=[(0.5, 0.0), (-1.8, 1.7), (1.7, -1.8)], prey=(0.0, 0.0))
        env.step({a: np.zeros(2, np.float32) for a in env.possible_agents})
        # mpe2: velocity = force / mass * dt on the first step, force = scale * move with |move| <= 1
        speed = np.linalg.norm(env.world.agents[-1].state.p_vel)
        assert 0.5 * 0.1 * expected < speed <= 0.1 * expected + 1e-9


def test_actions_move_the_predators_with_accel_three():
    env = PredatorPreyEnv()
    env.reset(seed=0)
    place(env, predators=[(0.0, 0.0), (1.0, 1.0), (-1.0, 1.0)], prey=(1.0, -1.0))
    env.step({"predator_0": np.array([1.0, 0.0], np.float32), "predator_1": np.zeros(2), "predator_2": np.zeros(2)})
    # mpe2: velocity += force / mass * dt with force = accel * action (mass 1, dt 0.1)
    np.testing.assert_allclose(env.world.agents[0].state.p_vel, [0.3, 0.0], atol=1e-9)


def test_seeded_reset_is_reproducible():
    a, b = PredatorPreyEnv(), PredatorPreyEnv()
    obs_a, _ = a.reset(seed=3)
    obs_b, _ = b.reset(seed=3)
    np.testing.assert_array_equal(np.concatenate(list(obs_a.values())), np.concatenate(list(obs_b.values())))
    actions = {agent: np.array([0.5, -0.5], np.float32) for agent in a.possible_agents}
    for _ in range(10):
        step_a, step_b = a.step(actions), b.step(actions)
    np.testing.assert_array_equal(a.state(), b.state())
    assert step_a[1] == step_b[1]


def test_bad_predator_prey_arguments():
    with pytest.raises(ValueError, match="view_radius"):
        PredatorPreyEnv(view_radius=-1.0)
    with pytest.raises(ValueError, match="score_function"):
        PredatorPreyEnv(score_function="max")
    # wrong types name the argument: "False" read as true (the prey's force x4), "1.0" failed in a comparison
    for kwargs, message in [
        ({"scale_prey_force": "False"}, "scale_prey_force must be True or False, got 'False'"),
        ({"view_radius": "1.0"}, "view_radius .*must be a number >= 0 or None, got '1.0'"),
        ({"n_predators": 2.0}, "n_predators must be a positive integer, got 2.0"),
        ({"n_landmarks": -1}, "n_landmarks must be an integer >= 0, got -1"),
        ({"max_cycles": True}, r"max_cycles must be a positive integer \(steps per episode\), got True"),
        ({"n_prey_samples": 0}, "n_prey_samples must be a positive integer, got 0"),
    ]:
        with pytest.raises(ValueError, match=message):
            PredatorPreyEnv(**kwargs)
    assert PredatorPreyEnv(view_radius=None, n_landmarks=0, scale_prey_force=True).prey_force_scale == 4.0


# --- moved from the VecEnv tests: MaMuJoCo's own env and the thesis sizes ----------------------------
class ActionSpyHumanoid(MaMuJoCoEnv):
    def map_local_actions_to_global_action(self, actions):
        self.seen_actions = {a: np.array(u) for a, u in actions.items()}
        return super().map_local_actions_to_global_action(actions)


def test_humanoid_lower_body_gets_its_eight_actions():
    env = make_ma_vec_env(functools.partial(ActionSpyHumanoid, "Humanoid", "9|8"), n_envs=1, seed=0)
    env.reset()
    actions = np.full((2, 9), 0.25, dtype=np.float32)
    actions[1, 8] = 0.4  # the padded dimension
    env.step(actions)
    seen = env.get_attr("seen_actions")[0]
    assert seen["agent_0"].shape == (9,) and seen["agent_1"].shape == (8,)
    np.testing.assert_array_equal(seen["agent_1"], actions[1, :8])


@pytest.mark.parametrize(
    "env_id, obs_dims, act_dims, state_dim",
    [
        ("PredatorPrey-3a", (16, 16, 16), (2, 2, 2), 48),
        ("MaMuJoCo-Humanoid-9_8", (242, 170), (9, 8), 348),
        ("MaMuJoCo-HumanoidStandup-9_8", (242, 170), (9, 8), 348),
        ("MaMuJoCo-Walker2d-2x3", (12, 12), (3, 3), 17),
        ("MaMuJoCo-Hopper-3x1", (8, 9, 8), (1, 1, 1), 11),
        ("MaMuJoCo-Ant-4x2", (42, 42, 42, 42), (2, 2, 2, 2), 105),
    ],
)
def test_thesis_env_sizes(env_id, obs_dims, act_dims, state_dim):
    assert env_id in THESIS_ENV_IDS
    env = make_ma_vec_env(env_id, n_envs=2)
    assert env.padding.obs_dims == obs_dims and env.padding.act_dims == act_dims
    assert env.observation_space.shape == (max(obs_dims),) and env.action_space.shape == (max(act_dims),)
    assert env.state_space.shape == (state_dim,) and env.n_agents == len(obs_dims)
    assert env.reset().shape == (2 * len(obs_dims), max(obs_dims)) and env.states.shape == (2, state_dim)
    np.testing.assert_array_equal(env.action_mask.sum(axis=1), act_dims)
