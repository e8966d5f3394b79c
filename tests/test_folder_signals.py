"""The folder modes' signals: ``fit --image DIR -j 2`` and ``bvh2usd DIR -j 2`` stopped
mid-write exit at once with every worker gone and leave no output folder they made, and
a killed run's staging folders are removed by the next run writing there (#26)."""

from __future__ import annotations

import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
import slow_write

REPO = Path(__file__).resolve().parent.parent
SAMPLES = REPO / "samples"


def _inputs(tmp_path: Path, kind: str) -> Path:
    src = tmp_path / "in"
    src.mkdir()
    for name in "abcd":
        if kind == "bvh":
            shutil.copy(SAMPLES / "walk.bvh", src / f"{name}.bvh")
        else:
            shutil.copy(SAMPLES / "picture.png", src / f"{name}.png")
            shutil.copy(SAMPLES / "picture_mask.png", src / f"{name}_mask.png")
    return src


@pytest.mark.slow
@pytest.mark.parametrize("command", ["fit", "bvh2usd"])
@pytest.mark.parametrize(
    ("signum", "status", "word"),
    [(signal.SIGTERM, 143, "terminated"), (signal.SIGINT, 130, "interrupted")],
)
def test_a_folder_run_stopped_mid_write_exits_and_leaves_nothing(tmp_path, command, signum,
                                                                 status, word):  # fmt: skip
    import psutil

    src = _inputs(tmp_path, "bvh" if command == "bvh2usd" else "picture")
    out = tmp_path / "made" / "out"  # neither exists: the command makes both
    argv = [sys.executable, "-m", "usdanim", command, str(src), "-o", f"{out}/", "-j", "2"]
    if command == "fit":
        argv[4:5] = ["--image", str(src)]
    proc = slow_write.start_staged(argv, tmp_path / "hook", pythonpath=[REPO], cwd=tmp_path)
    children = psutil.Process(proc.pid).children(recursive=True)
    assert children
    proc.send_signal(signum)
    t = time.monotonic()
    _, err = proc.communicate(timeout=60)
    assert time.monotonic() - t < 5, err
    assert proc.returncode == status, err
    assert err.strip().splitlines() == [f"usdanim {command}: {word}"], err
    _, alive = psutil.wait_procs(children, timeout=5)
    assert alive == [], [p.cmdline() for p in alive]
    assert not (tmp_path / "made").exists()


def test_a_killed_runs_staging_folders_go_on_the_next_run(run_cli, tmp_path):
    host = "".join(c if c.isalnum() or c in "-_" else "_" for c in socket.gethostname())
    done = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"],
                          capture_output=True, text=True, check=True)  # fmt: skip
    dead = int(done.stdout)
    sleeper = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        out = tmp_path / "out"
        out.mkdir()
        left = out / f".usdanim.{host}-{dead}.abc123"
        (left / "scratch.x").mkdir(parents=True)
        (left / "walk.usdc").write_bytes(b"half written")
        live = out / f".usdanim.{host}-{sleeper.pid}.def456"
        live.mkdir()
        other = out / f".usdanim.otherhost-{dead}.ghi789"  # another machine's, on shared storage
        other.mkdir()
        r = run_cli("bvh2usd", SAMPLES / "walk.bvh", "-o", out / "walk.usdc", "-q")
        assert r.code == 0, r.err
        assert sorted(p.name for p in out.iterdir()) == sorted([live.name, other.name,
                                                                "walk.usdc"])  # fmt: skip
    finally:
        sleeper.kill()
        sleeper.wait()
