"""Figures and the summary table of a results folder written by :mod:`sb3_ma3po.experiments.runner`.

As the thesis plots them (Figures 5.1-5.6): the cumulative reward is the running mean of the latest 100
team episodes; curves are the mean over seeds with a 95% confidence band (Student t over seeds), against
sampled joint env steps and against wall time. The table gives the final return (the mean of each seed's
latest 100 episodes): mean and 95% t-interval over seeds, and the interquartile mean (IQM) over seeds with
a bootstrap 95% interval over seeds, as rliable computes them (Agarwal et al. 2021).
"""

from __future__ import annotations

import argparse
import csv
import fnmatch
import io
import json
import re
from collections import defaultdict
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from scipy import stats

from sb3_ma3po.algorithms import ALGORITHMS
from sb3_ma3po.common.save_util import write_atomically
from sb3_ma3po.experiments.runner import canonical_env_spec
from sb3_ma3po.zoo.learning_curve import running_mean

LABELS = {name: entry.label for name, entry in ALGORITHMS.items()}
COLORS = {name: entry.color for name, entry in ALGORITHMS.items()}


class NoRunsError(ValueError):
    """A results folder holds no run with episodes."""


def _read_csv(path: Path) -> dict[str, np.ndarray]:
    """A run's CSV as columns; a last line the runner is still writing (a field missing or empty) is left out, as
    the runner itself does on resume."""
    with open(path) as file:
        rows = list(csv.DictReader(file))
    if rows and any(value in (None, "") for value in rows[-1].values()):
        rows = rows[:-1]
    keys = rows[0].keys() if rows else []
    return {key: np.array([float(row[key]) for row in rows]) for key in keys}


def run_folders(results: str | Path, pattern: str | None = None) -> list[Path]:
    """The folders under ``results`` whose name matches the shell pattern ``pattern`` (all if ``None``), sorted."""
    folders = (p for p in Path(results).iterdir() if p.is_dir())
    return sorted(p for p in folders if pattern is None or fnmatch.fnmatchcase(p.name, pattern))


_SEEDS = re.compile(r"\d+(-\d+)?(,\d+(-\d+)?)*")


def split_seed_selection(spec: str | Path) -> tuple[str, set[int] | None]:
    """A results spec and the seeds it selects: ``"SPEC@0-4"`` or ``"SPEC@0,2,3"`` -> ``(SPEC, {seeds})``
    (ranges inclusive); without a selection, or if the whole spec is a folder, ``(spec, None)``."""
    spec = str(spec)
    head, at, tail = spec.rpartition("@")
    if not at or Path(spec).is_dir() or not _SEEDS.fullmatch(tail):
        return spec, None
    seeds: set[int] = set()
    for part in tail.split(","):
        low, _, high = part.partition("-")
        if int(high or low) < int(low):
            raise ValueError(f"{spec}: the seed range {part} runs backwards")
        seeds.update(range(int(low), int(high or low) + 1))
    return head, seeds


def _parse_spec(spec: str | Path) -> tuple[str, str | None, set[int] | None]:
    """``FOLDER[:ALGO][@SEEDS]`` -> ``(FOLDER, ALGO or None, the selected seeds or None)``."""
    spec, seeds = split_seed_selection(spec)
    folder, colon, algo = spec.rpartition(":")
    if colon and algo and "/" not in algo and "\\" not in algo:
        return folder, algo, seeds
    return spec, None, seeds


def parse_results_spec(spec: str | Path) -> tuple[str, str | None]:
    """A results folder as given on a command line: ``"FOLDER"`` -> ``(FOLDER, None)``, ``"FOLDER:ALGO"`` ->
    ``(FOLDER, ALGO)`` (that algorithm's runs only); a seed selection ``@SEEDS`` at the end
    (:func:`split_seed_selection`) is left out."""
    folder, algo, _ = _parse_spec(spec)
    return folder, algo


def results_spec_error(spec: str | Path) -> str | None:
    """Why a results spec given on a command line cannot be read (a seed range that runs backwards, a folder that
    does not exist), or ``None``."""
    try:
        folder, _ = parse_results_spec(spec)
    except ValueError as error:
        return str(error)
    return None if Path(folder).is_dir() else f"{spec}: {folder} is not a folder"


def _check_seeds_found(spec: str | Path, found: set[int], what: str = "runs") -> None:
    """A :class:`NoRunsError` if a seed ``spec`` selects is not among ``found``."""
    folder, pinned, seeds = _parse_spec(spec)
    if seeds is not None and (missing := seeds - found):
        raise NoRunsError(f"{spec}: no {what} of seed(s) {sorted(missing)} in {folder}" + (f" of {pinned}" if pinned else ""))


