"""The off-policy baselines: CEM, the monotonic mixer, target updates, the replay buffer, save/load, learning."""

from __future__ import annotations

import copy
import pickle

import numpy as np
import pytest
import torch as th

from sb3_ma3po import COMIX, COVDN, MADDPG, EvalCallback, FacMADDPG, evaluate_policy, make_ma_vec_env
from sb3_ma3po.common.evaluation import RandomMultiAgentPolicy
from sb3_ma3po.common.off_policy.cem import _cem_argmax_reference, cem_argmax, cem_noise
from sb3_ma3po.common.off_policy.mixers import QMixer, VDNMixer
from sb3_ma3po.envs.testing import MultiAgentTestEnv

BASELINES = [MADDPG, FacMADDPG, COVDN, COMIX]


def small(cls, env, **kwargs):
    return cls("MlpPolicy", env, learning_starts=64, batch_size=32, buffer_size=10_000, seed=0, device="cpu", **kwargs)


# --- CEM and mixers ---------------------------------------------------------------------------------
def test_cem_finds_the_maximiser_of_a_concave_function_within_bounds():
    centres = th.tensor([[0.3, -0.6], [-0.2, 0.1], [0.9, 0.0]])  # three problems, 2-d actions, inside the box

    def score(u):  # candidates (3, n, 2), or (n, 2) shared by the three problems
        return -((u - centres.unsqueeze(-2)) ** 2).sum(-1)

    fine = cem_noise(n_iterations=8, n_samples=256, act_dim=2)
    found = cem_argmax(score, tuple(centres.shape), fine, n_elites=16)
    np.testing.assert_allclose(found.numpy(), centres.numpy(), atol=0.02)
    outside = th.tensor([[2.0, -3.0]])  # the maximiser over the box is its corner
    corner = cem_argmax(lambda u: -((u - outside.unsqueeze(-2)) ** 2).sum(-1), (1, 2), fine, n_elites=16)
    assert (corner.abs() <= 1).all()
    np.testing.assert_allclose(corner.numpy(), [[1.0, -1.0]], atol=0.02)
    # FACMAC's budget (64 / 6 / 2) is coarser but still much better than a random action
    coarse = cem_argmax(score, tuple(centres.shape), cem_noise(2, 64, 2), n_elites=6)
    assert ((coarse - centres) ** 2).sum(-1).max() < 0.05


@pytest.mark.parametrize(("n_iterations", "n_elites"), [(1, 6), (2, 6), (3, 1), (4, 16)])
def test_cem_is_the_candidates_first_cem_it_replaced(n_iterations, n_elites):
    """The batched CEM (a problem's candidates together, the first iteration's scored once) is the same search as the
    straightforward one (candidates first): same elites, same refits, same pick, on a score with many local optima."""
    th.manual_seed(0)
    centres, freqs = th.rand(4, 5, 3) * 2 - 1, th.rand(4, 5, 3) * 6 + 1  # 20 problems, 3-d actions

    def score(u, centres, freqs):
        return (th.cos(freqs * (u - centres)) - (u - centres) ** 2).sum(-1)

    noise = cem_noise(n_iterations, 64, 3)
    new = cem_argmax(lambda u: score(u, centres.unsqueeze(-2), freqs.unsqueeze(-2)), (4, 5, 3), noise, n_elites)
    old = _cem_argmax_reference(lambda u: score(u, centres, freqs), (4, 5, 3), noise, n_elites)
    assert new.shape == (4, 5, 3) and (new.abs() <= 1).all()
    np.testing.assert_allclose(new.numpy(), old.numpy(), rtol=0, atol=1e-6)
    assert not th.allclose(new, th.tanh(noise[0, 0]).expand_as(new), atol=1e-3)  # it did search


def cem_model(cls, env_id: str, share_parameters: bool, **policy_kwargs):
    """A model whose online and target Q-networks are trained a little apart, and real observations of its buffer."""
    env = make_ma_vec_env(env_id, n_envs=2, seed=0)
    model = cls(
        "MlpPolicy", env, learning_starts=50, batch_size=50, buffer_size=1000, tau=0.05, train_freq=5, seed=0,
        device="cpu", share_parameters=share_parameters, policy_kwargs=policy_kwargs,
    )  # fmt: skip
    model.learn(110)  # 6 gradient steps, from joint step 60 on
    obs = th.as_tensor(model.replay_buffer.observations[: model.replay_buffer.pos])  # (110, n_agents, obs_dim)
    return model, obs


