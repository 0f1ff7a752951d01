"""How each run's last training episodes ended: run to the time limit, or cut short by a termination (a fall).

    python scripts/episode_endings.py --results docs/results/ant-1m-batch128/data

Reads each run's ``episodes.csv`` and prints, per run and for its last ``--last`` episodes (100, the episodes the
targets' return is the mean of), their mean return, the share that ran to the time limit (as long as the run's
longest episode), and the mean return of those and of the others. The last row of each results spec is the mean
over its runs. On a task whose robot can fall (Hopper, Walker2d, Ant), a target missed with full-length episodes
already above it is a target missed by the falls; one missed by the full-length episodes too needs a faster gait.
"""

from __future__ import annotations

import argparse

import numpy as np

from sb3_ma3po.experiments.plots import _read_csv, cli_spec_runs


def endings(episodes: dict[str, np.ndarray], last: int) -> dict[str, float]:
    """The last ``last`` episodes' mean return, share of full-length episodes and the mean return of each kind
    (NaN for a kind with no episode)."""
    full_length = episodes["length"].max()
    returns, lengths = episodes["return"][-last:], episodes["length"][-last:]
    full = lengths == full_length
    return dict(
        episodes=len(returns),
        ret=float(returns.mean()),
        full=float(full.mean()),
        ret_full=float(returns[full].mean()) if full.any() else np.nan,
        ret_short=float(returns[~full].mean()) if (~full).any() else np.nan,
    )


def main(argv: list[str] | None = None) -> dict[str, dict[str, float]]:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--results", nargs="+", required=True, help="results folders (FOLDER[:ALGO][@SEEDS])")
    parser.add_argument("--last", type=int, default=100, help="the last episodes of each run to read (100)")
    args = parser.parse_args(argv)
    if args.last < 1:
        parser.error(f"--last must be >= 1 episode, got {args.last}")
    found: dict[str, dict[str, float]] = {}
    print("| run | episodes | return | full length | return, full length | return, cut short |")
    print("|---|---|---|---|---|---|")
    for spec in args.results:
        runs = cli_spec_runs(parser, spec)
        rows = []
        for run, _ in runs:
            if not (run / "episodes.csv").is_file():
                continue
            episodes = _read_csv(run / "episodes.csv")
            if len(episodes.get("length", [])) == 0:
                continue
            found[str(run)] = row = endings(episodes, args.last)
            rows.append(row)
            print(f"| {run.name} | {row['episodes']} | {row['ret']:.0f} | {row['full']:.0%} | {row['ret_full']:.0f} "
                  f"| {row['ret_short']:.0f} |")  # fmt: skip
        if not rows:
            parser.error(f"--results: no run with episodes in {spec}")
        mean = {key: float(np.nanmean([row[key] for row in rows])) for key in ("ret", "full", "ret_full", "ret_short")}
        print(f"| {spec}: mean of {len(rows)} | | {mean['ret']:.0f} | {mean['full']:.0%} | {mean['ret_full']:.0f} "
              f"| {mean['ret_short']:.0f} |")  # fmt: skip
    return found


if __name__ == "__main__":
    main()
