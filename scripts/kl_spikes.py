"""Where a PPO-family run's training return falls, and whether a policy phase with an outsized KL came before.

    python scripts/kl_spikes.py --results docs/results/hopper-harl-2m-gamma0.995/data

Reads each run's ``iterations.csv`` (the runner's per-iteration ``train/`` values; runs too old to have
``approx_kl`` are left out) and prints, per run, the median
approximate KL of its policy phases, every phase whose KL passed ``--factor`` times that median (a *spike*: its
joint steps, its KL, and the mean return of the last 100 episodes at it and ``--after`` joint steps later), and the
run's largest *fall*: the largest drop of that return from its best so far, with where the best and the lowest
point after it were. A spike followed by a fall is one update that broke the policy; a fall without a spike came
from phases of ordinary size.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from sb3_ma3po.experiments.plots import NoRunsError, _read_csv, parse_results_spec, spec_runs


def spikes_and_fall(columns: dict[str, np.ndarray], factor: float, after: int) -> dict:
    """The spikes (phases of KL above ``factor`` x the median) and the largest fall of the training return."""
    steps, kl, ret = columns["joint_steps"], columns["approx_kl"], columns["return_mean_100"]
    median = float(np.nanmedian(kl))
    spikes = []
    for i in np.flatnonzero(kl > factor * median):
        later = min(int(np.searchsorted(steps, steps[i] + after)), len(steps) - 1)
        spikes.append(dict(joint_steps=int(steps[i]), kl=float(kl[i]), ret=float(ret[i]), ret_after=float(ret[later])))
    best = np.fmax.accumulate(np.where(np.isnan(ret), -np.inf, ret))
    drop = best - np.where(np.isnan(ret), np.inf, ret)
    low = int(np.argmax(drop))
    peak = int(np.flatnonzero(ret[: low + 1] == best[low])[0])
    fall = dict(size=float(drop[low]), from_steps=int(steps[peak]), from_ret=float(best[low]),
                to_steps=int(steps[low]), to_ret=float(ret[low]))  # fmt: skip
    return dict(iterations=len(steps), median_kl=median, spikes=spikes, fall=fall)


def main(argv: list[str] | None = None) -> dict[str, dict]:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--results", nargs="+", required=True, help="results folders (FOLDER[:ALGO][@SEEDS])")
    parser.add_argument("--factor", type=float, default=10.0, help="a spike's KL, in medians of the run's (10)")
    parser.add_argument("--after", type=int, default=32768, help="joint steps after a spike to read the return at")
    args = parser.parse_args(argv)
    if not args.factor > 1:
        parser.error(f"--factor must be > 1 (a multiple of the median KL), got {args.factor}")
    if args.after < 0:
        parser.error(f"--after must be >= 0 joint steps, got {args.after}")
    found = {}
    for spec in args.results:
        try:
            folder, _ = parse_results_spec(spec)
        except ValueError as error:  # a seed selection that runs backwards
            parser.error(f"--results: {error}")
        if not Path(folder).is_dir():
            parser.error(f"--results: {folder} is not a folder")
        try:
            runs = spec_runs(spec)
        except NoRunsError as error:
            parser.error(f"--results: {error}")
        for run, _ in runs:
            # the runner's columns (a half-written last line left out); runs of versions before approx_kl have none
            columns = _read_csv(run / "iterations.csv") if (run / "iterations.csv").is_file() else {}
            if "approx_kl" in columns:
                found[str(run)] = spikes_and_fall(columns, args.factor, args.after)
    if not found:
        parser.error(f"--results: no run folder with an approx_kl column in its iterations.csv in {' '.join(args.results)}")
    for name, row in found.items():
        fall = row["fall"]
        print(f"{name}: {row['iterations']} phases, median KL {row['median_kl']:.4f}; largest fall {fall['size']:.0f} "
              f"({fall['from_ret']:.0f} at {fall['from_steps']} -> {fall['to_ret']:.0f} at {fall['to_steps']})")  # fmt: skip
        for spike in row["spikes"]:
            times = spike["kl"] / row["median_kl"]
            print(f"    spike at {spike['joint_steps']}: KL {spike['kl']:.3f} ({times:.0f}x the median), "
                  f"return {spike['ret']:.0f} -> {spike['ret_after']:.0f} {args.after} joint steps later")  # fmt: skip
    return found


if __name__ == "__main__":
    main()
