"""Start-up: each command imports only what it uses.

Checked in a fresh interpreter (``sys.modules`` after the command ran), not
timed: ``usdanim --help`` and ``usdanim bvh2usd --help`` load no numpy, OpenUSD,
SciPy, OpenCV, OpenImageIO or pymeshlab, and converting a BVH loads no SciPy,
OpenCV, OpenImageIO or pymeshlab. Times are in ``benchmarks/bench_commands.py``.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
HEAVY = ("numpy", "pxr", "scipy", "cv2", "OpenImageIO", "pymeshlab")

_PROBE = """
import contextlib, io, json, sys
from usdanim.cli import main
with contextlib.redirect_stdout(io.StringIO()):
    code = main(sys.argv[1:])
print(json.dumps([code, sorted({m.split('.')[0] for m in sys.modules})]))
"""


def _modules(*argv: str) -> tuple[int, set[str]]:
    done = subprocess.run(
        [sys.executable, "-c", _PROBE, *argv], capture_output=True, text=True, check=True
    )
    code, modules = json.loads(done.stdout.strip().splitlines()[-1])
    return code, set(modules)


@pytest.mark.parametrize("argv", [["--help"], ["bvh2usd", "--help"], ["render", "--help"]])
def test_help_imports_nothing_heavy(argv):
    code, modules = _modules(*argv)
    assert code == 0
    assert not modules & set(HEAVY), sorted(modules & set(HEAVY))


def test_bvh2usd_imports_only_what_it_uses(tmp_path):
    code, modules = _modules(
        "bvh2usd", str(REPO / "samples" / "walk.bvh"), "-o", str(tmp_path / "w.usdc"), "-q"
    )
    assert code == 0 and (tmp_path / "w.usdc").is_file()
    assert {"numpy", "pxr"} <= modules  # it does use these
    assert not modules & {"scipy", "cv2", "OpenImageIO", "pymeshlab"}