def spec_runs(spec: str | Path, pattern: str | None = None) -> list[tuple[Path, dict]]:
    """``(run folder, its config)`` for the runs a results spec (``FOLDER[:ALGO][@SEEDS]``) names, among those
    whose folder name matches ``pattern``: every folder with a ``config.json``, of ``ALGO`` and of the selected
    seeds. A ``FOLDER:ALGO`` without runs of ``ALGO``, or selected seeds it does not have, is a :class:`NoRunsError`."""
    folder, pinned, seeds = _parse_spec(spec)
    configs = [
        (run, json.loads((run / "config.json").read_text()))
        for run in run_folders(folder, pattern)
        if (run / "config.json").is_file()
    ]
    if pinned is not None and not any(config["algo"] == pinned for _, config in configs):
        algos = sorted({config["algo"] for _, config in configs})
        raise NoRunsError(f"no runs of algorithm {pinned!r} in {folder} (it has {algos})")
    runs = [
        (run, config)
        for run, config in configs
        if (pinned is None or config["algo"] == pinned) and (seeds is None or config["seed"] in seeds)
    ]
    _check_seeds_found(spec, {config["seed"] for _, config in runs})
    return runs


def cli_spec_runs(parser: argparse.ArgumentParser, spec: str) -> list[tuple[Path, dict]]:
    """:func:`spec_runs` for a script's ``--results``: a spec that cannot be read or selects no runs is
    ``parser``'s error (it exits)."""
    if error := results_spec_error(spec):
        parser.error(f"--results {error}")
    try:
        return spec_runs(spec)
    except NoRunsError as error:
        parser.error(f"--results: {error}")


def is_kept_data(folder: str | Path) -> bool:
    """Whether ``folder`` is the ``data/`` that ``plot_results.py --keep-data`` wrote next to a figure's
    ``summary.csv`` (another figure's runs, to draw in place rather than copy again)."""
    folder = Path(folder)
    return folder.name == "data" and (folder.parent / "summary.csv").is_file()


class DuplicateRunError(ValueError):
    """The same run (env, algorithm, seed) in two of the folders drawn together: it would count twice."""


def load_results(results: str | Path | Sequence[str | Path], pattern: str | None = None) -> dict[tuple[str, str], list[dict]]:
    """``{(env_id, algo): [run, ...]}`` for every run folder with episodes (finished or not) whose name matches
    ``pattern`` (a shell pattern, e.g. ``"*reward_delay=20*"``; all if ``None``), in one results folder or in
    several drawn together, each ``FOLDER``, ``FOLDER:ALGO`` (:func:`parse_results_spec`) and optionally
    ``@SEEDS`` (some seeds only, :func:`split_seed_selection`). A run (env, algorithm, seed) found in two of them
    is a :class:`DuplicateRunError`; a ``FOLDER:ALGO`` without runs of ``ALGO``, or a selected seed without a run
    with episodes, a :class:`NoRunsError`."""
    specs = [results] if isinstance(results, (str, Path)) else list(results)
    runs: dict[tuple[str, str], list[dict]] = defaultdict(list)
    found_in: dict[tuple[str, str, int], Path] = {}
    for spec in specs:
        results_folder, pinned = parse_results_spec(spec)
        seeds_found: set[int] = set()
        for folder, config in spec_runs(spec, pattern):
            episodes_path = folder / "episodes.csv"
            if not episodes_path.is_file():
                continue
            episodes = _read_csv(episodes_path)
            if len(episodes.get("return", [])) == 0:
                continue
            env_id = canonical_env_spec(config["env_id"])  # `observe_state=true` and `=True`: one variant
            key = (env_id, config["algo"], config["seed"])
            if key in found_in:
                raise DuplicateRunError(
                    f"{config['algo']} on {config['env_id']}, seed {config['seed']}, is in {found_in[key]} and in "
                    f"{folder}: give each run once"
                )
            found_in[key] = folder
            seeds_found.add(config["seed"])
            iterations = _read_csv(folder / "iterations.csv") if (folder / "iterations.csv").is_file() else {}
            evaluations = _read_csv(folder / "evaluations.csv") if (folder / "evaluations.csv").is_file() else {}
            samples_path = folder / "intrinsic_samples.npz"
            intrinsic_samples = dict(np.load(samples_path)) if samples_path.is_file() else None
            done_path = folder / "done.json"
            done = json.loads(done_path.read_text()) if done_path.is_file() else None
            budget = config.get("n_timesteps")
            if done is not None and budget is not None and done["joint_steps"] < budget:
                done = None  # a done.json of an earlier, smaller budget (an older runner left it): not finished
            runs[(env_id, config["algo"])].append(
                {
                    "seed": config["seed"],
                    "folder": str(folder.resolve()),
                    "budget": budget,
                    "episodes": episodes,
                    "iterations": iterations,
                    "evaluations": evaluations,
                    "done": done is not None,
                    "intrinsic_samples": intrinsic_samples,
                    "eval_return_mean": (done or {}).get("eval_return_mean"),
                    "eval_stochastic_return_mean": (done or {}).get("eval_stochastic_return_mean"),
                }
            )
        if pinned is not None and not seeds_found:
            raise NoRunsError(f"no runs of algorithm {pinned!r} with episodes in {results_folder}")
        _check_seeds_found(spec, seeds_found, "runs with episodes")
    for algo_runs in runs.values():
        algo_runs.sort(key=lambda run: run["seed"])
    return dict(runs)


