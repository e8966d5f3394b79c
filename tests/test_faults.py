"""Faults around the input: write errors, a full disk, signals, all-or-nothing outputs.

Every case asserts the exit status, that stderr holds exactly one line
(``usdanim CMD: error: OUTPUT: cannot write: REASON``, or ``usdanim CMD:
terminated`` for a signal) and that the output folder holds exactly what it
held before (same names, same bytes). Full and read-only folders are small
tmpfs mounts where the machine lets the tests mount them (root); the same
faults are also made by monkeypatching the OS calls, so they are covered
everywhere.
"""

from __future__ import annotations

import errno
import hashlib
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import slow_write
from conftest import REPO, one_error

SAMPLES = REPO / "samples"
TESTS = Path(__file__).resolve().parent


def snapshot(folder: Path) -> dict[str, str]:
    """Every file and folder under ``folder`` (hidden ones too) -> its content hash."""
    out = {}
    for p in sorted(folder.rglob("*")):
        rel = str(p.relative_to(folder))
        out[rel] = "dir" if p.is_dir() else hashlib.sha256(p.read_bytes()).hexdigest()
    return out


def _mount(point: Path, *options: str) -> bool:
    point.mkdir(parents=True, exist_ok=True)
    if shutil.which("mount") is None or os.geteuid() != 0:
        return False
    r = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", ",".join(options), "tmpfs", str(point)],
        capture_output=True,
    )
    return r.returncode == 0


@pytest.fixture
def tmpfs(tmp_path):
    """A factory of small tmpfs folders: ``tmpfs(size="64k", free=4096, ro=False, files=...)``.

    ``free`` fills the file system (with a hidden-less ``filler`` file) until
    about that many bytes are left; ``files`` are written first (existing
    outputs that must survive). Skips where mounting is not allowed.
    """
    mounted = []

    def make(size="256k", *, free=None, ro=False, files=None):
        point = tmp_path / f"fs{len(mounted)}"
        if not _mount(point, f"size={size}", "mode=0777"):
            pytest.skip("cannot mount a tmpfs here (needs root and mount(8))")
        mounted.append(point)
        for name, data in (files or {}).items():
            (point / name).write_bytes(data)
        if free is not None:  # fill it, then free about ``free`` bytes (whole pages)
            fd = os.open(point / "filler", os.O_WRONLY | os.O_CREAT)
            try:
                while os.write(fd, b"\0" * 4096):
                    pass
            except OSError:
                pass
            os.ftruncate(fd, max(0, os.fstat(fd).st_size - free))
            os.close(fd)
        if ro:
            subprocess.run(["mount", "-o", "remount,ro", str(point)], check=True)
        return point

    yield make
    for point in mounted:
        subprocess.run(["umount", "-l", str(point)], capture_output=True)


@pytest.fixture(scope="module")
def anim_stage(tmp_path_factory):
    """A small animated stage with a picture camera and plate (tests/render_stages.py)."""
    sys.path.insert(0, str(TESTS))
    from render_stages import save_with_plate

    return save_with_plate(tmp_path_factory.mktemp("stage"))


@pytest.fixture(scope="module")
def picture(tmp_path_factory):
    from fit_cases import write_sample

    return write_sample(tmp_path_factory.mktemp("pic"), width=160, height=240)


EXISTING = {"keep.usda": b"#usda 1.0\n# an older output that must survive\n"}


def _commands(stage, pic, tpl):
    """(name, argv with {out} for the output folder) for every command that writes."""
    walk = SAMPLES / "walk.bvh"
    return [
        ("bvh2usd", ["bvh2usd", walk, "-o", "{out}/keep.usda"]),
        ("bvh2usd", ["bvh2usd", walk, "-o", "{out}/w.usdz"]),
        ("usd2bvh", ["usd2bvh", stage, "-o", "{out}/w.bvh"]),
        ("template", ["template", "-o", "{out}/t.usdc", "--vertices", "600", "--usdz"]),
        (
            "cutout",
            [
                "cutout",
                pic["picture"],
                "--mask",
                pic["mask"],
                "-o",
                "{out}/keep.usda",
                "--mask-out",
                "{out}/m.png",
                "--usdz",
            ],
        ),  # fmt: skip
        (
            "animate",
            ["animate", tpl, "--bvh", walk, "--end", "4", "-o", "{out}/keep.usda", "--usdz"],
        ),  # fmt: skip
        ("render", ["render", stage, "-o", "{out}/x.mp4", "--frames", "0:1:0.25"]),
        ("render", ["render", stage, "-o", "{out}/x.gif", "--frames", "0:1:0.25"]),
        ("render", ["render", stage, "-o", "{out}/frames/", "--frames", "0:1:0.5"]),
        ("render", ["render", stage, "-o", "{out}/s.png", "--contact-sheet", "4"]),
        ("render", ["render", stage, "-o", "{out}/one.exr", "--frames", "1"]),
    ]


