"""Whole commands as a user runs them: each one a fresh ``usdanim ...`` process.

Every command is timed three ways in the same run:

- **subprocess**: wall time of the whole ``usdanim ...`` process (the venv's
  console script), interpreter start-up, imports and every first-time cost
  included - what a user waits for;
- **in-process**: the same argument list through ``usdanim.cli.main`` inside
  this (already warmed-up) process: the command's own work, leaving out the
  interpreter start-up, the imports and anything cached per process (the
  built-in template when it is built in memory);
- **unit**: the reference workload of issue 15, ``bvhio.readAsBvh`` of the
  10,000-frame, 31-joint walk (the file of ``bench_bvh.py``), timed just before
  and just after each command; the row's unit is the mean of those two, so a
  load change on this shared machine moves both alike. The note gives the
  subprocess time in units and the issue's target.

The ``--help`` rows are timed against the bare interpreter (``python -c pass``)
and their target is absolute (well under 0.5 s).

Each subprocess row's note also gives the CPU seconds (user + system) of the
process and its children (ffmpeg for the MP4): on a loaded machine the wall time
mostly says how busy the machine was, the CPU time what the command costs. Each
label ends with what the row leaves out.

Inputs, made in a temporary folder (nothing downloaded):

- ``bvh2usd``: the procedural walk, 10,000 frames, 31 joints, 6 decimals, to ``.usdc``;
- ``fit``: the sample drawing (:mod:`usdanim.image.sample`) at 816x1224 (1.0 MP)
  with its 2D joints (``--joints``), built-in template; once with its exact
  ``--mask`` (leaves the cut-out out), once with ``--rect`` (GrabCut cut-out);
- ``demo``: ``usdanim demo -q`` into a fresh folder;
- ``render``: 100 frames (``--frames 0:99``) of the demo's ``walk.usda`` at
  512x768 through the picture camera, over the plate, to MP4.

Run: ``python tools/bench.py commands`` (slow: a few minutes under load).
``USDANIM_BENCH_COMMANDS=bvh2usd`` (comma-separated, of ``help``, ``bvh2usd``,
``fit``, ``demo``, ``render``) times only those rows; ``bvh2usd`` includes its floor row.
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

N_FRAMES = 10_000
FIT_SIZE = (816, 1224)  # 0.999 MP

Row = tuple[str, float, str | None, float | None, str]


def _usdanim() -> list[str]:
    """The venv's console script; ``python -m usdanim`` when PYTHONPATH points elsewhere."""
    script = Path(sys.executable).with_name("usdanim")
    if script.exists() and not os.environ.get("PYTHONPATH"):
        return [str(script)]
    return [sys.executable, "-m", "usdanim"]


def _wall(argv: list[str], repeat: int = 1) -> float:
    """Best wall time of ``repeat`` runs of the process ``argv`` (must exit 0)."""
    return _timed(argv, repeat)[0]


def _timed(argv: list[str], repeat: int = 1) -> tuple[float, float]:
    """(wall, CPU) seconds of the fastest of ``repeat`` runs of ``argv`` (must exit 0); CPU
    is user + system time of the process and the processes it waited for (ffmpeg)."""
    import resource

    best = (float("inf"), float("inf"))
    for _ in range(repeat):
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        t = time.perf_counter()
        # from a neutral folder: with ``python -m usdanim`` the current folder comes before
        # PYTHONPATH on sys.path, so a run from a checkout would time that checkout
        done = subprocess.run(argv, capture_output=True, text=True, cwd=tempfile.gettempdir())
        seconds = time.perf_counter() - t
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        if done.returncode != 0:
            raise RuntimeError(f"{' '.join(argv)} exited {done.returncode}: {done.stderr[-2000:]}")
        cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
        best = min(best, (seconds, cpu))
    return best


def _in_process(args: list[str]) -> float:
    from usdanim.cli import main

    t = time.perf_counter()
    code = main(args)
    seconds = time.perf_counter() - t
    if code != 0:
        raise RuntimeError(f"usdanim {' '.join(args)} exited {code} in process")
    return seconds


_GROUPS = ("help", "bvh2usd", "fit", "demo", "render")


def _selected() -> set[str]:
    """The row groups ``USDANIM_BENCH_COMMANDS`` names (default: all)."""
    names = {n.strip() for n in os.environ.get("USDANIM_BENCH_COMMANDS", "").split(",")}
    names.discard("")
    unknown = names - set(_GROUPS)
    if unknown:
        raise ValueError(f"USDANIM_BENCH_COMMANDS: unknown {sorted(unknown)}; use {_GROUPS}")
    return names or set(_GROUPS)


