"""Joint name matching: the five real BVH files and common naming conventions onto the
CMU-named walk skeleton. Expected pairs are written by hand from the files' hierarchies."""

from __future__ import annotations

import json

import numpy as np
import pytest

from usdanim.bvh import read_bvh
from usdanim.errors import InputError
from usdanim.motion import walk_skeleton
from usdanim.motion.joint_map import joint_roles, map_joints, read_joint_map_json, split_name
from usdanim.skeleton import Skeleton

# Target (walk skeleton, CMU names) <- source joint, per real file; None = left unmapped.
SIDES = {
    "L": ("Left", "L", "_L"),
    "R": ("Right", "R", "_R"),
}


def _same_names(side_word):
    w = side_word
    return {
        f"{w}Shoulder": f"{w}Shoulder",
        f"{w}Arm": f"{w}Arm",
        f"{w}ForeArm": f"{w}ForeArm",
        f"{w}Hand": f"{w}Hand",
        f"{w}UpLeg": f"{w}UpLeg",
        f"{w}Leg": f"{w}Leg",
        f"{w}Foot": f"{w}Foot",
    }


EXPECTED = {
    "cmu_12_01_walk.bvh": {
        "Hips": "Hips", "LowerBack": "LowerBack", "Spine": "Spine", "Spine1": "Spine1",
        "Neck": "Neck", "Neck1": "Neck1", "Head": "Head", "LHipJoint": "LHipJoint",
        "RHipJoint": "RHipJoint", **_same_names("Left"), **_same_names("Right"),
    },
    "ad_fair1_dab.bvh": {
        "Hips": "Hips", "LowerBack": "Spine", "Spine": "Spine2", "Spine1": "Spine3",
        "Neck": "Neck", "Neck1": None, "Head": "Head", "LHipJoint": None,
        **_same_names("Left"), **_same_names("Right"),
    },
    "ad_rokoko_jesse_dance.bvh": {
        "Hips": "Hips", "LowerBack": "Spine", "Spine": "Spine1", "Spine1": "Spine2",
        "Neck": "Neck", "Head": "Head", **_same_names("Left"), **_same_names("Right"),
    },
    "bandai1_bow_masculinity_001.bvh": {
        "Hips": "Hips", "LowerBack": "Spine", "Spine": None, "Spine1": "Chest",
        "Neck": "Neck", "Head": "Head",
        "LeftShoulder": "Shoulder_L", "LeftArm": "UpperArm_L", "LeftForeArm": "LowerArm_L",
        "LeftHand": "Hand_L", "LeftUpLeg": "UpperLeg_L", "LeftLeg": "LowerLeg_L",
        "LeftFoot": "Foot_L", "LeftToeBase": "Toes_L",
        "RightShoulder": "Shoulder_R", "RightArm": "UpperArm_R", "RightForeArm": "LowerArm_R",
        "RightHand": "Hand_R", "RightUpLeg": "UpperLeg_R", "RightLeg": "LowerLeg_R",
        "RightFoot": "Foot_R", "RightToeBase": "Toes_R",
    },
    # Old CMU / Perfume style: LeftShoulder is the UPPER ARM (its child is LeftElbow).
    "bvhpython_test_mocapbank.bvh": {
        "Hips": "Hips", "LowerBack": "Chest", "Spine": None, "Spine1": "Chest2",
        "Neck": "Neck", "Head": "Head",
        "LeftShoulder": "LeftCollar", "LeftArm": "LeftShoulder", "LeftForeArm": "LeftElbow",
        "LeftHand": "LeftWrist", "LeftUpLeg": "LeftHip", "LeftLeg": "LeftKnee",
        "LeftFoot": "LeftAnkle", "LeftToeBase": None,
        "RightShoulder": "RightCollar", "RightArm": "RightShoulder",
        "RightForeArm": "RightElbow", "RightHand": "RightWrist", "RightUpLeg": "RightHip",
        "RightLeg": "RightKnee", "RightFoot": "RightAnkle",
    },
}  # fmt: skip


