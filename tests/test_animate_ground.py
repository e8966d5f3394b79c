"""``usdanim animate`` ground modes: the feet on the ground per frame, jumps kept.

What is measured, and by whom:

- The character's **lowest foot point** at every frame is read from the
  written stage by OpenUSD alone: ``UsdSkel.BakeSkinning`` skins the Body,
  and the foot vertices are those whose strongest influence (the stage's own
  ``primvars:skel:jointIndices``/``jointWeights``) is a joint named ``*Foot*``
  or ``*Toe*``. Its height above the ground (the lowest point of the
  character stage's mesh) is given in % of the character's height.
- The **source capture's contact frames** come from tests/bvh_reference.py
  (an independent BVH reader and FK), in the file's own units and up axis:
  its lowest foot point (joints named ``*foot*``, ``*toe*``, ``*ankle*`` and
  their end sites) against its own floor, the running minimum of that height
  over ±0.5 s. A frame is a contact frame when that point is within 1 % of the
  performer's height (head above lowest foot, median over the take) of the
  floor, or planted: within 3 % of it and moving horizontally slower than
  0.2 heights per second. Every other frame counts as airborne: excluded,
  counted and printed (run ``pytest -s`` to see the table).

The requirement (issue 6), checked for every capture in the shared folder on
the built-in template, the MakeHuman template and a fitted character: on
every contact frame the character's lowest foot is within 1 % of its height
of the ground, and on no frame is it more than 1 % below the ground.
"""

from __future__ import annotations

import numpy as np
import pytest
from bvh_reference import parse, world_positions
from conftest import SHARED_BVHS
from numpy.lib.stride_tricks import sliding_window_view
from pxr import Gf, Usd, UsdGeom, UsdSkel

from usdanim.app.animate import AnimateOptions, animate
from usdanim.motion.floor import (
    contact_frames,
    floor_through,
    lowest_point,
)

BVHS = SHARED_BVHS
# The captures' up axes, read off their hierarchies (the dab's offsets run along +z).
UP = {"ad_fair1_dab.bvh": 2}
TOLERANCE = 0.01  # of the character's height


@pytest.fixture
def character(request):
    return request.getfixturevalue(request.param)


# -- OpenUSD's view of the written stages ------------------------------------------


def character_ground(stage_path) -> tuple[float, float]:
    """(ground, height): the lowest point and the height of the character stage's mesh."""
    stage = Usd.Stage.Open(str(stage_path))
    points = np.array(UsdGeom.Mesh(stage.GetPrimAtPath("/Character/Body")).GetPointsAttr().Get())
    return float(points[:, 1].min()), float(np.ptp(points[:, 1]))


def lowest_foot(stage_path) -> np.ndarray:
    """(T,) lowest y of the foot vertices per time code, via UsdSkel.BakeSkinning."""
    stage = Usd.Stage.Open(str(stage_path))
    times = np.arange(stage.GetStartTimeCode(), stage.GetEndTimeCode() + 0.5)
    root = UsdSkel.Root(stage.GetPrimAtPath("/Character"))
    assert UsdSkel.BakeSkinning(root, Gf.Interval(float(times[0]), float(times[-1])))
    body = stage.GetPrimAtPath("/Character/Body")
    mesh = UsdGeom.Mesh(body)
    points = np.array([np.array(mesh.GetPointsAttr().Get(float(t))) for t in times])
    binding = UsdSkel.BindingAPI(body)
    indices = np.array(binding.GetJointIndicesPrimvar().Get()).reshape(points.shape[1], -1)
    weights = np.array(binding.GetJointWeightsPrimvar().Get()).reshape(points.shape[1], -1)
    skeleton = UsdSkel.Skeleton(stage.GetPrimAtPath("/Character/Skeleton"))
    names = [str(token).split("/")[-1] for token in skeleton.GetJointsAttr().Get()]
    feet = [i for i, n in enumerate(names) if "Foot" in n or "Toe" in n]
    strongest = indices[np.arange(len(indices)), weights.argmax(axis=1)]
    foot = np.isin(strongest, feet)
    assert foot.sum() > 20
    return points[:, foot, 1].min(axis=1)


