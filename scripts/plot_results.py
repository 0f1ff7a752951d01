"""Figures and the summary table of a results folder (see scripts/run_experiments.py), or of several drawn together.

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

``--results`` takes several folders, each ``FOLDER`` or ``FOLDER:ALGO`` (that algorithm's runs only), as
compare_results.py does: a new arm drawn next to a baseline another figure already keeps, without copying it::

    python scripts/plot_results.py --results results/grid13-center docs/results/hopper-delayed-1m-10seeds/data:mappo \
        --out docs/results/hopper-delayed-1m-centred --keep-data

``--keep-data`` copies the runs of every folder but another figure's kept data (a ``data/`` folder next to a
``summary.csv``), which stays where it is: the figures are made again with the same folders, the new one's
``data/`` in place of the grid. A run (env, algorithm, seed) in two of the folders is an error, not counted twice.

``--runs PATTERN`` keeps the run folders whose name matches a shell pattern, e.g. one cell of a grid whose other
runs are still going: ``--runs '*reward_delay=20*'``.
"""

from __future__ import annotations

import argparse
import shutil
from collections.abc import Sequence
from pathlib import Path

from sb3_ma3po.experiments.plots import (
    DuplicateRunError,
    NoRunsError,
    is_kept_data,
    make_report,
    markdown_comparisons,
    markdown_table,
    parse_results_spec,
    results_spec_error,
    spec_runs,
)

KEPT = ("config.json", "done.json", "episodes.csv", "iterations.csv", "evaluations.csv", "intrinsic_samples.npz")


def keep_data(results: str | Path | Sequence[str | Path], out: Path, pattern: str | None = None) -> tuple[int, list[str]]:
    """Copy each run's small files from the results folders (each ``FOLDER[:ALGO][@SEEDS]``) to
    ``out/data/<run>/`` (the runs matching ``pattern``), except from another figure's kept data
    (:func:`~sb3_ma3po.experiments.plots.is_kept_data`), which is referenced, not copied again; the number of runs
    copied and the folders left in place."""
    specs = [results] if isinstance(results, (str, Path)) else list(results)
    copied, in_place = 0, []
    for spec in specs:
        folder, _ = parse_results_spec(spec)
        if is_kept_data(folder) and Path(folder).resolve() != (out / "data").resolve():
            in_place.append(str(spec))
            continue
        for run, _ in spec_runs(spec, pattern):
            target = out / "data" / run.name
            if target.resolve() == run.resolve():
                continue
            target.mkdir(parents=True, exist_ok=True)
            for name in KEPT:
                if (run / name).is_file():
                    shutil.copy2(run / name, target / name)
            copied += 1
    return copied, in_place


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument(
        "--results", nargs="+", default=["results"], help="results folders drawn together, each FOLDER[:ALGO][@SEEDS]"
    )
    parser.add_argument("--out", default="docs/results")
    parser.add_argument(
        "--keep-data", action="store_true", help="copy the runs' small files to <out>/data/ (not another figure's kept data)"
    )
    parser.add_argument("--runs", default=None, metavar="PATTERN", help="only run folders matching this shell pattern")
    args = parser.parse_args(argv)
    for spec in args.results:
        if error := results_spec_error(spec):
            parser.error(f"--results {error}")
    try:
        report = make_report(args.results, args.out, args.runs)
    except (NoRunsError, DuplicateRunError) as error:
        parser.error(f"--results {' '.join(args.results)}: {error}")
    if args.keep_data:
        copied, in_place = keep_data(args.results, Path(args.out), args.runs)
        print(
            f"kept the data of {copied} runs in {args.out}/data"
            + (f"; drawn in place: {' '.join(in_place)}" if in_place else "")
        )
    print("\n".join(report["figures"]))
    print(markdown_table(report["rows"]))
    if report["comparisons"]:
        print()
        print(markdown_comparisons(report["comparisons"]))
    return report


if __name__ == "__main__":
    main()
