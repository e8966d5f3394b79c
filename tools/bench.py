"""Run the benchmarks side by side with their peers and print times and ratios.

Usage::

    python tools/bench.py            # every benchmarks/bench_*.py
    python tools/bench.py bvh skin   # only bench_bvh.py and bench_skin.py

Each ``benchmarks/bench_<name>.py`` defines ``run() -> list[Row]`` where a row
is ``(operation, ours_seconds, peer_name_or_None, peer_seconds_or_None, note)``.
The ratio column is peer seconds / our seconds: above 1, ours is faster.
Figures go into BENCHMARKS.md together with this command and the machine.
"""

from __future__ import annotations

import importlib.util
import os
import platform
import sys
from pathlib import Path

BENCH_DIR = Path(__file__).resolve().parent.parent / "benchmarks"


def _load(path: Path):
    spec = importlib.util.spec_from_file_location(path.stem, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[path.stem] = module
    spec.loader.exec_module(module)
    return module


def main(argv: list[str]) -> int:
    sys.path.insert(0, str(BENCH_DIR))  # for the shared benchmarks/_timing.py
    files = sorted(BENCH_DIR.glob("bench_*.py"))
    if argv:
        files = [f for f in files if f.stem.removeprefix("bench_") in argv]
    print(
        f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
        f"Python {platform.python_version()}"
    )
    print(f"{'operation':58s} {'ours':>10s} {'peer':>26s} {'peer s':>10s} {'peer/ours':>9s}  note")
    for path in files:
        for op, ours, peer, peer_s, note in _load(path).run():
            ratio = f"{peer_s / ours:7.1f}x" if peer_s else ""
            peer_txt = peer or ""
            peer_time = f"{peer_s:10.4f}" if peer_s else ""
            print(f"{op:58s} {ours:10.4f} {peer_txt:>26s} {peer_time:>10s} {ratio:>9s}  {note}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
