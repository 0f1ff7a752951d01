"""The multi-agent VecEnv: layout, global state, time limits, padding, seeding, statistics, bad input."""

from __future__ import annotations

import functools
import re

import gymnasium
import numpy as np
import pytest
import torch as th
from gymnasium_robotics import mamujoco_v1
from stable_baselines3 import PPO
from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

from sb3_ma3po import MultiAgentVecEnv, find_ma_vec_env, make_ma_vec_env
from sb3_ma3po.envs import PredatorPreyEnv
from sb3_ma3po.envs.testing import MultiAgentTestEnv


def padded(obs: np.ndarray, size: int) -> np.ndarray:
    out = np.zeros(size, dtype=np.float32)
    out[: len(obs)] = obs
    return out


def random_actions(vec_env: MultiAgentVecEnv, rng: np.random.Generator) -> np.ndarray:
    space = vec_env.action_space
    return rng.uniform(space.low, space.high, size=(vec_env.num_envs, *space.shape)).astype(np.float32)


def test_rows_are_copy_major_and_match_separately_seeded_envs():
    vec_env = make_ma_vec_env("PredatorPrey-3a", n_envs=3, seed=11)
    obs = vec_env.reset()
    assert vec_env.num_envs == 3 * 3
    for c in range(3):
        reference, _ = PredatorPreyEnv().reset(seed=11 + c)
        for k, agent in enumerate(vec_env.agent_names):
            np.testing.assert_array_equal(obs[c * 3 + k], reference[agent])


@pytest.mark.parametrize("env_id", ["MaMuJoCo-Hopper-3x1", "MaMuJoCo-Humanoid-9_8"])
def test_lockstep_with_stock_mamujoco_through_terminations(env_id):
    """Observations, rewards, states, terminal data and auto-resets equal Gymnasium-Robotics' own env."""
    scenario, conf = env_id.split("-")[1], env_id.split("-")[2].replace("_", "|")
    n_envs, seed = 2, 5
    vec_env = make_ma_vec_env(env_id, n_envs=n_envs, seed=seed)
    refs = [mamujoco_v1.parallel_env(scenario, conf) for _ in range(n_envs)]
    names, n, obs_dim = vec_env.agent_names, vec_env.n_agents, vec_env.padding.obs_dim
    dims = vec_env.padding.act_dims
    obs = vec_env.reset()
    ref_obs = [ref.reset(seed=seed + c)[0] for c, ref in enumerate(refs)]
    rng = np.random.default_rng(0)
    finished = 0
    for _ in range(150):
        actions = random_actions(vec_env, rng)
        obs, rewards, dones, infos = vec_env.step(actions)
        for c, ref in enumerate(refs):
            ref_obs[c], ref_rew, ref_term, ref_trunc, _ = ref.step(
                {a: actions[c * n + k, : dims[k]] for k, a in enumerate(names)}
            )
            ended = not ref.agents
            for k, agent in enumerate(names):
                row = c * n + k
                assert rewards[row] == pytest.approx(ref_rew[agent])
                assert dones[row] == ended
                if ended:
                    np.testing.assert_allclose(
                        infos[row]["terminal_observation"], padded(ref_obs[c][agent], obs_dim), rtol=1e-6
                    )
                    assert infos[row]["TimeLimit.truncated"] == (ref_trunc[agent] and not ref_term[agent])
                    np.testing.assert_allclose(infos[row]["terminal_state"], ref.state(), rtol=1e-6)
            if ended:
                finished += 1
                ref_obs[c], _ = ref.reset()
            for k, agent in enumerate(names):
                np.testing.assert_allclose(obs[c * n + k], padded(ref_obs[c][agent], obs_dim), rtol=1e-6)
            np.testing.assert_allclose(vec_env.states[c], ref.state(), rtol=1e-6)
    assert finished >= 2, "the rollout must cross episode ends (random Hopper/Humanoid fall over quickly)"


def test_truncation_marks_time_limit_and_keeps_each_agents_terminal_observation():
    limit = 12
    vec_env = make_ma_vec_env("MaMuJoCo-HalfCheetah-6x1", n_envs=2, seed=0, max_episode_steps=limit)
    ref = mamujoco_v1.parallel_env("HalfCheetah", "6x1", max_episode_steps=limit)
    vec_env.reset()
    ref.reset(seed=0)
    rng = np.random.default_rng(1)
    for _ in range(limit):
        actions = random_actions(vec_env, rng)
        _, _, dones, infos = vec_env.step(actions)
        ref_obs, _, ref_term, ref_trunc, _ = ref.step({a: actions[k] for k, a in enumerate(vec_env.agent_names)})
    assert dones.all() and not any(ref_term.values()) and all(ref_trunc.values())
    terminal = [infos[k]["terminal_observation"] for k in range(6)]
    for k, agent in enumerate(vec_env.agent_names):
        assert infos[k]["TimeLimit.truncated"] is True
        np.testing.assert_allclose(terminal[k], padded(ref_obs[agent], vec_env.padding.obs_dim), rtol=1e-6)
    assert not np.allclose(terminal[0], terminal[1]), "agents must not share one terminal observation"


def test_termination_is_not_a_time_limit():
    vec_env = make_ma_vec_env("MaMuJoCo-Hopper-3x1", n_envs=1, seed=0)
    vec_env.reset()
    for _ in range(1000):
        _, _, dones, infos = vec_env.step(np.ones((3, 1), dtype=np.float32))  # full torque: Hopper falls
        if dones.any():
            break
    assert dones.all() and all(info["TimeLimit.truncated"] is False for info in infos)


