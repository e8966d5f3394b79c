"""Reading BVH files: a line parser for the hierarchy, one vectorised pass for the motion.

The hierarchy is short and parsed line by line. The motion block can hold
millions of values: a clean block is read by numpy's C text reader
(``np.loadtxt``) in one call; if that reports anything (a bad value, a short
or long row, NaN, CR-only line endings), a checked path finds token starts and
line breaks on the raw bytes with whole-array numpy operations, validates
every row's length at once, converts the values with one ``np.fromstring``
call and only then, chunk by chunk, locates the exact line and value of an
error.

Accepted variations: tabs, CRLF / LF / CR and mixed line endings, blank lines,
extra or trailing spaces, a UTF-8 byte-order mark, keywords in any case,
``{`` on the ROOT/JOINT line, joint names with spaces, numbers like ``.5``,
``-1.``, ``1e-3``. ``Frames:`` must be at least 1. Rows after the declared
``Frames:`` count are ignored with a logged warning (many exporters append a
stray row; the count is what the header promises).
"""

from __future__ import annotations

import io
import logging
import math
import os
import re
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from usdanim.bvh.model import CHANNEL_NAMES, BvhFile, BvhJoint
from usdanim.errors import InputError
from usdanim.fileio import check_readable

__all__ = ["read_bvh", "parse_bvh", "MEMORY_FACTOR"]

logger = logging.getLogger(__name__)

# Parsing needs about this many times the file size in memory (the bytes, the
# token and line-break index arrays, the float table and the transforms).
MEMORY_FACTOR = 8

_BREAK = re.compile(rb"\r\n|\r|\n")
_NUMBER = re.compile(r"[+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?")
_NONFINITE = re.compile(r"[+-]?(?:nan|inf|infinity)", re.IGNORECASE)
_FRAMES = re.compile(r"frames\s*:\s*(.*)", re.IGNORECASE)
_FRAME_TIME = re.compile(r"frame\s*time\s*:\s*(.*)", re.IGNORECASE)
_CHANNEL_LOOKUP = {c.lower(): c for c in CHANNEL_NAMES}
_WHITESPACE = np.zeros(256, dtype=bool)
_WHITESPACE[[9, 10, 11, 12, 13, 32]] = True


def _physical_memory() -> int | None:
    """Bytes of physical memory of the machine (None where the platform does not say:
    os.sysconf is POSIX-only)."""
    try:
        return os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):
        return None


def read_bvh(path: str | os.PathLike[str]) -> BvhFile:
    """Read a BVH file.

    Raises
    ------
    InputError
        For anything malformed, naming the file and the 1-based line; also
        when the file is too big for the machine's memory (checked before
        reading: the file must fit :data:`MEMORY_FACTOR` times).
    """
    p = check_readable(path, "BVH file")
    size = p.stat().st_size
    memory = _physical_memory()
    if memory is not None and size * MEMORY_FACTOR > memory:
        raise InputError(
            f"file is too large to read: {size / 2**20:.1f} MiB needs about "
            f"{size * MEMORY_FACTOR / 2**20:.0f} MiB of memory but this machine has "
            f"{memory / 2**20:.0f} MiB; split it into shorter takes",
            path=p,
        )
    try:
        data = p.read_bytes()
    except OSError as exc:
        raise InputError(f"cannot read file: {exc.strerror or exc}", path=p) from None
    return parse_bvh(data, path=p)


def parse_bvh(data: bytes | str, *, path: str | os.PathLike[str] | None = None) -> BvhFile:
    """Parse BVH text (bytes or str); ``path`` only names the source in errors."""
    if isinstance(data, str):
        data = data.encode("utf-8")
    where = "<bvh text>" if path is None else Path(path)
    if data.startswith(b"\xef\xbb\xbf"):
        data = data[3:]
    if not data:
        raise InputError("file is empty; expected a BVH file starting with HIERARCHY", path=where)
    nul = data.find(b"\x00", 0, 1 << 16)
    if nul >= 0:
        raise InputError("binary data, not a BVH text file", path=where, line=_line_of(data, nul))
    parser = _HeaderParser(data, where)
    joints, n_frames, frame_time, pos, line = parser.run()
    frames = _parse_rows(data[pos:], n_frames, joints, line, parser.frames_line, where)
    return BvhFile(tuple(joints), frames, frame_time, path=None if path is None else str(path))


