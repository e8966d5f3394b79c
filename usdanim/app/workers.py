"""Worker processes for the batch commands (``bvh2usd`` and ``fit`` on folders).

Workers are *spawned* (not forked), so no USD or OpenCV thread state is
copied into them, and log usdanim's records to stderr at the parent's level
with the CLI's format. Results come back as tasks finish; each carries its own
place in the plan, so callers report in plan order.
"""

from __future__ import annotations

import contextlib
import logging
import os
from collections.abc import Callable, Iterator, Sequence
from typing import Any

__all__ = ["log_to_stderr", "run_in_child", "run_in_workers"]


def log_to_stderr(level: int) -> None:
    """usdanim's log to stderr at ``level``, formatted like the CLI's (in a worker)."""
    handler = logging.StreamHandler()
    handler.setFormatter(logging.Formatter("usdanim: %(levelname)s: %(message)s"))
    root = logging.getLogger("usdanim")
    root.handlers[:] = [handler]
    root.setLevel(level)
    root.propagate = False


def _interrupt_on_signals() -> None:
    """SIGTERM / SIGHUP in a worker raise Interrupted (once), so its item's output
    transaction removes what it staged (the parent terminates workers when it stops)."""
    import signal

    from usdanim.errors import Interrupted

    def handler(signum, frame):
        if _FIRED:
            return
        _FIRED.append(signum)
        if not _BUSY:  # idle between items: nothing staged, leave without a traceback
            os._exit(128 + signum)
        raise Interrupted(signum)

    for name in ("SIGTERM", "SIGHUP"):
        if hasattr(signal, name):
            signal.signal(getattr(signal, name), handler)


_BUSY: list[bool] = []  # non-empty while a worker runs an item
_FIRED: list[int] = []  # the signal that stops this worker, once it came


def _run_task(task: Callable[..., Any], *args: Any) -> Any:
    if _FIRED:  # stopping: items queued before the stop are not started
        from usdanim.errors import Interrupted

        raise Interrupted(_FIRED[0])
    _BUSY.append(True)
    try:
        return task(*args)
    finally:
        _BUSY.clear()


def _start_worker(level: int, setup: Callable[..., None] | None, args: tuple) -> None:
    _interrupt_on_signals()
    log_to_stderr(level)
    if setup is not None:
        setup(*args)


def run_in_workers(
    task: Callable[..., Any],
    calls: Sequence[tuple],
    jobs: int,
    *,
    setup: Callable[..., None] | None = None,
    setup_args: tuple = (),
) -> Iterator[Any]:
    """``task(*args)`` for every ``args`` in ``calls`` in ``jobs`` spawned processes,
    yielded as they finish. ``setup(*setup_args)`` runs once in each worker first.
    ``task`` and ``setup`` must be module-level functions (they are pickled)."""
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor, as_completed

    context = multiprocessing.get_context("spawn")
    level = logging.getLogger("usdanim").getEffectiveLevel()
    with ProcessPoolExecutor(
        max_workers=max(1, min(jobs, len(calls))),
        mp_context=context,
        initializer=_start_worker,
        initargs=(level, setup, setup_args),
    ) as pool:
        futures = [pool.submit(_run_task, task, *args) for args in calls]
        try:
            for future in as_completed(futures):
                yield future.result()
        except BaseException:
            for future in futures:
                future.cancel()
            # stop the items in progress too: each removes its staged files (see above)
            for proc in list((getattr(pool, "_processes", None) or {}).values()):
                with contextlib.suppress(Exception):  # already gone
                    proc.terminate()
            raise


def _start_child(level: int) -> None:
    import signal

    # Ctrl-C reaches the whole process group: the parent handles it (and kills this child)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    log_to_stderr(level)


def run_in_child(task: Callable[..., Any], *args: Any) -> Any:
    """``task(*args)`` in a spawned process; its result (or exception) comes back.

    For a long computation that writes no file: most of its time is in C calls
    (pymeshlab, SuperLU), where the process would not see a signal for seconds.
    Here the parent only waits, so SIGINT / SIGTERM / SIGHUP (the CLI's
    ``Interrupted``) arrive at once; the child is then killed outright (nothing
    of its is staged) and the exception goes on. ``task`` must be module-level.
    """
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    level = logging.getLogger("usdanim").getEffectiveLevel()
    pool = ProcessPoolExecutor(
        max_workers=1,
        mp_context=multiprocessing.get_context("spawn"),
        initializer=_start_child,
        initargs=(level,),
    )
    try:
        return pool.submit(task, *args).result()
    except BaseException:
        for proc in list((getattr(pool, "_processes", None) or {}).values()):
            with contextlib.suppress(Exception):  # already gone
                proc.kill()
        raise
    finally:
        pool.shutdown(wait=True, cancel_futures=True)
