"""``usdanim batch``'s report: ``report.csv``, ``report.json`` and ``report.html`` in OUT.

One row per job of the jobs file, in its order, with the columns of :data:`COLUMNS`:

- ``job`` (its folder under OUT), ``line`` (in the jobs file), ``status`` (``done``,
  ``failed``, or ``stopped`` for a job a Ctrl-C left unrun), ``error`` (a failure's
  one line, ``STEP: FILE: what is wrong``), ``seconds`` (the job's time on its
  worker; an earlier run's when reused), ``reused`` (done by an earlier run: not
  redone), ``worker``;
- ``picture``, ``bvh`` (``;``-joined), ``steps`` (``;``-joined);
- the fit's quality record: ``iou`` (contour IoU through the camera), ``stretch``
  (share of edges torn past 2x in the test walk), ``joint_residual``, ``distortion``,
  ``gate`` (``pass``, ``refused`` or ``forced``);
- ``thumbnail`` and ``outputs`` (``;``-joined), relative to OUT; ``key``.

``report.json`` holds the same rows (numbers as numbers, lists as lists, a bug's
traceback as ``detail``) under ``"jobs"``, with a ``"summary"``; ``report.html`` is a
contact sheet: each job's thumbnail (its render's contact sheet, else the fit overlay)
with its row. The three files go into place together (:mod:`usdanim.fileio`).
"""

from __future__ import annotations

import csv
import html
import io
import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from usdanim.app.batch_job import JobResult
from usdanim.app.jobs import Job

__all__ = ["COLUMNS", "rows", "summary", "write_report"]

COLUMNS = (
    "job", "line", "status", "error", "seconds", "reused", "worker", "picture", "bvh", "steps",
    "iou", "stretch", "joint_residual", "distortion", "gate", "thumbnail", "outputs", "key",
)  # fmt: skip


def rows(jobs: Sequence[Job], results: Sequence[JobResult]) -> list[dict[str, Any]]:
    """One row per job (plan order); a job without a result is ``stopped``."""
    by_name = {r.name: r for r in results}
    out = []
    for job in jobs:
        r = by_name.get(job.name)
        q = r.quality if r is not None else {}
        gate = q.get("gate")
        out.append(
            {
                "job": job.name,
                "line": job.line,
                "status": r.status if r is not None else "stopped",
                "error": (r.error or "") if r is not None else "",
                "seconds": r.seconds if r is not None else None,
                "reused": bool(r.reused) if r is not None else False,
                "worker": r.worker if r is not None else "",
                "picture": str(job.picture),
                "bvh": [str(p) for p in job.bvh],
                "steps": list(job.steps),
                "iou": q.get("iou"),
                "stretch": q.get("stretch"),
                "joint_residual": q.get("joint_residual"),
                "distortion": q.get("distortion"),
                "gate": gate,
                "thumbnail": r.thumbnail if r is not None else None,
                "outputs": list(r.outputs) if r is not None else [],
                "key": r.key if r is not None else "",
                "detail": r.detail if r is not None else None,
            }
        )
    return out


def summary(table: Sequence[dict[str, Any]]) -> dict[str, int]:
    """Counts: jobs, done, failed, stopped, reused."""
    count = {"jobs": len(table), "done": 0, "failed": 0, "stopped": 0}
    for row in table:
        count[row["status"]] += 1
    count["reused"] = sum(bool(row["reused"]) for row in table)
    return count


def _cell(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, list):
        return ";".join(str(v) for v in value)
    return str(value)


def _csv(table: Sequence[dict[str, Any]]) -> str:
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(COLUMNS)
    for row in table:
        writer.writerow([_cell(row[c]) for c in COLUMNS])
    return buf.getvalue()


def _html(table: Sequence[dict[str, Any]], counts: dict[str, int], title: str) -> str:
    e = html.escape
    cards = []
    for row in table:
        thumb = (f'<img src="{e(row["thumbnail"])}" alt="{e(row["job"])}">'
                 if row["thumbnail"] else '<div class="none">no picture</div>')  # fmt: skip
        q = ""
        if row["iou"] is not None:
            q = f"IoU {row['iou']:.3f}, stretch {row['stretch']:.1%}, gate {e(str(row['gate']))}"
        seconds = "" if row["seconds"] is None else f"{row['seconds']:.1f} s"
        reused = " (reused)" if row["reused"] else ""
        links = " ".join(f'<a href="{e(p)}">{e(Path(p).name)}</a>' for p in row["outputs"])
        cards.append(
            f'<div class="job {e(row["status"])}">{thumb}<h2>{e(row["job"])}</h2>'
            f'<p class="status">{e(row["status"])}{reused} {seconds}</p>'
            f'<p class="error">{e(row["error"])}</p><p>{q}</p>'
            f'<p class="files">{links}</p></div>'
        )
    head = (f"{counts['done']} done, {counts['failed']} failed, {counts['stopped']} stopped "
            f"of {counts['jobs']} jobs ({counts['reused']} reused)")  # fmt: skip
    style = (
        "body{font-family:sans-serif;margin:1em}.jobs{display:flex;flex-wrap:wrap;gap:12px}"
        ".job{width:280px;border:2px solid #8a8;padding:6px}.job.failed{border-color:#c44}"
        ".job.stopped{border-color:#aaa}.job img{max-width:100%}.error{color:#a22}"
        "h2{font-size:1em;margin:.3em 0}p{margin:.2em 0;font-size:.85em}"
        ".none{height:120px;background:#eee}"
    )
    return (
        f'<!DOCTYPE html>\n<html><head><meta charset="utf-8"><title>{e(title)}</title>'
        f"<style>{style}</style></head><body><h1>{e(title)}</h1><p>{e(head)}</p>"
        f'<div class="jobs">{"".join(cards)}</div></body></html>\n'
    )


def write_report(
    out: Path, jobs: Sequence[Job], results: Sequence[JobResult], *, source: str, cluster: str
) -> dict[str, Path]:
    """Write the three reports into ``out``; returns them by format."""
    from usdanim.fileio import atomic_output, transaction

    table = rows(jobs, results)
    counts = summary(table)
    files = {k: out / f"report.{k}" for k in ("csv", "json", "html")}
    data = {"jobs_file": source, "cluster": cluster, "summary": counts, "columns": list(COLUMNS),
            "jobs": table}  # fmt: skip
    texts = {
        "csv": _csv(table),
        "json": json.dumps(data, indent=2) + "\n",
        "html": _html(table, counts, f"usdanim batch: {Path(source).name}"),
    }
    with transaction():
        for kind, path in files.items():
            with atomic_output(path) as staged:
                staged.write_text(texts[kind], encoding="utf-8")
    return files