def test_global_state_follows_observations_across_auto_resets():
    """Predator-prey's state is the predators' observations concatenated: compare every step."""
    vec_env = make_ma_vec_env("PredatorPrey-3a", n_envs=2, seed=3)
    obs = vec_env.reset()
    rng = np.random.default_rng(0)
    resets = 0
    for _ in range(60):
        np.testing.assert_array_equal(vec_env.states, obs.reshape(2, -1))
        previous_states = vec_env.states
        obs, _, dones, infos = vec_env.step(random_actions(vec_env, rng))
        if dones[0]:
            resets += 1
            assert not np.array_equal(infos[0]["terminal_state"], vec_env.states[0])
            terminal_observations = np.concatenate([infos[k]["terminal_observation"] for k in range(3)])
            np.testing.assert_array_equal(infos[0]["terminal_state"], terminal_observations)
        assert not np.array_equal(previous_states, vec_env.states)
    assert resets == 2  # 60 steps of 25-step episodes


def test_subprocess_mode_matches_in_process():
    envs = [make_ma_vec_env("PredatorPrey-3a", n_envs=3, seed=7, num_cpus=cpus) for cpus in (0, 2)]
    results = [[env.reset()] for env in envs]
    states = [[env.states.copy()] for env in envs]
    rng = np.random.default_rng(2)
    for _ in range(30):
        actions = random_actions(envs[0], rng)
        for env, result, state in zip(envs, results, states):
            obs, rewards, dones, infos = env.step(actions)
            # the workers send infos only at episode ends: compare those (every key and value)
            ended = [dict(info) if done else None for info, done in zip(infos, dones)]
            result.append((obs, rewards, dones, ended))
            state.append(env.states.copy())
    for env in envs:
        env.close()
    assert sum(d.sum() for _, _, d, _ in results[0][1:]) > 0, "the run must cross episode ends"
    for (obs_a, rew_a, done_a, infos_a), (obs_b, rew_b, done_b, infos_b) in zip(results[0][1:], results[1][1:]):
        np.testing.assert_array_equal(obs_a, obs_b)
        np.testing.assert_array_equal(rew_a, rew_b)
        np.testing.assert_array_equal(done_a, done_b)
        for info_a, info_b in zip(infos_a, infos_b):
            if info_a is not None:
                assert sorted(info_a) == sorted(info_b)
                for key in set(info_a) - {"episode"}:
                    np.testing.assert_array_equal(np.asarray(info_a[key]), np.asarray(info_b[key]), err_msg=key)
                if "episode" in info_a:  # the same episode; "t" is the wall time
                    assert (info_a["episode"]["r"], info_a["episode"]["l"]) == (info_b["episode"]["r"], info_b["episode"]["l"])
    np.testing.assert_array_equal(np.array(states[0]), np.array(states[1]))
    np.testing.assert_array_equal(results[0][0], results[1][0])


def test_a_closed_subprocess_env_refuses_its_calls():
    """After close() the shared memory is unmapped: a step wrote into it and killed the interpreter (SIGSEGV)."""
    env = make_ma_vec_env("PredatorPrey-3a", n_envs=2, seed=0, num_cpus=2)
    env.reset()
    env.close()
    env.close()  # twice is fine
    for call, what in [(lambda: env.step(random_actions(env, np.random.default_rng(0))), "step"), (env.reset, "reset")]:
        with pytest.raises(RuntimeError, match=f"{what}\\(\\) on a closed env"):
            call()


def test_subprocess_mode_reset_infos_are_expanded_and_unaliased():
    env = make_ma_vec_env(MultiAgentTestEnv, n_envs=3, seed=0, num_cpus=2)
    env.reset()
    assert len(env.reset_infos) == env.num_envs and all(isinstance(info, dict) for info in env.reset_infos)
    _, _, _, infos = env.step(np.zeros((env.num_envs, 2), dtype=np.float32))
    infos[1]["marker"] = True
    assert sum("marker" in info for info in infos) == 1
    env.close()


def test_seeding():
    def first(seed):
        env = make_ma_vec_env("PredatorPrey-3a", n_envs=2, seed=seed)
        return env.reset(), env.states

    obs_a, states_a = first(0)
    obs_b, states_b = first(0)
    obs_c, states_c = first(1)
    np.testing.assert_array_equal(obs_a, obs_b)
    np.testing.assert_array_equal(states_a, states_b)
    assert not np.array_equal(obs_a, obs_c) and not np.array_equal(states_a, states_c)
    np.testing.assert_array_equal(states_a[1], states_c[0])  # copy c is seeded with seed + c

    env = make_ma_vec_env("MaMuJoCo-Walker2d-2x3", n_envs=2)
    np.testing.assert_array_equal(env.reset(seed=4), env.reset(seed=4))
    assert env.seed(10) == [10, 10, 11, 11]


def test_sb3_ppo_trains_with_seed_and_is_deterministic(hopper):
    def train():
        env = hopper
        model = PPO("MlpPolicy", env, n_steps=64, batch_size=64, n_epochs=2, seed=0, device="cpu")
        model.learn(total_timesteps=2 * 64 * env.num_envs)
        return model

    first, second = train(), train()
    for p, q in zip(first.policy.parameters(), second.policy.parameters()):
        assert torch_equal(p, q)
    assert len(first.ep_info_buffer) > 0


def torch_equal(p, q) -> bool:
    return bool((p.detach() == q.detach()).all())