def usd_hips(stage_path) -> np.ndarray:
    """(T, 3) world position of the Hips joint per time code, via UsdSkel.SkeletonQuery."""
    stage = Usd.Stage.Open(str(stage_path))
    skel = UsdSkel.Skeleton(stage.GetPrimAtPath("/Character/Skeleton"))
    query = UsdSkel.Cache().GetSkelQuery(skel)
    names = [str(token).split("/")[-1] for token in skel.GetJointsAttr().Get()]
    out = []
    for t in np.arange(stage.GetStartTimeCode(), stage.GetEndTimeCode() + 0.5):
        world = query.ComputeJointWorldTransforms(UsdGeom.XformCache(Usd.TimeCode(float(t))))
        out.append(np.array(world[names.index("Hips")]).reshape(4, 4)[3, :3])
    return np.array(out)


# -- the source capture's own contacts (independent reader) -------------------------


def source_contacts(path, text: str | None = None) -> np.ndarray:
    """(F,) bool: the capture's contact frames (see the module notes)."""
    bvh = parse(text if text is not None else path)
    positions = world_positions(bvh)
    names = [j.name.lower() for j in bvh.joints]
    feet = [i for i, n in enumerate(names) if any(k in n for k in ("foot", "toe", "ankle"))]
    head = next(i for i, n in enumerate(names) if "head" in n and not n.endswith("/end"))
    up = UP.get(path.name, 1)
    across = [a for a in range(3) if a != up]
    y = positions[:, feet, up]
    size = float(np.median(positions[:, head, up] - y.min(axis=1)))
    low = y.min(axis=1)
    half = int(round(0.5 / bvh.frame_time))
    floor = sliding_window_view(np.pad(low, half, mode="edge"), 2 * half + 1).min(axis=1)
    n = len(low)
    frames = np.arange(n)
    which = np.array(feet)[y.argmin(axis=1)]
    after, before = np.minimum(frames + 1, n - 1), np.maximum(frames - 1, 0)
    step = positions[after, which][:, across] - positions[before, which][:, across]
    speed = np.linalg.norm(step, axis=1) / ((after - before) * bvh.frame_time) / size
    above = (low - floor) / size
    return (above <= 0.01) | ((above <= 0.03) & (speed < 0.2))


def measure(character, out, path, text=None) -> tuple[np.ndarray, np.ndarray, float]:
    """(above ground / height per frame, the source's contact frames, the height)."""
    ground, height = character_ground(character)
    above = (lowest_foot(out) - ground) / height
    contact = source_contacts(path, text)
    # The stage's time codes are BVH frame numbers (leading calibration frames dropped).
    stage = Usd.Stage.Open(str(out))
    contact = contact[int(stage.GetStartTimeCode()) : int(stage.GetEndTimeCode()) + 1]
    assert len(contact) == len(above)
    return above, contact, height


# -- every capture on the built-in template -------------------------------------------


def test_the_shared_folder_holds_exactly_these_captures(shared_data):
    assert sorted(p.name for p in (shared_data / "bvh").glob("*.bvh")) == sorted(BVHS)


@pytest.mark.parametrize("name", BVHS)
@pytest.mark.parametrize(
    "character",
    ["builtin_stage", "makehuman_stage", "fitted_stage"],
    ids=["built-in", "MakeHuman", "fitted"],
    indirect=True,
)
def test_the_lowest_foot_is_on_the_ground_on_every_contact_frame(
    character, shared_data, tmp_path, name
):
    path = shared_data / "bvh" / name
    out = tmp_path / "out.usdc"
    animate(character, [path], out)  # ground_mode="contact" is the default
    above, contact, _ = measure(character, out, path)
    error = np.abs(above[contact])
    who = character.parent.name.rstrip("0123456789")
    print(
        f"\n{name} on {who}: {contact.sum()} contact frames, "
        f"{(~contact).sum()} airborne (excluded); "
        f"max foot error on contact frames {100 * error.max():.2f} % of height "
        f"(frame {np.flatnonzero(contact)[error.argmax()]}); lowest {100 * above.min():+.3f} %, "
        f"highest {100 * above.max():.1f} %"
    )
    assert contact.sum() >= 0.1 * len(contact)  # enough frames to say something
    assert error.max() < TOLERANCE
    assert above.min() > -TOLERANCE


