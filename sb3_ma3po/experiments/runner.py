"""Multi-seed experiment grids on Ray: algorithms x env ids x seeds, resumable, one results folder.

Each run is one Ray task with one CPU. It trains with the hyperparameters of ``zoo_hyperparams/`` or of its
``conf`` folder (:class:`RunSpec`; read and preprocessed exactly as ``python -m sb3_ma3po.zoo train`` does) and
writes, under ``<results>/<algo>__<env id>__seed<seed>/``:

- ``episodes.csv``: one line per finished team episode: joint env steps so far, wall time so far
  (training only), team return, length;
- ``iterations.csv``: one line per training iteration: joint steps, wall time, the mean team return of the
  latest 100 episodes, MA3PO's intrinsic-reward diagnostics and the PPO family's ``train/`` values (approximate
  KL, clip fraction, entropy loss, action std, value loss, explained variance; NaN where an algorithm has none);
- ``evaluations.csv`` (with ``eval_freq``): every ``eval_freq`` joint steps, the deterministic team return on
  ``eval_episodes`` episodes of fresh env copies (as the final evaluation; rl-baselines3-zoo's and HARL's
  curves are of this kind): joint steps, training wall time, mean, std, episodes. The evaluations' own time is
  not counted in the wall times;
- a checkpoint every ``checkpoint_freq`` joint steps, and when the run is stopped by SIGTERM, Ctrl-C or
  ``ray.cancel``: ``checkpoint-<steps>-<id>/`` holding ``checkpoint.zip`` (+ ``vecnormalize.pkl``), and
  ``checkpoint.json``, which names that folder and holds the counters (joint steps, episodes and iterations
  logged so far). The folder is complete before ``checkpoint.json`` is replaced (one atomic rename): a
  kill at any point leaves the previous checkpoint as it was, or the new one whole. Only the latest is kept;
  with ``keep_checkpoints`` every one stays, as ``checkpoints/rl_model_<steps>_steps.zip`` (+
  ``rl_model_vecnormalize_<steps>_steps.pkl``, SB3's ``CheckpointCallback`` names), e.g. to replay the iterations before a
  collapse;
- ``config.json`` at the start and ``done.json`` at the end (with the final evaluations, deterministic and
  stochastic, and the host, pid and Ray node of the task); :func:`evaluate_run` evaluates a finished run again.
  A run resumed with another budget has ``config.json``'s ``n_timesteps`` set to it and every budget it ran
  with in ``budgets`` (``[300000, 1000000]``: run to 300k, then extended).

A run with ``done.json`` for at least the requested budget is skipped; a run with a checkpoint resumes
from it (the CSV lines written after the checkpoint are dropped and redone), so an interrupted grid
continues where it stopped. An interrupt during a rollout takes effect at the end of the current env
step (after its episodes are logged), so the checkpoint and the CSV files agree to the episode.

Algorithms: those of :mod:`sb3_ma3po.algorithms`: ``ma3po``, ``mappo``, ``ppo`` (IPPO), ``ma3po-unshared`` (MA3PO with
``share_parameters=False``, the thesis' ablation 5.1.1) and the thesis' baselines ``maddpg``,
``facmaddpg``, ``covdn``, ``comix`` (their replay buffer is not checkpointed: a resumed off-policy run
refills it).
"""

from __future__ import annotations

import argparse
import ast
import contextlib
import csv
import io
import json
import os
import shutil
import socket
import tempfile
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, cast

import numpy as np

from sb3_ma3po.algorithms import ALGORITHMS, get_algorithm
from sb3_ma3po.common.save_util import write_atomically
from sb3_ma3po.common.utils import is_integer
from sb3_ma3po.common.vec_env import make_ma_vec_env
from sb3_ma3po.zoo import interrupts

ALGOS = tuple(ALGORITHMS)  # the package's registry, variants included
EPISODE_FIELDS = ("joint_steps", "wall_time", "return", "length")
ITERATION_FIELDS = (
    "joint_steps", "wall_time", "intrinsic_reward_mean", "return_mean_100",
    "intrinsic_reward_share", "proxy_extrinsic_adv_corr", "meta_grad_norm",
    "approx_kl", "clip_fraction", "entropy_loss", "std", "value_loss", "explained_variance", "meta_coef_mean",
    "intrinsic_offset", "intrinsic_advantage_share", "policy_steps", "learning_rate", "grad_norm",
    "grad_clipped_fraction",
)  # fmt: skip
# The logged ``train/`` values the iteration lines carry: MA3PO's diagnostics (NaN for the other algorithms) and the
# PPO family's (NaN for the off-policy ones). Runs begun by an older version keep their file's columns when resumed.
LOGGED = {name: f"train/{name}" for name in ITERATION_FIELDS if name not in ("joint_steps", "wall_time", "return_mean_100")}
EVALUATION_FIELDS = ("joint_steps", "wall_time", "return_mean", "return_std", "episodes")
INTRINSIC_SAMPLES = "intrinsic_samples.npz"
LOG_EVERY = 1000  # joint env steps between two lines of iterations.csv
CHECKPOINT_JSON = "checkpoint.json"
KEPT_CHECKPOINTS = "checkpoints"  # keep_checkpoints: rl_model_<steps>_steps.zip, rl_model_vecnormalize_<steps>_steps.pkl
KEPT_MODEL = "rl_model_{}_steps.zip"  # SB3's CheckpointCallback name (its statistics: _kept_files)
CHECKPOINT_PREFIX = "checkpoint-"  # checkpoint-<joint steps>-<unique>/: checkpoint.zip, vecnormalize.pkl


def parse_env_spec(spec: str) -> tuple[str, dict[str, Any]]:
    """``"MaMuJoCo-Hopper-3x1:reward_delay=20,observe_state=True"`` → the env id and the env keyword arguments
    (values read as Python literals where they are ones, ``true`` / ``false`` in any case as booleans, else kept
    as strings), for grids over env variants."""
    env_id, _, options = spec.partition(":")
    kwargs: dict[str, Any] = {}
    for option in filter(None, options.split(",")):
        key, sep, value = option.partition("=")
        if not sep or not key:
            raise ValueError(f"Env spec {spec!r}: options are key=value, separated by commas; got {option!r}.")
        if value.lower() in ("true", "false"):  # a command line's false would otherwise be the string, which is true
            kwargs[key] = value.lower() == "true"
            continue
        try:
            kwargs[key] = ast.literal_eval(value)
        except (ValueError, SyntaxError):
            kwargs[key] = value
    return env_id, kwargs


def canonical_env_spec(spec: str) -> str:
    """One spelling per env variant: options sorted by key, values as Python writes them (``observe_state=true``
    and ``observe_state=True`` are one run folder, one curve, one row). An id without options is itself."""
    env_id, kwargs = parse_env_spec(spec)
    if not kwargs:
        return env_id
    parts = []
    for key in sorted(kwargs):
        value = kwargs[key]
        text = value if isinstance(value, str) else repr(value)
        if parse_env_spec(f"{env_id}:{key}={text}")[1][key] != value:  # a string that reads as another literal
            text = repr(value)
        parts.append(f"{key}={text}")
    return f"{env_id}:{','.join(parts)}"