def test_team_episode_statistics_once_per_episode():
    env = make_ma_vec_env(MultiAgentTestEnv, n_envs=2, seed=0, episode_length=4)
    model = PPO("MlpPolicy", env, n_steps=8, batch_size=16, n_epochs=1, device="cpu")
    model.learn(total_timesteps=8 * env.num_envs)
    # 8 steps per copy = 2 episodes per copy; the team return is 1 + 2 + 3 + 4 (reward t at step t).
    assert [info["r"] for info in model.ep_info_buffer] == [10.0] * 4
    assert [info["l"] for info in model.ep_info_buffer] == [4] * 4


def test_agents_leaving_mid_episode_are_black_death():
    env = make_ma_vec_env(MultiAgentTestEnv, n_envs=1, seed=0, episode_length=4, leave_at={0: 2})
    obs = env.reset()
    zero = np.zeros((2, 2), dtype=np.float32)
    rewards, dones = [], []
    for _ in range(4):
        obs, reward, done, infos = env.step(zero)
        rewards.append(reward.tolist())
        dones.append(done.tolist())
        if len(rewards) == 3:  # agent 0 sent its last observation at step 2, then observes zeros
            assert not obs[0].any() and obs[1].any()
    assert rewards == [[1.0, 1.0], [2.0, 2.0], [0.0, 3.0], [0.0, 4.0]]
    assert dones == [[False, False]] * 3 + [[True, True]]
    assert infos[0]["TimeLimit.truncated"] is False and infos[1]["TimeLimit.truncated"] is True
    assert infos[0]["episode"]["r"] == pytest.approx(1 + 2 + 1.5 + 2)
    assert "episode" not in infos[1]
    received = env.get_attr("received_actions")[0]
    assert [sorted(step) for step in received] == [["agent_0", "agent_1"]] * 2 + [["agent_1"]] * 2


def test_padded_action_dimensions_never_reach_the_env():
    env = make_ma_vec_env(MultiAgentTestEnv, n_envs=2, seed=0, obs_dims=(3, 5), act_dims=(2, 1))
    assert env.action_space.shape == (2,) and env.observation_space.shape == (5,)
    np.testing.assert_array_equal(env.action_mask, [[True, True], [True, False]])
    obs = env.reset()
    np.testing.assert_array_equal(obs[0, 3:], 0.0)  # padded observation entries are zeros
    actions = np.array([[0.1, 0.2], [0.3, 0.9], [0.4, 0.5], [0.6, -0.9]], dtype=np.float32)
    env.step(actions)
    for c in range(2):
        step = env.get_attr("received_actions", indices=[2 * c])[0][0]
        np.testing.assert_array_equal(step["agent_0"], actions[2 * c])
        np.testing.assert_array_equal(step["agent_1"], actions[2 * c + 1, :1])


# agent_0 acts in [-1, 1]^2, agent_1 in [0, 10] x [-1, 1] and agent_2 (one dimension) in [-5, 5]: position 0
# differs between the agents, position 1 (agents 0 and 1 only) agrees
UNEQUAL_BOUNDS = {"obs_dims": (3, 3, 2), "act_dims": (2, 2, 1), "action_bounds": [(-1, 1), ((0, -1), (10, 1)), (-5, 5)]}


def test_agents_whose_action_bounds_differ_act_within_their_own():
    env = make_ma_vec_env(MultiAgentTestEnv, n_envs=2, seed=0, **UNEQUAL_BOUNDS)
    np.testing.assert_array_equal(env.action_space.low, [-1, -1])  # position 0 is mapped: [-1, 1]
    np.testing.assert_array_equal(env.action_space.high, [1, 1])
    env.reset()
    actions = np.array([[-1, 0.5], [-1, 0.5], [-1, 0], [1, 1], [0.5, -0.2], [0, 0]], dtype=np.float32)
    env.step(actions)
    expected_per_copy = [
        {"agent_0": [-1, 0.5], "agent_1": [0, 0.5], "agent_2": [-5]},
        {"agent_0": [1, 1], "agent_1": [7.5, -0.2], "agent_2": [0]},
    ]
    for c, expected in enumerate(expected_per_copy):
        received = env.get_attr("received_actions", indices=[3 * c])[0][0]
        for agent, action in expected.items():
            np.testing.assert_allclose(received[agent], action, rtol=0, atol=1e-6)
    # equal bounds are left as they are: no mapping, the common space is the agents' own
    same = make_ma_vec_env(MultiAgentTestEnv, obs_dims=(3, 3), act_dims=(2, 1), action_bounds=[(-0.4, 0.4), (-0.4, 0.4)])
    np.testing.assert_allclose(same.action_space.low, -0.4)
    assert find_ma_vec_env(same).padding.action_rescale is None


def echo_env(**kwargs) -> MultiAgentTestEnv:
    """A MultiAgentTestEnv whose observations after a step repeat the action each agent received (what the worker
    env got, readable from the main process)."""
    env = MultiAgentTestEnv(**kwargs)
    original = env.step

    def step(actions):
        observations, *rest = original(actions)
        shapes = {agent: env.observation_space(agent).shape for agent in observations}
        return ({a: np.resize(np.asarray(actions[a], np.float32), shapes[a]) for a in observations}, *rest)

    env.step = step
    return env


