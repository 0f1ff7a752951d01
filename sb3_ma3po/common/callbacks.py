"""SB3 callbacks that count joint env steps and team episodes."""

from __future__ import annotations

import contextlib
from collections.abc import Iterator

from stable_baselines3.common import callbacks as sb3_callbacks

from sb3_ma3po.common import evaluation
from sb3_ma3po.common.utils import check_positive_integer
from sb3_ma3po.common.vec_env import find_ma_vec_env


class JointProgressBarCallback(sb3_callbacks.ProgressBarCallback):
    """SB3's progress bar, advancing by joint env steps (``n_envs`` copies per ``env.step``), not rows."""

    def _on_step(self) -> bool:
        self.pbar.update(find_ma_vec_env(self.training_env).n_envs)
        return True


@contextlib.contextmanager
def _team_evaluation() -> Iterator[None]:
    """Make SB3's callbacks module evaluate with :func:`sb3_ma3po.common.evaluation.evaluate_policy`."""
    original = sb3_callbacks.evaluate_policy
    # ours takes only VecEnvs (SB3's also a gym.Env): EvalCallback gives it its eval env, always a VecEnv
    sb3_callbacks.evaluate_policy = evaluation.evaluate_policy  # type: ignore[assignment]
    try:
        yield
    finally:
        sb3_callbacks.evaluate_policy = original


class EvalCallback(sb3_callbacks.EvalCallback):
    """SB3's ``EvalCallback`` on a :class:`~sb3_ma3po.MultiAgentVecEnv`: it reports the mean **team** return.

    Same arguments and behaviour (``eval/mean_reward``, best-model saving, ``evaluations.npz``); only the
    evaluation counts episodes per env copy (SB3's would count each team episode once per agent).
    ``eval_freq`` counts calls, i.e. ``eval_freq * n_envs`` joint env steps, as in SB3.
    """

    counts_team_episodes = True  # SB3's own EvalCallback, which does not, gets a warning from learn()

    def _init_callback(self) -> None:
        find_ma_vec_env(self.eval_env)  # a clear error for a single-agent eval env
        check_team = getattr(self.model, "_check_team", None)
        if check_team is not None:  # another team's env failed only at the first evaluation, hours into a run
            try:
                check_team(self.eval_env)
            except ValueError as error:
                raise ValueError(f"EvalCallback's eval_env: {error}") from None
        check_positive_integer("n_eval_episodes", self.n_eval_episodes)
        super()._init_callback()

    def _on_step(self) -> bool:
        with _team_evaluation():
            return super()._on_step()
