"""MaMuJoCo ids: ``MaMuJoCo-<scenario>-<agent_conf>`` for Gymnasium-Robotics' ``mamujoco_v1``.

The partition is written with ``_`` where Gymnasium-Robotics writes ``|`` (``9|8`` → ``9_8``): ids must be
valid gymnasium ids (rl_zoo3 looks them up in the gymnasium registry, which rejects ``|``), and ``|`` is
a shell pipe. Extra keyword arguments (``agent_obsk``, default 1 as in Gymnasium-Robotics and the
original MaMuJoCo; the FACMAC protocol used 0) go to ``mamujoco_v1.parallel_env``.
"""

from __future__ import annotations

import re
from typing import Any

from pettingzoo.utils.env import ParallelEnv

MAMUJOCO_PREFIX = "MaMuJoCo-"
MAMUJOCO_PATTERN = "MaMuJoCo-<scenario>-<agent_conf>"
_ID_RE = re.compile(r"^MaMuJoCo-(?P<scenario>[A-Za-z0-9]+)-(?P<conf>[A-Za-z0-9_]+)$")

# The partitions Gymnasium-Robotics 1.4 defines (obsk.get_parts_and_edges), written as in our ids.
KNOWN_PARTITIONS: dict[str, tuple[str, ...]] = {
    "Ant": ("2x4", "2x4d", "4x2"),
    "HalfCheetah": ("2x3", "6x1"),
    "Hopper": ("3x1",),
    "Humanoid": ("9_8",),
    "HumanoidStandup": ("9_8",),
    "Reacher": ("2x1",),
    "Pusher": ("3p",),
    "Swimmer": ("2x1",),
    "Walker2d": ("2x3",),
    "CoupledHalfCheetah": ("1p1",),
    "ManySegmentSwimmer": ("<agents>x<segments>, e.g. 10x2",),
    "ManySegmentAnt": ("<agents>x<segments>, e.g. 2x3",),
}

# The five MaMuJoCo tasks of the thesis (Section 5.0.1).
THESIS_MAMUJOCO_IDS = (
    "MaMuJoCo-Humanoid-9_8",
    "MaMuJoCo-HumanoidStandup-9_8",
    "MaMuJoCo-Walker2d-2x3",
    "MaMuJoCo-Hopper-3x1",
    "MaMuJoCo-Ant-4x2",
)


def _partition_help() -> str:
    return "; ".join(f"{scenario}: {', '.join(confs)}" for scenario, confs in KNOWN_PARTITIONS.items())


def parse_mamujoco_id(env_id: str) -> tuple[str, str]:
    """``"MaMuJoCo-Humanoid-9_8"`` → ``("Humanoid", "9|8")``; ``ValueError`` for a malformed id."""
    match = _ID_RE.match(env_id)
    if match is None or match["scenario"] not in KNOWN_PARTITIONS:
        raise ValueError(
            f"{env_id!r} is not a MaMuJoCo id. The pattern is {MAMUJOCO_PATTERN} with '_' for '|', "
            f"e.g. MaMuJoCo-Humanoid-9_8. Known partitions: {_partition_help()}."
        )
    return match["scenario"], match["conf"].replace("_", "|")


def make_mamujoco(env_id: str, agent_obsk: int | None = 1, render_mode: str | None = None, **kwargs: Any) -> ParallelEnv:
    """Build the MaMuJoCo parallel env of ``env_id`` (a :class:`~sb3_ma3po.envs.mamujoco_env.MaMuJoCoEnv`)."""
    scenario, agent_conf = parse_mamujoco_id(env_id)
    from sb3_ma3po.envs.mamujoco_env import MaMuJoCoEnv  # imports Gymnasium-Robotics: half a second

    try:
        return MaMuJoCoEnv(scenario, agent_conf, agent_obsk=agent_obsk, render_mode=render_mode, **kwargs)
    except Exception as error:
        if "UNKNOWN partitioning" not in str(error):
            raise
        raise ValueError(
            f"{env_id!r}: Gymnasium-Robotics has no partition {agent_conf!r} of {scenario}. "
            f"Known partitions: {_partition_help()}."
        ) from error
