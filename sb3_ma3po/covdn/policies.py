"""COVDN's and COMIX's policy: per-agent Q-networks, a mixer, greedy actions by the cross-entropy method."""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import torch as th
from gymnasium import spaces
from stable_baselines3.common.type_aliases import Schedule
from torch import nn

from sb3_ma3po.common.off_policy.cem import _cem_argmax_reference, cem_argmax, cem_noise
from sb3_ma3po.common.off_policy.mixers import VDNMixer
from sb3_ma3po.common.off_policy.policies import OffPolicyTeamPolicy, frozen_copy
from sb3_ma3po.common.torch_layers import AgentLinear, AgentMLP
from sb3_ma3po.common.utils import check_positive_integer, is_integer


class CEMQPolicy(OffPolicyTeamPolicy):
    """Per-agent ``Q^a(z^a, u^a)`` with a mixer (``"vdn"``: COVDN, ``"qmix"``: COMIX); greedy actions by CEM.

    Because both mixers are monotonic in every ``Q^a``, each agent maximising its own ``Q^a`` maximises
    ``Q_tot``: the CEM runs per agent, decentralised.

    :param observation_space: the common (padded) per-agent observation space
    :param action_space: the common (padded) per-agent action space
    :param lr_schedule: learning rate schedule of the optimizer
    :param mixer: ``"vdn"`` or ``"qmix"``
    :param cem_samples: candidates per CEM iteration (FACMAC: 64)
    :param cem_elites: elites kept per iteration (FACMAC: 6)
    :param cem_iterations: CEM iterations (FACMAC: 2)
    :param kwargs: the team's sizes, ``net_arch`` of the Q-networks (default ``[64, 64]``), ``share_parameters``
        (one Q-network for all agents with an agent id, or one each), ``mixer_kwargs`` (COMIX's mixer),
        ``activation_fn``, ``optimizer_class`` and ``optimizer_kwargs`` (see
        :class:`~sb3_ma3po.common.off_policy.policies.OffPolicyTeamPolicy`)
    """

    cem_noise: th.Tensor  # buffer (registered in __init__)

    def __init__(
        self,
        observation_space: spaces.Box,
        action_space: spaces.Box,
        lr_schedule: Schedule,
        mixer: str = "vdn",
        cem_samples: int = 64,
        cem_elites: int = 6,
        cem_iterations: int = 2,
        **kwargs: Any,
    ):
        super().__init__(observation_space, action_space, **kwargs)
        optimizer_class = self.optimizer_class
        if mixer not in ("vdn", "qmix"):
            raise ValueError(f"mixer must be 'vdn' or 'qmix', got {mixer!r}.")
        if mixer == "vdn" and self.mixer_kwargs:  # they were ignored
            raise ValueError(
                "mixer_kwargs: COVDN's mixer is a sum without parameters (COMIX's QMIX mixer takes them), "
                f"got {self.mixer_kwargs!r}."
            )
        check_positive_integer("cem_samples", cem_samples)
        check_positive_integer("cem_iterations", cem_iterations)
        if not is_integer(cem_elites) or not 1 <= cem_elites <= cem_samples:
            raise ValueError(f"cem_elites must be an integer from 1 to cem_samples ({cem_samples}), got {cem_elites!r}.")
        self.mixer_kind = mixer
        self.cem = {"n_samples": cem_samples, "n_elites": cem_elites, "n_iterations": cem_iterations}
        # fixed CEM draws (saved with the model): greedy actions are a function of the observation alone
        self.register_buffer("cem_noise", cem_noise(cem_iterations, cem_samples, self.act_dim))
        self._cem_workspace = Workspace()  # the CEM's scratch buffers (not saved)
        self.q_net = self.agent_mlp(self.obs_dim + self.act_dim, 1, self.net_arch)
        self.mixer: nn.Module = VDNMixer() if mixer == "vdn" else self.qmix_mixer()
        self.q_net_target, self.mixer_target = frozen_copy(self.q_net), frozen_copy(self.mixer)
        self.optimizer = optimizer_class(  # type: ignore[call-arg]  # torch's Optimizer base takes no lr (Adam etc. do)
            [*self.q_net.parameters(), *self.mixer.parameters()], lr=lr_schedule(1), **self.optimizer_kwargs
        )

    def _get_constructor_parameters(self) -> dict[str, Any]:
        return {
            **super()._get_constructor_parameters(),
            "mixer": self.mixer_kind,
            "cem_samples": self.cem["n_samples"],
            "cem_elites": self.cem["n_elites"],
            "cem_iterations": self.cem["n_iterations"],
        }

    def agent_q(self, obs: th.Tensor, actions: th.Tensor, target: bool = False) -> th.Tensor:
        """``Q^a(z^a, u^a)`` of every agent, ``(..., n_agents)``."""
        q_net = self.q_net_target if target else self.q_net
        return q_net(th.cat([obs, actions * self.action_mask], dim=-1)).squeeze(-1)

    def q_total(self, obs: th.Tensor, actions: th.Tensor, states: th.Tensor, target: bool = False) -> th.Tensor:
        mixer = self.mixer_target if target else self.mixer
        return mixer(self.agent_q(obs, actions, target), states)

    def greedy_scaled_actions(self, obs: th.Tensor, target: bool = False) -> th.Tensor:
        """Every agent's CEM-argmax of its own ``Q^a(z^a, ·)``, all agents and observations in one batch (see
        :class:`CandidateScorer`): ``(..., n_agents, act_dim)`` for ``(..., n_agents, obs_dim)`` observations.

        :param obs: ``(..., n_agents, obs_dim)`` observations
        :param target: of the target Q-network
        :return: ``(..., n_agents, act_dim)`` greedy actions in ``[-1, 1]``
        """
        with th.no_grad():
            q_net = self.q_net_target if target else self.q_net
            scorer = CandidateScorer(q_net, obs, self.action_mask, self._cem_workspace)
            best = cem_argmax(scorer, scorer.problem_shape, self.cem_noise, n_elites=self.cem["n_elites"])
            return scorer.unflatten(best)

    def _greedy_scaled_actions_reference(self, obs: th.Tensor, target: bool = False) -> th.Tensor:
        """:meth:`greedy_scaled_actions` as it was computed before :class:`CandidateScorer`: the whole Q-network on
        the observation concatenated to every candidate. The reference of the tests and of ``scripts/bench_cem.py``.

        :param obs: ``(..., n_agents, obs_dim)`` observations
        :param target: of the target Q-network
        :return: ``(..., n_agents, act_dim)`` greedy actions in ``[-1, 1]``
        """
        expanded = obs.unsqueeze(0)
        with th.no_grad():
            return _cem_argmax_reference(
                lambda candidates: self.agent_q(expanded.expand(candidates.shape[0], *obs.shape), candidates, target),
                (*obs.shape[:-1], self.act_dim),
                self.cem_noise,
                n_elites=self.cem["n_elites"],
            )


