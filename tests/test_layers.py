"""The layers of docs/DESIGN.md hold and no imports go round in a cycle: import-linter's
contracts (``[tool.importlinter]`` in pyproject.toml) pass on the package, and fail on a
copy of it with one import breaking them."""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
LINT = Path(sys.executable).parent / "lint-imports"


def _lint(root: Path) -> subprocess.CompletedProcess:
    """``lint-imports`` on the ``usdanim`` package found in ``root``, with the repo's contracts."""
    env = {**os.environ, "PYTHONPATH": str(root)}
    return subprocess.run(
        [str(LINT), str(REPO / "pyproject.toml"), "--no-cache"],
        cwd=root, env=env, capture_output=True, text=True, timeout=300,
    )  # fmt: skip


def _copy(tmp_path: Path) -> Path:
    """The package's Python files copied under ``tmp_path`` (its data files are not needed)."""
    skip = (".npz", ".pyc")
    shutil.copytree(REPO / "usdanim", tmp_path / "usdanim",
                    ignore=lambda d, names: [n for n in names if n.endswith(skip)])  # fmt: skip
    return tmp_path


@pytest.fixture(scope="module", autouse=True)
def _lint_imports_installed():
    if not LINT.is_file():
        pytest.fail(f"{LINT} is missing: install the test extra (pip install -e '.[test]')")


def _contract_names() -> list[str]:
    """The ``name`` of every contract in pyproject.toml's ``[tool.importlinter]``."""
    text = (REPO / "pyproject.toml").read_text().split("[tool.importlinter]", 1)[1]
    return re.findall(r'^name = "(.+)"$', text.split("\n[tool.ruff", 1)[0], flags=re.M)


def _verdicts(output: str) -> dict[str, str]:
    """{contract name: "KEPT" or "BROKEN"} from lint-imports' summary (long names wrap)."""
    summary = " ".join(output.split("dependencies.", 1)[1].split("Contracts:", 1)[0].split())
    found = {}
    for name in _contract_names():
        for verdict in ("KEPT", "BROKEN"):
            if f"{name} {verdict}" in summary:
                found[name] = verdict
    return found


def test_the_contracts_hold():
    names = _contract_names()
    assert len(names) == 4
    done = _lint(REPO)
    assert done.returncode == 0, done.stdout + done.stderr
    assert _verdicts(done.stdout) == dict.fromkeys(names, "KEPT"), done.stdout


def test_the_copy_alone_keeps_them(tmp_path):
    """The control for the next test: the untouched copy keeps every contract."""
    done = _lint(_copy(tmp_path))
    assert done.returncode == 0, done.stdout + done.stderr
    assert set(_verdicts(done.stdout).values()) == {"KEPT"}, done.stdout


@pytest.mark.parametrize(
    ("module", "line", "contract"),
    [
        # the core importing pxr, even inside a function
        (
            "fit/joints/place.py",
            "    from pxr import Usd",
            "The numerical core imports neither pxr",
        ),
        # the core reaching up into the USD edge
        ("bvh/model.py", "from usdanim.usd import stage", "Layers:"),
        # the USD edge reaching up into the application, through a lazy import
        ("usd/stage.py", "    import usdanim.app.convert", "Layers:"),
        # the application importing pxr itself rather than through usd/
        ("app/demo.py", "    from pxr import Sdf", "Only usd/ and blender/ import pxr"),
        # a cycle hidden by a function-level import (validate imports validate_record)
        ("usd/validate_record.py", "    from usdanim.usd import validate", "No import cycles"),
    ],
)
def test_a_violation_is_caught(tmp_path, module, line, contract):
    root = _copy(tmp_path)
    path = root / "usdanim" / module
    text = path.read_text()
    if line.startswith(" "):  # inside the first function of the module
        head, sep, tail = text.partition("\ndef ")
        first, _, rest = tail.partition("\n")
        text = f"{head}{sep}{first}\n{line}\n{rest}"
    else:
        text = text.replace("\nfrom __future__ import annotations\n",
                            f"\nfrom __future__ import annotations\n{line}\n", 1)  # fmt: skip
    assert line in text
    path.write_text(text)
    done = _lint(root)
    assert done.returncode == 1, done.stdout + done.stderr
    verdicts = _verdicts(done.stdout)
    assert len(verdicts) == 4, done.stdout
    broken = [name for name, verdict in verdicts.items() if verdict == "BROKEN"]
    assert any(name.startswith(contract) for name in broken), done.stdout
