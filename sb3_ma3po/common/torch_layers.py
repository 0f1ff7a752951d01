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
    """

    def __init__(self, in_features: int, out_features: int, n_agents: int, share_parameters: bool, agent_bias: bool = False):
        super().__init__()
        self.share_parameters = share_parameters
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
        """Orthogonal weights with ``gain`` (per agent when unshared), zero biases."""
        with th.no_grad():
            if self.share_parameters:
                nn.init.orthogonal_(self.weight, gain=gain)
            else:
                for weight in self.weight:
                    nn.init.orthogonal_(weight, gain=gain)
            self.bias.zero_()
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
    :param output_gain: orthogonal-init gain of the output layer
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
    ):
        super().__init__()
        sizes = [in_features, *hidden, out_features]
        layers: list[nn.Module] = []
        for i, (n_in, n_out) in enumerate(itertools.pairwise(sizes)):
            layers.append(AgentLinear(n_in, n_out, n_agents, share_parameters, agent_bias=share_parameters and i == 0))
            if i < len(sizes) - 2:
                layers.append(activation_fn())
        layers[-1].reset_parameters(gain=output_gain)
        self.net = nn.Sequential(*layers)

    def forward(self, x: th.Tensor) -> th.Tensor:
        return self.net(x)


def mlp(
    in_features: int, out_features: int, hidden: Sequence[int], activation_fn: type[nn.Module], output_gain: float
) -> nn.Sequential:
    """A plain MLP with orthogonal init (the centralised critic: one per team)."""
    sizes = [in_features, *hidden, out_features]
    layers: list[nn.Module] = []
    for i, (n_in, n_out) in enumerate(itertools.pairwise(sizes)):
        linear = nn.Linear(n_in, n_out)
        nn.init.orthogonal_(linear.weight, gain=output_gain if i == len(sizes) - 2 else math.sqrt(2))
        nn.init.zeros_(linear.bias)
        layers.append(linear)
        if i < len(sizes) - 2:
            layers.append(activation_fn())
    return nn.Sequential(*layers)