def test_subprocess_workers_map_unequal_action_bounds_too():
    """Copy 0 steps in this process, copies 1 and 2 in a worker: each agent receives its action mapped onto its own
    bounds in both (agent_1's position 0 onto [0, 10], agent_2's onto [-5, 5])."""
    env = make_ma_vec_env(functools.partial(echo_env, **UNEQUAL_BOUNDS), n_envs=3, seed=0, num_cpus=2)
    env.reset()
    actions = np.tile(np.array([[-1, 0.5], [0.5, -0.2], [0.4, 0]], dtype=np.float32), (3, 1))
    actions[3:] *= -1  # the worker's copies get other actions than copy 0
    obs, *_ = env.step(actions)
    for c in range(3):
        u = actions[3 * c : 3 * c + 3]
        np.testing.assert_allclose(obs[3 * c, :2], u[0], atol=1e-6)  # agent_0: [-1, 1]^2, unmapped
        np.testing.assert_allclose(obs[3 * c + 1, :2], [5 * (u[1, 0] + 1), u[1, 1]], atol=1e-6)  # [0, 10] x [-1, 1]
        np.testing.assert_allclose(obs[3 * c + 2, :2], 5 * u[2, 0], atol=1e-6)  # [-5, 5]
    env.close()


@pytest.mark.parametrize("algo", ["MAPPO", "MADDPG"])
def test_training_sends_every_agent_actions_within_its_own_bounds(algo):
    import sb3_ma3po

    env = make_ma_vec_env(MultiAgentTestEnv, n_envs=2, seed=0, episode_length=10, **UNEQUAL_BOUNDS)
    kwargs = {"n_steps": 16, "batch_size": 16} if algo == "MAPPO" else {"learning_starts": 16, "batch_size": 8}
    model = getattr(sb3_ma3po, algo)("MlpPolicy", env, seed=0, **kwargs).learn(64)  # the env raises outside its space
    received = [step for copy in env.get_attr("received_actions", indices=[0, 3]) for step in copy]
    agent_1 = np.array([step["agent_1"][0] for step in received])
    assert agent_1.min() >= 0 and agent_1.max() > 1  # the whole of [0, 10] is reached, not only [0, 1]
    actions, _ = model.predict({f"agent_{k}": np.zeros(d, np.float32) for k, d in enumerate((3, 3, 2))}, deterministic=True)
    for agent, (low, high) in zip(actions, UNEQUAL_BOUNDS["action_bounds"]):
        assert np.all(actions[agent] >= low) and np.all(actions[agent] <= high)


def test_a_model_keeps_its_agents_action_bounds_and_refuses_an_env_with_others(tmp_path):
    from sb3_ma3po import MAPPO

    env = make_ma_vec_env(MultiAgentTestEnv, seed=0, **UNEQUAL_BOUNDS)
    model = MAPPO("MlpPolicy", env, n_steps=8, batch_size=8, seed=0)
    model.save(tmp_path / "model")
    loaded = MAPPO.load(tmp_path / "model")  # no env: dict predictions still land in each agent's own bounds
    obs = {f"agent_{k}": np.full(d, 0.3, np.float32) for k, d in enumerate((3, 3, 2))}
    expected, _ = model.predict(obs, deterministic=True)
    got, _ = loaded.predict(obs, deterministic=True)
    for agent in expected:
        np.testing.assert_array_equal(got[agent], expected[agent])
    other = dict(UNEQUAL_BOUNDS, action_bounds=[(-1, 1), ((0, -1), (20, 1)), (-5, 5)])
    with pytest.raises(ValueError, match="action bounds"):
        MAPPO.load(tmp_path / "model", env=make_ma_vec_env(MultiAgentTestEnv, **other))


def test_unbounded_actions_where_agents_bounds_differ_are_rejected_naming_the_agent():
    with pytest.raises(ValueError, match=r"agent_1.*finite"):
        make_ma_vec_env(MultiAgentTestEnv, obs_dims=(3, 3), act_dims=(1, 1), action_bounds=[(-1, 1), (-np.inf, np.inf)])


def test_env_without_state_uses_concatenated_observations():
    env = make_ma_vec_env(MultiAgentTestEnv, n_envs=2, seed=0, with_state=False)
    obs = env.reset()
    assert env.state_space.shape == (3 + 5,)
    for c in range(2):
        np.testing.assert_array_equal(env.states[c], np.concatenate([obs[2 * c, :3], obs[2 * c + 1, :5]]))


def test_per_copy_attributes_and_methods():
    env = make_ma_vec_env(MultiAgentTestEnv, n_envs=2, seed=0)
    assert env.env_method("ping", indices=[0, 1]) == [1, 1]  # rows 0 and 1 are one copy: one call
    assert env.env_method("ping") == [2, 2, 1, 1]
    env.set_attr("episode_length", 7, indices=[2])
    assert env.get_attr("episode_length") == [4, 4, 7, 7]
    assert env.get_attr("render_mode") == [None] * 4


def test_vec_normalize_and_find_ma_vec_env(predator_prey):
    env = predator_prey
    wrapped = VecNormalize(env)
    wrapped.reset()
    obs, rewards, dones, infos = wrapped.step(np.zeros((6, 2), dtype=np.float32))
    assert obs.shape == (6, 16) and find_ma_vec_env(wrapped) is env
    assert wrapped.states.shape == (2, 48)
    with pytest.raises(TypeError, match="make_ma_vec_env"):
        find_ma_vec_env(VecNormalize(DummyVecEnv([lambda: gymnasium.make("Pendulum-v1")])))


def test_rgb_rendering_one_frame_per_copy():
    env = make_ma_vec_env("PredatorPrey-3a", n_envs=1, seed=0, render_mode="rgb_array")
    env.reset()
    frame = env.render()
    assert frame.shape == (400, 400, 3) and frame.dtype == np.uint8 and (frame != 255).any()
    assert env.metadata["render_fps"] == 10
    tiled = make_ma_vec_env("PredatorPrey-3a", n_envs=2, seed=0, render_mode="rgb_array")
    tiled.reset()
    assert tiled.render().shape == (800, 400, 3)


