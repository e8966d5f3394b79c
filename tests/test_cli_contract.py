"""The command-line contract, alike for every command (usdanim.commands._types).

An option's value is checked where it is parsed: a bad one is a usage error
(exit 2, argparse's usage and one ``usdanim CMD: error: argument OPTION: ...``
line saying what would do) before any work or output. What only the input can
tell (a frame range against a take's length) is one error line, exit 1, or
one warning per event. A long build answers a signal at once.
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
from conftest import REPO, one_error
from pxr import Usd, UsdSkel

SAMPLES = REPO / "samples"
WALK = SAMPLES / "walk.bvh"  # 108 frames at 30 fps: time codes 0 to 107


def usage_error(result, command: str, option: str, *fragments: str) -> str:
    """Exit 2 and, after argparse's usage, one error line naming ``option``."""
    assert result.code == 2, (result.out, result.err)
    assert "Traceback" not in result.err
    line = result.err.strip().splitlines()[-1]
    assert line.startswith(f"usdanim {command}: error: argument {option}: "), line
    for text in fragments:
        assert text in line, line
    return line


# -- empty paths -----------------------------------------------------------------------

EMPTY_PATHS = [
    (["bvh2usd", WALK, "-o", ""], "-o/--output"),
    (["bvh2usd", "", "-o", "w.usda"], "INPUT"),
    (["usd2bvh", "w.usda", "-o", ""], "-o/--output"),
    (["template", "-o", ""], "-o/--output"),
    (["template", "", "-o", "t.usda"], "SRC"),
    (["template", "m.obj", "--skeleton", "", "-o", "t.usda"], "--skeleton"),
    (["cutout", "p.png", "-o", ""], "-o/--output"),
    (["cutout", "p.png", "-o", "c.usda", "--mask", ""], "--mask"),
    (["joints", "p.png", "-o", ""], "-o/--output"),
    (["fit", "--image", "", "-o", "c.usda"], "--image"),
    (["fit", "--from", "", "-o", "c.usda"], "--from"),
    (["fit", "--image", "p.png", "-o", "c.usda", "--joints", ""], "--joints"),
    (["animate", "c.usda", "--bvh", "", "-o", "a.usda"], "--bvh"),
    (["animate", "c.usda", "--bvh", WALK, "-o", ""], "-o/--output"),
    (["render", "", "-o", "x.png"], "STAGE"),
    (["render", "w.usda", "-o", ""], "-o/--output"),
    (["validate", ""], "FILE"),
    (["export", "w.usda", "-o", ""], "-o/--output"),
    (["blender-import", "w.usda", "-o", ""], "-o/--output"),
    (["demo", "-o", ""], "-o/--output"),
]


@pytest.mark.parametrize(("argv", "option"), EMPTY_PATHS, ids=lambda v: " ".join(map(str, v)))
def test_an_empty_path_is_a_usage_error(run_cli, tmp_path, monkeypatch, argv, option):
    """``-o ""`` is not the current folder (bvh2usd wrote ./walk.usdc and exited 0)."""
    monkeypatch.chdir(tmp_path)
    usage_error(run_cli(*argv), argv[0], option, "an empty path")
    assert list(tmp_path.iterdir()) == []


# -- frame rates -----------------------------------------------------------------------


@pytest.mark.parametrize("fps", ["1e-9", "0", "-3", "0.5", "inf", "nan", "20000", "x"])
@pytest.mark.parametrize("command", ["bvh2usd", "animate"])
def test_bvh2usd_and_animate_refuse_the_same_frame_rates(run_cli, tmp_path, fps, command):
    out = tmp_path / "out.usda"
    argv = {"bvh2usd": [WALK], "animate": [SAMPLES / "template.usda", "--bvh", WALK]}[command]
    r = run_cli(command, *argv, "-o", out, "--fps", fps)
    want = "not a number" if fps == "x" else "a frame rate must be between 1 and 10000"
    usage_error(r, command, "--fps", want)
    assert list(tmp_path.iterdir()) == []