def test_constant_mode_is_one_offset_and_keeps_the_drift(
    builtin_stage, shared_data, tmp_path, run_cli
):
    """--ground-mode constant: the old behaviour, one vertical offset for the whole take.

    The root's height is then an affine function of the source hips' height
    (scaled by the leg ratio, shifted by one constant) and the take's lowest
    foot point is on the ground; the capture's floor drift stays, so contact
    frames miss the 1 % bound that the default contact mode meets.
    """
    path = shared_data / "bvh" / "cmu_12_01_walk.bvh"
    constant, contact_out = tmp_path / "constant.usdc", tmp_path / "contact.usdc"
    r = run_cli(
        "animate", builtin_stage, "--bvh", path, "-o", constant, "--ground-mode", "constant"
    )
    assert r.code == 0, r.err
    assert run_cli("animate", builtin_stage, "--bvh", path, "-o", contact_out).code == 0
    source_hips = world_positions(parse(path))[:, 0, 1]
    for out, affine in ((constant, True), (contact_out, False)):
        hips = usd_hips(out)[:, 1]
        first = int(Usd.Stage.Open(str(out)).GetStartTimeCode())  # after calibration frames
        take = source_hips[first : first + len(hips)]
        design = np.stack([take, np.ones_like(take)], axis=1)
        fit, *_ = np.linalg.lstsq(design, hips, rcond=None)
        residual = np.abs(design @ fit - hips).max()
        if affine:
            assert residual < 1e-6
        else:
            assert residual > 0.01  # the floor drift (metres) was taken out
    above, contact, _ = measure(builtin_stage, constant, path)
    assert abs(above.min()) < 1e-5
    assert np.abs(above[contact]).max() > 2 * TOLERANCE  # the drift the contact mode removes


def test_bad_ground_mode(builtin_stage, shared_data, tmp_path, run_cli):
    out = tmp_path / "out.usda"
    path = shared_data / "bvh" / "cmu_12_01_walk.bvh"
    r = run_cli("animate", builtin_stage, "--bvh", path, "-o", out, "--ground-mode", "ik")
    assert r.code == 2 and "--ground-mode" in r.err and not out.exists()
    from usdanim.errors import InputError

    with pytest.raises(InputError, match="ground_mode"):
        AnimateOptions(ground_mode="ik")


def _with_hop(text: str, first: int, frames: int, height: float) -> str:
    """The BVH text with a parabolic hop of ``height`` added to the root's Yposition."""
    lines = text.splitlines()
    channels = next(line for line in lines if "CHANNELS" in line).split()[2:]
    column = channels.index("Yposition")
    start = next(i for i, line in enumerate(lines) if line.startswith("Frame Time")) + 1
    for k in range(frames + 1):
        values = lines[start + first + k].split()
        s = k / frames
        values[column] = f"{float(values[column]) + 4 * height * s * (1 - s):.6f}"
        lines[start + first + k] = " ".join(values)
    return "\n".join(lines) + "\n"


def _leg(chain_lengths) -> float:
    return float(np.mean(chain_lengths))


