"""The ``usdanim`` command line: thin subcommands over the Python API.

Exit codes: 0 success, 1 input, output or processing error (one line on
stderr, no traceback), 2 usage error (argparse), 130 interrupted (SIGINT),
143 terminated (SIGTERM), 129 hung up (SIGHUP). Every file a run writes goes
into place together at its end, or none does (:mod:`usdanim.fileio`).
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import logging
import signal
import sys
import threading
from collections.abc import Iterator, Sequence

from usdanim import __version__
from usdanim.errors import Interrupted, OutputError, UsdanimError, os_reason

__all__ = ["main", "build_parser", "COMMANDS"]

# Subcommand modules under usdanim.commands, in the order --help lists them.
COMMANDS: tuple[str, ...] = (
    "demo",
    "bvh2usd",
    "usd2bvh",
    "template",
    "cutout",
    "joints",
    "fit",
    "animate",
    "render",
    "validate",
    "export",
    "batch",
    "blender-import",
)

EXIT_ERROR, EXIT_USAGE = 1, 2


class _Formatter(argparse.RawDescriptionHelpFormatter):
    pass


def build_parser(only: str | None = None) -> argparse.ArgumentParser:
    """The argparse parser with every subcommand registered.

    ``only``: the name of the one subcommand whose options are added (the others keep
    their name, help and epilog, so ``usdanim --help`` reads the same); what
    :func:`main` uses when the first argument names a command, since adding every
    command's options costs a bvh2usd run about 20 ms.
    """
    parser = argparse.ArgumentParser(
        prog="usdanim",
        description="Bring characters in pictures to life, in USD.",
        formatter_class=_Formatter,
        epilog="Run 'usdanim COMMAND --help' for a command's options and an example.\n"
        "Exit codes: 0 ok, 1 input or processing error, 2 usage error.",
    )
    parser.add_argument("--version", action="version", version=f"usdanim {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMANDS:
        module = importlib.import_module(f"usdanim.commands.{name.replace('-', '_')}")
        p = sub.add_parser(
            module.NAME,
            help=module.HELP,
            description=module.HELP,
            epilog="example:\n" + module.EXAMPLES.rstrip(),
            formatter_class=_Formatter,
        )
        if only is not None and only != module.NAME:
            continue
        verbosity = p.add_mutually_exclusive_group()
        verbosity.add_argument("-q", "--quiet", action="store_true", help="only print errors")
        verbosity.add_argument(
            "-v", "--verbose", action="count", default=0, help="more detail (-vv for debug)"
        )
        module.add_arguments(p)
        p.set_defaults(_run=module.run)
    return parser


def _os_error_line(exc: OSError, where: str) -> str:
    import errno

    reason = os_reason(exc)
    if exc.errno in (errno.ENOENT, errno.EACCES, errno.EISDIR, errno.ENOTDIR):
        return f"{where}: {reason}"
    return str(OutputError(where, reason or str(exc)))


def _configure_logging(quiet: bool, verbose: int) -> tuple[list, int, bool]:
    """Send usdanim's log to stderr at the chosen level; return the state to restore."""
    levels = (logging.WARNING, logging.INFO, logging.DEBUG)
    level = logging.ERROR if quiet else levels[min(verbose, 2)]
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(logging.Formatter("usdanim: %(levelname)s: %(message)s"))
    root = logging.getLogger("usdanim")
    saved = (root.handlers[:], root.level, root.propagate)
    root.handlers[:] = [handler]
    root.setLevel(level)
    root.propagate = False
    return saved


_SIGNALS = ("SIGINT", "SIGTERM", "SIGHUP")