@pytest.mark.parametrize("act_dims", [(2, 1), (2, 2)], ids=["padded-actions", "equal-actions"])
@pytest.mark.parametrize("block_rows", [48, 4096], ids=["blocks-of-3-problems", "one-block"])  # 28 = 9 x 3 + 1
# (with ONEDNN_MIN_ROWS 16 below, every block of both sizes goes through oneDNN, down to one problem's 16 rows)
@pytest.mark.parametrize("share_parameters", [True, False], ids=["shared", "unshared"])
@pytest.mark.parametrize(
    "activation_fn", [th.nn.ReLU, th.nn.Tanh, th.nn.ELU], ids=lambda fn: fn.__name__
)  # in place (ReLU, Tanh) or not; oneDNN fuses ReLU and Tanh, not ELU
@pytest.mark.parametrize("onednn", [True, False], ids=["onednn", "addmm"])
def test_candidate_scorer_gives_the_q_networks_values(
    share_parameters, activation_fn, block_rows, act_dims, onednn, monkeypatch
):
    """The split first layer (observation part once, action part per candidate) computes ``Q^a(z^a, u)`` of the whole
    network, padded action dimensions (agent_1 has 1 of 2) masked, for per-problem and for shared candidates, whether
    the candidates go through the network in one block or in many (the last one shorter), one agent at a time
    (unshared parameters or padded actions) or all agents' problems together (shared, equal actions: blocks then
    straddle agents, 56 problems in blocks of 3), with the hidden layer through oneDNN (its activation fused) or
    through ``addmm`` (the path without oneDNN)."""
    from sb3_ma3po.covdn import policies as covdn_policies
    from sb3_ma3po.covdn.policies import CandidateScorer, Workspace

    if onednn and not covdn_policies.ONEDNN_LINEAR:
        pytest.skip("this PyTorch has no oneDNN linear")
    monkeypatch.setattr(covdn_policies, "ONEDNN_LINEAR", onednn)
    monkeypatch.setattr(covdn_policies, "ONEDNN_MIN_ROWS", 16)  # the test's blocks are small
    env = make_ma_vec_env(MultiAgentTestEnv, n_envs=1, seed=0, obs_dims=(3, 5), act_dims=act_dims)
    policy = small(COMIX, env, share_parameters=share_parameters, policy_kwargs={"activation_fn": activation_fn}).policy
    th.manual_seed(0)
    for net in (policy.q_net, policy.q_net_target):
        for p in net.parameters():
            p.data.normal_(0.0, 0.5)  # agent biases, per-agent weights and all: nothing zero, online != target
    obs = th.randn(7, 4, 2, 5)  # (..., n_agents, obs_dim), two leading dims
    candidates = th.rand(2, 28, 16, 2) * 2 - 1  # (n_agents, n_obs, n_samples, act_dim), agent-major
    for target in (False, True):
        q_net = policy.q_net_target if target else policy.q_net
        with th.no_grad():
            scorer = CandidateScorer(q_net, obs, policy.action_mask, Workspace(), block_rows=block_rows)
            assert scorer.problem_shape == (2, 28, 2)
            # after the first layer: its activation, the hidden layer with its activation, the output layer
            first_activation, hidden, output = scorer.layers[0]
            assert isinstance(first_activation, activation_fn) and isinstance(hidden.activation, activation_fn)
            assert (hidden.onednn_weight is not None) == onednn and output.onednn_weight is None
            assert hidden.onednn_activation == {th.nn.ReLU: "relu", th.nn.Tanh: "tanh"}.get(activation_fn, "none")
            per_problem = scorer(candidates).clone()
            if onednn:  # every block under the threshold: the addmm path, the same values
                monkeypatch.setattr(covdn_policies, "ONEDNN_MIN_ROWS", 10**9)
                th.testing.assert_close(scorer(candidates), per_problem, rtol=1e-5, atol=1e-5)
                monkeypatch.setattr(covdn_policies, "ONEDNN_MIN_ROWS", 16)
            shared = scorer(candidates[0, 0]).clone()  # (n_samples, act_dim) for every agent and observation
            flat_obs = obs.reshape(28, 2, 5).transpose(0, 1).unsqueeze(2).expand(2, 28, 16, 5)  # agent-major too
            expected = policy.agent_q(flat_obs.transpose(0, 2), candidates.transpose(0, 2), target).transpose(0, 2)
            expected_shared = policy.agent_q(
                flat_obs.transpose(0, 2), candidates[0, 0].expand(2, 28, 16, 2).transpose(0, 2), target
            ).transpose(0, 2)
        th.testing.assert_close(per_problem, expected, rtol=1e-5, atol=1e-5)
        th.testing.assert_close(shared, expected_shared, rtol=1e-5, atol=1e-5)
        assert per_problem.std() > 0.1  # the values do depend on the candidates
        assert len(scorer.groups) == (1 if share_parameters and act_dims == (2, 2) else 2)
        if act_dims == (2, 1):  # a padded action dimension changes nothing
            padded = candidates.clone()
            padded[1, ..., 1] = 5.0
            with th.no_grad():
                th.testing.assert_close(scorer(padded)[1], per_problem[1])