def _has_onednn_linear() -> bool:
    """Whether this PyTorch has oneDNN's fused linear (``torch.ops.mkldnn._linear_pointwise``, what Inductor's CPU
    backend calls for a linear layer and its activation)."""
    try:
        return th.backends.mkldnn.is_available() and hasattr(th.ops.mkldnn, "_linear_pointwise")
    except (AttributeError, RuntimeError):
        return False


ONEDNN_LINEAR = _has_onednn_linear()
"""Whether :class:`CandidateScorer` may score candidates with oneDNN's linear (see :func:`use_onednn`)."""

ONEDNN_MIN_ROWS = 512
"""Blocks of fewer candidates than this go through ``addmm`` (oneDNN's fixed cost per call is larger: on one core a
64 x 64 layer with its ReLU took 22 us with ``addmm`` against 29 us with oneDNN at 192 rows, one acting call's on
Hopper, 51 against 37 us at 512, 397 against 179 us at 4096, a gradient step's blocks;
``python scripts/bench_cem.py --kernels --steps 2000 --rounds 5``)."""


def use_onednn(like: th.Tensor) -> bool:
    """Whether :class:`CandidateScorer` runs its hidden layers through oneDNN's fused linear for tensors like
    ``like``: float32 on the CPU, when this PyTorch has it and ``torch.backends.mkldnn.enabled`` is on (the switch
    PyTorch's own oneDNN paths obey).

    MKL's ``sgemm``, which ``addmm`` calls, runs its AVX2 kernels on AMD processors that have AVX-512; oneDNN picks
    its kernels by the instruction sets alone. On this project's machines (AMD EPYC, AVX-512) the CEM's 64 x 64
    products ran at 84 GFLOPS with ``addmm`` and 188 with oneDNN, one thread, at 4096 rows (``scripts/bench_cem.py
    --kernels``). The two round differently
    (~1e-7), which the tests allow as ties (``tests/test_baselines.py``).

    :param like: a tensor of the scorer's dtype and device
    :return: ``True`` to use oneDNN
    """
    return ONEDNN_LINEAR and bool(th.backends.mkldnn.enabled) and like.device.type == "cpu" and like.dtype == th.float32


