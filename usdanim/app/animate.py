"""Any BVH motion on any character: read, map, retarget, keep the feet down, write.

:func:`animate` is ``usdanim animate`` as a function; :func:`prepare_clip`
does the numerical part for one BVH file (no ``pxr``): the frame range and
frame rate, the joint map (:func:`usdanim.motion.joint_map.map_joints`, a
JSON map overriding it), retargeting (:func:`usdanim.motion.retarget.retarget`)
onto the character's rest pose, and the ground.

The rest pose retargeting starts from is the template's (``restTransforms``;
for a fitted character the template's own rest kept in its fitting record,
``usdanim:fit:templateRestTransforms``, when its bone offsets agree with the
fitted skeleton's). The ground is a plane ``y = ground``: given, or the lowest
point of the mesh as bound (a template's rest pose; a fitted character's pose
in its picture, where it stands). After retargeting, the lowest point of
the feet (the vertices skinned mostly to the foot and toe joints, skinned with
:mod:`usdanim.skinning` at every frame) is put on it, keeping their clearance
in the bind pose, by a vertical offset of the root:

- ``ground_mode="contact"`` (the default): per frame. The frames where the
  performer touches the floor are found on the capture's own feet (its
  lowest foot joint near a running minimum of its height and nearly still,
  :func:`usdanim.motion.floor.contact_frames`); the floor is a smooth curve
  through the character's lowest foot vertex on those frames, never above it
  (:func:`usdanim.motion.floor.floor_through`); the root moves by the ground
  minus that floor at every frame. The capture's own floor drift (a foot a
  few centimetres higher late in a take) goes; on contact frames the planted
  foot is on the ground; a jump keeps its height above the floor
  interpolated under it, so it still leaves the ground.
- ``ground_mode="constant"``: one offset for the whole take puts its lowest
  foot vertex on the ground; the capture's floor drift is kept.

Neither is foot IK: the legs are the capture's, only the root's height moves.
The contact floor is measured on the motion with its root travel, so
``in_place`` finds the same contacts.

Time codes are frame numbers (frame N of the BVH at time code N, so
``start``/``end`` keep the file's timing) at timeCodesPerSecond = the BVH's
frame rate, or ``fps`` (resampled: slerp, lerp) counting from frame 0.
"""

from __future__ import annotations

import logging
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from usdanim.errors import InputError
from usdanim.motion.joint_map import JointMap
from usdanim.motion.resample import check_frame_options, cut_frames, resample_to
from usdanim.motion.rest_pose import rest_skeleton
from usdanim.motion.retarget import Retargeted, RetargetOptions
from usdanim.names import USD_SUFFIXES, sanitize_name, unique_name
from usdanim.skeleton import Motion, Skeleton, descends
from usdanim.template.model import Template

__all__ = [
    "GROUND_MODES",
    "AnimateOptions",
    "AnimatedClip",
    "AnimateResult",
    "rest_skeleton",
    "prepare_clip",
    "foot_track",
    "source_contact",
    "ground_offsets",
    "ground_offset",
    "animate",
]

log = logging.getLogger(__name__)

# Frames skinned at once when measuring the feet (bounds memory to ~100 MB).
_CHUNK = 256
# How the feet are put on the ground (see the module notes).
GROUND_MODES = ("contact", "constant")