@pytest.mark.parametrize("share_parameters", [True, False], ids=["shared", "unshared"])
@pytest.mark.parametrize(
    ("cls", "env_id"),
    [(COVDN, "PredatorPrey-3a"), (COMIX, "MaMuJoCo-Hopper-3x1"), (COVDN, MultiAgentTestEnv)],
    ids=["covdn-predator-prey", "comix-hopper", "covdn-padded-actions"],
)
def test_batched_cem_greedy_actions_are_the_old_computations(cls, env_id, share_parameters):
    """Greedy actions of the batched CEM equal those of the computation it replaced (the whole Q-network on the
    observation concatenated to every candidate) on real observations, online and target networks.

    The two round their Q-values differently (~1e-7), so where two candidates tie within rounding the CEM may
    choose the other one: at the last argmax (near the optimum ``Q^a`` is flat; both actions then have the same
    value) or at the elites' boundary (the 6th and 7th candidates of the first iteration; the second iteration
    then searches a slightly different Gaussian). Measured on 57,600 problems (Hopper and predator-prey, shared
    and unshared, 4 training stages): 15 differ by more than 1e-5, 14 last-argmax ties (values equal to 1e-6
    relative) and one elite tie (gap 6e-8). The test allows a difference only as such a tie, in at most 1% of the
    problems."""
    model, obs = cem_model(cls, env_id, share_parameters)
    if env_id is MultiAgentTestEnv:  # its observations count steps (hundreds): every greedy action would saturate alike
        obs = obs / obs.abs().amax(dim=(0, 1)).clamp_min(1.0)
    policy = model.policy
    n_elites, first = policy.cem["n_elites"], th.tanh(policy.cem_noise[0])  # the first iteration's candidates
    for target in (False, True):
        new = policy.greedy_scaled_actions(obs, target)
        old = policy._greedy_scaled_actions_reference(obs, target)
        assert new.shape == old.shape == (*obs.shape[:-1], policy.act_dim)
        assert new.std(dim=0).amax() > 0.05  # the answers differ between observations: a comparison of something
        differ = (new - old).abs().amax(-1) > 1e-5  # (n_obs, n_agents)
        assert differ.float().mean() <= 0.01, differ.sum()
        with th.no_grad():
            q_new, q_old = policy.agent_q(obs, new, target), policy.agent_q(obs, old, target)
            n = len(first)
            first_scores = policy.agent_q(obs.expand(n, *obs.shape), first[:, None, None].expand(n, *new.shape), target)
        last_tie = th.isclose(q_new, q_old, rtol=1e-5, atol=1e-6)
        ranked = first_scores.sort(dim=0, descending=True).values
        elite_tie = ranked[n_elites - 1] - ranked[n_elites] <= 1e-5 * ranked.abs().amax(0) + 1e-6
        assert (~differ | last_tie | elite_tie).all(), (new - old)[differ & ~last_tie & ~elite_tie]
        # the last call's buffers were the largest: a smaller batch afterwards gets the same actions
        np.testing.assert_allclose(policy.greedy_scaled_actions(obs[:5], target).numpy(), new[:5].numpy(), atol=1e-6)
    assert not th.allclose(policy.greedy_scaled_actions(obs), policy.greedy_scaled_actions(obs, target=True))


def test_the_cem_scorer_uses_onednn_only_where_it_may():
    """oneDNN's linear only for float32 on the CPU with ``torch.backends.mkldnn.enabled`` (PyTorch's switch for its
    oneDNN paths); the output layer of one unit always through ``addmm``."""
    from sb3_ma3po.covdn import policies as covdn_policies

    if not covdn_policies.ONEDNN_LINEAR:
        pytest.skip("this PyTorch has no oneDNN linear")
    policy = small(COVDN, make_ma_vec_env("PredatorPrey-3a", n_envs=1, seed=0)).policy
    obs = th.randn(4, policy.n_agents, policy.obs_dim)

    def hidden_onednn(q_net, obs):
        scorer = covdn_policies.CandidateScorer(q_net, obs, policy.action_mask, covdn_policies.Workspace())
        hidden, output = [layer for layer in scorer.layers[0] if isinstance(layer, covdn_policies.ScorerLinear)]
        assert output.onednn_weight is None
        return hidden.onednn_weight is not None

    assert hidden_onednn(policy.q_net, obs)
    th.backends.mkldnn.enabled = False  # (its flags() context manager also sets TF32 and warns)
    try:
        assert not hidden_onednn(policy.q_net, obs)
    finally:
        th.backends.mkldnn.enabled = True
    assert not hidden_onednn(copy.deepcopy(policy.q_net).double(), obs.double())


@pytest.mark.parametrize("cls", [COVDN, COMIX])
def test_cem_greedy_actions_are_deterministic_and_leave_the_global_rng_alone(cls, tmp_path):
    env = make_ma_vec_env("PredatorPrey-3a", n_envs=3, seed=0)
    model = small(cls, env)
    obs = env.reset()
    th.manual_seed(123)
    np.random.seed(123)
    torch_state, numpy_state = th.get_rng_state(), np.random.get_state()
    first, _ = model.predict(obs, deterministic=True)
    again, _ = model.predict(obs, deterministic=True)
    np.testing.assert_array_equal(first, again)
    # the same observation in another batch (alone, or behind other copies) gets the same action
    alone, _ = model.predict(obs[3:6], deterministic=True)
    np.testing.assert_allclose(alone, first[3:6], rtol=1e-5, atol=1e-6)  # float rounding of another batch shape
    assert th.equal(th.get_rng_state(), torch_state)
    assert all(np.array_equal(a, b) for a, b in zip(np.random.get_state()[1:3], numpy_state[1:3]))
    # and a saved model acts the same after loading
    model.save(tmp_path / "model.zip")
    loaded = cls.load(tmp_path / "model.zip", device="cpu")
    np.testing.assert_array_equal(loaded.predict(obs, deterministic=True)[0], first)