def test_the_command_line_and_the_core_accept_the_same_rates():
    from usdanim.commands._types import FPS_RANGE
    from usdanim.errors import InputError
    from usdanim.motion import resample

    assert FPS_RANGE == resample.FPS_RANGE
    low, high = FPS_RANGE
    for fps in (low, high):
        resample.check_frame_options(fps, None, None)
    for fps in (np.nextafter(low, 0), np.nextafter(high, np.inf), 1e-9):
        with pytest.raises(InputError, match="fps must be between 1 and 10000"):
            resample.check_frame_options(fps, None, None)


def test_a_rate_that_leaves_one_frame_is_refused(run_cli, tmp_path):
    """Frames 0-1 (1/30 s) hold one tick of 1/24 s: one frame is no motion."""
    out = tmp_path / "w.usda"
    r = run_cli("bvh2usd", WALK, "-o", out, "--fps", "24", "--start", "0", "--end", "1")
    one_error(r, "bvh2usd", "resampling 2 frames", "leaves 1 frame", "at least 60 fps")
    assert list(tmp_path.iterdir()) == []


def test_the_lowest_rate_keeps_every_whole_second(run_cli, tmp_path):
    """At 1 fps the take (0 to 107/30 = 3.57 s, from the file's Frame Time) has the time
    codes 0, 1, 2 and 3, read back through OpenUSD."""
    frame_time = float(WALK.read_text().split("Frame Time:")[1].split()[0])
    last = 107 * frame_time
    out = tmp_path / "w.usda"
    assert run_cli("bvh2usd", WALK, "-o", out, "--fps", "1", "-q").code == 0
    stage = Usd.Stage.Open(str(out))
    anim = next(UsdSkel.Animation(p) for p in stage.Traverse() if p.IsA(UsdSkel.Animation))
    times = anim.GetRotationsAttr().GetTimeSamples()
    assert stage.GetTimeCodesPerSecond() == 1.0
    assert times == [float(t) for t in range(int(last) + 1)] == [0.0, 1.0, 2.0, 3.0]


# -- render --frames against the stage's time codes ------------------------------------


@pytest.fixture
def walk_stage(run_cli, tmp_path):
    out = tmp_path / "walk.usda"
    assert run_cli("bvh2usd", WALK, "-o", out, "-q").code == 0
    return out


@pytest.mark.parametrize("frames", ["5000", "5000:", "108:200", "-10:-1", "-50:-20:100"])
def test_render_frames_outside_the_take_are_an_error(run_cli, walk_stage, frames):
    out = walk_stage.parent / "frames"
    r = run_cli("render", walk_stage, "-o", f"{out}/", "--size", "16x16", f"--frames={frames}")
    one_error(r, "render", f"--frames {frames} lies outside", "time codes 0 to 107")
    assert not out.exists()


@pytest.mark.parametrize(
    ("frames", "names"),
    [("100:300", range(100, 108)), ("-5:2", range(0, 3)), ("-50:150:100", [50])],
)
def test_render_frames_partly_outside_warn_once_and_keep_the_inside(
    run_cli, walk_stage, frames, names
):
    out = walk_stage.parent / "frames"
    r = run_cli("render", walk_stage, "-o", f"{out}/", "--size", "16x16", f"--frames={frames}")
    assert r.code == 0, r.err
    lines = r.err.strip().splitlines()
    assert len(lines) == 1 and "WARNING" in lines[0], r.err
    assert f"--frames {frames} reaches beyond the stage's time codes 0 to 107" in lines[0]
    assert sorted(p.name for p in out.iterdir()) == [f"walk.{n:04d}.png" for n in names]


def test_render_any_time_code_of_a_still_stage(run_cli, tmp_path):
    """A stage without a time range (the template) looks the same at every time code."""
    stage = SAMPLES / "template.usda"
    assert not Usd.Stage.Open(str(stage)).HasAuthoredTimeCodeRange()
    r = run_cli("render", stage, "-o", tmp_path / "x.png", "--size", "16x16", "--frames", "5")
    assert r.code == 0 and r.err == "", r.err


# -- one event, one warning ------------------------------------------------------------


@pytest.fixture
def island_mask(tmp_path):
    """The sample's mask with a 10 x 10 px square apart from the figure."""
    import cv2

    mask = cv2.imread(str(SAMPLES / "picture_mask.png"), cv2.IMREAD_UNCHANGED)
    assert not mask[5:15, 5:15].any()
    mask[5:15, 5:15] = 255
    path = tmp_path / "island_mask.png"
    cv2.imwrite(str(path), mask)
    return path


