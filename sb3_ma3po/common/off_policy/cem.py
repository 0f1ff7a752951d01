"""The cross-entropy method (CEM) for greedy continuous actions (Mannor et al. 2003; COVDN / COMIX)."""

from __future__ import annotations

from collections.abc import Callable

import torch as th


def cem_noise(n_iterations: int, n_samples: int, act_dim: int, seed: int = 0) -> th.Tensor:
    """The standard-normal draws of every CEM iteration, ``(n_iterations, n_samples, act_dim)``, from a private
    generator: the greedy action becomes a deterministic function of the observation, and acting never
    touches the global RNG.

    :param n_iterations: CEM iterations
    :param n_samples: candidates per iteration
    :param act_dim: action size
    :param seed: seed of the private generator
    :return: ``(n_iterations, n_samples, act_dim)`` draws
    """
    generator = th.Generator().manual_seed(seed)
    return th.randn((n_iterations, n_samples, act_dim), generator=generator)


def _check(shape: tuple[int, ...], noise: th.Tensor, n_elites: int) -> None:
    """Raise ``ValueError`` unless ``noise`` and ``n_elites`` fit problems of ``shape``."""
    n_iterations, n_samples, act_dim = noise.shape
    if not 1 <= n_elites <= n_samples or n_iterations < 1 or act_dim != shape[-1]:
        raise ValueError(
            f"Need 1 <= n_elites <= n_samples, n_iterations >= 1 and noise of action size {shape[-1]}; got n_elites="
            f"{n_elites}, noise of shape {tuple(noise.shape)}."
        )


def cem_argmax(
    score: Callable[[th.Tensor], th.Tensor],
    shape: tuple[int, ...],
    noise: th.Tensor,
    n_elites: int = 6,
) -> th.Tensor:
    """Approximately ``argmax_u score(u)`` over ``u`` in ``[-1, 1]^d``, for a batch of independent problems.

    As FACMAC's CEM: a Gaussian over pre-``tanh`` actions starts at mean 0, std 1; each iteration makes
    ``n_samples`` candidates, squashes them with ``tanh`` into the box, keeps the ``n_elites`` best and refits
    mean and std to them; the best candidate of the last iteration is returned. FACMAC uses 64 / 6 / 2.
    Unlike FACMAC's, the draws are fixed (``noise``, the same for every problem of the batch), so the result
    for one problem does not depend on the RNG, on the batch it is in, or on earlier calls.

    Every iteration scores the candidates of all problems in one call, a problem's candidates next to each other,
    ``(*batch, n_samples, d)``, so that ``score`` can reuse per-problem work (e.g. the observation's part of a
    Q-network's first layer) for all of them; elites are picked by one ``topk`` / ``gather``. The first
    iteration's candidates are the same for every problem (``tanh`` of the first draws): ``score`` gets them
    once, ``(n_samples, d)``, and scores them for every problem (a ``score`` written with broadcasting does so
    as it is).

    :param score: maps candidates ``(*batch, n_samples, d)``, or ``(n_samples, d)`` shared by every problem, to
        scores ``(*batch, n_samples)``
    :param shape: ``(*batch, d)``: the batch of problems and the action size
    :param noise: ``(n_iterations, n_samples, d)`` standard-normal draws (:func:`cem_noise`)
    :param n_elites: elites kept per iteration
    :return: ``(*batch, d)`` actions in ``[-1, 1]``
    """
    _check(shape, noise, n_elites)
    n_samples, act_dim = noise.shape[1:]
    batch_shape = shape[:-1]
    raw = noise[0].expand(*batch_shape, n_samples, act_dim)  # pre-tanh; mean 0, std 1: the draws themselves
    candidates = th.tanh(noise[0])  # (n_samples, d), the same for every problem
    for draws in noise[1:]:
        scores = score(candidates)  # (*batch, n_samples)
        elite_idx = th.topk(scores, n_elites, dim=-1).indices  # (*batch, n_elites)
        elites = th.gather(raw, -2, elite_idx.unsqueeze(-1).expand(*elite_idx.shape, act_dim))
        mean = elites.mean(dim=-2, keepdim=True)  # (*batch, 1, d)
        std = elites.std(dim=-2, keepdim=True) if n_elites > 1 else th.ones_like(mean)
        raw = th.addcmul(mean, std, draws)  # (*batch, n_samples, d)
        candidates = th.tanh(raw)
    scores = score(candidates)
    best = th.argmax(scores, dim=-1)  # (*batch)
    candidates = candidates.expand(*batch_shape, n_samples, act_dim)
    return th.gather(candidates, -2, best[..., None, None].expand(*best.shape, 1, act_dim)).squeeze(-2)


def _cem_argmax_reference(
    score: Callable[[th.Tensor], th.Tensor],
    shape: tuple[int, ...],
    noise: th.Tensor,
    n_elites: int = 6,
) -> th.Tensor:
    """The straightforward CEM :func:`cem_argmax` replaced (candidates first, ``(n_samples, *batch, d)``): kept as
    the reference of the tests and of ``scripts/bench_cem.py``, not for use.

    :param score: maps candidates ``(n_samples, *shape)`` to scores ``(n_samples, *shape[:-1])``
    :param shape: ``(*batch, d)``: the batch of problems and the action size
    :param noise: ``(n_iterations, n_samples, d)`` standard-normal draws (:func:`cem_noise`)
    :param n_elites: elites kept per iteration
    :return: ``(*batch, d)`` actions in ``[-1, 1]``
    """
    _check(shape, noise, n_elites)
    n_samples, act_dim = noise.shape[1], noise.shape[2]
    # noise of one iteration, broadcast over the batch: (n_samples, 1, ..., 1, d)
    batch_dims = (1,) * (len(shape) - 1)
    mean = th.zeros(shape, device=noise.device)
    std = th.ones(shape, device=noise.device)
    for draws in noise:
        raw = mean + std * draws.reshape(n_samples, *batch_dims, act_dim)
        candidates = th.tanh(raw)
        scores = score(candidates)  # (n_samples, *batch)
        elite_idx = th.topk(scores, n_elites, dim=0).indices  # (n_elites, *batch)
        elites = th.gather(raw, 0, elite_idx.unsqueeze(-1).expand(n_elites, *shape))
        mean = elites.mean(dim=0)
        std = elites.std(dim=0) if n_elites > 1 else std
    best = th.argmax(scores, dim=0)  # (*batch)
    return th.gather(candidates, 0, best.unsqueeze(0).unsqueeze(-1).expand(1, *shape)).squeeze(0)
