"""Value mixers: ``Q_tot`` from per-agent utilities ``Q^a`` and the global state."""

from __future__ import annotations

import torch as th
from torch import nn
from torch.nn import functional as F

from sb3_ma3po.common.utils import check_positive_integer, is_integer


class VDNMixer(nn.Module):
    """``Q_tot = Σ_a Q^a`` (VDN, Sunehag et al. 2018)."""

    def forward(self, agent_qs: th.Tensor, states: th.Tensor) -> th.Tensor:
        return agent_qs.sum(dim=-1)


class QMixer(nn.Module):
    """The monotonic QMIX mixer (Rashid et al. 2018): a two-layer network on ``Q^a`` whose weights are
    produced from the state by hypernetworks and made non-negative, so every ``∂Q_tot/∂Q^a ≥ 0``.

    :param n_agents: number of agents
    :param state_dim: size of the global state
    :param embed_dim: width of the mixing layer (FACMAC: 64)
    :param hypernet_layers: 1 (linear hypernetworks) or 2 (one hidden layer of ``hypernet_embed``)
    :param hypernet_embed: hidden size of 2-layer hypernetworks (FACMAC: 64)
    """

    def __init__(self, n_agents: int, state_dim: int, embed_dim: int = 64, hypernet_layers: int = 2, hypernet_embed: int = 64):
        super().__init__()
        if not is_integer(hypernet_layers) or hypernet_layers not in (1, 2):
            raise ValueError(f"hypernet_layers (mixer_kwargs) must be 1 or 2, got {hypernet_layers!r}.")
        # 0 built a mixer without a mixing layer, Q_tot = V(s), blind to the agents' utilities; 8.5 a torch TypeError
        embed_dim = check_positive_integer("embed_dim", embed_dim, "mixer_kwargs: the mixing layer's width")
        hypernet_embed = check_positive_integer("hypernet_embed", hypernet_embed, "mixer_kwargs: the hypernetworks' width")
        self.n_agents, self.embed_dim = n_agents, embed_dim

        def hypernet(out: int) -> nn.Module:
            if hypernet_layers == 1:
                return nn.Linear(state_dim, out)
            return nn.Sequential(nn.Linear(state_dim, hypernet_embed), nn.ReLU(), nn.Linear(hypernet_embed, out))

        self.hyper_w1 = hypernet(n_agents * embed_dim)
        self.hyper_w2 = hypernet(embed_dim)
        self.hyper_b1 = nn.Linear(state_dim, embed_dim)
        self.value = nn.Sequential(nn.Linear(state_dim, embed_dim), nn.ReLU(), nn.Linear(embed_dim, 1))

    def forward(self, agent_qs: th.Tensor, states: th.Tensor) -> th.Tensor:
        """``agent_qs`` ``(..., n_agents)``, ``states`` ``(..., state_dim)`` → ``Q_tot`` ``(...)``."""
        w1 = th.abs(self.hyper_w1(states)).unflatten(-1, (self.n_agents, self.embed_dim))
        hidden = F.elu((agent_qs.unsqueeze(-2) @ w1).squeeze(-2) + self.hyper_b1(states))
        w2 = th.abs(self.hyper_w2(states))
        return (hidden * w2).sum(-1) + self.value(states).squeeze(-1)