@dataclass(frozen=True)
class AnimateOptions:
    """How motions are put on a character (validated on creation; InputError if invalid).

    Attributes
    ----------
    fps : float or None
        Resample to this frame rate; None keeps the BVH's (with several
        motions in one stage: the first one's).
    start, end : int or None
        First and last BVH frame (0-based, inclusive).
    in_place : bool
        Keep the root's height and rotation, drop its horizontal travel.
    up, facing : str
        The capture's up axis and facing over its take
        (:data:`usdanim.motion.retarget.AXES` keys) or ``"auto"``.
    ground : float or None
        Height of the ground (metres); None: the character's lowest rest point.
    ground_mode : str
        ``"contact"`` (default): the floor under the feet found per frame;
        ``"constant"``: one offset for the whole take (see the module notes).
    joint_map : mapping or None
        Target joint → source joint (or None: unmapped) over the automatic map.
    joint_map_path : str or None
        The file ``joint_map`` was read from (named in its errors).
    bake_points : bool
        Write a point cache instead of UsdSkel skinning (see
        :mod:`usdanim.usd.animated_stage`).
    keep_rest_frames : bool
        Keep the capture's leading calibration frames (a T/A pose the take pops
        out of, :func:`usdanim.motion.rest_frames.leading_rest_frames`); by
        default they are dropped (the clip starts after them).
    """

    fps: float | None = None
    start: int | None = None
    end: int | None = None
    in_place: bool = False
    up: str = "auto"
    facing: str = "auto"
    ground: float | None = None
    ground_mode: str = "contact"
    joint_map: Mapping[str, str | None] | None = None
    joint_map_path: str | None = None
    bake_points: bool = False
    keep_rest_frames: bool = False

    def __post_init__(self) -> None:
        check_frame_options(self.fps, self.start, self.end)
        if self.ground_mode not in GROUND_MODES:
            raise InputError(
                f"ground_mode must be one of {', '.join(GROUND_MODES)}, got {self.ground_mode!r}",
                element="ground_mode",
            )
        RetargetOptions(up=self.up, facing=self.facing, ground=self.ground)  # validates

    def retarget_options(self) -> RetargetOptions:
        return RetargetOptions(
            up=self.up, facing=self.facing, in_place=self.in_place, ground=self.ground
        )


@dataclass(frozen=True)
class AnimatedClip:
    """One BVH motion retargeted onto a character.

    Attributes
    ----------
    name : str
        A valid identifier from the BVH's file name (the variant name).
    source : str
        The BVH file.
    motion : Motion
        On the character's skeleton, metres, Y up, feet on the ground.
    times : (F,) float64
        Time codes.
    time_codes_per_second : float
    joint_map : JointMap
    retargeted : Retargeted
        How the motion was retargeted (before the ground offset below).
    ground_offset : (F,) float64
        The vertical offset (metres) added to the root at every frame, after
        retargeting's own joint-based one, so that the feet are on the ground
        (all equal in ``"constant"`` ground mode).
    contact : (F,) bool
        Frames where the feet were found on the floor (``"contact"`` mode;
        all True in ``"constant"`` mode).
    """

    name: str
    source: str
    motion: Motion
    times: np.ndarray
    time_codes_per_second: float
    joint_map: JointMap
    retargeted: Retargeted
    ground_offset: np.ndarray
    contact: np.ndarray


def _foot_vertices(template: Template, feet: Sequence[str]) -> np.ndarray:
    joints = [template.skeleton.index(n) for n in feet]
    strongest = template.joint_indices[np.arange(len(template.points)), 0]
    return np.flatnonzero(np.isin(strongest, joints))


def _skin(template: Template, vertices: np.ndarray, world: np.ndarray) -> np.ndarray:
    from usdanim.skinning import skin_points, skinning_matrices

    skin = skinning_matrices(template.bind_world, world)
    return skin_points(
        template.points[vertices],
        template.joint_indices[vertices],
        template.joint_weights[vertices],
        skin,
    )


def foot_track(template: Template, motion: Motion, feet: Sequence[str]) -> np.ndarray | None:
    """(F,) height (metres) of the lowest foot vertex at every frame.

    ``feet`` names the foot and toe joints; their vertices (those skinned
    mostly to them) are skinned at every frame, in chunks of frames. None when
    no vertex follows the feet.
    """
    vertices = _foot_vertices(template, feet)
    if not len(vertices):
        return None
    heights = np.empty(motion.n_frames)
    for a in range(0, motion.n_frames, _CHUNK):
        part = Motion(
            motion.skeleton,
            motion.rotations[a : a + _CHUNK],
            motion.translations[a : a + _CHUNK],
            motion.frame_time,
        )
        heights[a : a + _CHUNK] = _skin(template, vertices, part.world_matrices())[..., 1].min(1)
    return heights


