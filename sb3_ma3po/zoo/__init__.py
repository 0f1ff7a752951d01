"""rl-baselines3-zoo for multi-agent teams: ``python -m sb3_ma3po.zoo train|enjoy ...``.

rl_zoo3 takes neither a third-party algorithm nor a PettingZoo env by itself (``docs/algorithm.md``,
§rl_zoo3). This launcher is the documented route: it adds MA3PO, MAPPO, IPPO
(SB3's PPO with joint-step budgets, under the zoo name ``ppo``), MADDPG, FacMADDPG, COVDN and COMIX
to ``rl_zoo3.ALGOS`` and their Optuna
samplers to rl_zoo3's tables, registers our env ids in the gymnasium registry (rl_zoo3 looks them up
there), and runs rl_zoo3's own ``train()`` with :class:`MultiAgentExperimentManager`, whose ``create_envs``
builds :func:`~sb3_ma3po.make_ma_vec_env` envs. Everything else — YAML files, ``-params`` overrides,
``--eval-freq``, ``--save-freq``, ``-tb``, ``--progress``, ``--optimize`` with ``--storage`` — is the zoo's.
"""

from __future__ import annotations

import inspect
import os
import pickle
import random
import re
import sys
import time
from collections import OrderedDict
from pathlib import Path
from typing import Any

import gymnasium
import rl_zoo3.exp_manager
import rl_zoo3.hyperparams_opt
import rl_zoo3.utils
from rl_zoo3.callbacks import TrialEvalCallback
from rl_zoo3.exp_manager import ExperimentManager
from rl_zoo3.utils import SimpleLinearSchedule
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback, CheckpointCallback, ProgressBarCallback
from stable_baselines3.common.vec_env import SubprocVecEnv, VecEnv, VecNormalize

from sb3_ma3po.algorithms import ALGORITHMS as REGISTRY
from sb3_ma3po.algorithms import zoo_algorithms
from sb3_ma3po.common.callbacks import EvalCallback, JointProgressBarCallback, _team_evaluation
from sb3_ma3po.common.monitor import MONITOR_FILE, MultiAgentMonitor
from sb3_ma3po.common.off_policy import MultiAgentOffPolicyAlgorithm
from sb3_ma3po.common.save_util import write_atomically
from sb3_ma3po.common.vec_env import make_ma_vec_env
from sb3_ma3po.envs import registry as env_registry
from sb3_ma3po.envs.registry import is_registered, registered_env_ids
from sb3_ma3po.mappo import MAPPO
from sb3_ma3po.zoo import interrupts
from sb3_ma3po.zoo.samplers import (
    convert_ma3po_params,
    convert_mappo_params,
    convert_off_policy_params,
    sample_ma3po_params,
    sample_mappo_params,
    sample_off_policy_params,
)

# the zoo's algorithms, from the package's one registry (sb3_ma3po/algorithms.py)
ALGORITHMS: dict[str, type[BaseAlgorithm]] = zoo_algorithms()
OFF_POLICY = tuple(name for name in ALGORITHMS if REGISTRY[name].off_policy)
# Keys rl_zoo3 consumes itself before the rest goes to the algorithm's constructor.
ZOO_KEYS = frozenset(
    {
        "n_timesteps",
        "n_envs",
        "normalize",
        "env_kwargs",
        "policy_kwargs",
        "env_wrapper",
        "vec_env_wrapper",
        "callback",
        "frame_stack",
        "monitor_kwargs",
        "noise_type",
        "noise_std",
    }
)
# Eval envs are seeded away from the training envs (copy c of the training env gets seed + c).
EVAL_SEED_OFFSET = 10_000


def hyperparams_folder() -> Path:
    """``zoo_hyperparams/``: next to the package in a clone / editable install, else the installed copy."""
    candidates = [
        Path(__file__).resolve().parents[2] / "zoo_hyperparams",
        Path(sys.prefix) / "share" / "sb3_ma3po" / "zoo_hyperparams",
    ]
    for candidate in candidates:
        if candidate.is_dir():
            return candidate
    raise FileNotFoundError(f"No zoo_hyperparams folder found (looked in {', '.join(map(str, candidates))}).")