def test_qmix_mixer_is_monotonic_in_every_agent_utility():
    th.manual_seed(0)
    for hypernet_layers in (1, 2):
        mixer = QMixer(n_agents=3, state_dim=7, embed_dim=16, hypernet_layers=hypernet_layers)
        agent_qs = th.randn(512, 3, requires_grad=True)
        states = th.randn(512, 7) * 3
        grads = th.autograd.grad(mixer(agent_qs, states).sum(), agent_qs)[0]
        assert (grads >= 0).all() and (grads > 0).any()
    vdn = VDNMixer()
    assert th.equal(vdn(th.tensor([[1.0, 2.0, 3.0]]), None), th.tensor([6.0]))


# --- algorithms -------------------------------------------------------------------------------------
def online_target_pairs(model) -> list[tuple[th.nn.Module, th.nn.Module]]:
    if isinstance(model, MADDPG):
        return [(model.actor, model.actor_target), (model.critic, model.critic_target)]
    return [(model.q_net, model.q_net_target), (model.mixer, model.mixer_target)]


@pytest.mark.parametrize("cls", BASELINES)
def test_every_gradient_step_moves_every_target_network_by_tau(cls, predator_prey):
    model = small(cls, predator_prey, tau=0.05)
    model.learn(64)  # fills the buffer up to learning_starts; no training yet
    assert model._n_updates == 0
    pairs = online_target_pairs(model)
    for _, target in pairs:
        for p in target.parameters():
            p.data.add_(1.0)  # make every target differ from its online network
    targets_before = [[p.detach().clone() for p in target.parameters()] for _, target in pairs]
    model.train(gradient_steps=1, batch_size=32)
    assert sum(len(before) for before in targets_before) >= 4  # (VDN's mixer has no parameters)
    for (online, target), before in zip(pairs, targets_before):
        for old, new, source in zip(before, target.parameters(), online.parameters()):
            th.testing.assert_close(new, 0.95 * old + 0.05 * source.detach())  # Polyak after the step
            assert not th.equal(new, old)


def test_soft_update_is_sb3s_polyak_update_bit_for_bit(predator_prey):
    """The two-kernel Polyak step against SB3's per-parameter one, on the critic of MADDPG (8 parameters)."""
    import copy

    from stable_baselines3.common.utils import polyak_update

    model = small(MADDPG, predator_prey, tau=0.013)
    online, target = model.critic, model.critic_target
    for p in target.parameters():
        p.data.normal_()
    reference = copy.deepcopy(target)
    polyak_update(online.parameters(), reference.parameters(), 0.013)
    model._soft_update(online, target)
    assert len(list(target.parameters())) >= 4
    for ours, sb3 in zip(target.parameters(), reference.parameters()):
        assert th.equal(ours, sb3)


@pytest.mark.parametrize("cls", BASELINES)
def test_joint_step_counting_training_and_logging(cls, predator_prey):
    env = predator_prey
    model = small(cls, env, train_freq=5, gradient_steps=2)
    model.learn(200)
    assert model.num_timesteps == 200 and model.replay_buffer.pos == 200  # joint transitions, not rows
    trainings = [t for t in range(10, 201, 10) if t > 64]  # every 5 env steps = 10 joint steps, once past 64
    assert model._n_updates == 2 * len(trainings)
    assert len(model.ep_info_buffer) == 200 // 25  # team episodes: 100 steps per copy


def test_replay_buffer_is_truncation_aware():
    env = make_ma_vec_env(MultiAgentTestEnv, n_envs=1, seed=0, episode_length=3, leave_at={})
    model = small(COVDN, env)
    model.learn(6)
    buffer = model.replay_buffer
    np.testing.assert_array_equal(buffer.dones[:6], 0.0)  # both episodes ended by their time limit
    np.testing.assert_array_equal(buffer.rewards[:6], [1, 2, 3, 1, 2, 3])  # the team reward t at step t
    # the last transition of an episode keeps the terminal observation / state, not the reset one
    assert buffer.next_states[2, 0] == 3 and buffer.states[3, 0] == 0
    assert buffer.next_observations[2, 0, 0] == buffer.observations[2, 0, 0] + 1
    terminating = make_ma_vec_env(
        MultiAgentTestEnv, n_envs=1, seed=0, obs_dims=(2,), act_dims=(1,), episode_length=5, leave_at={0: 2}
    )
    model = small(COVDN, terminating)
    model.learn(4)
    np.testing.assert_array_equal(model.replay_buffer.dones[:4], [0, 1, 0, 1])  # the only agent left: terminated