class ScorerLinear(NamedTuple):
    """A linear layer of :class:`CandidateScorer` after the first, for one group of agents, with the activation that
    follows it (``None`` if another linear layer or nothing follows)."""

    weight: th.Tensor
    """``(in, out)`` contiguous, for ``addmm``"""
    bias: th.Tensor
    activation: nn.Module | None
    onednn_weight: th.Tensor | None
    """``(out, in)`` contiguous, for oneDNN's linear; ``None`` to always use ``addmm`` (no oneDNN; an output layer
    of one unit, a matrix-vector product, faster with ``addmm``)"""
    onednn_activation: str
    """the activation's name to fuse it in oneDNN's linear (``"relu"``, ``"tanh"``; ``"none"``: applied after)"""


def _apply(activation: nn.Module, x: th.Tensor) -> th.Tensor:
    """``activation(x)``, in place where it can be (ReLU, Tanh: ``x`` is a scratch buffer or a fresh tensor)."""
    if isinstance(activation, nn.ReLU):
        return x.relu_()
    if isinstance(activation, nn.Tanh):
        return x.tanh_()
    return activation(x)


class Workspace:
    """Scratch buffers kept from one call to the next, so that the CEM's large intermediate tensors (every candidate
    of every agent and observation, times the hidden width) are not allocated, and their pages not faulted in
    anew, every iteration of every call. A slot grows to the largest size asked of it and hands out views of its
    front; a view is valid until the next :meth:`get` of its slot. Not for concurrent use from several threads.
    """

    def __init__(self) -> None:
        self._slots: dict[int, th.Tensor] = {}

    def get(self, slot: int, shape: tuple[int, ...], like: th.Tensor) -> th.Tensor:
        """A contiguous tensor of ``shape`` (uninitialised) in buffer ``slot``.

        :param slot: which buffer
        :param shape: the tensor's shape
        :param like: gives dtype and device
        :return: a view of the buffer
        """
        numel = math.prod(shape)
        buffer = self._slots.get(slot)
        if buffer is None or buffer.numel() < numel or buffer.dtype != like.dtype or buffer.device != like.device:
            buffer = self._slots[slot] = th.empty(numel, dtype=like.dtype, device=like.device)
        return buffer[:numel].view(shape)


