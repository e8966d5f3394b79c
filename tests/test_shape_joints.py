"""2D joints from the cut-out's shape: usdanim.fit.joints.shape_joints, usdanim joints, fit
with none.

Ground truth: the sample figure generator (usdanim.image.sample) draws each pose
from its joints, so its joints are exact; the family covers arms lowered, hanging
along the body (touching it at 80 degrees), raised, a T-pose, crouched, wide
proportions, each also mirrored (the figure faces the viewer, so a mirrored
picture swaps left and right). The real drawings ad_char1/2 are scored against
their char_cfg.yaml annotations. Errors are mean distances over the mask's height.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import REPO

from usdanim.fit.joints.joints2d import joints_to_template, read_joints
from usdanim.fit.joints.shape_joints import BodyRatios, ratios_from_template, shape_joints
from usdanim.image.sample import SampleParams, render_sample

#: The sample's joint names -> roles (the sample's Spine1 and toes are not estimated).
ROLE = {"Hips": "hips", "Neck": "neck.0", "Head": "head"}
for _s, _S in (("Left", "L"), ("Right", "R")):
    ROLE.update({f"{_s}Arm": f"upper_arm.{_S}", f"{_s}ForeArm": f"forearm.{_S}",
                 f"{_s}Hand": f"hand.{_S}", f"{_s}UpLeg": f"thigh.{_S}",
                 f"{_s}Leg": f"shin.{_S}", f"{_s}Foot": f"foot.{_S}"})  # fmt: skip

POSES = {
    "lowered": {},
    "along_body_70": dict(arm_angle=(70, 72), elbow_bend=(10, 8)),
    "along_body_80": dict(arm_angle=(80, 82), elbow_bend=(5, 5)),
    "raised": dict(arm_angle=(-40, -50), elbow_bend=(10, 20)),
    "t_pose": dict(arm_angle=(0, 5), elbow_bend=(0, 0)),
    "crouched": dict(knee_bend=(40, 45), leg_spread=(25, 25)),
    "wide": dict(arm_angle=(30, 60), girth=1.2, head_size=1.3),
    "long_limbs": dict(arm_angle=(55, 35), arm_length=1.15, leg_length=1.1, figure_height=0.9),
}


def _swap(role: str) -> str:
    return role[:-1] + ("R" if role[-1] == "L" else "L") if role[-2:] in (".L", ".R") else role


def _case(name: str, mirror: bool):
    s = render_sample(SampleParams(**POSES[name]))
    mask = s.mask
    truth = {ROLE[n]: np.array(xy) for n, xy in s.joints.items() if n in ROLE}
    if mirror:
        w = mask.shape[1]
        mask = mask[:, ::-1]
        truth = {_swap(k): np.array([w - v[0], v[1]]) for k, v in truth.items()}
    return s, mask, truth


def _errors(found: dict, truth: dict, mask) -> dict:
    h = float(np.ptp(np.argwhere(mask)[:, 0]))
    return {k: float(np.hypot(*(np.asarray(found[k]) - truth[k]))) / h for k in truth}


@pytest.mark.parametrize("mirror", [False, True], ids=["as_drawn", "mirrored"])
@pytest.mark.parametrize("name", list(POSES))
def test_generated_figures(name, mirror):
    _, mask, truth = _case(name, mirror)
    found = shape_joints(mask)
    err = _errors(found.joints, truth, mask)
    mean = float(np.mean(list(err.values())))
    worst = max(err, key=err.get)
    print(
        f"\n{name} {'mirrored' if mirror else ''}: mean {mean:.2%}, worst {worst} {err[worst]:.2%}"
    )
    assert set(found.joints) == set(truth)
    assert all(0.0 <= c <= 1.0 for c in found.confidence.values())
    assert mean <= 0.04
    assert err[worst] <= 0.10


def test_mirror_swaps_left_and_right():
    _, mask, _ = _case("lowered", False)
    a, b = shape_joints(mask), shape_joints(mask[:, ::-1])
    w = mask.shape[1]
    for role, (x, y) in a.joints.items():
        bx, by = b.joints[_swap(role)]
        assert abs((w - bx) - x) < 0.01 * mask.shape[0] and abs(by - y) < 0.01 * mask.shape[0]


def test_builtin_ratios_are_the_builtin_templates():
    from usdanim.app.template import load_template

    got = ratios_from_template(load_template(REPO / "samples" / "template.usda"))
    want = BodyRatios()
    for field in want.__dataclass_fields__:
        assert getattr(got, field) == pytest.approx(getattr(want, field), abs=0.002), field


def test_empty_and_blob_masks():
    with pytest.raises(ValueError, match="empty"):
        shape_joints(np.zeros((50, 50), bool))
    yy, xx = np.mgrid[:200, :200]
    with pytest.raises(ValueError, match="extremities|too small"):
        shape_joints((xx - 100) ** 2 + (yy - 100) ** 2 < 70**2)


# -- fitted with no joints file --------------------------------------------------------


@pytest.fixture(scope="module")
def template():
    from usdanim.app.template import load_template

    return load_template(REPO / "samples" / "template.usda")


def _fit_score(template, picture, mask_path, mask, truth_names):
    from usdanim.app.fit_run import fit_picture
    from usdanim.fit.body.pipeline import template_mask

    ch, _ = fit_picture(picture, template=template, mask=mask_path, texture=False)
    r = ch.result
    fitted = template_mask(r.points, template.faces, r.camera)
    iou = float(np.sum(fitted & mask) / np.sum(fitted | mask))
    names = list(template.skeleton.names)
    px = r.camera.world_to_pixel(r.joints)
    h = float(np.ptp(np.argwhere(mask)[:, 0]))
    err = [np.linalg.norm(px[names.index(n)] - np.asarray(xy)) / h for n, xy in truth_names.items()]
    return iou, float(np.mean(err))


@pytest.mark.parametrize("name", ["lowered", "along_body_80", "raised", "crouched", "wide"])
def test_fit_without_joints_generated(template, tmp_path, name, caplog):
    from usdanim.image.io import write_image

    s, mask, _ = _case(name, name == "raised")
    if name == "raised":  # mirrored: the truth's names swap sides
        w = mask.shape[1]
        truth = {}
        for n, (x, y) in s.joints.items():
            if n in ROLE:
                other = n.replace("Left", "@").replace("Right", "Left").replace("@", "Right")
                truth[other] = (w - x, y)
        image = s.image[:, ::-1]
    else:
        truth = {n: xy for n, xy in s.joints.items() if n in ROLE}
        image = s.image
    write_image(tmp_path / "p.png", image)
    write_image(tmp_path / "m.png", mask)
    with caplog.at_level("INFO"):
        iou, err = _fit_score(template, tmp_path / "p.png", tmp_path / "m.png", mask, truth)
    assert "found from the cut-out's shape" in caplog.text
    print(f"\n{name}: fitted with no joints file: IoU {iou:.4f}, mean joint error {err:.2%}")
    assert iou >= 0.95
    assert err <= 0.04


@pytest.mark.parametrize("name", ["ad_char1", "ad_char2"])
def test_fit_without_joints_real_drawings(template, shared_data, name):
    from usdanim.image.io import read_mask

    folder = shared_data / "pictures" / name
    kind, roles = read_joints(folder / "char_cfg.yaml")
    truth = joints_to_template(kind, roles, template.skeleton)
    import yaml

    cfg = yaml.safe_load((folder / "char_cfg.yaml").read_text())
    mask = read_mask(folder / "mask.png", (cfg["width"], cfg["height"]))
    raw = _errors(shape_joints(mask).joints, {k: np.array(v) for k, v in roles.items()}, mask)
    iou, err = _fit_score(template, folder / "texture.png", folder / "mask.png", mask, truth)
    print(f"\n{name}: found joints {np.mean(list(raw.values())):.2%} from the annotations; "
          f"fitted with no joints file: IoU {iou:.4f}, mean joint error {err:.2%}")  # fmt: skip
    assert np.mean(list(raw.values())) <= 0.08
    assert err <= 0.08


# -- usdanim joints ------------------------------------------------------------------------


def test_joints_command_round_trip(run_cli, tmp_path, shared_data):
    folder = shared_data / "pictures" / "ad_char2"
    tpl = REPO / "samples" / "template.usda"
    r = run_cli("fit", "--image", folder / "texture.png", "--mask", folder / "mask.png",
                "--template", tpl, "-o", tmp_path / "auto.usda")  # fmt: skip
    assert r.code == 0, r.err
    assert "found from the cut-out's shape" in r.out and "Traceback" not in r.err
    out = tmp_path / "joints.json"
    r = run_cli("joints", folder / "texture.png", "--mask", folder / "mask.png", "-o", out)
    assert r.code == 0, r.err
    overlay = tmp_path / "joints_overlay.png"
    assert overlay.is_file()
    data = json.loads(out.read_text())
    assert set(data["joints"]) == set(data["confidence"])
    assert {"Head", "Neck", "Hips", "LeftHand", "RightFoot"} <= set(data["joints"])
    # a user corrects a joint by hand and passes the file back
    data["joints"]["LeftHand"][1] += 3.0
    out.write_text(json.dumps(data))
    kind, roles = read_joints(out, size=(333, 392))
    assert kind == "names" and roles["LeftHand"] == tuple(data["joints"]["LeftHand"])
    stage = tmp_path / "c.usda"
    r = run_cli("fit", "--image", folder / "texture.png", "--mask", folder / "mask.png",
                "--joints", out, "--template", tpl, "-o", stage)  # fmt: skip
    assert r.code == 0, r.err
    assert "found from the cut-out's shape" not in r.out + r.err
    assert stage.is_file()


def test_joints_command_errors(run_cli, tmp_path):
    r = run_cli("joints", tmp_path / "missing.png", "-o", tmp_path / "j.json")
    assert r.code == 1 and "missing.png" in r.err and "Traceback" not in r.err
    r = run_cli("joints", REPO / "samples" / "picture.png", "-o", tmp_path / "j.txt")
    assert r.code == 1 and ".json" in r.err
    assert not (tmp_path / "j.txt").exists()
