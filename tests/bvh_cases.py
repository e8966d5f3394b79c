"""Malformed BVH texts with the error each must give (imported by CLI tests too).

``BAD_CASES`` is a list of :class:`BadCase`: the file's bytes, a fragment the
error message must contain (case-insensitive) and the 1-based line it must
name (None when no line applies, e.g. an empty file). Expected lines are
found from the text as it is built here, not from the parser.

Usage::

    from bvh_cases import BAD_CASES
    for case in BAD_CASES:
        path.write_bytes(case.data)   # then expect "path:line:" and case.fragment
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["BadCase", "BAD_CASES", "good_lines", "join"]


@dataclass(frozen=True)
class BadCase:
    name: str
    data: bytes
    fragment: str
    line: int | None


def good_lines(frames: int = 3) -> list[str]:
    """A valid two-joint BVH (9 channels) as a list of lines, ``frames`` rows."""
    lines = [
        "HIERARCHY",
        "ROOT Hips",
        "{",
        "\tOFFSET 0 0 0",
        "\tCHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation",
        "\tJOINT Chest",
        "\t{",
        "\t\tOFFSET 0 10 0",
        "\t\tCHANNELS 3 Zrotation Xrotation Yrotation",
        "\t\tEnd Site",
        "\t\t{",
        "\t\t\tOFFSET 0 5 0",
        "\t\t}",
        "\t}",
        "}",
        "MOTION",
        f"Frames: {frames}",
        "Frame Time: 0.0333333",
    ]
    for f in range(frames):
        lines.append(" ".join(f"{0.5 * f + c:.2f}" for c in range(9)))
    return lines


def join(lines: list[str], eol: str = "\n") -> bytes:
    return (eol.join(lines) + eol).encode("utf-8")


def _line(lines: list[str], text: str) -> int:
    """1-based number of the first line equal to ``text`` (stripped)."""
    return [s.strip() for s in lines].index(text.strip()) + 1


def _edit(old: str, new: str | None, frames: int = 3) -> tuple[list[str], int]:
    """good_lines() with the line ``old`` replaced (or removed when ``new`` is None)."""
    lines = good_lines(frames)
    i = _line(lines, old) - 1
    if new is None:
        del lines[i]
    else:
        lines[i] = new
    return lines, i + 1


def _cases() -> list[BadCase]:
    out: list[BadCase] = []

    def add(name, data, fragment, line):
        out.append(BadCase(name, data, fragment, line))

    add("empty", b"", "empty", None)
    add("only_blank_lines", b"\n  \r\n\t\n", "empty", None)
    add("binary_garbage", bytes(range(256)) * 8, "binary", 1)
    add("png_header", b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR", "binary", 3)
    add("not_bvh_text", b"hello world\nthis is not motion\n", "not a BVH file", 1)

    lines = good_lines()
    del lines[_line(lines, "}") - 1]  # the first "}" closes the End Site
    add("missing_close_brace", join(lines), "unbalanced braces", _line(lines, "MOTION"))
    lines = good_lines()
    i = _line(lines, "MOTION") - 1
    lines.insert(i, "}")
    add("extra_close_brace", join(lines), "unbalanced braces", i + 1)
    lines = good_lines()
    lines = lines[: _line(lines, "End Site") + 2]  # cut inside the End Site block
    add("truncated_hierarchy", join(lines), "never closed", _line(lines, "End Site"))
    lines, n = _edit("{", "OFFSET 0 0 0")
    add("missing_open_brace", join(lines), "expected '{'", n)

    lines = good_lines()[: _line(good_lines(), "MOTION") - 1]
    add("no_motion_section", join(lines), "no MOTION section", len(lines))
    lines = good_lines()[: _line(good_lines(), "MOTION")]
    add("motion_without_frames", join(lines), "no 'Frames:'", len(lines))
    lines, n = _edit("Frames: 3", "Frames: three")
    add("frames_not_a_number", join(lines), "whole number", n)
    lines, n = _edit("Frames: 3", "Frames: 0")
    add("frames_zero", join(lines), "at least 1", n)
    lines, n = _edit("Frame Time: 0.0333333", "Frame Time: 0")
    add("frame_time_zero", join(lines), "frame time must be positive", n)
    lines, n = _edit("Frame Time: 0.0333333", "Frame Time: -0.01")
    add("frame_time_negative", join(lines), "frame time must be positive", n)
    lines, n = _edit("Frame Time: 0.0333333", "Frame Time: fast")
    add("frame_time_not_a_number", join(lines), "not a number", n)
    lines, n = _edit("Frame Time: 0.0333333", "Frame Time: nan")
    add("frame_time_nan", join(lines), "not a finite number", n)

    row = "\t\tCHANNELS 3 Zrotation Xrotation Yrotation"
    lines, n = _edit(row, "\t\tCHANNELS 3 Zrotation Wrotation Yrotation")
    add("unknown_channel", join(lines), "unknown channel 'Wrotation'", n)
    lines, n = _edit(row, "\t\tCHANNELS 3 Zrotation Xrotation")
    add("channel_count_mismatch", join(lines), "declares 3 channels but lists 2", n)
    lines, n = _edit(row, "\t\tCHANNELS 3 Zrotation Zrotation Yrotation")
    add("channel_twice", join(lines), "listed twice", n)
    lines, n = _edit("JOINT Chest", "\tJOINT Hips")
    add("duplicate_joint_name", join(lines), "duplicate joint name", n)
    lines, n = _edit("OFFSET 0 10 0", "\t\tOFFSET 0 10")
    add("offset_two_numbers", join(lines), "OFFSET needs 3 numbers", n)
    lines, n = _edit("OFFSET 0 10 0", "\t\tOFFSET 0 ten 0")
    add("offset_not_a_number", join(lines), "not a number", n)
    lines, n = _edit("OFFSET 0 10 0", None)
    add("joint_without_offset", join(lines), "has no OFFSET", _line(lines, "End Site") + 4)
    lines, n = _edit("OFFSET 0 10 0", "\t\tROTATE 0 10 0")
    add("unknown_keyword", join(lines), "unexpected 'ROTATE'", n)

    base = good_lines()
    first_row = _line(base, "Frame Time: 0.0333333") + 1
    rows = {
        "row_too_few_values": ("0 1 2 3 4 5 6 7", "has 8 values but the hierarchy declares 9"),
        "row_too_many_values": ("0 1 2 3 4 5 6 7 8 9", "has 10 values but"),
        "row_not_a_number": ("0 1 2 3 abc 5 6 7 8", "'abc' is not a number"),
        "row_glued_numbers": ("0 1 2 3 4.5.6 5 6 7 8", "'4.5.6' is not a number"),
        "row_comma_decimal": ("0 1 2 3 4,5 5 6 7 8", "'4,5' is not a number"),
        "row_nan": ("0 1 2 3 nan 5 6 7 8", "not a finite number"),
        "row_inf": ("0 1 2 3 4 5 -inf 7 8", "not a finite number"),
        "row_overflow": ("0 1 2 3 4 5 1e999 7 8", "not a finite number"),
    }
    for name, (text, fragment) in rows.items():
        lines = list(base)
        lines[first_row] = text  # the second frame row
        add(name, join(lines), fragment, first_row + 1)
    lines = list(base)
    lines[-1] = lines[-1][: len(lines[-1]) // 2]
    add("last_row_truncated", join(lines), "frame 3 has", len(lines))
    lines = base[:-1]
    add("fewer_rows_than_frames", join(lines), "only 2 frame rows", _line(lines, "Frames: 3"))
    add("fewer_rows_crlf", join(lines, "\r\n"), "only 2 frame rows", _line(lines, "Frames: 3"))
    lines = list(base)
    lines[first_row] = "0 1 2 3 abc 5 6 7 8"
    add("row_not_a_number_cr", join(lines, "\r"), "'abc' is not a number", first_row + 1)
    lines = list(base)
    lines[first_row] = "0 1 2 3 4 5 6 7"
    add("row_too_few_crlf", join(lines, "\r\n"), "has 8 values", first_row + 1)
    data = join(base[:-1]) + b"0 1 2 \x00\x01\x02 4 5 6 7 8\n"
    add("binary_in_motion", data, "binary data", len(base))
    big = good_lines(3000)  # about 140 kB: the NUL is past the first 64 kB sniffed
    big[-2] = "0 1 2 \x00\x01\x02 4 5 6 7 8"
    add("binary_far_in_motion", join(big), "is not a number", len(big) - 1)
    return out


BAD_CASES: list[BadCase] = _cases()