@pytest.fixture(scope="module")
def target():
    return walk_skeleton()


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_real_files_map_onto_the_cmu_walk_skeleton(shared_data, target, name):
    source = read_bvh(shared_data / "bvh" / name).to_motion().skeleton
    jmap = map_joints(source, target)
    got = jmap.as_dict()
    for t, s in EXPECTED[name].items():
        assert got.get(t) == s, (t, got.get(t), s)
    # Nothing maps across sides, and no source joint drives two targets.
    for t, s in got.items():
        assert split_name(t)[0] == split_name(s)[0], (t, s)
    assert len(set(got.values())) == len(got)
    report = jmap.report()
    assert f"{len(got)} of {target.n_joints} target joints mapped" in report
    assert "LeftArm" in report and "unmapped target joints" in report


def _skeleton(spec: str) -> Skeleton:
    """'child<parent' lines; the first line is the root."""
    names, parents = [], []
    for line in spec.split():
        child, _, parent = line.partition("<")
        names.append(child.replace("~", " "))
        parents.append(names.index(parent.replace("~", " ")) if parent else -1)
    rest = np.tile(np.eye(4), (len(names), 1, 1))
    rest[:, 3, 1] = 1.0
    return Skeleton(tuple(names), np.array(parents), rest)


def _chain(prefix, parts, parent):
    out, up = [], parent
    for p in parts:
        name = prefix.format(p)
        out.append(f"{name}<{up}")
        up = name
    return out


MIXAMO = "\n".join(
    ["mixamorig:Hips"]
    + _chain(
        "mixamorig:{}",
        ["Spine", "Spine1", "Spine2", "Neck", "Head", "HeadTop_End"],
        "mixamorig:Hips",
    )
    + _chain(
        "mixamorig:Left{}", ["Shoulder", "Arm", "ForeArm", "Hand", "HandThumb1"], "mixamorig:Spine2"
    )
    + _chain("mixamorig:Right{}", ["Shoulder", "Arm", "ForeArm", "Hand"], "mixamorig:Spine2")
    + _chain("mixamorig:Left{}", ["UpLeg", "Leg", "Foot", "ToeBase", "Toe_End"], "mixamorig:Hips")
    + _chain("mixamorig:Right{}", ["UpLeg", "Leg", "Foot", "ToeBase"], "mixamorig:Hips")
)
PERFUME = "\n".join(
    ["Hips"]
    + _chain("{}", ["Chest", "Chest2", "Chest3", "Chest4", "Neck", "Head"], "Hips")
    + _chain("Left{}", ["Collar", "Shoulder", "Elbow", "Wrist"], "Chest4")
    + _chain("Right{}", ["Collar", "Shoulder", "Elbow", "Wrist"], "Chest4")
    + _chain("Left{}", ["Hip", "Knee", "Ankle", "Toe"], "Hips")
    + _chain("Right{}", ["Hip", "Knee", "Ankle", "Toe"], "Hips")
)
UNREAL = "\n".join(
    ["root", "pelvis<root"]
    + _chain("{}", ["spine_01", "spine_02", "spine_03", "neck_01", "head"], "pelvis")
    + _chain("{}_l", ["clavicle", "upperarm", "lowerarm", "hand"], "spine_03")
    + ["lowerarm_twist_01_l<lowerarm_l", "upperarm_twist_01_l<upperarm_l"]
    + _chain("{}_r", ["clavicle", "upperarm", "lowerarm", "hand"], "spine_03")
    + _chain("{}_l", ["thigh", "calf", "foot", "ball"], "pelvis")
    + _chain("{}_r", ["thigh", "calf", "foot", "ball"], "pelvis")
)
RIGIFY = "\n".join(
    ["DEF-hips"]
    + _chain("DEF-{}", ["spine", "spine.001", "chest", "neck", "head"], "DEF-hips")
    + _chain(
        "DEF-{}.L", ["shoulder", "upper_arm", "upper_arm.L.001", "forearm", "hand"], "DEF-chest"
    )
    + _chain("DEF-{}.R", ["shoulder", "upper_arm", "forearm", "hand"], "DEF-chest")
    + _chain("DEF-{}.L", ["thigh", "shin", "foot", "toe"], "DEF-hips")
    + _chain("DEF-{}.R", ["thigh", "shin", "foot", "toe"], "DEF-hips")
).replace("DEF-upper_arm.L.001.L", "DEF-upper_arm.L.twist")
BIPED = "\n".join(
    ["Bip01", "Bip01~Pelvis<Bip01", "Bip01~Spine<Bip01~Pelvis"]
    + _chain("Bip01~{}", ["Spine1", "Neck", "Head"], "Bip01~Spine")
    + _chain("Bip01~L~{}", ["Clavicle", "UpperArm", "Forearm", "Hand"], "Bip01~Neck")
    + _chain("Bip01~R~{}", ["Clavicle", "UpperArm", "Forearm", "Hand"], "Bip01~Neck")
    + _chain("Bip01~L~{}", ["Thigh", "Calf", "Foot", "Toe0"], "Bip01~Spine")
    + _chain("Bip01~R~{}", ["Thigh", "Calf", "Foot", "Toe0"], "Bip01~Spine")
)
SMPL = "\n".join(
    ["Pelvis"]
    + _chain("{}", ["Spine1", "Spine2", "Spine3", "Neck", "Head"], "Pelvis")
    + _chain("L_{}", ["Collar", "Shoulder", "Elbow", "Wrist", "Hand"], "Spine3")
    + _chain("R_{}", ["Collar", "Shoulder", "Elbow", "Wrist", "Hand"], "Spine3")
    + _chain("L_{}", ["Hip", "Knee", "Ankle", "Foot"], "Pelvis")
    + _chain("R_{}", ["Hip", "Knee", "Ankle", "Foot"], "Pelvis")
)