def test_a_replay_buffer_of_another_team_is_refused_and_the_current_one_kept(tmp_path, hopper, predator_prey):
    """It loaded, then the first gradient step failed with a numpy shape error; a buffer of the same team from
    another algorithm of the package loads (the same format)."""
    source = small(MADDPG, predator_prey)
    source.learn(16)
    source.save_replay_buffer(tmp_path / "predator_prey.pkl")
    model = small(MADDPG, hopper)
    model.learn(16)
    before = model.replay_buffer
    with pytest.raises(
        ValueError,
        match=r"predator_prey\.pkl' is of another team: .* = \(3, \(16,\), 2, 48\), this model's \(3, \(9,\), 1, 11\)",
    ):
        model.load_replay_buffer(tmp_path / "predator_prey.pkl")
    assert model.replay_buffer is before and model.replay_buffer.size() == 16
    other = small(COMIX, make_ma_vec_env("PredatorPrey-3a", n_envs=1, seed=1))
    other.load_replay_buffer(tmp_path / "predator_prey.pkl")
    np.testing.assert_array_equal(other.replay_buffer.observations, source.replay_buffer.observations)


def test_a_failed_replay_buffer_save_keeps_the_previous_file(tmp_path, predator_prey, monkeypatch):
    """SB3's save truncated the previous file (an interrupt mid-pickle left 7 bytes of an 800 KB buffer)."""
    model = small(MADDPG, predator_prey)
    model.learn(16)
    path = tmp_path / "buffer.pkl"
    model.save_replay_buffer(path)
    before = path.read_bytes()
    model.learn(16, reset_num_timesteps=False)

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    with monkeypatch.context() as patch:
        patch.setattr(pickle, "dump", interrupted)
        with pytest.raises(KeyboardInterrupt):
            model.save_replay_buffer(path)
    model.replay_buffer.unpicklable = lambda: None  # a pickling error half-way through the buffer
    with pytest.raises((pickle.PicklingError, AttributeError)):
        model.save_replay_buffer(path)
    assert path.read_bytes() == before and sorted(p.name for p in tmp_path.iterdir()) == ["buffer.pkl"]
    del model.replay_buffer.unpicklable
    model.save_replay_buffer(tmp_path / "no_suffix")  # SB3's default suffix
    with open(tmp_path / "no_suffix.pkl", "rb") as file:
        assert pickle.load(file).size() == 32


def test_a_failed_replay_buffer_load_keeps_the_current_buffer(tmp_path, predator_prey):
    """A pickle that is not a replay buffer failed SB3's assert after replacing the model's buffer with it."""
    model = small(MADDPG, predator_prey)
    model.learn(16)
    before = model.replay_buffer
    with open(tmp_path / "not_a_buffer.pkl", "wb") as file:
        pickle.dump({"observations": None}, file)
    with pytest.raises(AssertionError):
        model.load_replay_buffer(tmp_path / "not_a_buffer.pkl")
    assert model.replay_buffer is before
    model.learn(8, reset_num_timesteps=False)  # and it still trains
    assert model.replay_buffer.size() == 24


@pytest.mark.parametrize("cls", BASELINES)
@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"train_freq": 0}, r"train_freq must be .* got 0"),  # SB3's collect loop never ended
        ({"train_freq": (0, "episode")}, r"train_freq must be .* got \(0, 'episode'\)"),
        ({"train_freq": (1, "epoch")}, r"train_freq must be .* 'step' \| 'episode'"),
        ({"train_freq": (4,)}, r"train_freq must be .* got \(4,\)"),  # was: not enough values to unpack
        ({"train_freq": (4, "step", 1)}, r"train_freq must be .* got \(4, 'step', 1\)"),  # too many values to unpack
        ({"batch_size": 0}, r"batch_size must be an integer >= 1, got 0"),  # MADDPG trained on NaN losses
        ({"buffer_size": 0}, r"buffer_size must be an integer >= 1, got 0"),
        ({"learning_starts": -1}, r"learning_starts must be an integer >= 0, got -1"),
        ({"policy_kwargs": {"net_arch": {"pi": [64], "qf": [64]}}}, r"net_arch of \w+Policy: expected a list"),
        ({"batch_size": 16.5}, r"batch_size must be an integer >= 1, got 16.5"),
        ({"tau": 2}, r"tau must be a finite number in \(0, 1\], got 2"),
        ({"tau": -1}, r"tau must be a finite number in \(0, 1\]"),
        ({"gamma": 1.5}, r"gamma must be a finite number in \[0, 1\]"),
        ({"exploration_noise": float("nan")}, r"exploration_noise must be a finite number >= 0, got nan"),  # was: off
        ({"exploration_noise": "0.1"}, r"exploration_noise must be a finite number >= 0, got '0.1'"),
        ({"max_grad_norm": -1}, r"max_grad_norm must be a number > 0"),
        ({"gradient_steps": -2}, r"gradient_steps must be an integer >= 0, or -1"),
        ({"share_parameters": "no"}, r"share_parameters must be True or False, got 'no'"),
        ({"policy_kwargs": {"share_parameters": False}}, r"'share_parameters' is an argument of \w+ itself"),
    ],
)
def test_bad_sizes_and_net_arch_are_rejected_naming_the_argument(cls, kwargs, message, predator_prey):
    with pytest.raises(ValueError, match=message):
        cls("MlpPolicy", predator_prey, **kwargs)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"cem_samples": 0}, r"cem_samples must be a positive integer, got 0"),
        ({"cem_iterations": 1.5}, r"cem_iterations must be a positive integer"),
        ({"cem_elites": 65}, r"cem_elites must be an integer from 1 to cem_samples \(64\), got 65"),
    ],
)
def test_bad_cem_sizes_are_rejected_naming_them(kwargs, message, predator_prey):
    with pytest.raises(ValueError, match=message):
        COVDN("MlpPolicy", predator_prey, policy_kwargs=kwargs)


