"""Env ids and the continuous predator-prey of FACMAC."""

from __future__ import annotations

import numpy as np
import pytest
from gymnasium.envs.registration import parse_env_id

from sb3_ma3po.envs import (
    THESIS_ENV_IDS,
    PredatorPreyEnv,
    make_parallel_env,
    parse_mamujoco_id,
    register_env,
    registered_env_ids,
)
from sb3_ma3po.envs.testing import TeamTestEnv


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
    register_env("TeamTest-v0", TeamTestEnv, overwrite=True)
    assert make_parallel_env("TeamTest-v0", obs_dims=(2, 2, 2)).possible_agents == ["agent_0", "agent_1", "agent_2"]
    with pytest.raises(ValueError, match="already registered"):
        register_env("TeamTest-v0", TeamTestEnv)
    with pytest.raises(ValueError, match="reserved"):
        register_env("MaMuJoCo-Mine-1x1", TeamTestEnv)
    with pytest.raises(ValueError, match="not a valid gymnasium id"):
        register_env("bad|id", TeamTestEnv)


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