def _run_case(run_cli, argv, out: Path, reason: str):
    before = snapshot(out)
    r = run_cli(*[str(a).replace("{out}", str(out)) for a in argv])
    line = one_error(r, argv[0], str(out), f"cannot write: {reason}")
    assert snapshot(out) == before, line
    return line


@pytest.mark.parametrize("case", range(11))
def test_full_disk_is_one_line_and_leaves_the_folder_as_it_was(
    case, tmpfs, run_cli, anim_stage, picture, builtin_stage
):
    name, argv = _commands(anim_stage, picture, builtin_stage)[case]
    out = tmpfs("512k", free=0, files=EXISTING)
    _run_case(run_cli, argv, out, "no space left on the device")


@pytest.mark.parametrize("case", [1, 3, 4, 5, 6, 7, 8, 9])
def test_disk_filling_up_mid_write(case, tmpfs, run_cli, anim_stage, picture, builtin_stage):
    """Some room, not enough: the writers themselves hit ENOSPC (checked at close)."""
    name, argv = _commands(anim_stage, picture, builtin_stage)[case]
    if name == "render":
        argv = [*argv, "--size", "400x300"]
    out = tmpfs("512k", free=12288, files=EXISTING)
    _run_case(run_cli, argv, out, "no space left on the device")


@pytest.mark.parametrize("case", range(11))
def test_read_only_folder_is_one_line(case, tmpfs, run_cli, anim_stage, picture, builtin_stage):
    name, argv = _commands(anim_stage, picture, builtin_stage)[case]
    out = tmpfs("64k", ro=True, files=EXISTING)
    _run_case(run_cli, argv, out, "read-only file system")


@pytest.mark.parametrize("case", range(11))
def test_read_only_by_monkeypatch(
    case, tmp_path, monkeypatch, run_cli, anim_stage, picture, builtin_stage
):
    """The same without a mount: creating anything in the folder fails with EROFS."""
    import usdanim.fileio as fileio

    def refuse(*args, **kwargs):
        raise OSError(errno.EROFS, os.strerror(errno.EROFS), kwargs.get("dir"))

    monkeypatch.setattr(fileio.tempfile, "mkdtemp", refuse)
    name, argv = _commands(anim_stage, picture, builtin_stage)[case]
    out = tmp_path / "out"
    out.mkdir()
    (out / "keep.usda").write_bytes(EXISTING["keep.usda"])
    _run_case(run_cli, argv, out, "read-only file system")


@pytest.mark.parametrize("case", range(11))
def test_failed_rename_puts_nothing_in_place(
    case, tmp_path, monkeypatch, run_cli, anim_stage, picture, builtin_stage
):
    """The first rename into place fails (ENOSPC): no file of the run is in place."""
    import usdanim.fileio as fileio

    def replace(src, dst):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(fileio.os, "replace", replace)
    name, argv = _commands(anim_stage, picture, builtin_stage)[case]
    out = tmp_path / "out"
    out.mkdir()
    (out / "keep.usda").write_bytes(EXISTING["keep.usda"])
    _run_case(run_cli, argv, out, "no space left on the device")


def test_path_through_a_file_and_a_long_name(tmp_path, run_cli):
    walk = SAMPLES / "walk.bvh"
    (tmp_path / "file.txt").write_text("x")
    before = snapshot(tmp_path)
    r = run_cli("bvh2usd", walk, "-o", tmp_path / "file.txt" / "w.usda")
    one_error(r, "bvh2usd", "file.txt/w.usda: cannot write: ", "not a folder")
    r = run_cli("bvh2usd", walk, "-o", tmp_path / ("a" * 300 + ".usda"))
    one_error(r, "bvh2usd", "cannot write: file name too long")
    r = run_cli("render", walk, "-o", tmp_path / ("b" * 300) / "")
    assert r.code in (1, 2)  # a BVH is not a stage; the name is refused either way
    assert snapshot(tmp_path) == before


def test_dev_full_for_ffmpeg(tmp_path, monkeypatch, run_cli, anim_stage):
    """ffmpeg writing to /dev/full (ENOSPC on every write): its failure is one line."""
    if not Path("/dev/full").exists():
        pytest.skip("no /dev/full")
    import usdanim.fileio as fileio

    real_stage = fileio.Transaction.stage

    def stage(self, path):
        staged = real_stage(self, path)
        if staged.suffix == ".mp4":
            staged.symlink_to("/dev/full")
        return staged

    monkeypatch.setattr(fileio.Transaction, "stage", stage)
    out = tmp_path / "out"
    out.mkdir()
    before = snapshot(out)
    r = run_cli("render", anim_stage, "-o", out / "x.mp4", "--frames", "0:1:0.25")
    one_error(r, "render", "x.mp4: cannot write: no space left on the device")
    assert snapshot(out) == before