# --- bad input --------------------------------------------------------------------------------------
def test_discrete_action_space_is_rejected_naming_the_agent():
    with pytest.raises(ValueError, match=r"agent_1.*Discrete\(3\)"):
        make_ma_vec_env(MultiAgentTestEnv, discrete_agent=1)


def test_a_two_dimensional_observation_space_is_rejected_with_the_way_out():
    class ImageObservations(MultiAgentTestEnv):
        def observation_space(self, agent):
            return gymnasium.spaces.Box(-1, 1, (2, 2), np.float32)

    with pytest.raises(ValueError, match=r"agent_0.*observation space.*1-D Box \(flatten it first, e\.g\. supersuit"):
        make_ma_vec_env(ImageObservations)


def test_vec_monitor_is_refused_where_the_team_env_is_looked_for(predator_prey):
    """VecMonitor made every agent's row an episode: ep_rew_mean and evaluations became per-agent numbers."""
    from stable_baselines3.common.vec_env import VecMonitor

    from sb3_ma3po import MAPPO, evaluate_policy
    from sb3_ma3po.common.evaluation import RandomMultiAgentPolicy
    from sb3_ma3po.common.monitor import MultiAgentMonitor

    monitored = VecMonitor(predator_prey)
    with pytest.raises(ValueError, match=r"VecMonitor counts every agent.s row as an episode.*MultiAgentMonitor"):
        MAPPO("MlpPolicy", monitored)
    with pytest.raises(ValueError, match="VecMonitor"):
        evaluate_policy(RandomMultiAgentPolicy(predator_prey.action_space), VecNormalize(monitored), n_eval_episodes=1)
    assert find_ma_vec_env(VecNormalize(MultiAgentMonitor(predator_prey))) is predator_prey  # the team monitor is fine


def test_unknown_id_lists_known_ids_and_the_mamujoco_pattern():
    with pytest.raises(ValueError, match=r"Unknown env id 'Nope-v0'.*PredatorPrey-3a.*MaMuJoCo-<scenario>-<agent_conf>"):
        make_ma_vec_env("Nope-v0")
    with pytest.raises(ValueError, match="Known partitions"):
        make_ma_vec_env("MaMuJoCo-Hopper-2x5")
    with pytest.raises(ValueError, match="not a MaMuJoCo id"):
        make_ma_vec_env("MaMuJoCo-Humanoid-9|8")


@pytest.mark.parametrize("n_envs", [0, -1, 1.5, True])
def test_bad_n_envs(n_envs):
    with pytest.raises(ValueError, match="n_envs must be a positive integer"):
        make_ma_vec_env("PredatorPrey-3a", n_envs=n_envs)


@pytest.mark.parametrize("seed", ["a", 1.5, True, -1, 2**32])
def test_bad_seed(seed):
    """A negative seed failed at the first reset with gymnasium's message, which does not name the argument."""
    with pytest.raises(ValueError, match=rf"seed must be None or an integer from 0 to 2\*\*32 - n_envs .*got {seed!r}"):
        make_ma_vec_env("PredatorPrey-3a", seed=seed)


@pytest.mark.parametrize("value", ["False", "no", 0, None])
def test_observe_state_must_be_a_bool(value):
    """``observe_state="False"`` turned the state observation on (a non-empty string is true)."""
    with pytest.raises(ValueError, match=f"observe_state must be True or False, got {value!r}"):
        make_ma_vec_env("PredatorPrey-3a", observe_state=value)


def test_bad_env_argument():
    with pytest.raises(TypeError, match="registered env id or a callable"):
        make_ma_vec_env(42)
    with pytest.raises(TypeError, match=r"expected a pettingzoo\.ParallelEnv"):
        make_ma_vec_env(lambda: "not an env")
    with pytest.raises(ValueError, match="num_cpus"):
        make_ma_vec_env("PredatorPrey-3a", num_cpus=-1)


# --- envs whose state() breaks once agents have left (SISL multiwalker destroys a fallen walker's bodies) ------
def multiwalker(**kwargs):
    """SISL's multiwalker of the installed PettingZoo: v10 (1.28+, time limits as truncations) or v9."""
    import pettingzoo.sisl

    module = getattr(pettingzoo.sisl, "multiwalker_v10", None) or pettingzoo.sisl.multiwalker_v9
    return module.parallel_env(**kwargs)


def run_until_episode_ends(vec_env: MultiAgentVecEnv, max_steps: int = 2000) -> tuple[list[np.ndarray], list[dict], list]:
    """Step copy 0 with random actions until its episode ends; the states before each step, the infos, the dones."""
    rng = np.random.default_rng(0)
    states, infos_seen, dones_seen = [], [], []
    vec_env.reset()
    for _ in range(max_steps):
        states.append(vec_env.states[0].copy())
        _, _, dones, infos = vec_env.step(random_actions(vec_env, rng))
        infos_seen.append(infos)
        dones_seen.append(dones)
        if dones[0]:
            return states, infos_seen, dones_seen
    raise AssertionError("the episode did not end")


def test_multiwalker_with_default_arguments_falls_and_the_layer_carries_on():
    vec_env = make_ma_vec_env(multiwalker, n_envs=1, seed=0)  # its default: a fallen walker ends the episode
    probe = multiwalker()
    probe.reset(seed=0)
    assert vec_env.n_agents == 3 and vec_env.state_dim == probe.state().size != 3 * 31  # multiwalker's own state()
    with pytest.warns(UserWarning, match="state\\(\\) raised AttributeError"):
        states, infos, _ = run_until_episode_ends(vec_env)
    final = infos[-1]
    assert not final[0]["TimeLimit.truncated"]  # a fall is a termination
    # the env cannot give its state after the fall: terminal_state is the last one it gave, the state before the fall
    np.testing.assert_array_equal(final[0]["terminal_state"], states[-1])
    assert all(np.array_equal(final[k]["terminal_state"], states[-1]) for k in range(3))
    # after the auto-reset the states come from the env again, in step with the observations
    np.testing.assert_array_equal(vec_env.states[0], vec_env._vec.envs[0].state())


