"""Env ids and the continuous predator-prey of FACMAC."""

from __future__ import annotations

import collections
import copy
import functools

import gymnasium
import mujoco
import numpy as np
import pytest
from gymnasium.envs.registration import parse_env_id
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


def assert_same_infos(ours: dict, reference: dict) -> None:
    assert ours.keys() == reference.keys()
    for agent in reference:
        assert ours[agent].keys() == reference[agent].keys()
        for key, value in reference[agent].items():
            np.testing.assert_array_equal(ours[agent][key], value, err_msg=f"info[{agent!r}][{key!r}]")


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


def run_lockstep(ours: MaMuJoCoEnv, reference: MultiAgentMujocoEnv, n_steps: int, seed: int = 3) -> collections.Counter:
    """Step both envs with the same seeds and actions; everything they return must be bit-identical."""
    assert ours.possible_agents == reference.possible_agents
    for agent in reference.possible_agents:
        assert ours.observation_space(agent) == reference.observation_space(agent)
        assert ours.action_space(agent) == reference.action_space(agent)
    if reference.agent_obsk is not None:
        pin_tie_order(reference, ours)
    rng = np.random.default_rng(seed)
    ends: collections.Counter = collections.Counter()
    for episode_seed in (seed, None):
        observations, infos = ours.reset(seed=episode_seed)
        ref_observations, ref_infos = reference.reset(seed=episode_seed)
        for agent in reference.possible_agents:
            assert_bit_identical(observations[agent], ref_observations[agent], f"reset observation of {agent}")
        assert_same_infos(infos, ref_infos)
        assert_bit_identical(ours.state(), reference.state(), "state() after reset")
        for t in range(n_steps):
            actions = {a: rng.uniform(-1.0, 1.0, reference.action_space(a).shape).astype(np.float32) for a in reference.agents}
            observations, rewards, terminations, truncations, infos = ours.step(actions)
            ref_observations, ref_rewards, ref_terminations, ref_truncations, ref_infos = reference.step(actions)
            for agent in reference.possible_agents:
                assert_bit_identical(observations[agent], ref_observations[agent], f"step {t}: observation of {agent}")
            assert rewards == ref_rewards and terminations == ref_terminations and truncations == ref_truncations
            assert_same_infos(infos, ref_infos)
            assert_bit_identical(ours.state(), reference.state(), f"step {t}: state()")
            assert ours.agents == reference.agents
            if not reference.agents:
                ends["terminated" if any(ref_terminations.values()) else "truncated"] += 1
                observations, infos = ours.reset()
                ref_observations, ref_infos = reference.reset()
                for agent in reference.possible_agents:
                    assert_bit_identical(observations[agent], ref_observations[agent], f"auto-reset observation of {agent}")
                assert_bit_identical(ours.state(), reference.state(), "state() after a reset")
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
_LOCKSTEP_CASES = [
    *(pytest.param(s, c, k, id=f"{s}-{c}-obsk{k}") for s, c in _SHIPPED for k in (0, 1, 2)),
    *(pytest.param(s, c, None, id=f"{s}-{c}-obskNone") for s, c in (("Hopper", "3x1"), ("Ant", "4x2"), ("Reacher", "2x1"))),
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
    ends = run_lockstep(ours, reference, n_steps=150 if falls else 45)
    assert ends["terminated" if falls else "truncated"] >= 1, ends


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
