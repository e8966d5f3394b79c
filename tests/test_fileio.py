"""Atomic outputs: nothing left behind on failure, normal permissions, inputs protected."""

import os

import pytest

from usdanim.errors import InputError
from usdanim.fileio import atomic_output, check_not_input, check_readable


def test_success_renames_with_umask_permissions(tmp_path):
    target = tmp_path / "out.txt"
    with atomic_output(target) as tmp:
        assert tmp.parent.parent == tmp_path and tmp.name == "out.txt"
        tmp.write_text("hello")
    assert target.read_text() == "hello"
    umask = os.umask(0)
    os.umask(umask)
    assert target.stat().st_mode & 0o777 == 0o666 & ~umask
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.txt"]


def test_failure_leaves_nothing(tmp_path):
    with pytest.raises(RuntimeError), atomic_output(tmp_path / "out.txt") as tmp:
        tmp.write_text("partial")
        raise RuntimeError("boom")
    assert list(tmp_path.iterdir()) == []


def test_missing_folder_is_input_error(tmp_path):
    with pytest.raises(InputError, match="does not exist"), atomic_output(tmp_path / "no" / "x"):
        pass


def test_input_protection_and_readability(tmp_path):
    src = tmp_path / "a.bvh"
    src.write_text("x")
    with pytest.raises(InputError, match="overwrite an input"):
        check_not_input(tmp_path / "." / "a.bvh", [src])
    check_not_input(tmp_path / "b.usda", [src])
    with pytest.raises(InputError, match="not found"):
        check_readable(tmp_path / "missing.bvh")
    with pytest.raises(InputError, match="folder"):
        check_readable(tmp_path)
