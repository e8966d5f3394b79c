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
- a rerun with every job done (the keys hashed, every output's hash checked; no
  cluster is started), per job.

Run: ``python tools/bench.py batch`` (or ``python benchmarks/bench_batch.py``).
"""

from __future__ import annotations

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
        one, results = _batch(jobs, root / "out1", 1)
        own = sum(r.seconds for r in results)
        two, _ = _batch(jobs, root / "out2", 2)
        t = time.perf_counter()
        again, reused = _batch(jobs, root / "out2", 2)
        assert all(r.reused for r in reused)
        what = f"{N_JOBS} jobs fit;animate (sample picture, built-in template, walk 25 frames)"
        rows.append((f"batch, 1 worker: {what}", one, None, None, ""))
        rows.append((f"batch, 2 workers: {what}", two, "1 worker", one, "target >= 1.6x"))
        rows.append(
            (
                "  engine overhead per job (1 worker: wall - jobs' own time) / 8",
                (one - own) / N_JOBS,
                None,
                None,
                f"jobs' own time {own / N_JOBS:.2f} s each",
            )
        )
        rows.append(("  rerun, all done: per job (keys, output hashes)", again / N_JOBS,
                     None, None, f"{time.perf_counter() - t:.2f} s in all"))  # fmt: skip
    return rows


if __name__ == "__main__":
    for row in run():
        print(row)