@dataclass
class RunSpec:
    """One training run of the grid.

    :param algo: a name of the registry (:mod:`sb3_ma3po.algorithms`), variants included
    :param env_id: an env id, optionally with env keyword arguments: ``ID:key=value,...`` (:func:`parse_env_spec`)
    :param seed: the run's seed
    :param n_timesteps: joint env steps (``None``: the YAML's budget)
    :param checkpoint_freq: joint env steps between checkpoints
    :param keep_checkpoints: keep every checkpoint in ``checkpoints/`` (hard links to the checkpoint's files, so
        no second copy is written), not only the latest
    :param overrides: hyperparameters that replace the YAML's for this run
    :param eval_episodes: evaluation episodes at the end, deterministic and stochastic (0: none)
    :param eval_freq: joint env steps between two deterministic evaluations during training (0: none), of
        ``eval_episodes`` episodes each (at least 1), written to ``evaluations.csv``
    :param conf: the folder of ``<algo>.yml`` files the run reads its hyperparameters from (``None``:
        ``zoo_hyperparams/``); a folder inside ``zoo_hyperparams/`` is written relative to it (``"thesis"``,
        ``"harl"``), so that the run's ``config.json`` names it on any machine (:func:`conf_name`)
    """

    algo: str
    env_id: str
    seed: int
    n_timesteps: int | None = None
    checkpoint_freq: int = 50_000
    keep_checkpoints: bool = False
    overrides: dict[str, Any] = field(default_factory=dict)
    eval_episodes: int = 10
    eval_freq: int = 0
    conf: str | None = None

    def __post_init__(self) -> None:
        if self.eval_freq < 0 or (self.eval_freq > 0 and self.eval_episodes < 1):
            raise ValueError(
                f"eval_freq must be >= 0 (0: no evaluations during training), and with eval_freq > 0 eval_episodes "
                f">= 1; got eval_freq={self.eval_freq}, eval_episodes={self.eval_episodes}"
            )

    @property
    def name(self) -> str:
        return f"{self.algo}__{self.env_id}__seed{self.seed}"

    @property
    def zoo_algo(self) -> str:
        """The zoo algorithm and YAML the run uses."""
        return get_algorithm(self.algo).zoo_name

    @property
    def config(self) -> Path:
        """The YAML file the run reads its hyperparameters from."""
        return conf_folder(self.conf) / f"{self.zoo_algo}.yml"


def conf_folder(conf: str | None) -> Path:
    """The folder ``conf`` names (:class:`RunSpec`'s ``conf``): ``zoo_hyperparams/`` for ``None``, a relative name
    inside it, or an absolute path."""
    from sb3_ma3po.zoo import hyperparams_folder

    return hyperparams_folder() if conf is None else hyperparams_folder() / conf


def conf_name(folder: str | Path | None) -> str | None:
    """:class:`RunSpec`'s ``conf`` for a folder given on the command line: ``None`` for ``zoo_hyperparams/`` itself,
    the path relative to it for a folder inside it (``zoo_hyperparams/thesis`` → ``"thesis"``), else the absolute
    path."""
    from sb3_ma3po.zoo import hyperparams_folder

    if folder is None:
        return None
    path, home = Path(folder).resolve(), hyperparams_folder().resolve()
    if path == home:
        return None
    return str(path.relative_to(home)) if path.is_relative_to(home) else str(path)


def _read_json(path: Path) -> dict[str, Any] | None:
    return json.loads(path.read_text()) if path.is_file() else None


def _write_json(path: Path, data: dict[str, Any]) -> None:
    """Atomically (and durably: fsync before the rename)."""
    write_atomically(path, json.dumps(data, indent=1, default=str).encode())


def _record_budget(folder: Path, n_timesteps: int) -> None:
    """``config.json`` of a resumed run says the budget it now runs to (and the earlier ones, in ``budgets``)."""
    config = _read_json(folder / "config.json")
    if config is None or config.get("n_timesteps") == n_timesteps:
        return
    budgets = config.get("budgets") or [config.get("n_timesteps")]
    _write_json(folder / "config.json", {**config, "n_timesteps": n_timesteps, "budgets": [*budgets, n_timesteps]})


@dataclass
class Checkpoint:
    """The committed checkpoint of a run: ``state`` (``checkpoint.json``), the model and its statistics."""

    state: dict[str, Any]
    model: Path
    vecnormalize: Path | None


def read_checkpoint(folder: Path) -> Checkpoint | None:
    """The checkpoint ``checkpoint.json`` names, or None. (Runs of older versions kept the files in the run folder.)"""
    state = _read_json(folder / CHECKPOINT_JSON)
    if state is None:
        return None
    files = folder / state["files"] if "files" in state else folder
    model = files / "checkpoint.zip"
    if not model.is_file():
        if "files" in state:
            raise FileNotFoundError(f"{folder / CHECKPOINT_JSON} names {model}, which does not exist")
        return None
    vecnormalize = files / "vecnormalize.pkl"
    return Checkpoint(state, model, vecnormalize if vecnormalize.is_file() else None)


def _remove_stale_checkpoints(folder: Path) -> None:
    """Checkpoint folders ``checkpoint.json`` does not name: older ones, or one a kill left half-written."""
    state = _read_json(folder / CHECKPOINT_JSON) or {}
    for path in folder.glob(f"{CHECKPOINT_PREFIX}*"):
        if path.is_dir() and path.name != state.get("files"):
            shutil.rmtree(path, ignore_errors=True)
    if "files" in state:  # an older version's files, superseded
        for name in ("checkpoint.zip", "vecnormalize.pkl"):
            (folder / name).unlink(missing_ok=True)
    for path in folder.glob(f".{CHECKPOINT_JSON}.*.tmp"):  # a commit a kill cut short (write_atomically's temp file)
        path.unlink(missing_ok=True)


def _fsync(path: Path) -> None:
    if path.is_file():
        with open(path, "rb") as file:
            os.fsync(file.fileno())


def is_finished(folder: Path, spec: RunSpec) -> bool:
    done = _read_json(folder / "done.json")
    return done is not None and (spec.n_timesteps is None or done["joint_steps"] >= spec.n_timesteps)


class OtherRunError(ValueError):
    """A run folder holds a run of other hyperparameters than the grid asks for."""


class UnknownHyperparameterError(ValueError):
    """An override (``-params``) that an algorithm of the grid does not take."""


class HyperparameterFileError(ValueError):
    """A grid's YAML file (``--conf``) that is missing or lacks an entry of the grid's env ids."""


