"""Small utilities shared by the algorithm families and the env layer."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import torch as th
from torch import nn


def is_integer(value: Any) -> bool:
    """Whether ``value`` is a Python or numpy integer (``True`` / ``False`` are not: argument checks reject them)."""
    return isinstance(value, (int, np.integer)) and not isinstance(value, bool)


@th.no_grad()
def clip_grad_norms_(groups: Sequence[Sequence[nn.Parameter]], max_norm: float) -> list[th.Tensor]:
    """Clip the gradients of each group of parameters to the total norm ``max_norm`` on its own, in place.

    The same arithmetic as ``torch.nn.utils.clip_grad_norm_`` called once per group (bit for bit: one norm per
    gradient, their 2-norm, the factor ``min(max_norm / (norm + 1e-6), 1)``), but with one norm kernel and one
    multiplication kernel for all the groups together: on a CPU, for the small networks of this package, the
    per-call overhead of ``clip_grad_norm_`` is what its time is.

    :param groups: the parameter groups (parameters without a gradient are skipped)
    :param max_norm: the largest total gradient norm of each group
    :return: each group's total gradient norm before clipping (a 0-dim tensor; 0 for a group without gradients)
    """
    grads = [[p.grad for p in group if p.grad is not None] for group in groups]
    flat = [g for group in grads for g in group]
    if not flat:
        return [th.tensor(0.0) for _ in groups]
    norms = iter(th._foreach_norm(flat, 2.0))
    totals, factors = [], []
    for group in grads:
        if not group:
            totals.append(th.tensor(0.0, device=flat[0].device))
            continue
        total = th.linalg.vector_norm(th.stack([next(norms) for _ in group]), 2.0)
        factor = th.clamp(max_norm / (total + 1e-6), max=1.0)
        totals.append(total)
        factors.extend([factor] * len(group))
    th._foreach_mul_(flat, factors)
    return totals
