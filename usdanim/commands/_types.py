"""argparse ``type=`` validators shared by the commands: one clear usage error each."""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable

__all__ = [
    "positive_float",
    "bounded_float",
    "frame_number",
    "whole_number",
    "add_jobs",
    "add_arkit",
    "check_arkit",
]


def _float(text: str) -> float:
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None


def positive_float(text: str) -> float:
    """A finite number > 0."""
    value = _float(text)
    if not (value > 0 and math.isfinite(value)):
        raise argparse.ArgumentTypeError(f"must be a positive number: {text!r}")
    return value


def bounded_float(low: float, high: float, what: str) -> Callable[[str], float]:
    """A validator of finite numbers in ``[low, high]`` (absurd values such as 1e300 refused:
    they overflow to inf in the stage); ``what`` names the quantity for the message."""

    def check(text: str) -> float:
        value = _float(text)
        if not (math.isfinite(value) and low <= value <= high):
            raise argparse.ArgumentTypeError(
                f"{what} must be between {low:g} and {high:g}: {text!r}"
            )
        return value

    return check


def frame_number(text: str) -> int:
    """A 0-based frame number."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a frame number: {text!r}") from None
    if value > 10**9:
        raise argparse.ArgumentTypeError(f"frame number too large: {text!r}")
    if value < 0:
        raise argparse.ArgumentTypeError(f"frame numbers start at 0: {text!r}")
    return value


def whole_number(
    low: int, high: int | None = None, *, zero: str | None = None
) -> Callable[[str], int]:
    """A validator of whole numbers in ``[low, high]``; ``zero`` names what 0 means, if allowed."""

    def check(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"not a whole number: {text!r}") from None
        if zero is not None and value == 0:
            return value
        if value < low or (high is not None and value > high):
            if zero is not None:
                want = f"0 ({zero}) or at least {low}"
            elif high is None:
                want = f"at least {low}"
            else:
                want = f"between {low} and {high}"
            raise argparse.ArgumentTypeError(f"must be {want}: {text!r}")
        return value

    return check


def add_jobs(parser: argparse.ArgumentParser, help: str) -> None:
    """The batch commands' ``-j/--jobs N`` option (worker processes, default 1)."""
    parser.add_argument("-j", "--jobs", type=whole_number(1), default=1, metavar="N", help=help)


def add_arkit(parser: argparse.ArgumentParser) -> None:
    """The ``--arkit`` option of every command that writes a ``.usdz`` (usdanim.usd.arkit)."""
    parser.add_argument(
        "--arkit",
        action="store_true",
        help="make every .usdz written an AR Quick Look / ARKit package (usdc root, "
        "guides and fit record left out, PNG/JPEG textures of at most 2048 px)",
    )


def check_arkit(args: argparse.Namespace, folder_usdz: bool = False) -> None:
    """Refuse ``--arkit`` (before any work) when the run writes no ``.usdz``.

    A ``.usdz`` is written for ``--usdz``, an ``-o`` ending in ``.usdz``, or (in
    folder mode, ``folder_usdz``) ``--format usdz``.
    """
    from pathlib import Path

    from usdanim.errors import InputError

    if not getattr(args, "arkit", False):
        return
    if getattr(args, "usdz", False) or Path(args.output).suffix.lower() == ".usdz" or folder_usdz:
        return
    raise InputError(
        "--arkit makes the .usdz outputs AR Quick Look packages, and this run writes none; "
        "add --usdz or write -o OUT.usdz" + (" (or --format usdz)" if "format" in args else "")
    )


def add_cutout_hints(parser: argparse.ArgumentParser) -> None:
    """``--mask`` or ``--rect`` (the cut-out's hint) and ``--kind``, for the picture commands."""
    source = parser.add_mutually_exclusive_group()
    source.add_argument("--mask", metavar="PNG", help="cut-out mask (white = character)")
    source.add_argument("--rect", metavar="X,Y,W,H", help="rectangle around the character")
    parser.add_argument(
        "--kind", choices=("auto", "drawing", "photo"), default="auto", help="picture kind"
    )
