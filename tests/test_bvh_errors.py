"""Every malformed BVH gives one InputError naming the file, the line and the problem."""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np
import pytest
from bvh_cases import BAD_CASES, good_lines, join

from usdanim.bvh import parse_bvh, read_bvh
from usdanim.bvh import reader as bvh_reader
from usdanim.errors import InputError


@pytest.mark.parametrize("case", BAD_CASES, ids=[c.name for c in BAD_CASES])
def test_bad_file_gives_one_clear_error(tmp_path, case):
    path = tmp_path / f"{case.name}.bvh"
    path.write_bytes(case.data)
    with pytest.raises(InputError) as info:
        read_bvh(path)
    err = info.value
    text = str(err)
    assert err.path == str(path)
    assert err.line == case.line, text
    where = f"{path}:{case.line}: " if case.line is not None else f"{path}: "
    assert text.startswith(where), text
    assert case.fragment.lower() in text.lower(), text
    assert "\n" not in text and "\r" not in text and len(text) < 400


def test_good_text_parses_in_every_line_ending():
    for eol in ("\n", "\r\n", "\r"):
        bvh = parse_bvh(join(good_lines(), eol))
        assert bvh.frames.shape == (3, 9)
        assert bvh.frames[2, 8] == pytest.approx(9.0)


def test_missing_file_and_folder(tmp_path):
    with pytest.raises(InputError, match="not found"):
        read_bvh(tmp_path / "nope.bvh")
    with pytest.raises(InputError, match="folder"):
        read_bvh(tmp_path)


def test_too_large_for_memory_is_refused_before_reading(tmp_path, monkeypatch):
    path = tmp_path / "big.bvh"
    path.write_bytes(join(good_lines(200)))
    size = path.stat().st_size
    read = []
    monkeypatch.setattr(type(path), "read_bytes", lambda self: read.append(self) or b"")
    monkeypatch.setattr(bvh_reader, "_physical_memory", lambda: size * 2)
    with pytest.raises(InputError, match="too large") as info:
        read_bvh(path)
    assert str(info.value).startswith(f"{path}: ") and "MiB" in str(info.value)
    assert read == []  # refused without reading the file
    monkeypatch.setattr(bvh_reader, "_physical_memory", lambda: size * bvh_reader.MEMORY_FACTOR)
    monkeypatch.undo()
    assert read_bvh(path).n_frames == 200


def test_physical_memory_is_measured():
    memory = bvh_reader._physical_memory()
    meminfo = Path("/proc/meminfo")
    if not meminfo.exists():  # not Linux: os.sysconf may not know (None)
        assert memory is None or memory > 1 << 20
        return
    # Linux's own count, independently (MemTotal, kB): sysconf reports the same pages
    total = next(int(line.split()[1]) for line in meminfo.read_text().splitlines()
                 if line.startswith("MemTotal:")) * 1024  # fmt: skip
    assert memory == pytest.approx(total, rel=0.01)


def test_extra_rows_are_ignored_with_a_warning(tmp_path, caplog):
    lines = good_lines(3)
    lines[lines.index("Frames: 3")] = "Frames: 2"
    lines.append("not numbers at all")  # beyond the declared frames: never parsed
    path = tmp_path / "extra.bvh"
    path.write_bytes(join(lines))
    with caplog.at_level(logging.WARNING, logger="usdanim.bvh.reader"):
        bvh = read_bvh(path)
    assert bvh.frames.shape == (2, 9)
    assert np.allclose(bvh.frames[1], 0.5 + np.arange(9))
    assert "2 rows after the 2 declared frames are ignored" in caplog.text
    assert f"(from line {len(lines) - 1})" in caplog.text
