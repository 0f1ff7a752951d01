"""What every algorithm of the package knows of its team: set-up from a multi-agent env, checks, acting."""

from __future__ import annotations

import inspect
import warnings
from collections.abc import Iterator
from typing import Any

import numpy as np
from stable_baselines3.common import callbacks as sb3_callbacks
from stable_baselines3.common.callbacks import BaseCallback, CallbackList
from stable_baselines3.common.type_aliases import GymEnv, MaybeCallback

from sb3_ma3po.common.callbacks import JointProgressBarCallback
from sb3_ma3po.common.utils import check_number
from sb3_ma3po.common.vec_env import MultiAgentVecEnv, find_ma_vec_env, make_ma_vec_env
from sb3_ma3po.common.vec_env.padding import AgentPadding


class MultiAgentMixin:
    """For SB3 algorithms on a :class:`~sb3_ma3po.MultiAgentVecEnv` (it comes before the SB3 base class).

    - :meth:`_team_env`: a registered env id becomes a one-copy env; anything but a multi-agent env is refused;
    - the team's sizes (agent count and names, per-agent observation / action sizes, state size, action
      mask) are taken from the env at creation, saved with the model and checked against every new env;
    - ``predict`` takes VecEnv rows or a PettingZoo dict ``{agent: observation}`` of one env copy;
    - ``progress_bar=True`` counts joint env steps.

    SB3's own ``n_envs`` keeps its meaning, VecEnv rows (``n_envs * n_agents`` of the env's copies).
    """

    n_agents: int | None
    policy: Any
    observation_space: Any

    @staticmethod
    def _ma_env_of(env: GymEnv) -> MultiAgentVecEnv:
        try:
            return find_ma_vec_env(env)  # type: ignore[arg-type]
        except TypeError:
            raise TypeError(
                f"This algorithm needs a multi-agent env, got {type(env).__name__}: build it with "
                "sb3_ma3po.make_ma_vec_env(env_id_or_parallel_env_factory, n_envs=...) (it may be wrapped, e.g. "
                "in VecNormalize). For single-agent envs use SB3's own algorithms."
            ) from None

    @classmethod
    def _team_env(cls, env: GymEnv | str | None, seed: int | None) -> tuple[GymEnv | None, MultiAgentVecEnv | None]:
        """The env to give SB3 (a registered id becomes a one-copy env) and the multi-agent env inside it."""
        if isinstance(env, str):
            env = make_ma_vec_env(env, n_envs=1, seed=seed)
        return env, (cls._ma_env_of(env) if env is not None else None)

    def _set_team(self, ma_env: MultiAgentVecEnv | None) -> None:
        self.n_agents = ma_env.n_agents if ma_env else None
        self.agent_names = ma_env.agent_names if ma_env else None
        self.agent_obs_dims = ma_env.padding.obs_dims if ma_env else None
        self.agent_act_dims = ma_env.padding.act_dims if ma_env else None
        self.agent_action_rescale = ma_env.padding.action_rescale if ma_env else None
        self.state_dim = ma_env.state_dim if ma_env else None
        self.action_mask = ma_env.action_mask if ma_env else None

    def _check_team(self, env: GymEnv) -> MultiAgentVecEnv:
        ma_env = self._ma_env_of(env)
        saved = (self.n_agents, tuple(self.agent_obs_dims or ()), tuple(self.agent_act_dims or ()), self.state_dim)
        given = (ma_env.n_agents, ma_env.padding.obs_dims, ma_env.padding.act_dims, ma_env.state_dim)
        if saved != given:
            raise ValueError(
                "The env does not fit this model: the model has (n_agents, observation sizes, action sizes, state size) "
                f"= {saved}, the env has {given}."
            )
        # None: the model's agents agreed on their bounds, those of its action_space (as for models saved before agents'
        # own bounds were kept, whose envs then had that action_space too); an env whose agents differ does not fit it
        saved_rescale = getattr(self, "agent_action_rescale", None)
        if _as_tuples(saved_rescale) != ma_env.padding.action_rescale:
            model_bounds = _describe_bounds(saved_rescale, self.action_space, self.agent_names)  # type: ignore[attr-defined]
            env_bounds = _describe_bounds(ma_env.padding.action_rescale, ma_env.action_space, ma_env.agent_names)
            raise ValueError(
                "The env does not fit this model: its agents' action bounds differ from those the model was made with "
                f"(the model maps its [-1, 1] actions onto those). The model's: {model_bounds}; the env's: {env_bounds}."
            )
        return ma_env

    def _setup_team_model(self) -> None:
        """The first steps of every ``_setup_model``: learning-rate schedule, seeding, the env's team checked."""
        if self.n_agents is None:  # neither an env nor a saved model's team (load sets it): a bare assert later
            raise ValueError(
                f"env: {type(self).__name__} needs a multi-agent env to build its networks for (a MultiAgentVecEnv from "
                "sb3_ma3po.make_ma_vec_env, or a registered env id), got None."
            )
        # a numpy float32 failed SB3's schedule ("must be a float or a callable, not 0.0010000000474974513")
        self.learning_rate = check_number("learning_rate", self.learning_rate, 0, schedule=True)  # type: ignore[has-type]
        self._setup_lr_schedule()  # type: ignore[attr-defined]
        self.set_random_seed(self.seed)  # type: ignore[attr-defined]
        if self.env is not None:  # type: ignore[attr-defined]
            self._check_team(self.env)  # type: ignore[attr-defined]

    def _team_policy_kwargs(self) -> dict[str, Any]:
        """What every team policy is built with, besides the spaces and the learning-rate schedule."""
        return {"n_agents": self.n_agents, "state_dim": self.state_dim, "action_mask": self.action_mask}

    def _policy_arguments(self, own: dict[str, Any], fixed: dict[str, Any] | None = None) -> dict[str, Any]:
        """The policy's keyword arguments: the algorithm's ``own`` (e.g. ``share_parameters``), the team's
        (:meth:`_team_policy_kwargs`), what the algorithm ``fixed`` in its policy and the user's ``policy_kwargs``,
        which may set none of the others (Python's "got multiple values for keyword argument" would not say where the
        value belongs)."""
        team, fixed = self._team_policy_kwargs(), fixed or {}
        user: dict[str, Any] = self.policy_kwargs  # type: ignore[attr-defined]
        algorithm = type(self).__name__
        for key, value in user.items():
            if key in fixed:
                raise ValueError(
                    f"policy_kwargs: {algorithm} fixes its policy's {key!r} to {fixed[key]!r}; remove it from "
                    "policy_kwargs (the algorithm with another value is another class)."
                )
            if key in own or (key in team and key in inspect.signature(type(self)).parameters):
                raise ValueError(
                    f"policy_kwargs: {key!r} is an argument of {algorithm} itself, not of its policy: pass "
                    f"{algorithm}(..., {key}={value!r}) (in the zoo, a hyperparameter of its own)."
                )
            if key in team:
                raise ValueError(
                    f"policy_kwargs: {key!r} is set by {algorithm} (from the env or its other arguments); remove it "
                    "from policy_kwargs."
                )
        return {**own, **team, **fixed, **user}

    def set_env(self, env: GymEnv, force_reset: bool = True) -> None:
        ma_env = self._check_team(env)
        n_copies = self.n_envs // ma_env.n_agents if self.n_envs else None  # type: ignore[attr-defined]
        if n_copies is not None and ma_env.n_envs != n_copies:  # SB3 asserts on the rows (3 != 6)
            raise ValueError(
                f"set_env: the env has {ma_env.n_envs} env copies, the model was made for {n_copies} (its buffers are "
                f"sized for them). To change the number of copies, load the model onto the env: "
                f"{type(self).__name__}.load(path, env=env)."
            )
        super().set_env(env, force_reset)  # type: ignore[misc]

    def _init_callback(self, callback: MaybeCallback, progress_bar: bool = False) -> BaseCallback:
        initialized: BaseCallback = super()._init_callback(callback, progress_bar=False)  # type: ignore[misc]
        if any(_sb3_eval_callbacks(initialized)):
            warnings.warn(
                "SB3's EvalCallback counts every team episode once per agent row, and spreads n_eval_episodes over "
                "the rows: use sb3_ma3po.EvalCallback (same arguments), which counts team episodes per env copy.",
                stacklevel=5,  # the user's learn()
            )
        if progress_bar:  # SB3's bar counts rows; ours counts joint env steps
            initialized = CallbackList([initialized, JointProgressBarCallback()])
            initialized.init_callback(self)  # type: ignore[arg-type]
        return initialized

    # Wider than SB3's BaseAlgorithm.predict, by design: a dict of the agents' observations gives a dict of their
    # actions. Each algorithm's class line ignores mypy's [misc] error that the two bases' predict differ.
    def predict(
        self,
        observation: np.ndarray | dict[str, np.ndarray],
        state: tuple[np.ndarray, ...] | None = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = False,
    ) -> tuple[np.ndarray | dict[str, np.ndarray], tuple[np.ndarray, ...] | None]:
        """Decentralised actions from per-agent observations (no exploration noise for the off-policy ones).

        :param observation: rows in the VecEnv's layout ``(n_envs * n_agents, obs_dim)`` (agent ``i % n_agents``),
            or a PettingZoo-style dict ``{agent: observation}`` of one env (unpadded observations)
        :return: actions in the same form (a dict holds each agent's own, unpadded action), and ``None``
        """
        if not isinstance(observation, dict):
            return self.policy.predict(observation, state, episode_start, deterministic)
        padding = self._padding()
        rows, _ = self.policy.predict(padding.observation_rows(observation), deterministic=deterministic)
        return padding.agent_actions(padding.env_actions(rows)), None

    def _padding(self) -> AgentPadding:
        """The team's padding, from the saved sizes (so a model loaded without an env can act on dicts)."""
        assert self.agent_names is not None and self.agent_obs_dims is not None and self.agent_act_dims is not None
        return AgentPadding(
            agent_names=tuple(self.agent_names),
            obs_dims=tuple(self.agent_obs_dims),
            act_dims=tuple(self.agent_act_dims),
            observation_space=self.observation_space,
            action_space=self.action_space,  # type: ignore[attr-defined]
            action_rescale=_as_tuples(getattr(self, "agent_action_rescale", None)),
        )


