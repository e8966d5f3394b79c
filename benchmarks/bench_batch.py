"""``usdanim batch`` on Dask: 8 jobs on 1 and on 2 workers, and the engine's overhead.

The jobs are copies of the sample picture (its mask and joints) on the built-in
template, each ``fit;animate`` with the sample walk (frames 0-24), written in a
temporary folder. Timed once each (a batch is minutes; the figures to read are
the ratio and the overhead):

- the whole batch on a LocalCluster of 1 worker and of 2 workers (cluster start
  included), the peer column being the 1-worker time: the speed-up, target >= 1.6x
  on a 2-core machine;
- the engine's overhead per job: (the 1-worker batch's wall time - the sum of the
  jobs' own times on the worker) / 8, i.e. cluster start, submitting, scheduling,
  pickling and the manifests, shared out over the jobs;
- a job's own time on its worker (fit and animate, no engine) with 1 and with 2
  workers: equal when the machine has a free core per worker; on this shared VM the
  kernel gives each session one share of the CPU (``sched_autogroup``), so under
  other sessions' load two workers each run at about half speed (BENCHMARKS.md);
- a rerun with every job done (the keys hashed, every output's hash checked; no
  cluster is started), per job.

Run: ``python tools/bench.py batch`` (or ``python benchmarks/bench_batch.py``).
"""

from __future__ import annotations

import os
import shutil
import tempfile
import time
from pathlib import Path

N_JOBS = 8
REPO = Path(__file__).resolve().parent.parent


def _jobs(folder: Path) -> Path:
    samples = REPO / "samples"
    for name in ("picture_mask.png", "picture_joints.json", "walk.bvh"):
        shutil.copy(samples / name, folder / name)
    lines = ["picture,mask,joints,bvh,steps,end"]
    for k in range(N_JOBS):
        shutil.copy(samples / "picture.png", folder / f"p{k}.png")
        lines.append(f"p{k}.png,picture_mask.png,picture_joints.json,walk.bvh,fit;animate,24")
    path = folder / "jobs.csv"
    path.write_text("\n".join(lines) + "\n")
    return path


def _batch(jobs_path: Path, out: Path, workers: int) -> tuple[float, list]:
    from usdanim import __version__
    from usdanim.app.dask_batch import Outcome, run_jobs
    from usdanim.app.jobs import read_jobs

    jobs = read_jobs(jobs_path)
    outcome = Outcome()
    t = time.perf_counter()
    for _ in run_jobs(jobs, out, __version__, workers=workers, outcome=outcome):
        pass
    seconds = time.perf_counter() - t
    failed = [r.error for r in outcome.results if r.status != "done"]
    if failed:
        raise RuntimeError(f"benchmark jobs failed: {failed}")
    return seconds, outcome.results


def run() -> list[tuple[str, float, str | None, float | None, str]]:
    rows: list[tuple[str, float, str | None, float | None, str]] = []
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        jobs = _jobs(root)
        load = [os.getloadavg()[0]]
        one, results = _batch(jobs, root / "out1", 1)
        own = sum(r.seconds for r in results)
        load.append(os.getloadavg()[0])
        two, results2 = _batch(jobs, root / "out2", 2)
        own2 = sum(r.seconds for r in results2)
        load.append(os.getloadavg()[0])
        t = time.perf_counter()
        again, reused = _batch(jobs, root / "out2", 2)
        assert all(r.reused for r in reused)
        what = f"{N_JOBS} jobs fit;animate (sample picture, built-in template, walk 25 frames)"
        rows.append((f"batch, 1 worker: {what}", one, None, None,
                     f"load {load[0]:.1f} -> {load[1]:.1f}"))  # fmt: skip
        rows.append((f"batch, 2 workers: {what}", two, "1 worker", one,
                     f"target >= 1.6x; load {load[1]:.1f} -> {load[2]:.1f}"))  # fmt: skip
        rows.append(("  a job's own time on its worker, 1 worker / 2 workers", own / N_JOBS,
                     "2 workers", own2 / N_JOBS, ""))  # fmt: skip
        rows.append(
            (
                "  engine overhead per job (1 worker: wall - jobs' own time) / 8",
                (one - own) / N_JOBS,
                None,
                None,
                "",
            )
        )
        rows.append(("  rerun, all done: per job (keys, output hashes)", again / N_JOBS,
                     None, None, f"{time.perf_counter() - t:.2f} s in all"))  # fmt: skip
    return rows


if __name__ == "__main__":
    for row in run():
        print(row)
