"""Shared fixtures: the real data folder beside the checkout, and a CLI runner."""

from __future__ import annotations

import os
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
    """The built-in template at 3000 vertices (built once per test session, and shared with
    the in-process ``usdanim template --vertices 3000`` runs)."""
    from usdanim.template.shipped import builtin_template

    return builtin_template(3000)


def pytest_configure(config):
    """Register usdanim's schema plugin before any test touches OpenUSD: the schema
    registry is built on the first stage or schema query, and a plugin registered
    after that is never seen (docs/DESIGN.md, "Pitfalls"), so test order must not matter."""
    from usdanim.usd import schema

    schema.register()


# -- characters the animate tests share (built once per run) --------------------------


@pytest.fixture(scope="session")
def builtin_stage(builtin_small, tmp_path_factory):
    """The small built-in template written as a stage (shared by the animate tests)."""
    from usdanim.usd.template_io import write_template_stage

    path = tmp_path_factory.mktemp("builtin") / "template.usda"
    write_template_stage(builtin_small, path)
    return path


@pytest.fixture(scope="session")
def makehuman_stage(shared_data, tmp_path_factory):
    """The MakeHuman base mesh with its artist rig and weights, imported by ``usdanim template``."""
    from usdanim.cli import main

    folder = shared_data / "templates" / "makehuman_hm08"
    path = tmp_path_factory.mktemp("makehuman") / "makehuman.usdc"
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


@pytest.fixture(scope="session")
def fitted_stage(tmp_path_factory):
    """The sample picture fitted by ``usdanim fit`` (the built-in template, 10k vertices)."""
    from usdanim.cli import COMMANDS, main

    if "fit" not in COMMANDS:
        pytest.skip("'usdanim fit' does not exist yet")
    samples = REPO / "samples"
    path = tmp_path_factory.mktemp("fitted") / "character.usda"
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
