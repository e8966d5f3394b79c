"""The ``usdanim`` command line: thin subcommands over the Python API.

Exit codes: 0 success, 1 input or processing error (one line on stderr, no
traceback), 2 usage error (argparse), 130 interrupted.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import sys
from collections.abc import Sequence

from usdanim import __version__
from usdanim.errors import UsdanimError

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
)

EXIT_OK, EXIT_ERROR, EXIT_USAGE, EXIT_INTERRUPTED = 0, 1, 2, 130


class _Formatter(argparse.RawDescriptionHelpFormatter):
    pass


def build_parser() -> argparse.ArgumentParser:
    """The argparse parser with every subcommand registered."""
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
        module = importlib.import_module(f"usdanim.commands.{name}")
        p = sub.add_parser(
            module.NAME,
            help=module.HELP,
            description=module.HELP,
            epilog="example:\n" + module.EXAMPLES.rstrip(),
            formatter_class=_Formatter,
        )
        verbosity = p.add_mutually_exclusive_group()
        verbosity.add_argument("-q", "--quiet", action="store_true", help="only print errors")
        verbosity.add_argument(
            "-v", "--verbose", action="count", default=0, help="more detail (-vv for debug)"
        )
        module.add_arguments(p)
        p.set_defaults(_run=module.run)
    return parser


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


def main(argv: Sequence[str] | None = None) -> int:
    """Run the CLI with ``argv`` (default: ``sys.argv[1:]``) and return the exit code."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # argparse exits 2 on usage errors and 0 on --help
        return int(exc.code or 0)
    if args.command is None:
        parser.print_help()
        return EXIT_USAGE
    saved = _configure_logging(args.quiet, args.verbose)
    from usdanim import progress

    progress.set_enabled(not args.quiet)
    try:
        return int(args._run(args) or 0)
    except UsdanimError as exc:
        print(f"usdanim {args.command}: error: {exc}", file=sys.stderr)
        return EXIT_ERROR
    except KeyboardInterrupt:
        print(f"usdanim {args.command}: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    finally:
        # main() may run inside a host program (or a test): leave its logging as it was.
        logger = logging.getLogger("usdanim")
        logger.handlers[:], level, logger.propagate = saved
        logger.setLevel(level)
        progress.set_enabled(True)