CONVENTIONS = {
    "mixamo": (MIXAMO, {
        "Hips": "mixamorig:Hips", "LowerBack": "mixamorig:Spine", "Spine1": "mixamorig:Spine2",
        "Neck": "mixamorig:Neck", "Head": "mixamorig:Head",
        "LeftShoulder": "mixamorig:LeftShoulder", "LeftArm": "mixamorig:LeftArm",
        "LeftForeArm": "mixamorig:LeftForeArm", "LeftHand": "mixamorig:LeftHand",
        "RightArm": "mixamorig:RightArm", "LeftUpLeg": "mixamorig:LeftUpLeg",
        "LeftLeg": "mixamorig:LeftLeg", "LeftFoot": "mixamorig:LeftFoot",
        "LeftToeBase": "mixamorig:LeftToeBase", "RightFoot": "mixamorig:RightFoot",
    }),
    "perfume": (PERFUME, {
        "Hips": "Hips", "LowerBack": "Chest", "Spine1": "Chest4", "Neck": "Neck",
        "Head": "Head", "LeftShoulder": "LeftCollar", "LeftArm": "LeftShoulder",
        "LeftForeArm": "LeftElbow", "LeftHand": "LeftWrist", "RightArm": "RightShoulder",
        "LeftUpLeg": "LeftHip", "LeftLeg": "LeftKnee", "LeftFoot": "LeftAnkle",
        "LeftToeBase": "LeftToe",
    }),
    "unreal": (UNREAL, {
        "Hips": "pelvis", "LowerBack": "spine_01", "Spine": "spine_02", "Spine1": "spine_03",
        "Neck": "neck_01", "Head": "head", "LeftShoulder": "clavicle_l",
        "LeftArm": "upperarm_l", "LeftForeArm": "lowerarm_l", "LeftHand": "hand_l",
        "RightHand": "hand_r", "LeftUpLeg": "thigh_l", "LeftLeg": "calf_l",
        "LeftFoot": "foot_l", "LeftToeBase": "ball_l",
    }),
    "rigify": (RIGIFY, {
        "Hips": "DEF-hips", "LowerBack": "DEF-spine", "Spine": "DEF-spine.001",
        "Spine1": "DEF-chest", "Neck": "DEF-neck", "Head": "DEF-head",
        "LeftShoulder": "DEF-shoulder.L", "LeftArm": "DEF-upper_arm.L",
        "LeftForeArm": "DEF-forearm.L", "LeftHand": "DEF-hand.L", "RightArm": "DEF-upper_arm.R",
        "LeftUpLeg": "DEF-thigh.L", "LeftLeg": "DEF-shin.L", "LeftFoot": "DEF-foot.L",
        "LeftToeBase": "DEF-toe.L",
    }),
    "biped": (BIPED, {
        "Hips": "Bip01 Pelvis", "LowerBack": "Bip01 Spine", "Spine1": "Bip01 Spine1",
        "Neck": "Bip01 Neck", "Head": "Bip01 Head", "LeftShoulder": "Bip01 L Clavicle",
        "LeftArm": "Bip01 L UpperArm", "LeftForeArm": "Bip01 L Forearm",
        "LeftHand": "Bip01 L Hand", "LeftUpLeg": "Bip01 L Thigh", "LeftLeg": "Bip01 L Calf",
        "LeftFoot": "Bip01 L Foot", "LeftToeBase": "Bip01 L Toe0", "RightLeg": "Bip01 R Calf",
    }),
    "smpl": (SMPL, {
        "Hips": "Pelvis", "LowerBack": "Spine1", "Spine": "Spine2", "Spine1": "Spine3",
        "Neck": "Neck", "Head": "Head", "LeftShoulder": "L_Collar", "LeftArm": "L_Shoulder",
        "LeftForeArm": "L_Elbow", "LeftHand": "L_Wrist", "RightHand": "R_Wrist",
        "LeftUpLeg": "L_Hip", "LeftLeg": "L_Knee", "LeftFoot": "L_Ankle",
        "LeftToeBase": "L_Foot",
    }),
}  # fmt: skip


