"""MA3PO / MAPPO: advantages, the meta-gradient, save/load, determinism, SB3 integration, bad input."""

from __future__ import annotations

import copy
import os
import re
import warnings

import numpy as np
import pytest
import torch as th
from stable_baselines3.common.buffers import RolloutBuffer
from stable_baselines3.common.callbacks import BaseCallback, CheckpointCallback
from stable_baselines3.common.logger import KVWriter, Logger
from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize
from torch.func import functional_call

from sb3_ma3po import IPPO, MA3PO, MADDPG, MAPPO, EvalCallback, evaluate_policy, make_ma_vec_env
from sb3_ma3po.common.evaluation import RandomMultiAgentPolicy
from sb3_ma3po.envs.testing import MultiAgentTestEnv
from sb3_ma3po.ma3po.buffers import MA3PORolloutBuffer
from sb3_ma3po.mappo.buffers import MAPPORolloutBuffer, generalized_advantages
from sb3_ma3po.mappo.mappo import clipped_surrogate, value_loss


class Capture(KVWriter):
    """Keeps every logged key/value."""

    def __init__(self) -> None:
        self.values: dict[str, list] = {}

    def write(self, key_values, key_excluded, step=0) -> None:
        for key, value in key_values.items():
            self.values.setdefault(key, []).append(value)


def capture_logs(model) -> Capture:
    capture = Capture()
    model.set_logger(Logger(folder=None, output_formats=[capture]))
    return capture


# --- advantages -------------------------------------------------------------------------------------
class RecordRollout(BaseCallback):
    """Records what the env returned and the critic values of the visited states, to redo GAE by hand."""

    def _on_rollout_start(self) -> None:
        self.steps = []

    def _on_step(self) -> bool:
        loc = self.locals
        self.steps.append(
            dict(
                states=loc["states"].copy(),
                obs=loc["self"]._last_obs.copy(),
                rewards=loc["rewards"].copy(),
                dones=loc["dones"].copy(),
                infos=copy.deepcopy(loc["infos"]),
            )
        )
        return True

    def _on_rollout_end(self) -> None:
        self.last_states = self.locals["ma_env"].states.copy()
        self.last_obs = self.locals["new_obs"].copy()
        self.critic = copy.deepcopy(self.model.policy)


def gae_by_hand(rewards, values, dones, last_values, gamma, lam):
    """Plain backward GAE per env column: ``values[t]`` of the state before step t; ``dones[t]`` after it."""
    advantages = np.zeros_like(values)
    running = np.zeros_like(last_values)
    for t in reversed(range(len(rewards))):
        next_values = last_values if t == len(rewards) - 1 else values[t + 1]
        alive = 1.0 - dones[t]
        delta = rewards[t] + gamma * alive * next_values - values[t]
        running = delta + gamma * lam * alive * running
        advantages[t] = running
    return advantages


@pytest.mark.parametrize("proxy_critic", ["centralized", "local"])
def test_gae_of_both_critics_by_hand_with_truncation_and_termination(proxy_critic):
    env = make_ma_vec_env("MaMuJoCo-Hopper-3x1", n_envs=2, seed=0, max_episode_steps=12)
    model = MA3PO(
        "MlpPolicy", env, n_steps=48, batch_size=48, n_epochs=1, gamma=0.9, gae_lambda=0.8, intrinsic_coef=0.5,
        proxy_critic=proxy_critic, seed=1, device="cpu",
    )  # fmt: skip
    recorder = RecordRollout()
    model.learn(48 * 2, callback=recorder)
    buffer, policy, A = model.rollout_buffer, recorder.critic, 3
    gamma, lam, w = model.gamma, model.gae_lambda, buffer.intrinsic_weight
    assert w > 0 and w == pytest.approx(0.5 * float(model.policy.reward_stats.var.sqrt()))  # λ relative to the reward std

    truncated = np.array(
        [[s["infos"][c * A]["TimeLimit.truncated"] if s["dones"][c * A] else False for c in range(2)] for s in recorder.steps]
    )
    terminated = np.array(
        [[s["dones"][c * A] and not s["infos"][c * A]["TimeLimit.truncated"] for c in range(2)] for s in recorder.steps]
    )
    assert truncated.any() and terminated.any(), "the rollout must contain both kinds of episode end"

    def critics(states, obs):
        states, obs = th.as_tensor(states), th.as_tensor(obs).reshape(-1, A, obs.shape[-1])
        return policy.predict_values(states, obs)[:, 0].numpy(), policy.predict_proxy_values(states, obs).numpy()

    with th.no_grad():
        values, proxy_values = (np.array(x) for x in zip(*[critics(s["states"], s["obs"]) for s in recorder.steps]))
        last_values, last_proxy = critics(recorder.last_states, recorder.last_obs)
    team_rewards = np.array([s["rewards"].reshape(2, A).mean(1) for s in recorder.steps])
    dones = np.array([s["dones"].reshape(2, A)[:, 0] for s in recorder.steps]).astype(np.float64)
    rewards = team_rewards.astype(np.float64).copy()
    # the proxy critic's "rewards": the intrinsic rewards alone (U) or the proxy reward r + w r_in (local)
    proxy_rewards = buffer.intrinsic_rewards.astype(np.float64).copy()
    if proxy_critic == "local":
        proxy_rewards = team_rewards[..., None] + w * proxy_rewards
    for t, s in enumerate(recorder.steps):
        for c in np.flatnonzero(truncated[t]):  # bootstrap the time limit from the terminal state / observations
            with th.no_grad():
                terminal_obs = np.stack([s["infos"][c * A + k]["terminal_observation"] for k in range(A)])
                terminal_value, terminal_proxy = critics(s["infos"][c * A]["terminal_state"][None], terminal_obs[None])
            rewards[t, c] += gamma * terminal_value[0]
            proxy_rewards[t, c] += gamma * terminal_proxy[0]

    # the proxy values, computed after the rollout in one forward, are the per-step ones
    np.testing.assert_allclose(buffer.proxy_values, proxy_values, rtol=1e-5, atol=1e-6)
    expected = gae_by_hand(rewards, values, dones, last_values, gamma, lam)[..., None].repeat(A, axis=-1)
    np.testing.assert_allclose(buffer.advantages, expected, rtol=1e-4, atol=1e-5)
    monte_carlo = gae_by_hand(rewards, values, dones, last_values, gamma, 1.0)[..., None].repeat(A, axis=-1)
    np.testing.assert_allclose(buffer.extrinsic_advantages(1.0), monte_carlo, rtol=1e-4, atol=1e-5)  # meta_gae_lambda's
    np.testing.assert_allclose(buffer.returns, expected + values[..., None], rtol=1e-4, atol=1e-5)
    expected_proxy = gae_by_hand(proxy_rewards, proxy_values, dones[..., None], last_proxy, gamma, lam)
    np.testing.assert_allclose(buffer.proxy_returns, expected_proxy + proxy_values, rtol=1e-4, atol=1e-5)
    actor_advantage = expected + w * expected_proxy if proxy_critic == "centralized" else expected_proxy
    np.testing.assert_allclose(buffer.proxy_advantages, actor_advantage, rtol=1e-4, atol=1e-5)


def test_proxy_values_of_a_rollout_use_its_final_state_statistics(hopper):
    """With ``normalize_state`` the proxy values the buffer holds are ``U`` under the statistics the whole rollout
    gave (those ``U`` is trained with), not the ones of each step; the critic's stay per step, as SB3's."""
    model = MA3PO(
        "MlpPolicy", hopper, n_steps=32, batch_size=32, policy_kwargs=dict(normalize_state=True), seed=0, device="cpu"
    )
    model._setup_learn(32, None)
    model.collect_rollouts(model.env, model._init_callback(None), model.rollout_buffer, model.n_steps)
    buffer, policy = model.rollout_buffer, model.policy
    states, obs = th.as_tensor(buffer.states), th.as_tensor(buffer.observations)
    with th.no_grad():
        expected = policy.predict_proxy_values(states, obs).numpy()
        values = policy.predict_values(states, obs).numpy()
    np.testing.assert_allclose(buffer.proxy_values, expected, rtol=1e-5, atol=1e-6)
    assert not np.allclose(buffer.values, values, rtol=1e-3, atol=1e-4)  # the statistics moved during the rollout


def test_full_batch_tensors_are_contiguous_and_are_the_minibatch_gathers_fields(hopper):
    """``flat_tensors`` (what the meta step reads over the whole rollout) holds contiguous copies, not column
    views of the packed tensor, whose forward-mode products run per sample; minibatches (one gather of the
    packed rows) and the stored arrays hold the same values."""
    model = MA3PO("MlpPolicy", hopper, n_steps=32, batch_size=32, seed=0, device="cpu")
    model._setup_learn(32, None)
    model.collect_rollouts(model.env, model._init_callback(None), model.rollout_buffer, model.n_steps)
    buffer = model.rollout_buffer
    buffer.compute_proxy_returns_and_advantage(np.zeros_like(buffer.proxy_values), 0.1)
    flat = buffer.flat_tensors()
    n = buffer.buffer_size * buffer.n_envs
    everything = buffer.samples(th.arange(n))
    for name, array in buffer._flat_arrays().items():
        assert flat[name].is_contiguous(), name
        np.testing.assert_array_equal(flat[name].numpy(), array.reshape(n, *array.shape[2:]), err_msg=name)
        assert th.equal(getattr(everything, name), flat[name]), name


def test_clipping_all_groups_at_once_is_clip_grad_norm_per_group():
    from sb3_ma3po.common.utils import clip_grad_norms_

    generator = th.Generator().manual_seed(0)
    shapes = ([(64, 20), (64,), (1, 64)], [(7,)], [(3, 3)])
    groups = [[th.nn.Parameter(th.zeros(shape)) for shape in group] for group in shapes]
    for scale in (10.0, 1e-3):  # clipped and not
        grads = [[th.randn(p.shape, generator=generator) * scale for p in group] for group in groups]
        for group, values in zip(groups, grads):
            for p, g in zip(group, values):
                p.grad = g.clone()
        groups[2][0].grad = None  # a group without gradients
        norms = clip_grad_norms_(groups, 0.5)
        for group, values, norm in zip(groups[:2], grads, norms):
            reference = [th.nn.Parameter(th.zeros_like(g)) for g in values]
            for p, g in zip(reference, values):
                p.grad = g.clone()
            assert th.equal(norm, th.nn.utils.clip_grad_norm_(reference, 0.5))
            assert all(th.equal(p.grad, r.grad) for p, r in zip(group, reference))
        assert float(norms[2]) == 0.0


def test_gae_operator_transpose_is_its_adjoint():
    """⟨L(x), y⟩ = ⟨x, Lᵀ(y)⟩ for every x, y: the preconditioned estimator spreads sensitivities back exactly."""
    from sb3_ma3po.ma3po.meta_gradient import gae_operator, gae_operator_transpose

    generator = th.Generator().manual_seed(3)
    x, y = (th.randn(40, 3, 2, generator=generator, dtype=th.float64) for _ in range(2))
    next_non_terminal = (th.rand(40, 3, 1, generator=generator) > 0.2).double()
    assert (next_non_terminal == 0).any()
    forward, adjoint = gae_operator(x, next_non_terminal, 0.9), gae_operator_transpose(y, next_non_terminal, 0.9)
    assert float((forward * y).sum()) == pytest.approx(float((x * adjoint).sum()), rel=1e-12)
    assert adjoint.dtype == th.float64 and adjoint.shape == y.shape


# --- the meta-gradient ------------------------------------------------------------------------------
class SnapshotBeforeTraining(BaseCallback):
    def _on_step(self) -> bool:
        return True

    def _on_rollout_end(self) -> None:
        policy = self.model.policy
        self.theta_old = {n: p.detach().clone() for n, p in policy.actor.named_parameters()}
        self.eta_old = {n: p.detach().clone() for n, p in policy.intrinsic_reward.named_parameters()}


def exact_linearisation_model(
    share_parameters: bool,
    intrinsic_coef: float = 1.0,
    center: bool = False,
    offset: float = 0.0,
    meta_gae_lambda: float | None = None,
    offset_lr: float | None = None,
) -> MA3PO:
    """One SGD step of size α on the full batch with one-step advantages: the linearisation is exact."""
    return MA3PO(
        "MlpPolicy",
        make_ma_vec_env("PredatorPrey-3a", n_envs=2, seed=0),
        n_steps=16,
        batch_size=32,
        n_epochs=1,
        gae_lambda=0.0,
        normalize_advantage=False,
        ent_coef=0.0,
        max_grad_norm=1e9,
        learning_rate=0.1,
        intrinsic_lr=1.0,
        intrinsic_coef=intrinsic_coef,
        intrinsic_scale="none",  # the thesis' reading: λ as it is, the local proxy critic, one linearised step
        proxy_critic="local",
        meta_gradient="linear",
        share_parameters=share_parameters,
        center_intrinsic_reward=center,
        intrinsic_reward_offset=offset,
        meta_gae_lambda=meta_gae_lambda,
        intrinsic_offset_lr=offset_lr,
        seed=0,
        device="cpu",
        policy_kwargs=dict(optimizer_class=th.optim.SGD, intrinsic_optimizer_class=th.optim.SGD),
    )


