"""The built-in sample picture: exact ground truth, pose, determinism, committed files."""

import json
import math
import subprocess
import sys

import numpy as np
import pytest
from conftest import REPO

from usdanim.image.io import read_mask, read_picture
from usdanim.image.sample import (
    JOINT_NAMES,
    SampleParams,
    _sd_capsule,
    _sd_polygon,
    figure_sdf,
    render_sample,
)


def _brute_distance(p, boundary):
    return np.sqrt(((p[:, None, :] - boundary[None, :, :]) ** 2).sum(axis=2)).min(axis=1)


def test_capsule_distance_is_exact():
    a, b, ra, rb = np.array([1.0, 2.0]), np.array([4.0, 6.0]), 1.2, 0.5
    # dense boundary of the hull of the two discs, by brute force: points of both circles
    # that no other point of the swept family of discs covers
    t = np.linspace(0, 1, 120)
    centres = a + t[:, None] * (b - a)
    radii = ra + t * (rb - ra)
    ang = np.linspace(0, 2 * np.pi, 360, endpoint=False)
    ring = centres[:, None, :] + radii[:, None, None] * np.stack([np.cos(ang), np.sin(ang)], 1)
    ring = ring.reshape(-1, 2)
    inside = np.hypot(*(ring[:, None, :] - centres[None]).transpose(2, 0, 1)) < radii - 1e-9
    boundary = ring[~inside.any(axis=1)]
    rng = np.random.default_rng(0)
    p = rng.uniform([-2, -1], [7, 9], size=(300, 2))
    d = _sd_capsule(p, a, b, ra, rb)
    covered = (np.hypot(*(p[:, None, :] - centres[None]).transpose(2, 0, 1)) < radii).any(axis=1)
    np.testing.assert_allclose(np.abs(d), _brute_distance(p, boundary), atol=0.03)
    np.testing.assert_array_equal(d < 0, covered)


def test_polygon_distance_is_exact():
    verts = np.array([[0.0, 0.0], [4.0, 0.0], [4.0, 3.0], [2.0, 1.0], [0.0, 3.0]])  # concave
    edges = [np.linspace(verts[i], verts[(i + 1) % 5], 2000) for i in range(5)]
    boundary = np.vstack(edges)
    p = np.random.default_rng(1).uniform([-1, -1], [5, 4], size=(300, 2))
    d = _sd_polygon(p, verts)
    np.testing.assert_allclose(np.abs(d), _brute_distance(p, boundary), atol=0.003)
    assert _sd_polygon(np.array([[1.0, 0.5]]), verts)[0] < 0
    assert _sd_polygon(np.array([[2.0, 2.0]]), verts)[0] > 0  # in the notch


def test_mask_is_the_figure_and_joints_are_inside():
    s = render_sample()
    h, w = s.mask.shape
    assert (w, h) == (512, 768) and s.image.shape == (768, 512, 3)
    yy, xx = np.mgrid[0:h, 0:w] + 0.5
    np.testing.assert_array_equal(s.mask, figure_sdf(s.params, np.stack([xx, yy], -1)) < 0)
    assert set(s.joints) == set(JOINT_NAMES)
    for name, (x, y) in s.joints.items():
        assert s.mask[int(y), int(x)], name
    # the figure faces the viewer: its left side is on the picture's right
    assert s.joints["LeftHand"][0] > s.joints["Hips"][0] > s.joints["RightHand"][0]
    # a few parts in their anatomical order (y down)
    ys = [s.joints[n][1] for n in ("Head", "Neck", "Spine1", "Hips", "LeftLeg", "LeftFoot")]
    assert ys == sorted(ys)
    assert 0.15 < s.mask.mean() < 0.4
    ys, xs = np.nonzero(s.mask)
    assert xs.min() > 10 and xs.max() < w - 10 and ys.min() > 10 and ys.max() < h - 10


def _angle(a, b):
    """Angle of a->b below the horizontal, degrees (pixels: y down)."""
    return math.degrees(math.atan2(b[1] - a[1], abs(b[0] - a[0])))


def test_pose_differs_from_a_t_pose():
    j = render_sample().joints
    assert _angle(j["LeftArm"], j["LeftForeArm"]) == pytest.approx(45.0, abs=0.01)
    assert _angle(j["RightArm"], j["RightForeArm"]) == pytest.approx(48.0, abs=0.01)
    thigh = np.subtract(j["RightLeg"], j["RightUpLeg"])
    shin = np.subtract(j["RightFoot"], j["RightLeg"])
    cos = thigh @ shin / np.linalg.norm(thigh) / np.linalg.norm(shin)
    assert math.degrees(math.acos(cos)) == pytest.approx(14.0, abs=0.01)  # a bent knee


def test_background_is_not_uniform():
    s = render_sample()
    bg = s.image[~s.mask]
    assert bg.std(axis=0).min() > 0.03
    assert np.abs(s.image[20, 20] - s.image[-20, 20]).max() > 0.1  # the gradient


def test_deterministic_and_variants_differ():
    a = render_sample(SampleParams(noise=0.02, seed=3))
    b = render_sample(SampleParams(noise=0.02, seed=3))
    np.testing.assert_array_equal(a.image, b.image)
    c = render_sample(SampleParams(noise=0.02, seed=4))
    assert not np.array_equal(a.image, c.image)
    np.testing.assert_array_equal(a.mask, c.mask)  # grain does not move the figure
    d = render_sample(SampleParams(width=300, height=400, arm_angle=(20.0, 70.0), girth=1.3))
    assert d.mask.shape == (400, 300)
    assert _angle(d.joints["LeftArm"], d.joints["LeftForeArm"]) == pytest.approx(20.0, abs=0.01)
    with pytest.raises(ValueError):
        SampleParams(width=8)


def test_committed_samples_are_the_generators_output(tmp_path):
    subprocess.run(
        [sys.executable, str(REPO / "tools" / "make_sample_picture.py"), "--out", str(tmp_path)],
        check=True,
        capture_output=True,
    )
    for name in ("picture.png", "picture_mask.png", "picture_joints.json"):
        assert (tmp_path / name).read_bytes() == (REPO / "samples" / name).read_bytes(), name
    truth = render_sample()
    pic = read_picture(REPO / "samples" / "picture.png")
    assert np.abs(pic.rgb - truth.image).max() <= 0.5 / 255 + 1e-6
    np.testing.assert_array_equal(read_mask(REPO / "samples" / "picture_mask.png", pic.size),
                                  truth.mask)  # fmt: skip
    joints = json.loads((REPO / "samples" / "picture_joints.json").read_text())["joints"]
    for name, xy in truth.joints.items():
        np.testing.assert_allclose(joints[name], xy, atol=1e-4)