def check_same_run(folder: Path, spec: RunSpec) -> None:
    """Refuse a run folder that holds a run of other hyperparameters (``config.json``'s ``overrides``): resuming it
    would continue the old model under the new name, and a finished one would be skipped as if it were this one.
    The budget may differ (a longer ``n_timesteps`` resumes a finished run), as may checkpoint and evaluation
    frequencies.

    :raises OtherRunError: naming the folder, what it holds and what ``spec`` asks for
    """
    config = _read_json(folder / "config.json") or {}
    if _other_overrides(config, spec):
        raise OtherRunError(
            f"{folder} holds a run with the overrides (-params) {config['overrides']}, but this grid asks for "
            f"{_recorded(spec.overrides)}: give the grid another --results folder, or rerun with the run's own -params "
            "to resume it."
        )
    if _other_conf(config, spec):
        raise OtherRunError(
            f"{folder} holds a run with the hyperparameters of {conf_folder(config.get('conf'))}, but this grid asks "
            f"for those of {conf_folder(spec.conf)} (--conf): give the grid another --results folder, or rerun with "
            "the run's own --conf to resume it."
        )


def check_same_hyperparameters(folder: Path, config: dict[str, Any], saved_hyperparams: dict[str, Any]) -> None:
    """Refuse to resume a run whose YAML entry (``--conf``'s file, as it reads now) gives other hyperparameters than
    the run started with (``config.json``'s ``hyperparams``): the model would keep its own values while the env was
    rebuilt from the new ones. The budget (``n_timesteps``) may differ.

    :raises OtherRunError: naming the folder and the keys that differ
    """
    changed = changed_hyperparameters(config, saved_hyperparams)
    if changed:
        raise OtherRunError(
            f"{folder} holds a run started with other hyperparameters than its YAML entry gives now: "
            + "; ".join(f"{key}: {then} then, {now} now" for key, (then, now) in changed.items())
            + ". Restore the YAML to resume it, or give the grid another --results folder."
        )


def changed_hyperparameters(config: dict[str, Any], saved_hyperparams: dict[str, Any]) -> dict[str, tuple[Any, Any]]:
    """The hyperparameters whose value differs between those a run started with (``config.json``'s ``hyperparams``;
    none recorded by older versions: nothing differs) and ``saved_hyperparams`` (its YAML entry as it reads now),
    the budget (``n_timesteps``) aside.

    :param config: the run's ``config.json``
    :param saved_hyperparams: the raw hyperparameters the zoo's manager reads now
    :return: ``{key: (value then, value now)}`` by key, ``"(unset)"`` for a value one side lacks
    """
    if "hyperparams" not in config:
        return {}
    before = {key: value for key, value in (config["hyperparams"] or {}).items() if key != "n_timesteps"}
    now = {key: str(value) for key, value in saved_hyperparams.items() if key != "n_timesteps"}
    return {
        key: (before.get(key, "(unset)"), now.get(key, "(unset)"))
        for key in sorted(before.keys() | now.keys())
        if before.get(key) != now.get(key)
    }


def _recorded(overrides: dict[str, Any]) -> Any:
    """``overrides`` as ``config.json`` records them (classes as strings, tuples as lists)."""
    return json.loads(json.dumps(overrides, default=str))


def _other_overrides(config: dict[str, Any], spec: RunSpec) -> bool:
    """Whether a run folder's ``config.json`` (older versions may lack ``overrides``) records other overrides."""
    return "overrides" in config and config["overrides"] != _recorded(spec.overrides)


def _other_conf(config: dict[str, Any], spec: RunSpec) -> bool:
    """Whether a run folder's ``config.json`` records another ``conf`` folder (one without ``conf``, of an older
    version, read ``zoo_hyperparams/``)."""
    return bool(config) and config.get("conf") != spec.conf


def _truncate_csv(path: Path, n_rows: int) -> None:
    """Keep the header and the first ``n_rows`` lines (what existed at the checkpoint); atomically."""
    if not path.is_file():
        return
    with open(path) as file:
        lines = file.readlines()
    if len(lines) < n_rows + 1:
        raise ValueError(f"{path} has {len(lines) - 1} rows, fewer than the checkpoint's {n_rows}: it cannot be resumed")
    if len(lines) > n_rows + 1:
        write_atomically(path, "".join(lines[: n_rows + 1]).encode())