def _line_of(data: bytes, offset: int) -> int:
    return len(_BREAK.findall(data, 0, offset)) + 1


@dataclass
class _Block:
    kind: str  # "joint" or "end"
    name: str
    line: int
    index: int = -1  # the joint's index; for an End Site, its joint's
    parent: int = -1
    offset: tuple[float, float, float] | None = None
    channels: tuple[str, ...] | None = None
    end_sites: list[tuple[float, float, float]] = field(default_factory=list)


class _HeaderParser:
    """HIERARCHY … MOTION, Frames:, Frame Time: — line by line, one state machine."""

    def __init__(self, data: bytes, where) -> None:
        self.data, self.where = data, where
        self.joints: list[_Block] = []
        self.names: dict[str, int] = {}
        self.frames_line = 0

    def error(self, message: str, line: int | None, element: str | None = None) -> InputError:
        return InputError(message, path=self.where, line=line, element=element)

    def lines(self):
        """Yield (line number, decoded line, position after the line break)."""
        pos, number, n = 0, 1, len(self.data)
        while pos < n:
            m = _BREAK.search(self.data, pos)
            end, nxt = (m.start(), m.end()) if m else (n, n)
            raw = self.data[pos:end]
            try:
                text = raw.decode("utf-8")
            except UnicodeDecodeError:
                text = raw.decode("latin-1")
            yield number, text, nxt
            pos, number = nxt, number + 1

    def run(self):
        stack: list[_Block] = []
        pending: _Block | None = None
        seen_hierarchy = False
        last_line = 0
        lines = self.lines()
        for number, text, _ in lines:
            last_line = number
            tokens = text.split()
            i = 0
            while i < len(tokens):
                tok = tokens[i]
                key = tok.upper()
                if pending is not None:
                    if tok != "{":
                        raise self.error(
                            f"expected '{{' after '{_label(pending)}' (line {pending.line}), "
                            f"found {tok!r}",
                            number,
                        )
                    self._open(pending, stack)
                    pending = None
                    i += 1
                    continue
                if not seen_hierarchy:
                    if key != "HIERARCHY":
                        raise self.error(
                            f"not a BVH file: expected HIERARCHY, found {_short(tok)!r}", number
                        )
                    seen_hierarchy = True
                    i += 1
                    continue
                if tok == "{":
                    raise self.error(
                        "unbalanced braces: '{' without ROOT, JOINT or End Site", number
                    )
                if tok == "}":
                    if not stack:
                        raise self.error("unbalanced braces: '}' closes no open block", number)
                    self._close(stack.pop(), number)
                    i += 1
                    continue
                if key in ("ROOT", "JOINT"):
                    if key == "ROOT" and stack:
                        raise self.error(
                            f"ROOT inside the block of {stack[-1].name!r} (opened at line "
                            f"{stack[-1].line}): a '}}' is missing before it (unbalanced braces)",
                            number,
                        )
                    if key == "JOINT" and not stack:
                        raise self.error("JOINT outside any ROOT block (unbalanced braces)", number)
                    if key == "JOINT" and stack[-1].kind == "end":
                        raise self.error("JOINT inside an End Site block", number)
                    rest = tokens[i + 1 :]
                    opens = bool(rest) and rest[-1] == "{"
                    name = " ".join(rest[:-1] if opens else rest)
                    if not name:
                        raise self.error(f"{key} needs a joint name", number)
                    if name in self.names:
                        first = self.joints[self.names[name]].line
                        raise self.error(
                            f"duplicate joint name (first defined at line {first}); "
                            "joint names must be unique",
                            number,
                            element=name,
                        )
                    pending = _Block("joint", name, number)
                    self.names[name] = len(self.joints)
                    pending.index = len(self.joints)
                    pending.parent = stack[-1].index if key == "JOINT" else -1
                    self.joints.append(pending)
                    if opens:
                        self._open(pending, stack)
                        pending = None
                    break
                if key == "END":
                    if i + 1 >= len(tokens) or tokens[i + 1].upper() != "SITE":
                        raise self.error("expected 'End Site'", number)
                    if not stack or stack[-1].kind == "end":
                        raise self.error("End Site outside a joint block", number)
                    pending = _Block("end", f"End Site of {stack[-1].name}", number)
                    pending.index = stack[-1].index
                    i += 2
                    continue
                if key == "OFFSET":
                    i = self._offset(tokens, i, stack, number)
                    continue
                if key == "CHANNELS":
                    i = self._channels(tokens, i, stack, number)
                    continue
                if key == "MOTION":
                    if stack:
                        raise self.error(
                            f"unbalanced braces: MOTION while the block of {stack[-1].name!r} "
                            f"(opened at line {stack[-1].line}) is still open; add the "
                            "missing '}'",
                            number,
                        )
                    if not self.joints:
                        raise self.error("MOTION before any ROOT joint", number)
                    return self._motion(lines, number)
                raise self.error(f"unexpected {_short(tok)!r} in the hierarchy", number)
        if not seen_hierarchy:
            raise self.error(
                "file is empty (only blank lines); expected a BVH file starting with HIERARCHY",
                None,
            )
        if pending is not None:
            raise self.error(f"file ends before the '{{' of '{_label(pending)}'", pending.line)
        if stack:
            raise self.error(
                f"unbalanced braces: the block of {stack[-1].name!r} is never closed "
                f"({len(stack)} '}}' missing at the end of the file)",
                stack[-1].line,
            )
        if not self.joints:
            raise self.error("no ROOT joint in the hierarchy", last_line)
        raise self.error(
            "no MOTION section: the file ends after the hierarchy; add MOTION, "
            "'Frames: N', 'Frame Time: T' and the frame rows",
            last_line,
        )

    def _open(self, block: _Block, stack: list[_Block]) -> None:
        stack.append(block)

    def _close(self, block: _Block, number: int) -> None:
        if block.offset is None:
            raise self.error(f"'{_label(block)}' (line {block.line}) has no OFFSET", number)
        if block.kind == "end":
            self.joints[block.index].end_sites.append(block.offset)

    def _offset(self, tokens, i, stack, number) -> int:
        if not stack:
            raise self.error("OFFSET outside any joint block", number)
        block = stack[-1]
        if block.offset is not None:
            raise self.error(f"second OFFSET in '{_label(block)}'", number)
        values = tokens[i + 1 : i + 4]
        if len(values) < 3:
            raise self.error(f"OFFSET needs 3 numbers, found {len(values)}", number, block.name)
        try:
            block.offset = tuple(_number(v) for v in values)
        except ValueError as exc:
            raise self.error(f"OFFSET: {exc}", number, block.name) from None
        return i + 4

    def _channels(self, tokens, i, stack, number) -> int:
        if not stack or stack[-1].kind == "end":
            raise self.error("CHANNELS outside a joint block", number)
        block = stack[-1]
        if block.channels is not None:
            raise self.error("second CHANNELS line in one joint", number, block.name)
        if i + 1 >= len(tokens) or not tokens[i + 1].isdigit():
            raise self.error("CHANNELS needs a count, then the channel names", number, block.name)
        count = int(tokens[i + 1])
        names = tokens[i + 2 : i + 2 + count]
        if len(names) != count or count > 6:
            raise self.error(
                f"CHANNELS declares {count} channels but lists {len(tokens) - i - 2}",
                number,
                block.name,
            )
        channels = []
        for name in names:
            canon = _CHANNEL_LOOKUP.get(name.lower())
            if canon is None:
                raise self.error(
                    f"unknown channel {_short(name)!r}; expected one of {', '.join(CHANNEL_NAMES)}",
                    number,
                    block.name,
                )
            if canon in channels:
                raise self.error(f"channel {canon} listed twice", number, block.name)
            channels.append(canon)
        block.channels = tuple(channels)
        return i + 2 + count

    def _motion(self, lines, motion_line: int):
        joints = []
        for b in self.joints:
            assert b.offset is not None  # _close refuses a block without an OFFSET
            joints.append(
                BvhJoint(b.name, b.parent, b.offset, b.channels or (), tuple(b.end_sites))
            )
        n_frames = frame_time = None
        for number, text, pos in lines:
            s = text.strip()
            if not s:
                continue
            if n_frames is None:
                m = _FRAMES.fullmatch(s)
                if m is None:
                    raise self.error(
                        f"expected 'Frames: N' after MOTION, found {_short(s)!r}", number
                    )
                value = m.group(1).strip()
                if not value.isdigit() or int(value) < 1:
                    raise self.error(
                        f"Frames must be a whole number of at least 1, found {value!r}", number
                    )
                n_frames = int(value)
                self.frames_line = number
                continue
            m = _FRAME_TIME.fullmatch(s)
            if m is None:
                raise self.error(f"expected 'Frame Time: seconds', found {_short(s)!r}", number)
            value = m.group(1).strip()
            try:
                frame_time = _number(value)
            except ValueError as exc:
                raise self.error(f"Frame Time: {exc}", number) from None
            if frame_time <= 0:
                raise self.error(
                    f"frame time must be positive (seconds per frame, e.g. 0.0333333 for "
                    f"30 fps), found {value}",
                    number,
                )
            return joints, n_frames, frame_time, pos, number + 1
        if n_frames is None:
            raise self.error("MOTION section has no 'Frames:' line", motion_line)
        raise self.error("MOTION section has no 'Frame Time:' line", self.frames_line)