@pytest.mark.parametrize("command", ["cutout", "fit"])
def _recorded_outline(stage_path) -> np.ndarray:
    """The contour loops' points (picture pixels) recorded on /Character/Fit."""
    stage = Usd.Stage.Open(str(stage_path))
    points = stage.GetPrimAtPath("/Character/Fit").GetAttribute("usdanim:contour:points")
    return np.array(points.Get())


@pytest.mark.parametrize("command", ["cutout", "fit"])
def test_an_island_in_the_mask_is_reported_once(run_cli, tmp_path, island_mask, command):
    """The cut-out's island was reported by every tracing of the outline (three times by
    fit); it is reported where the cut-out is made, and still left out of the outline
    the stage records (the same loop as with the sample's own mask)."""
    picture = SAMPLES / "picture.png"
    argv = {"cutout": [picture], "fit": ["--image", picture]}[command]
    out = tmp_path / "c.usda"
    r = run_cli(command, *argv, "--mask", island_mask, "-o", out)
    assert r.code == 0, r.err
    warnings = [line for line in r.err.splitlines() if "island" in line]
    assert len(warnings) == 1, r.err
    assert warnings[0].startswith(
        "usdanim: WARNING: body: 1 island(s) apart from the main outline dropped "
        "(100 px in all; the outline encloses "
    ), warnings
    outline = _recorded_outline(out)
    assert not (outline < 20).all(axis=1).any()  # no point near the island (5-15 px)
    (tmp_path / "plain").mkdir()
    plain = tmp_path / "plain" / "c.usda"
    r = run_cli(command, *argv, "--mask", SAMPLES / "picture_mask.png", "-o", plain, "-q")
    assert r.code == 0 and r.err == "", r.err
    assert np.array_equal(outline, _recorded_outline(plain))


# -- a long build answers signals ------------------------------------------------------

_BLOCKED_BUILD = """
import os, sys, time
import usdanim.template.builtin as builtin
def blocked(vertices):
    print("BUILDING", os.getpid(), flush=True)
    time.sleep(600)  # a build far longer than the test waits
builtin.builtin_template = blocked
"""


@pytest.mark.parametrize(
    ("signum", "status", "word"),
    [(signal.SIGTERM, 143, "terminated"), (signal.SIGINT, 130, "interrupted")],
)
def test_template_build_stops_at_a_signal(tmp_path, signum, status, word):
    """``template --vertices 20000`` builds in a child process (C calls that would see a
    signal only when they return, 13 s later): the command exits at the signal with one
    line and no output, and the child is gone with it."""
    hook = tmp_path / "hook"
    hook.mkdir()
    (hook / "sitecustomize.py").write_text(_BLOCKED_BUILD)
    out = tmp_path / "out"
    out.mkdir()
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(hook), str(REPO)])}
    argv = [sys.executable, "-m", "usdanim", "template", "-o", str(out / "t.usda"),
            "--vertices", "20000"]  # fmt: skip
    proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=env, cwd=out)  # fmt: skip
    line = proc.stdout.readline()
    assert line.startswith("BUILDING"), proc.communicate()
    child = int(line.split()[1])
    assert child != proc.pid
    proc.send_signal(signum)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == status, err
    assert err.strip().splitlines() == [f"usdanim template: {word}"], err
    assert list(out.iterdir()) == []
    deadline = time.monotonic() + 10
    while time.monotonic() < deadline:
        try:
            os.kill(child, 0)
        except ProcessLookupError:
            break
        time.sleep(0.05)
    else:
        pytest.fail(f"the build's process {child} outlived the command")