class _Recorder:
    """Appends episodes and iterations to the run's CSV files and checkpoints the model."""

    def __init__(
        self,
        folder: Path,
        n_agents: int,
        rows_count: bool,
        state: dict[str, Any] | None,
        evaluations: bool = False,
        keep_checkpoints: bool = False,
    ):
        self.folder = folder
        self.keep_checkpoints = keep_checkpoints
        self.n_agents = n_agents
        self.rows_count = rows_count  # IPPO's num_timesteps counts agent rows
        self.wall_offset = state["wall_time"] if state else 0.0
        self.n_episodes = state["n_episodes"] if state else 0
        self.n_iterations = state["n_iterations"] if state else 0
        self.n_evaluations = state.get("n_evaluations", 0) if state else 0
        self.recent: list[float] = list(state["recent_returns"]) if state else []
        self.iteration_fields: tuple[str, ...] = ITERATION_FIELDS
        counts = {"episodes.csv": self.n_episodes, "iterations.csv": self.n_iterations, "evaluations.csv": self.n_evaluations}
        files = [("episodes.csv", EPISODE_FIELDS), ("iterations.csv", ITERATION_FIELDS)]
        if evaluations or (folder / "evaluations.csv").is_file():  # a run with eval_freq (or resumed from one)
            files.append(("evaluations.csv", EVALUATION_FIELDS))
        for name, fields in files:
            path = folder / name
            if state is None or not path.is_file():
                with open(path, "w", newline="") as file:
                    csv.writer(file).writerow(fields)
            else:
                _truncate_csv(path, counts[name])
                if name == "iterations.csv":  # an older version's file may have fewer columns: keep writing those
                    with open(path, newline="") as file:
                        header = next(csv.reader(file), None)
                    self.iteration_fields = tuple(header) if header else ITERATION_FIELDS
        rows = []
        if (folder / "evaluations.csv").is_file():  # where the last evaluation kept was made
            with open(folder / "evaluations.csv", newline="") as file:
                rows = list(csv.DictReader(file))
        self.last_eval_steps = int(rows[-1]["joint_steps"]) if rows else 0
        self.start = time.perf_counter()

    def joint_steps(self, model: Any) -> int:
        return model.num_timesteps // self.n_agents if self.rows_count else model.num_timesteps

    def wall_time(self) -> float:
        return self.wall_offset + time.perf_counter() - self.start

    def episodes(self, model: Any, infos: list[dict]) -> None:
        rows = [info["episode"] for info in infos if "episode" in info]
        if not rows:
            return
        steps, wall = self.joint_steps(model), self.wall_time()
        with interrupts.protected():  # the rows and the counter together
            with open(self.folder / "episodes.csv", "a", newline="") as file:
                writer = csv.writer(file)
                for episode in rows:
                    writer.writerow([steps, f"{wall:.3f}", f"{episode['r']:.6g}", episode["l"]])
                    self.recent = [*self.recent[-99:], float(episode["r"])]
            self.n_episodes += len(rows)

    def note_updates(self, model: Any) -> None:
        """Remember the model's count of gradient updates (SB3's ``_n_updates``) as the one the last row logged."""
        self.logged_updates = getattr(model, "_n_updates", None)

    def trained_since_last_row(self, model: Any) -> bool:
        """Whether a training phase ended since the last iterations row (at an interrupt during a rollout, the
        logger still holds the phase that row logged: a row then would repeat it as a phase of its own)."""
        return getattr(model, "_n_updates", None) != self.logged_updates

    def iteration(self, model: Any) -> None:
        self.note_updates(model)
        logged = {name: model.logger.name_to_value.get(key, float("nan")) for name, key in LOGGED.items()}
        values = {
            "joint_steps": self.joint_steps(model),
            "wall_time": f"{self.wall_time():.3f}",
            "return_mean_100": f"{np.mean(self.recent) if self.recent else float('nan'):.6g}",
            **{name: f"{value:.6g}" for name, value in logged.items()},
        }
        with interrupts.protected():
            with open(self.folder / "iterations.csv", "a", newline="") as file:
                csv.writer(file).writerow([values.get(name, "nan") for name in self.iteration_fields])
            self.n_iterations += 1

    def evaluation(self, model: Any, evaluate: Any) -> None:
        """Evaluate now (``evaluate(model)``: :func:`final_evaluation`'s deterministic part) and append the line;
        the evaluation's own time is kept out of the training wall time."""
        start = time.perf_counter()
        result = evaluate(model)
        self.wall_offset -= time.perf_counter() - start
        values = [self.joint_steps(model), f"{self.wall_time():.3f}", f"{result['eval_return_mean']:.6g}",
                  f"{result['eval_return_std']:.6g}", result["eval_episodes"]]  # fmt: skip
        with interrupts.protected():
            with open(self.folder / "evaluations.csv", "a", newline="") as file:
                csv.writer(file).writerow(values)
            self.n_evaluations += 1
            self.last_eval_steps = values[0]

    def evaluation_due(self, model: Any, eval_freq: int) -> bool:
        """Whether a multiple of ``eval_freq`` joint steps was passed since the last evaluation."""
        return eval_freq > 0 and self.joint_steps(model) // eval_freq > self.last_eval_steps // eval_freq

    def intrinsic_samples(self, model: Any) -> None:
        """What ``η`` learned, for the plots: the last rollout's states, team rewards and the final ``r_in``."""
        from sb3_ma3po.ma3po import MA3PO

        if not isinstance(model, MA3PO) or not model.rollout_buffer.full:
            return
        import io

        import torch as th

        buffer = model.rollout_buffer
        with th.no_grad():
            intrinsic = model.intrinsic_rewards(th.as_tensor(buffer.observations), th.as_tensor(buffer.actions))
        n = buffer.buffer_size * buffer.n_envs
        content = io.BytesIO()
        np.savez_compressed(
            content,
            states=buffer.states.reshape(n, -1),
            team_rewards=buffer.rewards.reshape(n),
            intrinsic_rewards=intrinsic.numpy().reshape(n, -1),
            intrinsic_weight=np.float32(buffer.intrinsic_weight),
        )
        write_atomically(self.folder / INTRINSIC_SAMPLES, content.getvalue())

    def checkpoint(self, model: Any) -> None:
        """Write a new checkpoint folder, then commit it by replacing ``checkpoint.json`` (one rename)."""
        with interrupts.protected():
            steps = self.joint_steps(model)
            for name in ("episodes.csv", "iterations.csv", "evaluations.csv"):  # the rows the checkpoint counts, on disk
                _fsync(self.folder / name)
            files = Path(tempfile.mkdtemp(prefix=f"{CHECKPOINT_PREFIX}{steps}-", dir=self.folder))
            umask = os.umask(0)
            os.umask(umask)
            os.chmod(files, 0o777 & ~umask)  # as os.mkdir would (mkdtemp gives 0700)
            model.save(files / "checkpoint.zip")
            vec_normalize = model.get_vec_normalize_env()
            if vec_normalize is not None:
                vec_normalize.save(str(files / "vecnormalize.pkl"))  # in a folder nothing reads until the commit
                _fsync(files / "vecnormalize.pkl")
            _fsync(files / "checkpoint.zip")
            _write_json(
                self.folder / CHECKPOINT_JSON,
                {
                    "joint_steps": steps,
                    "wall_time": self.wall_time(),
                    "n_episodes": self.n_episodes,
                    "n_iterations": self.n_iterations,
                    "n_evaluations": self.n_evaluations,
                    "recent_returns": self.recent,
                    "files": files.name,
                },
            )
            _remove_stale_checkpoints(self.folder)
            if self.keep_checkpoints:
                _keep(files, self.folder / KEPT_CHECKPOINTS, steps)


def _kept_files(kept: Path, steps: int) -> tuple[Path, Path]:
    """A kept checkpoint's model and statistics: SB3's ``CheckpointCallback`` names, the statistics' as the zoo's
    ``-i`` finds them (:func:`~sb3_ma3po.zoo.checkpoint_vecnormalize_path`)."""
    from sb3_ma3po.zoo import checkpoint_vecnormalize_path

    model = kept / KEPT_MODEL.format(steps)
    stats = checkpoint_vecnormalize_path(str(model))
    assert stats is not None  # a model named as CheckpointCallback names them has one
    return model, Path(stats)


def _keep(files: Path, kept: Path, steps: int) -> None:
    """Hard-link a committed checkpoint's files into ``kept`` under SB3's ``CheckpointCallback`` names, each
    replacing atomically what a run resumed from an earlier checkpoint left under that name."""
    kept.mkdir(exist_ok=True)
    model, stats = _kept_files(kept, steps)
    for source, target in ((files / "checkpoint.zip", model), (files / "vecnormalize.pkl", stats)):
        if source.is_file():
            temporary = kept / f".{target.name}.{os.getpid()}.tmp"
            temporary.unlink(missing_ok=True)
            try:
                os.link(source, temporary)
            except OSError:  # a filesystem without hard links
                shutil.copyfile(source, temporary)
            os.replace(temporary, target)


