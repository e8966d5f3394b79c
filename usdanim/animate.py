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
in its picture, where it stands). After retargeting, one constant vertical
offset puts the lowest point of the feet (the vertices skinned mostly to
the foot and toe joints, skinned with :mod:`usdanim.skinning` at every frame)
on it, keeping their clearance in the bind pose: a standing character stands
on the ground, a jumping one leaves it. The capture's own floor drift (a foot
a few centimetres higher late in a take) is kept: there is no foot IK.

Time codes are frame numbers (frame N of the BVH at time code N, so
``start``/``end`` keep the file's timing) at timeCodesPerSecond = the BVH's
frame rate, or ``fps`` (resampled: slerp, lerp) counting from frame 0.
"""

from __future__ import annotations

import logging
import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from usdanim.errors import InputError
from usdanim.motion.joint_map import JointMap
from usdanim.motion.retarget import Retargeted, RetargetOptions
from usdanim.names import sanitize_name
from usdanim.skeleton import Motion, Skeleton
from usdanim.template.model import Template

__all__ = [
    "AnimateOptions",
    "AnimatedClip",
    "AnimateResult",
    "rest_skeleton",
    "prepare_clip",
    "ground_offset",
    "animate",
]

log = logging.getLogger(__name__)

# Frames skinned at once when measuring the feet (bounds memory to ~100 MB).
_CHUNK = 256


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
        The capture's up axis and facing at its first frame
        (:data:`usdanim.motion.retarget.AXES` keys) or ``"auto"``.
    ground : float or None
        Height of the ground (metres); None: the character's lowest rest point.
    joint_map : mapping or None
        Target joint → source joint (or None: unmapped) over the automatic map.
    bake_points : bool
        Write a point cache instead of UsdSkel skinning (see
        :mod:`usdanim.usd.animated_stage`).
    """

    fps: float | None = None
    start: int | None = None
    end: int | None = None
    in_place: bool = False
    up: str = "auto"
    facing: str = "auto"
    ground: float | None = None
    joint_map: Mapping[str, str | None] | None = None
    bake_points: bool = False

    def __post_init__(self) -> None:
        if self.fps is not None and not (math.isfinite(self.fps) and 0 < self.fps <= 10000):
            raise InputError(f"fps must be in (0, 10000], got {self.fps}", element="fps")
        for name in ("start", "end"):
            value = getattr(self, name)
            if value is not None and (int(value) != value or value < 0):
                raise InputError(f"{name} must be a frame number >= 0, got {value}", element=name)
        if self.start is not None and self.end is not None and self.end < self.start:
            raise InputError(f"end ({self.end}) is before start ({self.start})", element="end")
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
    ground_offset : float
        The vertical offset (metres) added, after retargeting's own
        joint-based one, so that the lowest foot vertex is on the ground.
    """

    name: str
    source: str
    motion: Motion
    times: np.ndarray
    time_codes_per_second: float
    joint_map: JointMap
    retargeted: Retargeted
    ground_offset: float


def rest_skeleton(template: Template, template_rest: np.ndarray | None = None) -> Skeleton:
    """The skeleton (and rest pose) motions are retargeted onto.

    ``template_rest`` (J, 4, 4) local transforms from a fitting record replace
    the rest pose when their bone offsets are the skeleton's (a fitted
    character whose bones kept the template's lengths); otherwise the stage's
    own rest pose is used and a warning says so.
    """
    skel = template.skeleton
    if template_rest is None:
        return skel
    rest = np.asarray(template_rest, dtype=np.float64)
    if rest.shape == skel.rest_local.shape:
        lengths = np.linalg.norm(rest[:, 3, :3], axis=1)
        own = np.linalg.norm(skel.rest_local[:, 3, :3], axis=1)
        if np.allclose(lengths[skel.parents >= 0], own[skel.parents >= 0], rtol=1e-4, atol=1e-6):
            return Skeleton(skel.names, skel.parents, rest)
    log.warning(
        "the fitting record's template rest pose does not fit this skeleton's bones; "
        "retargeting from the stage's rest pose"
    )
    return skel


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


def ground_offset(
    template: Template,
    motion: Motion,
    feet: Sequence[str],
    ground: float | None = None,
) -> float:
    """The vertical offset (metres) that puts the lowest foot vertex on the ground.

    ``feet`` names the foot and toe joints. The ground is ``ground``, else the
    lowest point of the mesh as bound (the template's rest pose, or a fitted
    character's pose in its picture: it stands where it stood); the feet keep
    the clearance above it they have in that pose.
    """
    vertices = _foot_vertices(template, feet)
    if not len(vertices):
        log.warning("no mesh vertex follows the feet; the ground offset uses the joints only")
        return 0.0
    base = float(template.points[:, 1].min())
    clearance = float(template.points[vertices, 1].min()) - base
    desired = (base if ground is None else float(ground)) + clearance
    lowest = np.inf
    for a in range(0, motion.n_frames, _CHUNK):
        part = Motion(
            motion.skeleton,
            motion.rotations[a : a + _CHUNK],
            motion.translations[a : a + _CHUNK],
            motion.frame_time,
        )
        pts = _skin(template, vertices, part.world_matrices())
        lowest = min(lowest, float(pts[..., 1].min()))
    return desired - lowest


def _frames(motion: Motion, options: AnimateOptions, name: str, fps: float | None):
    """Cut the frame range and resample: (motion, time codes, time codes per second)."""
    from usdanim.convert import resample, snap_fps

    n = motion.n_frames
    if n == 0:
        raise InputError("the motion has no frames", path=name)
    start = 0 if options.start is None else int(options.start)
    end = n - 1 if options.end is None else int(options.end)
    if start > n - 1:
        raise InputError(f"start frame {start} is past the last frame ({n - 1})", path=name)
    if end > n - 1:
        log.warning("%s: end frame %d is past the last frame; using %d", name, end, n - 1)
        end = n - 1
    cut = Motion(
        motion.skeleton,
        motion.rotations[start : end + 1],
        motion.translations[start : end + 1],
        motion.frame_time,
    )
    source_fps = snap_fps(1.0 / motion.frame_time)
    frames = np.arange(start, end + 1, dtype=np.float64)
    wanted = options.fps if options.fps is not None else fps
    if wanted is None or math.isclose(snap_fps(wanted), source_fps, rel_tol=1e-9):
        return replace(cut, frame_time=1.0 / source_fps), frames, source_fps
    tcps = snap_fps(float(wanted))
    src_s = frames / source_fps
    first = math.ceil(src_s[0] * tcps - 1e-6)
    last = math.floor(src_s[-1] * tcps + 1e-6)
    times = np.arange(first, last + 1, dtype=np.float64)
    if times.size == 0:
        raise InputError("the frame range is too short to resample", path=name)
    out = replace(resample(cut, times / tcps, src_s), frame_time=1.0 / tcps)
    log.info(
        "%s: resampled %d frames at %.6g fps to %d at %.6g", name, n, source_fps, len(times), tcps
    )
    return out, times, tcps


def prepare_clip(
    template: Template,
    rest: Skeleton,
    bvh_path: str | os.PathLike[str],
    options: AnimateOptions | None = None,
    *,
    fps: float | None = None,
) -> AnimatedClip:
    """Read ``bvh_path`` and retarget it onto the character (see the module notes).

    ``rest`` is :func:`rest_skeleton`'s result; ``fps`` the rate to resample to
    when ``options.fps`` is None (None: keep the BVH's).
    """
    from usdanim.bvh import read_bvh
    from usdanim.motion.joint_map import map_joints
    from usdanim.motion.retarget import retarget

    options = options or AnimateOptions()
    source = read_bvh(bvh_path).to_motion()
    cut, times, tcps = _frames(source, options, str(bvh_path), fps)
    joint_map = map_joints(
        source.skeleton, rest, overrides=options.joint_map, source_label=bvh_path
    )
    rest_points = _skin(template, np.arange(len(template.points)), rest.rest_world())
    result = retarget(
        cut, rest, joint_map, options.retarget_options(), rest_lowest=float(rest_points[:, 1].min())
    )
    motion = result.motion
    offset = ground_offset(template, motion, result.feet, options.ground)
    if result.feet:
        translations = motion.translations.copy()
        root = 0 if rest.parents[0] < 0 else int(np.flatnonzero(rest.parents < 0)[0])
        translations[:, root, 1] += offset
        motion = replace(motion, translations=translations)
    motion = replace(motion, skeleton=template.skeleton)
    name = sanitize_name(Path(bvh_path).stem)
    log.info("%s: ground offset %.4g m", bvh_path, offset)
    return AnimatedClip(name, str(bvh_path), motion, times, tcps, joint_map, result, offset)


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
        if out.suffix.lower() in (".usda", ".usdc", ".usd", ".usdz") or out.is_file():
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
        clips.append(prepare_clip(template, rest, path, options, fps=fps))
    if variants:
        seen: set[str] = set()
        for i, clip in enumerate(clips):
            name, k = clip.name, 1
            while name in seen:
                k += 1
                name = f"{clip.name}_{k}"
            seen.add(name)
            clips[i] = replace(clip, name=name)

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