def file_stem(env_spec: str) -> str:
    """A file name for an env spec: ``MaMuJoCo-Hopper-3x1:reward_delay=20`` → ``MaMuJoCo-Hopper-3x1_reward_delay-20``."""
    return env_spec.replace(":", "_").replace("=", "-").replace(",", "_")


def mean_and_ci(values: np.ndarray, axis: int = 0, confidence: float = 0.95) -> tuple[np.ndarray, np.ndarray]:
    """Mean and half-width of the Student-t confidence interval over ``axis`` (NaN half-width for one value: there
    is no interval, not a zero-width one)."""
    n = values.shape[axis]
    mean = values.mean(axis=axis)
    if n < 2:
        return mean, np.full_like(mean, np.nan, dtype=float)
    half = stats.t.ppf(0.5 + confidence / 2, n - 1) * values.std(axis=axis, ddof=1) / np.sqrt(n)
    return mean, half


def _curves(runs: list[dict], x_key: str, n_points: int = 200) -> tuple[np.ndarray, np.ndarray]:
    """Each seed's running-mean curve interpolated on a common grid up to the shortest run."""
    xs = [run["episodes"][x_key] for run in runs]
    ys = [running_mean(run["episodes"]["return"]) for run in runs]
    end = min(x[-1] for x in xs)
    grid = np.linspace(min(x[0] for x in xs), end, n_points)
    return grid, np.stack([np.interp(grid, x, y) for x, y in zip(xs, ys)])


def final_returns(runs: list[dict]) -> np.ndarray:
    """Per seed: the mean team return of its latest 100 episodes."""
    return np.array([run["episodes"]["return"][-100:].mean() for run in runs])


# Bootstrap resamples: with 3-5 seeds the resampling distributions are discrete, with atoms near the 2.5% / 97.5%
# points, and 2,000 draws moved the interval bounds by up to 0.04 (P(A > B)) or 90 (an IQM on Walker2d) from the
# values many draws converge to; 100,000 put them within ~0.005 of the exact (enumerated) bounds.
BOOTSTRAP_REPS = 100_000


def iqm_with_ci(scores: np.ndarray, reps: int = BOOTSTRAP_REPS, seed: int = 0) -> tuple[float, float, float]:
    """Interquartile mean over seeds (the 25% trimmed mean, rliable's ``aggregate_iqm``) and its 95%
    percentile-bootstrap interval over seeds (rliable's stratified bootstrap, for one task; NaN for one seed).
    Computed here: rliable 1.2 imports ``arch``, which breaks with pandas 3. With fewer than 4 seeds the trimmed
    mean trims nothing: the IQM is the mean."""
    point = float(stats.trim_mean(scores, 0.25))
    if len(scores) < 2:
        return point, float("nan"), float("nan")
    rng = np.random.default_rng(seed)
    resampled = scores[rng.integers(0, len(scores), size=(reps, len(scores)))]
    boots = stats.trim_mean(resampled, 0.25, axis=1)
    low, high = np.percentile(boots, [2.5, 97.5])
    return point, float(low), float(high)


# what compare returns
COMPARISON_KEYS = (
    "difference",
    "difference_ci95",
    "welch_p",
    "prob_improvement",
    "prob_improvement_low",
    "prob_improvement_high",
)