def source_contact(
    source: Motion, joint_map: JointMap, retargeted: Retargeted, height: float
) -> np.ndarray | None:
    """(F,) bool: the frames where the capture's feet touch its floor.

    ``source`` is the capture as retargeted (same frames); its foot points
    are the joints driving the character's feet (``retargeted.feet``) and
    their descendants (toes, end sites), turned by the capture's rotation to
    y up and scaled by the leg ratio, so that ``height`` (the character's,
    metres) sets the thresholds of :func:`usdanim.motion.floor.contact_frames`.
    None when no joint of the capture drives the feet.
    """
    from usdanim.motion.floor import contact_frames, lowest_point
    from usdanim.motion.quat import forward_kinematics

    skel = source.skeleton
    drives = dict(joint_map.pairs)
    tops = {skel.index(drives[f]) for f in retargeted.feet if drives.get(f) in skel.names}
    if not tops:
        return None
    points = [
        j for j in range(skel.n_joints) if any(j == t or descends(skel.parents, j, t) for t in tops)
    ]
    # Forward kinematics of the feet and their ancestors only (parents come first).
    chain = set(points)
    for j in points:
        while skel.parents[j] >= 0:
            j = int(skel.parents[j])
            chain.add(j)
    order = sorted(chain, key=lambda j: _depth(skel.parents, j))
    where = {j: k for k, j in enumerate(order)}
    parents = np.array([where.get(int(skel.parents[j]), -1) for j in order])
    _, positions = forward_kinematics(
        source.rotations[:, order], source.translations[:, order], parents
    )
    world = positions[:, [where[j] for j in points]]
    scaled = retargeted.leg_ratio * (world @ retargeted.source_rotation.T)
    heights, speeds = lowest_point(scaled, source.frame_time)
    return contact_frames(heights, speeds, source.frame_time, height)


def _depth(parents: np.ndarray, j: int) -> int:
    depth = 0
    while parents[j] >= 0:
        j, depth = int(parents[j]), depth + 1
    return depth


def _desired(template: Template, feet: Sequence[str], ground: float | None) -> float:
    """Where the lowest foot vertex goes: the ground plus the feet's clearance as bound."""
    vertices = _foot_vertices(template, feet)
    base = float(template.points[:, 1].min())
    clearance = float(template.points[vertices, 1].min()) - base
    return (base if ground is None else float(ground)) + clearance


def ground_offsets(
    template: Template,
    motion: Motion,
    feet: Sequence[str],
    ground: float | None = None,
    *,
    contact: np.ndarray | None = None,
) -> np.ndarray:
    """(F,) vertical offsets (metres) for the root that put the feet on the ground.

    ``feet`` names the foot and toe joints. The ground is ``ground``, else the
    lowest point of the mesh as bound (the template's rest pose, or a fitted
    character's pose in its picture: it stands where it stood); the feet keep
    the clearance above it they have in that pose. With ``contact`` ((F,)
    bool, :func:`source_contact`) the floor under the feet is
    :func:`usdanim.motion.floor.floor_through` those frames (per frame);
    without, one offset puts the take's lowest foot vertex on the ground.
    All 0 (and a warning) when no mesh vertex follows the feet.
    """
    from usdanim.motion.floor import CONTACT_GAP, floor_through

    heights = foot_track(template, motion, feet)
    if heights is None:
        log.warning("no mesh vertex follows the feet; the ground offset uses the joints only")
        return np.zeros(motion.n_frames)
    if contact is None:
        floor = np.full(heights.shape, heights.min())
    else:
        floor = floor_through(
            heights, contact, motion.frame_time, max_gap=CONTACT_GAP * template.height
        )
    return _desired(template, feet, ground) - floor


def ground_offset(
    template: Template,
    motion: Motion,
    feet: Sequence[str],
    ground: float | None = None,
) -> float:
    """The one vertical offset (metres) that puts the take's lowest foot vertex on the ground.

    :func:`ground_offsets` without contact frames, as one number.
    """
    return float(ground_offsets(template, motion, feet, ground)[0])


def _frames(motion: Motion, options: AnimateOptions, name: str, fps: float | None):
    """Cut the frame range and resample: (motion, time codes, time codes per second)."""
    cut, frames = cut_frames(motion, options.start, options.end, name=name)
    wanted = options.fps if options.fps is not None else fps
    return resample_to(cut, frames, wanted, name=name)


