"""Network layers shared by every algorithm: per-agent linear layers and MLPs, and the plain MLP.

Every per-agent network works on tensors shaped ``(..., n_agents, features)``. With parameter sharing
one network serves all agents, told apart by the agent one-hot (implemented as a learned per-agent bias
of the first layer, which is exactly a linear layer on ``[z, onehot(a)]``: ``W [z; e_a] = W_z z + W_e e_a``
and ``W_e e_a`` is column ``a`` of ``W_e``); without it each agent has its own weights, stored stacked
``(n_agents, in, out)`` and applied in one batched product — no Python loop over agents.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence

import torch as th
from torch import nn


class AgentLinear(nn.Module):
    """A linear layer for every agent of ``(..., n_agents, in_features)`` inputs.

    :param in_features: input size
    :param out_features: output size
    :param n_agents: number of agents
    :param share_parameters: one weight matrix for all agents (plus a per-agent bias if ``agent_bias``)
        or one per agent
    :param agent_bias: add the agent one-hot's weights (shared weights only; the first layer)
    :param ortho_init: orthogonal weights (SB3's init); ``False``: PyTorch's default ``nn.Linear`` init
    """

    def __init__(
        self,
        in_features: int,
        out_features: int,
        n_agents: int,
        share_parameters: bool,
        agent_bias: bool = False,
        ortho_init: bool = True,
    ):
        super().__init__()
        self.share_parameters = share_parameters
        self.ortho_init = ortho_init
        if share_parameters:
            self.weight = nn.Parameter(th.empty(out_features, in_features))
            self.bias = nn.Parameter(th.zeros(out_features))
            self.agent_bias = nn.Parameter(th.zeros(n_agents, out_features)) if agent_bias else None
        else:
            self.weight = nn.Parameter(th.empty(n_agents, in_features, out_features))
            self.bias = nn.Parameter(th.zeros(n_agents, out_features))
            self.agent_bias = None
        self.reset_parameters(gain=math.sqrt(2))

    def reset_parameters(self, gain: float) -> None:
        """Orthogonal weights with ``gain`` (per agent when unshared) and zero biases; or, without ``ortho_init``,
        ``nn.Linear``'s default (Kaiming-uniform weights, uniform biases of bound ``1/sqrt(fan_in)``; ``gain`` unused)."""
        with th.no_grad():
            if self.ortho_init:
                for weight in [self.weight] if self.share_parameters else self.weight:
                    nn.init.orthogonal_(weight, gain=gain)
                self.bias.zero_()
            else:
                weights = [self.weight] if self.share_parameters else [w.T for w in self.weight]  # (out, in) each
                biases = [self.bias] if self.share_parameters else list(self.bias)
                for weight, bias in zip(weights, biases):
                    nn.init.kaiming_uniform_(weight, a=math.sqrt(5))
                    nn.init.uniform_(bias, -1 / math.sqrt(weight.shape[1]), 1 / math.sqrt(weight.shape[1]))
            if self.agent_bias is not None:
                self.agent_bias.zero_()

    def forward(self, x: th.Tensor) -> th.Tensor:
        if self.share_parameters:
            out = nn.functional.linear(x, self.weight, self.bias)
            return out if self.agent_bias is None else out + self.agent_bias
        return th.einsum("...ai,aio->...ao", x, self.weight) + self.bias


class AgentMLP(nn.Module):
    """An MLP for every agent of ``(..., n_agents, in_features)`` inputs, shared (with agent id) or per agent.

    :param in_features: input size
    :param out_features: output size
    :param hidden: hidden layer sizes
    :param activation_fn: activation after each hidden layer
    :param n_agents: number of agents
    :param share_parameters: see :class:`AgentLinear`
    :param output_gain: orthogonal-init gain of the output layer (the hidden layers get ``sqrt(2)``, as SB3)
    :param ortho_init: orthogonal init with those gains (SB3's), or PyTorch's default
    :param input_layer_norm: a ``LayerNorm`` on the input features (HARL's ``use_feature_normalization``)
    """

    def __init__(
        self,
        in_features: int,
        out_features: int,
        hidden: Sequence[int],
        activation_fn: type[nn.Module],
        n_agents: int,
        share_parameters: bool,
        output_gain: float = 1.0,
        ortho_init: bool = True,
        input_layer_norm: bool = False,
    ):
        super().__init__()
        sizes = [in_features, *hidden, out_features]
        layers: list[nn.Module] = [nn.LayerNorm(in_features)] if input_layer_norm else []
        for i, (n_in, n_out) in enumerate(itertools.pairwise(sizes)):
            first = share_parameters and i == 0
            linear = AgentLinear(n_in, n_out, n_agents, share_parameters, agent_bias=first, ortho_init=ortho_init)
            layers.append(linear)
            if i < len(sizes) - 2:
                layers.append(activation_fn())
        linear.reset_parameters(gain=output_gain)  # the output layer (the last one)
        self.net = nn.Sequential(*layers)

    def forward(self, x: th.Tensor) -> th.Tensor:
        return self.net(x)


def mlp(
    in_features: int,
    out_features: int,
    hidden: Sequence[int],
    activation_fn: type[nn.Module],
    output_gain: float,
    ortho_init: bool = True,
    input_layer_norm: bool = False,
) -> nn.Sequential:
    """A plain MLP (one network for the whole team), init and input ``LayerNorm`` as :class:`AgentMLP`'s."""
    sizes = [in_features, *hidden, out_features]
    layers: list[nn.Module] = [nn.LayerNorm(in_features)] if input_layer_norm else []
    for i, (n_in, n_out) in enumerate(itertools.pairwise(sizes)):
        linear = nn.Linear(n_in, n_out)
        if ortho_init:
            nn.init.orthogonal_(linear.weight, gain=output_gain if i == len(sizes) - 2 else math.sqrt(2))
            nn.init.zeros_(linear.bias)
        layers.append(linear)
        if i < len(sizes) - 2:
            layers.append(activation_fn())
    return nn.Sequential(*layers)


class RunningNormalizer(nn.Module):
    """Running mean and variance of a stream of vectors, and normalisation by them (saved with the model).

    The statistics merge batches exactly (Chan et al.'s parallel algorithm, as SB3's ``RunningMeanStd``), in
    float64 buffers; :meth:`forward` normalises (and clips to ``±clip``), :meth:`denormalize` inverts it.

    :param size: the vectors' size
    :param clip: bound of the normalised values (``None``: no clipping)
    :param epsilon: added to the variance, and the initial count
    """

    # buffers (registered in __init__)
    mean: th.Tensor
    var: th.Tensor
    count: th.Tensor

    def __init__(self, size: int, clip: float | None = None, epsilon: float = 1e-8):
        super().__init__()
        self.clip, self.epsilon = clip, epsilon
        self.register_buffer("mean", th.zeros(size, dtype=th.float64))
        self.register_buffer("var", th.ones(size, dtype=th.float64))
        self.register_buffer("count", th.tensor(1e-4, dtype=th.float64))

    @th.no_grad()
    def update(self, x: th.Tensor) -> None:
        """Merge a batch ``(..., size)`` into the statistics."""
        batch = x.detach().reshape(-1, self.mean.shape[0]).double()
        batch_mean, batch_var, batch_count = batch.mean(0), batch.var(0, unbiased=False), batch.shape[0]
        delta = batch_mean - self.mean
        total = self.count + batch_count
        self.mean += delta * batch_count / total
        self.var.copy_(
            (self.var * self.count + batch_var * batch_count + delta.square() * self.count * batch_count / total) / total
        )
        self.count.copy_(total)

    def forward(self, x: th.Tensor) -> th.Tensor:
        normalized = (x - self.mean.to(x.dtype)) / th.sqrt(self.var + self.epsilon).to(x.dtype)
        return normalized if self.clip is None else normalized.clamp(-self.clip, self.clip)

    def denormalize(self, y: th.Tensor) -> th.Tensor:
        return y * th.sqrt(self.var + self.epsilon).to(y.dtype) + self.mean.to(y.dtype)
