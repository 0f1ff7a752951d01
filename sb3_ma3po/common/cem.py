"""The cross-entropy method (CEM) for greedy continuous actions (Mannor et al. 2003; COVDN / COMIX)."""

from __future__ import annotations

from collections.abc import Callable

import torch as th


def cem_argmax(
    score: Callable[[th.Tensor], th.Tensor],
    shape: tuple[int, ...],
    n_samples: int = 64,
    n_elites: int = 6,
    n_iterations: int = 2,
    device: th.device | str = "cpu",
    generator: th.Generator | None = None,
) -> th.Tensor:
    """Approximately ``argmax_u score(u)`` over ``u`` in ``[-1, 1]^d``, for a batch of independent problems.

    As FACMAC's CEM: a Gaussian over pre-``tanh`` actions starts at mean 0, std 1; each iteration samples
    ``n_samples`` candidates, squashes them with ``tanh`` into the box, keeps the ``n_elites`` best and refits
    mean and std to them; the best candidate of the last iteration is returned. FACMAC uses 64 / 6 / 2.

    :param score: maps candidates ``(n_samples, *shape)`` to scores ``(n_samples, *shape[:-1])``
    :param shape: ``(*batch, d)``: the batch of problems and the action size
    :return: ``(*batch, d)`` actions in ``[-1, 1]``
    """
    if n_elites > n_samples or n_elites < 1 or n_iterations < 1:
        raise ValueError(
            f"Need 1 <= n_elites <= n_samples and n_iterations >= 1, got {n_elites}, {n_samples}, {n_iterations}."
        )
    mean = th.zeros(shape, device=device)
    std = th.ones(shape, device=device)
    for _ in range(n_iterations):
        noise = th.randn((n_samples, *shape), device=device, generator=generator)
        raw = mean + std * noise
        candidates = th.tanh(raw)
        scores = score(candidates)  # (n_samples, *batch)
        elite_idx = th.topk(scores, n_elites, dim=0).indices  # (n_elites, *batch)
        elites = th.gather(raw, 0, elite_idx.unsqueeze(-1).expand(n_elites, *shape))
        mean = elites.mean(dim=0)
        std = elites.std(dim=0) if n_elites > 1 else std
    best = th.argmax(scores, dim=0)  # (*batch)
    return th.gather(candidates, 0, best.unsqueeze(0).unsqueeze(-1).expand(1, *shape)).squeeze(0)
