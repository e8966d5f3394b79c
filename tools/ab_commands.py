"""Time one ``usdanim`` command for a "before" tree and this one, in units, in the same run.

Usage::

    git archive main | (mkdir /tmp/before && tar -x -C /tmp/before)
    python tools/ab_commands.py /tmp/before bvh2usd walk10k.bvh -o OUT.usdc --units cm -q

``OUT`` in the arguments becomes ``/tmp/usdanim-ab/before_out`` and ``.../after_out``,
so the two outputs can be compared byte for byte (``cmp``). "before" runs as
``python -m usdanim`` with ``PYTHONPATH`` at the given tree, "after" from this
checkout, both with this interpreter. Each is bracketed by the unit of
``benchmarks/bench_commands.py`` (bvhio's ``readAsBvh`` of the 10,000-frame walk);
printed: wall seconds, units, and the CPU seconds (user + system) of the command
and its children (ffmpeg), which say more than the wall time on a loaded machine.
"""

from __future__ import annotations

import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
WORK = Path(tempfile.gettempdir()) / "usdanim-ab"


def _unit(bvh: Path) -> float:
    code = (
        "import time, bvhio; t = time.perf_counter(); "
        f"bvhio.readAsBvh({str(bvh)!r}); print(time.perf_counter() - t)"
    )
    return float(subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                                check=True).stdout)  # fmt: skip


def _run(env: dict, args: list[str]) -> tuple[float, float]:
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t = time.perf_counter()
    subprocess.run([sys.executable, "-m", "usdanim", *args], env=env, check=True)
    wall = time.perf_counter() - t
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return wall, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


def main(argv: list[str]) -> int:
    if len(argv) < 2:
        print(__doc__)
        return 2
    before_tree, args = argv[0], argv[1:]
    WORK.mkdir(exist_ok=True)
    bvh = WORK / "walk10k.bvh"
    if not bvh.exists():
        sys.path.insert(0, str(ROOT))
        from usdanim.bvh import BvhFile, write_bvh
        from usdanim.motion import walk

        write_bvh(BvhFile.from_motion(walk(cycles=250, frames_per_cycle=40)), bvh)
    _unit(bvh)  # warm the file cache
    units = [_unit(bvh)]
    results = {}
    for name, extra in (
        ("before", {"PYTHONPATH": before_tree}),
        ("after", {"PYTHONPATH": str(ROOT)}),
    ):
        env = dict(os.environ, **extra)
        results[name] = _run(env, [a.replace("OUT", str(WORK / f"{name}_out")) for a in args])
        units.append(_unit(bvh))
    for i, name in enumerate(("before", "after")):
        wall, cpu = results[name]
        unit = (units[i] + units[i + 1]) / 2
        print(
            f"{name}: {wall:.1f} s = {wall / unit:.2f} units (unit {unit:.2f} s); CPU {cpu:.1f} s"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