def paired_compare(scores_a: np.ndarray, scores_b: np.ndarray) -> dict[str, float]:
    """The paired t-test of A against B seed for seed (``scores_a[i]`` and ``scores_b[i]`` of one seed):
    ``paired_difference`` (the mean of the per-seed differences), ``paired_ci95`` (its 95% t half-width) and
    ``paired_p`` (two-sided). NaN interval and p where every difference is the same (no variance to test)."""
    a, b = np.asarray(scores_a, dtype=float), np.asarray(scores_b, dtype=float)
    if len(a) != len(b) or len(a) < 2:
        raise ValueError(f"paired_compare needs two equally long arrays of at least 2 seeds, got {len(a)} and {len(b)}")
    differences = a - b
    mean, half = mean_and_ci(differences)
    if not differences.std(ddof=1) > 0:
        return {"paired_difference": float(mean), "paired_ci95": float("nan"), "paired_p": float("nan")}
    p_value = stats.ttest_1samp(differences, 0.0).pvalue
    return {"paired_difference": float(mean), "paired_ci95": float(half), "paired_p": float(p_value)}


def compare(scores_a: np.ndarray, scores_b: np.ndarray, reps: int = BOOTSTRAP_REPS, seed: int = 0) -> dict[str, float]:
    """How algorithm A's final returns compare with B's, over seeds (independent runs of each):

    - ``difference``: mean(A) - mean(B), with the 95% Welch interval (``difference_ci95``: its half-width;
      unequal variances, Welch-Satterthwaite degrees of freedom);
    - ``welch_p``: the two-sided p-value of Welch's t-test;
    - ``prob_improvement``: P(A > B), the probability that a run of A ends above a run of B (ties count a
      half; rliable's ``probability_of_improvement`` for one task, the Mann-Whitney U over n·m), with its 95%
      percentile-bootstrap interval (``prob_improvement_low`` / ``_high``; seeds resampled within each
      algorithm).

    The percentile bootstrap cannot leave the range the resamples reach: when every seed of A ended below every
    seed of B, P(A > B) is 0 with the interval [0, 0] (and 1 [1, 1] the other way), which says that every pair of
    runs observed was ordered so, not that the order is certain (with 3 seeds against 10, 30 pairs).

    The difference's interval excluding 0 is a weaker requirement than the two algorithms' own intervals not
    overlapping (which the issue's targets ask for): both are given so neither is mistaken for the other.

    Where a statistic is undefined it is NaN, not a number that looks like a result: every value when a score is
    NaN (a NaN evaluation), the interval and p when every seed of both ended alike (Welch's test has no variance).
    """
    a, b = np.asarray(scores_a, dtype=float), np.asarray(scores_b, dtype=float)
    if len(a) < 2 or len(b) < 2:
        raise ValueError(f"compare needs at least 2 seeds of each algorithm, got {len(a)} and {len(b)}")
    if np.isnan(a).any() or np.isnan(b).any():
        return dict.fromkeys(COMPARISON_KEYS, float("nan"))
    var_a, var_b = a.var(ddof=1) / len(a), b.var(ddof=1) / len(b)
    difference = float(a.mean() - b.mean())
    se = float(np.sqrt(var_a + var_b))
    if se > 0:
        dof = (var_a + var_b) ** 2 / (var_a**2 / (len(a) - 1) + var_b**2 / (len(b) - 1))
        half = float(stats.t.ppf(0.975, dof) * se)
        p_value = float(2 * stats.t.sf(abs(difference) / se, dof))
    else:  # every seed of each algorithm ended alike: no variance to test against
        half, p_value = float("nan"), float("nan")

    def improvement(x: np.ndarray, y: np.ndarray) -> np.ndarray:  # x: (..., n), y: (..., m)
        greater = (x[..., :, None] > y[..., None, :]).mean(axis=(-2, -1))
        ties = (x[..., :, None] == y[..., None, :]).mean(axis=(-2, -1))
        return greater + 0.5 * ties

    rng = np.random.default_rng(seed)
    boots = improvement(a[rng.integers(0, len(a), size=(reps, len(a)))], b[rng.integers(0, len(b), size=(reps, len(b)))])
    low, high = np.percentile(boots, [2.5, 97.5])
    return {
        "difference": difference,
        "difference_ci95": half,
        "welch_p": p_value,
        "prob_improvement": float(improvement(a, b)),
        "prob_improvement_low": float(low),
        "prob_improvement_high": float(high),
    }


BAND = "shaded: 95% t-interval over seeds"


def seed_count(n: int) -> str:
    """``"1 seed"``, ``"3 seeds"``: a legend's count of runs."""
    return f"{n} seed" if n == 1 else f"{n} seeds"


