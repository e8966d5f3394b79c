"""``usdanim batch``'s engine: jobs on Dask distributed, a local cluster or a given one.

:func:`run_jobs` plans, skips and runs the jobs of a jobs file:

1. removes the work folders a stopped or killed run left in OUT
   (:func:`usdanim.app.batch_job.sweep_work_folders`);
2. keys every job (:func:`usdanim.app.jobs.job_key`) and keeps, without running it,
   each job whose folder holds a valid manifest of the same key;
3. runs the others on a Dask cluster: a ``LocalCluster`` of ``workers`` processes
   (one thread each) by default, or the scheduler at ``scheduler`` (or Dask's
   ``DASK_SCHEDULER_ADDRESS`` / ``scheduler-address`` setting), by the same code:
   one task per job (:func:`usdanim.app.batch_job.run_job`), ``retries`` for an
   exception that escapes a task, and Dask's own rescheduling when a worker is lost
   mid-job (the job runs again elsewhere; the lost one leaves only its work folder);
4. yields the results as jobs finish (the caller shows a progress bar); at the end
   :attr:`Outcome.results` holds them in plan order.

On Ctrl-C or a signal (the CLI's ``Interrupted``) the futures are cancelled, the local
cluster is closed, the work folders are removed and the exception goes on, with the
results so far in :attr:`Outcome.results` for the report.

Dask is imported here only, when a batch runs: the single commands never load it.
"""

from __future__ import annotations

import logging
import os
from collections.abc import Callable, Generator
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from usdanim.app.batch_job import JobResult, reused_result, run_job, sweep_work_folders
from usdanim.app.jobs import Job, job_key
from usdanim.errors import InputError

__all__ = ["Outcome", "run_jobs", "scheduler_address"]

log = logging.getLogger(__name__)

#: Times an exception escaping a job's task is retried (a job's own errors never escape).
RETRIES = 1


@dataclass
class Outcome:
    """The results so far (plan order once finished), and where the jobs ran."""

    results: list[JobResult] = field(default_factory=list)
    cluster: str = ""
    dashboard: str | None = None


def scheduler_address(given: str | None) -> str | None:
    """``given``, else Dask's ``scheduler-address`` setting (``DASK_SCHEDULER_ADDRESS``)."""
    if given:
        return given
    env = os.environ.get("DASK_SCHEDULER_ADDRESS")
    if env:
        return env
    import dask

    value = dask.config.get("scheduler-address", None) or dask.config.get("scheduler_address", None)
    return str(value) if value else None


def _client(workers: int, address: str | None, dashboard: bool):
    """(client, cluster or None, description, dashboard link)."""
    from distributed import Client, LocalCluster

    if address is not None:
        try:
            client = Client(address, timeout="10s", set_as_default=False)
        except (OSError, TimeoutError) as exc:
            raise InputError(
                f"cannot reach the Dask scheduler ({exc}); start one with `dask scheduler` "
                "and its workers with `dask worker ADDRESS`, or leave --scheduler out to run "
                "on this machine",
                element=address,
            ) from None
        n = len(client.scheduler_info().get("workers", {}))
        return client, None, f"scheduler {address} ({n} workers)", _link(client, dashboard)
    if dashboard:
        import importlib.util

        if importlib.util.find_spec("bokeh") is None:  # the dashboard's web pages
            raise InputError(
                "the dashboard needs bokeh (pip install 'bokeh>=3.1'); or leave --dashboard out"
            )
    cluster = LocalCluster(
        n_workers=workers,
        threads_per_worker=1,
        processes=True,
        dashboard_address=":8787" if dashboard else None,
        silence_logs=logging.ERROR,
    )
    client = Client(cluster, set_as_default=False)
    return client, cluster, f"a local cluster of {workers} workers", _link(client, dashboard)


def _link(client, dashboard: bool) -> str | None:
    return str(client.dashboard_link) if dashboard else None


def _future_error(future) -> str:
    exc = future.exception()
    name = type(exc).__name__
    if name == "KilledWorker":
        return "its worker was lost on every try (KilledWorker); see the workers' logs"
    text = str(exc).strip().splitlines()
    return f"internal error: {name}: {text[0] if text else ''}".rstrip(": ")


def run_jobs(
    jobs: list[Job],
    out: Path,
    version: str,
    *,
    workers: int = 1,
    scheduler: str | None = None,
    dashboard: bool = False,
    outcome: Outcome,
    started: Callable[[Outcome, int], None] | None = None,
) -> Generator[JobResult, None, None]:
    """Run ``jobs`` into ``out`` (module notes), yielding each result as its job finishes
    or is found done; ``outcome`` collects them (read it after an interrupt; sorted in
    plan order at the end). ``started(outcome, pending)`` is called once the cluster is
    up. Close the iterator (``contextlib.closing``) if you stop before its end.
    """
    keys = {job.name: job_key(job, version) for job in jobs}
    pending, reused = [], []
    for job in jobs:
        earlier = reused_result(job, keys[job.name], out)
        if earlier is None:
            pending.append(job)
        else:
            reused.append(earlier)
    by_key: dict[str, Job] = {}
    level = logging.getLogger("usdanim").getEffectiveLevel()
    client = cluster = None
    futures: list[Any] = []
    try:
        if pending:  # a cluster that cannot start is an error before anything is written
            address = scheduler_address(scheduler)
            client, cluster, outcome.cluster, outcome.dashboard = _client(
                workers, address, dashboard
            )
        out.mkdir(parents=True, exist_ok=True)
        swept = sweep_work_folders(out)
        if swept:
            log.info("removed %d work folder(s) a stopped run left in %s", swept, out)
        if started is not None:
            started(outcome, len(pending))
        for earlier in reused:
            outcome.results.append(earlier)
            yield earlier
        if pending:
            from distributed import as_completed

            assert client is not None

            for job in pending:
                task = f"usdanim-job-{job.name}-{keys[job.name][:16]}"
                by_key[task] = job
                futures.append(
                    client.submit(
                        run_job,
                        job,
                        keys[job.name],
                        str(out.resolve()),
                        version,
                        level,
                        key=task,
                        pure=False,
                        retries=RETRIES,
                    )  # fmt: skip
                )
            for future in as_completed(futures, loop=client.loop):
                job = by_key[future.key]
                if future.status == "finished":
                    result = future.result()
                else:
                    result = JobResult(job.index, job.name, keys[job.name], "failed",
                                       error=_future_error(future))  # fmt: skip
                future.release()
                outcome.results.append(result)
                yield result
    finally:
        if client is not None:
            if futures:
                client.cancel(futures, force=True)
            client.close()
        if cluster is not None:
            cluster.close()
        if client is not None:
            sweep_work_folders(out)
            # a job that finished while the cluster closed (after an interrupt) is done too
            have = {r.name for r in outcome.results}
            for job in pending:
                if job.name not in have:
                    late = reused_result(job, keys[job.name], out)
                    if late is not None:
                        outcome.results.append(replace(late, reused=False))
    outcome.results.sort(key=lambda r: r.index)