@pytest.mark.parametrize("cls", [FacMADDPG, COMIX])
@pytest.mark.parametrize(
    ("mixer_kwargs", "message"),
    [
        ({"embed_dim": 0}, r"embed_dim must be a positive integer \(mixer_kwargs: .*\), got 0"),  # was: Q_tot = V(s)
        ({"hypernet_embed": 0}, r"hypernet_embed must be a positive integer \(mixer_kwargs: .*\), got 0"),
        ({"embed_dim": 8.5}, r"embed_dim must be a positive integer .* got 8.5"),  # was: a TypeError of torch.empty
        ({"hypernet_layers": 3}, r"hypernet_layers \(mixer_kwargs\) must be 1 or 2, got 3"),
    ],
)
def test_bad_mixer_sizes_are_rejected_naming_them(cls, mixer_kwargs, message, predator_prey):
    with pytest.raises(ValueError, match=message):
        cls("MlpPolicy", predator_prey, policy_kwargs={"mixer_kwargs": mixer_kwargs})


@pytest.mark.parametrize("cls", BASELINES)
def test_a_model_without_an_env_is_refused_naming_env(cls, tmp_path, predator_prey):
    """env=None failed a bare assert in _setup_model (SB3's TD3: an AttributeError); load without an env still works."""
    with pytest.raises(ValueError, match=rf"env: {cls.__name__} needs a multi-agent env .* got None"):
        cls("MlpPolicy", None)
    small(cls, predator_prey).save(tmp_path / "model")
    assert cls.load(tmp_path / "model").n_agents == 3


def test_a_policy_setting_fixed_by_the_algorithm_is_refused_in_policy_kwargs(predator_prey):
    """MADDPG is FacMADDPG with another critic: policy_kwargs may not change it (was: a TypeError of Python's)."""
    with pytest.raises(ValueError, match=r"policy_kwargs: MADDPG fixes its policy's 'critic' to 'centralized'"):
        MADDPG("MlpPolicy", predator_prey, policy_kwargs={"critic": "factored"})


@pytest.mark.parametrize("cls", [MADDPG, COVDN])
def test_mixer_kwargs_of_an_algorithm_without_a_mixer_are_refused(cls, predator_prey):
    """MADDPG's critic and COVDN's sum have no mixer: the sizes were silently ignored."""
    message = r"mixer_kwargs: (MADDPG's .* no mixer|COVDN's mixer is a sum) .* got \{'embed_dim': 32\}"
    with pytest.raises(ValueError, match=message):
        cls("MlpPolicy", predator_prey, policy_kwargs={"mixer_kwargs": {"embed_dim": 32}})
    cls("MlpPolicy", predator_prey, policy_kwargs={"mixer_kwargs": {}})  # nothing to ignore


def test_off_policy_load_overrides_are_checked(tmp_path, predator_prey):
    small(MADDPG, predator_prey).save(tmp_path / "model.zip")
    with pytest.raises(ValueError, match="train_freq must be"):
        MADDPG.load(tmp_path / "model.zip", env=predator_prey, train_freq=0)
    with pytest.raises(ValueError, match="tau must be"):
        MADDPG.load(tmp_path / "model.zip", env=predator_prey, custom_objects={"tau": 5.0})
    loaded = MADDPG.load(tmp_path / "model.zip", env=predator_prey)  # the saved TrainFreq (an enum unit) passes
    loaded.learn(8)


def test_load_refuses_another_share_parameters_naming_it(tmp_path, predator_prey):
    """load(..., share_parameters=True) of per-agent networks failed in torch's load_state_dict (missing keys, size
    mismatches), as SB3 refuses other policy_kwargs; the saved value itself may be passed."""
    small(COMIX, predator_prey, share_parameters=False).save(tmp_path / "model")
    with pytest.raises(ValueError, match=r"share_parameters: .* saved with share_parameters=False.* \(got True\)"):
        COMIX.load(tmp_path / "model", env=predator_prey, share_parameters=True)
    assert COMIX.load(tmp_path / "model", env=predator_prey, share_parameters=False).share_parameters is False


