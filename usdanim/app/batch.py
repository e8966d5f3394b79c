"""One batch runner for every batch command (``bvh2usd`` and ``fit`` on several inputs).

A batch is a plan of items, each run to one result that carries its ``error``
(the one-line message of a failure, naming the file; None on success) and
``detail`` (a traceback for an unexpected error, a bug; else None):

- :func:`guarded` runs one item's work, turning its failure into that line;
- :func:`run_batch` runs every item, in this process or in spawned worker
  processes (:mod:`usdanim.app.workers`), yielding results as items finish;
- :func:`collect` drains them behind a progress bar and puts them in plan order;
- :func:`report_failures` prints one ``usdanim CMD: error: ...`` line per failed
  item and gives the exit status.

A failed item never stops the others.
"""

from __future__ import annotations

import logging
import sys
from collections.abc import Callable, Iterable, Iterator, Sequence
from typing import Any, Protocol, TypeVar

from usdanim.errors import InputError, UsdanimError
from usdanim.progress import progress

__all__ = [
    "ItemResult",
    "check_jobs",
    "in_process",
    "guarded",
    "run_batch",
    "collect",
    "report_failures",
]

log = logging.getLogger(__name__)

T = TypeVar("T")


class ItemResult(Protocol):
    """What every batch item's result has."""

    @property
    def error(self) -> str | None: ...

    @property
    def detail(self) -> str | None: ...


R = TypeVar("R", bound=ItemResult)


def check_jobs(jobs: int) -> None:
    """InputError unless ``jobs`` (worker processes) is at least 1."""
    if jobs < 1:
        raise InputError(f"jobs must be at least 1, got {jobs}", element="jobs")


def in_process(jobs: int, n_items: int) -> bool:
    """Whether :func:`run_batch` runs the items in this process (no workers are worth it)."""
    return jobs == 1 or n_items < 2


def guarded(
    work: Callable[[], T], where: object, error_line: Callable[[UsdanimError], str] = str
) -> tuple[T | None, str | None, str | None]:
    """``(work(), None, None)``, or for a failure ``(None, line, detail)``.

    A :class:`~usdanim.errors.UsdanimError` (bad input, a write that failed) gives
    ``error_line(exc)`` and no detail; any other exception is a bug, reported as
    ``"<where>: internal error: <exc!r>"`` with its traceback as the detail.
    """
    try:
        return work(), None, None
    except UsdanimError as exc:
        return None, error_line(exc), None
    except Exception as exc:  # a bug: report it with the file, keep the traceback
        import traceback

        return None, f"{where}: internal error: {exc!r}", traceback.format_exc()


def run_batch(
    task: Callable[..., R],
    calls: Sequence[tuple],
    *,
    jobs: int = 1,
    local: Callable[..., R] | None = None,
    setup: Callable[..., None] | None = None,
    setup_args: tuple = (),
) -> Iterator[R]:
    """``task(*args)`` for every ``args`` of ``calls``, results yielded as items finish.

    With ``jobs == 1`` or fewer than two calls, in this process and in plan order,
    by ``local`` when given (e.g. a closure over what this process already loaded),
    else ``task``. Otherwise in ``jobs`` spawned worker processes, where
    ``setup(*setup_args)`` runs once in each first; ``task`` and ``setup`` must then
    be module-level functions (they are pickled). InputError for ``jobs < 1``.
    """
    check_jobs(jobs)
    if in_process(jobs, len(calls)):
        run = local or task
        return (run(*args) for args in calls)
    from usdanim.app.workers import run_in_workers

    return run_in_workers(task, calls, jobs, setup=setup, setup_args=setup_args)


def collect(
    results: Iterable[R],
    *,
    total: int,
    desc: str,
    order: Callable[[R], Any],
    done: Callable[[R], None] | None = None,
) -> list[R]:
    """Every result, drained behind a progress bar (``desc``, ``total`` items), in plan
    order (sorted by ``order``). As each finishes: ``done(result)`` for a success (to log
    what it wrote, package it); a failure's traceback (a bug) is logged at debug level."""
    out = []
    for result in progress(results, total=total, desc=desc):
        out.append(result)
        if result.error is not None:
            if result.detail:
                log.debug("%s", result.detail)
        elif done is not None:
            done(result)
    out.sort(key=order)
    return out


def report_failures(results: Iterable[ItemResult], command: str) -> int:
    """Print ``usdanim <command>: error: <line>`` on stderr for each failed result, in
    the given order; the exit status: 1 if any item failed, else 0."""
    failed = [r for r in results if r.error is not None]
    for result in failed:
        print(f"usdanim {command}: error: {result.error}", file=sys.stderr)
    return 1 if failed else 0