@pytest.mark.parametrize("convention", sorted(CONVENTIONS))
def test_naming_conventions(target, convention):
    spec, expected = CONVENTIONS[convention]
    jmap = map_joints(_skeleton(spec), target)
    got = jmap.as_dict()
    for t, s in expected.items():
        assert got.get(t) == s, (t, got.get(t), s)
    assert not any("twist" in s for s in got.values())


@pytest.mark.parametrize(
    ("name", "side", "base"),
    [
        ("mixamorig:LeftForeArm", "L", "forearm"),
        ("mixamorig1:RightHand", "R", "hand"),
        ("UpperArm_L", "L", "upperarm"),
        ("LHipJoint", "L", "hipjoint"),
        ("RThumb", "R", "thumb"),
        ("LowerBack", None, "lowerback"),
        ("LeftLeg", "L", "leg"),
        ("joint_Root", None, "root"),
        ("l_shoulder", "L", "shoulder"),
        ("Bip01 L Thigh", "L", "thigh"),
        ("DEF-upper_arm.L", "L", "upperarm"),
        ("thigh_r", "R", "thigh"),
        ("hand.R", "R", "hand"),
        ("ArmLeft", "L", "arm"),
        ("Armature|Hips", None, "hips"),
        ("Deformer", None, "deformer"),
        ("Leg", None, "leg"),
    ],
)
def test_split_name(name, side, base):
    assert split_name(name) == (side, base)


def test_shoulder_trap_comes_from_the_hierarchy():
    # The same name 'LeftShoulder' gets two different roles from its children.
    old = joint_roles(_skeleton(PERFUME))
    new = joint_roles(_skeleton(MIXAMO))
    assert old["LeftShoulder"] == "upper_arm.L" and old["LeftCollar"] == "clavicle.L"
    assert new["mixamorig:LeftShoulder"] == "clavicle.L"


