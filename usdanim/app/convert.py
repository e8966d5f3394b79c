"""BVH ⇄ UsdSkel conversion: options, unit and axis handling, frame ranges, resampling.

The numerical preparation lives here (plain arrays, no ``pxr``); the stage is
built by :mod:`usdanim.usd.motion_stage` and BVH files are read and written by
:mod:`usdanim.bvh`.

What ``bvh_to_usd`` does to a motion, in this order (all documented in
``usdanim bvh2usd --help``):

1. **Units → metres.** ``scale`` (metres per BVH unit) if given, else
   ``units``; ``"auto"`` (the default) measures the figure's size as the
   median, over frames, of the largest side of its joints' bounding box, and
   picks the unit of :data:`UNITS` that makes it closest to 1.5 m (logged;
   standing, crouching and bowing captures of adults measure 1.3-1.7 m).
2. **Up axis.** ``up="auto"`` (default) detects it (:func:`detect_up`, shared with
   animate); ``up="z"`` rotates Z-up captures to Y-up (−90° about X),
   baked into the root joints.
3. **Frame range.** ``start``/``end`` are 0-based frame numbers, inclusive;
   a frame's time code is its frame number, so a range keeps its source timing.
4. **Root motion.** ``root_motion=False`` removes the horizontal (X, Z)
   travel of the first root since the first kept frame from every root, and
   keeps the height (Y) and all rotations: the figure moves in place.
5. **Resampling.** ``fps`` resamples to a new rate: rotations by spherical
   linear interpolation (scipy ``Slerp``), translations linearly; time codes
   are then ``seconds × fps``, counting from the BVH's frame 0.

The frame rate written as timeCodesPerSecond is ``1 / Frame Time`` snapped to
the nearest whole or NTSC rate (23.976, 29.97, 59.94) when within 0.01 %, so
``Frame Time: .0083333`` gives 120.
"""

from __future__ import annotations

import logging
import math
import os
from collections.abc import Iterator
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from usdanim.errors import InputError
from usdanim.fileio import check_not_input, check_readable
from usdanim.skeleton import Motion, Skeleton

__all__ = [
    "UNITS",
    "DEFAULT_BVH_UNITS",
    "ConvertOptions",
    "PreparedMotion",
    "prepare_motion",
    "guess_units",
    "snap_fps",
    "resample",
    "cut_frames",
    "check_frame_options",
    "resample_to",
    "motion_to_stage",
    "bvh_to_usd",
    "usd_to_bvh",
    "BatchResult",
    "plan_batch",
    "convert_many",
]

log = logging.getLogger(__name__)

#: Metres per unit. ``cmu`` is the CMU ASF length unit (inches / 0.45), which
#: the cgspeed BVH conversions of the CMU database keep.
UNITS: dict[str, float] = {
    "mm": 0.001,
    "cm": 0.01,
    "in": 0.0254,
    "cmu": 0.0254 / 0.45,
    "ft": 0.3048,
    "m": 1.0,
}
#: Units usd2bvh writes unless told otherwise (most BVH tools expect centimetres).
DEFAULT_BVH_UNITS = "cm"
# The median pose size of adult captures (a little under body height).
_TYPICAL_SIZE_M = 1.5
_NTSC = (24000 / 1001, 30000 / 1001, 60000 / 1001)
# Z-up → Y-up as a column-vector rotation: -90° about X, (x, y, z) → (x, z, -y).
_Z_TO_Y = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])


def check_frame_options(fps: float | None, start: int | None, end: int | None) -> None:
    """InputError unless ``fps`` is in (0, 10000] and ``start <= end`` are frame numbers >= 0."""
    for name, value in (("start", start), ("end", end)):
        if value is not None and (int(value) != value or value < 0):
            raise InputError(f"{name} must be a frame number >= 0, got {value}", element=name)
    if start is not None and end is not None and end < start:
        raise InputError(f"end ({end}) is before start ({start})", element="end")
    if fps is not None and not (math.isfinite(fps) and 0 < fps <= 10000):
        raise InputError(f"fps must be in (0, 10000], got {fps}", element="fps")