def test_multiwalker_walkers_leaving_mid_episode_and_global_state_observations():
    vec_env = make_ma_vec_env(multiwalker, n_envs=1, seed=1, terminate_on_fall=False)
    with pytest.warns(UserWarning, match="global_state='observations'"):
        states, infos, dones = run_until_episode_ends(vec_env)
    # with the state from the observations nothing goes stale: states are the agents' observations, in step
    vec_env = make_ma_vec_env(multiwalker, n_envs=1, seed=1, terminate_on_fall=False, global_state="observations")
    assert vec_env.state_dim == 3 * 31
    rng = np.random.default_rng(0)
    obs = vec_env.reset()
    for _ in range(300):
        np.testing.assert_array_equal(vec_env.states[0], obs[:3].ravel())
        obs, _, dones, infos = vec_env.step(random_actions(vec_env, rng))
        if dones[0]:
            np.testing.assert_array_equal(
                infos[0]["terminal_state"], np.concatenate([i["terminal_observation"] for i in infos])
            )


def test_ma3po_trains_on_multiwalker_through_falls():
    """A smoke test of training through walkers falling (the env's state() breaks): it runs, counts joint steps,
    records the team episodes, and every parameter and loss stays finite."""
    from sb3_ma3po import MA3PO

    env = make_ma_vec_env(multiwalker, n_envs=2, seed=0)
    model = MA3PO("MlpPolicy", env, n_steps=128, batch_size=64, n_epochs=1, seed=0, device="cpu")
    with pytest.warns(UserWarning, match="state\\(\\) raised"):
        model.learn(512)
    assert model.num_timesteps == 512 and len(model.ep_info_buffer) > 0
    assert all(th.isfinite(p).all() for p in model.policy.parameters())
    losses = {k: v for k, v in model.logger.name_to_value.items() if k.startswith("train/") and k.endswith("loss")}
    assert "train/policy_gradient_loss" in losses and all(np.isfinite(v) for v in losses.values())


def test_bad_global_state_argument():
    with pytest.raises(ValueError, match="global_state must be one of"):
        make_ma_vec_env("PredatorPrey-3a", global_state="team")
    with pytest.raises(ValueError, match="global_state='env' but MultiAgentTestEnv has no state"):
        make_ma_vec_env(MultiAgentTestEnv, global_state="env", with_state=False)


# --- bad actions --------------------------------------------------------------------------------------
@pytest.mark.parametrize("shape", [(5, 2), (6,), (7, 2), (6, 3), (6, 1)])
def test_actions_of_the_wrong_shape_name_expected_and_received(shape):
    vec_env = make_ma_vec_env(MultiAgentTestEnv, n_envs=3, seed=0)  # 6 rows, act_dim 2
    vec_env.reset()
    received = re.escape(str(shape))
    with pytest.raises(ValueError, match=rf"shape \(num_envs, act_dim\) = \(6, 2\).*got shape {received}"):
        vec_env.step(np.zeros(shape, dtype=np.float32))


def test_non_finite_actions_name_their_rows(hopper):
    vec_env = hopper
    vec_env.reset()
    actions = np.zeros((6, 1), dtype=np.float32)
    actions[4] = np.nan
    actions[1] = np.inf
    with pytest.raises(ValueError, match=r"rows \[1, 4\] hold NaN or inf"):
        vec_env.step(actions)
    obs, _, _, _ = vec_env.step(np.zeros((6, 1), dtype=np.float32))  # nothing reached the env: it steps on normally
    assert np.isfinite(obs).all() and np.isfinite(vec_env.states).all()


# --- observe_state (HARL's setting) and reward_delay (LIRPG's protocol) ---------------------------------
def test_observe_state_gives_every_agent_the_state_and_its_id_through_resets():
    vec_env = make_ma_vec_env("MaMuJoCo-Hopper-3x1", n_envs=2, seed=0, observe_state=True, max_episode_steps=7)
    assert vec_env.observation_space.shape == (11 + 3,) and vec_env.state_dim == 11
    obs = vec_env.reset()
    rng = np.random.default_rng(0)
    for _ in range(20):
        for c in range(2):
            np.testing.assert_array_equal(obs[3 * c : 3 * c + 3, :11], np.repeat(vec_env.states[c][None], 3, axis=0))
            np.testing.assert_array_equal(obs[3 * c : 3 * c + 3, 11:], np.eye(3))
        obs, _, dones, infos = vec_env.step(random_actions(vec_env, rng))
        for row in np.flatnonzero(dones):
            np.testing.assert_array_equal(infos[row]["terminal_observation"][:11], infos[row]["terminal_state"])
    with pytest.raises(ValueError, match="observe_state=True needs an env with state"):
        make_ma_vec_env(MultiAgentTestEnv, observe_state=True, with_state=False)


