"""The package and its scripts type-check: mypy, pinned in the tests extra, with the project's configuration
(pyproject.toml), in one run over both."""

from __future__ import annotations

from pathlib import Path

import pytest
from mypy import api

ROOT = Path(__file__).resolve().parents[1]
CHECKED = ["sb3_ma3po", "scripts"]  # the package, and its benchmarks, experiment runner, plots and diagnostics


@pytest.mark.timeout(900)  # a hang guard: 20x the ~45 s an uncached check takes on a busy 2-core machine
def test_mypy_finds_no_error_in_the_package_or_the_scripts(tmp_path):
    stdout, stderr, status = api.run(
        ["--config-file", str(ROOT / "pyproject.toml"), "--cache-dir", str(tmp_path / "cache")]
        + [str(ROOT / path) for path in CHECKED]
    )
    assert status == 0, f"mypy found errors (run `mypy {' '.join(CHECKED)}`):\n{stdout}{stderr}"
    assert "Success: no issues found" in stdout