def _skip_rest_frames(source: Motion, options: AnimateOptions, name: str) -> AnimateOptions:
    """``options`` with ``start`` past the capture's leading calibration frames, if any."""
    from usdanim.motion.quat import forward_kinematics
    from usdanim.motion.rest_frames import leading_rest_frames

    _, positions = forward_kinematics(
        source.rotations, source.translations, source.skeleton.parents
    )
    n_rest = leading_rest_frames(positions, source.frame_time)
    first = 0 if options.start is None else options.start
    last = source.n_frames - 1 if options.end is None else options.end
    if n_rest == 0 or first >= n_rest or last < n_rest:
        return options
    log.info(
        "%s: dropped %d leading calibration frame%s (%d..%d: a pose the take pops out of); "
        "--keep-rest-frames keeps them",
        name,
        n_rest - first,
        "" if n_rest - first == 1 else "s",
        first,
        n_rest - 1,
    )
    return replace(options, start=n_rest)


def prepare_clip(
    template: Template,
    rest: Skeleton,
    bvh_path: str | os.PathLike[str],
    options: AnimateOptions | None = None,
    *,
    fps: float | None = None,
    flat_plane: float | None = None,
) -> AnimatedClip:
    """Read ``bvh_path`` and retarget it onto the character (see the module notes).

    ``rest`` is :func:`rest_skeleton`'s result; ``fps`` the rate to resample to
    when ``options.fps`` is None (None: keep the BVH's). ``flat_plane``, a flat
    character's picture plane (world z, metres), keeps every bone in that plane and
    orders the limbs front to back by the capture's depth
    (:func:`usdanim.motion.flat.flatten_motion`), before the feet go on the ground.
    """
    from usdanim.bvh import read_bvh
    from usdanim.motion.joint_map import map_joints
    from usdanim.motion.retarget import retarget

    options = options or AnimateOptions()
    source = read_bvh(bvh_path).to_motion()
    if not options.keep_rest_frames:
        options = _skip_rest_frames(source, options, str(bvh_path))
    cut, times, tcps = _frames(source, options, str(bvh_path), fps)
    joint_map = map_joints(
        source.skeleton,
        rest,
        overrides=options.joint_map,
        source_label=bvh_path,
        overrides_label=options.joint_map_path,
    )
    rest_points = _skin(template, np.arange(len(template.points)), rest.rest_world())
    # Retargeted with its root travel: the contacts are found on the feet as they walk.
    result = retarget(
        cut,
        rest,
        joint_map,
        replace(options.retarget_options(), in_place=False),
        rest_lowest=float(rest_points[:, 1].min()),
    )
    if flat_plane is not None:
        from usdanim.motion.flat import flatten_motion, follow_joints, layer_of

        driven = {t for t, s in joint_map.pairs if s is not None}
        flat = flatten_motion(result.motion, template.bind_world, flat_plane,
                              layer_of(template.skeleton),
                              follow_joints(template.skeleton, driven))  # fmt: skip
        result = replace(result, motion=flat)
    root = 0 if rest.parents[0] < 0 else int(np.flatnonzero(rest.parents < 0)[0])
    contact = None
    if options.ground_mode == "contact" and result.feet:
        size = float(np.ptp(template.points[:, 1]))
        contact = source_contact(cut, joint_map, result, size)
        if contact is None:
            log.warning("%s: no joint drives the feet; one ground offset for the take", bvh_path)
        elif not contact.any():
            log.warning("%s: the feet never touch the floor; one ground offset", bvh_path)
    offset = ground_offsets(template, result.motion, result.feet, options.ground, contact=contact)
    if contact is None:
        contact = np.ones(len(offset), dtype=bool)
    translations = result.motion.translations.copy()
    if options.in_place:  # as retarget(in_place=True): the root's rest x and z
        translations[:, root, [0, 2]] = rest.rest_local[root, 3, [0, 2]]
        result = replace(result, motion=replace(result.motion, translations=translations.copy()))
    if result.feet:
        translations[:, root, 1] += offset
    motion = replace(result.motion, translations=translations, skeleton=template.skeleton)
    name = sanitize_name(Path(bvh_path).stem)
    log.info(
        "%s: ground (%s) offset %.4g to %.4g m, %d of %d frames in contact",
        bvh_path,
        options.ground_mode,
        offset.min(),
        offset.max(),
        int(contact.sum()),
        len(contact),
    )
    return AnimatedClip(
        name, str(bvh_path), motion, times, tcps, joint_map, result, offset, contact
    )


