"""What sets MA3PO's intrinsic-reward share: per run, the pieces of ``w·std(r_in)/std(r)`` at the end of training.

    python scripts/intrinsic_diagnostics.py docs/results/hopper-1m/data docs/results/hopper-delayed-1m/data

For every MA3PO run folder (``intrinsic_samples.npz``: the last rollout's team rewards, as the algorithm saw them,
i.e. after VecNormalize, and the final η's intrinsic rewards) it prints the weight ``w = λ·σ_r`` (σ_r: the running
std of the team reward the weight is relative to), σ_r itself, the rollout's own team-reward std, their ratio, the
std of ``r_in`` over the rollout's samples and agents together (as training logs it), and the resulting share
``w·std(r_in)/std(r)`` of that rollout — so one can tell whether a small share comes from η (a flat ``r_in``) or
from the reward's scale (a rollout std far from the running one).
"""

from __future__ import annotations

import argparse
import inspect
import json
from pathlib import Path
from typing import Any

import numpy as np

from sb3_ma3po.experiments.plots import run_folders
from sb3_ma3po.ma3po import MA3PO


def diagnose(folder: Path) -> dict[str, float] | None:
    """The pieces of the intrinsic share of one run folder, or None if it has no intrinsic sample."""
    samples_path, config_path = folder / "intrinsic_samples.npz", folder / "config.json"
    if not (samples_path.is_file() and config_path.is_file()):
        return None
    config = json.loads(config_path.read_text())

    def setting(name: str) -> Any:  # the run's override, else its YAML's value, else MA3PO's default
        default = inspect.signature(MA3PO.__init__).parameters[name].default
        return config.get("overrides", {}).get(name, config["hyperparams"].get(name, default))

    coef, scale = setting("intrinsic_coef"), setting("intrinsic_scale")
    samples = np.load(samples_path)
    weight = float(samples["intrinsic_weight"])
    team_std = float(samples["team_rewards"].std())
    intrinsic_std = float(samples["intrinsic_rewards"].std())  # over samples and agents together, as training logs it
    running_std = weight / float(coef) if scale == "reward_std" else float("nan")
    return {
        "lambda": float(coef),
        "weight": weight,
        "running_std": running_std,
        "rollout_std": team_std,
        "ratio": running_std / team_std,
        "intrinsic_std": intrinsic_std,
        "share": weight * intrinsic_std / team_std,
    }


def _label(results: Path) -> str:
    """A results folder's name in the table: ``docs/results/<grid>/data`` is ``<grid>``, any other folder the path
    as given (two folders of one parent, ``results/a results/b``, must not share a label: rows are keyed by it)."""
    return results.parent.name if results.name == "data" and results.parent.name else str(results)


def main(argv: list[str] | None = None) -> dict[str, dict[str, float]]:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("results", nargs="+", help="results folders (or their data/ copies under docs/results/)")
    args = parser.parse_args(argv)
    found: dict[str, dict[str, float]] = {}
    for results in args.results:
        if not Path(results).is_dir():
            parser.error(f"results {results}: not a folder")
        for folder in run_folders(results):
            row = diagnose(folder)
            if row is not None:
                found[f"{_label(Path(results))}/{folder.name}"] = row
    if not found:
        parser.error(f"no MA3PO run with intrinsic_samples.npz under {args.results}")
    print("| run | lambda | w | sigma_r (running) | std(r) (rollout) | sigma_r / std(r) | std(r_in) | share |")
    print("|---|---|---|---|---|---|---|---|")
    for name, r in found.items():
        print(
            f"| {name} | {r['lambda']:g} | {r['weight']:.3g} | {r['running_std']:.3g} | {r['rollout_std']:.3g} "
            f"| {r['ratio']:.2f} | {r['intrinsic_std']:.3f} | {r['share']:.3f} |"
        )
    return found


if __name__ == "__main__":
    main()