def brute_force_outer_objective(model: MA3PO, theta_old: dict, eta: dict, offset: float | None = None):
    """``J^PPO(θ_upd(η, c))`` with ``θ_upd = θ_old − α ∇L(θ_old; η, c)`` built explicitly (``create_graph=True``), in
    float64; ``c`` the offset added to ``r_in`` (default ``intrinsic_reward_offset``), differentiated as well (the
    gradients' key ``"intrinsic_offset"``)."""
    policy, buffer = model.policy, model.rollout_buffer
    actor = copy.deepcopy(policy.actor).double()
    head = copy.deepcopy(policy.intrinsic_reward).double()

    def t(array):
        return th.as_tensor(np.asarray(array), dtype=th.float64)

    obs, actions, old_log_prob = t(buffer.observations), t(buffer.actions), t(buffer.log_probs)
    eta = {n: v.double().requires_grad_(True) for n, v in eta.items()}
    theta = {n: v.double().requires_grad_(True) for n, v in theta_old.items()}
    intrinsic = functional_call(head, eta, (obs, actions))
    if model.center_intrinsic_reward:
        intrinsic = intrinsic - intrinsic.mean()
    c = th.tensor(model.intrinsic_reward_offset if offset is None else offset, dtype=th.float64, requires_grad=True)
    intrinsic = intrinsic + c
    proxy_values = t(buffer.proxy_values)
    next_values = th.cat([proxy_values[1:], t(buffer.last_proxy_values)[None]])
    alive = 1 - th.cat([t(buffer.episode_starts[1:]), t(buffer.last_dones)[None]])[..., None]
    proxy_advantage = (  # eq. 4.3, one step
        t(buffer.rewards)[..., None]
        + model.intrinsic_coef * intrinsic
        + t(buffer.proxy_bootstrap)
        + model.gamma * alive * next_values
        - proxy_values
    )
    ratio = th.exp(functional_call(actor, theta, (obs, actions)) - old_log_prob)
    grads = th.autograd.grad(-(ratio * proxy_advantage).mean(), list(theta.values()), create_graph=True)
    theta_upd = {n: p - model.lr_schedule(1) * g for (n, p), g in zip(theta.items(), grads)}
    extrinsic = t(buffer.advantages)  # per agent sample
    if model.meta_gae_lambda is not None:  # the meta-objective's own GAE of the team reward, by hand
        dones = 1 - alive.numpy()
        rewards = buffer.rewards[..., None].astype(np.float64) + buffer.bootstrap
        values = buffer.values.astype(np.float64)
        extrinsic = t(gae_by_hand(rewards, values, dones, buffer.last_values, model.gamma, model.meta_gae_lambda))
        assert not th.allclose(extrinsic, t(buffer.advantages), atol=1e-3)  # the test tells the two apart
    outer = clipped_surrogate(functional_call(actor, theta_upd, (obs, actions)), old_log_prob, extrinsic, model.clip_range(1))
    *grad_eta, grad_c = th.autograd.grad(outer, [*eta.values(), c])
    grads = {**dict(zip(eta, grad_eta)), "intrinsic_offset": grad_c}
    return outer.item(), grads, {n: p.detach() for n, p in theta_upd.items()}


@pytest.mark.parametrize(
    ("share_parameters", "center", "offset", "meta_gae_lambda", "offset_lr"),
    [
        (True, False, 0.0, None, None),
        (False, False, 0.0, None, None),
        (True, True, 0.0, None, None),
        (True, False, 0.5, None, None),
        (True, True, 0.5, None, None),
        (True, False, 0.0, 1.0, None),
        (True, True, 0.5, 0.9, None),
        (True, False, 0.5, None, 3.0),
        (False, True, 0.5, None, 3.0),
    ],
)
def test_meta_gradient_equals_brute_force_autograd_and_increases_the_outer_objective(
    share_parameters, center, offset, meta_gae_lambda, offset_lr
):
    """(With an offset the policy step moves further, so ``J`` is differentiated at another ``θ_upd``; with
    ``meta_gae_lambda`` ``J``'s extrinsic advantage is the critic's GAE at that λ, not the phase's λ = 0; with
    ``offset_lr`` the offset is learned too, its gradient ``∂J/∂c`` — through the centring of ``η`` only.)"""
    model = exact_linearisation_model(
        share_parameters, center=center, offset=offset, meta_gae_lambda=meta_gae_lambda, offset_lr=offset_lr
    )
    snapshot = SnapshotBeforeTraining()
    model.learn(32, callback=snapshot)  # one rollout, one policy step, one meta step
    policy = model.policy
    outer_before, brute_grad, brute_theta_upd = brute_force_outer_objective(model, snapshot.theta_old, snapshot.eta_old)

    for name, param in policy.actor.named_parameters():  # the policy phase was the explicit step
        np.testing.assert_allclose(param.detach().double(), brute_theta_upd[name], atol=1e-6)
    scale = max(g.abs().max().item() for g in brute_grad.values())
    assert scale > 1e-4, "the test needs a non-trivial meta-gradient"
    for name, param in policy.intrinsic_reward.named_parameters():  # η descended -J: its grad is -∇_η J
        np.testing.assert_allclose(-param.grad.double(), brute_grad[name], rtol=1e-4, atol=1e-6 * scale)

    eta_new = {n: p.detach().clone() for n, p in policy.intrinsic_reward.named_parameters()}
    offset_new = model.intrinsic_offset()
    if offset_lr is None:
        assert policy.intrinsic_offset is None and offset_new == offset
    else:  # the learned offset descended -J by SGD at its own learning rate: c' = c + offset_lr · ∂J/∂c
        grad_c = brute_grad["intrinsic_offset"].item()
        assert abs(grad_c) > 1e-4, "the test needs a non-trivial gradient on the offset"
        assert -policy.intrinsic_offset.grad.item() == pytest.approx(grad_c, rel=1e-4)
        assert offset_new == pytest.approx(offset + offset_lr * grad_c, rel=1e-4)
    outer_after, _, _ = brute_force_outer_objective(model, snapshot.theta_old, eta_new, offset_new)
    predicted = sum((brute_grad[n] * (eta_new[n].double() - snapshot.eta_old[n].double())).sum().item() for n in eta_new)
    predicted += brute_grad["intrinsic_offset"].item() * (offset_new - offset)
    assert outer_after > outer_before
    assert outer_after - outer_before == pytest.approx(predicted, rel=0.05)  # the first-order gain β‖∇J‖²


@pytest.mark.parametrize(
    ("center", "offset", "meta_gae_lambda"), [(False, 0.0, None), (True, 0.0, None), (True, 0.5, None), (False, 0.0, 1.0)]
)
@pytest.mark.parametrize("estimator", ["preconditioned", "unrolled"])
def test_every_estimator_is_exact_for_one_full_batch_sgd_step(estimator, center, offset, meta_gae_lambda):
    """With one full-batch SGD step on one-step advantages (the linearisation exact, no preconditioning, no
    normalisation) the preconditioned and unrolled estimators must give the brute-force meta-gradient too (with
    ``center_intrinsic_reward`` the brute force centres ``r_in`` inside the graph, then adds the offset; with
    ``meta_gae_lambda`` it takes ``J``'s advantage at that λ)."""
    model = exact_linearisation_model(share_parameters=True, center=center, offset=offset, meta_gae_lambda=meta_gae_lambda)
    model.meta_gradient = estimator
    snapshot = SnapshotBeforeTraining()
    model.learn(32, callback=snapshot)
    _, brute_grad, _ = brute_force_outer_objective(model, snapshot.theta_old, snapshot.eta_old)
    scale = max(g.abs().max().item() for g in brute_grad.values())
    for name, param in model.policy.intrinsic_reward.named_parameters():
        np.testing.assert_allclose(-param.grad.double(), brute_grad[name], rtol=1e-3, atol=1e-5 * scale)


def test_zero_lambda_gives_mappos_updates(hopper):
    """λ = 0: with the centralised proxy critic the actors follow exactly MAPPO's advantage, and U trains in its own
    clipped optimizer group, so the actors and the critic take MAPPO's steps bit for bit."""
    common = dict(n_steps=32, batch_size=16, n_epochs=3, seed=4, device="cpu")
    mappo = MAPPO("MlpPolicy", make_ma_vec_env("MaMuJoCo-Hopper-3x1", n_envs=2, seed=0), **common)
    ma3po = MA3PO("MlpPolicy", hopper, intrinsic_coef=0.0, **common)
    for name, param in mappo.policy.named_parameters():  # the same initial actors and critic (built first)
        assert th.equal(param, dict(ma3po.policy.named_parameters())[name]), name
    for model in (mappo, ma3po):
        th.manual_seed(11)  # the same action noise and minibatch order from here on
        model.learn(128)
    ma3po_params = dict(ma3po.policy.named_parameters())
    for name, param in mappo.policy.named_parameters():
        assert th.equal(param, ma3po_params[name]), name
    assert not th.equal(
        ma3po.policy.proxy_critic.net[0].weight, MA3PO("MlpPolicy", hopper, **common).policy.proxy_critic.net[0].weight
    )


@pytest.mark.parametrize("cls", [MAPPO, MA3PO])
def test_a_step_bonus_is_added_to_the_reward_trained_on_and_not_to_the_returns(cls, tmp_path):
    """``step_bonus=b``: every stored team reward is the env's plus ``b``, the episodes' returns stay the env's."""
    common = dict(n_steps=32, batch_size=32, n_epochs=1, seed=4, device="cpu")
    plain, bonus = (
        cls("MlpPolicy", make_ma_vec_env("MaMuJoCo-Hopper-3x1", n_envs=2, seed=0, max_episode_steps=10), **common, **extra)
        for extra in ({}, {"step_bonus": 0.5})
    )
    for model in (plain, bonus):
        th.manual_seed(11)  # the same actions: the first rollout of both comes from the same initial actors
        model.learn(64)
    np.testing.assert_allclose(bonus.rollout_buffer.rewards, plain.rollout_buffer.rewards + 0.5, atol=1e-6)
    returns = [[episode["r"] for episode in model.ep_info_buffer] for model in (plain, bonus)]
    assert len(returns[0]) >= 6 and returns[0] == returns[1]
    assert not np.allclose(bonus.rollout_buffer.advantages, plain.rollout_buffer.advantages, atol=1e-2)
    bonus.save(tmp_path / "bonus.zip")
    assert cls.load(tmp_path / "bonus.zip", device="cpu").step_bonus == 0.5


def test_a_centred_intrinsic_reward_has_zero_mean_over_the_rollout_and_keeps_etas_differences(hopper):
    common = dict(n_steps=32, batch_size=16, n_epochs=1, seed=4, device="cpu")
    plain = MA3PO("MlpPolicy", make_ma_vec_env("MaMuJoCo-Hopper-3x1", n_envs=2, seed=0), **common)
    centred = MA3PO("MlpPolicy", hopper, center_intrinsic_reward=True, **common)
    for model in (plain, centred):
        th.manual_seed(11)
        model.learn(64)  # one rollout, one policy phase: both saw the same r_in from the same η
    raw, shifted = plain.rollout_buffer.intrinsic_rewards, centred.rollout_buffer.intrinsic_rewards
    assert abs(raw.mean()) > 1e-3
    assert abs(shifted.mean(dtype=np.float64)) < 1e-6
    np.testing.assert_allclose(shifted, raw - raw.mean(dtype=np.float64), atol=1e-6)