@pytest.mark.parametrize("cls", BASELINES)
def test_save_load_round_trip_with_replay_buffer(cls, tmp_path, hopper):
    env = hopper
    model = small(cls, env)
    model.learn(160)
    model.save(tmp_path / "model.zip")
    model.save_replay_buffer(tmp_path / "buffer.pkl")
    loaded = cls.load(tmp_path / "model.zip", env=env, device="cpu")
    loaded.load_replay_buffer(tmp_path / "buffer.pkl")
    for (name, a), (_, b) in zip(model.policy.state_dict().items(), loaded.policy.state_dict().items()):
        assert th.equal(a, b), name
    optimizers = ["actor.optimizer", "critic.optimizer"] if isinstance(model, MADDPG) else ["policy.optimizer"]
    assert loaded._get_torch_save_params()[0] == ["policy", *optimizers]
    for path in optimizers:
        owner, attr = path.split(".")
        saved = getattr(getattr(model, owner), attr).state_dict()["state"]
        restored = getattr(getattr(loaded, owner), attr).state_dict()["state"]
        assert len(saved) == len(restored) > 0
        for key in saved:
            assert th.equal(saved[key]["exp_avg"], restored[key]["exp_avg"])
    np.testing.assert_array_equal(loaded.replay_buffer.observations, model.replay_buffer.observations)
    obs = env.reset()
    th.manual_seed(1)
    first = model.predict(obs, deterministic=True)[0]
    th.manual_seed(1)
    np.testing.assert_allclose(loaded.predict(obs, deterministic=True)[0], first, atol=1e-6)
    loaded.learn(40, reset_num_timesteps=False)
    assert loaded.num_timesteps == 200


def test_a_model_of_agents_with_equal_bounds_refuses_an_env_whose_agents_bounds_differ(tmp_path):
    """The check ran only for models whose agents' bounds differed: this one loaded onto an env where agent_1 acts in
    [0, 10] and drove it with its [-1, 1] actions mapped onto [0, 10] (the common space is [-1, 1] for both envs)."""
    env_kwargs = dict(obs_dims=(3, 5), act_dims=(1, 1))
    model = small(MADDPG, make_ma_vec_env(MultiAgentTestEnv, **env_kwargs))
    model.save(tmp_path / "model")
    other = make_ma_vec_env(MultiAgentTestEnv, action_bounds=[(-1, 1), (0, 10)], **env_kwargs)
    assert other.action_space == model.action_space  # SB3's own space check passes
    message = r"The model's: every agent low=\[-1.0\], high=\[1.0\]; the env's: .* agent_1 low=\[0.0\], high=\[10.0\]\."
    with pytest.raises(ValueError, match=message):
        MADDPG.load(tmp_path / "model", env=other)
    with pytest.raises(ValueError, match=message):
        model.set_env(other)
    with pytest.raises(ValueError, match="EvalCallback's eval_env: .*" + message):
        model.learn(8, callback=EvalCallback(other, eval_freq=4))
    MADDPG.load(tmp_path / "model", env=make_ma_vec_env(MultiAgentTestEnv, **env_kwargs))  # the same bounds fit


def test_padded_action_dims_do_not_reach_the_critics():
    env = make_ma_vec_env("MaMuJoCo-Humanoid-9_8", n_envs=1, seed=0)
    for cls in BASELINES:
        policy = small(cls, env).policy
        obs = th.as_tensor(env.reset()).reshape(1, 2, -1)
        states = th.as_tensor(env.states)
        value = policy.q_total
        actions = th.zeros(1, 2, 9)
        base = value(obs, actions, states)
        actions[0, 1, 8] = 1.0  # the lower body's padded dimension
        assert th.equal(value(obs, actions, states), base), cls.__name__
        actions[0, 1, 7] = 1.0
        assert not th.equal(value(obs, actions, states), base), cls.__name__


def test_predict_per_agent_dict():
    model = small(MADDPG, make_ma_vec_env(MultiAgentTestEnv, n_envs=1, seed=0))
    observations, _ = MultiAgentTestEnv().reset(seed=0)
    actions, _ = model.predict(observations)
    assert actions["agent_0"].shape == (2,) and actions["agent_1"].shape == (1,)
    rows, _ = model.predict(model.env.reset())  # the same observations as VecEnv rows (seed 0), padded
    np.testing.assert_allclose(actions["agent_0"], rows[0], rtol=1e-6)
    np.testing.assert_allclose(actions["agent_1"], rows[1, :1], rtol=1e-6)


# --- learning ---------------------------------------------------------------------------------------
LEARNING = {
    # algorithm: (extra arguments, measured deterministic team return after 30k joint steps, seeds 0 and 1)
    MADDPG: ({}, (3.25, 3.88)),
    FacMADDPG: ({}, (4.03, 4.17)),
    COVDN: ({"train_freq": 4}, (4.33, 3.27)),  # with the batched CEM (before it: 2.55, 2.77)
    COMIX: ({"train_freq": 4}, (3.92, 3.15)),  # with the batched CEM (before it: 2.15, 3.30)
}


