"""The package type-checks: mypy with the settings in pyproject.toml ([tool.mypy]) exits 0."""

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import REPO

CI = os.environ.get("CI") == "true"


def test_mypy_clean():
    mypy = shutil.which("mypy", path=str(Path(sys.executable).parent)) or shutil.which("mypy")
    if mypy is None:
        why = "mypy is not installed (pip install -e '.[test]')"
        if CI:
            pytest.fail(f"CI must run the type check: {why}")
        pytest.skip(why)
    result = subprocess.run(
        [mypy, "--no-error-summary", "--hide-error-context"],
        cwd=REPO,
        capture_output=True,
        text=True,
    )
    assert result.returncode == 0, result.stdout + result.stderr
