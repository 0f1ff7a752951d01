"""Where a PPO-family run's training return falls, and whether a policy phase with an outsized KL came before.

    python scripts/kl_spikes.py --results docs/results/hopper-harl-2m-gamma0.995/data

Reads each run's ``iterations.csv`` (the runner's per-iteration ``train/`` values; runs too old to have
``approx_kl`` are left out) and prints, per run, the median
approximate KL of its policy phases, every phase whose KL passed ``--factor`` times that median (a *spike*: its
joint steps, its KL, and the mean return of the last 100 episodes at it and ``--after`` joint steps later), and the
run's largest *fall*: the largest drop of that return from its best so far, with where the best and the lowest
point after it were. A spike followed by a fall is one update that broke the policy; a fall without a spike came
from phases of ordinary size.

``--windows STEPS`` also prints how the largest fall unfolds, in windows of ``STEPS`` joint steps from two windows
before its best point to one after its lowest: the return of the episodes that ended in the window, the share of
them that ran to the time limit (the run's longest episode), the largest KL of its phases, the critic's mean value
loss and lowest explained variance, the actors' mean action std, and the mean of the deterministic evaluations that
fell in it (``evaluations.csv``):

    python scripts/kl_spikes.py --results docs/results/hopper-harl-2m-gamma0.995/data@0-1 --windows 50000
"""

from __future__ import annotations

import argparse
from collections.abc import Callable

import numpy as np

from sb3_ma3po.experiments.plots import _read_csv, cli_spec_runs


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


def fall_windows(columns: dict[str, np.ndarray], episodes: dict[str, np.ndarray], evaluations: dict[str, np.ndarray],
                 fall: dict, width: int) -> list[dict]:  # fmt: skip
    """The largest fall in windows of ``width`` joint steps (:func:`spikes_and_fall`'s ``fall``; module docstring):
    none without episodes."""
    if len(episodes.get("length", [])) == 0:
        return []
    eval_steps = evaluations.get("joint_steps", np.array([]))
    full_length = episodes["length"].max()

    def over(reduce: Callable, name: str, phase: np.ndarray) -> float:
        """``reduce`` of an iterations column over the window's phases (NaN for a run without the column)."""
        return float(reduce(columns[name][phase])) if name in columns else np.nan

    rows = []
    for start in range(max(fall["from_steps"] - 2 * width, 0), fall["to_steps"] + width, width):
        phase, ended, evaluated = ((steps > start) & (steps <= start + width)
                                   for steps in (columns["joint_steps"], episodes["joint_steps"], eval_steps))  # fmt: skip
        if not phase.any():
            continue
        rows.append(
            dict(
                start=start, episodes=int(ended.sum()),
                ret=float(episodes["return"][ended].mean()) if ended.any() else np.nan,
                full=float((episodes["length"][ended] >= full_length).mean()) if ended.any() else np.nan,
                max_kl=over(np.nanmax, "approx_kl", phase), value_loss=over(np.nanmean, "value_loss", phase),
                min_explained_variance=over(np.nanmin, "explained_variance", phase), std=over(np.nanmean, "std", phase),
                eval=float(evaluations["return_mean"][evaluated].mean()) if evaluated.any() else np.nan,
            )
        )  # fmt: skip
    return rows


def main(argv: list[str] | None = None) -> dict[str, dict]:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--results", nargs="+", required=True, help="results folders (FOLDER[:ALGO][@SEEDS])")
    parser.add_argument("--factor", type=float, default=10.0, help="a spike's KL, in medians of the run's (10)")
    parser.add_argument("--after", type=int, default=32768, help="joint steps after a spike to read the return at")
    parser.add_argument("--windows", type=int, default=0, metavar="STEPS", help="the largest fall in windows (0: not)")
    args = parser.parse_args(argv)
    if not args.factor > 1:
        parser.error(f"--factor must be > 1 (a multiple of the median KL), got {args.factor}")
    if args.after < 0:
        parser.error(f"--after must be >= 0 joint steps, got {args.after}")
    if args.windows < 0:
        parser.error(f"--windows must be >= 0 joint steps (0: no windows), got {args.windows}")
    found = {}
    for spec in args.results:
        for run, _ in cli_spec_runs(parser, spec):
            # the runner's columns (a half-written last line left out); runs of versions before approx_kl have none
            columns = _read_csv(run / "iterations.csv") if (run / "iterations.csv").is_file() else {}
            if "approx_kl" in columns:
                found[str(run)] = row = spikes_and_fall(columns, args.factor, args.after)
                if args.windows:
                    evaluations = _read_csv(run / "evaluations.csv") if (run / "evaluations.csv").is_file() else {}
                    episodes = _read_csv(run / "episodes.csv") if (run / "episodes.csv").is_file() else {}
                    row["windows"] = fall_windows(columns, episodes, evaluations, row["fall"], args.windows)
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
        if row.get("windows"):
            print("    from      | episodes | return | full length | max KL | value loss | min expl. var. | std   | eval")
            for w in row["windows"]:
                print(f"    {w['start']:>9} | {w['episodes']:>8} | {w['ret']:>6.0f} | {w['full']:>11.0%} "
                      f"| {w['max_kl']:.4f} | {w['value_loss']:>10.4f} | {w['min_explained_variance']:>14.2f} "
                      f"| {w['std']:.3f} | {w['eval']:.0f}")  # fmt: skip
    return found


if __name__ == "__main__":
    main()