@dataclass(frozen=True)
class ConvertOptions:
    """How :func:`bvh_to_usd` converts (validated on creation; InputError if invalid).

    Attributes
    ----------
    units : str
        ``"auto"`` or a key of :data:`UNITS`: the BVH file's length unit.
    scale : float or None
        Metres per BVH unit; overrides ``units``.
    up : str
        ``"y"`` or ``"z"``: the capture's up axis (output is always Y-up), or ``"auto"``
        (:func:`detect_up`; the bvh2usd command's default).
    start, end : int or None
        First and last frame to keep (0-based, inclusive).
    fps : float or None
        Resample to this frame rate (None keeps the file's).
    root_motion : bool
        False keeps the root's height but removes its horizontal travel.
    end_sites : bool
        Keep End Sites as tip joints named ``<Parent>_end``.
    """

    units: str = "auto"
    scale: float | None = None
    up: str = "y"
    start: int | None = None
    end: int | None = None
    fps: float | None = None
    root_motion: bool = True
    end_sites: bool = True

    def __post_init__(self) -> None:
        object.__setattr__(self, "units", str(self.units).lower())
        object.__setattr__(self, "up", str(self.up).lower())
        if self.units != "auto" and self.units not in UNITS:
            raise InputError(
                f"unknown unit {self.units!r}; use auto or one of {', '.join(UNITS)}",
                element="units",
            )
        if self.scale is not None and not (math.isfinite(self.scale) and self.scale > 0):
            raise InputError(f"scale must be a positive number, got {self.scale}", element="scale")
        if self.up not in ("auto", "y", "z"):
            raise InputError(f"up axis must be auto, y or z, got {self.up!r}", element="up")
        check_frame_options(self.fps, self.start, self.end)


@dataclass(frozen=True)
class PreparedMotion:
    """A motion ready to be written as a Y-up, metre SkelAnimation.

    Attributes
    ----------
    motion : Motion
        In metres, Y up.
    times : (F,) float64
        Time code of each frame.
    time_codes_per_second : float
    extent : (2, 3) float64
        Min and max corner of every joint position over every frame (metres).
    meters_per_unit : float
        The scale that was applied to the source.
    """

    motion: Motion
    times: np.ndarray
    time_codes_per_second: float
    extent: np.ndarray
    meters_per_unit: float


def snap_fps(fps: float) -> float:
    """``fps`` snapped to a whole or NTSC rate within 0.01 %, else unchanged."""
    for candidate in (float(round(fps)), *_NTSC):
        if candidate > 0 and abs(fps - candidate) <= 1e-4 * candidate:
            return candidate
    return float(fps)


def guess_units(motion: Motion, *, name: str = "motion") -> tuple[str, float]:
    """Guess the length unit of ``motion`` from the figure's size (see the module notes).

    Returns the unit name and the estimated height in the motion's units.
    """
    frames = np.unique(np.linspace(0, motion.n_frames - 1, min(motion.n_frames, 50)).astype(int))
    sub = Motion(motion.skeleton, motion.rotations[frames], motion.translations[frames], 1.0)
    points = sub.world_matrices()[..., 3, :3]  # (f, J, 3)
    sides = points.max(axis=1) - points.min(axis=1)
    height = float(np.median(sides.max(axis=1)))
    if not height > 0:
        log.warning("%s: the figure has no size; assuming centimetres", name)
        return "cm", height
    unit = min(UNITS, key=lambda u: abs(math.log(height * UNITS[u] / _TYPICAL_SIZE_M)))
    log.info(
        "%s: figure about %.4g units tall; guessing units '%s' (%.2f m); "
        "pass --units or --scale to choose",
        name,
        height,
        unit,
        height * UNITS[unit],
    )
    return unit, height