@pytest.mark.parametrize("center", [False, True])
def test_an_offset_adds_a_constant_to_the_learned_intrinsic_reward(center, hopper, tmp_path):
    """``intrinsic_reward_offset=c``: the actors' ``r_in`` is ``c`` plus ``η``'s (centred) output, and ``η`` still
    trains."""
    common = dict(n_steps=32, batch_size=16, n_epochs=1, seed=4, device="cpu", center_intrinsic_reward=center)
    plain = MA3PO("MlpPolicy", make_ma_vec_env("MaMuJoCo-Hopper-3x1", n_envs=2, seed=0), **common)
    offset = MA3PO("MlpPolicy", hopper, intrinsic_reward_offset=2.0, **common)
    eta_before = {name: p.detach().clone() for name, p in offset.policy.intrinsic_reward.named_parameters()}
    for model in (plain, offset):
        th.manual_seed(11)
        model.learn(64)  # one rollout from the same actors, so the same η output
    raw, shifted = plain.rollout_buffer.intrinsic_rewards, offset.rollout_buffer.intrinsic_rewards
    assert raw.std() > 1e-4  # η's output varies, so the offset is not confused with a constant r_in
    np.testing.assert_allclose(shifted, raw + 2.0, atol=1e-5)
    if center:
        assert shifted.mean(dtype=np.float64) == pytest.approx(2.0, abs=1e-6)
    assert not all(th.equal(p, eta_before[name]) for name, p in offset.policy.intrinsic_reward.named_parameters())
    offset.save(tmp_path / "offset.zip")
    assert MA3PO.load(tmp_path / "offset.zip", device="cpu").intrinsic_reward_offset == 2.0


def test_a_learned_offset_moves_at_its_own_rate_and_is_saved_with_the_model(hopper, tmp_path):
    """``intrinsic_offset_lr``: ``c`` starts at ``intrinsic_reward_offset``, is added to every ``r_in``, and moves by
    Adam's steps at its own learning rate (each ≈ ``offset_lr`` while ``η``'s are ≈ ``intrinsic_lr``; a schedule of
    ``intrinsic_lr`` leaves it alone); its value and optimizer state survive save/load."""
    common = dict(n_steps=32, batch_size=16, n_epochs=1, seed=4, device="cpu", intrinsic_lr=lambda _: 1e-4)
    plain = MA3PO("MlpPolicy", make_ma_vec_env("MaMuJoCo-Hopper-3x1", n_envs=2, seed=0), intrinsic_reward_offset=1.0, **common)
    model = MA3PO("MlpPolicy", hopper, intrinsic_reward_offset=1.0, intrinsic_offset_lr=0.05, **common)
    assert plain.policy.intrinsic_offset is None and model.intrinsic_offset() == 1.0
    eta_before = {name: p.detach().clone() for name, p in model.policy.intrinsic_reward.named_parameters()}
    for m in (plain, model):
        th.manual_seed(11)
        m.learn(64)  # one rollout with the same η output and c = 1, one meta step
    np.testing.assert_allclose(model.rollout_buffer.intrinsic_rewards, plain.rollout_buffer.intrinsic_rewards, atol=1e-6)
    step = model.intrinsic_offset() - 1.0
    assert abs(step) == pytest.approx(0.05, rel=1e-3)  # Adam's first step is lr · sign(gradient)
    assert np.sign(step) == np.sign(model.logger.name_to_value["train/meta_coef_mean"])  # up the meta-gradient
    eta_steps = [(p.detach() - eta_before[n]).abs().max().item() for n, p in model.policy.intrinsic_reward.named_parameters()]
    assert max(eta_steps) == pytest.approx(1e-4, rel=1e-2)  # η's group kept intrinsic_lr's schedule
    assert [g["lr"] for g in model.policy.intrinsic_optimizer.param_groups] == [1e-4, 0.05]
    assert model.logger.name_to_value["train/intrinsic_offset"] == 1.0  # the value the rollout's r_in carried
    assert plain.intrinsic_offset() == 1.0 and "train/intrinsic_offset" not in plain.logger.name_to_value
    eta = copy.deepcopy(model.policy.intrinsic_reward)  # the η of the next rollout (its meta step changes it)
    th.manual_seed(12)
    model.learn(64, reset_num_timesteps=False)  # the next rollout's r_in carries the learned c
    buffer = model.rollout_buffer
    eta_output = eta(th.as_tensor(buffer.observations), th.as_tensor(buffer.actions)).detach().numpy()
    delta = buffer.intrinsic_rewards - eta_output
    np.testing.assert_allclose(delta, 1.0 + step, atol=1e-5)
    model.save(tmp_path / "learned.zip")
    loaded = MA3PO.load(tmp_path / "learned.zip", device="cpu")
    assert loaded.intrinsic_offset() == model.intrinsic_offset() != 1.0 + step
    assert loaded.intrinsic_offset_lr == 0.05 and loaded.intrinsic_reward_offset == 1.0
    state, saved = loaded.policy.intrinsic_optimizer.state_dict(), model.policy.intrinsic_optimizer.state_dict()
    assert state["state"][len(eta_before)]["step"] == saved["state"][len(eta_before)]["step"] == 2


def test_a_fixed_intrinsic_reward_is_a_constant_bonus_and_eta_stays_untrained(hopper, tmp_path):
    """``fixed_intrinsic_reward=c``: every ``r_in`` is ``c``, it moves the actors' advantage by ``w·GAE(c; U)``, and
    ``η`` takes no step (where the same run with a learned ``η`` steps it)."""
    common = dict(n_steps=32, batch_size=16, n_epochs=3, seed=4, device="cpu")
    learned = MA3PO("MlpPolicy", make_ma_vec_env("MaMuJoCo-Hopper-3x1", n_envs=2, seed=0), **common)
    bonus = MA3PO("MlpPolicy", hopper, fixed_intrinsic_reward=1.5, **common)
    logs = capture_logs(bonus)
    eta_before = {name: p.detach().clone() for name, p in bonus.policy.intrinsic_reward.named_parameters()}
    for model in (learned, bonus):
        th.manual_seed(11)
        model.learn(128)
    assert np.all(bonus.rollout_buffer.intrinsic_rewards == np.float32(1.5))
    shares = logs.values["train/intrinsic_reward_share"]
    assert shares and set(shares) == {0.0}  # a constant r_in has no spread
    for name, param in bonus.policy.intrinsic_reward.named_parameters():
        assert th.equal(param, eta_before[name]), name
    assert bonus._pending_record is None  # no meta step, so no phase is kept for one
    assert not all(th.equal(p, eta_before[name]) for name, p in learned.policy.intrinsic_reward.named_parameters())
    buffer = bonus.rollout_buffer
    assert buffer.intrinsic_weight > 0
    # Â^proxy = Â^ex + w·(GAE(0; U) + L(c)): the bonus's part, w·L(c), is what separates it from c = 0
    nnt = buffer.next_non_terminal()
    zeros = np.zeros_like(buffer.proxy_values)
    spread = generalized_advantages(
        buffer.intrinsic_rewards, zeros, nnt, np.zeros_like(buffer.last_proxy_values), buffer.gamma, buffer.gae_lambda
    )
    np.testing.assert_allclose(
        buffer.proxy_advantages - buffer.proxy_base_advantages, buffer.intrinsic_weight * spread, rtol=1e-5, atol=1e-6
    )
    assert spread.min() >= 1.5 - 1e-5  # a positive bonus: every step's L(c) is at least c
    bonus.save(tmp_path / "bonus.zip")
    assert MA3PO.load(tmp_path / "bonus.zip", device="cpu").fixed_intrinsic_reward == 1.5


def test_unrolled_sensitivity_matches_finite_differences_of_the_real_policy_phase(hopper):
    """∂J^PPO(θ_upd)/∂r_in from the float64 replay of every step, against central differences of the *actual*
    training code run twice on the same rollout with r_in ± ε δ (Adam, minibatches, clipping, normalisation)."""
    model = MA3PO(
        "MlpPolicy", hopper, n_steps=16, batch_size=8, n_epochs=2, intrinsic_coef=3.0, intrinsic_scale="none",
        meta_samples="fresh", learning_rate=3e-3, seed=2, device="cpu",
    )  # fmt: skip
    model.record_full_phase = True
    model._setup_learn(32, None)
    model.collect_rollouts(model.env, model._init_callback(None), model.rollout_buffer, model.n_steps)
    state = (copy.deepcopy(model.policy.state_dict()), copy.deepcopy(model.policy.optimizer.state_dict()), th.get_rng_state())
    direction = th.randn(model.rollout_buffer.intrinsic_rewards.shape, generator=th.Generator().manual_seed(0))
    original = model.rollout_buffer.compute_proxy_returns_and_advantage

    def train_with(offset: th.Tensor | None) -> float:
        """J^PPO after the real phase with r_in + offset (from the same start, same minibatches)."""
        model.policy.load_state_dict(state[0])
        model.policy.optimizer.load_state_dict(state[1])
        th.set_rng_state(state[2])
        model._pending_record = None

        def shifted(intrinsic_rewards, weight):
            extra = 0.0 if offset is None else offset.reshape(intrinsic_rewards.shape).numpy()
            original(intrinsic_rewards + extra, weight)

        model.rollout_buffer.compute_proxy_returns_and_advantage = shifted
        model.train()
        flat = model.rollout_buffer.flat_tensors()
        with th.no_grad():
            log_prob = model.policy.actor(flat["observations"], flat["actions"])
            return clipped_surrogate(log_prob, flat["old_log_prob"], model._extrinsic_advantages(flat), 0.2).item()

    train_with(None)
    record = model._pending_record
    sensitivity = model.intrinsic_sensitivity(record, "unrolled", double=True)
    epsilon = 1e-2
    finite = (train_with(epsilon * direction) - train_with(-epsilon * direction)) / (2 * epsilon)
    predicted = float((sensitivity.reshape(direction.shape) * direction).sum())
    assert abs(predicted) > 1e-4, "the test needs a non-trivial sensitivity"
    assert finite == pytest.approx(predicted, rel=0.05)


def test_the_float64_replay_reproduces_the_policy_phase(hopper):
    import importlib.util
    from pathlib import Path

    spec = importlib.util.spec_from_file_location(
        "fidelity", Path(__file__).parents[1] / "scripts" / "meta_gradient_fidelity.py"
    )
    fidelity = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(fidelity)
    model = MA3PO("MlpPolicy", hopper, n_steps=32, batch_size=16, n_epochs=3, seed=0, device="cpu", meta_samples="fresh")
    model.record_full_phase = True
    model.learn(64)
    record = model._pending_record
    assert record.n_steps == 3 * 4 and len(record.snapshots) == record.n_steps
    assert fidelity.replay_error(model, record) < 1e-5
    result = fidelity.measure(model, unroll_steps=4)
    # measured here: unrolled (the last 4 of the 12 steps) 0.9987, preconditioned 0.995, linear 0.61
    assert result["unrolled"]["cosine"] > 0.99 and result["preconditioned"]["cosine"] > 0.95
    assert np.isfinite(result["linear"]["cosine"])


def test_zero_intrinsic_coef_gives_eta_no_gradient():
    model = exact_linearisation_model(share_parameters=True, intrinsic_coef=0.0)
    before = [p.detach().clone() for p in model.policy.intrinsic_reward.parameters()]
    model.learn(64)
    for old, param in zip(before, model.policy.intrinsic_reward.parameters()):
        assert param.grad is not None and not param.grad.any()
        assert th.equal(old, param.detach())


def test_fresh_meta_samples_step_eta_from_the_second_iteration_on(predator_prey):
    env = predator_prey
    model = MA3PO("MlpPolicy", env, n_steps=16, batch_size=16, n_epochs=2, meta_samples="fresh", seed=0, device="cpu")
    capture_logs(model)
    eta = [p.detach().clone() for p in model.policy.intrinsic_reward.parameters()]
    model.learn(32)  # one iteration: the linearisation is stored, η does not move yet
    assert all(th.equal(a, b) for a, b in zip(eta, model.policy.intrinsic_reward.parameters()))
    assert model._pending_record is not None and "train/meta_grad_norm" not in model.logger.name_to_value
    model.learn(32, reset_num_timesteps=False)
    assert not all(th.equal(a, b) for a, b in zip(eta, model.policy.intrinsic_reward.parameters()))
    assert model.logger.name_to_value["train/meta_grad_norm"] > 0


# --- MAPPO, and MA3PO as MAPPO plus the intrinsic part -----------------------------------------------
def test_mappo_holds_nothing_of_the_intrinsic_part(predator_prey):
    model = MAPPO("MlpPolicy", predator_prey, n_steps=16, batch_size=16, device="cpu")
    assert issubclass(MA3PO, MAPPO) and not isinstance(model, MA3PO)
    assert not hasattr(model.policy, "intrinsic_reward") and not hasattr(model.policy, "proxy_critic")
    assert not any("intrinsic" in k or "proxy" in k for k in model.policy.state_dict())
    assert model._get_torch_save_params()[0] == ["policy", "policy.optimizer"]
    model.learn(32)
    assert not any("proxy" in name or "intrinsic" in name for name in vars(model.rollout_buffer))
    with pytest.raises(TypeError, match="intrinsic_coef"):
        MAPPO("MlpPolicy", make_ma_vec_env("PredatorPrey-3a"), intrinsic_coef=0.1)


