"""``usdanim batch``: many picture x motion jobs on Dask, on one machine or a cluster."""

from __future__ import annotations

import argparse
import contextlib
import logging
import os
import sys

from usdanim.commands._types import nonempty_path, whole_number

NAME = "batch"
HELP = "run a table of picture x motion jobs (fit, animate, render ...) on Dask, resumably"
EXAMPLES = """\
  usdanim batch jobs.csv -o out/                       # a local cluster, one worker per core
  usdanim batch jobs.yaml -o out/ --workers 2 --dashboard
  usdanim batch jobs.csv -o /shared/out/ --scheduler tcp://render01:8786

JOBS is a CSV table with a header row (or a YAML list of mappings with the same
keys), one job a row: picture (required), mask, rect (x,y,w,h), joints, template,
bvh (several joined by ;), steps (cutout, fit, animate, render, export joined by ;;
default fit;animate;render), name (the job's folder; default the picture's stem)
and the steps' options: kind, weights, force (fit); fps, start, end, in_place,
ground_mode (animate); render (sheet, mp4 or gif), size (WxH), frames (render).
An empty cell is "not given"; paths are relative to the jobs file; an unknown
column or a bad value is one error naming the file, line and column.

Each job writes OUT/<name>/ (character.usda and its files, <motion>.usdc,
<motion>_sheet.png, <motion>.glb, and job.json: its key - the hashes of its
inputs, its options and usdanim's version - and its outputs' hashes). The folder
goes into place whole when every step succeeded. A rerun skips the jobs whose
folder is done and valid for the same key. A failed job is reported and the
others go on; a worker lost mid-job means its job runs again on another. The run
ends with OUT/report.csv, report.json and report.html (a contact sheet of the
jobs), a summary line, and exit 1 if any job failed. Ctrl-C stops it cleanly:
the jobs that finished stay, the report says which.

Cluster: by default a Dask LocalCluster of --workers processes. --scheduler (or
DASK_SCHEDULER_ADDRESS) uses a running one (`dask scheduler`, `dask worker ADDR`
on each machine, usdanim installed there, OUT and the inputs on storage every
machine sees at the same path). --dashboard serves Dask's dashboard (needs bokeh)."""

log = logging.getLogger("usdanim.commands.batch")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("jobs", type=nonempty_path, metavar="JOBS", help="jobs table (.csv, .yaml)")
    parser.add_argument(
        "-o", "--output", required=True, type=nonempty_path, metavar="OUT",
        help="output folder (created if missing): one folder per job and the reports",
    )  # fmt: skip
    parser.add_argument(
        "--workers", type=whole_number(1, 512), metavar="N",
        help="worker processes of the local cluster (default: the machine's cores)",
    )  # fmt: skip
    parser.add_argument(
        "--scheduler", metavar="ADDRESS",
        help="a running Dask scheduler (tcp://host:8786; default $DASK_SCHEDULER_ADDRESS, "
        "else a local cluster)",
    )  # fmt: skip
    parser.add_argument(
        "--dashboard", action="store_true",
        help="serve Dask's dashboard (local cluster: http://localhost:8787/status)",
    )  # fmt: skip


def run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from usdanim import __version__
    from usdanim.app.batch_report import rows, summary, write_report
    from usdanim.app.dask_batch import Outcome, run_jobs, scheduler_address
    from usdanim.app.jobs import read_jobs
    from usdanim.errors import InputError
    from usdanim.progress import progress

    out = Path(args.output)
    if out.exists() and not out.is_dir():
        raise InputError("-o must be a folder, not a file", path=out)
    jobs = read_jobs(args.jobs)
    address = scheduler_address(args.scheduler)
    if args.workers is not None and address:
        given = "--scheduler" if args.scheduler else "DASK_SCHEDULER_ADDRESS"
        raise InputError(f"--workers sizes the local cluster; with {given} leave it out")
    workers = args.workers or max(1, min(os.cpu_count() or 1, len(jobs)))
    outcome = Outcome()
    running: list[bool] = []

    def started(outcome: Outcome, pending: int) -> None:
        running.append(True)
        if pending and not args.quiet:
            print(f"batch: {pending} of {len(jobs)} jobs to run on {outcome.cluster}")
        if outcome.dashboard:
            print(f"batch: Dask dashboard at {outcome.dashboard}")

    results = run_jobs(jobs, out, __version__, workers=workers, scheduler=address,
                       dashboard=args.dashboard, outcome=outcome, started=started)  # fmt: skip
    interrupted = True
    files = {"html": out / "report.html"}
    try:
        with contextlib.closing(results):
            for result in progress(results, total=len(jobs), desc=NAME):
                if result.status == "done" and not result.reused:
                    log.info("%s: done in %.1f s", result.name, result.seconds)
                elif result.status == "failed" and result.detail:
                    log.debug("%s", result.detail)
        interrupted = False
    finally:
        if running:  # the report of what finished, after an interrupt too
            files = write_report(out, jobs, outcome.results, source=str(args.jobs),
                                 cluster=outcome.cluster)  # fmt: skip
            if interrupted and not args.quiet:
                counts = summary(rows(jobs, outcome.results))
                print(f"batch: stopped; {counts['done']} done -> {files['html']}")
    table = rows(jobs, outcome.results)
    for row in table:
        if row["status"] == "failed":
            print(f"usdanim batch: error: {row['job']}: {row['error']}", file=sys.stderr)
    counts = summary(table)
    if not args.quiet:
        print(
            f"batch: {counts['done']} done, {counts['failed']} failed of {counts['jobs']} jobs "
            f"({counts['reused']} reused) -> {files['html']}"
        )
    return 1 if counts["failed"] else 0