def yaml_entries(path: str | Path) -> dict[str, Any]:
    """The entries of a hyperparameter YAML, by env id, read as rl_zoo3 reads it (Python tags too)."""
    import yaml

    with open(path) as file:
        return dict(yaml.load(file, Loader=yaml.UnsafeLoader) or {})


def multi_agent_only(**kwargs: Any) -> gymnasium.Env:
    """Gymnasium entry point of our ids: they are registered for rl_zoo3's id checks, not for ``gym.make``."""
    raise gymnasium.error.Error(
        "This id names a multi-agent env of sb3_ma3po: build it with sb3_ma3po.make_ma_vec_env(env_id, n_envs=...)."
    )


def register_gym_id(env_id: str) -> None:
    """Put ``env_id`` in the gymnasium registry (rl_zoo3 refuses ids it does not find there)."""
    if env_id not in gymnasium.registry:
        gymnasium.register(id=env_id, entry_point="sb3_ma3po.zoo:multi_agent_only", disable_env_checker=True)


GYM_PACKAGES_HINT = (
    "From the zoo, an env of your own is an id that a module registers (sb3_ma3po.register_env), imported with "
    "--gym-packages MODULE, to train and to enjoy alike."
)


class ZooSetupError(ValueError):
    """A run the zoo refused while setting it up (its hyperparameters, env arguments or model arguments), before any
    training: ``python -m sb3_ma3po.zoo train`` reports it in one line, as argparse does a bad flag."""


def check_env_id(env_id: str) -> None:
    """:func:`sb3_ma3po.envs.registry.check_env_id`, and for an id nobody registered, how a command line registers
    one (the registry's message ends with the API's way, a callable, which a command line cannot pass)."""
    try:
        env_registry.check_env_id(env_id)
    except ValueError as error:
        if is_registered(env_id):  # a MaMuJoCo scenario or partition that does not exist
            raise
        raise ValueError(f"{error} {GYM_PACKAGES_HINT}") from None


def accepted_arguments(algo: str) -> set[str]:
    """Hyperparameter names the algorithm's constructor takes, with those it passes on as ``**kwargs`` to its
    base class (MA3PO: its own and MAPPO's)."""
    names: set[str] = set()
    cls: type[object]  # a class (mypy refuses the __init__ of a plain ``type``, which it takes for an instance)
    for cls in (ALGORITHMS.get(algo) or rl_zoo3.utils.ALGOS[algo]).__mro__:
        if "__init__" not in vars(cls):
            continue
        parameters = inspect.signature(cls.__init__).parameters
        names |= {name for name, p in parameters.items() if p.kind not in (p.VAR_KEYWORD, p.VAR_POSITIONAL)}
        if not any(p.kind == p.VAR_KEYWORD for p in parameters.values()):
            break
    return names - {"self", "env", "_init_setup_model"}


def save_vec_normalize(vec_normalize: VecNormalize, path: str) -> None:
    """``VecNormalize.save`` (the same pickle), written atomically: an interrupted save keeps the previous file."""
    write_atomically(path, pickle.dumps(vec_normalize))


def checkpoint_vecnormalize_path(model_path: str) -> str | None:
    """``<run>/rl_model_vecnormalize_<N>_steps.pkl`` for ``<run>/rl_model_<N>_steps.zip`` (None for other models)."""
    match = re.fullmatch(r"rl_model_(\d+)_steps\.zip", os.path.basename(model_path))
    if match is None:
        return None
    return os.path.join(os.path.dirname(model_path), f"rl_model_vecnormalize_{match.group(1)}_steps.pkl")


BEST_VECNORMALIZE = "best_model_vecnormalize.pkl"