def _tallest_axis(motion: Motion) -> int:
    frames = np.unique(np.linspace(0, motion.n_frames - 1, min(motion.n_frames, 50)).astype(int))
    sub = Motion(motion.skeleton, motion.rotations[frames], motion.translations[frames], 1.0)
    points = sub.world_matrices()[..., 3, :3]
    return int(np.argmax(np.median(points.max(axis=1) - points.min(axis=1), axis=0)))


def detect_up(motion: Motion, *, name: str = "motion") -> str:
    """``"y"`` or ``"z"``: the capture's up axis, detected as ``usdanim animate`` does.

    :func:`usdanim.motion.orient.detect_orientation` on (up to 50 of) the frames: the
    median feet-to-head direction of the joints :func:`usdanim.motion.joint_map.joint_roles`
    names, else the axis the figure is tallest along. Logged at info level (``-v``); an
    up axis other than +y or +z is reported and taken as y (bvh2usd converts Z-up only).
    """
    from usdanim.motion.joint_map import joint_roles
    from usdanim.motion.orient import detect_orientation

    frames = np.unique(np.linspace(0, motion.n_frames - 1, min(motion.n_frames, 50)).astype(int))
    sub = Motion(motion.skeleton, motion.rotations[frames], motion.translations[frames], 1.0)
    positions = sub.world_matrices()[..., 3, :3]
    index = {n: i for i, n in enumerate(motion.skeleton.names)}
    roles = {role: index[joint] for joint, role in joint_roles(motion.skeleton).items()}
    up, _ = detect_orientation(positions, roles, "auto", "+x")
    how = "feet to head" if "head" in roles else "the tallest axis"
    if up not in ("+y", "+z"):
        log.warning(
            "%s: the capture's up axis looks like %s (%s); bvh2usd converts Y-up and Z-up "
            "captures only, so it is kept as Y-up; pass --up y or --up z to say which",
            name,
            up,
            how,
        )
        return "y"
    log.info("%s: up axis %s detected (%s); --up y or --up z overrides", name, up[1], how)
    return up[1]


def _scaled(motion: Motion, factor: float) -> Motion:
    rest = motion.skeleton.rest_local.copy()
    rest[:, 3, :3] *= factor
    skel = Skeleton(motion.skeleton.names, motion.skeleton.parents, rest)
    return Motion(skel, motion.rotations, motion.translations * factor, motion.frame_time)