def _callback(recorder: _Recorder, checkpoint_freq: int, eval_freq: int = 0, evaluate: Any = None) -> Any:
    from stable_baselines3.common.callbacks import BaseCallback

    class RecorderCallback(BaseCallback):
        """Logs episodes and iterations, checkpoints; during a rollout SIGINT / SIGTERM wait for the end of the env
        step (an interrupt between ``env.step`` and this callback would count steps whose episodes are not logged)."""

        # set by _on_training_start
        _start: int
        _last_log: int
        _last_checkpoint: int

        def _on_step(self) -> bool:
            recorder.episodes(self.model, self.locals["infos"])
            interrupts.release()  # raises a signal that came during this step
            interrupts.hold()
            return True

        def _on_rollout_start(self) -> None:
            # The previous iteration's train() is done: log it (at most every LOG_EVERY joint steps: off-policy
            # iterations can be a single env step), evaluate when due (every eval_freq joint steps; also one a
            # resumed run's checkpoint came before), then checkpoint when due (every checkpoint_freq joint steps).
            steps = recorder.joint_steps(self.model)
            trained = self.model.num_timesteps != self._start
            if trained and steps - self._last_log >= LOG_EVERY:
                self._last_log = steps
                recorder.iteration(self.model)
            if recorder.evaluation_due(self.model, eval_freq):
                recorder.evaluation(self.model, evaluate)
            if trained and steps // checkpoint_freq > self._last_checkpoint // checkpoint_freq:
                recorder.checkpoint(self.model)
                self._last_checkpoint = steps
            interrupts.hold()

        def _on_rollout_end(self) -> None:
            interrupts.release()

        def _on_training_start(self) -> None:
            self._start = self.model.num_timesteps
            self._last_checkpoint = self._last_log = recorder.joint_steps(self.model)

    return RecorderCallback()


def _read_hyperparameters(spec: RunSpec, folder: Path) -> tuple[Any, dict[str, Any], dict[str, Any]]:
    """The zoo's experiment manager of ``spec`` (its YAML, the spec's overrides and env kwargs on top) and the
    hyperparameters it reads, raw and as ``config.json`` records them (nothing preprocessed, no env built)."""
    from sb3_ma3po.zoo import MultiAgentExperimentManager, register

    register()
    env_id, env_kwargs = parse_env_spec(spec.env_id)
    manager = MultiAgentExperimentManager(
        argparse.Namespace(env_kwargs=None),
        spec.zoo_algo,
        env_id,
        str(folder / "zoo"),
        n_timesteps=spec.n_timesteps or 0,
        hyperparams=dict(spec.overrides),
        eval_freq=-1,
        seed=spec.seed,
        verbose=0,
        config=str(spec.config),
        env_kwargs=env_kwargs or None,  # the spec's, on top of the YAML's (and -params') key by key: the manager merges
    )
    raw_hyperparams, saved_hyperparams = manager.read_hyperparameters()
    return manager, raw_hyperparams, saved_hyperparams


def _manager(spec: RunSpec, folder: Path) -> tuple[Any, dict[str, Any], dict[str, Any]]:
    """:func:`_read_hyperparameters`'s manager, the preprocessed hyperparameters the model is made with, and the raw
    ones ``config.json`` records."""
    manager, raw_hyperparams, saved_hyperparams = _read_hyperparameters(spec, folder)
    hyperparams, manager.env_wrapper, _, manager.vec_env_wrapper = manager._preprocess_hyperparams(raw_hyperparams)
    hyperparams.update(get_algorithm(spec.algo).overrides)  # what a variant fixes
    return manager, hyperparams, saved_hyperparams


RUN_LOCK = ".run.lock"


@contextlib.contextmanager
def run_lock(folder: Path, timeout: float = 300.0) -> Any:
    """Hold the run folder's lock (an exclusive ``flock`` on ``folder/.run.lock``) for the block, waiting up to
    ``timeout`` seconds for another process to release it.

    Two processes must not train into one folder. That happens when a runner is killed with ``kill -9``: its Ray
    task goes on training and checkpointing for the seconds Ray takes to notice, and a rerun started meanwhile would
    resume the same run beside it. The lock makes the rerun's task wait for the orphan's end, then resume from the
    checkpoint it left. The kernel releases the lock when its holder dies, however it dies. (Across machines the
    lock holds only on filesystems whose ``flock`` does: local ones, NFSv4.)
    """
    import fcntl

    with open(folder / RUN_LOCK, "a") as handle:
        deadline = time.monotonic() + timeout
        while True:
            try:
                fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
                break
            except BlockingIOError:
                if time.monotonic() > deadline:
                    raise RuntimeError(
                        f"The run folder {folder} is in use by another process (it holds {RUN_LOCK}) after waiting "
                        f"{timeout:g} s: is another grid training this run?"
                    ) from None
                time.sleep(0.2)
        try:
            yield
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)


def train_run(spec: RunSpec, results: str) -> dict[str, Any]:
    """Train (or resume, or skip) one run, holding its folder's lock (:func:`run_lock`); returns its ``done.json``
    content and how it went."""
    folder = Path(results) / spec.name
    folder.mkdir(parents=True, exist_ok=True)
    with run_lock(folder):
        return _train_run(spec, folder)


def _train_run(spec: RunSpec, folder: Path) -> dict[str, Any]:
    import torch as th
    from stable_baselines3.common.vec_env import VecNormalize

    from sb3_ma3po.common.vec_env import find_ma_vec_env
    from sb3_ma3po.ippo import IPPO

    th.set_num_threads(1)  # one CPU per run
    check_same_run(folder, spec)
    if is_finished(folder, spec):
        return {**_read_json(folder / "done.json"), "status": "skipped"}  # type: ignore[dict-item]

    manager, hyperparams, saved_hyperparams = _manager(spec, folder)
    recorded = _read_json(folder / "config.json")
    if recorded is not None:
        check_same_hyperparameters(folder, recorded, saved_hyperparams)
    n_timesteps = manager.n_timesteps
    if spec.n_timesteps is None and recorded is not None:
        # no budget asked for: the run's own (as is_finished and --status read it), not the YAML's as it is now
        n_timesteps = manager.n_timesteps = int(recorded["n_timesteps"])
    cls = get_algorithm(spec.algo).cls
    previous = _read_json(folder / "done.json")
    if previous is not None:  # finished at a smaller budget and trained on now: no longer this run's end
        os.replace(folder / "done.json", folder / f"done_{previous['joint_steps']}.json")

    checkpoint = read_checkpoint(folder)
    _remove_stale_checkpoints(folder)  # e.g. a folder a kill left half-written
    state = checkpoint.state if checkpoint else None
    env = manager.create_envs(manager.n_envs, no_log=True)
    if checkpoint is not None:
        if isinstance(env, VecNormalize) and checkpoint.vecnormalize is not None:
            env = VecNormalize.load(str(checkpoint.vecnormalize), env.venv)
        model = cls.load(checkpoint.model, env=env, device="cpu")
        _record_budget(folder, n_timesteps)
    else:
        # the model first: a value its constructor refuses (-params gamma:2) leaves no config.json behind, which
        # would hold the folder for those -params and refuse the corrected ones
        model = cls(env=env, seed=spec.seed, device="cpu", verbose=0, **hyperparams)
        _write_json(
            folder / "config.json",
            {
                **asdict(spec),
                "n_timesteps": n_timesteps,
                "hyperparams": {k: str(v) for k, v in saved_hyperparams.items()},
                "env_kwargs": manager.env_kwargs,  # the YAML's, with the env spec's on top
            },
        )
    n_agents = find_ma_vec_env(env).n_agents

    def evaluate(trained: Any) -> dict[str, Any]:  # the evaluations during training: deterministic
        return final_evaluation(trained, manager, spec.eval_episodes, stochastic=False)

    recorder = _Recorder(
        folder,
        n_agents,
        rows_count=isinstance(model, IPPO),
        state=state,
        evaluations=spec.eval_freq > 0,
        keep_checkpoints=spec.keep_checkpoints,
    )
    recorder.note_updates(model)
    done_steps = recorder.joint_steps(model)
    depth = interrupts.holds()
    finished = False
    with interrupts.handle_termination():  # in a Ray worker: instead of Ray's SIGTERM handler, for this task
        try:
            model.learn(
                max(n_timesteps - done_steps, 0),
                callback=_callback(recorder, spec.checkpoint_freq, spec.eval_freq, evaluate),
                reset_num_timesteps=state is None,
            )
            with interrupts.protected():
                recorder.iteration(model)
                if recorder.evaluation_due(model, spec.eval_freq):  # the multiple passed in the last iteration
                    recorder.evaluation(model, evaluate)
                recorder.checkpoint(model)
                recorder.intrinsic_samples(model)
                evaluation = final_evaluation(model, manager, spec.eval_episodes)
                env.close()
                done = {
                    "joint_steps": recorder.joint_steps(model),
                    "wall_time": recorder.wall_time(),
                    "n_episodes": recorder.n_episodes,
                    "final_return_mean_100": float(np.mean(recorder.recent)) if recorder.recent else None,
                    **evaluation,
                    "resumed_from": state["joint_steps"] if state else None,
                    "host": _host(),
                }
                _write_json(folder / "done.json", done)
                finished = True
        except (KeyboardInterrupt, SystemExit):
            # SIGTERM, Ctrl-C, ray.cancel (or Ray's own SIGTERM handler before ours): keep what was done.
            interrupts.reset_holds(depth)
            if not finished:
                with interrupts.protected():
                    if recorder.trained_since_last_row(model):
                        recorder.iteration(model)
                    recorder.checkpoint(model)
                    env.close()
            raise
        finally:
            interrupts.reset_holds(depth)
    return {**done, "status": "resumed" if state else "trained"}


