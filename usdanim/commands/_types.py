"""argparse ``type=`` validators shared by the commands: one clear usage error each."""

from __future__ import annotations

import argparse
import math
import re
from collections.abc import Callable

from usdanim import user_values

__all__ = [
    "nonempty_path",
    "prim_path",
    "rotation_order",
    "rectangle",
    "named_part",
    "frame_rate",
    "image_size",
    "frame_range",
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


def nonempty_path(text: str) -> str:
    """A file or folder name: not empty (``-o ""`` would mean the current folder)."""
    if not text:
        raise argparse.ArgumentTypeError("an empty path; give a file or folder name")
    return text


def prim_path(text: str) -> str:
    """An absolute USD prim path (``/Character/Skeleton``)."""
    if not text.startswith("/"):
        raise argparse.ArgumentTypeError(
            f"a prim path starts with / (such as /Character/Skeleton): {text!r}"
        )
    return text


def rotation_order(text: str) -> str:
    """An Euler rotation order: the letters X, Y and Z once each, upper-cased (``ZXY``)."""
    if sorted(text.upper()) != ["X", "Y", "Z"]:
        raise argparse.ArgumentTypeError(
            f"a rotation order is X, Y and Z once each (such as ZXY): {text!r}"
        )
    return text.upper()


def _parsed(parse: Callable, text: str):
    """``parse(text)`` (:mod:`usdanim.user_values`); its ValueError a usage error that
    names ``text``."""
    try:
        return parse(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"{exc}: {text!r}") from None


def rectangle(text: str) -> tuple[int, int, int, int]:
    """``x,y,w,h`` in a picture's pixels from its top-left corner (rounded), w and h > 0
    (:func:`usdanim.user_values.rectangle`)."""
    return _parsed(user_values.rectangle, text)


def named_part(text: str) -> tuple[str, str | tuple[int, int, int, int]]:
    """``NAME=MASK.png`` or ``NAME=x,y,w,h`` -> (name, mask path or :func:`rectangle`)."""
    name, sep, value = (v.strip() for v in text.partition("="))
    if not sep or not name or not value:
        raise argparse.ArgumentTypeError(f"expected NAME=MASK.png or NAME=x,y,w,h: {text!r}")
    if re.fullmatch(r"-?[\d.]+(\s*,\s*-?[\d.]+){3}", value):
        return name, rectangle(value)
    return name, value


#: Frame rates a command accepts (:data:`usdanim.user_values.FPS_RANGE`).
FPS_RANGE = user_values.FPS_RANGE


def frame_rate(text: str) -> float:
    """Frames per second, in :data:`FPS_RANGE` (:func:`usdanim.user_values.frame_rate`)."""
    return _parsed(user_values.frame_rate, text)


#: The largest side of a rendered image (px; :data:`usdanim.user_values.MAX_IMAGE_SIDE`).
MAX_IMAGE_SIDE = user_values.MAX_IMAGE_SIDE


def image_size(text: str) -> tuple[int, int]:
    """``WIDTHxHEIGHT`` in pixels, each 1 to :data:`MAX_IMAGE_SIDE`
    (:func:`usdanim.user_values.image_size`)."""
    return _parsed(user_values.image_size, text)


def frame_range(text: str) -> tuple[float, float | None, float]:
    """Time codes ``a``, ``a:b`` or ``a:b:step`` (inclusive; ``a:`` to the stage's end) ->
    (start, end or None, step). Whether they lie in a stage's time range is known only
    once it is read (usdanim.commands.render)."""
    parts = text.split(":")
    try:
        values = [float(p) if p.strip() else None for p in parts]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a, a:b or a:b:step, got {text!r}") from None
    if (
        len(values) > 3
        or values[0] is None
        or not all(v is None or math.isfinite(v) for v in values)
    ):
        raise argparse.ArgumentTypeError(f"expected a, a:b or a:b:step, got {text!r}")
    start = values[0]
    end = start if len(values) == 1 else values[1]
    step = values[2] if len(values) == 3 and values[2] is not None else 1.0
    if step <= 0:
        raise argparse.ArgumentTypeError(f"the step must be > 0, got {text!r}")
    if end is not None and end < start:
        raise argparse.ArgumentTypeError(f"the end comes before the start in {text!r}")
    return start, end, step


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
    source.add_argument(
        "--mask", type=nonempty_path, metavar="PNG", help="cut-out mask (white = character)"
    )
    source.add_argument(
        "--rect", type=rectangle, metavar="X,Y,W,H", help="rectangle around the character"
    )
    parser.add_argument(
        "--kind", choices=("auto", "drawing", "photo"), default="auto", help="picture kind"
    )