class CandidateScorer:
    """Scores CEM candidates of every agent and observation with a per-agent Q-network, reusing the observation.

    ``Q^a(z, u)``'s first layer is linear in the concatenation ``[z; u]``: ``W [z; u] + b = (W_z z + b) + W_u u``.
    The observation part ``W_z z + b`` (with the agent bias of shared parameters) is computed once per
    (observation, agent), the candidates' part ``W_u u`` per candidate; the action mask (padded action dimensions)
    is folded into ``W_u``. No observation is copied per candidate and nothing loops over samples.

    The candidates go through the network in blocks of about ``block_rows`` candidates (of all agents when they share
    the whole network, else of one agent), every layer of a block before the next block starts, in two reused
    buffers of the ``workspace``: a block's activations (``block_rows x hidden`` floats, 1 MB at 4096 x 64) stay in
    the core's cache from one layer to the next. Scoring every candidate of the batch layer by layer instead streams
    each layer's activations (39 MB a layer at batch 800 on Hopper) through main memory several times (bias,
    product, activation): the CEM took twice as long at batch 800 (``scripts/bench_cem.py``). Problems are laid out
    agent-major, ``(n_agents, n_obs, ...)``. The hidden layers after the first go through oneDNN's linear with their
    activation fused where :func:`use_onednn` says so and a block has at least :data:`ONEDNN_MIN_ROWS` candidates,
    else through ``addmm`` into the buffers; the output layer, a matrix-vector product, always through ``addmm``.
    Weights are laid out once per scorer, for each path as its products are fastest. Inference only (call under
    ``torch.no_grad()``).

    :param q_net: the per-agent Q-network on ``[z; u]``, output size 1 (its first module the first linear layer)
    :param obs: ``(..., n_agents, obs_dim)`` observations
    :param action_mask: ``(n_agents, act_dim)``: 1 for an agent's own action dimensions, 0 for padded ones
    :param workspace: scratch buffers; the scores returned are valid until the next call
    :param block_rows: candidates per block (on one core, 2048-4096 were best at batch 800; at 100 level with one block)
    """

    def __init__(self, q_net: AgentMLP, obs: th.Tensor, action_mask: th.Tensor, workspace: Workspace, block_rows: int = 4096):
        first, *rest = q_net.net
        if not isinstance(first, AgentLinear):
            raise TypeError(f"The Q-network's first module must be an AgentLinear, got {type(first).__name__}.")
        self.lead_shape = obs.shape[:-2]
        n_agents, obs_dim = obs.shape[-2:]
        act_dim = action_mask.shape[-1]
        obs = obs.reshape(-1, n_agents, obs_dim).transpose(0, 1)  # (n_agents, n_obs, obs_dim)
        self.problem_shape = (n_agents, obs.shape[1], act_dim)
        if first.share_parameters:  # weight (hidden, obs_dim + act_dim)
            self.obs_part = nn.functional.linear(obs, first.weight[:, :obs_dim], first.bias)
            if first.agent_bias is not None:
                self.obs_part += first.agent_bias.unsqueeze(1)
            action_weight = first.weight[:, obs_dim:].t()  # (act_dim, hidden), per agent once masked below
        else:  # weight (n_agents, obs_dim + act_dim, hidden)
            self.obs_part = th.baddbmm(first.bias.unsqueeze(1), obs, first.weight[:, :obs_dim])
            action_weight = first.weight[:, obs_dim:]
        self.action_weight = action_weight * action_mask.unsqueeze(-1)  # (n_agents, act_dim, hidden)
        # Agents whose whole network is the same (shared parameters, the same action mask) are one group, their
        # problems scored together; otherwise every agent is a group of its own. Per group: its agents (a slice of
        # the agent-major layout) and its layers.
        same = first.share_parameters and bool((action_mask == action_mask[0]).all())
        self.groups = [slice(0, n_agents)] if same else [slice(agent, agent + 1) for agent in range(n_agents)]
        # Every later layer: a ScorerLinear with the activation after it, or a module on its own (an activation after
        # an activation, a normalisation...). Hidden layers go through oneDNN where use_onednn says so.
        onednn = use_onednn(self.obs_part)
        self.layers: list[list[ScorerLinear | nn.Module]] = [[] for _ in self.groups]
        index = 0
        while index < len(rest):
            module = rest[index]
            following = rest[index + 1] if index + 1 < len(rest) else None
            if not isinstance(module, AgentLinear):
                for layers in self.layers:
                    layers.append(module)
                index += 1
                continue
            activation = None if isinstance(following, AgentLinear) else following
            fused = {nn.ReLU: "relu", nn.Tanh: "tanh"}.get(type(activation), "none")
            on_onednn = onednn and module.bias.shape[-1] > 1  # not the output layer of one unit
            for layers, group in zip(self.layers, self.groups):
                # shared: weight (out, in); else weight (n_agents, in, out)
                weight = module.weight if module.share_parameters else module.weight[group.start].t()
                bias = module.bias if module.share_parameters else module.bias[group.start]
                onednn_weight = weight.contiguous() if on_onednn else None
                layers.append(ScorerLinear(weight.t().contiguous(), bias, activation, onednn_weight, fused))
            index += 1 if activation is None else 2
        self.workspace, self.block_rows = workspace, block_rows

    def __call__(self, candidates: th.Tensor) -> th.Tensor:
        """``Q^a`` of every candidate, ``(n_agents, n_obs, n_samples)``.

        :param candidates: ``(n_agents, n_obs, n_samples, act_dim)`` actions in ``[-1, 1]``, or ``(n_samples,
            act_dim)`` the same for every agent and observation
        :return: ``(n_agents, n_obs, n_samples)`` scores, a view of the workspace
        """
        n_agents, n_obs, act_dim = self.problem_shape
        n_samples, hidden = candidates.shape[-2], self.obs_part.shape[-1]
        scores = self.workspace.get(2, (n_agents, n_obs, n_samples), candidates)
        shared = candidates.dim() == 2
        if shared:  # W_u u once per agent and candidate, added to every observation's part
            action_part = th.matmul(candidates, self.action_weight)  # (n_agents, n_samples, hidden)
        per_block = max(1, self.block_rows // n_samples)  # problems (agent, observation) per block
        for group, layers in zip(self.groups, self.layers):
            agent = group.start  # the group's first layer's action weight and shared action part are its first's
            obs_parts = self.obs_part[group].reshape(-1, hidden)  # (problems, hidden)
            group_scores = scores[group].view(-1, n_samples)
            if not shared:
                group_candidates = candidates[group].reshape(-1, n_samples, act_dim)
            for start in range(0, len(obs_parts), per_block):
                stop = min(start + per_block, len(obs_parts))
                rows = (stop - start) * n_samples
                x = self.workspace.get(0, (rows, hidden), candidates)
                obs_part = obs_parts[start:stop].unsqueeze(1)  # (block problems, 1, hidden)
                if shared:
                    th.add(obs_part, action_part[agent], out=x.view(stop - start, n_samples, hidden))
                else:
                    x.view(stop - start, n_samples, hidden).copy_(obs_part)
                    x.addmm_(group_candidates[start:stop].reshape(rows, act_dim), self.action_weight[agent])
                slot = 1  # x is in the other slot's buffer, or (after oneDNN) in a tensor of its own
                for layer in layers:
                    if not isinstance(layer, ScorerLinear):
                        x = _apply(layer, x)
                    elif layer.onednn_weight is not None and rows >= ONEDNN_MIN_ROWS:
                        x = th.ops.mkldnn._linear_pointwise(
                            x, layer.onednn_weight, layer.bias, layer.onednn_activation, [], ""
                        )
                        if layer.activation is not None and layer.onednn_activation == "none":
                            x = _apply(layer.activation, x)
                    else:
                        y = self.workspace.get(slot, (rows, layer.weight.shape[1]), x)
                        x, slot = th.addmm(layer.bias, x, layer.weight, out=y), 1 - slot
                        if layer.activation is not None:
                            x = _apply(layer.activation, x)
                group_scores[start:stop].view(rows, 1).copy_(x)
        return scores

    def unflatten(self, actions: th.Tensor) -> th.Tensor:
        """Back from the agent-major layout: ``(n_agents, n_obs, act_dim)`` → ``(..., n_agents, act_dim)``.

        :param actions: ``(n_agents, n_obs, act_dim)`` actions
        :return: ``(..., n_agents, act_dim)`` in the observations' layout
        """
        return actions.transpose(0, 1).reshape(*self.lead_shape, *actions.shape[::2])


MlpPolicy = CEMQPolicy