def test_usd_export_failure_is_one_line(tmp_path, monkeypatch, run_cli):
    """OpenUSD refusing to save (Export returns False, or raises Tf.ErrorException)."""
    from pxr import Tf

    import usdanim.usd.stage as stage_mod

    walk = SAMPLES / "walk.bvh"
    out = tmp_path / "out"
    out.mkdir()
    before = snapshot(out)

    def refuse(call, target):
        def failing():
            raise Tf.ErrorException("Error in 'SdfLayer::Export' : 'No space left on device'")

        return real(failing, target)

    real = stage_mod._checked
    monkeypatch.setattr(stage_mod, "_checked", refuse)
    r = run_cli("bvh2usd", walk, "-o", out / "w.usda")
    one_error(r, "bvh2usd", "w.usda: cannot write: no space left on the device")
    monkeypatch.setattr(stage_mod, "_checked", lambda call, target: real(lambda: False, target))
    r = run_cli("bvh2usd", walk, "-o", out / "w.usda")
    one_error(r, "bvh2usd", "w.usda: cannot write: OpenUSD could not save it")
    assert snapshot(out) == before


def test_cutout_failing_on_mask_out_leaves_plate_and_overlay_alone(
    tmp_path, tmpfs, run_cli, picture
):
    """--mask-out into a read-only folder: the stage, plate and overlay are not written
    either, and the plate already in the folder is not overwritten."""
    out = tmp_path / "out"
    out.mkdir()
    (out / "cut_plate.png").write_bytes(b"an older plate")
    before = snapshot(out)
    ro = tmpfs("64k", ro=True)
    r = run_cli("cutout", picture["picture"], "--mask", picture["mask"], "-o", out / "cut.usda",
                "--mask-out", ro / "m.png")  # fmt: skip
    one_error(r, "cutout", f"{ro}/m.png: cannot write: read-only file system")
    assert snapshot(out) == before


def test_animate_usdz_failing_to_package_leaves_no_stage(
    tmp_path, monkeypatch, run_cli, builtin_stage
):
    import usdanim.usd.stage as stage_mod

    class Failing:
        def __getattr__(self, name):
            return getattr(stage_mod.UsdUtils.__wrapped__, name)

        @staticmethod
        def CreateNewUsdzPackage(src, dst):  # noqa: N802 (OpenUSD's name)
            raise stage_mod.Tf.ErrorException("Failed to write: No space left on device")

    Failing.__wrapped__ = stage_mod.UsdUtils
    monkeypatch.setattr(stage_mod, "UsdUtils", Failing())
    out = tmp_path / "out"
    out.mkdir()
    before = snapshot(out)
    r = run_cli("animate", builtin_stage, "--bvh", SAMPLES / "walk.bvh", "--end", "4",
                "-o", out / "w.usda", "--usdz")  # fmt: skip
    one_error(r, "animate", "w.usdz: cannot write: no space left on the device")
    assert snapshot(out) == before


def test_batch_names_the_output_on_a_full_disk(tmp_path, tmpfs, run_cli):
    src = tmp_path / "in"
    src.mkdir()
    for name in ("a", "b"):
        shutil.copy(SAMPLES / "walk.bvh", src / f"{name}.bvh")
    out = tmpfs("256k", free=4096)
    before = snapshot(out)
    r = run_cli("bvh2usd", src, "-o", f"{out}/")
    assert r.code == 1
    lines = r.err.strip().splitlines()
    assert lines == [
        f"usdanim bvh2usd: error: {out}/{n}.usdc: cannot write: no space left on the device"
        for n in ("a", "b")
    ], r.err
    assert snapshot(out) == before


# -- signals ---------------------------------------------------------------------------