@pytest.mark.parametrize("cls, field", [(MAPPO, "advantages"), (MA3PO, "proxy_advantages")])
def test_the_actors_follow_their_advantage(cls, field, hopper):
    """One full-batch SGD step without clipping or normalisation: the actor moves by ``α ∇ mean(log π · A)`` with
    MAPPO's centralised GAE (MAPPO) or the proxy GAE (MA3PO), computed here from the buffer by autograd."""
    kwargs = {"intrinsic_coef": 0.5} if cls is MA3PO else {}
    model = cls(
        "MlpPolicy", hopper, n_steps=16, batch_size=32, n_epochs=1,
        normalize_advantage=False, ent_coef=0.0, vf_coef=0.0, max_grad_norm=1e9, learning_rate=0.05, seed=0, device="cpu",
        policy_kwargs=dict(optimizer_class=th.optim.SGD), **kwargs,
    )  # fmt: skip
    snapshot = SnapshotBeforeTraining() if cls is MA3PO else None
    before = {}

    class Before(BaseCallback):
        def _on_step(self) -> bool:
            return True

        def _on_rollout_end(self) -> None:
            before.update({n: p.detach().clone() for n, p in self.model.policy.actor.named_parameters()})

    model.learn(32, callback=[Before()] + ([snapshot] if snapshot else []))
    buffer = model.rollout_buffer
    actor = copy.deepcopy(model.policy.actor)
    params = {n: v.clone().requires_grad_(True) for n, v in before.items()}
    log_prob = functional_call(actor, params, (th.as_tensor(buffer.observations), th.as_tensor(buffer.actions)))
    advantages = th.as_tensor(getattr(buffer, field))
    grads = th.autograd.grad((log_prob * advantages).mean(), list(params.values()))
    for (name, old), grad in zip(before.items(), grads):
        expected = old + 0.05 * grad
        np.testing.assert_allclose(dict(model.policy.actor.named_parameters())[name].detach(), expected, atol=1e-6)
    if cls is MA3PO:  # the proxy advantage differs from the extrinsic one, so the check tells them apart
        assert not np.allclose(buffer.proxy_advantages, buffer.advantages, atol=1e-3)


# --- SB3 integration --------------------------------------------------------------------------------
def test_logged_keys_and_joint_timestep_counting():
    env = make_ma_vec_env("PredatorPrey-3a", n_envs=4, seed=0)
    model = MA3PO("MlpPolicy", env, n_steps=25, batch_size=50, n_epochs=2, seed=0, device="cpu")
    capture = capture_logs(model)
    model.learn(200)
    assert model.num_timesteps == 200  # 2 rollouts of 25 steps of 4 copies; not x3 agents
    for key in (
        "train/intrinsic_reward_mean",
        "train/intrinsic_reward_std",
        "train/meta_grad_norm",
        "train/intrinsic_weight",
        "train/intrinsic_reward_share",
        "train/proxy_extrinsic_adv_corr",
        "train/proxy_value_loss",
        "train/value_loss",
        "train/entropy_loss",
        "train/clip_fraction",
        "train/approx_kl",
        "rollout/ep_rew_mean",
    ):
        assert key in capture.values, key
    assert len(model.ep_info_buffer) == 2 * 4  # 50 steps per copy = 2 team episodes per copy
    # the last iteration's diagnostics (recorded, not yet dumped) are those of the rollout still in the buffer
    logged, buffer = model.logger.name_to_value, model.rollout_buffer
    expected = np.corrcoef(buffer.proxy_advantages.ravel(), buffer.advantages.ravel())[0, 1]
    # (a fresh eta's rewards barely vary: the correlation is 1 - 8e-8 here, not the 1 of a correlation with itself)
    assert logged["train/proxy_extrinsic_adv_corr"] == pytest.approx(expected, abs=1e-12) and expected < 1 - 1e-9
    added = (buffer.proxy_advantages.astype(np.float64) - buffer.advantages).std() / buffer.advantages.std(dtype=np.float64)
    assert logged["train/intrinsic_advantage_share"] == pytest.approx(added, rel=1e-9) and added > 0


@pytest.mark.parametrize("coef", [0.05, 0.3])
def test_an_advantage_relative_lambda_is_the_intrinsic_share_of_the_actors_advantage(coef):
    """``intrinsic_scale="advantage_std"``: ``w`` is set per rollout so that std(Â^proxy − Â) = λ·std(Â); with
    the reward-relative λ the same η gives another share."""
    env = make_ma_vec_env("PredatorPrey-3a", n_envs=2, seed=0)
    shares = {}
    for scale in ("advantage_std", "reward_std"):
        model = MA3PO("MlpPolicy", env, n_steps=25, batch_size=50, n_epochs=1, seed=0, device="cpu",
                      intrinsic_coef=coef, intrinsic_scale=scale)  # fmt: skip
        model.learn(100)
        shares[scale] = model.logger.name_to_value["train/intrinsic_advantage_share"]
        buffer = model.rollout_buffer
        added = (buffer.proxy_advantages.astype(np.float64) - buffer.advantages).std()
        assert added / buffer.advantages.std(dtype=np.float64) == pytest.approx(shares[scale], rel=1e-9)
    assert shares["advantage_std"] == pytest.approx(coef, rel=1e-5)
    assert abs(shares["reward_std"] - coef) > 0.5 * coef


def test_an_advantage_relative_lambda_needs_the_centralised_proxy_critic():
    env = make_ma_vec_env("PredatorPrey-3a", n_envs=2, seed=0)
    with pytest.raises(ValueError, match="intrinsic_scale='advantage_std' needs proxy_critic='centralized', got 'local'"):
        MA3PO("MlpPolicy", env, intrinsic_scale="advantage_std", proxy_critic="local")


def test_the_advantage_share_is_zero_without_the_intrinsic_reward():
    """``train/intrinsic_advantage_share``: with λ = 0 the actors' advantage is MAPPO's, so what it adds is 0."""
    env = make_ma_vec_env("PredatorPrey-3a", n_envs=2, seed=0)
    model = MA3PO("MlpPolicy", env, n_steps=25, batch_size=50, n_epochs=1, seed=0, device="cpu", intrinsic_coef=0.0)
    model.learn(100)
    assert model.logger.name_to_value["train/intrinsic_advantage_share"] == 0.0


@pytest.mark.parametrize("episode_length, defined", [(1, False), (5, True)])
def test_the_intrinsic_share_is_undefined_for_a_constant_team_reward(episode_length, defined):
    """``train/intrinsic_reward_share`` divides by the rollout's team-reward std: NaN when that is 0 (every step
    rewarded alike, as predator-prey's early all-zero rollouts), not a ratio to 1e-8 (it logged 1e6)."""
    env = make_ma_vec_env(MultiAgentTestEnv, n_envs=2, seed=0, obs_dims=(2, 2), act_dims=(1, 1), episode_length=episode_length)
    model = MA3PO("MlpPolicy", env, n_steps=10, batch_size=20, n_epochs=1, seed=0, device="cpu")
    capture = capture_logs(model)
    model.learn(60)  # three rollouts: the logs of the first two iterations are written
    share = capture.values["train/intrinsic_reward_share"][-1]
    assert capture.values["train/intrinsic_reward_std"][-1] > 0
    assert (np.isfinite(share) and 0 < share < 10) if defined else np.isnan(share)
    if defined:  # the last iteration's, recorded, not yet dumped: of the rollout still in the buffer
        logged = model.logger.name_to_value
        expected = logged["train/intrinsic_weight"] * logged["train/intrinsic_reward_std"] / model.rollout_buffer.rewards.std()
        assert logged["train/intrinsic_reward_share"] == pytest.approx(expected, rel=1e-6)


def test_share_parameters_false_stacks_one_network_per_agent(hopper):
    env = hopper
    model = MA3PO("MlpPolicy", env, n_steps=32, batch_size=32, share_parameters=False, seed=0, device="cpu")
    first = model.policy.actor.mean_net.net[0]
    assert first.weight.shape == (3, 9, 64) and model.policy.actor.log_std.shape == (3, 1)
    # the proxy critic U(s, z^a) and η too (U was one shared network with an agent bias whatever the flag said)
    assert model.policy.proxy_critic.net[0].weight.shape == (3, 11 + 9, 64)
    assert model.policy.intrinsic_reward.net.net[0].weight.shape == (3, 9 + 1, 64)
    model.learn(64)
    shared = MA3PO("MlpPolicy", env, n_steps=32, batch_size=32, seed=0, device="cpu")
    assert shared.policy.actor.mean_net.net[0].agent_bias.shape == (3, 64)
    assert shared.policy.proxy_critic.net[0].agent_bias.shape == (3, 64)


def test_ortho_init_and_layer_norm_apply_to_the_intrinsic_reward_too(hopper):
    """η was built with orthogonal init and no LayerNorm whatever policy_kwargs said."""
    kwargs = {"net_arch": [64], "ortho_init": False, "layer_norm": True}
    model = MA3PO("MlpPolicy", hopper, n_steps=32, batch_size=32, seed=0, device="cpu", policy_kwargs=kwargs)
    for net in (model.policy.intrinsic_reward.net, model.policy.proxy_critic):
        assert any(isinstance(module, th.nn.LayerNorm) for module in net.modules())
        linear = next(m for m in net.modules() if hasattr(m, "ortho_init"))
        assert not linear.ortho_init and linear.bias.abs().sum() > 0  # PyTorch's init: non-zero biases
    default = MA3PO("MlpPolicy", hopper, n_steps=32, batch_size=32, seed=0, device="cpu")
    assert not any(isinstance(module, th.nn.LayerNorm) for module in default.policy.intrinsic_reward.modules())


def test_padded_action_dims_do_not_enter_log_probs_or_entropy():
    env = make_ma_vec_env("MaMuJoCo-Humanoid-9_8", n_envs=1, seed=0)
    model = MA3PO("MlpPolicy", env, n_steps=8, batch_size=8, device="cpu")
    actor = model.policy.actor
    obs = th.as_tensor(env.reset()).reshape(1, 2, -1)
    actions = th.zeros(1, 2, 9)
    base = actor(obs, actions)
    actions[0, 1, 8] = 5.0  # the lower body's padded dimension
    assert th.equal(actor(obs, actions), base)
    actions[0, 1, 7] = 5.0
    assert actor(obs, actions)[0, 1] != base[0, 1]
    with th.no_grad():
        actor.log_std[...] = 0.3
    entropy = actor.entropy()
    assert entropy.shape == (2,)
    assert (entropy[1] / entropy[0]).item() == pytest.approx(8 / 9, rel=1e-6)
    reward = model.policy.intrinsic_reward
    assert th.equal(reward(obs, actions), reward(obs, th.where(th.arange(9) == 8, 0.0, actions)))


@pytest.mark.parametrize("cls", [MA3PO, MAPPO, IPPO])
def test_save_load_restores_every_tensor_and_optimizer_and_resumes(cls, tmp_path, predator_prey):
    env = predator_prey
    rows = 3 if cls is IPPO else 1  # IPPO's num_timesteps counts agent rows (PPO's), the others joint steps
    model = cls("MlpPolicy", env, n_steps=16, batch_size=16 * rows, n_epochs=2, seed=0, device="cpu")
    model.learn(64)
    path = tmp_path / "model.zip"
    model.save(path)
    loaded = cls.load(path, env=env, device="cpu")
    assert type(loaded) is cls
    for (name, a), (_, b) in zip(model.policy.state_dict().items(), loaded.policy.state_dict().items(), strict=True):
        assert th.equal(a, b), name
    for optimizer in ("optimizer", "intrinsic_optimizer") if cls is MA3PO else ("optimizer",):
        saved = getattr(model.policy, optimizer).state_dict()
        restored = getattr(loaded.policy, optimizer).state_dict()
        assert saved["param_groups"] == restored["param_groups"]
        assert len(saved["state"]) == len(restored["state"]) > 0
        for key, state in saved["state"].items():
            for field, value in state.items():
                assert th.equal(th.as_tensor(value), th.as_tensor(restored["state"][key][field])), (optimizer, field)
    obs = env.reset()
    np.testing.assert_array_equal(model.predict(obs, deterministic=True)[0], loaded.predict(obs, deterministic=True)[0])
    # stochastic actions too: the same seed gives the same samples from the saved and the loaded std
    model.set_random_seed(5)
    sampled = model.predict(obs)[0]
    loaded.set_random_seed(5)
    np.testing.assert_array_equal(loaded.predict(obs)[0], sampled)
    assert loaded.num_timesteps == 64 * rows
    if cls is not IPPO:
        assert loaded.n_agents == 3
    loaded.learn(32, reset_num_timesteps=False)
    assert loaded.num_timesteps == 96 * rows