def final_evaluation(model: Any, manager: Any, n_episodes: int, stochastic: bool = True) -> dict[str, Any]:
    """The trained team's return on ``n_episodes`` episodes of fresh env copies (seeded away from training),
    with the training's observation normalisation frozen, once with the deterministic (mean) actions — what
    rl-baselines3-zoo's benchmark reports, ``eval_return_*`` — and once with actions sampled from the policy,
    as in training (``eval_stochastic_return_*``), on env copies seeded alike. Both next to the training
    episodes' return (the thesis' measure). ``stochastic=False``: the deterministic one only (the evaluations
    during training, ``eval_freq``)."""
    if n_episodes <= 0:
        return {}
    import torch as th
    from stable_baselines3.common.vec_env import sync_envs_normalization

    from sb3_ma3po.common.evaluation import evaluate_policy

    result: dict[str, Any] = {}
    for prefix, deterministic in (("eval", True), ("eval_stochastic", False))[: 2 if stochastic else 1]:
        eval_env = manager.create_envs(min(n_episodes, 5), eval_env=True)
        sync_envs_normalization(model.get_env(), eval_env)
        # the sampled actions from a seed of their own (the run's), so that evaluating again (evaluate_runs.py)
        # gives the same numbers; the global RNG is restored after, as training left it
        with th.random.fork_rng(devices=[]):
            th.manual_seed(manager.seed)
            returns, _ = cast(
                "tuple[list[float], list[int]]",  # what return_episode_rewards=True returns
                evaluate_policy(
                    model, eval_env, n_eval_episodes=n_episodes, deterministic=deterministic, return_episode_rewards=True
                ),
            )
        eval_env.close()
        result[f"{prefix}_return_mean"] = float(np.mean(returns))
        result[f"{prefix}_return_std"] = float(np.std(returns))
        result["eval_episodes"] = len(returns)
    return result


def evaluate_run(folder: str | Path, n_episodes: int = 10) -> dict[str, Any]:
    """Evaluate a finished run's final model again (:func:`final_evaluation`) and merge the result into its
    ``done.json``; returns the new ``done.json``. For runs an older version evaluated deterministically only.

    The final checkpoint (written when training finished) is the model ``done.json`` reports on; the run's
    ``config.json`` gives the env, hyperparameters and seed, so the eval envs are the ones training made.
    """
    if n_episodes <= 0:
        raise ValueError(f"n_episodes must be >= 1, got {n_episodes}")
    folder = Path(folder)
    model, env, manager, done = load_finished_run(folder)
    done.update(final_evaluation(model, manager, n_episodes))
    env.close()
    _write_json(folder / "done.json", done)
    return done


def load_finished_run(folder: str | Path) -> tuple[Any, Any, Any, dict[str, Any]]:
    """A finished run's final model and the training envs it is loaded on, those the run's ``config.json`` makes
    (the env, the hyperparameters and the seed) with its VecNormalize statistics; then the zoo's experiment manager
    and ``done.json``. A ``ValueError`` if ``folder`` is not a finished run with the checkpoint of that final model."""
    folder = Path(folder)
    done = _read_json(folder / "done.json")
    config = _read_json(folder / "config.json")
    if done is None or config is None:
        raise ValueError(f"folder={str(folder)!r}: expected a finished run's folder, with config.json and done.json")
    checkpoint = read_checkpoint(folder)
    if checkpoint is None or checkpoint.state["joint_steps"] != done["joint_steps"]:
        raise ValueError(f"folder={str(folder)!r}: no checkpoint of the final model done.json reports on")
    model, env, manager = load_run_model(folder, checkpoint.model, checkpoint.vecnormalize)
    return model, env, manager, done


def load_run_model(
    folder: str | Path,
    model_path: str | Path,
    vecnormalize_path: str | Path | None,
    n_envs: int | None = None,
    overrides: dict[str, Any] | None = None,
) -> tuple[Any, Any, Any]:
    """A model of the run in ``folder`` (e.g. one of its kept checkpoints, ``keep_checkpoints``) loaded on the
    training envs the run's ``config.json`` makes (``n_envs`` copies, default the run's), with the statistics of
    ``vecnormalize_path`` and the hyperparameters ``overrides`` (``load``'s own, checked as the constructor checks
    them; a name the algorithm does not take is a ``ValueError``); then the zoo's experiment manager
    (``manager.create_envs(n, eval_env=True)`` makes the run's evaluation envs)."""
    from stable_baselines3.common.vec_env import VecNormalize

    from sb3_ma3po.zoo import accepted_arguments

    folder = Path(folder)
    config = _read_json(folder / "config.json")
    if config is None:
        raise ValueError(f"folder={str(folder)!r}: expected a run's folder, with config.json")
    fields = {key: config[key] for key in RunSpec.__dataclass_fields__ if key in config}
    spec = RunSpec(**fields)
    algorithm = get_algorithm(spec.algo)
    unknown = sorted(set(overrides or {}) - accepted_arguments(algorithm.zoo_name))
    if unknown:
        names = ", ".join(repr(name) for name in unknown)
        raise ValueError(f"overrides: {algorithm.cls.__name__} has no hyperparameter {names}")
    with contextlib.redirect_stdout(io.StringIO()):  # the zoo prints the hyperparameters it reads
        manager, _, _ = _manager(spec, folder)
    env = manager.create_envs(n_envs or manager.n_envs, no_log=True)
    if isinstance(env, VecNormalize) and vecnormalize_path is not None:
        env = VecNormalize.load(str(vecnormalize_path), env.venv)
    return algorithm.cls.load(model_path, env=env, device="cpu", **(overrides or {})), env, manager