def test_json_override_and_report(tmp_path, target):
    source = _skeleton(PERFUME)
    path = tmp_path / "map.json"
    path.write_text(json.dumps({"Spine": "Chest2", "LeftToeBase": None}))
    jmap = map_joints(source, target, overrides=read_joint_map_json(path))
    got = jmap.as_dict()
    assert got["Spine"] == "Chest2" and "LeftToeBase" not in got
    assert got["LeftArm"] == "LeftShoulder"  # automatic pairs stay
    assert "(from map)" in jmap.report() and "LeftToeBase" in jmap.unmapped_targets
    again = map_joints(source, target, overrides=json.loads(jmap.to_json()))
    assert again.as_dict() == got


def test_bad_maps_and_unmappable_motion(tmp_path, target):
    source = _skeleton(PERFUME)
    with pytest.raises(InputError, match="'Elbowz', which is not a source joint"):
        map_joints(source, target, overrides={"LeftArm": "Elbowz"})
    with pytest.raises(InputError, match="'Tail', which is not a target joint"):
        map_joints(source, target, overrides={"Tail": "Hips"})
    bad = tmp_path / "bad.json"
    bad.write_text('{\n  "LeftArm": "LeftShoulder",\n  oops\n}')
    with pytest.raises(InputError) as info:
        read_joint_map_json(bad)
    assert info.value.line == 3 and str(info.value).startswith(f"{bad}:3: ")
    bad.write_text('["LeftArm"]')
    with pytest.raises(InputError, match="JSON object"):
        read_joint_map_json(bad)
    with pytest.raises(InputError, match="not found"):
        read_joint_map_json(tmp_path / "missing.json")
    robot = _skeleton("base\narm1<base\narm2<arm1\ngrip<arm2")
    with pytest.raises(InputError, match="no joint of the motion maps") as info:
        map_joints(robot, target, source_label="robot.bvh")
    assert str(info.value).startswith("robot.bvh: ")


def test_roles_of_the_walk_skeleton(target):
    roles = joint_roles(target)
    expected = {
        "Hips": "hips", "LowerBack": "spine.0", "Spine": "spine.1", "Spine1": "spine.2",
        "Neck": "neck.0", "Neck1": "neck.1", "Head": "head",
        "LHipJoint": "hip_joint.L", "LeftUpLeg": "thigh.L", "LeftLeg": "shin.L",
        "LeftFoot": "foot.L", "LeftToeBase": "toe.L",
        "RightShoulder": "clavicle.R", "RightArm": "upper_arm.R", "RightForeArm": "forearm.R",
        "RightHand": "hand.R", "LThumb": "finger.L.thumb", "RightHandIndex1": "finger.R.index1",
    }  # fmt: skip
    for joint, role in expected.items():
        assert roles[joint] == role, joint
    assert not any(name.endswith("_end") for name in roles)  # End Site tips have no role


def test_blend_joints_follow_their_drivers_and_are_not_reported_unmapped(target):
    """A fitted character's blend joints (``LeftArm_blend33`` ..) take no source joint:
    the map leaves them to their drivers and its report does not call them unmapped
    (``animate`` printed all 16 of the built-in template's as "unmapped")."""
    from usdanim.motion.blend import add_blend_joints

    bind = target.rest_world()
    blended, _ = add_blend_joints(target, bind, ("LeftArm", "RightUpLeg"), (1 / 3, 2 / 3))
    jmap = map_joints(target, blended)
    followers = {blended.names[b.joint] for b in blended.blends}
    assert len(followers) == 4 and set(jmap.followers) == followers
    assert not followers & set(jmap.as_dict()) and not followers & set(jmap.unmapped_targets)
    plain = map_joints(target, target)
    assert jmap.as_dict() == plain.as_dict()
    report = jmap.report()
    assert f"of {target.n_joints} target joints mapped" in report
    assert "4 blend joints follow their drivers" in report
    assert not any(name in report for name in followers)
