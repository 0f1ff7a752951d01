"""Figures and the summary table of a results folder (see scripts/run_experiments.py).

    python scripts/plot_results.py --results results/ --out docs/results/hopper --keep-data

Writes per env: <env>_curves.png (cumulative reward of every algorithm vs sampled steps and vs wall time; thesis
Figures 5.1, 5.2), <env>_<variant>_vs_<base>.png for variants (e.g. parameter sharing, 5.3),
<env>_ma3po_vs_mappo.png (5.4/5.5), <env>_intrinsic_reward.png (what the intrinsic reward did over training, 5.6)
<env>_eta.png (what eta learned), <env>_eval_curves.png (runs with --eval-freq: the deterministic
evaluations during training), summary.csv and comparisons.csv (MA3PO vs MAPPO, MAPPO vs IPPO, ... per env:
the difference of the means with its 95% Welch interval, Welch's p, P(A > B)); prints both as markdown tables. ``--keep-data``
also copies every run's small files (config, done, episodes, iterations, the intrinsic-reward sample; no
checkpoints) to <out>/data/, so the figures can be made again from the repository:
``python scripts/plot_results.py --results docs/results/hopper/data --out docs/results/hopper``.

``--runs PATTERN`` keeps the run folders whose name matches a shell pattern, e.g. one cell of a grid whose other
runs are still going: ``--runs '*reward_delay=20*'``.
"""

from __future__ import annotations

import argparse
import shutil
from pathlib import Path

from sb3_ma3po.experiments.plots import NoRunsError, make_report, markdown_comparisons, markdown_table, run_folders

KEPT = ("config.json", "done.json", "episodes.csv", "iterations.csv", "evaluations.csv", "intrinsic_samples.npz")


def keep_data(results: Path, out: Path, pattern: str | None = None) -> int:
    """Copy each run's small files from ``results`` to ``out/data/<run>/`` (the runs matching ``pattern``); the
    number of runs copied."""
    copied = 0
    for run in (p for p in run_folders(results, pattern) if (p / "config.json").is_file()):
        target = out / "data" / run.name
        if target.resolve() == run.resolve():
            continue
        target.mkdir(parents=True, exist_ok=True)
        for name in KEPT:
            if (run / name).is_file():
                shutil.copy2(run / name, target / name)
        copied += 1
    return copied


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--results", default="results")
    parser.add_argument("--out", default="docs/results")
    parser.add_argument("--keep-data", action="store_true", help="copy the runs' small files to <out>/data/")
    parser.add_argument("--runs", default=None, metavar="PATTERN", help="only run folders matching this shell pattern")
    args = parser.parse_args(argv)
    if not Path(args.results).is_dir():
        parser.error(f"--results {args.results}: not a folder")
    try:
        report = make_report(args.results, args.out, args.runs)
    except NoRunsError as error:
        parser.error(f"--results {args.results}: {error}")
    if args.keep_data:
        print(f"kept the data of {keep_data(Path(args.results), Path(args.out), args.runs)} runs in {args.out}/data")
    print("\n".join(report["figures"]))
    print(markdown_table(report["rows"]))
    if report["comparisons"]:
        print()
        print(markdown_comparisons(report["comparisons"]))
    return report


if __name__ == "__main__":
    main()
