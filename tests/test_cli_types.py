"""The scripts' argument types: a count below 1 or an unknown env id fails in argparse, naming the flag (the
benchmarks divided by zero at --steps 0, printed a table of NaN at --rounds 0 and raised a traceback for an id)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from sb3_ma3po.experiments.cli import known_env_id, positive_int

ROOT = Path(__file__).resolve().parents[1]


def test_positive_int_and_known_env_id():
    assert positive_int("3") == 3
    for bad in ("0", "-2", "1.5", "x"):
        with pytest.raises(Exception, match="expected an integer >= 1"):
            positive_int(bad)
    assert known_env_id("PredatorPrey-3a") == "PredatorPrey-3a" and known_env_id("MaMuJoCo-Hopper-3x1")
    with pytest.raises(Exception, match="Unknown env id 'Nope-v0'"):
        known_env_id("Nope-v0")
    with pytest.raises(Exception, match="no partition '2x1' of Hopper"):
        known_env_id("MaMuJoCo-Hopper-2x1")


@pytest.mark.parametrize("script", ["bench_envs", "bench_subproc", "bench_algos", "bench_cem"])
def test_benchmarks_refuse_bad_counts_and_ids_by_flag(script):
    for argv, message in ((["--rounds", "0"], "argument --rounds: expected an integer >= 1, got 0"),
                          (["--envs", "Nope-v0"], "argument --envs: Unknown env id 'Nope-v0'")):  # fmt: skip
        result = subprocess.run(
            [sys.executable, str(ROOT / "scripts" / f"{script}.py"), *argv], capture_output=True, text=True, timeout=120
        )
        assert result.returncode == 2 and message in result.stderr, result.stderr[-500:]


def test_bench_cem_times_the_gradient_step_against_a_revision_without_the_cli_module():
    """``bench_cem.py --baseline-rev`` runs this script in a subprocess against the revision's package: the worker
    must import nothing that revision lacks. 60a643d, the README's baseline, predates ``sb3_ma3po.experiments.cli``,
    which the worker once imported at module level: every ``--baseline-rev 60a643d`` run failed."""
    baseline = "60a643d"
    if subprocess.run(["git", "-C", str(ROOT), "cat-file", "-e", f"{baseline}^{{commit}}"], check=False).returncode:
        pytest.skip(f"this clone has no commit {baseline} (shallow)")
    command = [sys.executable, str(ROOT / "scripts" / "bench_cem.py"), "--baseline-rev", baseline, "--envs",
               "PredatorPrey-3a", "--algos", "covdn", "--batch-sizes", "32", "--rounds", "1", "--steps", "1",
               "--repeats", "1", "--learning-starts", "100"]  # fmt: skip
    result = subprocess.run(command, capture_output=True, text=True, timeout=600, check=False)
    assert result.returncode == 0, result.stdout[-1500:] + result.stderr[-1500:]
    row = [line for line in result.stdout.splitlines() if line.startswith("| PredatorPrey-3a | covdn | 32 |")]
    assert len(row) == 1, result.stdout
    old_ms, new_ms, ratio = row[0].strip(" |").split(" | ")[3:]
    assert float(old_ms) > 0 and float(new_ms) > 0 and ratio.endswith("x")


def test_bench_cem_kernels_prints_the_layer_table():
    """``bench_cem.py --kernels``: the table the README's GFLOPS and ONEDNN_MIN_ROWS come from, one row per size."""
    from sb3_ma3po.covdn.policies import ONEDNN_LINEAR, ONEDNN_MIN_ROWS

    command = [sys.executable, str(ROOT / "scripts" / "bench_cem.py"), "--kernels", "--steps", "3", "--rounds", "1"]
    result = subprocess.run(command, capture_output=True, text=True, timeout=300, check=False)
    assert result.returncode == 0, result.stderr[-1500:]
    rows = [
        line.strip(" |").split(" | ") for line in result.stdout.splitlines() if line.startswith("| ") and line[2].isdigit()
    ]
    assert [int(row[0]) for row in rows] == [192, ONEDNN_MIN_ROWS, 4096]
    for row in rows:
        assert float(row[1]) > 0 and float(row[2]) > 0
        if ONEDNN_LINEAR:
            assert float(row[3]) > 0 and float(row[5]) == pytest.approx(float(row[3]) / float(row[1]), abs=0.01)