def _label(block: _Block) -> str:
    return "End Site" if block.kind == "end" else block.name


def _short(text: str, n: int = 40) -> str:
    return text if len(text) <= n else text[:n] + "…"


def _number(token: str) -> float:
    """A finite number, or ValueError with the message for the user."""
    if _NONFINITE.fullmatch(token):
        raise ValueError(f"value {token!r} is not a finite number (NaN or infinity)")
    if not _NUMBER.fullmatch(token):
        raise ValueError(f"value {_short(token)!r} is not a number")
    value = float(token)
    if not math.isfinite(value):
        raise ValueError(f"value {_short(token)!r} is too large")
    return value


def _fast_rows(block: bytes, n_frames: int, n_channels: int) -> np.ndarray | None:
    """The frame rows of a clean block with numpy's C text reader, or None.

    None (the checked general path then runs and names any bad line) when the
    block has anything unusual: a bad value or row, a NaN, rows beyond
    ``Frames:``, CR-only line endings.
    """
    if n_frames * n_channels == 0:
        return None
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            values = np.loadtxt(
                io.BytesIO(block), dtype=np.float64, comments=None, ndmin=2, encoding="latin-1"
            )
        except ValueError:
            return None
    if values.shape != (n_frames, n_channels) or not np.isfinite(values).all():
        return None
    return values


