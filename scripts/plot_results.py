"""Figures and the summary table of a results folder (see scripts/run_experiments.py).

    python scripts/plot_results.py --results results/ --out docs/results/

Writes per env: <env>_curves.png (cumulative reward vs sampled steps and vs wall time, MA3PO / MAPPO / IPPO;
thesis Figures 5.1, 5.2), <env>_parameter_sharing.png (5.3), <env>_ma3po_vs_mappo.png (5.4/5.5),
<env>_intrinsic_reward.png (5.6), and summary.csv; prints the summary as a markdown table.
"""

from __future__ import annotations

import argparse

from sb3_ma3po.experiments.plots import make_report, markdown_table


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--results", default="results")
    parser.add_argument("--out", default="docs/results")
    args = parser.parse_args(argv)
    report = make_report(args.results, args.out)
    print("\n".join(report["figures"]))
    print(markdown_table(report["rows"]))
    return report


if __name__ == "__main__":
    main()