def curve_label(name: str, runs: list[dict], x_key: str) -> str:
    """A legend entry: the name, the seeds, how many are unfinished, and whether the mean curve stops at the
    shortest run (:func:`_curves`) — an unfinished seed, or on wall time the fastest seed."""
    notes = [seed_count(len(runs))]
    unfinished = sum(not run.get("done", True) for run in runs)
    if unfinished:
        notes.append(f"{unfinished} unfinished")
    ends = [run["episodes"][x_key][-1] for run in runs]
    if min(ends) < 0.98 * max(ends):
        notes.append(f"to the shortest run's {min(ends):.4g}{' s' if x_key == 'wall_time' else ''}")
    return f"{name} ({', '.join(notes)})"


def _plot(axes, runs_by_algo: dict[str, list[dict]], x_key: str) -> None:
    for algo, runs in runs_by_algo.items():
        grid, curves = _curves(runs, x_key)
        mean, half = mean_and_ci(curves)
        (line,) = axes.plot(grid, mean, color=COLORS.get(algo), label=curve_label(LABELS.get(algo, algo), runs, x_key))
        axes.fill_between(grid, mean - half, mean + half, color=line.get_color(), alpha=0.2)  # also a cycle colour
    axes.set_xlabel({"joint_steps": "sampled joint env steps", "wall_time": "wall time (s)"}[x_key])
    axes.set_ylabel("cumulative reward (mean of latest 100 episodes)")
    axes.legend(loc="best", fontsize=8, title=BAND, title_fontsize=7)


def _figure(path: Path, title: str, runs_by_algo: dict[str, list[dict]], x_keys: tuple[str, ...]) -> str:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure, axes = plt.subplots(1, len(x_keys), figsize=(6 * len(x_keys), 4), squeeze=False)
    for ax, x_key in zip(axes[0], x_keys):
        _plot(ax, runs_by_algo, x_key)
        ax.set_title(title)
    figure.tight_layout()
    figure.savefig(path, dpi=110)
    plt.close(figure)
    return str(path)


def _eval_figure(path: Path, title: str, runs_by_algo: dict[str, list[dict]]) -> str:
    """The deterministic evaluations during training (``evaluations.csv``): mean over seeds with a 95% band, by
    joint step: every seed's evaluations interpolated at the evaluation steps of its algorithm's seed with the
    fewest, up to the earliest last evaluation (a resume or another ``eval_freq`` shifts a seed's steps)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure, axes = plt.subplots(figsize=(6, 4))
    for algo, runs in runs_by_algo.items():
        fewest = min(runs, key=lambda r: len(r["evaluations"]["joint_steps"]))["evaluations"]["joint_steps"]
        first = max(r["evaluations"]["joint_steps"][0] for r in runs)
        last = min(r["evaluations"]["joint_steps"][-1] for r in runs)
        steps = fewest[(fewest >= first) & (fewest <= last)]
        if len(steps) == 0:
            continue
        values = [np.interp(steps, r["evaluations"]["joint_steps"], r["evaluations"]["return_mean"]) for r in runs]
        mean, half = mean_and_ci(np.stack(values))
        label = f"{LABELS.get(algo, algo)} ({seed_count(len(runs))})"
        (line,) = axes.plot(steps, mean, marker=".", color=COLORS.get(algo), label=label)
        axes.fill_between(steps, mean - half, mean + half, color=line.get_color(), alpha=0.2)
    axes.set_xlabel("sampled joint env steps")
    axes.set_ylabel("deterministic evaluation (team return)")
    axes.set_title(title)
    axes.legend(loc="best", fontsize=8, title=BAND, title_fontsize=7)
    figure.tight_layout()
    figure.savefig(path, dpi=110)
    plt.close(figure)
    return str(path)


INTRINSIC_PANELS = (
    ("intrinsic_reward_mean", "mean intrinsic reward r_in"),
    ("intrinsic_reward_share", "intrinsic share w·std(r_in)/std(r)"),
    ("proxy_extrinsic_adv_corr", "corr(proxy advantage, MAPPO's)"),
    ("intrinsic_advantage_share", "advantage share std(A - A_MAPPO)/std(A_MAPPO)"),  # runs since it is logged
    ("meta_coef_mean", "meta-gradient on a bonus, mean ∂J/∂r_in"),  # runs since meta_gae_lambda only
    ("intrinsic_offset", "learned offset c (intrinsic_offset_lr)"),  # runs that learn it only
)


def _intrinsic_figure(path: Path, title: str, runs: list[dict], color: str | None = None) -> str | None:
    """What the intrinsic reward did over training: its mean, its share of the proxy reward, how far the actors'
    advantage moved from MAPPO's, and (where logged) which way the meta step pushed a bonus (mean over seeds, 95%
    band)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    panels = [  # the quantities some run logged (a column of NaN: not that kind of run)
        (key, label)
        for key, label in INTRINSIC_PANELS
        if any(key in r["iterations"] and np.isfinite(r["iterations"][key]).any() for r in runs)
    ]
    figure, axes = plt.subplots(1, max(len(panels), 1), figsize=(5 * max(len(panels), 1), 3.6), squeeze=False)
    drawn = False
    for ax, (key, label) in zip(axes[0], panels):
        curves = [(r["iterations"]["joint_steps"], r["iterations"][key]) for r in runs if key in r["iterations"]]
        curves = [(x, y) for x, y in curves if len(x) > 1 and np.isfinite(y).any()]
        if not curves:
            continue
        grid = np.linspace(max(x[0] for x, _ in curves), min(x[-1] for x, _ in curves), 100)
        mean, half = mean_and_ci(np.stack([np.interp(grid, x[np.isfinite(y)], y[np.isfinite(y)]) for x, y in curves]))
        ax.plot(grid, mean, color=color or COLORS["ma3po"], label=f"{len(curves)} seeds")
        ax.fill_between(grid, mean - half, mean + half, color=color or COLORS["ma3po"], alpha=0.2)
        ax.set_xlabel("sampled joint env steps")
        ax.set_ylabel(label)
        ax.legend(fontsize=8)
        drawn = True
    if not drawn:
        plt.close(figure)
        return None
    figure.suptitle(title)
    figure.tight_layout()
    figure.savefig(path, dpi=110)
    plt.close(figure)
    return str(path)