def kept_checkpoints(folder: str | Path) -> dict[int, tuple[Path, Path | None]]:
    """The checkpoints ``keep_checkpoints`` kept in a run folder: joint steps → (model, statistics or None)."""
    kept = Path(folder) / KEPT_CHECKPOINTS
    found: dict[int, tuple[Path, Path | None]] = {}
    for model in kept.glob(KEPT_MODEL.format("*")):
        steps = int(model.name.split("_")[2])  # rl_model_<steps>_steps.zip
        _, stats = _kept_files(kept, steps)
        found[steps] = (model, stats if stats.is_file() else None)
    return dict(sorted(found.items()))


def _host() -> dict[str, Any]:
    """Where this run trained: host name, pid and (in a Ray task) the Ray node id."""
    host: dict[str, Any] = {"hostname": socket.gethostname(), "pid": os.getpid(), "ray_node_id": None}
    try:
        import ray

        if ray.is_initialized():
            host["ray_node_id"] = ray.get_runtime_context().get_node_id()
    except ImportError:
        pass
    return host


def run_grid(specs: list[RunSpec], results: str, address: str | None = None, num_cpus: int | None = None) -> dict[str, dict]:
    """Run every spec as a Ray task (one CPU each, spread over the cluster's nodes), skipping finished ones; print
    progress; return the outcomes.

    SIGTERM or Ctrl-C cancels the running tasks, which checkpoint (see :func:`train_run`); once they have, the
    interrupt (:class:`~sb3_ma3po.zoo.interrupts.Interrupted` / ``KeyboardInterrupt``) is raised again.
    """
    import ray

    mismatched = []
    for spec in specs:
        try:
            check_same_run(Path(results) / spec.name, spec)
        except OtherRunError as error:
            mismatched.append(str(error))
    if mismatched:  # before anything runs
        raise OtherRunError("\n".join(mismatched))
    todo = [spec for spec in specs if not is_finished(Path(results) / spec.name, spec)]
    outcomes: dict[str, dict] = {spec.name: {"status": "skipped"} for spec in specs if spec not in todo}
    print(f"{len(specs)} runs: {len(outcomes)} already finished, {len(todo)} to run", flush=True)
    if not todo:
        return outcomes
    started_here = not ray.is_initialized()
    if started_here:
        ray.init(address=address, num_cpus=num_cpus if address is None else None, include_dashboard=False, log_to_driver=False)
    task = ray.remote(num_cpus=1, scheduling_strategy="SPREAD")(train_run)
    pending: dict[Any, RunSpec] = {}
    try:
        with interrupts.handle_termination():  # after ray.init, which sets its own SIGTERM handler (sys.exit)
            pending = {task.remote(spec, os.path.abspath(results)): spec for spec in todo}
            try:
                while pending:
                    ready, _ = ray.wait(list(pending), num_returns=1)
                    spec = pending.pop(ready[0])
                    try:
                        outcomes[spec.name] = ray.get(ready[0])
                    except Exception as error:
                        if _stopped_by_a_signal(error):  # its own process got SIGTERM (a scheduler): checkpointed
                            outcomes[spec.name] = _interrupted_outcome(Path(results) / spec.name)
                        else:
                            outcomes[spec.name] = {"status": "failed", "error": repr(error)}
                    done = len(specs) - len(pending)
                    status = outcomes[spec.name]["status"]
                    print(f"[{done}/{len(specs)}] {spec.name}: {status}", flush=True)
            except KeyboardInterrupt as stop:
                # Ray's waits turn the signal into a plain KeyboardInterrupt: which signal it was, the handler noted.
                received = interrupts.received()
                signum = stop.signum if isinstance(stop, interrupts.Interrupted) else (received[-1] if received else None)
                print(f"Interrupted: stopping {len(pending)} run(s); each writes a checkpoint first", flush=True)
                for ref in pending:
                    ray.cancel(ref)  # a KeyboardInterrupt in the task, which checkpoints (a second signal stops waiting)
                for ref, spec in pending.items():
                    try:
                        outcomes[spec.name] = ray.get(ref)
                    except Exception:
                        outcomes[spec.name] = _interrupted_outcome(Path(results) / spec.name)
                    print(f"{spec.name}: {outcomes[spec.name]['status']}", flush=True)
                if signum is None:
                    raise
                raise interrupts.Interrupted(signum) from None
    finally:
        if started_here:
            ray.shutdown()
    return outcomes


def _stopped_by_a_signal(error: Exception) -> bool:
    """Whether a task's error is its run stopping on SIGTERM / SIGINT / ``ray.cancel`` (it checkpointed first), not a
    failure: Ray wraps the task's ``KeyboardInterrupt`` / ``SystemExit`` (or reports the cancellation)."""
    import ray.exceptions

    cause = getattr(error, "cause", None)
    return isinstance(error, ray.exceptions.TaskCancelledError) or isinstance(
        cause, (KeyboardInterrupt, SystemExit, ray.exceptions.TaskCancelledError)
    )


def _interrupted_outcome(folder: Path) -> dict[str, Any]:
    checkpoint = read_checkpoint(folder)
    return {"status": "interrupted", "joint_steps": checkpoint.state["joint_steps"] if checkpoint else 0}