@contextlib.contextmanager
def signals_interrupt() -> Iterator[None]:
    """SIGINT, SIGTERM and SIGHUP raise :class:`Interrupted` (once) in the main thread.

    The exception unwinds the run, so its output transaction removes every
    staged file. Later signals are ignored while that cleanup runs. Outside
    the main thread (a host program's worker) nothing is installed.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    fired: list[int] = []

    def handler(signum, frame):
        if fired:
            return  # already unwinding: let the cleanup finish
        fired.append(signum)
        raise Interrupted(signum)

    saved = {}
    for name in _SIGNALS:
        num = getattr(signal, name, None)
        if num is not None:
            saved[num] = signal.signal(num, handler)
    try:
        yield
    finally:
        for num, old in saved.items():
            signal.signal(num, old)


@contextlib.contextmanager
def diagnostics_to_log() -> Iterator[None]:
    """OpenUSD's diagnostics (TF_WARN, TF_STATUS), Python warnings and third-party
    loggers' records go to usdanim's log at INFO (shown with ``-v``), so that at the
    default verbosity stderr holds only usdanim's own lines."""
    import warnings

    log = logging.getLogger("usdanim.diagnostics")

    def show(message, category, filename, lineno, file=None, line=None):
        log.info("%s: %s", category.__name__, message)

    class Forward(logging.Handler):
        def emit(self, record: logging.LogRecord) -> None:
            if not record.name.startswith("usdanim"):
                log.info("%s: %s", record.name, record.getMessage())

    from usdanim.usd.diagnostics import openusd_diagnostics_to

    root = logging.getLogger()
    forward = Forward()
    saved_show = warnings.showwarning
    warnings.showwarning = show
    root.addHandler(forward)
    try:
        with openusd_diagnostics_to(log):
            yield
    finally:
        warnings.showwarning = saved_show
        root.removeHandler(forward)


def interrupted_exit(exc: KeyboardInterrupt) -> tuple[str, int]:
    """The message and exit status for a signal: 128 + its number (130 for Ctrl-C)."""
    signum = getattr(exc, "signum", signal.SIGINT)
    words = {signal.SIGINT: "interrupted", signal.SIGTERM: "terminated"}
    if hasattr(signal, "SIGHUP"):
        words[signal.SIGHUP] = "hung up"
    return words.get(signum, "interrupted"), 128 + int(signum)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the CLI with ``argv`` (default: ``sys.argv[1:]``) and return the exit code.

    With ``argv`` None - how the ``usdanim`` script and ``python -m usdanim`` call it,
    the process exiting next - the objects the garbage collector tracks are frozen at
    the end (``gc.freeze``), so the interpreter's exit does not walk them again in each
    of its collections: about 0.1 s of CPU once numpy and OpenUSD are loaded (a tenth
    of a 10k-frame bvh2usd). Objects freed by reference counting still are. Not once
    OpenImageIO is loaded: its nanobind bindings count the instances left at exit and
    print every one of them to stderr (tests/test_cutout_cli.py's one-line error).
    """
    try:
        return _main(argv)
    finally:
        if argv is None and "OpenImageIO" not in sys.modules:
            import gc

            gc.freeze()


def _main(argv: Sequence[str] | None) -> int:
    args_list = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser(args_list[0] if args_list and args_list[0] in COMMANDS else None)
    try:
        args = parser.parse_args(args_list)
    except SystemExit as exc:  # argparse exits 2 on usage errors and 0 on --help
        return int(exc.code or 0)
    if args.command is None:
        parser.print_help()
        return EXIT_USAGE
    saved = _configure_logging(args.quiet, args.verbose)
    from usdanim import progress
    from usdanim.fileio import transaction

    progress.set_enabled(not args.quiet)
    try:
        with signals_interrupt(), diagnostics_to_log(), transaction():
            return int(args._run(args) or 0)
    except UsdanimError as exc:
        print(f"usdanim {args.command}: error: {exc}", file=sys.stderr)
        return EXIT_ERROR
    except OSError as exc:  # a write (or read) the commands did not name: name the file
        where = exc.filename or "(unknown file)"
        print(f"usdanim {args.command}: error: {_os_error_line(exc, where)}", file=sys.stderr)
        return EXIT_ERROR
    except KeyboardInterrupt as exc:
        words, status = interrupted_exit(exc)
        print(f"usdanim {args.command}: {words}", file=sys.stderr)
        return status
    finally:
        # main() may run inside a host program (or a test): leave its logging as it was.
        logger = logging.getLogger("usdanim")
        logger.handlers[:], level, logger.propagate = saved
        logger.setLevel(level)
        progress.set_enabled(True)
