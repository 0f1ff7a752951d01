"""The one registry of the package's algorithms, read by the zoo launcher, the experiment runner, the benchmarks
and the plots.

An entry names a class and, for a *variant*, the constructor arguments it fixes (``ma3po-unshared`` is MA3PO
with ``share_parameters=False``, trained with ``zoo_hyperparams/ma3po.yml``). Classes are imported on first
use, so reading labels and colours (the plots) imports no torch.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # not at run time: reading the registry imports no torch
    from stable_baselines3.common.base_class import BaseAlgorithm


@dataclass(frozen=True)
class Algorithm:
    """One algorithm (or variant) of the registry.

    :param name: its name in the zoo (``--algo``), the runner (``--algos``) and the benchmarks
    :param class_path: ``"module:Class"`` of the algorithm class
    :param label: its name in figures and tables
    :param color: its matplotlib colour in figures
    :param off_policy: whether it is one of the off-policy baselines
    :param base: the zoo algorithm whose YAML a variant trains with (``None``: itself)
    :param overrides: constructor arguments the variant fixes
    """

    name: str
    class_path: str
    label: str
    color: str
    off_policy: bool = False
    base: str | None = None
    overrides: dict[str, Any] = field(default_factory=dict)

    @property
    def cls(self) -> type[BaseAlgorithm]:
        module, _, name = self.class_path.partition(":")
        return getattr(importlib.import_module(module), name)

    @property
    def zoo_name(self) -> str:
        """The zoo algorithm (and ``zoo_hyperparams/<zoo_name>.yml``) it trains with."""
        return self.base or self.name

    @property
    def is_variant(self) -> bool:
        return self.base is not None


ALGORITHMS: dict[str, Algorithm] = {
    entry.name: entry
    for entry in (
        Algorithm("ma3po", "sb3_ma3po.ma3po:MA3PO", "MA3PO", "tab:red"),
        Algorithm("mappo", "sb3_ma3po.mappo:MAPPO", "MAPPO", "tab:blue"),
        Algorithm("ppo", "sb3_ma3po.ippo:IPPO", "IPPO", "tab:green"),
        Algorithm("maddpg", "sb3_ma3po.maddpg:MADDPG", "MADDPG", "tab:purple", off_policy=True),
        Algorithm("facmaddpg", "sb3_ma3po.maddpg:FacMADDPG", "FacMADDPG", "tab:brown", off_policy=True),
        Algorithm("covdn", "sb3_ma3po.covdn:COVDN", "COVDN", "tab:pink", off_policy=True),
        Algorithm("comix", "sb3_ma3po.covdn:COMIX", "COMIX", "tab:olive", off_policy=True),
        Algorithm(
            "ma3po-unshared",
            "sb3_ma3po.ma3po:MA3PO",
            "MA3PO (no parameter sharing)",
            "tab:orange",
            base="ma3po",
            overrides={"share_parameters": False},
        ),
    )
}


def zoo_algorithms() -> dict[str, type[BaseAlgorithm]]:
    """``{zoo name: class}`` of the algorithms the zoo launcher registers (no variants)."""
    return {name: entry.cls for name, entry in ALGORITHMS.items() if not entry.is_variant}


def get_algorithm(name: str) -> Algorithm:
    """The registry entry of ``name``; a ``ValueError`` listing the known names otherwise."""
    if name not in ALGORITHMS:
        raise ValueError(f"Unknown algorithm {name!r}; choose from {list(ALGORITHMS)}.")
    return ALGORITHMS[name]