def test_a_jump_still_leaves_the_ground(builtin_stage, builtin_small, shared_data, tmp_path):
    """A 0.5 s hop added to the walk's root: the feet leave the ground by the hop's height.

    The hop's height on the character is the source's times the ratio of leg
    lengths (thigh + shin, from the BVH offsets and the template's joints).
    Compared at the hop's apex with the same walk without the hop.
    """
    path = shared_data / "bvh" / "cmu_12_01_walk.bvh"
    bvh = parse(path)
    names = [j.name for j in bvh.joints]
    source_leg = _leg(
        [
            np.linalg.norm(bvh.joints[names.index(f"{s}Leg")].offset)
            + np.linalg.norm(bvh.joints[names.index(f"{s}Foot")].offset)
            for s in ("Left", "Right")
        ]
    )
    rest = builtin_small.skeleton.rest_world()[:, 3, :3]
    index = builtin_small.skeleton.index
    target_leg = _leg(
        [
            np.linalg.norm(rest[index(f"{s}Leg")] - rest[index(f"{s}UpLeg")])
            + np.linalg.norm(rest[index(f"{s}Foot")] - rest[index(f"{s}Leg")])
            for s in ("Left", "Right")
        ]
    )
    ratio = target_leg / source_leg
    first, frames = 200, 60  # 0.5 s at 120 fps, mid-walk
    # Source units (the performer is about 23 tall): about 0.3 m on the character, the
    # height a 0.5 s flight reaches (g T^2 / 8).
    hop = 5.0
    hopped = tmp_path / "hop.bvh"
    text = _with_hop(path.read_text(), first, frames, hop)
    hopped.write_text(text)
    walk_out, hop_out = tmp_path / "walk.usdc", tmp_path / "hop.usdc"
    animate(builtin_stage, [path], walk_out)
    animate(builtin_stage, [hopped], hop_out)
    walk_above, _, height = measure(builtin_stage, walk_out, path)
    hop_above, contact, _ = measure(builtin_stage, hop_out, hopped, text)
    expected = hop * ratio  # metres
    apex = first + frames // 2
    lifted = (hop_above[apex] - walk_above[apex]) * height
    print(f"\nhop: expected {expected:.3f} m, left the ground by {lifted:.3f} m at the apex")
    assert abs(lifted - expected) < 0.1 * expected
    # The source itself is airborne there, and the feet are down again after the landing.
    assert not contact[first + 5 : first + frames - 5].any()
    after = np.arange(first + frames + 10, len(contact))
    assert np.abs(hop_above[after][contact[after]]).max() < TOLERANCE
    assert hop_above.min() > -TOLERANCE


def test_in_place_finds_the_same_ground(builtin_stage, shared_data, tmp_path):
    path = shared_data / "bvh" / "cmu_12_01_walk.bvh"
    moving, still = tmp_path / "moving.usdc", tmp_path / "still.usdc"
    animate(builtin_stage, [path], moving)
    animate(builtin_stage, [path], still, AnimateOptions(in_place=True))
    a, b = usd_hips(moving), usd_hips(still)
    np.testing.assert_allclose(b[:, 1], a[:, 1], atol=1e-9)
    np.testing.assert_allclose(b[:, [0, 2]] - b[0, [0, 2]], 0.0, atol=1e-9)
    assert np.ptp(a[:, 2]) > 1.0


# -- the floor functions on analytic tracks ---------------------------------------------


FPS = 60.0
H = 1.75  # the figure's height (m)


def test_a_steady_drift_is_followed_exactly():
    t = np.arange(240) / FPS  # 4 s
    heights = 0.01 + 0.0125 * t  # the floor rises 5 cm over the take
    contact = contact_frames(heights, np.zeros_like(t), 1 / FPS, H)
    assert contact.all()
    np.testing.assert_allclose(floor_through(heights, contact, 1 / FPS), heights, atol=1e-12)