def run_status(spec: RunSpec, results: str | Path) -> dict[str, Any]:
    """Where a run of the grid stands, from its folder alone (nothing is trained; a run may be training now).

    :return: ``run``, ``status`` (``"finished"``, ``"in progress"``: begun, not finished — running or interrupted —,
        ``"not started"``, or ``"other -params"`` / ``"other --conf"``: a run of other hyperparameters, which the
        grid refuses, or ``"YAML changed"``: begun, not finished, and its YAML entry now gives other hyperparameters
        than it started with, which the grid refuses to resume),
        ``joint_steps`` (of the last logged episode or checkpoint, whichever is later; a finished run's total),
        ``budget`` (joint steps; ``None`` if not started and the YAML's), ``checkpoint`` (joint steps of the last
        checkpoint),
        ``return_mean_100`` (the last 100 logged episodes' mean team return) and ``eval_return_mean`` (the final
        deterministic evaluation, finished runs)
    """
    folder = Path(results) / spec.name
    config = _read_json(folder / "config.json") or {}
    done = _read_json(folder / "done.json")
    checkpoint = _read_json(folder / CHECKPOINT_JSON)
    episodes: list[dict[str, str]] = []
    if (folder / "episodes.csv").is_file():
        with open(folder / "episodes.csv", newline="") as file:
            episodes = [row for row in csv.DictReader(file) if row.get("return")]  # a half-written last line is skipped
    returns = [float(row["return"]) for row in episodes[-100:]]
    finished = is_finished(folder, spec)
    status = "finished" if finished else ("in progress" if config or checkpoint or episodes else "not started")
    if _other_overrides(config, spec):
        status = "other -params"  # the grid would refuse it
    elif _other_conf(config, spec):
        status = "other --conf"
    elif status == "in progress" and "hyperparams" in config and _yaml_changed(spec, folder, config):
        status = "YAML changed"  # the grid would refuse to resume it (check_same_hyperparameters)
    return {
        "run": spec.name,
        "status": status,
        "joint_steps": done["joint_steps"]
        if finished and done
        else max(int(episodes[-1]["joint_steps"]) if episodes else 0, checkpoint["joint_steps"] if checkpoint else 0),
        "budget": spec.n_timesteps or config.get("n_timesteps"),
        "checkpoint": checkpoint["joint_steps"] if checkpoint else None,
        "return_mean_100": float(np.mean(returns)) if returns else None,
        "eval_return_mean": done.get("eval_return_mean") if finished and done else None,
    }


def _yaml_changed(spec: RunSpec, folder: Path, config: dict[str, Any]) -> bool:
    """Whether the hyperparameters of a begun run's YAML entry (``--conf``'s file, as it reads now) differ from those
    it started with; ``False`` where the file or its entry cannot be read (``check_conf`` reports those)."""
    try:
        saved_hyperparams = _read_hyperparameters(spec, folder)[2]
    except (OSError, ValueError, KeyError):
        return False
    return bool(changed_hyperparameters(config, saved_hyperparams))


def status_table(specs: list[RunSpec], results: str | Path) -> str:
    """:func:`run_status` of every run, as a markdown table, and a count of each status."""
    lines = [
        "| run | status | joint steps | budget | last checkpoint | return (last 100 episodes) | deterministic eval |",
        "|---|---|---|---|---|---|---|",
    ]
    counts: dict[str, int] = {}
    for spec in specs:
        row = run_status(spec, results)
        counts[row["status"]] = counts.get(row["status"], 0) + 1
        cells = [row["run"], row["status"], str(row["joint_steps"]), str(row["budget"] or "the YAML's")]
        cells += [
            "-" if row["checkpoint"] is None else str(row["checkpoint"]),
            "-" if row["return_mean_100"] is None else f"{row['return_mean_100']:.2f}",
            "-" if row["eval_return_mean"] is None else f"{row['eval_return_mean']:.2f}",
        ]
        lines.append("| " + " | ".join(cells) + " |")
    order = ("finished", "in progress", "not started", "other -params", "other --conf", "YAML changed")
    summary = ", ".join(f"{counts[name]} {name}" for name in order if name in counts)
    return "\n".join([*lines, "", f"{len(specs)} runs: {summary}"])


def _yaml_entry(config: Path, env_id: str) -> dict[str, Any]:
    """The hyperparameters of ``env_id`` in the YAML file ``config`` (empty if it has none)."""
    from sb3_ma3po.zoo import yaml_entries

    return dict(yaml_entries(config).get(env_id) or {})


def check_conf(specs: list[RunSpec]) -> None:
    """Fail before anything runs where a run's YAML file (its ``conf`` folder's ``<algo>.yml``) is missing or has no
    entry for its env id (the zoo fails on both in every task).

    :raises HyperparameterFileError: naming the folder, the file and the entries it has
    """
    from sb3_ma3po.zoo import yaml_entries

    read: dict[Path, dict[str, Any]] = {}  # each file once, not once per seed
    for spec in specs:
        folder = conf_folder(spec.conf)
        if not folder.is_dir():
            hint = f": pass its folder, {folder.parent}" if folder.is_file() else ""
            raise HyperparameterFileError(f"{folder} is not a folder (of <algo>.yml files){hint}.")
        if not spec.config.is_file():
            raise HyperparameterFileError(
                f"{folder} has no {spec.config.name} (the hyperparameters of {spec.algo}); "
                "--conf takes a folder of <algo>.yml files, as zoo_hyperparams/ and zoo_hyperparams/thesis/ are."
            )
        env_id, _ = parse_env_spec(spec.env_id)
        if spec.config not in read:
            read[spec.config] = yaml_entries(spec.config)
        entries = read[spec.config]
        if env_id not in entries:
            raise HyperparameterFileError(
                f"{spec.config} has no entry {env_id!r} (for {spec.algo}); its entries: {', '.join(map(str, entries))}."
            )


def grid(algos: list[str], env_ids: list[str], seeds: list[int], **kwargs: Any) -> list[RunSpec]:
    from sb3_ma3po.envs.registry import check_env_id
    from sb3_ma3po.zoo import ZOO_KEYS, accepted_arguments

    unknown = sorted(set(algos) - set(ALGOS))
    if unknown:
        raise ValueError(f"Unknown algorithm(s) {unknown}; choose from {list(ALGOS)}.")
    overrides = kwargs.get("overrides") or {}
    for algo in algos if overrides else ():  # a misspelt -params key fails here, not in every task after Ray started
        valid = accepted_arguments(get_algorithm(algo).zoo_name) | ZOO_KEYS
        if set(overrides) - valid:
            raise UnknownHyperparameterError(
                f"-params: unknown hyperparameter(s) {sorted(set(overrides) - valid)} for {algo}; valid: {sorted(valid)}."
            )
    for env_spec in env_ids:
        # a malformed spec, an unknown id or an option the env does not take fails before anything runs (an option
        # failed in every task, leaving their folders); building the env with its options checks the id too
        env_id, env_kwargs = parse_env_spec(env_spec)
        if not env_kwargs:
            check_env_id(env_id)
            continue
        try:
            make_ma_vec_env(env_id, **env_kwargs).close()
        except TypeError as error:
            raise ValueError(f"Env spec {env_spec!r}: {error}") from None
    bad_seeds = [seed for seed in seeds if not is_integer(seed) or seed < 0]
    if bad_seeds:  # gymnasium's refusal came from inside every task, after Ray started
        raise ValueError(f"seeds must be integers >= 0, got {bad_seeds}.")
    specs: dict[str, RunSpec] = {}  # by run folder: a value given twice (--seeds 5 5) is one run, not two tasks on one folder
    for env_id in dict.fromkeys(map(canonical_env_spec, env_ids)):
        for algo in algos:
            for seed in seeds:
                spec = RunSpec(algo, env_id, seed, **kwargs)
                specs.setdefault(spec.name, spec)
    check_conf(list(specs.values()))
    return list(specs.values())
