"""A monitor file of team episodes, in SB3's ``Monitor`` CSV format (``r, l, t`` per episode)."""

from __future__ import annotations

import csv
import json
import os
import time

import numpy as np
from stable_baselines3.common.monitor import ResultsWriter
from stable_baselines3.common.vec_env import VecEnvWrapper
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvObs, VecEnvStepReturn

MONITOR_FILE = "team.monitor.csv"


class MultiAgentMonitor(VecEnvWrapper):
    """Writes every finished team episode (``info["episode"]`` of a copy's first row) to ``filename``.

    SB3's ``VecMonitor`` would write one line per *row*, i.e. every team episode ``n_agents`` times.
    The file reads with SB3's ``load_results`` and rl_zoo3's plot scripts. Without a ``filename`` it writes
    nothing: it then only stands where a training env has its monitor (eval envs), because SB3's
    ``sync_envs_normalization`` walks the training and eval envs' wrappers in step, so both chains must have
    the same layers (``VecNormalize(MultiAgentMonitor(env, file))`` against ``VecNormalize(MultiAgentMonitor(env))``).

    :param venv: a :class:`~sb3_ma3po.MultiAgentVecEnv` (or a wrapper of one)
    :param filename: the CSV file (its folder is created), or ``None``
    """

    def __init__(self, venv: VecEnv, filename: str | None = None):
        super().__init__(venv)
        self.results_writer: ResultsWriter | None = None
        if filename is not None:
            os.makedirs(os.path.dirname(filename) or ".", exist_ok=True)
            self.results_writer = ResultsWriter(
                filename, header={"t_start": time.time(), "env_id": str(getattr(venv, "env_id", ""))}
            )

    def reset(self) -> VecEnvObs:
        return self.venv.reset()

    def step_wait(self) -> VecEnvStepReturn:
        obs, rewards, dones, infos = self.venv.step_wait()
        if self.results_writer is not None:
            for info in infos:
                if "episode" in info:
                    self.results_writer.write_row(info["episode"])
        return obs, rewards, dones, infos

    def close(self) -> None:
        if self.results_writer is not None:
            self.results_writer.close()
        super().close()


def read_monitor(filename: str) -> dict[str, np.ndarray]:
    """Columns ``r``, ``l``, ``t`` of a monitor CSV (no pandas needed)."""
    with open(filename) as file:
        first = file.readline()
        if not first.startswith("#"):
            raise ValueError(f"{filename} is not a monitor file (no '#{{...}}' header line).")
        json.loads(first[1:])
        rows = list(csv.DictReader(file))
    return {key: np.array([float(row[key]) for row in rows]) for key in ("r", "l", "t")}
