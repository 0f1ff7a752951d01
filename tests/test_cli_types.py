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