def _eta_figure(path: Path, title: str, samples: dict[str, np.ndarray], n_features: int = 3) -> str:
    """What ``η`` learned at the end of a run: ``r_in`` (mean over agents) against the state features it moves with
    most (the largest |correlation|), and against the team reward."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    states, intrinsic = samples["states"], samples["intrinsic_rewards"].mean(axis=1)
    spread = states.std(axis=0) > 0
    corr = np.zeros(states.shape[1])
    if intrinsic.std() > 0:
        corr[spread] = [np.corrcoef(states[:, j], intrinsic)[0, 1] for j in np.flatnonzero(spread)]
    features = np.argsort(-np.abs(corr))[:n_features]
    columns = [(f"state[{j}] (corr {corr[j]:+.2f})", states[:, j]) for j in features]
    rewards = samples["team_rewards"]
    reward_corr = np.corrcoef(rewards, intrinsic)[0, 1] if rewards.std() > 0 and intrinsic.std() > 0 else float("nan")
    columns.append((f"team reward (corr {reward_corr:+.2f})", rewards))
    figure, axes = plt.subplots(1, len(columns), figsize=(4 * len(columns), 3.4), squeeze=False)
    for ax, (label, x) in zip(axes[0], columns):
        ax.scatter(x, intrinsic, s=2, alpha=0.3, color=COLORS["ma3po"])
        ax.set_xlabel(label)
        ax.set_ylabel("r_in (mean over agents)")
    figure.suptitle(title)
    figure.tight_layout()
    figure.savefig(path, dpi=110)
    plt.close(figure)
    return str(path)


def make_report(results: str | Sequence[str], out: str, pattern: str | None = None) -> dict[str, list]:
    """Write the figures and ``summary.csv`` into ``out``; return the figure paths and the table rows (of the runs
    whose folder name matches ``pattern``, all if ``None``) of one results folder or of several drawn together
    (:func:`load_results`)."""
    out_path = Path(out)
    out_path.mkdir(parents=True, exist_ok=True)
    runs = load_results(results, pattern)
    if not runs:
        where = results if isinstance(results, str) else " ".join(map(str, results))
        raise NoRunsError(f"No runs with episodes under {where}" + (f" matching {pattern!r}." if pattern else "."))
    figures: list[str] = []
    rows: list[dict] = []
    for env_id in sorted({env for env, _ in runs}):
        stem = file_stem(env_id)
        by_algo = {algo: runs[(env, algo)] for env, algo in sorted(runs) if env == env_id}
        # every algorithm in one figure; each variant against the algorithm it varies (e.g. parameter sharing)
        main = {a: r for a, r in by_algo.items() if a not in ALGORITHMS or not ALGORITHMS[a].is_variant}
        if main:
            figures.append(_figure(out_path / f"{stem}_curves.png", env_id, main, ("joint_steps", "wall_time")))
        for variant in [a for a in by_algo if a in ALGORITHMS and ALGORITHMS[a].is_variant]:
            base = ALGORITHMS[variant].zoo_name
            if base in by_algo:
                pair = {base: by_algo[base], variant: by_algo[variant]}
                title = f"{env_id}: {LABELS[variant]} vs {LABELS[base]}"
                figures.append(_figure(out_path / f"{stem}_{variant}_vs_{base}.png", title, pair, ("joint_steps",)))
        evaluated = {a: [r for r in rs if len(r["evaluations"].get("joint_steps", [])) > 0] for a, rs in main.items()}
        evaluated = {a: rs for a, rs in evaluated.items() if rs}
        if evaluated:
            figures.append(_eval_figure(out_path / f"{stem}_eval_curves.png", env_id, evaluated))
        if "ma3po" in by_algo and "mappo" in by_algo:
            pair = {a: by_algo[a] for a in ("ma3po", "mappo")}
            figures.append(
                _figure(out_path / f"{stem}_ma3po_vs_mappo.png", f"{env_id}: MA3PO vs MAPPO", pair, ("joint_steps",))
            )
        for algo in [a for a in by_algo if a in ALGORITHMS and ALGORITHMS[a].zoo_name == "ma3po"]:
            name = f"{stem}_{algo}" if algo != "ma3po" else stem
            intrinsic = _intrinsic_figure(
                out_path / f"{name}_intrinsic_reward.png", f"{env_id}: {LABELS[algo]}'s intrinsic reward", by_algo[algo],
                COLORS.get(algo),
            )  # fmt: skip
            if intrinsic:
                figures.append(intrinsic)
            with_samples = [  # a constant r_in (fixed_intrinsic_reward) came from no η: nothing it learned to show
                run
                for run in by_algo[algo]
                if run.get("intrinsic_samples") is not None and np.ptp(run["intrinsic_samples"]["intrinsic_rewards"]) > 0
            ]
            if with_samples:
                figures.append(
                    _eta_figure(
                        out_path / f"{name}_eta.png",
                        f"{env_id}: what {LABELS[algo]}'s eta learned (seed {with_samples[0]['seed']})",
                        with_samples[0]["intrinsic_samples"],
                    )
                )
        for algo, algo_runs in by_algo.items():
            scores = final_returns(algo_runs)
            mean, half = mean_and_ci(scores)
            iqm, low, high = iqm_with_ci(scores)
            rows.append(
                {
                    "env_id": env_id,
                    "algo": algo,
                    "seeds": len(algo_runs),
                    "finished": sum(run["done"] for run in algo_runs),
                    "joint_steps": int(min(run["episodes"]["joint_steps"][-1] for run in algo_runs)),
                    "wall_time_s": float(np.mean([run["episodes"]["wall_time"][-1] for run in algo_runs])),
                    "per_seed": " ".join(f"{x:.4g}" for x in scores),
                    "final_return_mean": float(mean),
                    "final_return_ci95": float(half),
                    "iqm": iqm,
                    "iqm_ci95_low": low,
                    "iqm_ci95_high": high,
                    **eval_summary(algo_runs),
                    **eval_summary(algo_runs, "eval_stochastic"),
                }
            )
    write_csv(out_path / "summary.csv", rows)
    comparisons = comparison_rows(runs)
    if comparisons:
        write_csv(out_path / "comparisons.csv", comparisons)
    return {"figures": figures, "rows": rows, "comparisons": comparisons}


def write_csv(path: Path, rows: list[dict]) -> None:
    """``rows`` (dicts with the same keys) as a CSV, floats to 4 significant digits, written atomically
    (:func:`~sb3_ma3po.common.save_util.write_atomically`: an interrupted write leaves the previous file)."""
    text = io.StringIO(newline="")
    writer = csv.DictWriter(text, fieldnames=list(rows[0]))
    writer.writeheader()
    for row in rows:
        writer.writerow({k: (f"{v:.4g}" if isinstance(v, float) else v) for k, v in row.items()})
    write_atomically(path, text.getvalue().encode())


# (A, B) pairs compared on every env that has both with >= 2 seeds: the intrinsic reward, the centralised critic;
# and every variant against the algorithm it varies.
PAIRS = (("ma3po", "mappo"), ("mappo", "ppo"), ("ma3po", "ppo"))


def comparison_rows(runs: dict[tuple[str, str], list[dict]]) -> list[dict]:
    """One row per env and pair of algorithms (:data:`PAIRS`, variants against their base) with both run on at
    least two seeds: :func:`compare` of their final returns."""
    pairs = [*PAIRS, *((name, entry.zoo_name) for name, entry in ALGORITHMS.items() if entry.is_variant)]
    rows = []
    for env_id in sorted({env for env, _ in runs}):
        for a, b in pairs:
            runs_a, runs_b = runs.get((env_id, a), []), runs.get((env_id, b), [])
            if len(runs_a) >= 2 and len(runs_b) >= 2:
                result = compare(final_returns(runs_a), final_returns(runs_b))
                unfinished = sum(not run["done"] for run in [*runs_a, *runs_b])
                rows.append(
                    {
                        "env_id": env_id, "a": a, "b": b, "seeds_a": len(runs_a), "seeds_b": len(runs_b),
                        "unfinished": unfinished, **result,
                    }
                )  # fmt: skip
    return rows


def format_p(p: float) -> str:
    """A p-value for a table: two decimals from 0.1 up, two significant digits below it (``0.053``, ``0.0021``,
    ``2e-05``), so that a small p never prints as ``0.00``."""
    if not np.isfinite(p):
        return "nan"
    return f"{p:.2f}" if p >= 0.1 else f"{p:.2g}"


def markdown_comparisons(rows: list[dict]) -> str:
    lines = [
        "| env | A vs B | seeds | mean(A) - mean(B), 95% Welch CI | Welch p | P(A > B) [95% CI] |",
        "|---|---|---|---|---|---|",
    ]
    for row in rows:
        unfinished = f" ({row['unfinished']} unfinished)" if row.get("unfinished") else ""
        lines.append(
            f"| {row['env_id']} | {LABELS.get(row['a'], row['a'])} vs {LABELS.get(row['b'], row['b'])} "
            f"| {row['seeds_a']} / {row['seeds_b']}{unfinished} | {row['difference']:.2f} ± {row['difference_ci95']:.2f} "
            f"| {format_p(row['welch_p'])} | {row['prob_improvement']:.2f} "
            f"[{row['prob_improvement_low']:.2f}, {row['prob_improvement_high']:.2f}] |"
        )
    return "\n".join(lines)


def eval_scores(runs: list[dict], prefix: str = "eval") -> np.ndarray:
    """Per seed that has one: the final evaluation's mean return (``prefix`` as in :func:`eval_summary`)."""
    return np.array([run[f"{prefix}_return_mean"] for run in runs if run.get(f"{prefix}_return_mean") is not None])