def _parse_rows(block: bytes, n_frames: int, joints, first_line: int, frames_line: int, where):
    """The frame rows as an (F, C) array; every row checked, all in vectorised passes."""
    owners = [(j.name, c) for j in joints for c in j.channels]
    n_channels = len(owners)
    fast = _fast_rows(block, n_frames, n_channels)
    if fast is not None:
        return fast
    buf = np.frombuffer(block, dtype=np.uint8)
    ws = _WHITESPACE[buf]
    starts = np.flatnonzero(~ws & np.concatenate(([True], ws[:-1])))
    newline = buf == 10
    lone_cr = (buf == 13) & ~np.concatenate((newline[1:], [False]))
    breaks = np.flatnonzero(newline | lone_cr)
    token_line = np.searchsorted(breaks, starts, side="right")  # 0-based line in block
    if n_channels == 0:
        if starts.size:
            raise InputError(
                "frame values but the hierarchy declares no channels",
                path=where,
                line=first_line + int(token_line[0]),
            )
        return np.zeros((n_frames, 0))
    if starts.size:
        run_start = np.concatenate(([0], np.flatnonzero(np.diff(token_line)) + 1))
        rows = token_line[run_start]
        counts = np.diff(np.concatenate((run_start, [starts.size])))
    else:
        rows = counts = np.zeros(0, dtype=np.int64)
    used = min(n_frames, rows.size)
    bad = np.flatnonzero(counts[:used] != n_channels)
    if bad.size:
        r = int(bad[0])
        raise InputError(
            f"frame {r + 1} has {int(counts[r])} values but the hierarchy declares "
            f"{n_channels} channels",
            path=where,
            line=first_line + int(rows[r]),
        )
    if rows.size < n_frames:
        raise InputError(
            f"'Frames: {n_frames}' but only {rows.size} frame rows follow; fix the count "
            "or restore the missing rows",
            path=where,
            line=frames_line,
        )
    end = buf.size
    if rows.size > n_frames:
        last = int(rows[n_frames - 1])
        end = int(breaks[last]) if last < breaks.size else buf.size
        logger.warning(
            "%s: %d rows after the %d declared frames are ignored (from line %d)",
            where,
            rows.size - n_frames,
            n_frames,
            first_line + int(rows[n_frames]),
        )
    text = block[:end]
    values = _convert(text)
    if values is None or values.size != n_frames * n_channels:
        line_starts = np.concatenate(([0], breaks + 1))
        line_ends = np.concatenate((breaks, [buf.size]))
        spans = np.stack([line_starts[rows[:n_frames]], line_ends[rows[:n_frames]]], 1)
        values = _checked_values(text, spans, rows[:n_frames] + first_line, owners, where)
    bad = np.flatnonzero(~np.isfinite(values))
    if bad.size:
        r, c = divmod(int(bad[0]), n_channels)
        raise InputError(
            f"frame {r + 1}: {owners[c][1]} value {float(values[bad[0]])!r} is not a finite "
            "number (NaN or infinity)",
            path=where,
            line=first_line + int(rows[r]),
            element=owners[c][0],
        )
    return values.reshape(n_frames, n_channels)