def test_failed_save_keeps_the_previous_file(tmp_path):
    env = make_ma_vec_env("PredatorPrey-3a", n_envs=1, seed=0)
    model = MA3PO("MlpPolicy", env, n_steps=16, batch_size=16, device="cpu")
    path = tmp_path / "model.zip"
    model.save(path)
    original = path.read_bytes()

    def broken_state_dict(*args, **kwargs):
        raise RuntimeError("disk full")

    model.policy.state_dict = broken_state_dict
    with pytest.raises(RuntimeError, match="disk full"):
        model.save(path)
    assert path.read_bytes() == original and os.listdir(tmp_path) == ["model.zip"]
    MA3PO.load(path, device="cpu")


def test_seeded_runs_are_identical():
    def run():
        model = MA3PO(
            "MlpPolicy", make_ma_vec_env("PredatorPrey-3a", n_envs=2), n_steps=16, batch_size=16, seed=3, device="cpu"
        )
        model.learn(64)
        return model.policy.state_dict()

    first, second = run(), run()
    assert all(th.equal(first[k], second[k]) for k in first)


@pytest.mark.parametrize("cls", [MAPPO, MA3PO])
def test_stochastic_actions_sample_the_policy_gaussian(cls):
    """``predict(deterministic=False)`` (what the stochastic evaluations and ``enjoy --stochastic`` use) samples
    N(mean, exp(log_std)) per agent and dimension; ``deterministic=True`` is the mean. Predator-prey's fresh policy
    acts near 0 and the std is small, so the action bounds clip nothing."""
    env = make_ma_vec_env("PredatorPrey-3a", n_envs=1, seed=0)
    model = cls("MlpPolicy", env, n_steps=8, batch_size=8, device="cpu", seed=0)
    with th.no_grad():
        model.policy.actor.log_std.copy_(th.tensor([-2.5, -3.0]))  # the two action dimensions apart
    copies = 4000
    obs = np.tile(env.reset(), (copies, 1))  # (copies * 3 agents, obs_dim)
    mean, _ = model.predict(obs, deterministic=True)
    sampled, _ = model.predict(obs, deterministic=False)
    mean, sampled = mean.reshape(copies, 3, 2), sampled.reshape(copies, 3, 2)
    assert (mean == mean[:1]).all() and (np.abs(mean) < 0.8).all()  # one action per agent, none near the bounds
    deviation = sampled - mean
    std = np.exp([-2.5, -3.0])
    np.testing.assert_allclose(deviation.std(0), np.broadcast_to(std, (3, 2)), rtol=0.05)  # standard error 1.1%
    assert (np.abs(deviation.mean(0)) < 4 * std / np.sqrt(copies)).all()
    assert not np.allclose(sampled[:, 0], sampled[:, 1])  # every agent draws its own noise


def test_predict_per_agent_dict_for_decentralised_execution():
    env = make_ma_vec_env(MultiAgentTestEnv, n_envs=1, seed=0)
    model = MA3PO("MlpPolicy", env, n_steps=8, batch_size=8, device="cpu")
    pz_env = MultiAgentTestEnv()
    observations, _ = pz_env.reset(seed=0)
    actions, _ = model.predict(observations, deterministic=True)
    assert set(actions) == {"agent_0", "agent_1"} and actions["agent_0"].shape == (2,) and actions["agent_1"].shape == (1,)
    pz_env.step(actions)  # the env accepts them as they are
    # arrays are VecEnv rows, a whole number of teams: SB3's own message offered a single row, '(5,)'
    for shape in ((3, 5), (5,), (2, 4), (2, 1, 5)):
        expected = rf"observation: expected VecEnv rows of shape \(n_envs \* 2, 5\) .* got shape {re.escape(str(shape))}\."
        with pytest.raises(ValueError, match=expected):
            model.predict(np.zeros(shape, dtype=np.float32))
    assert model.predict(np.zeros((4, 5), dtype=np.float32))[0].shape == (4, 2)
    rows, _ = model.predict(env.reset(), deterministic=True)
    np.testing.assert_allclose(rows[1, :1], actions["agent_1"], rtol=1e-6)
    wrong = {**observations, "agent_1": np.zeros((2, len(observations["agent_1"])))}  # a batch, not one copy's
    with pytest.raises(ValueError, match=r"observation of agent 'agent_1': expected shape \(\d+,\) .*got \(2, \d+\)"):
        model.predict(wrong)
    with pytest.raises(ValueError, match="missing \\['agent_0'\\]"):
        model.predict({"agent_1": observations["agent_1"]})
    with pytest.raises(
        ValueError, match=r"agents the team does not have: \['agent_9'\]; its agents: \['agent_0', 'agent_1'\]"
    ):
        model.predict({**observations, "agent_9": observations["agent_1"]})


def test_callbacks_eval_reports_the_team_return_and_checkpoints(tmp_path):
    env = make_ma_vec_env(MultiAgentTestEnv, n_envs=2, seed=0, episode_length=4)
    eval_env = make_ma_vec_env(MultiAgentTestEnv, n_envs=3, seed=1, episode_length=4)
    model = MA3PO("MlpPolicy", env, n_steps=8, batch_size=8, n_epochs=1, device="cpu")
    eval_callback = EvalCallback(eval_env, n_eval_episodes=6, eval_freq=8, log_path=str(tmp_path), verbose=0)
    checkpoints = CheckpointCallback(save_freq=8, save_path=str(tmp_path / "ckpt"), name_prefix="team")
    model.learn(32, callback=[eval_callback, checkpoints], progress_bar=True)
    results = np.load(tmp_path / "evaluations.npz")
    assert results["results"].shape == (2, 6)  # two evaluations of 6 team episodes, not 6 agent rows
    np.testing.assert_array_equal(results["results"], 10.0)  # team return of MultiAgentTestEnv: 1 + 2 + 3 + 4
    assert eval_callback.last_mean_reward == 10.0
    assert sorted(os.listdir(tmp_path / "ckpt")) == ["team_16_steps.zip", "team_32_steps.zip"]  # joint steps
    assert evaluate_policy(model, eval_env, n_eval_episodes=3) == (10.0, 0.0)


def test_sb3s_own_eval_callback_gets_a_warning_naming_ours():
    """SB3's EvalCallback is accepted (it runs) but counts each team episode once per agent row: ``learn`` says so,
    also inside a CallbackList or triggered by ``EveryNTimesteps``; ours, and the zoo's Optuna callback, do not warn."""
    from stable_baselines3.common.callbacks import CallbackList, EveryNTimesteps
    from stable_baselines3.common.callbacks import EvalCallback as SB3EvalCallback

    from sb3_ma3po.zoo import MultiAgentTrialEvalCallback

    env = make_ma_vec_env(MultiAgentTestEnv, n_envs=2, seed=0, episode_length=4)
    model = MAPPO("MlpPolicy", env, n_steps=8, batch_size=8, device="cpu")
    eval_env = make_ma_vec_env(MultiAgentTestEnv, n_envs=1, seed=1, episode_length=4)
    ours = "use sb3_ma3po.EvalCallback"
    with pytest.warns(UserWarning, match=ours):
        callbacks = [CheckpointCallback(100, "/tmp/unused"), SB3EvalCallback(eval_env, eval_freq=1000)]
        model.learn(8, callback=CallbackList(callbacks))
    with pytest.warns(UserWarning, match=ours):  # triggered by another callback
        model.learn(8, callback=EveryNTimesteps(1000, SB3EvalCallback(eval_env, eval_freq=1)))
    for callback in (
        EvalCallback(eval_env, eval_freq=1000),
        MultiAgentTrialEvalCallback(eval_env, trial=None),
        EveryNTimesteps(1000, EvalCallback(eval_env, eval_freq=1)),
    ):
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            model.learn(8, callback=callback)
        assert not [w for w in caught if ours in str(w.message)]


class CopyLengthEnv(MultiAgentTestEnv):
    """Copy ``c`` of a ``make_ma_vec_env(..., seed=s)`` has episodes of ``2 + (s + c) % 3`` steps, so a team return
    (1 + 2 + ... + length) tells which copy an episode came from."""

    def reset(self, seed=None, options=None):
        if seed is not None:
            self.episode_length = 2 + seed % 3
        return super().reset(seed=seed, options=options)


def test_evaluate_policy_counts_episodes_per_copy():
    """SB3's rule, episodes per copy: copy ``c`` of ``n`` contributes ``(n_eval_episodes + c) // n``, so a copy with
    short episodes cannot fill the count alone. 5 episodes of 3 copies (lengths 2, 3, 4: returns 3, 6, 10): 1, 2
    and 2, in the order they end (steps 2, 3, 4, 6, 8)."""
    env = make_ma_vec_env(CopyLengthEnv, n_envs=3, seed=0)
    model = MAPPO("MlpPolicy", env, n_steps=8, batch_size=8, device="cpu")
    returns, lengths = evaluate_policy(model, env, n_eval_episodes=5, return_episode_rewards=True)
    assert returns == [3.0, 6.0, 10.0, 6.0, 10.0] and lengths == [2, 3, 4, 3, 4]
    assert evaluate_policy(model, env, n_eval_episodes=5) == pytest.approx((7.0, np.std([3, 6, 10, 6, 10])))


def test_evaluate_policy_callback_render_threshold_and_warning():
    """SB3's remaining arguments, per env copy: ``callback`` once per copy and step until that copy's episodes are
    counted, with the copy's own ``done``; ``render`` once per step; ``reward_threshold`` checks the mean; ``warn``
    when there are fewer episodes than copies. Same env as above: copies with 1, 2, 2 episodes of 2, 3, 4 steps."""
    env = make_ma_vec_env(CopyLengthEnv, n_envs=3, seed=0)
    model = MAPPO("MlpPolicy", env, n_steps=8, batch_size=8, device="cpu")
    seen: dict[int, list[bool]] = {0: [], 1: [], 2: []}

    def callback(local_vars, global_vars):
        seen[local_vars["c"]].append(local_vars["done"])

    renders = []
    env.render = lambda *args, **kwargs: renders.append(1)
    evaluate_policy(model, env, n_eval_episodes=5, callback=callback, render=True)
    assert seen == {0: [False, True], 1: [False, False, True] * 2, 2: [False, False, False, True] * 2}
    assert len(renders) == 8  # the last episode (copy 2's second) ends at step 8
    assert evaluate_policy(model, env, n_eval_episodes=5, reward_threshold=6.9)[0] == 7.0
    with pytest.raises(AssertionError, match=r"Mean reward below threshold: 7\.00 < 7\.00"):
        evaluate_policy(model, env, n_eval_episodes=5, reward_threshold=7.0)
    with pytest.warns(UserWarning, match="Evaluated 2 episodes on 3 env copies: some copies were not used"):
        evaluate_policy(model, env, n_eval_episodes=2)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        evaluate_policy(model, env, n_eval_episodes=2, warn=False)
        evaluate_policy(model, env, n_eval_episodes=3)


def test_eval_callback_and_evaluate_policy_check_their_arguments_before_training(predator_prey, hopper):
    """Another team's eval env failed at the first evaluation (SB3's 'Unexpected observation shape', hours into a
    run); n_eval_episodes=0 evaluated to (nan, nan)."""
    model = MAPPO("MlpPolicy", predator_prey, n_steps=8, batch_size=8, device="cpu")
    with pytest.raises(ValueError, match=r"EvalCallback's eval_env: The env does not fit this model"):
        model.learn(16, callback=EvalCallback(hopper, eval_freq=4))
    assert model.num_timesteps == 0  # refused before any step
    with pytest.raises(ValueError, match="n_eval_episodes must be a positive integer, got 0"):
        model.learn(16, callback=EvalCallback(make_ma_vec_env("PredatorPrey-3a"), n_eval_episodes=0))
    for bad in (0, -1, 2.5, "3"):
        with pytest.raises(ValueError, match=f"n_eval_episodes must be a positive integer, got {bad!r}"):
            evaluate_policy(model, predator_prey, n_eval_episodes=bad)


def test_vec_normalize(predator_prey):
    env = VecNormalize(predator_prey)
    model = MAPPO("MlpPolicy", env, n_steps=16, batch_size=16, device="cpu")
    model.learn(64)
    # every step's 2 copies x 3 agents rows went through the statistics: the reset's and those of 32 steps
    assert model.get_vec_normalize_env() is env and env.obs_rms.count == pytest.approx(6 * (1 + 32) + 1e-4)


