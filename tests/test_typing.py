"""The package type-checks: mypy, pinned in the tests extra, with the project's configuration (pyproject.toml)."""

from __future__ import annotations

from pathlib import Path

import pytest
from mypy import api

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.timeout(900)  # a hang guard: 20x the ~45 s an uncached check takes on a busy 2-core machine
def test_mypy_finds_no_error_in_the_package(tmp_path):
    stdout, stderr, status = api.run(
        ["--config-file", str(ROOT / "pyproject.toml"), "--cache-dir", str(tmp_path / "cache"), str(ROOT / "sb3_ma3po")]
    )
    assert status == 0, f"mypy found errors (run `mypy sb3_ma3po`):\n{stdout}{stderr}"
    assert "Success: no issues found" in stdout