@pytest.mark.parametrize("env_id, delay", [("PredatorPrey-3a", 20), ("MaMuJoCo-Hopper-3x1", 7)])
def test_delayed_rewards_are_paid_every_k_steps_and_at_the_end_with_unchanged_episode_sums(env_id, delay):
    def run(**kwargs):
        limit = {"max_episode_steps": 30} if env_id.startswith("MaMuJoCo") else {}
        vec_env = make_ma_vec_env(env_id, n_envs=4, seed=3, **limit, **kwargs)
        vec_env.reset()
        rng = np.random.default_rng(1)
        rewards, dones, returns = [], [], []
        for _ in range(150):
            _, r, d, infos = vec_env.step(random_actions(vec_env, rng))
            rewards.append(r)
            dones.append(d)
            returns += [info["episode"]["r"] for info in infos if "episode" in info]
        return np.array(rewards), np.array(dones), returns

    dense, dense_dones, dense_returns = run()
    delayed, delayed_dones, delayed_returns = run(reward_delay=delay)
    np.testing.assert_array_equal(dense_dones, delayed_dones)  # same seeds and actions: the same episodes
    assert len(delayed_returns) >= 4
    np.testing.assert_allclose(delayed_returns, dense_returns, rtol=1e-5)  # the sums are kept
    t_in_episode = np.zeros(dense.shape[1], dtype=int)
    for t in range(len(dense)):
        t_in_episode += 1
        paid = (t_in_episode % delay == 0) | delayed_dones[t]
        assert not delayed[t][~paid].any()  # nothing is paid between pay days
        t_in_episode[delayed_dones[t]] = 0
    assert np.abs(delayed).sum() > 0 and not np.array_equal(dense, delayed)
    for bad in (0, True, 2.0):  # True == 1 skipped the check and meant no delay
        with pytest.raises(ValueError, match=f"reward_delay must be a positive integer .*got {bad!r}"):
            make_ma_vec_env(env_id, reward_delay=bad)


# --- subprocess mode: SuperSuit's per-env wrappers, MaMuJoCo, worker errors ---------------------------------
def supersuit_wrapped_predator_prey():
    """SuperSuit stays the users' wrapper library: action clipping and frame stacking on the ParallelEnv."""
    import supersuit

    return supersuit.frame_stack_v1(supersuit.clip_actions_v0(PredatorPreyEnv()), 2)


def failing_env(fail_at: int = 3, failing_seeds: tuple[int, ...] | None = None):
    """Breaks from step ``fail_at`` of an episode on, if the episode's seed is one of ``failing_seeds`` (``None``:
    any); copy ``c`` of ``make_ma_vec_env(seed=s)`` is seeded ``s + c``."""
    env = MultiAgentTestEnv(episode_length=50)
    original_reset, original_step = env.reset, env.step
    seeds = []

    def reset(seed=None, options=None):
        seeds.append(seed)
        return original_reset(seed=seed, options=options)

    def step(actions):
        if (failing_seeds is None or (seeds and seeds[-1] in failing_seeds)) and env._t + 1 >= fail_at:
            raise RuntimeError(f"the env broke at step {fail_at}")
        return original_step(actions)

    env.reset, env.step = reset, step
    return env


@pytest.mark.parametrize(
    "env, kwargs",
    [(supersuit_wrapped_predator_prey, {}), ("MaMuJoCo-Hopper-3x1", {"max_episode_steps": 20}), ("MaMuJoCo-Humanoid-9_8", {})],
    ids=["supersuit-wrapped-predator-prey", "hopper", "humanoid"],
)
def test_subprocess_mode_equals_in_process_for_wrapped_and_mamujoco_envs(env, kwargs):
    """Observations, rewards, dones, global states and the episode-end infos of subprocess mode (copy 0 in this
    process, copies 1-2 in a worker) equal in-process mode's step for step: SuperSuit's wrappers on the env (frame
    stacking, action clipping), MaMuJoCo with time limits (Hopper) and with padding (Humanoid 9|8)."""
    envs = [make_ma_vec_env(env, n_envs=3, seed=5, num_cpus=cpus, **kwargs) for cpus in (0, 2)]
    if env is supersuit_wrapped_predator_prey:
        assert envs[0].observation_space.shape == (32,)  # the frames are stacked
    rng = np.random.default_rng(3)
    first = [vec.reset() for vec in envs]
    np.testing.assert_array_equal(first[0], first[1])
    ended = 0
    for _ in range(40):
        actions = random_actions(envs[0], rng) * 3  # beyond the bounds: the clipping wrapper / the layer clips
        outs = [vec.step(actions) for vec in envs]
        for a, b in zip(outs[0][:3], outs[1][:3]):
            np.testing.assert_array_equal(a, b)
        np.testing.assert_array_equal(envs[0].states, envs[1].states)
        for row in np.flatnonzero(outs[0][2]):
            ended += 1
            for key in ("terminal_observation", "terminal_state", "TimeLimit.truncated"):
                np.testing.assert_array_equal(outs[0][3][row][key], outs[1][3][row][key])
    assert ended > 0
    for vec in envs:
        vec.close()


def test_a_failing_env_in_a_worker_raises_in_the_main_process_with_its_message():
    # num_cpus=3: copy 0 in this process, copies 1 and 2 in two workers; only theirs break
    vec_env = make_ma_vec_env(functools.partial(failing_env, failing_seeds=(1, 2)), n_envs=3, seed=0, num_cpus=3)
    vec_env.reset()
    actions = np.zeros((6, 2), dtype=np.float32)
    vec_env.step(actions)
    with pytest.raises(RuntimeError, match=r"(?s)An env worker failed:.*the env broke at step 3"):
        for _ in range(3):
            vec_env.step(actions)
    vec_env.close()