@pytest.mark.slow
@pytest.mark.timeout(1800)  # a hang guard: 10x the 1.5-3 min these take on an idle 2-core machine
@pytest.mark.parametrize("cls", list(LEARNING), ids=lambda cls: cls.__name__)
def test_learns_predator_prey_beyond_random(cls):
    """30k joint steps on PredatorPrey-3a (1.5-3 min each on this machine, hence slow). Measured with these
    settings, 400 deterministic evaluation episodes: see LEARNING; the random policy scores 0.70 on the same
    evaluation env (0.68-1.08 over evaluation seeds 1000-1004). The smallest measured gap to 0.70 is 2.45
    (COMIX, seed 1); the test asks for 1.2."""
    extra, _ = LEARNING[cls]
    env = make_ma_vec_env("PredatorPrey-3a", n_envs=4, seed=0)
    model = cls(
        "MlpPolicy", env, learning_rate=1e-3, gamma=0.85, batch_size=100, buffer_size=100_000, learning_starts=1000,
        tau=0.005, exploration_noise=0.1, policy_kwargs=dict(net_arch=[64, 64]), seed=0, device="cpu", **extra,
    )  # fmt: skip
    model.learn(30_000)
    eval_env = make_ma_vec_env("PredatorPrey-3a", n_envs=8, seed=1000)
    trained, _ = evaluate_policy(model, eval_env, n_eval_episodes=400, deterministic=True)
    random, _ = evaluate_policy(RandomMultiAgentPolicy(eval_env.action_space, seed=0), eval_env, n_eval_episodes=400)
    assert trained > random + 1.2, (trained, random)


@pytest.mark.parametrize("noise", [0.0, 0.05])
def test_exploring_actions_are_the_greedy_ones_plus_gaussian_noise_of_the_set_std(noise):
    """After ``learning_starts`` every exploring action is the greedy one plus N(0, exploration_noise) on the [-1, 1]
    scale, drawn per agent and dimension (clipped to the box; predator-prey's fresh greedy actions lie well inside)."""
    env = make_ma_vec_env("PredatorPrey-3a", n_envs=2, seed=0)
    model = MADDPG("MlpPolicy", env, learning_starts=0, exploration_noise=noise, seed=0, device="cpu")
    model._last_obs = env.reset()
    with th.no_grad():
        greedy = model.policy.greedy_scaled_actions(th.as_tensor(model._last_obs).reshape(2, 3, -1)).reshape(6, 2).numpy()
    assert (np.abs(greedy) < 0.8).all()
    deviations = np.stack([model._exploring_actions(6) - greedy for _ in range(2000)])  # (draws, rows, dims)
    if noise == 0:
        np.testing.assert_allclose(deviations, 0.0, atol=1e-6)
    else:
        np.testing.assert_allclose(deviations.std(0), noise, rtol=0.1)  # the std's standard error: 1.6%
        assert np.abs(np.corrcoef(deviations[:, :, 0].T)[np.triu_indices(6, 1)]).max() < 0.1  # independent per row


@pytest.mark.parametrize("cls", BASELINES)
def test_learning_rate_schedules_advance_and_logging_restarts_with_the_episode_count(cls):
    """Two of SB3's behaviours the off-policy loop had lost: a learning-rate schedule advanced with the joint steps
    (the progress was never updated: a schedule, the zoo's lin_1e-3 too, trained at its initial rate throughout);
    and logs every log_interval episodes after a second learn with reset_num_timesteps (the episode count at the
    last dump was kept, and saved: nothing was logged until the new count passed the old one)."""
    model = cls(
        "MlpPolicy", make_ma_vec_env("PredatorPrey-3a", n_envs=2, seed=0), learning_starts=50, batch_size=32,
        buffer_size=2000, seed=0, learning_rate=lambda progress: 1e-3 * progress,
    )  # fmt: skip
    dumps = []
    model.dump_logs = lambda: dumps.append(model.num_timesteps)  # type: ignore[method-assign]
    model.learn(500, log_interval=2)
    optimizers = [module.optimizer for module in (model.policy, getattr(model, "actor", None)) if hasattr(module, "optimizer")]
    assert model._current_progress_remaining == pytest.approx(0.0, abs=0.01)
    assert all(group["lr"] < 2e-5 for optimizer in optimizers for group in optimizer.param_groups)  # 1e-3 at the start
    first = len(dumps)
    assert first >= 3
    model.learn(300, log_interval=2, reset_num_timesteps=True)  # 12 episodes of 50 joint steps, 2 copies
    assert len(dumps) - first >= 4


def test_callbacks_see_sb3s_actions_and_buffer_actions():
    """SB3's off-policy loop gives callbacks ``actions`` (what the env steps with) and ``buffer_actions`` (scaled to
    [-1, 1], as stored); a callback reading them raised a KeyError here."""
    from stable_baselines3.common.callbacks import BaseCallback

    seen = []

    class Actions(BaseCallback):
        def _on_step(self) -> bool:
            seen.append((self.locals["actions"].copy(), self.locals["buffer_actions"].copy()))
            return True

    env = make_ma_vec_env(MultiAgentTestEnv, n_envs=2, seed=0, act_dims=(2, 2), action_bounds=[(-2.0, 2.0)] * 2)
    model = COVDN("MlpPolicy", env, learning_starts=10, batch_size=8, buffer_size=100, seed=0)
    model.learn(30, callback=Actions())
    actions, buffer_actions = map(np.stack, zip(*seen))
    assert actions.shape == buffer_actions.shape == (15, 2 * env.n_agents, env.action_space.shape[0])
    np.testing.assert_allclose(actions, 2.0 * buffer_actions, rtol=1e-6)  # the env's box is [-2, 2]
    assert np.abs(buffer_actions).max() <= 1.0 and np.abs(actions).max() > 1.0
