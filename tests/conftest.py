"""Shared fixtures: the real data folder beside the checkout, and a CLI runner.

The suite runs on pytest-xdist's workers (pyproject.toml's addopts). A session fixture is
built once per worker; the costly files below (the template stages, the fitted sample)
are built once per run instead, by whichever worker asks first (:func:`once_per_run`).
"""

from __future__ import annotations

import os
import shutil
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
#: The motion captures in ../shared/data/bvh (SOURCES.md), for the tests that run every one.
SHARED_BVHS = (
    "cmu_12_01_walk.bvh",
    "ad_fair1_dab.bvh",
    "ad_rokoko_jesse_dance.bvh",
    "bvhpython_test_mocapbank.bvh",
    "bandai1_bow_masculinity_001.bvh",
)
# ../shared/data beside the checkout (CI lays a copy of shared/ there too);
# USDANIM_SHARED_DATA overrides it.
SHARED_DATA = Path(os.environ.get("USDANIM_SHARED_DATA", REPO.parent / "shared" / "data"))


@pytest.fixture(scope="session")
def shared_data() -> Path:
    """The folder of real third-party files; skips the test when it is absent, except under
    CI=true, where CI lays it beside the checkout and a missing copy fails the run."""
    if not SHARED_DATA.is_dir():
        why = f"real test data not found at {SHARED_DATA} (set USDANIM_SHARED_DATA)"
        if os.environ.get("CI") == "true":
            pytest.fail(f"CI must run the real-data tests: {why}")
        pytest.skip(why)
    return SHARED_DATA


@dataclass
class CliResult:
    code: int
    out: str
    err: str


def one_error(result, command: str, *fragments: str) -> str:
    """Assert a CLI run failed with exit 1 and exactly one stderr line
    ``usdanim COMMAND: error: ...`` holding every fragment; return that line."""
    assert result.code == 1, (result.out, result.err)
    lines = result.err.strip().splitlines()
    assert len(lines) == 1, result.err
    assert lines[0].startswith(f"usdanim {command}: error: "), lines[0]
    for text in fragments:
        assert text in lines[0], lines[0]
    return lines[0]


@pytest.fixture
def run_cli(capsys):
    """Run ``usdanim`` in-process: ``run_cli("bvh2usd", "a.bvh", "-o", "a.usda")``."""
    from usdanim.cli import main

    def _run(*argv: str | os.PathLike[str]) -> CliResult:
        code = main([str(a) for a in argv])
        captured = capsys.readouterr()
        return CliResult(code, captured.out, captured.err)

    return _run


@pytest.fixture(scope="session")
def builtin_small():
    """The built-in template at 3000 vertices (built once per test session, in a child
    process, and shared with the in-process ``usdanim template --vertices 3000`` runs)."""
    from usdanim.app.template import builtin_template

    return builtin_template(3000, child=True)


def pytest_configure(config):
    """Register usdanim's schema plugin before any test touches OpenUSD: the schema
    registry is built on the first stage or schema query, and a plugin registered
    after that is never seen (docs/DESIGN.md, "Pitfalls"), so test order must not matter."""
    from usdanim.usd import schema

    schema.register()


# -- characters the animate tests share (built once per run) --------------------------


def once_per_run(tmp_path_factory, name: str, build: Callable[[Path], Path]) -> Path:
    """``build(folder)`` once per test run: the file it made in the new, empty ``folder``.

    Alone, pytest builds it in a new temporary folder. Under pytest-xdist every worker's
    base temporary folder is in one folder of the run (pytest-xdist's documented
    pattern): the first worker to take ``NAME.lock`` there builds it in ``NAME/`` and
    writes ``NAME.done``; the others wait for the lock and reuse it. A build that fails
    leaves no ``NAME.done``: the next worker builds again (and fails with the same error).
    The file and its folder are shared: tests read them, and copy before they change them.
    """
    if not os.environ.get("PYTEST_XDIST_WORKER"):
        return build(tmp_path_factory.mktemp(name))
    from filelock import FileLock

    root = tmp_path_factory.getbasetemp().parent
    done, folder = root / f"{name}.done", root / name
    with FileLock(str(root / f"{name}.lock")):
        if done.is_file():
            return Path(done.read_text())
        shutil.rmtree(folder, ignore_errors=True)  # a failed build's leftovers
        folder.mkdir()
        path = build(folder)
        done.write_text(str(path))
    return path


@pytest.fixture(scope="session")
def builtin_stage(request, tmp_path_factory):
    """The small built-in template written as a stage (shared by the animate tests)."""
    from usdanim.usd.template_io import write_template_stage

    def build(folder: Path) -> Path:
        path = folder / "template.usda"
        write_template_stage(request.getfixturevalue("builtin_small"), path)
        return path

    return once_per_run(tmp_path_factory, "builtin", build)


@pytest.fixture(scope="session")
def makehuman_stage(shared_data, tmp_path_factory):
    """The MakeHuman base mesh with its artist rig and weights, imported by ``usdanim template``."""
    from usdanim.cli import main

    def build(out: Path) -> Path:
        folder = shared_data / "templates" / "makehuman_hm08"
        path = out / "makehuman.usdc"
        code = main(
            [
                "template",
                str(folder / "base.obj"),
                "--skeleton",
                str(folder / "rig.cmu_mb.json"),
                "--weights",
                str(folder / "weights.cmu_mb.json"),
                "-o",
                str(path),
                "-q",
            ]
        )
        assert code == 0
        return path

    return once_per_run(tmp_path_factory, "makehuman", build)


@pytest.fixture(scope="session")
def fitted_stage(tmp_path_factory):
    """The sample picture fitted by ``usdanim fit`` (the built-in template, 10k vertices)."""
    from usdanim.cli import COMMANDS, main

    if "fit" not in COMMANDS:
        pytest.skip("'usdanim fit' does not exist yet")

    def build(folder: Path) -> Path:
        samples = REPO / "samples"
        path = folder / "character.usda"
        argv = [
            "fit",
            "--image",
            str(samples / "picture.png"),
            "--mask",
            str(samples / "picture_mask.png"),
            "--joints",
            str(samples / "picture_joints.json"),
            "-o",
            str(path),
            "-q",
        ]
        assert main(argv) == 0
        return path

    return once_per_run(tmp_path_factory, "fitted", build)


@pytest.fixture(scope="session")
def flat_stage(tmp_path_factory):
    """The sample picture fitted by ``usdanim fit --shape flat`` (the built-in template)."""
    from usdanim.cli import main

    def build(folder: Path) -> Path:
        samples = REPO / "samples"
        path = folder / "flat.usda"
        argv = [
            "fit",
            *("--image", str(samples / "picture.png")),
            *("--mask", str(samples / "picture_mask.png")),
            *("--joints", str(samples / "picture_joints.json")),
            *("--shape", "flat", "-o", str(path), "-q"),
        ]
        assert main(argv) == 0
        return path

    return once_per_run(tmp_path_factory, "flat", build)