class TeamCheckpointCallback(CheckpointCallback):
    """SB3's ``CheckpointCallback`` with ``save_vecnormalize=True`` (``rl_model_vecnormalize_<N>_steps.pkl`` next to
    ``rl_model_<N>_steps.zip``), whose saves an interrupt does not cut: the statistics are written first, then the
    model, each atomically, so every checkpoint zip has its statistics."""

    def __init__(self, save_freq: int, save_path: str, name_prefix: str = "rl_model", verbose: int = 0):
        super().__init__(save_freq, save_path, name_prefix=name_prefix, save_vecnormalize=True, verbose=verbose)

    def save_now(self) -> str:
        """Write the checkpoint of the current step; returns the model's path."""
        self.num_timesteps = self.model.num_timesteps  # also when called after training stopped between callbacks
        with interrupts.protected():
            vec_normalize = self.model.get_vec_normalize_env()
            if vec_normalize is not None:
                save_vec_normalize(vec_normalize, self._checkpoint_path("vecnormalize_", extension="pkl"))
            model_path = self._checkpoint_path(extension="zip")
            self.model.save(model_path)  # atomic (sb3_ma3po.common.save_util)
        if self.verbose >= 1:
            print(f"Checkpoint: {model_path}")
        return model_path

    def _on_step(self) -> bool:
        if self.n_calls % self.save_freq == 0:
            self.save_now()
        return True


class SaveBestVecNormalize(BaseCallback):
    """On a new best evaluation: the statistics next to ``best_model.zip`` (``best_model_vecnormalize.pkl``, what
    ``enjoy --load-best`` loads) and, as rl_zoo3 does, ``<run>/<env>/vecnormalize.pkl``; atomically."""

    def __init__(self, paths: list[str]):
        super().__init__()
        self.paths = paths

    def _on_step(self) -> bool:
        vec_normalize = self.model.get_vec_normalize_env()
        if vec_normalize is not None:
            with interrupts.protected():
                for path in self.paths:
                    save_vec_normalize(vec_normalize, path)
        return True


def redact(url: str) -> str:
    """A storage URL without its password (for messages)."""
    return re.sub(r"(://[^:/@]+):[^@/]*@", r"\1:***@", url)


def prepare_storage(url: str, attempts: int = 8) -> None:
    """Create Optuna's tables in the database ``url`` names, if missing, before rl_zoo3 opens the study.

    Several launchers started together on a fresh database race to create them (PostgreSQL:
    ``duplicate key value violates unique constraint "pg_type_typname_nsp_index"``); the loser retries and
    finds them made. A missing database driver fails naming ``--storage`` and the package to install.
    """
    import optuna
    import sqlalchemy.exc

    for attempt in range(attempts):
        try:
            optuna.storages.RDBStorage(url).engine.dispose()  # rl_zoo3 opens its own
            return
        except ImportError as error:
            raise ImportError(
                f"--storage {redact(url)}: SQLAlchemy cannot load this URL's database driver ({error.__cause__ or error}). "
                "For postgresql:// install psycopg (pip install 'psycopg[binary]', in the zoo extra); for "
                "postgresql+psycopg2:// install psycopg2-binary."
            ) from error
        except (sqlalchemy.exc.IntegrityError, sqlalchemy.exc.ProgrammingError):
            if attempt == attempts - 1:
                raise
            time.sleep(0.1 * (attempt + 1) + 0.1 * random.random())  # another process is creating the tables


class MultiAgentTrialEvalCallback(TrialEvalCallback):
    """rl_zoo3's Optuna evaluation callback, counting team episodes per env copy."""

    counts_team_episodes = True

    def _on_step(self) -> bool:
        with _team_evaluation():
            return super()._on_step()


def register() -> None:
    """Add our algorithms, samplers and env ids to rl_zoo3's and gymnasium's tables (idempotent)."""
    rl_zoo3.utils.ALGOS.update(ALGORITHMS)  # the same dict as rl_zoo3.ALGOS
    rl_zoo3.hyperparams_opt.HYPERPARAMS_SAMPLER.update(
        {"ma3po": sample_ma3po_params, "mappo": sample_mappo_params, **dict.fromkeys(OFF_POLICY, sample_off_policy_params)}
    )
    rl_zoo3.hyperparams_opt.HYPERPARAMS_CONVERTER.update(
        {
            "ma3po": convert_ma3po_params,
            "mappo": convert_mappo_params,
            **dict.fromkeys(OFF_POLICY, convert_off_policy_params),
        }
    )
    # what ExperimentManager.objective builds (mypy does not let a module's class be replaced)
    rl_zoo3.exp_manager.TrialEvalCallback = MultiAgentTrialEvalCallback  # type: ignore[misc]
    for env_id in registered_env_ids():
        register_gym_id(env_id)