def test_the_real_template_build_answers_sigterm_at_once(tmp_path):
    """The real ``template --vertices 20000`` (a 9 s build here): SIGTERM 1.5 s in is
    answered within 3.5 s (0.03-0.05 s on a quiet machine; it took 5-7 s when the build
    ran in the command's own process: the signal waited for pymeshlab's or SuperLU's call
    to return; the bar leaves room for a loaded machine, where tearing down the child
    took over 2 s once), 143 with one line, nothing written."""
    out = tmp_path / "out"
    out.mkdir()
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    argv = [sys.executable, "-m", "usdanim", "template", "-o", str(out / "t.usda"),
            "--vertices", "20000"]  # fmt: skip
    proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=env, cwd=out)  # fmt: skip
    time.sleep(1.5)
    assert proc.poll() is None, proc.communicate()
    sent = time.monotonic()
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    took = time.monotonic() - sent
    assert proc.returncode == 143, err
    assert err.strip().splitlines() == ["usdanim template: terminated"], err
    assert took < 3.5, f"exited {took:.1f} s after SIGTERM"
    assert list(out.iterdir()) == []


# -- the other options -----------------------------------------------------------------


@pytest.mark.parametrize(
    ("argv", "option", "fragment"),
    [
        (["cutout", "p.png", "-o", "c.usda", "--rect", "1,2,three,4"], "--rect", "four numbers"),
        (["cutout", "p.png", "-o", "c.usda", "--rect", "1,2,0,40"], "--rect", "positive"),
        (["cutout", "p.png", "-o", "c.usda", "--rect", "1,2,3"], "--rect", "four numbers"),
        (["fit", "--image", "p.png", "-o", "c.usda", "--rect", "1,2,3,inf"], "--rect",
         "finite"),
        (["joints", "p.png", "-o", "j.json", "--rect", "1,2,-30,40"], "--rect", "positive"),
        (["cutout", "p.png", "-o", "c.usda", "--parts", "arm"], "--parts", "NAME=MASK.png"),
        (["cutout", "p.png", "-o", "c.usda", "--parts", "a=1,2,3,0"], "--parts", "positive"),
        (["usd2bvh", "w.usda", "-o", "w.bvh", "--order", ""], "--order", "X, Y and Z once"),
        (["usd2bvh", "w.usda", "-o", "w.bvh", "--order", "XXY"], "--order", "X, Y and Z once"),
        (["usd2bvh", "w.usda", "-o", "w.bvh", "--skeleton", ""], "--skeleton", "starts with /"),
        (["render", "w.usda", "-o", "x.png", "--camera", "Cam"], "--camera", "starts with /"),
        (["render", "w.usda", "-o", "x.png", "--frames", "0:5:0"], "--frames", "step"),
        (["render", "w.usda", "-o", "x.png", "--size=-4x4"], "--size", "WIDTHxHEIGHT"),
        (["render", "w.usda", "-o", "x.png", "--samples", "0"], "--samples", "at least 1"),
        (["render", "w.usda", "-o", "x.png", "--contact-sheet", "0"], "--contact-sheet",
         "at least 1"),
        (["cutout", "p.png", "-o", "c.usda", "--count", "2"], "--count", "between 8"),
        (["bvh2usd", "a.bvh", "-o", "a.usda", "--scale", "0"], "--scale", "between"),
        (["animate", "c.usda", "--bvh", "a.bvh", "-o", "a.usda", "--ground", "1e300"],
         "--ground", "between"),
    ],
    ids=lambda v: " ".join(map(str, v)) if isinstance(v, list) else None,
)  # fmt: skip
def test_bad_option_values_are_usage_errors(run_cli, tmp_path, monkeypatch, argv, option,
                                            fragment):  # fmt: skip
    monkeypatch.chdir(tmp_path)
    usage_error(run_cli(*argv), argv[0], option, fragment)
    assert list(tmp_path.iterdir()) == []


def test_the_parsed_values():
    from usdanim.commands import _types

    assert _types.rectangle(" 1, 2 30,40.4 ") == (1, 2, 30, 40)
    assert _types.named_part("leftArm = 1,2,30,40") == ("leftArm", (1, 2, 30, 40))
    assert _types.named_part("body=masks/body.png") == ("body", "masks/body.png")
    assert _types.rotation_order("zxy") == "ZXY"
    assert _types.prim_path("/Character/Skeleton") == "/Character/Skeleton"
    assert _types.frame_rate("29.97") == 29.97
    with pytest.raises(argparse.ArgumentTypeError):
        _types.nonempty_path("")
    assert _types.nonempty_path(" ") == " "  # a name of one space is a name