def _signal_mid_write(argv, folder: Path, signum: int) -> subprocess.CompletedProcess:
    proc = subprocess.Popen(
        [sys.executable, "-c", slow_write.MAIN, *map(str, argv)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=folder,
    )
    deadline = time.monotonic() + 240
    line = ""
    while time.monotonic() < deadline:
        line = proc.stdout.readline()
        if line.startswith("STAGED") or not line:
            break
    assert line.startswith("STAGED"), proc.communicate()
    proc.send_signal(signum)
    out, err = proc.communicate(timeout=120)
    return subprocess.CompletedProcess(proc.args, proc.returncode, out, err)


@pytest.mark.parametrize(
    ("signum", "status", "word"),
    [(signal.SIGTERM, 143, "terminated"), (signal.SIGHUP, 129, "hung up"),
     (signal.SIGINT, 130, "interrupted")],
)  # fmt: skip
def test_signal_mid_render_leaves_the_folder_as_it_was(tmp_path, anim_stage, signum, status, word):
    out = tmp_path / "out"
    out.mkdir()
    (out / "x.mp4").write_bytes(b"an older movie")
    before = snapshot(out)
    r = _signal_mid_write(["render", anim_stage, "-o", out / "x.mp4"], out, signum)
    assert r.returncode == status, r.stderr
    assert r.stderr.strip().splitlines() == [f"usdanim render: {word}"], r.stderr
    assert snapshot(out) == before


@pytest.mark.parametrize("argv", [
    ["render", "{stage}", "-o", "{out}/frames/", "--frames", "0:1:0.5"],
    ["fit", "--image", "{pic}", "--mask", "{mask}", "--template", "{tpl}", "-o", "{out}/c.usda",
     "--usdz"],
    ["cutout", "{pic}", "--mask", "{mask}", "-o", "{out}/cut.usda", "--usdz"],
    ["animate", "{tpl}", "--bvh", "{walk}", "--end", "4", "-o", "{out}/w.usda", "--usdz"],
])  # fmt: skip
def test_sigterm_mid_write_of_several_files(tmp_path, anim_stage, picture, builtin_stage, argv):
    out = tmp_path / "out"
    out.mkdir()
    (out / "c_plate.png").write_bytes(b"an older plate")
    values = {"{stage}": anim_stage, "{out}": out, "{pic}": picture["picture"],
              "{mask}": picture["mask"], "{tpl}": builtin_stage,
              "{walk}": SAMPLES / "walk.bvh"}  # fmt: skip
    for key, value in values.items():
        argv = [a.replace(key, str(value)) for a in argv]
    before = snapshot(out)
    r = _signal_mid_write(argv, out, signal.SIGTERM)
    assert r.returncode == 143, r.stderr
    assert r.stderr.strip().splitlines() == [f"usdanim {argv[0]}: terminated"], r.stderr
    assert snapshot(out) == before


# -- diagnostics -----------------------------------------------------------------------

_MISSING_REFERENCE = """#usda 1.0
(
    defaultPrim = "A"
)
def Xform "A" (
    references = @./missing_layer.usda@
)
{
}
"""


def test_openusd_warnings_go_to_the_log_not_stderr(tmp_path):
    """OpenUSD's C++ 'Warning: in _ReportErrors ...' is not printed before our line; -v shows it."""
    stage = tmp_path / "ref.usda"
    stage.write_text(_MISSING_REFERENCE)
    argv = [sys.executable, "-m", "usdanim", "render", str(stage), "-o", str(tmp_path / "x.png")]
    r = subprocess.run(argv, capture_output=True, text=True, timeout=300)
    assert r.returncode == 1
    assert r.stderr.strip().splitlines() == [
        f"usdanim render: error: {stage}: nothing to frame: the stage has no visible mesh"
    ], r.stderr
    r = subprocess.run([*argv, "-v"], capture_output=True, text=True, timeout=300)
    assert "usdanim: INFO: OpenUSD: " in r.stderr and "missing_layer.usda" in r.stderr, r.stderr
    assert "Warning: in _ReportErrors" not in r.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ref.usda"]


def test_python_warnings_and_other_loggers_are_logged(caplog):
    import logging
    import warnings

    from usdanim.cli import diagnostics_to_log

    with warnings.catch_warnings():
        warnings.simplefilter("always")
        with caplog.at_level(logging.INFO, logger="usdanim"), diagnostics_to_log():
            warnings.warn("a library's warning", UserWarning, stacklevel=1)
            logging.getLogger("pygltflib").warning("a library's log record")
    texts = [r.getMessage() for r in caplog.records if r.name == "usdanim.diagnostics"]
    assert texts == ["UserWarning: a library's warning", "pygltflib: a library's log record"]


def test_sigterm_stops_a_batch_and_its_workers(tmp_path):
    """bvh2usd DIR -j 2 terminated while both workers are mid-write: exit 143, one line,
    the output folder empty (the items queued behind them are not started either)."""
    src, out = tmp_path / "in", tmp_path / "out"
    src.mkdir()
    out.mkdir()
    for name in "abcd":
        shutil.copy(SAMPLES / "walk.bvh", src / f"{name}.bvh")
    argv = [sys.executable, "-m", "usdanim", "bvh2usd", str(src), "-o", f"{out}/", "-j", "2"]
    proc = slow_write.start_staged(argv, tmp_path / "hook")
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 143, err
    assert err.strip().splitlines() == ["usdanim bvh2usd: terminated"], err
    assert snapshot(out) == {}