class _RecordStates(BaseCallback):
    """The global states of every rollout step, as ``collect_rollouts`` read them for the critic."""

    def __init__(self):
        super().__init__()
        self.states: list[np.ndarray] = []

    def _on_step(self) -> bool:
        self.states.append(np.array(self.locals["states"]))
        return True


@pytest.mark.parametrize("cls", [MAPPO, MA3PO])
@pytest.mark.parametrize("vec_normalize", [False, True])
def test_state_normalisation_tracks_the_rollouts_states_and_is_saved_with_the_model(cls, vec_normalize, hopper, tmp_path):
    """``normalize_state``: the critic's running statistics are those of every global state the rollouts read,
    with VecNormalize (which normalises the observations only, not these states) as without; they are saved with
    the model, and a loaded model goes on counting from them instead of starting again."""
    env = VecNormalize(hopper) if vec_normalize else hopper
    model = cls("MlpPolicy", env, n_steps=16, batch_size=32, policy_kwargs=dict(normalize_state=True), seed=0,
                device="cpu")  # fmt: skip
    first = _RecordStates()
    model.learn(64, callback=first)  # 2 rollouts of 16 steps x 2 copies
    normalizer = model.policy.centralized_critic.state_normalizer

    def assert_statistics_of(states):
        # the statistics start as a pseudo-sample of count 1e-4, mean 0 and variance 1; merging is exact
        states, n, prior = states.astype(np.float64), len(states), 1e-4
        mean, var, total = states.mean(0), states.var(0), len(states) + prior
        assert normalizer.count.item() == pytest.approx(total, rel=1e-12)
        np.testing.assert_allclose(normalizer.mean.numpy(), mean * n / total, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(normalizer.var.numpy(), (prior + n * var + mean**2 * prior * n / total) / total,
                                   rtol=1e-9, atol=1e-12)  # fmt: skip

    states = np.concatenate(first.states)
    assert states.shape == (64, hopper.state_dim)
    assert_statistics_of(states)
    if vec_normalize:  # VecNormalize normalised the observations (its own statistics), not the critic's states
        assert env.obs_rms.count == pytest.approx(6 * (1 + 32) + 1e-4)
    raw = make_ma_vec_env("MaMuJoCo-Hopper-3x1", n_envs=2, seed=0)  # the same seeds, no wrapper: the reset's states
    raw.seed(0)
    raw.reset()
    np.testing.assert_array_equal(states[:2], raw.states)
    raw.close()

    path = tmp_path / "model.zip"
    model.save(path)
    loaded = cls.load(path, env=env, device="cpu")
    restored = loaded.policy.centralized_critic.state_normalizer
    for name in ("mean", "var", "count"):
        assert th.equal(getattr(restored, name), getattr(normalizer, name)), name
    second = _RecordStates()
    loaded.learn(32, reset_num_timesteps=False, callback=second)
    normalizer = restored
    assert_statistics_of(np.concatenate([states, *second.states]))


def test_value_clipping_bounds_the_critics_move_from_the_rollouts_values():
    """SB3's ``clip_range_vf``: the prediction is clipped to ``old ± clip`` before the squared error, and a clipped
    prediction gets no gradient."""
    values = th.tensor([3.0, 1.2, -2.0], requires_grad=True)
    old, returns = th.tensor([1.0, 1.0, 0.0]), th.tensor([0.0, 2.0, 1.0])
    loss = value_loss(values, old, returns, clip_range_vf=0.5)  # clipped to 1.5, 1.2, -0.5
    assert loss.item() == pytest.approx((1.5**2 + 0.8**2 + 1.5**2) / 3)
    loss.backward()
    np.testing.assert_allclose(values.grad.numpy(), [0.0, 2 * (1.2 - 2.0) / 3, 0.0], rtol=1e-6)
    assert value_loss(values, old, returns, None).item() == pytest.approx((9 + 0.64 + 9) / 3)


@pytest.mark.parametrize("cls", [MAPPO, MA3PO])
def test_value_clipping_acts_from_the_second_step_of_a_phase(cls, hopper):
    """Within the policy phase the critic starts at the rollout's values, so the first step is the same with and
    without ``clip_range_vf``; a tiny clip range then stops the critic's loss from pulling it further (MA3PO's proxy
    critic too), so the phase ends elsewhere."""

    def phase(n_epochs, clip_range_vf):
        model = cls("MlpPolicy", hopper, n_steps=16, batch_size=32, n_epochs=n_epochs, seed=0, device="cpu",
                    clip_range_vf=clip_range_vf)  # fmt: skip
        model.learn(16)  # one rollout of 16 steps x 2 copies, one minibatch per epoch
        return th.cat([p.detach().flatten() for p in model.policy.parameters()])

    # measured: equal to the bit here; a tiny clip moves the second step's parameters by 1.2e-4 (MAPPO) and 7e-4
    # (MA3PO) at most. 1e-6 leaves room for another machine's rounding of ``old + (values - old)``.
    th.testing.assert_close(phase(1, 1e-6), phase(1, None), rtol=0, atol=1e-6)
    assert (phase(2, 1e-6) - phase(2, None)).abs().max() > 1e-5
    th.testing.assert_close(phase(2, 1e6), phase(2, None), rtol=0, atol=1e-6)


@pytest.mark.parametrize("critic_input", ["state", "agent_specific"])
def test_the_critic_reads_the_state_or_the_agent_specific_state(hopper, critic_input):
    """``critic_input="state"``: one value per copy, the agents' observations unread; ``"agent_specific"`` (s ⊕ z^a ⊕
    a's id): an agent's value depends on its own observation and id, not on the other agents'."""
    model = MAPPO("MlpPolicy", hopper, n_steps=8, batch_size=8, seed=0, device="cpu",
                  policy_kwargs=dict(critic_input=critic_input))  # fmt: skip
    critic = model.policy.centralized_critic
    if critic_input == "agent_specific":  # the id's weights (the first layer's agent bias) start at 0
        with th.no_grad():
            critic.net.net[0].agent_bias.normal_()
    states, obs = th.randn(5, 11), th.randn(5, 3, 9)
    changed = obs.clone()
    changed[:, 1] += 1.0  # agent 1's observation only
    with th.no_grad():
        before, after = critic.values(states, obs), critic.values(states, changed)
        same_obs = critic.values(states, obs[:, :1].expand(5, 3, 9))  # every agent sees agent 0's observation
    if critic_input == "state":
        assert th.equal(before, after) and th.equal(before, before[:, :1].expand(5, 3))
    else:
        assert th.equal(before[:, [0, 2]], after[:, [0, 2]]) and not th.allclose(before[:, 1], after[:, 1])
        assert not th.allclose(same_obs[:, 0], same_obs[:, 1])  # the same input but the agent's id: other values


def test_target_kl_stops_the_policy_phase_at_the_first_step_past_it(predator_prey):
    """SB3's rule: a minibatch whose approximate KL to the rollout's policy is above 1.5 x target_kl stops the phase
    before its step. The first minibatch's KL is 0 (nothing has moved), the second's is not: with a tiny target_kl
    every iteration makes one optimizer step, without it n_epochs x minibatches (4 x 2). ``train/policy_steps`` is
    the last iteration's count (recorded, not yet dumped)."""
    steps, logged = {}, {}
    for target_kl in (None, 1e-12):
        model = MAPPO(
            "MlpPolicy", predator_prey, n_steps=16, batch_size=16, n_epochs=4, target_kl=target_kl, seed=0, device="cpu"
        )
        model.learn(64)  # 2 iterations of 16 steps x 2 copies: 32 joint transitions, 2 minibatches
        steps[target_kl] = {int(state["step"]) for state in model.policy.optimizer.state.values()}
        logged[target_kl] = model.logger.name_to_value["train/policy_steps"]
    assert steps == {None: {2 * 4 * 2}, 1e-12: {2}}
    assert logged == {None: 4 * 2, 1e-12: 1}


@pytest.mark.parametrize("cls", [MAPPO, MA3PO])
def test_grad_norm_logs_the_norm_before_clipping_and_the_share_clipped(cls, predator_prey):
    """``train/grad_norm`` is the mean over the phase's steps of the actors' and critic's gradient norm before
    clipping (computed here from the gradients themselves, unclipped with an infinite ``max_grad_norm``);
    ``train/grad_clipped_fraction`` is 0 then, and 1 with a ``max_grad_norm`` every step exceeds, where the norm
    logged is still the one before clipping."""
    logged = {}
    for max_grad_norm in (float("inf"), 1e-8):
        model = cls("MlpPolicy", predator_prey, n_steps=16, batch_size=16, n_epochs=2, max_grad_norm=max_grad_norm,
                    seed=0, device="cpu")  # fmt: skip
        norms, hook = [], model._before_optimizer_step
        params = model.policy.clip_groups[0]

        def record(indices, grad_norms, hook=hook, norms=norms, params=params):
            norms.append(th.linalg.vector_norm(th.stack([p.grad.norm() for p in params if p.grad is not None])).item())
            hook(indices, grad_norms)

        model._before_optimizer_step = record
        model.learn(16 * 2)  # one iteration: 32 joint transitions, 2 minibatches x 2 epochs
        assert len(norms) == 4
        values = model.logger.name_to_value
        logged[max_grad_norm] = (values["train/grad_norm"], values["train/grad_clipped_fraction"])
        if max_grad_norm == float("inf"):
            assert logged[max_grad_norm] == (pytest.approx(np.mean(norms), rel=1e-5), 0.0)
        else:  # the gradients stepped with are clipped to 1e-8; the logged norm is the one before
            assert max(norms) == pytest.approx(1e-8, rel=1e-3) and logged[max_grad_norm][1] == 1.0
            assert logged[max_grad_norm][0] > 1e-3


def record_step_sizes(model) -> list[float]:
    """The α of each of ``model``'s MA3PO phase records from now on (``_phase_record`` wrapped, its records kept)."""
    step_sizes, make = [], model._phase_record

    def phase_record(recorder):
        record = make(recorder)
        step_sizes.append(record.step_size)
        return record

    model._phase_record = phase_record
    return step_sizes


@pytest.mark.parametrize("cls", [MAPPO, MA3PO])
def test_lr_target_kl_moves_the_step_size_by_the_phase_kl_within_its_range(cls, predator_prey, tmp_path):
    """``lr_target_kl``: after a phase whose KL is above 2x the target, α is divided by 1.5; below half, multiplied
    by 1.5; within 1/100 and 1 times learning_rate. The α logged and set on the optimizer at each phase follows it,
    MA3PO's phase record (what its meta-gradient replays) has the α the phase used, and the factor is saved."""
    lrs, records, models = {}, {}, {}
    for target in (None, 1e6, 1e-12, "down-up"):  # none; every KL below half; every KL above twice; cut, then back
        model = cls("MlpPolicy", predator_prey, n_steps=16, batch_size=16, n_epochs=2, learning_rate=1e-3,
                    lr_target_kl=1e-12 if target == "down-up" else target, seed=0, device="cpu")  # fmt: skip
        logs = capture_logs(model)
        if cls is MA3PO:  # the α of every phase record the meta step replays
            records[target] = record_step_sizes(model)
        if target == "down-up":  # 3 phases above twice the target, then 5 below half of it
            model.learn(16 * 2 * 3)
            model.lr_target_kl = 1e6
            model.learn(16 * 2 * 5, reset_num_timesteps=False)
        else:
            model.learn(16 * 2 * 8)  # 8 iterations of 16 steps x 2 copies
        # every phase's α: those dumped, and the last phase's (recorded, not yet dumped)
        lrs[target] = [*logs.values["train/learning_rate"], model.logger.name_to_value["train/learning_rate"]]
        models[target] = model
        assert {group["lr"] for group in model.policy.optimizer.param_groups} == {lrs[target][-1]}
    assert lrs[None] == pytest.approx([1e-3] * 8)
    assert lrs[1e6] == pytest.approx([1e-3] * 8)  # never above learning_rate
    assert lrs[1e-12] == pytest.approx([1e-3 * 1.5**-k for k in range(8)])
    assert lrs["down-up"] == pytest.approx([1e-3 * 1.5**-k for k in (0, 1, 2, 3, 2, 1, 0, 0)])
    if cls is MA3PO:
        for target, step_sizes in records.items():
            assert step_sizes == pytest.approx(lrs[target])
    models[1e-12].save(tmp_path / "m.zip")  # the factor goes on from where it was: 1e-3 / 1.5^8
    loaded = cls.load(tmp_path / "m.zip", env=predator_prey, device="cpu")
    logs = capture_logs(loaded)
    loaded.learn(16 * 2, reset_num_timesteps=False)
    assert loaded.logger.name_to_value["train/learning_rate"] == pytest.approx(1e-3 * 1.5**-8)
    off = cls.load(tmp_path / "m.zip", env=predator_prey, device="cpu", lr_target_kl=None)  # α is learning_rate's
    off.learn(16 * 2, reset_num_timesteps=False)
    assert off.logger.name_to_value["train/learning_rate"] == pytest.approx(1e-3)
    for _ in range(20):  # the floor: 1/100 of learning_rate; a phase without a KL (NaN) leaves α as it is
        loaded._adapt_learning_rate(1.0)
    loaded._adapt_learning_rate(float("nan"))
    assert loaded._policy_learning_rate() == pytest.approx(1e-5)


def test_lr_target_kl_must_be_positive(predator_prey):
    with pytest.raises(ValueError, match="lr_target_kl"):
        MAPPO("MlpPolicy", predator_prey, lr_target_kl=0.0, device="cpu")


def test_value_normalisation_tracks_every_rollouts_returns(predator_prey):
    """``normalize_value`` (ValueNorm): the running statistics are those of every rollout's returns so far, and the
    critic's values are the network's output mapped back into reward units by them."""
    returns = []

    class Record(BaseCallback):
        def _on_step(self) -> bool:
            return True

        def _on_rollout_end(self) -> None:
            returns.append(self.model.rollout_buffer.returns.copy())

    model = MAPPO("MlpPolicy", predator_prey, n_steps=16, batch_size=16, seed=0, device="cpu",
                  policy_kwargs=dict(normalize_value=True))  # fmt: skip
    model.learn(96, callback=Record())
    seen = np.concatenate([r.ravel() for r in returns])
    assert len(returns) == 3 and seen.std() > 0
    normalizer = model.policy.centralized_critic.value_normalizer
    assert float(normalizer.mean) == pytest.approx(seen.mean(), rel=1e-6, abs=1e-9)
    assert float(normalizer.var) == pytest.approx(seen.var(), rel=1e-4)
    critic = model.policy.centralized_critic
    states, obs = th.randn(4, predator_prey.state_space.shape[0]), th.randn(4, 3, predator_prey.observation_space.shape[0])
    with th.no_grad():
        raw, values = critic(states, obs), critic.values(states, obs)
    th.testing.assert_close(values, raw * th.sqrt(normalizer.var + normalizer.epsilon).float() + normalizer.mean.float())


def test_env_id_string():
    model = MA3PO("MlpPolicy", "PredatorPrey-3a", n_steps=16, batch_size=16, device="cpu")
    assert model.n_agents == 3 and model.rollout_buffer.n_envs == 1


# --- bad input --------------------------------------------------------------------------------------
def test_single_agent_vec_env_is_rejected():
    import gymnasium

    with pytest.raises(TypeError, match="make_ma_vec_env"):
        MA3PO("MlpPolicy", DummyVecEnv([lambda: gymnasium.make("Pendulum-v1")]))


def test_batch_size_larger_than_the_rollout():
    with pytest.raises(ValueError, match=r"batch_size=256 is larger than the rollout: n_steps \* n_envs = 16 \* 2 = 32"):
        MA3PO("MlpPolicy", make_ma_vec_env("PredatorPrey-3a", n_envs=2), n_steps=16, batch_size=256)


def test_loading_onto_a_different_team_names_both(tmp_path):
    model = MA3PO("MlpPolicy", make_ma_vec_env(MultiAgentTestEnv, obs_dims=(3, 5), act_dims=(2, 1)), n_steps=8, batch_size=8)
    model.save(tmp_path / "m.zip")
    other = make_ma_vec_env(MultiAgentTestEnv, obs_dims=(5, 5, 5), act_dims=(2, 2, 2))
    with pytest.raises(
        ValueError, match=r"model has .* = \(2, \(3, 5\), \(2, 1\), 2\), the env has \(3, \(5, 5, 5\), \(2, 2, 2\), 2\)"
    ):
        MA3PO.load(tmp_path / "m.zip", env=other)
    # the same sizes, other action bounds: both sides' bounds, per agent
    env_kwargs = dict(obs_dims=(3, 5), act_dims=(1, 1))
    model = MAPPO("MlpPolicy", make_ma_vec_env(MultiAgentTestEnv, action_bounds=[(-1, 1), (0, 10)], **env_kwargs),
                  n_steps=8, batch_size=8)  # fmt: skip
    narrower = make_ma_vec_env(MultiAgentTestEnv, action_bounds=[(-1, 1), (0, 5)], **env_kwargs)
    with pytest.raises(
        ValueError,
        match=r"The model's: agent_0 low=\[-1.0\], high=\[1.0\], agent_1 low=\[0.0\], high=\[10.0\]; "
        r"the env's: agent_0 low=\[-1.0\], high=\[1.0\], agent_1 low=\[0.0\], high=\[5.0\]\.",
    ):
        model.set_env(narrower)
    with pytest.raises(ValueError, match=r"the env's: every agent low=\[-1.0\], high=\[1.0\]\."):
        model.set_env(make_ma_vec_env(MultiAgentTestEnv, **env_kwargs))


def test_a_model_loads_onto_fewer_copies_to_evaluate_and_trains_there_with_a_batch_that_fits(tmp_path):
    """``enjoy`` evaluates on one env copy: a model trained on 4 with a batch larger than one copy's rollout
    failed to load. It loads, predicts, and ``learn`` refuses until ``batch_size`` fits; ``set_env`` refuses
    another number of copies naming both (SB3 asserts on the agent rows)."""
    four = make_ma_vec_env("PredatorPrey-3a", n_envs=4, seed=0)
    model = MAPPO("MlpPolicy", four, n_steps=8, batch_size=32, seed=0, device="cpu")
    model.learn(32)
    model.save(tmp_path / "m.zip")
    one = make_ma_vec_env("PredatorPrey-3a", n_envs=1, seed=0)
    loaded = MAPPO.load(tmp_path / "m.zip", env=one, device="cpu")
    obs = one.reset()
    np.testing.assert_array_equal(loaded.predict(obs, deterministic=True)[0], model.predict(obs, deterministic=True)[0])
    assert evaluate_policy(loaded, one, n_eval_episodes=1)[0] >= 0
    with pytest.raises(ValueError, match=r"batch_size=32 is larger than the rollout: n_steps \* n_envs = 8 \* 1 = 8 .*"
                                         r"load\(\.\.\., batch_size=\.\.\.\)"):  # fmt: skip
        loaded.learn(8)
    assert loaded.num_timesteps == 32  # refused before any step
    MAPPO.load(tmp_path / "m.zip", env=one, batch_size=8, device="cpu").learn(8)
    with pytest.raises(ValueError, match=r"set_env: the env has 1 env copies, the model was made for 4"):
        model.set_env(one)


def test_bad_arguments():
    env = make_ma_vec_env("PredatorPrey-3a")
    with pytest.raises(ValueError, match="meta_samples"):
        MA3PO("MlpPolicy", env, meta_samples="later")
    with pytest.raises(ValueError, match="gSDE"):
        MA3PO("MlpPolicy", env, use_sde=True)
    with pytest.raises(ValueError, match="Discrete"):
        make_ma_vec_env(MultiAgentTestEnv, discrete_agent=0)
    for name, value in (("n_steps", 0), ("n_epochs", 0), ("n_epochs", 2.5)):
        with pytest.raises(ValueError, match=f"{name} must be a positive integer, got {value}"):
            MAPPO("MlpPolicy", env, batch_size=2, **{name: value})
    for value in (-1, float("nan"), "0.1", float("inf")):
        with pytest.raises(ValueError, match=r"intrinsic_coef \(lambda\) must be a finite number >= 0"):
            MA3PO("MlpPolicy", env, intrinsic_coef=value)


# Arguments SB3's PPO takes and then fails on obscurely (a TypeError deep in the buffer, a torch index error) or trains
# on silently although they make no sense; strings for flags, which read as true.
BAD_ARGUMENTS = [
    ({"gamma": 1.5}, r"gamma must be a finite number in \[0, 1\], got 1.5"),
    ({"gamma": "0.99"}, r"gamma must be a finite number in \[0, 1\], got '0.99'"),
    ({"gae_lambda": -1}, r"gae_lambda must be a finite number in \[0, 1\]"),
    ({"clip_range": 0}, r"clip_range must be a finite number > 0 or a schedule"),
    ({"clip_range": float("nan")}, r"clip_range must be a finite number > 0"),
    ({"clip_range_vf": -0.1}, r"clip_range_vf must be a finite number > 0 or a schedule \(a callable\) or None"),
    ({"ent_coef": "x"}, r"ent_coef must be a finite number"),
    ({"ent_coef": float("inf")}, r"ent_coef must be a finite number, got inf\."),  # was 'a finite number <= inf'
    ({"vf_coef": -1}, r"vf_coef must be a finite number >= 0"),
    ({"max_grad_norm": -1}, r"max_grad_norm must be a number > 0"),
    ({"target_kl": -1}, r"target_kl must be a finite number > 0 or None"),
    ({"stats_window_size": 0}, r"stats_window_size must be a positive integer"),
    ({"batch_size": 16.5}, r"batch_size must be an integer >= 2, got 16.5"),
    ({"batch_size": "16"}, r"batch_size must be an integer >= 2, got '16'"),
    ({"share_parameters": "False"}, r"share_parameters must be True or False, got 'False'"),
    ({"normalize_advantage": "no"}, r"normalize_advantage must be True or False"),
    ({"policy_kwargs": {"normalize_value": "yes"}}, r"normalize_value must be True or False"),
    ({"policy_kwargs": {"layer_norm": 1}}, r"layer_norm must be True or False"),
    ({"policy_kwargs": {"net_arch": "64"}}, r"net_arch of \w+: expected a list of positive hidden layer sizes"),
    ({"policy_kwargs": {"net_arch": {"pi": "x"}}}, r"net_arch of \w+: expected a list"),
    ({"policy_kwargs": {"log_std_init": float("nan")}}, r"log_std_init must be a finite number"),
    # SB3's buffer keeps neither the states nor the critics' values (it used to fail with a TypeError in setup)
    ({"rollout_buffer_class": RolloutBuffer}, r"rollout_buffer_class must be a subclass of \S+\.MAPPORolloutBuffer"),
    ({"step_bonus": float("inf")}, r"step_bonus must be a finite number, got inf"),
    ({"step_bonus": None}, r"step_bonus must be a finite number, got None"),
    # was: TypeError "MAPPOPolicy() got multiple values for keyword argument 'share_parameters'"
    ({"policy_kwargs": {"share_parameters": False}}, r"'share_parameters' is an argument of MAPPO .* share_parameters=F"),
    ({"policy_kwargs": {"n_agents": 3}}, r"policy_kwargs: 'n_agents' is set by MAPPO \(from the env"),
]
MA3PO_BAD_ARGUMENTS = [
    ({"intrinsic_lr": -1e-3}, r"intrinsic_lr must be a finite number > 0 or a schedule"),
    ({"meta_unroll_steps": 2.0}, r"meta_unroll_steps must be a positive integer"),
    ({"fixed_intrinsic_reward": "1"}, r"fixed_intrinsic_reward must be a finite number or None, got '1'"),
    ({"fixed_intrinsic_reward": float("inf")}, r"fixed_intrinsic_reward must be a finite number or None, got inf"),
    ({"center_intrinsic_reward": 1}, r"center_intrinsic_reward must be True or False, got 1"),
    ({"center_intrinsic_reward": True, "fixed_intrinsic_reward": 1.0}, r"center_intrinsic_reward=True with a fixed"),
    ({"intrinsic_reward_offset": None}, r"intrinsic_reward_offset must be a finite number, got None"),
    ({"intrinsic_reward_offset": float("nan")}, r"intrinsic_reward_offset must be a finite number, got nan"),
    ({"intrinsic_reward_offset": 1.0, "fixed_intrinsic_reward": 1.0}, r"intrinsic_reward_offset=1.0 with fixed_intr"),
    ({"meta_gae_lambda": 1.5}, r"meta_gae_lambda must be a finite number in \[0, 1\] or None, got 1.5"),
    ({"meta_gae_lambda": "1"}, r"meta_gae_lambda must be a finite number in \[0, 1\] or None, got '1'"),
    ({"intrinsic_offset_lr": 0.0}, r"intrinsic_offset_lr must be a finite number > 0 or None, got 0"),
    ({"intrinsic_offset_lr": "0.1"}, r"intrinsic_offset_lr must be a finite number > 0 or None, got '0.1'"),
    ({"intrinsic_offset_lr": 0.1, "fixed_intrinsic_reward": 1.0}, r"intrinsic_offset_lr=0.1 with fixed_intrinsic_rew"),
    ({"policy_kwargs": {"intrinsic_reward_bound": 0}}, r"intrinsic_reward_bound must be a finite number > 0"),
    ({"rollout_buffer_class": MAPPORolloutBuffer}, r"rollout_buffer_class must be a subclass of \S+\.MA3PORolloutBuffer"),
    ({"policy_kwargs": {"proxy_critic": "local"}}, r"'proxy_critic' is an argument of MA3PO .* proxy_critic='local'"),
]


@pytest.mark.parametrize(("kwargs", "message"), BAD_ARGUMENTS + [(k, m) for k, m in MA3PO_BAD_ARGUMENTS])
def test_bad_on_policy_arguments_are_refused_naming_them(kwargs, message, predator_prey):
    cls = MA3PO if any(kwargs == bad for bad, _ in MA3PO_BAD_ARGUMENTS) else MAPPO
    with pytest.raises(ValueError, match=message):
        cls("MlpPolicy", predator_prey, n_steps=8, batch_size=kwargs.pop("batch_size", 8), **kwargs)


def test_a_rollout_buffer_subclass_is_used(predator_prey):
    class CountingBuffer(MA3PORolloutBuffer):
        added = 0

        def add(self, *args, **kwargs):
            type(self).added += 1
            super().add(*args, **kwargs)

    model = MA3PO("MlpPolicy", predator_prey, n_steps=8, batch_size=8, rollout_buffer_class=CountingBuffer)
    model.learn(8)
    assert isinstance(model.rollout_buffer, CountingBuffer) and CountingBuffer.added == 8


def test_numpy_scalars_are_accepted_as_arguments(predator_prey):
    """They were refused as 'must be a number' (``isinstance(value, float)``); a float32 ``learning_rate`` by SB3's
    schedule, a numpy ``train_freq`` by SB3's 'must be an integer and not 2'. They are kept as Python numbers."""
    model = MA3PO(
        "MlpPolicy", predator_prey, n_steps=np.int64(8), batch_size=np.int64(8), intrinsic_coef=np.float32(0.1),
        meta_unroll_steps=np.int64(4), gamma=np.float64(0.99), share_parameters=np.bool_(True),
        learning_rate=np.float32(1e-3),
    )  # fmt: skip
    model.learn(16)
    assert model.num_timesteps == 16 and type(model.learning_rate) is float
    for train_freq in (np.int64(2), (np.int64(1), "episode")):
        off_policy = MADDPG("MlpPolicy", predator_prey, learning_starts=np.int64(0), batch_size=np.int64(8),
                            train_freq=train_freq, learning_rate=np.float32(1e-3))  # fmt: skip
        off_policy.learn(50)
        assert type(off_policy.train_freq.frequency) is int and type(off_policy.learning_rate) is float
    assert off_policy.train_freq.unit.value == "episode" and off_policy._n_updates > 0


def test_load_overrides_are_checked_like_the_constructors(tmp_path, predator_prey):
    """``load(..., n_steps=0)`` loaded and then failed in ``learn`` with an UnboundLocalError; ``n_epochs=0`` with
    a torch stack error; a batch larger than the rollout trained silently (now ``learn`` refuses it)."""
    MAPPO("MlpPolicy", predator_prey, n_steps=8, batch_size=8).save(tmp_path / "model.zip")
    for overrides, message in (
        ({"n_steps": 0}, "n_steps must be a positive integer"),
        ({"n_epochs": 0}, "n_epochs must be a positive integer"),
        ({"clip_range": -1.0}, "clip_range must be a finite number > 0"),
    ):
        with pytest.raises(ValueError, match=message):
            MAPPO.load(tmp_path / "model.zip", env=predator_prey, **overrides)
        with pytest.raises(ValueError, match=message):
            MAPPO.load(tmp_path / "model.zip", env=predator_prey, custom_objects=overrides)
    loaded = MAPPO.load(tmp_path / "model.zip", env=predator_prey, n_epochs=2)  # a valid one still loads
    assert loaded.n_epochs == 2
    # a batch larger than the rollout loads (a model evaluates on fewer copies) and refuses to train
    loaded = MAPPO.load(tmp_path / "model.zip", env=predator_prey, batch_size=10**6)
    with pytest.raises(ValueError, match="batch_size=1000000 is larger than the rollout"):
        loaded.learn(8)


# --- learning ---------------------------------------------------------------------------------------


@pytest.mark.slow
@pytest.mark.timeout(1200)  # a hang guard: 17x the ~70 s this takes on an idle 2-core machine
def test_ma3po_learns_predator_prey_beyond_random():
    """150k joint steps (~70 s here). Measured with this setup, 400 evaluation episodes each: trained
    (deterministic) 3.15, 3.23, 4.33, 3.75, 3.83 for seeds 0-4; the random policy 0.70, 0.68, 1.08, 0.93,
    1.05 (evaluation seeds 1000-1004). The smallest gap is 2.07; the test asks for 1.0."""
    env = make_ma_vec_env("PredatorPrey-3a", n_envs=8, seed=0)
    model = MA3PO("MlpPolicy", env, learning_rate=1e-3, n_steps=256, batch_size=512, n_epochs=5, seed=0, device="cpu")
    model.learn(150_000)
    eval_env = make_ma_vec_env("PredatorPrey-3a", n_envs=8, seed=1000)
    trained, _ = evaluate_policy(model, eval_env, n_eval_episodes=400, deterministic=True)
    random, _ = evaluate_policy(RandomMultiAgentPolicy(eval_env.action_space, seed=0), eval_env, n_eval_episodes=400)
    assert trained > random + 1.0, (trained, random)


# --- saving and loading: what a shared results folder needs -----------------------------------------
def test_saved_files_respect_the_umask_and_existing_modes(tmp_path):
    model = MAPPO("MlpPolicy", make_ma_vec_env("PredatorPrey-3a", n_envs=1), n_steps=16, batch_size=16, device="cpu")
    old_umask = os.umask(0o022)
    try:
        model.save(tmp_path / "new.zip")
        assert (tmp_path / "new.zip").stat().st_mode & 0o777 == 0o644  # what SB3's plain write gives under umask 022
        (tmp_path / "shared.zip").write_bytes(b"old")
        os.chmod(tmp_path / "shared.zip", 0o664)
        model.save(tmp_path / "shared.zip")  # overwriting keeps the file's mode, as open(..., "w") does
        assert (tmp_path / "shared.zip").stat().st_mode & 0o777 == 0o664
    finally:
        os.umask(old_umask)


def test_saving_through_a_symlink_writes_its_target(tmp_path):
    model = MAPPO("MlpPolicy", make_ma_vec_env("PredatorPrey-3a", n_envs=1), n_steps=16, batch_size=16, device="cpu")
    (tmp_path / "store").mkdir()
    target = tmp_path / "store" / "model.zip"
    target.write_bytes(b"old")
    link = tmp_path / "latest.zip"
    link.symlink_to(target)
    model.save(link)
    assert link.is_symlink() and os.readlink(link) == str(target)
    assert target.read_bytes()[:2] == b"PK"  # the target now holds the model
    assert MAPPO.load(link, device="cpu").n_agents == 3


@pytest.mark.parametrize("saver, loader", [(MA3PO, MAPPO), (MAPPO, MA3PO)])
def test_loading_with_the_wrong_class_names_the_saved_one(saver, loader, tmp_path):
    model = saver("MlpPolicy", make_ma_vec_env("PredatorPrey-3a", n_envs=1), n_steps=16, batch_size=16, device="cpu")
    model.save(tmp_path / "model.zip")
    with pytest.raises(
        ValueError, match=rf"holds a {saver.__name__} model, not a {loader.__name__} one: load it with {saver.__name__}.load"
    ):
        loader.load(tmp_path / "model.zip", device="cpu")
    assert type(saver.load(tmp_path / "model")) is saver  # the suffix-less path SB3 accepts
    with open(tmp_path / "model.zip", "rb") as file:  # and a file object
        assert type(saver.load(file)) is saver


@pytest.mark.parametrize("cls", [MAPPO, MA3PO, IPPO, MADDPG])
def test_learn_checks_its_arguments(cls, predator_prey, tmp_path):
    """SB3 returned at once on learn(-5), divided by zero after the first rollout with log_interval=0 and asserted
    bare without an env."""
    kwargs = {"learning_starts": 4, "batch_size": 4} if cls is MADDPG else {"n_steps": 8, "batch_size": 8}
    model = cls("MlpPolicy", predator_prey, device="cpu", **kwargs)
    with pytest.raises(ValueError, match=r"total_timesteps must be an integer >= 0 .*got -5"):
        model.learn(-5)
    with pytest.raises(ValueError, match="log_interval must be a positive integer or None, got 0"):
        model.learn(16, log_interval=0)
    model.save(tmp_path / "model.zip")
    with pytest.raises(ValueError, match="no env to learn on"):
        cls.load(tmp_path / "model.zip", device="cpu").learn(16)
    assert model.learn(0).num_timesteps == 0 and model.learn(16, log_interval=None).num_timesteps >= 16
    # a float of integral value is a budget, as in SB3 (`learn(1e5)`, a YAML's `!!float 1e6`)
    steps = model.learn(16).num_timesteps
    for budget in (16.0, np.float32(16.0)):
        assert model.learn(budget).num_timesteps == steps and isinstance(model._total_timesteps, int)
    for bad in (16.5, float("inf"), "16"):
        with pytest.raises(ValueError, match=rf"total_timesteps must be an integer >= 0 .*got {bad!r}"):
            model.learn(bad)


def test_loading_a_stable_baselines3_zip_says_so(tmp_path):
    """A zip of SB3's own PPO failed in SB3's load with a TypeError on None (the package's check needs its key)."""
    import gymnasium as gym
    from stable_baselines3 import PPO

    PPO("MlpPolicy", gym.make("Pendulum-v1"), n_steps=16, batch_size=16, device="cpu").save(tmp_path / "ppo.zip")
    for cls in (MAPPO, MA3PO):
        with pytest.raises(ValueError, match=r"ppo.zip was not saved by sb3_ma3po \(its policy comes from stable_baselines3"):
            cls.load(tmp_path / "ppo.zip", device="cpu")


def test_fresh_meta_samples_resume_exactly_after_save_and_load(tmp_path, predator_prey):
    env = predator_prey
    model = MA3PO("MlpPolicy", env, n_steps=16, batch_size=16, n_epochs=2, meta_samples="fresh", seed=0, device="cpu")
    model.learn(32)  # one iteration: its recorded phase waits for the next rollout
    pending = model._pending_record
    model.save(tmp_path / "model.zip")
    loaded = MA3PO.load(tmp_path / "model.zip", env=env, device="cpu")
    restored = loaded._pending_record
    assert restored is not None and restored.step_size == pending.step_size and restored.n_steps == pending.n_steps
    assert th.equal(restored.observations, pending.observations) and th.equal(restored.actions, pending.actions)
    assert all(th.equal(restored.old_params[n], pending.old_params[n]) for n in pending.old_params)
    eta = [p.detach().clone() for p in loaded.policy.intrinsic_reward.parameters()]
    capture_logs(loaded)
    loaded.learn(32, reset_num_timesteps=False)  # the first iteration after loading takes the pending meta step
    assert not all(th.equal(a, b) for a, b in zip(eta, loaded.policy.intrinsic_reward.parameters()))
    assert loaded.logger.name_to_value["train/meta_grad_norm"] > 0


@pytest.mark.parametrize("cls", [MAPPO, MA3PO])
def test_callbacks_see_sb3_ppos_actions_and_clipped_actions(cls):
    """SB3's PPO gives callbacks ``actions`` (sampled) and ``clipped_actions`` (what the env steps with)."""
    seen = []

    class Actions(BaseCallback):
        def _on_step(self) -> bool:
            seen.append((self.locals["actions"].copy(), self.locals["clipped_actions"].copy()))
            return True

    env = make_ma_vec_env("PredatorPrey-3a", n_envs=2, seed=0)
    cls("MlpPolicy", env, n_steps=8, batch_size=16, n_epochs=1, seed=0).learn(16, callback=Actions())
    actions, clipped = map(np.stack, zip(*seen))
    assert actions.shape == (8, 2, env.n_agents, 2) and clipped.shape == (8, 2 * env.n_agents, 2)
    np.testing.assert_array_equal(clipped, np.clip(actions.reshape(clipped.shape), -1.0, 1.0))
    assert np.abs(actions).max() > 1.0  # some sampled actions lie outside the box: the clip is seen