def eval_summary(runs: list[dict], prefix: str = "eval") -> dict[str, Any]:
    """Mean and 95% CI over seeds of the final evaluation (runs that have one): ``prefix`` ``"eval"`` for the
    deterministic one, ``"eval_stochastic"`` for the one with sampled actions."""
    scores = eval_scores(runs, prefix)
    if len(scores) == 0:
        return {f"{prefix}_seeds": 0, f"{prefix}_return_mean": float("nan"), f"{prefix}_return_ci95": float("nan")}
    mean, half = mean_and_ci(scores)
    return {f"{prefix}_seeds": len(scores), f"{prefix}_return_mean": float(mean), f"{prefix}_return_ci95": float(half)}


def _mean_cell(mean: float, half: float, seeds: int) -> str:
    """``mean ± half``; one seed has no interval (not a zero-width one)."""
    return f"{mean:.2f} ± {half:.2f}" if seeds > 1 else f"{mean:.2f} (one seed, no CI)"


def _evaluation_cell(row: dict, prefix: str) -> str:
    seeds = row.get(f"{prefix}_seeds")
    if not seeds:
        return "-"
    cell = _mean_cell(row[f"{prefix}_return_mean"], row[f"{prefix}_return_ci95"], seeds)
    return cell if seeds == 1 else f"{cell} ({seeds} seeds)"


def markdown_table(rows: list[dict]) -> str:
    lines = [
        "| env | algorithm | seeds | joint steps | wall time (s) | final return per seed | mean ± 95% CI | IQM [95% CI] "
        "| deterministic eval, mean ± 95% CI | stochastic eval, mean ± 95% CI |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for row in rows:
        iqm = f"{row['iqm']:.2f}" + (f" [{row['iqm_ci95_low']:.2f}, {row['iqm_ci95_high']:.2f}]" if row["seeds"] > 1 else "")
        unfinished = row["seeds"] - row["finished"]
        seeds = f"{row['seeds']} ({unfinished} unfinished)" if unfinished else f"{row['seeds']}"
        lines.append(
            f"| {row['env_id']} | {LABELS.get(row['algo'], row['algo'])} | {seeds} | {row['joint_steps']} "
            f"| {row['wall_time_s']:.0f} | {row['per_seed']} "
            f"| {_mean_cell(row['final_return_mean'], row['final_return_ci95'], row['seeds'])} | {iqm} "
            f"| {_evaluation_cell(row, 'eval')} | {_evaluation_cell(row, 'eval_stochastic')} |"
        )
    return "\n".join(lines)