def test_a_failing_env_of_the_in_process_share_raises_its_error_and_keeps_the_workers_in_step():
    """num_cpus=2 steps copy 0 in this process while the worker steps copy 1: copy 0's error is raised as in
    process mode, after the worker's answer to the same step was collected, so the env still resets and steps."""
    vec_env = make_ma_vec_env(functools.partial(failing_env, fail_at=2, failing_seeds=(0,)), n_envs=2, seed=0, num_cpus=2)
    vec_env.reset()
    actions = np.zeros((4, 2), dtype=np.float32)
    vec_env.step(actions)
    with pytest.raises(RuntimeError, match=r"^the env broke at step 2$"):
        vec_env.step(actions)
    vec_env.seed(5)  # seeds 5 and 6: neither copy breaks
    reference = make_ma_vec_env(MultiAgentTestEnv, n_envs=2, seed=5, episode_length=50)
    np.testing.assert_array_equal(vec_env.reset(), reference.reset())
    np.testing.assert_array_equal(vec_env.step(actions)[0], reference.step(actions)[0])
    vec_env.close()


def exiting_in_workers_env():
    """Builds in the main process, exits at once in a worker (as a crash or a kill would)."""
    import multiprocessing
    import os

    if multiprocessing.parent_process() is not None:
        os._exit(3)
    return MultiAgentTestEnv()


def test_a_worker_that_dies_without_a_word_raises_naming_its_exit_code():
    vec_env = make_ma_vec_env(exiting_in_workers_env, n_envs=2, seed=0, num_cpus=2)
    with pytest.raises(RuntimeError, match=r"An env worker \(pid \d+\) exited with code 3 before answering"):
        vec_env.reset()
    vec_env.close()


def test_subprocess_mode_takes_lambdas_and_closures_as_env_factories():
    """Factories travel to the workers with cloudpickle (as in SB3's SubprocVecEnv): pickle refused a lambda and
    PettingZoo's own ``parallel_env`` with a keyword (a closure), the natural way to pass an MPE env."""
    from mpe2 import simple_spread_v4

    for factory in (
        lambda: MultiAgentTestEnv(obs_dims=(3, 4), act_dims=(2, 2)),
        functools.partial(simple_spread_v4.parallel_env, continuous_actions=True, max_cycles=5),
    ):
        envs = [make_ma_vec_env(factory, n_envs=2, seed=3, num_cpus=cpus) for cpus in (0, 2)]
        first = [env.reset() for env in envs]
        np.testing.assert_array_equal(first[0], first[1])
        rng = np.random.default_rng(0)
        for _ in range(6):  # across an episode end (5 cycles)
            actions = random_actions(envs[0], rng)
            (obs_a, rew_a, done_a, _), (obs_b, rew_b, done_b, _) = (env.step(actions) for env in envs)
            np.testing.assert_array_equal(obs_a, obs_b)
            np.testing.assert_array_equal(rew_a, rew_b)
            np.testing.assert_array_equal(done_a, done_b)
        assert envs[1]._vec._processes and all(p.is_alive() for p in envs[1]._vec._processes)
        for env in envs:
            env.close()


def test_a_factory_that_cannot_be_sent_leaves_no_workers_or_shared_memory():
    import os
    import threading

    lock = threading.Lock()

    def shared_memory_blocks():
        return {name for name in os.listdir("/dev/shm") if name.startswith("psm_")}

    before = shared_memory_blocks()
    with pytest.raises(TypeError, match=r"cannot pickle '_thread\.lock' object"):
        make_ma_vec_env(lambda: (lock, MultiAgentTestEnv())[1], n_envs=2, num_cpus=2)
    assert shared_memory_blocks() == before  # they were left for the resource tracker to warn about at exit


def test_closing_stops_the_workers():
    vec_env = make_ma_vec_env("PredatorPrey-3a", n_envs=2, seed=0, num_cpus=2)
    vec_env.reset()
    processes = list(vec_env._vec._processes)
    assert all(p.is_alive() for p in processes)
    vec_env.close()
    assert not any(p.is_alive() for p in processes)


def test_env_kwargs_as_a_dict_as_in_sb3s_make_vec_env():
    """SB3's ``make_vec_env(..., env_kwargs=dict(...))`` habit: the dict reached the env as one argument named
    ``env_kwargs`` and failed deep in Gymnasium ("unexpected keyword argument 'env_kwargs'")."""
    as_dict = make_ma_vec_env("MaMuJoCo-Hopper-3x1", seed=0, env_kwargs={"agent_obsk": 0, "max_episode_steps": 7})
    as_keywords = make_ma_vec_env("MaMuJoCo-Hopper-3x1", seed=0, agent_obsk=0, max_episode_steps=7)
    mixed = make_ma_vec_env("MaMuJoCo-Hopper-3x1", seed=0, env_kwargs={"agent_obsk": 0}, max_episode_steps=7)
    default = make_ma_vec_env("MaMuJoCo-Hopper-3x1", seed=0)
    assert as_dict.observation_space.shape == as_keywords.observation_space.shape == mixed.observation_space.shape
    assert as_dict.observation_space.shape != default.observation_space.shape  # agent_obsk 0 observes less
    for env in (as_dict, as_keywords, mixed):
        env.reset()
        steps = 0
        while True:  # the 7-step limit ends the episode (a hopper that does nothing does not fall in 7 steps)
            _, _, dones, _ = env.step(np.zeros((env.num_envs, *env.action_space.shape)))
            steps += 1
            if dones.any():
                break
        assert steps == 7
        env.close()
    default.close()
    with pytest.raises(ValueError, match=r"agent_obsk given both in env_kwargs and as keyword arguments"):
        make_ma_vec_env("MaMuJoCo-Hopper-3x1", env_kwargs={"agent_obsk": 0}, agent_obsk=1)
    with pytest.raises(ValueError, match=r"env_kwargs must be a dict of the env's keyword arguments or None, got 'x'"):
        make_ma_vec_env("MaMuJoCo-Hopper-3x1", env_kwargs="x")