def run() -> list[Row]:
    import bvhio

    from usdanim.bvh import BvhFile, write_bvh
    from usdanim.image.sample import SampleParams, render_sample
    from usdanim.motion import walk

    exe = _usdanim()
    selected = _selected()
    rows: list[Row] = []
    with tempfile.TemporaryDirectory() as tmp_name:
        tmp = Path(tmp_name)
        bvh_path = tmp / "walk10k.bvh"
        write_bvh(BvhFile.from_motion(walk(cycles=N_FRAMES // 40, frames_per_cycle=40)), bvh_path)

        def unit() -> float:
            t = time.perf_counter()
            bvhio.readAsBvh(str(bvh_path))
            return time.perf_counter() - t

        unit()  # warm the file cache and bvhio's imports
        units = [unit()]

        def command(
            label: str, args: list[str], target: float, leaves_out: str, repeat: int = 1
        ) -> None:
            """One subprocess row and one in-process row, in units of the bracketing unit."""
            sub, cpu = _timed(exe + args, repeat)
            units.append(unit())
            u = (units[-2] + units[-1]) / 2
            rows.append(
                (
                    f"{label} (subprocess; leaves out {leaves_out})",
                    sub,
                    "bvhio.readAsBvh = 1 unit",
                    u,
                    f"{sub / u:.2f} units, target <= {target:g}; CPU {cpu:.1f} s",
                )
            )
            inproc = _in_process(args)
            rows.append(
                (
                    f"{label} (in process, warm; also leaves out start-up and imports)",
                    inproc,
                    None,
                    None,
                    f"{inproc / u:.2f} units",
                )
            )

        # start-up: absolute targets, against the bare interpreter
        if "help" in selected:
            bare = _wall([sys.executable, "-c", "pass"], 5)
            for args in (["--help"], ["bvh2usd", "--help"]):
                seconds = _wall(exe + args, 5)
                rows.append(
                    (
                        f"usdanim {' '.join(args)} (subprocess)",
                        seconds,
                        "python -c pass",
                        bare,
                        "target well under 0.5 s",
                    )
                )

        if "bvh2usd" in selected:
            # bvh2usd's floor: the interpreter importing what every .usdc writer needs
            floor = _wall([sys.executable, "-c", "import numpy; from pxr import Usd, UsdSkel"], 3)
            units.append(unit())
            u = (units[-2] + units[-1]) / 2
            rows.append(
                (
                    "floor: python -c 'import numpy; from pxr import Usd, UsdSkel' (subprocess)",
                    floor,
                    "bvhio.readAsBvh = 1 unit",
                    u,
                    f"{floor / u:.2f} units: below it no bvh2usd can go",
                )
            )
            command(
                "usdanim bvh2usd 10k frames -> .usdc",
                ["bvh2usd", str(bvh_path), "-o", str(tmp / "walk10k.usdc"), "--units", "cm", "-q"],
                0.5,
                "writing the BVH file",
                repeat=2,
            )
        if "fit" in selected:
            width, height = FIT_SIZE
            sample = render_sample(SampleParams(width=width, height=height))
            pic, mask, joints = tmp / "pic.png", tmp / "pic_mask.png", tmp / "pic_joints.json"
            sample.save(pic, mask, joints)
            (tmp / "fit_mask").mkdir()
            (tmp / "fit_rect").mkdir()
            mp = width * height / 1e6
            command(
                f"usdanim fit {width}x{height} ({mp:.1f} MP) --mask --joints",
                ["fit", "--image", str(pic), "--mask", str(mask), "--joints", str(joints)]
                + ["-o", str(tmp / "fit_mask" / "c.usda"), "-q"],
                4.0,
                "the cut-out (its mask is given) and the joints' detection",
            )
            from usdanim.app.demo import _sample_rect

            x, y, w, h = _sample_rect(sample.mask)
            command(
                f"usdanim fit {width}x{height} ({mp:.1f} MP) --rect --joints (GrabCut)",
                ["fit", "--image", str(pic), "--rect", f"{x},{y},{w},{h}", "--joints", str(joints)]
                + ["-o", str(tmp / "fit_rect" / "c.usda"), "-q"],
                4.0,
                "the joints' detection (they are given)",
            )

        if "demo" in selected:
            command("usdanim demo", ["demo", "-o", str(tmp / "demo"), "-q"], 15.0, "nothing")
        if "render" in selected:
            if "demo" not in selected:  # render draws the demo's walk.usda: made, not timed
                _in_process(["demo", "-o", str(tmp / "demo"), "-q"])
            walk_usda = tmp / "demo" / "walk.usda"
            command(
                "usdanim render 100 frames 512x768 over the plate -> .mp4",
                ["render", str(walk_usda), "-o", str(tmp / "walk100.mp4"), "--frames", "0:99"]
                + ["-q"],
                5.0,
                "the fit and animate that make walk.usda (the demo's)",
            )
    return rows


if __name__ == "__main__":
    sys.path.insert(0, os.path.dirname(__file__))
    for row in run():
        print(row)