def test_a_jump_keeps_its_height_above_the_floor_under_it():
    t = np.arange(240) / FPS
    floor = 0.02 * t  # drifting 2 cm/s
    jump = np.zeros_like(t)
    first, frames, top = 90, 30, 0.30  # 0.5 s flight, 30 cm: a vertical jump in place
    s = np.arange(frames + 1) / frames
    jump[first : first + frames + 1] = 4 * top * s * (1 - s)
    heights = floor + jump
    points = np.stack([np.zeros_like(t), heights, np.zeros_like(t)], axis=1)[:, None]
    track, speeds = lowest_point(points, 1 / FPS)
    np.testing.assert_array_equal(track, heights)
    contact = contact_frames(heights, speeds, 1 / FPS, H)
    airborne = np.flatnonzero(~contact)
    assert airborne.min() == first + 1 and airborne.max() == first + frames - 1
    found = floor_through(heights, contact, 1 / FPS)
    kept = heights - found
    # The floor under the flight is the drift's line: the jump keeps all its height.
    np.testing.assert_allclose(kept[first + frames // 2], top, atol=1e-9)
    np.testing.assert_allclose(found, floor, atol=1e-9)
    assert np.all(kept >= 0)


def test_a_sliding_foot_touches_a_fast_low_one_does_not():
    n = 120
    heights = np.full(n, 0.05)
    speeds = np.zeros(n)
    heights[40:60] += 0.01  # 1 cm up, sliding at 1 H/s: tolerance 1 % H = 1.75 cm
    speeds[40:60] = 1.0 * H
    heights[80:90] += 0.005  # 5 mm up but swinging at 2 H/s: never contact
    speeds[80:90] = 2.0 * H
    contact = contact_frames(heights, speeds, 1 / FPS, H)
    assert contact[40:60].all() and not contact[80:90].any()
    assert contact[:40].all() and contact[60:80].all() and contact[90:].all()


def test_short_flights_are_contact():
    n = 120
    heights = np.zeros(n)
    heights[30:36] = 0.10  # 6 frames off the floor: contacts 0.117 s apart, no flight
    heights[60:80] = 0.10  # 20 frames: a flight of 0.35 s
    contact = contact_frames(heights, np.zeros(n), 1 / FPS, H)
    np.testing.assert_array_equal(np.flatnonzero(~contact), np.arange(60, 80))


def test_the_floor_is_never_above_the_feet_and_falls_back_to_constant():
    rng = np.random.default_rng(4)
    for _ in range(20):
        heights = np.cumsum(rng.normal(0, 0.004, 300)) + rng.normal(0, 0.002, 300)
        speeds = np.abs(rng.normal(0, 0.6 * H, 300))
        contact = contact_frames(heights, speeds, 1 / FPS, H)
        assert np.all(floor_through(heights, contact, 1 / FPS) <= heights)
    heights = rng.normal(1.0, 0.1, 50)
    np.testing.assert_array_equal(
        floor_through(heights, np.zeros(50, bool), 1 / FPS), np.full(50, heights.min())
    )


def test_lowest_point_height_and_speed():
    t = np.arange(8) / FPS
    a = np.stack([t * 2.0, 0.1 + 0 * t, 0 * t], axis=1)  # 2 m/s along x, 10 cm up
    b = np.stack([0 * t, 0.21 - 2 * t, t * 1.5], axis=1)  # 2.5 m/s down and along z
    heights, speeds = lowest_point(np.stack([a, b], axis=1), 1 / FPS)
    np.testing.assert_allclose(heights, np.minimum(a[:, 1], b[:, 1]))  # b is lower from frame 4
    np.testing.assert_allclose(speeds, [2.0] * 4 + [2.5] * 4)  # each the lowest point's own
    heights, speeds = lowest_point(np.array([[[0.0, 1.0, 0.0]]]), 1 / FPS)
    assert heights.tolist() == [1.0] and speeds.tolist() == [0.0]
    with pytest.raises(ValueError):
        lowest_point(np.zeros((3, 0, 3)), 1 / FPS)


def test_max_gap_bounds_how_far_a_planted_foot_stays_above_the_floor():
    """A one-frame bump on contact frames is shaved by the smoothing, but never by
    more than ``max_gap``; without a bound it is shaved by more."""
    heights = np.zeros(60)
    heights[30] = 0.05  # a foot changing over lifts the lowest point for one frame
    contact = np.ones(60, dtype=bool)
    free = floor_through(heights, contact, 1 / FPS)
    bounded = floor_through(heights, contact, 1 / FPS, max_gap=0.01)
    assert heights[30] - free[30] > 0.01  # the smoothing alone leaves the foot higher up
    assert np.all(heights - bounded <= 0.01 + 1e-12)
    assert np.all(bounded <= heights)
