"""Train on from one kept checkpoint of a run under hyperparameter variants, several seeds each, and watch how the
policy starts: after each resumed iteration, its policy phase's approximate KL and the share of fresh starts that
fall within ``--max-steps`` steps.

    python scripts/resume_variants.py --run "results/replay/mappo__MaMuJoCo-Hopper-3x1:observe_state=True__seed7" \\
        --steps 786432 --seeds 16 --variants base targetkl0.01:target_kl=0.01 lr5e-4:learning_rate=5e-4

The checkpoint is one whose fresh starts have begun to fall (``scripts/start_survival.py``). A resumed run is not
the run's own continuation (its env copies start afresh), so each variant is resumed with seeds 1..``--seeds``; the
spread over them is what may follow that checkpoint. Variants are ``NAME`` (``base``: as the run had it) or
``NAME:key=value,key=value`` (values as Python literals), set on the loaded model. Prints one line per resume
(KL and falls per iteration) and per variant: the mean share of falls after the last iteration, how many resumes
end above ``--threshold`` of falls, and how many had a phase of KL > 0.1.
"""

from __future__ import annotations

import argparse
import ast

import numpy as np
import torch as th

from sb3_ma3po.experiments.replay import resume_variant


def parse_variant(text: str) -> tuple[str, dict]:
    """``NAME`` or ``NAME:key=value,...`` → (name, {key: value})."""
    name, _, assignments = text.partition(":")
    variant = {}
    for assignment in filter(None, assignments.split(",")):
        key, equals, value = assignment.partition("=")
        if not equals or not key:
            raise ValueError(f"--variants {text!r}: expected NAME or NAME:key=value,key=value")
        try:
            variant[key] = ast.literal_eval(value)
        except (ValueError, SyntaxError):
            variant[key] = value
    return name, variant


def main(argv: list[str] | None = None) -> dict[str, dict[str, float]]:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--run", required=True, help="a run folder with kept checkpoints (--keep-checkpoints)")
    parser.add_argument("--steps", type=int, required=True, help="the joint step of the kept checkpoint to resume")
    parser.add_argument("--variants", nargs="+", default=["base"], help="NAME or NAME:key=value,... (base)")
    parser.add_argument("--seeds", type=int, default=16, help="resumes per variant, seeds 1..N (16)")
    parser.add_argument("--iterations", type=int, default=4, help="iterations per resume (4)")
    parser.add_argument("--episodes", type=int, default=64, help="fresh starts after each iteration (64)")
    parser.add_argument("--max-steps", type=int, default=100, help="steps each start is followed for (100)")
    parser.add_argument("--threshold", type=float, default=0.25, help="a share of falls counted as a slide (0.25)")
    args = parser.parse_args(argv)
    for name in ("seeds", "iterations", "episodes", "max_steps"):
        if getattr(args, name) < 1:
            parser.error(f"--{name.replace('_', '-')} must be >= 1, got {getattr(args, name)}")
    try:
        variants = dict(parse_variant(text) for text in args.variants)
    except ValueError as error:
        parser.error(str(error))
    th.set_num_threads(1)
    summary = {}
    for name, variant in variants.items():
        finals, slides, large = [], 0, 0
        for seed in range(1, args.seeds + 1):
            try:
                found = resume_variant(args.run, args.steps, variant, seed, args.iterations, args.episodes, args.max_steps)
            except ValueError as error:
                parser.error(str(error))
            print(name, seed, " ".join(f"{row['approx_kl']:.4f}/{row['falls']:.0%}" for row in found), flush=True)
            finals.append(found[-1]["falls"])
            slides += found[-1]["falls"] > args.threshold
            large += any(row["approx_kl"] > 0.1 for row in found)
        summary[name] = {"final_falls": float(np.mean(finals)), "slides": slides, "large_kl": large, "resumes": args.seeds}
    print(
        f"\n{'variant':>16s} {'resumes':>7s} {'falls at the end':>16s} {'above ' + str(args.threshold):>10s} {'KL > 0.1':>8s}"
    )
    for name, row in summary.items():
        print(f"{name:>16s} {row['resumes']:>7d} {row['final_falls']:>16.1%} {row['slides']:>10d} {row['large_kl']:>8d}")
    return summary


if __name__ == "__main__":
    main()