def _sb3_eval_callbacks(callback: BaseCallback) -> Iterator[BaseCallback]:
    """The instances of SB3's ``EvalCallback`` in ``callback``, its lists and the callbacks it triggers (an
    ``EventCallback``'s, e.g. ``EveryNTimesteps``), that do not count team episodes per env copy
    (:class:`sb3_ma3po.EvalCallback` and the zoo's Optuna callback do)."""
    if isinstance(callback, CallbackList):
        for child in callback.callbacks:
            yield from _sb3_eval_callbacks(child)
        return
    if isinstance(callback, sb3_callbacks.EvalCallback) and not getattr(callback, "counts_team_episodes", False):
        yield callback
    triggered = getattr(callback, "callback", None)  # EventCallback's (EveryNTimesteps, EvalCallback's on-new-best)
    if isinstance(triggered, BaseCallback):
        yield from _sb3_eval_callbacks(triggered)


def _describe_bounds(rescale: Any, action_space: Any, agent_names: Any) -> str:
    """Each agent's action bounds, from an ``action_rescale`` (or the common space's, if it is ``None``)."""
    if rescale is None:
        return f"every agent low={np.asarray(action_space.low).tolist()}, high={np.asarray(action_space.high).tolist()}"
    _, _, low, high = rescale
    return ", ".join(f"{name} low={list(lo)}, high={list(hi)}" for name, lo, hi in zip(agent_names, low, high))


def _as_tuples(value: Any) -> Any:
    """Nested lists (as a saved model's JSON gives them back) as nested tuples; ``None`` stays ``None``."""
    return tuple(map(_as_tuples, value)) if isinstance(value, (list, tuple)) else value