def _quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product of (..., 4) xyzw quaternions (a then b in column convention: a·b)."""
    from scipy.spatial.transform import Rotation

    shape = np.broadcast_shapes(a.shape, b.shape)
    ra = Rotation.from_quat(np.broadcast_to(a, shape).reshape(-1, 4))
    rb = Rotation.from_quat(np.broadcast_to(b, shape).reshape(-1, 4))
    return (ra * rb).as_quat().reshape(shape)


def _z_up_to_y_up(motion: Motion) -> Motion:
    """Rotate the whole figure from Z-up to Y-up by changing its root joints."""
    from scipy.spatial.transform import Rotation

    q = Rotation.from_matrix(_Z_TO_Y).as_quat()
    roots = np.flatnonzero(motion.skeleton.parents < 0)
    rot = motion.rotations.copy()
    tra = motion.translations.copy()
    rot[:, roots] = _quat_mul(q, rot[:, roots])
    tra[:, roots] = tra[:, roots] @ _Z_TO_Y.T
    rest = motion.skeleton.rest_local.copy()
    row = np.eye(4)
    row[:3, :3] = _Z_TO_Y.T  # row-vector form of the same rotation
    rest[roots] = rest[roots] @ row
    skel = Skeleton(motion.skeleton.names, motion.skeleton.parents, rest)
    return Motion(skel, rot, tra, motion.frame_time)


def _without_root_travel(motion: Motion) -> Motion:
    roots = np.flatnonzero(motion.skeleton.parents < 0)
    tra = motion.translations.copy()
    travel = tra[:, roots[0], :] - tra[0, roots[0], :]
    travel[:, 1] = 0.0  # keep the height
    tra[:, roots] -= travel[:, None, :]
    return Motion(motion.skeleton, motion.rotations, tra, motion.frame_time)


def resample(motion: Motion, times_s: np.ndarray, source_times_s: np.ndarray) -> Motion:
    """Sample ``motion`` (frames at ``source_times_s``) at ``times_s`` seconds.

    Rotations: spherical linear interpolation per joint (scipy ``Slerp``);
    translations: linear. ``times_s`` must lie within the source times.
    The result's ``frame_time`` is ``times_s[1] - times_s[0]`` (or the source's).
    """
    from scipy.spatial.transform import Rotation, Slerp

    src = np.asarray(source_times_s, np.float64)
    dst = np.clip(np.asarray(times_s, np.float64), src[0], src[-1])
    n_joints = motion.skeleton.n_joints
    rot = np.empty((len(dst), n_joints, 4))
    tra = np.empty((len(dst), n_joints, 3))
    for j in range(n_joints):
        if len(src) > 1:
            rot[:, j] = Slerp(src, Rotation.from_quat(motion.rotations[:, j]))(dst).as_quat()
        else:
            rot[:, j] = motion.rotations[0, j]
        for axis in range(3):
            tra[:, j, axis] = np.interp(dst, src, motion.translations[:, j, axis])
    frame_time = float(dst[1] - dst[0]) if len(dst) > 1 else motion.frame_time
    return Motion(motion.skeleton, rot, tra, frame_time)


def cut_frames(
    motion: Motion, start: int | None, end: int | None, *, name: str = "motion"
) -> tuple[Motion, np.ndarray]:
    """Frames ``start``..``end`` (0-based, inclusive; None: the first, the last) of ``motion``.

    Returns the cut motion and its frame numbers (F,) float64. InputError for
    an empty motion or a start past the last frame; an end past it is clamped
    with a warning.
    """
    n = motion.n_frames
    if n == 0:
        raise InputError("the motion has no frames", path=name)
    first = 0 if start is None else int(start)
    last = n - 1 if end is None else int(end)
    if first > n - 1:
        raise InputError(f"start frame {first} is past the last frame ({n - 1})", path=name)
    if last > n - 1:
        log.warning("%s: end frame %d is past the last frame; using %d", name, last, n - 1)
        last = n - 1
    cut = Motion(
        motion.skeleton,
        motion.rotations[first : last + 1],
        motion.translations[first : last + 1],
        motion.frame_time,
    )
    return cut, np.arange(first, last + 1, dtype=np.float64)


def resample_to(
    motion: Motion, frames: np.ndarray, fps: float | None, *, name: str = "motion"
) -> tuple[Motion, np.ndarray, float]:
    """Resample ``motion`` (whose frame numbers are ``frames``) to ``fps`` time codes a second.

    Returns the motion, its time codes and timeCodesPerSecond. Without ``fps``
    (or at the source's own, snapped, rate) the frames are the time codes;
    otherwise the time codes are the whole ticks of ``fps`` inside the source's
    time span (slerp rotations, lerp translations).
    """
    source_fps = snap_fps(1.0 / motion.frame_time)
    if fps is None or math.isclose(snap_fps(fps), source_fps, rel_tol=1e-9):
        return replace(motion, frame_time=1.0 / source_fps), frames, source_fps
    tcps = snap_fps(float(fps))
    src_s = frames / source_fps  # the snapped rate: .0333333 means 1/30
    first = math.ceil(src_s[0] * tcps - 1e-6)
    last = math.floor(src_s[-1] * tcps + 1e-6)
    times = np.arange(first, last + 1, dtype=np.float64)
    if times.size == 0:
        raise InputError("the frame range is too short to resample", path=name)
    out = replace(resample(motion, times / tcps, src_s), frame_time=1.0 / tcps)
    log.info(
        "%s: resampled %d frames at %.6g fps to %d at %.6g",
        name, len(frames), source_fps, len(times), tcps,
    )  # fmt: skip
    return out, times, tcps


def prepare_motion(
    motion: Motion, options: ConvertOptions, *, name: str = "motion"
) -> PreparedMotion:
    """Apply units, up axis, frame range, root motion and resampling (module notes).

    ``motion`` is in the BVH file's units and axes; ``name`` names it in
    messages. Raises InputError when the frame range selects no frame.
    """
    cut, frames = cut_frames(motion, options.start, options.end, name=name)
    if options.scale is not None:
        mpu = float(options.scale)
    else:
        unit = options.units
        if unit == "auto":
            unit, _ = guess_units(motion, name=name)
        mpu = UNITS[unit]
    up = options.up
    if up == "auto":
        up = detect_up(motion, name=name)
    elif up == "y" and _tallest_axis(motion) == 2:
        log.warning("%s: the figure is tallest along Z; if it is a Z-up capture use --up z", name)

    out = _scaled(cut, mpu)
    if up == "z":
        out = _z_up_to_y_up(out)
    if not options.root_motion:
        out = _without_root_travel(out)
    out, times, tcps = resample_to(out, frames, options.fps, name=name)
    points = out.world_matrices()[..., 3, :3].reshape(-1, 3)
    extent = np.stack([points.min(axis=0), points.max(axis=0)])
    return PreparedMotion(out, times, tcps, extent, mpu)


def motion_to_stage(
    motion: Motion,
    options: ConvertOptions | None = None,
    *,
    name: str = "motion",
    comment: str | None = None,
):
    """A ``Usd.Stage`` (in memory) playing ``motion`` (in its BVH units and axes).

    The stage is Y-up, metersPerUnit 1, with ``/Character`` (SkelRoot,
    defaultPrim) → ``Skeleton`` → ``Motion`` (SkelAnimation). ``name`` names
    the motion in messages; ``comment`` becomes the root layer's comment.
    """
    from usdanim.usd.motion_stage import build_motion_stage

    prepared = prepare_motion(motion, options or ConvertOptions(), name=name)
    return build_motion_stage(
        prepared.motion,
        times=prepared.times,
        time_codes_per_second=prepared.time_codes_per_second,
        extent=prepared.extent,
        comment=comment,
    )


def bvh_to_usd(
    src: str | os.PathLike[str],
    dst: str | os.PathLike[str],
    options: ConvertOptions | None = None,
) -> Path:
    """Convert the BVH file ``src`` into the USD file ``dst`` (.usda, .usdc or .usdz).

    Raises InputError (naming the file) for a bad input, an unknown output
    suffix or an output that would overwrite the input. Nothing is written on
    failure.
    """
    from usdanim.bvh import read_bvh
    from usdanim.usd.stage import check_usd_suffix, save_stage

    options = options or ConvertOptions()
    check_usd_suffix(dst)
    check_not_input(dst, [src])
    bvh = read_bvh(src)
    motion = bvh.to_motion(end_sites=options.end_sites)
    comment = f"converted by usdanim bvh2usd from {Path(src).name}"
    stage = motion_to_stage(motion, options, name=str(src), comment=comment)
    _record_rotation_orders(stage, bvh.rotation_orders())
    return save_stage(stage, dst)


def _record_rotation_orders(stage, orders: dict[str, str]) -> None:
    """Keep each joint's source Euler order on the Skeleton (ATTR_BVH_ROTATION_ORDERS)."""
    from pxr import Sdf, Vt

    from usdanim.names import ATTR_BVH_ROTATION_ORDERS, ATTR_ORIGINAL_JOINT_NAMES
    from usdanim.usd.motion_stage import SKELETON_PATH

    prim = stage.GetPrimAtPath(SKELETON_PATH)
    names = prim.GetAttribute(ATTR_ORIGINAL_JOINT_NAMES).Get()
    attr = prim.CreateAttribute(ATTR_BVH_ROTATION_ORDERS, Sdf.ValueTypeNames.StringArray,
                                custom=True)  # fmt: skip
    attr.Set(Vt.StringArray([orders.get(str(n), "") for n in names]))


def _bvh_names(names: tuple[str, ...]) -> tuple[str, ...]:
    """Joint names a BVH file can hold: no whitespace, unique."""
    out: list[str] = []
    taken: set[str] = set()
    for name in names:
        base = "_".join(str(name).split()) or "joint"
        candidate, k = base, 1
        while candidate in taken:
            k += 1
            candidate = f"{base}_{k}"
        taken.add(candidate)
        out.append(candidate)
    return tuple(out)


def usd_to_bvh(
    src: str | os.PathLike[str],
    dst: str | os.PathLike[str],
    *,
    skeleton: str | None = None,
    units: str = DEFAULT_BVH_UNITS,
    rotation_order: str | None = None,
) -> Path:
    """Write the SkelAnimation of ``src`` (ours or anyone's) as the BVH file ``dst``.

    Parameters
    ----------
    skeleton
        Path of the Skeleton prim to export; default the first with a bound
        animation.
    units
        Length unit of the BVH file (key of :data:`UNITS`), default centimetres.
    rotation_order
        Euler order of every joint's channels (e.g. ``"ZXY"``). None: each joint's
        order in the BVH file the stage was converted from, when bvh2usd recorded
        it (``usdanim:bvh:rotationOrders`` on the Skeleton), else ``"ZXY"``.

    The motion is exported in world space, Y up (see
    :func:`usdanim.usd.anim.read_skel_animation_source`).
    """
    from usdanim.bvh import DEFAULT_ROTATION_ORDER, BvhFile, write_bvh
    from usdanim.usd.anim import read_skel_animation_source
    from usdanim.usd.stage import open_stage

    if Path(dst).suffix.lower() != ".bvh":
        raise InputError(
            f"unsupported output format {Path(dst).suffix or '(none)'!r}; use .bvh", path=dst
        )
    if units not in UNITS:
        raise InputError(f"unknown unit {units!r}; use one of {', '.join(UNITS)}", element="units")
    check_readable(src, "USD file")
    check_not_input(dst, [src])
    order = (rotation_order or DEFAULT_ROTATION_ORDER).upper()
    if sorted(order) != ["X", "Y", "Z"]:
        raise InputError(f"rotation order {order!r} must be a permutation of XYZ", element="order")
    stage = open_stage(src)
    try:
        source = read_skel_animation_source(stage, skeleton=skeleton)
    except InputError as exc:
        raise InputError(exc.message, path=src, element=exc.element) from None
    kept = None if rotation_order is not None else _recorded_rotation_orders(stage, source, order)
    motion = _scaled(source.motion, 1.0 / UNITS[units])
    skel = motion.skeleton
    motion = replace(
        motion, skeleton=Skeleton(_bvh_names(skel.names), skel.parents, skel.rest_local)
    )
    # Translations within a millionth of the figure's size of the rest offset (float
    # noise of the USD file) count as not moving: no position channels for them.
    first = motion.world_matrices()[0, :, 3, :3]
    size = float(np.max(first.max(axis=0) - first.min(axis=0), initial=0.0))
    orders = order if kept is None else dict(zip(motion.skeleton.names, kept, strict=True))
    bvh = BvhFile.from_motion(motion, rotation_order=orders, tolerance=max(1e-6 * size, 1e-9))
    return write_bvh(bvh, dst)


def _recorded_rotation_orders(stage, source, default: str) -> list[str] | None:
    """Per-joint orders bvh2usd kept on the Skeleton, in ``source``'s joint order, with
    ``default`` for joints it had none for; None when none (or not one per joint) were kept."""
    from usdanim.names import ATTR_BVH_ROTATION_ORDERS

    attr = stage.GetPrimAtPath(source.skeleton_path).GetAttribute(ATTR_BVH_ROTATION_ORDERS)
    kept = [str(o).upper() for o in attr.Get() or []] if attr and attr.HasAuthoredValue() else []
    if len(kept) != source.motion.skeleton.n_joints:
        return None
    return [o if sorted(o) == ["X", "Y", "Z"] else default for o in kept]


# -- batch ---------------------------------------------------------------------


@dataclass(frozen=True)
class BatchResult:
    """The outcome of converting one file of a batch.

    ``error`` is the one-line message of a failure (None on success);
    ``detail`` holds a traceback for unexpected errors (bugs), else None.
    """

    src: str
    dst: str
    error: str | None = None
    detail: str | None = None


def plan_batch(
    inputs: list[str | os.PathLike[str]], out_dir: str | os.PathLike[str], suffix: str
) -> list[tuple[Path, Path]]:
    """Pair every input BVH with its output path in ``out_dir``.

    A folder input contributes every ``*.bvh`` below it (recursively, sorted),
    its outputs keeping their sub-folders; a file input gives
    ``out_dir/<stem><suffix>``. Missing inputs are kept (they fail at
    conversion). InputError if two inputs would write the same output, an
    output is an input, or a folder holds no BVH file.
    """
    from usdanim.usd.stage import check_usd_suffix

    out = Path(out_dir)
    check_usd_suffix(Path("x" + suffix))
    pairs: list[tuple[Path, Path]] = []
    for item in map(Path, inputs):
        if item.is_dir():
            found = sorted(p for p in item.rglob("*") if p.suffix.lower() == ".bvh" and p.is_file())
            if not found:
                raise InputError("folder holds no .bvh file", path=item)
            pairs += [(p, out / p.relative_to(item).with_suffix(suffix)) for p in found]
        else:
            pairs.append((item, out / (item.stem + suffix)))
    sources = {src.resolve() for src, _ in pairs}
    seen: dict[Path, Path] = {}
    for src, dst in pairs:
        key = dst.resolve()
        if key in seen:
            raise InputError(
                f"{seen[key]} and {src} would both be written to this file; "
                "convert them into different folders",
                path=dst,
            )
        if key in sources:
            check_not_input(dst, [key])  # raises: the output would overwrite an input
        seen[key] = src
    return pairs


def _convert_one(src: Path, dst: Path, options: ConvertOptions) -> BatchResult:
    from usdanim.errors import OutputError, UsdanimError
    from usdanim.fileio import transaction

    try:
        try:
            dst.parent.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise OutputError.from_os(dst, exc) from None
        with transaction():  # this file goes into place now, whatever the others do
            bvh_to_usd(src, dst, options)
    except UsdanimError as exc:
        return BatchResult(str(src), str(dst), str(exc))
    except Exception as exc:  # a bug: report it with the file, keep the traceback
        import traceback

        return BatchResult(
            str(src), str(dst), f"{src}: internal error: {exc!r}", traceback.format_exc()
        )
    return BatchResult(str(src), str(dst))


def convert_many(
    pairs: list[tuple[Path, Path]], options: ConvertOptions, *, jobs: int = 1
) -> Iterator[BatchResult]:
    """Convert every ``(src, dst)`` pair, yielding results as files finish.

    Never stops at a failed file. ``jobs > 1`` uses that many worker
    processes (spawned, so no USD thread state is forked); each file's output
    is the same bytes whatever ``jobs`` is.
    """
    if jobs < 1:
        raise InputError(f"jobs must be at least 1, got {jobs}", element="jobs")
    if jobs == 1 or len(pairs) < 2:
        for src, dst in pairs:
            yield _convert_one(src, dst, options)
        return
    from usdanim.app.workers import run_in_workers

    yield from run_in_workers(_convert_one, [(src, dst, options) for src, dst in pairs], jobs)