@dataclass(frozen=True)
class AnimateResult:
    """What :func:`animate` did: the stages written and the clips they hold."""

    outputs: tuple[Path, ...]
    clips: tuple[AnimatedClip, ...]


def animate(
    character: str | os.PathLike[str],
    bvh_paths: Sequence[str | os.PathLike[str]],
    output: str | os.PathLike[str],
    options: AnimateOptions | None = None,
    *,
    variants: bool = False,
    suffix: str = ".usda",
    usdz: bool = False,
) -> AnimateResult:
    """Animate ``character`` with each BVH file and write the result.

    Parameters
    ----------
    character
        A character stage (a template, a fitted character, any UsdSkel asset).
    bvh_paths
        One or more BVH files.
    output
        One BVH: the output file. Several: a folder receiving ``<bvh stem><suffix>``
        each, or with ``variants`` one file with a ``motion`` variant set.
    usdz
        Also package each output as ``<stem>.usdz`` beside it.

    Every input is read, mapped and retargeted before anything is written;
    outputs never overwrite inputs. InputError for bad input.
    """
    from usdanim.fileio import check_not_input
    from usdanim.usd.animated_stage import Clip, load_character, write_animated_stage
    from usdanim.usd.stage import check_usd_suffix

    options = options or AnimateOptions()
    if not bvh_paths:
        raise InputError("give at least one BVH file")
    out = Path(output)
    several = len(bvh_paths) > 1 and not variants
    if several:
        if out.suffix.lower() in USD_SUFFIXES or out.is_file():
            raise InputError("with several BVH files (no --variants) -o must be a folder", path=out)
        check_usd_suffix(Path("x" + suffix))
        targets = [out / (Path(p).stem + suffix) for p in bvh_paths]
        if len({t.resolve() for t in targets}) != len(targets):
            raise InputError("two BVH files have the same name; animate them separately", path=out)
    else:
        check_usd_suffix(out)
        targets = [out]
    inputs = [character, *bvh_paths]
    for target in targets:
        check_not_input(target, inputs)
        if usdz:
            check_not_input(target.with_suffix(".usdz"), inputs)

    loaded = load_character(character)
    template = loaded.template
    rest = rest_skeleton(template, loaded.template_rest)
    clips: list[AnimatedClip] = []
    for path in bvh_paths:
        fps = clips[0].time_codes_per_second if (clips and not several) else None
        clips.append(prepare_clip(template, rest, path, options, fps=fps,
                                  flat_plane=loaded.flat_plane))  # fmt: skip
    if variants:
        seen: set[str] = set()
        for i, clip in enumerate(clips):
            clips[i] = replace(clip, name=unique_name(clip.name, seen))

    def to_clip(c: AnimatedClip) -> Clip:
        comment = f"animated by usdanim animate: {Path(c.source).name} on {Path(character).name}"
        return Clip(c.name, c.motion, c.times, comment)

    written: list[Path] = []
    if several:
        out.mkdir(parents=True, exist_ok=True)
        for clip, target in zip(clips, targets, strict=True):
            loaded = load_character(character) if written else loaded
            written += _write(
                loaded,
                [to_clip(clip)],
                target,
                clip.time_codes_per_second,
                False,
                options.bake_points,
                usdz,
                write_animated_stage,
            )
    else:
        written += _write(
            loaded,
            [to_clip(c) for c in clips],
            targets[0],
            clips[0].time_codes_per_second,
            variants,
            options.bake_points,
            usdz,
            write_animated_stage,
        )
    return AnimateResult(tuple(written), tuple(clips))


def _write(loaded, clips, target, tcps, variants, bake, usdz, writer) -> list[Path]:
    from usdanim.usd.animated_stage import package_usdz

    out = [
        writer(
            loaded, clips, target, time_codes_per_second=tcps, variants=variants, bake_points=bake
        )
    ]
    if usdz and target.suffix.lower() != ".usdz":
        out.append(package_usdz(target, target.with_suffix(".usdz")))
    return out
