"""Compare configurations: the same algorithm and env in several results folders (an ablation, a tuned default).

    python scripts/compare_results.py --results docs/results/hopper-1m-state-critic/data docs/results/hopper-1m-linlr/data \
        --labels "constant lr" "annealed lr" --out docs/results/hopper-1m-linlr

For every (env, algorithm) run in the first folder and in another: each folder's final returns (the mean of
each seed's latest 100 training episodes) and deterministic evaluations, and the comparison of every other
folder with the first — the difference of the means with its 95% Welch interval, Welch's p and P(other >
first) (:func:`sb3_ma3po.experiments.plots.compare`), of the training returns and of the evaluations. With
``--out``, one figure per (env, algorithm) with every folder's learning curve (mean over seeds, 95% band)
against sampled joint env steps and against wall time (not comparable between folders run on different machines or
loads): ``<out>/<env>_<algo>_compared.png`` (``<env>_<algo>_<other algo>_compared.png``
when a pinned folder below brings another algorithm), and the comparisons as a table,
``<out>/compared.csv`` (one line per (env, algorithm, folder) and measure: ``return`` or ``eval``).

By default each folder contributes every seed it has. ``--common-seeds`` keeps, for each comparison, only the
seeds both folders ran (a baseline of 5 seeds against a variant of 3 is then 3 against 3, seed for seed), and adds
the paired t-test of the per-seed differences (``paired_*``) to Welch's; it is an error if they share no seed.

Welch's test and P(better) take the two configurations for independent runs: a run (its folder) in both is an
error. Unfinished runs (no ``done.json`` for their budget) enter with their latest 100 episodes so far and are
counted in the table (``unfinished_*`` in ``compared.csv``); a note says so, and another when the two
configurations ran to different budgets.

A folder given as ``FOLDER:ALGO`` contributes that algorithm's runs only, and is matched with the first folder by
env alone: one algorithm against another from a different grid (MAPPO of one study against an MA3PO variant of
another)::

    python scripts/compare_results.py --results docs/results/hopper-delayed-1m-10seeds/data:mappo \
        docs/results/hopper-delayed-1m-learned-offset/data:ma3po --labels MAPPO "learned offset"

One configuration can come from several folders joined by ``+`` (each ``FOLDER`` or ``FOLDER:ALGO``; a run found
in two of them is an error): the seeds of one setting that ran as two grids. It is matched by env alone if every
part is pinned to the same algorithm, else by env and algorithm::

    R=docs/results/hopper-delayed-1m
    python scripts/compare_results.py --results $R-beta1e-2/data:ma3po+$R-10seeds/data:ma3po $R-bonus/data \
        --labels "learned eta" "constant r_in 0.7"

``@SEEDS`` at the end of a folder (``FOLDER@0-4``, ``FOLDER:ALGO@0,2,3``; ranges inclusive) takes those seeds only,
and it is an error if the folder lacks one of them; in a join it belongs to its own part (``A+B@0-4`` takes every
seed of ``A`` and seeds 0-4 of ``B``). The first five seeds of a ten-seed cell, say::

    python scripts/compare_results.py --results docs/results/hopper-delayed-1m-bonus2/data:ma3po@0-4 \
        docs/results/hopper-delayed-1m-offset2/data --labels "constant r_in 2.0" "2.0 + learned eta"
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from sb3_ma3po.experiments.plots import (
    COMPARISON_KEYS,
    LABELS,
    DuplicateRunError,
    NoRunsError,
    _figure,
    compare,
    eval_scores,
    file_stem,
    final_returns,
    format_p,
    load_results,
    paired_compare,
    parse_results_spec,
    results_spec_error,
    split_seed_selection,
    write_csv,
)

PAIRED_KEYS = ("paired_difference", "paired_ci95", "paired_p")  # with --common-seeds


def configuration_parts(spec: str) -> list[str]:
    """The folders (each ``FOLDER`` or ``FOLDER:ALGO``) of one configuration: ``A+B`` joins two, unless the whole
    spec is itself a folder (whose name has a ``+``)."""
    folder, _ = parse_results_spec(spec)
    return [spec] if Path(folder).is_dir() or "+" not in spec else spec.split("+")


def default_label(part: str) -> str:
    """A folder's label: its name (that of the figure for another figure's ``data/``), pin and seed selection."""
    folder, algo = parse_results_spec(part)
    _, seeds = split_seed_selection(part)
    name = Path(folder).name if Path(folder).name != "data" else Path(folder).parent.name
    return name + (f" {algo}" if algo else "") + (f"@{part.rpartition('@')[2]}" if seeds is not None else "")


def configuration_pin(parts: list[str]) -> str | None:
    """The algorithm a configuration of ``parts`` is pinned to: that of every part if they all have one, else ``None``."""
    pins = {parse_results_spec(part)[1] for part in parts}
    return pins.pop() if len(pins) == 1 else None


def compare_folders(folders: list[str], labels: list[str], out: str | None = None, common_seeds: bool = False) -> list[dict]:
    """One row per (env, algorithm) of the first folder and per other folder that has it too (with
    ``common_seeds``, of the seeds both ran; the row's ``seeds`` lists them). A folder given as ``FOLDER:ALGO``
    (:func:`parse_results_spec`) has only ``ALGO``'s runs and matches by env alone; an unpinned one, by env and
    algorithm. The row's ``algo_other`` names the other folder's algorithm."""
    parts = [configuration_parts(spec) for spec in folders]
    pins = [configuration_pin(configuration) for configuration in parts]
    loaded = [load_results(configuration) for configuration in parts]  # a FOLDER:ALGO without ALGO's runs: NoRunsError
    rows = []
    for env_id, algo in sorted(loaded[0]):
        groups = {labels[0]: loaded[0][(env_id, algo)]}
        shown = [algo]  # the algorithms of the figure's curves, in order of appearance: its name and title
        for label, runs, pin in zip(labels[1:], loaded[1:], pins[1:]):
            algo_other = algo if pin is None else pin  # an unpinned folder compares the same algorithm
            if (env_id, algo_other) not in runs:
                continue
            groups[label] = other = runs[(env_id, algo_other)]
            if algo_other not in shown:
                shown.append(algo_other)
            base = groups[labels[0]]
            both = sorted({run["folder"] for run in other} & {run["folder"] for run in base})
            if both:  # the tests below take the two groups for independent runs
                raise DuplicateRunError(
                    f"{env_id}, {algo}: {len(both)} run(s) are in both {labels[0]!r} and {label!r} ({both[0]}, ...): "
                    "give each run to one configuration (a seed selection, FOLDER@SEEDS, splits a folder)"
                )
            if common_seeds:
                shared = {run["seed"] for run in other} & {run["seed"] for run in base}
                if not shared:
                    raise NoRunsError(f"--common-seeds: {label!r} and {labels[0]!r} have no seed in common on {env_id}")
                other = sorted((run for run in other if run["seed"] in shared), key=lambda run: run["seed"])
                base = sorted((run for run in base if run["seed"] in shared), key=lambda run: run["seed"])
            row: dict = {
                "env_id": env_id, "algo": algo, "algo_other": algo_other, "base": labels[0], "other": label,
                "seeds": sorted({run["seed"] for run in other} | {run["seed"] for run in base}),  # both groups'
                "seeds_other": [run["seed"] for run in other], "seeds_base": [run["seed"] for run in base],
                "unfinished_other": sum(not run["done"] for run in other),
                "unfinished_base": sum(not run["done"] for run in base),
                "budgets_other": sorted({run["budget"] for run in other if run["budget"] is not None}),
                "budgets_base": sorted({run["budget"] for run in base if run["budget"] is not None}),
            }  # fmt: skip
            for kind, scores in (("return", final_returns), ("eval", eval_scores)):
                a, b = scores(other), scores(base)
                row[f"{kind}_other"], row[f"{kind}_base"] = a, b
                row[kind] = compare(a, b) if len(a) >= 2 and len(b) >= 2 else None
                if common_seeds and row[kind] is not None and len(a) == len(b) == len(other):  # seed for seed
                    row[kind].update(paired_compare(a, b))
            rows.append(row)
        if out and len(groups) > 1:
            Path(out).mkdir(parents=True, exist_ok=True)
            path = Path(out) / f"{file_stem(env_id)}_{'_'.join(shown)}_compared.png"
            title = f"{env_id}: {' vs '.join(LABELS.get(name, name) for name in shown)}"
            _figure(path, title, groups, ("joint_steps", "wall_time"))  # labels as curve names
            print(path)
    return rows


def _cell(scores: np.ndarray, unfinished: int = 0) -> str:
    if not len(scores):
        return "-"
    note = f", {unfinished} unfinished" if unfinished else ""
    return f"{', '.join(f'{x:.4g}' for x in scores)} (mean {scores.mean():.4g}{note})"


def _comparison(result: dict | None) -> str:
    if result is None:
        return "- | - | -"
    paired = ""
    if "paired_p" in result:  # --common-seeds: seed for seed as well
        paired = (
            f" (paired: {result['paired_difference']:.4g} ± {result['paired_ci95']:.4g}, p = {format_p(result['paired_p'])})"
        )
    return (
        f"{result['difference']:.4g} ± {result['difference_ci95']:.4g}{paired} | {format_p(result['welch_p'])} | "
        f"{result['prob_improvement']:.2f} [{result['prob_improvement_low']:.2f}, {result['prob_improvement_high']:.2f}]"
    )


def _algorithms(row: dict) -> str:
    names = [LABELS.get(row["algo"], row["algo"]), LABELS.get(row["algo_other"], row["algo_other"])]
    return names[0] if names[0] == names[1] else f"{names[1]} vs {names[0]}"


def csv_rows(rows: list[dict]) -> list[dict]:
    """The rows of :func:`compare_folders` as the lines of ``compared.csv``: one per row and measure, with each
    folder's number of seeds and mean, and :func:`~sb3_ma3po.experiments.plots.compare`'s numbers (empty where a
    folder had fewer than 2 seeds)."""
    lines = []
    for row in rows:
        for kind in ("return", "eval"):
            other, base, result = row[f"{kind}_other"], row[f"{kind}_base"], row[kind] or {}
            lines.append(
                {
                    "env_id": row["env_id"], "algo": row["algo"], "algo_other": row["algo_other"],
                    "base": row["base"], "other": row["other"],
                    "measure": kind, "seeds": " ".join(map(str, row["seeds"])),
                    "n_other": len(other), "n_base": len(base),
                    "mean_other": float(other.mean()) if len(other) else "",
                    "mean_base": float(base.mean()) if len(base) else "",
                    **{key: result.get(key, "") for key in COMPARISON_KEYS},
                    # added later, at the end: files written before them keep their columns' order
                    "seeds_other": " ".join(map(str, row["seeds_other"])),
                    "seeds_base": " ".join(map(str, row["seeds_base"])),
                    "unfinished_other": row["unfinished_other"], "unfinished_base": row["unfinished_base"],
                    **{key: result.get(key, "") for key in PAIRED_KEYS},
                }
            )  # fmt: skip
    return lines


def main(argv: list[str] | None = None) -> list[dict]:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument(
        "--results",
        nargs="+",
        required=True,
        help="results folders, each FOLDER or FOLDER:ALGO, optionally @SEEDS (@0-4, @0,2,3), or several joined by + "
        "(one configuration); the first: the baseline",
    )
    parser.add_argument("--labels", nargs="+", default=None, help="one per folder (default: the folders' names)")
    parser.add_argument("--out", default=None, help="a folder for the figures (default: none)")
    parser.add_argument(
        "--common-seeds", action="store_true", help="compare only the seeds both folders ran (default: every seed)"
    )
    args = parser.parse_args(argv)
    if len(args.results) < 2:
        parser.error(f"--results needs at least 2 folders, got {len(args.results)}")
    parts: list[list[str]] = []
    for spec in args.results:
        try:
            parts.append(configuration_parts(spec))
        except ValueError as backwards:  # a seed selection that runs backwards
            parser.error(f"--results {backwards}")
        for part in parts[-1]:
            if unreadable := results_spec_error(part):
                parser.error(f"--results {unreadable}")
    labels = args.labels or ["+".join(default_label(part) for part in configuration) for configuration in parts]
    if len(labels) != len(args.results):
        parser.error(f"--labels needs one label per --results folder: {len(args.results)}, got {len(labels)}")
    if len(set(labels)) < len(labels):
        parser.error(f"--labels: each configuration needs its own label, got {labels}")
    try:
        rows = compare_folders(args.results, labels, args.out, args.common_seeds)
    except (NoRunsError, DuplicateRunError) as error:
        parser.error(f"--results: {error}")
    if not rows:
        parser.error(f"no (env, algorithm) of {args.results[0]} is in another of the folders")
    if args.out:
        write_csv(Path(args.out) / "compared.csv", csv_rows(rows))
        print(Path(args.out) / "compared.csv")
    print(
        "| env | algorithm | configuration | final return per seed | vs the first: difference, 95% Welch CI | Welch p "
        "| P(better) [95% CI] | deterministic eval per seed | eval: difference, 95% CI | Welch p | P(better) [95% CI] |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for row in rows:
        print(
            f"| {row['env_id']} | {_algorithms(row)} | {row['other']} vs {row['base']} "
            f"| {_cell(row['return_other'], row['unfinished_other'])} vs {_cell(row['return_base'], row['unfinished_base'])} "
            f"| {_comparison(row['return'])} "
            f"| {_cell(row['eval_other'])} vs {_cell(row['eval_base'])} | {_comparison(row['eval'])} |"
        )
    for row in rows:
        if row["unfinished_other"] or row["unfinished_base"]:
            print(
                f"note: {row['env_id']} {row['algo']}: unfinished runs ({row['unfinished_other']} in {row['other']!r}, "
                f"{row['unfinished_base']} in {row['base']!r}) enter with their latest 100 episodes so far"
            )
        if row["budgets_other"] != row["budgets_base"]:
            print(
                f"note: {row['env_id']} {row['algo']}: the budgets differ ({row['other']!r}: {row['budgets_other']}, "
                f"{row['base']!r}: {row['budgets_base']} joint steps)"
            )
    return rows


if __name__ == "__main__":
    main()