class MultiAgentExperimentManager(ExperimentManager):
    """rl_zoo3's ``ExperimentManager`` on :func:`~sb3_ma3po.make_ma_vec_env` envs.

    - ``create_envs`` builds a :class:`~sb3_ma3po.MultiAgentVecEnv` of ``n_envs`` env copies (the YAML's
      ``n_envs``), with a team monitor file for training envs, the YAML's ``vec_env_wrapper`` and
      ``normalize`` as usual; eval envs get a pass-through layer where the training env has its monitor, so SB3
      can sync their ``VecNormalize`` statistics; ``--vec-env subproc`` steps the copies in subprocesses;
    - ``create_callbacks`` uses the team-aware :class:`~sb3_ma3po.EvalCallback` and a joint-step progress
      bar; ``--eval-freq`` and ``--save-freq`` count joint env steps (the zoo divides them by ``n_envs``,
      and each callback call is one step of every copy); checkpoints carry their ``VecNormalize`` statistics;
    - SIGTERM stops training like Ctrl-C (:mod:`sb3_ma3po.zoo.interrupts`): the final model, its statistics, the
      learning curve and, with ``--save-freq``, a checkpoint of the step it stopped at are written; saves are atomic;
    - unknown YAML keys fail with the list of valid ones; ``intrinsic_lr`` takes ``lin_<value>`` schedules;
    - ``-params env_kwargs:dict(...)`` update the YAML's ``env_kwargs``, and ``--env-kwargs`` both, key by key
      (rl_zoo3 replaces them as a whole, silently dropping e.g. HARL's setting's ``observe_state``); the eval env
      gets the training env's ``env_kwargs`` also when they come from the YAML or ``-params``, with
      ``--eval-env-kwargs`` on top;
    - after training it writes ``learning_curve.png`` from the team monitor file and says where things are;
    - any env id our registry builds works, every MaMuJoCo partition included, not only those :func:`register`
      puts in gymnasium's registry (where rl_zoo3 looks ids up).
    """

    def __init__(self, args: Any, algo: str, env_id: str, *positional: Any, **kwargs: Any):
        if is_registered(env_id):
            register_gym_id(env_id)
        super().__init__(args, algo, env_id, *positional, **kwargs)

    def read_hyperparameters(self) -> tuple[dict[str, Any], dict[str, Any]]:
        command_line = self.env_kwargs  # --env-kwargs
        custom = self.custom_hyperparams
        # rl_zoo3 replaces the YAML's env_kwargs with -params' and those with --env-kwargs, each as a whole, so that
        # `-conf zoo_hyperparams/harl/mappo.yml --env-kwargs reward_delay:20` (or -params env_kwargs:...) would drop
        # observe_state: merged key by key below
        self.env_kwargs = {}
        if custom is not None and "env_kwargs" in custom:
            self.custom_hyperparams = {key: value for key, value in custom.items() if key != "env_kwargs"}
        try:
            hyperparams, saved_hyperparams = super().read_hyperparameters()
        finally:
            self.env_kwargs, self.custom_hyperparams = command_line, custom
        params_env_kwargs = (custom or {}).get("env_kwargs") or {}
        if params_env_kwargs:
            if not isinstance(params_env_kwargs, dict):
                raise ValueError(
                    f"-params env_kwargs: expected a dict, e.g. env_kwargs:dict(agent_obsk=0), got {params_env_kwargs!r}"
                )
            hyperparams["env_kwargs"] = {**(hyperparams.get("env_kwargs") or {}), **params_env_kwargs}
            saved_hyperparams = OrderedDict(sorted(hyperparams.items()))
        if self.storage and self.study_name and self.trial_id == 0:  # rl_zoo3 skips the first trial (a falsy id)
            print("Loading from Optuna study...")
            custom = self.custom_hyperparams or {}  # -params stay on top, as rl_zoo3 orders them
            trial = self.load_trial(self.storage, self.study_name, 0)
            hyperparams.update({key: value for key, value in trial.items() if key not in custom})
            saved_hyperparams = OrderedDict(sorted(hyperparams.items()))
        self._translate_action_noise(hyperparams)
        unknown = sorted(set(hyperparams) - accepted_arguments(self.algo) - ZOO_KEYS)
        if unknown:
            raise ValueError(
                f"{self.config}, entry {self.env_name.gym_id!r}: unknown hyperparameter(s) {unknown} for {self.algo}. "
                f"Valid: {sorted(accepted_arguments(self.algo) | ZOO_KEYS)}."
            )
        if command_line:
            hyperparams["env_kwargs"] = {**(hyperparams.get("env_kwargs") or {}), **command_line}
            saved_hyperparams = OrderedDict(sorted(hyperparams.items()))
            if self.verbose > 0:
                print(f"env_kwargs (the YAML's, -params' and --env-kwargs on top, key by key): {hyperparams['env_kwargs']}")
        if "env_kwargs" in hyperparams:
            # rl_zoo3 gives the eval env the YAML's / -params' env_kwargs only when --env-kwargs is also passed
            # (otherwise its eval env keeps the env's defaults), and --eval-env-kwargs in their place: evaluate on
            # the env the team trains on, with --eval-env-kwargs on top.
            self.eval_env_kwargs = {**hyperparams["env_kwargs"], **(self._eval_env_kwargs_args or {})}
            if self._eval_env_kwargs_args and self.verbose > 0:
                print(f"eval_env_kwargs (env_kwargs with --eval-env-kwargs on top): {self.eval_env_kwargs}")
        return hyperparams, saved_hyperparams

    def _translate_action_noise(self, hyperparams: dict[str, Any]) -> None:
        """rl-zoo's action-noise keys as our ``exploration_noise``, in place: ``noise_type: normal`` with ``noise_std:
        x`` is Gaussian noise of std ``x`` added to the ``[-1, 1]``-scaled actions, which is what SB3's
        ``NormalActionNoise`` is to TD3 and what ``exploration_noise`` is to MADDPG, FacMADDPG, COVDN and COMIX.
        rl_zoo3 would pass an ``action_noise`` instead, which they do not take.

        -params go over the YAML: their noise keys replace the YAML's ``exploration_noise``, their
        ``exploration_noise`` the YAML's noise keys.

        :raises ValueError: naming the key, for a noise the algorithms have no equivalent of (Ornstein-Uhlenbeck), on
            an on-policy algorithm, for ``noise_std`` without ``noise_type`` or not a number >= 0, and next to
            ``exploration_noise`` from the same source
        """
        if "noise_type" not in hyperparams and "noise_std" not in hyperparams:
            return
        where = f"{self.config}, entry {self.env_name.gym_id!r} (or -params)"
        if self.algo not in OFF_POLICY:
            raise ValueError(
                f"{where}: noise_type / noise_std are action noise of off-policy algorithms; {self.algo} has none."
            )
        noise_type, noise_std = hyperparams.pop("noise_type", None), hyperparams.pop("noise_std", None)
        params = self.custom_hyperparams or {}
        noise_from_params = "noise_type" in params or "noise_std" in params
        if "exploration_noise" in hyperparams and noise_from_params == ("exploration_noise" in params):
            raise ValueError(f"{where}: give exploration_noise or noise_type / noise_std, not both.")
        if "exploration_noise" in params:  # -params' exploration_noise over the YAML's noise keys
            return
        if not isinstance(noise_type, str) or noise_type.strip() != "normal":
            raise ValueError(
                f"{where}: noise_type must be 'normal' (Gaussian noise on the scaled actions, {self.algo}'s "
                f"exploration_noise) with noise_std its std, got noise_type={noise_type!r}."
            )
        if isinstance(noise_std, bool) or not isinstance(noise_std, (int, float)) or not 0 <= noise_std < float("inf"):
            raise ValueError(f"{where}: noise_std must be a number >= 0 with noise_type 'normal', got {noise_std!r}.")
        hyperparams["exploration_noise"] = float(noise_std)

    def setup_experiment(self) -> tuple[BaseAlgorithm, dict[str, Any]] | None:
        """rl_zoo3's, with what it refuses (a YAML key, an env argument, a model argument, ``--trial-id``) raised as
        :class:`ZooSetupError`: the command line reports those in one line instead of a traceback."""
        try:
            return super().setup_experiment()
        except (ValueError, TypeError) as error:
            raise ZooSetupError(str(error)) from error

    def load_trial(self, storage: str, study_name: str, trial_id: int | None = None, convert: bool = True) -> dict[str, Any]:
        """rl_zoo3's, with errors that name the flag: a study that does not exist, a trial number out of range."""
        try:
            return super().load_trial(storage, study_name, trial_id, convert)
        except KeyError as error:
            raise ValueError(f"--study-name {study_name!r}: no such study in {redact(storage)} ({error})") from None
        except IndexError:
            import optuna

            n_trials = len(optuna.load_study(storage=self._optuna_storage(storage), study_name=study_name).trials)
            raise ValueError(
                f"--trial-id {trial_id}: study {study_name!r} has {n_trials} trials, numbered 0 to {n_trials - 1}."
            ) from None

    @staticmethod
    def _optuna_storage(storage: str) -> Any:
        import optuna
        import optuna.storages.journal  # (imported by optuna already: named for type checkers)

        if storage.endswith(".log"):  # as rl_zoo3's load_trial
            return optuna.storages.JournalStorage(optuna.storages.journal.JournalFileBackend(storage))
        return storage

    @staticmethod
    def _preprocess_schedules(hyperparams: dict[str, Any]) -> dict[str, Any]:
        hyperparams = ExperimentManager._preprocess_schedules(hyperparams)
        value = hyperparams.get("intrinsic_lr")
        if isinstance(value, str):
            _, initial_value = value.split("_")
            hyperparams["intrinsic_lr"] = SimpleLinearSchedule(float(initial_value))
        elif isinstance(value, (int, float)):
            hyperparams["intrinsic_lr"] = float(value)
        return hyperparams

    def create_envs(self, n_envs: int, eval_env: bool = False, no_log: bool = False) -> VecEnv:
        env_kwargs = self.eval_env_kwargs if eval_env else self.env_kwargs
        num_cpus = min(n_envs, os.cpu_count() or 1) if self.vec_env_class is SubprocVecEnv else 0
        seed = self.seed + (EVAL_SEED_OFFSET if eval_env else 0)
        env: VecEnv = make_ma_vec_env(self.env_name.gym_id, n_envs=n_envs, seed=seed, num_cpus=num_cpus, **env_kwargs)
        if eval_env or no_log:
            env = MultiAgentMonitor(env)
        else:
            env = MultiAgentMonitor(env, os.path.join(self.save_path, MONITOR_FILE))
        if self.vec_env_wrapper is not None:
            env = self.vec_env_wrapper(env)
        return self._maybe_normalize(env, eval_env)

    def _maybe_normalize(self, env: VecEnv, eval_env: bool) -> VecEnv:
        # ``-i <run>/rl_model_<N>_steps.zip`` continues with that checkpoint's statistics (rl_zoo3 would load the
        # run's final ``<run>/<env>/vecnormalize.pkl``).
        stats = checkpoint_vecnormalize_path(self.trained_agent) if self.trained_agent else None
        if stats is None or not os.path.isfile(stats):
            return super()._maybe_normalize(env, eval_env)
        print(f"Loading the checkpoint's VecNormalize stats {stats}")
        env = VecNormalize.load(stats, env)
        if eval_env:
            env.training = False
            env.norm_reward = False
        return env

    def create_callbacks(self) -> None:
        if self.show_progress:
            joint = issubclass(ALGORITHMS.get(self.algo, object), (MAPPO, MultiAgentOffPolicyAlgorithm))
            self.callbacks.append(JointProgressBarCallback() if joint else ProgressBarCallback())
        self.checkpoint_callback: TeamCheckpointCallback | None = None
        if self.save_freq > 0:
            self.save_freq = max(self.save_freq // self.n_envs, 1)  # calls: each is n_envs joint steps
            self.checkpoint_callback = TeamCheckpointCallback(self.save_freq, self.save_path, verbose=1)
            self.callbacks.append(self.checkpoint_callback)
        if self.eval_freq > 0 and not self.optimize_hyperparameters:
            self.eval_freq = max(self.eval_freq // self.n_envs, 1)
            if self.verbose > 0:
                print("Creating test environment")
            self.callbacks.append(
                EvalCallback(
                    self.create_envs(self.n_eval_envs, eval_env=True),
                    callback_on_new_best=SaveBestVecNormalize(
                        [os.path.join(self.save_path, BEST_VECNORMALIZE), os.path.join(self.params_path, "vecnormalize.pkl")]
                    ),
                    best_model_save_path=self.save_path,
                    n_eval_episodes=self.n_eval_episodes,
                    log_path=self.save_path,
                    eval_freq=self.eval_freq,
                    deterministic=self.deterministic_eval,
                )
            )

    def hyperparameters_optimization(self) -> None:
        if self.storage is not None and "://" in self.storage:
            prepare_storage(self.storage)
        super().hyperparameters_optimization()

    def learn(self, model: BaseAlgorithm) -> None:
        """rl_zoo3's ``learn`` (which stops on Ctrl-C, here also on SIGTERM); after an interrupt it also writes a
        checkpoint of the step it stopped at (with ``--save-freq``), so ``--load-last-checkpoint`` finds it."""
        before = len(interrupts.received())
        super().learn(model)
        if len(interrupts.received()) > before and getattr(self, "checkpoint_callback", None) is not None:
            print(f"Interrupted at {model.num_timesteps} steps")
            self.checkpoint_callback.save_now()  # type: ignore[union-attr]

    def save_trained_model(self, model: BaseAlgorithm) -> None:
        """rl_zoo3's ``save_trained_model`` (model, replay buffer, ``vecnormalize.pkl``), each save atomic and not cut
        by SIGINT / SIGTERM, then the learning curve."""
        with interrupts.protected():
            self._save_trained_model(model)

    def _save_trained_model(self, model: BaseAlgorithm) -> None:
        print(f"Saving to {self.save_path}")
        model.save(f"{self.save_path}/{self.env_name}")  # atomic (sb3_ma3po.common.save_util)
        if hasattr(model, "save_replay_buffer") and self.save_replay_buffer:
            print("Saving replay buffer")
            model.save_replay_buffer(os.path.join(self.save_path, "replay_buffer.pkl"))
        if self.normalize:
            vec_normalize = model.get_vec_normalize_env()
            assert vec_normalize is not None
            save_vec_normalize(vec_normalize, os.path.join(self.params_path, "vecnormalize.pkl"))
        from sb3_ma3po.zoo.learning_curve import plot_learning_curve

        monitor_file = os.path.join(self.save_path, MONITOR_FILE)
        lines = [f"Model:          {self.save_path}/{self.env_name}.zip"]
        try:
            png = plot_learning_curve(
                monitor_file, os.path.join(self.save_path, "learning_curve.png"), title=f"{self.algo} on {self.env_name}"
            )
            lines.append(f"Learning curve: {png}")
        except (ImportError, ValueError, FileNotFoundError) as error:
            lines.append(f"Learning curve: not written ({error})")
        lines.append(f"Team episodes:  {monitor_file}")
        if self.tensorboard_log is not None:
            lines.append(f"Tensorboard:    tensorboard --logdir {self.tensorboard_log}")
        print("\n".join(lines))