def _convert(text: bytes) -> np.ndarray | None:
    """All numbers in ``text`` (one C pass), or None if some token is not a number."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)  # numpy < 2 warns, then stops
        try:
            return np.fromstring(text, dtype=np.float64, sep=" ")
        except ValueError:
            return None


def _checked_values(text: bytes, spans: np.ndarray, lines: np.ndarray, owners, where):
    """Convert rows chunk by chunk to find the first bad value and its line.

    ``spans`` (F, 2) are the rows' byte ranges in ``text``, ``lines`` their file
    line numbers. Only a chunk that fails is checked token by token, so a bad
    value near the end of a huge file is found in about one extra pass.
    """
    n = len(owners)
    chunk = 2048
    parts = []
    for r0 in range(0, len(spans), chunk):
        r1 = min(r0 + chunk, len(spans))
        values = _convert(text[spans[r0, 0] : spans[r1 - 1, 1]])
        if values is not None and values.size == (r1 - r0) * n:
            parts.append(values)
            continue
        out = []
        for r in range(r0, r1):
            for c, token in enumerate(text[spans[r, 0] : spans[r, 1]].split()):
                tok = token.decode("latin-1")
                if not _NUMBER.fullmatch(tok) and not _NONFINITE.fullmatch(tok):
                    raise InputError(
                        f"frame {r + 1}: {owners[c][1]} value {_short(tok)!r} is not a number",
                        path=where,
                        line=int(lines[r]),
                        element=owners[c][0],
                    )
                out.append(float(tok))
        parts.append(np.array(out, dtype=np.float64))
    return np.concatenate(parts) if parts else np.zeros(0)
