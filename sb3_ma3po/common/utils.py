"""Small utilities shared by the algorithm families and the env layer."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any, TypeVar

import numpy as np
import torch as th
from torch import nn

ModuleT = TypeVar("ModuleT", bound=nn.Module)  # a function that copies a module returns its type


def is_integer(value: Any) -> bool:
    """Whether ``value`` is a Python or numpy integer (``True`` / ``False`` are not: argument checks reject them)."""
    return isinstance(value, (int, np.integer)) and not isinstance(value, bool)


def check_positive_integer(name: str, value: Any, meaning: str = "") -> int:
    """``value`` as a Python ``int``, or a ``ValueError`` naming ``name`` (and what it counts, ``meaning``) unless it is
    a Python or numpy integer >= 1."""
    if not is_integer(value) or value < 1:
        raise ValueError(f"{name} must be a positive integer{f' ({meaning})' if meaning else ''}, got {value!r}.")
    return int(value)


def is_number(value: Any) -> bool:
    """Whether ``value`` is a Python or numpy real number (not a bool, not a string)."""
    return isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, (bool, np.bool_))


def check_learn_arguments(env: Any, total_timesteps: Any, log_interval: Any) -> int:
    """``learn``'s arguments: an env to learn on (SB3: a bare assert), ``total_timesteps`` an integer >= 0 (SB3
    returned at once on a negative one), ``log_interval`` a positive integer or ``None`` (0: a ZeroDivisionError
    after the first rollout).

    :return: ``total_timesteps`` as an ``int``: a float of integral value (``learn(1e5)``, a YAML's ``!!float 1e6``)
        is taken as SB3 takes it
    """
    if env is None:
        raise ValueError("The model has no env to learn on: pass one to the constructor, to load(env=...) or set_env.")
    integral_float = is_number(total_timesteps) and math.isfinite(total_timesteps) and float(total_timesteps).is_integer()
    if not (is_integer(total_timesteps) or integral_float) or total_timesteps < 0:
        raise ValueError(f"total_timesteps must be an integer >= 0 (joint env steps), got {total_timesteps!r}.")
    if log_interval is not None and (not is_integer(log_interval) or log_interval < 1):
        raise ValueError(f"log_interval must be a positive integer or None, got {log_interval!r}.")
    return int(total_timesteps)


def check_bool(name: str, value: Any) -> bool:
    """``value`` as a ``bool``, or a ``ValueError`` naming ``name``: a string such as ``"False"`` would read as true."""
    if not isinstance(value, (bool, np.bool_)):
        raise ValueError(f"{name} must be True or False, got {value!r}.")
    return bool(value)


def _is_layer_sizes(value: Any) -> bool:
    return isinstance(value, (list, tuple)) and all(is_integer(size) and size > 0 for size in value)


def check_net_arch(net_arch: Any, owner: str, networks: Sequence[str]) -> None:
    """Raise a ``ValueError`` unless ``net_arch`` is ``None``, a list of hidden layer sizes for every network, or a
    dict of such lists per network (its keys are checked by the policy, against ``networks``)."""
    if net_arch is None or _is_layer_sizes(net_arch):
        return
    if isinstance(net_arch, dict) and all(_is_layer_sizes(sizes) for sizes in net_arch.values()):
        return
    raise ValueError(
        f"net_arch of {owner}: expected a list of positive hidden layer sizes (e.g. [64, 64]) or a dict of such lists "
        f"per network ({', '.join(networks)}), got {net_arch!r}."
    )


def check_number(
    name: str,
    value: Any,
    low: float = -math.inf,
    high: float = math.inf,
    *,
    open_low: bool = False,
    open_high: bool = False,
    finite: bool = True,
    schedule: bool = False,
    none: bool = False,
) -> Any:
    """``value`` as a Python ``float`` (numpy scalars would turn float32 arithmetic into float64), or a ``ValueError``
    naming ``name`` unless it is a number in the interval from ``low`` to ``high`` (closed unless ``open_low`` /
    ``open_high``; finite unless ``finite=False``; never NaN); or, where allowed, a schedule (a callable of the
    remaining progress) or ``None``, returned as they are."""
    if (none and value is None) or (schedule and callable(value)):
        return value
    ok = (
        is_number(value)
        and not math.isnan(value)
        and (value > low if open_low else value >= low)
        and (value < high if open_high else value <= high)
        and (math.isfinite(value) or not finite)
    )
    if not ok:
        if low == -math.inf and high == math.inf:
            interval = ""
        elif low > -math.inf and high < math.inf:
            interval = f" in {'(' if open_low else '['}{low:g}, {high:g}{')' if open_high else ']'}"
        elif low > -math.inf:
            interval = f" {'>' if open_low else '>='} {low:g}"
        else:
            interval = f" {'<' if open_high else '<='} {high:g}"
        kinds = " or a schedule (a callable)" * schedule + " or None" * none
        raise ValueError(f"{name} must be a {'finite ' * finite}number{interval}{kinds}, got {value!r}.")
    return float(value)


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
