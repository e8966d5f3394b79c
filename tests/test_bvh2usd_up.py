"""``bvh2usd --up auto`` (the default): a Z-up capture stands up without being told.

The Z-up capture is made from each shared Y-up one by turning the whole figure +90° about
X (root offset, position and rotation channels; scipy's Euler maths): converted with the
default ``--up auto`` it must give the joint positions of the original, as OpenUSD
evaluates both files (UsdSkel queries), and ``-v`` must say what was detected. The one
shared capture that is Z-up (``ad_fair1_dab.bvh``) must convert as with ``--up z``.
"""

from __future__ import annotations

import logging
import warnings

import numpy as np
import pytest
from conftest import SHARED_BVHS
from pxr import Usd
from scipy.spatial.transform import Rotation
from usdskel_eval import skeleton_query, world_positions

from usdanim.bvh.reader import read_bvh
from usdanim.bvh.writer import write_bvh

#: Y-up -> Z-up: +90° about X takes +y to +z.
_TURN = Rotation.from_euler("x", 90, degrees=True)


def _z_up_copy(src, dst) -> None:
    bvh = read_bvh(src)
    frames = np.array(bvh.frames, dtype=np.float64)
    root = bvh.joints[0]
    assert root.parent < 0 and all(j.parent >= 0 for j in bvh.joints[1:])
    channels = [c.lower() for c in root.channels]
    pos = [channels.index(f"{a}position") for a in "xyz"]
    rot = [i for i, c in enumerate(channels) if c.endswith("rotation")]
    order = "".join(channels[i][0].upper() for i in rot)  # intrinsic, as BVH composes them
    frames[:, pos] = _TURN.apply(frames[:, pos])
    turned = _TURN * Rotation.from_euler(order, frames[:, rot], degrees=True)
    with warnings.catch_warnings():  # at gimbal lock the angles still give the rotation
        warnings.simplefilter("ignore", UserWarning)
        frames[:, rot] = turned.as_euler(order, degrees=True)
    offset = tuple(float(v) for v in _TURN.apply(np.array(root.offset)))
    joints = (type(root)(**{**root.__dict__, "offset": offset}), *bvh.joints[1:])
    write_bvh(type(bvh)(joints=joints, frames=frames, frame_time=bvh.frame_time), dst)


#: The one shared capture that is Z-up already (its head is ~37 units above its feet
#: along z): converted as it is below, the others are turned to Z-up first.
Z_UP_CAPTURE = "ad_fair1_dab.bvh"


@pytest.mark.parametrize("capture", [c for c in SHARED_BVHS if c != Z_UP_CAPTURE])
def test_a_z_up_capture_stands_up_by_itself(shared_data, tmp_path, run_cli, caplog, capture):
    src = shared_data / "bvh" / capture
    zup = tmp_path / "zup.bvh"
    _z_up_copy(src, zup)
    r = run_cli("bvh2usd", src, "-o", tmp_path / "yup.usdc", "--end", "60", "-q")
    assert r.code == 0, r.err
    with caplog.at_level(logging.INFO):
        r = run_cli("bvh2usd", zup, "-o", tmp_path / "auto.usdc", "--end", "60", "-v")
    assert r.code == 0, r.err
    said = r.err + caplog.text
    assert "up axis z detected" in said, said
    r = run_cli("bvh2usd", zup, "-o", tmp_path / "flat.usdc", "--end", "60", "--up", "y", "-q")
    assert r.code == 0, r.err

    frames = range(0, 61, 10)

    def joints(name):
        stage = Usd.Stage.Open(str(tmp_path / name))
        return world_positions(skeleton_query(stage), frames)

    want, got, flat = joints("yup.usdc"), joints("auto.usdc"), joints("flat.usdc")
    height = float(np.ptp(want[0][:, 1]))
    err = np.abs(got - want).max() / height
    print(f"{capture}: Z-up copy with --up auto vs the Y-up original: {err:.2e} of height")
    assert err < 1e-5
    assert np.abs(flat - want).max() > 0.3 * height  # told "y", it lies flat: the test can fail


def test_the_shared_z_up_capture_converts_as_with_up_z(shared_data, tmp_path, run_cli):
    src = shared_data / "bvh" / Z_UP_CAPTURE
    for name, extra in (("auto", ()), ("z", ("--up", "z")), ("y", ("--up", "y"))):
        r = run_cli("bvh2usd", src, "-o", tmp_path / f"{name}.usdc", "--end", "40", *extra, "-q")
        assert r.code == 0, r.err

    def joints(name):
        stage = Usd.Stage.Open(str(tmp_path / f"{name}.usdc"))
        return world_positions(skeleton_query(stage), range(0, 41, 10))

    auto, z, y = joints("auto"), joints("z"), joints("y")
    assert np.array_equal(auto, z)
    height = float(np.ptp(z[0][:, 1]))
    assert height > 1.0 and float(np.ptp(y[0][:, 1])) < 0.5 * height  # --up y: lying down
