"""BVH ⇄ UsdSkel conversion: options, unit and axis handling, frame ranges, resampling.

The numerical steps are in :mod:`usdanim.motion.units` (units, up axis) and
:mod:`usdanim.motion.resample` (frame range, frame rate); the stage is built by
:mod:`usdanim.usd.motion_stage` (with the BVH's rotation orders kept by
:mod:`usdanim.usd.bvh_record`) and BVH files are read and written by :mod:`usdanim.bvh`.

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
from usdanim.motion.resample import check_frame_options, cut_frames, resample, resample_to, snap_fps
from usdanim.motion.units import (
    UNITS,
    detect_up,
    guess_units,
    scaled,
    tallest_axis,
    without_root_travel,
    z_up_to_y_up,
)
from usdanim.names import unique_name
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

#: Units usd2bvh writes unless told otherwise (most BVH tools expect centimetres).
DEFAULT_BVH_UNITS = "cm"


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
    extent : (2, 3) float64 or None
        Min and max corner of every joint position over every frame (metres); None
        when not asked for (the stage's SkelRoot extent is then UsdSkel's bound alone).
    meters_per_unit : float
        The scale that was applied to the source.
    """

    motion: Motion
    times: np.ndarray
    time_codes_per_second: float
    extent: np.ndarray | None
    meters_per_unit: float


def prepare_motion(
    motion: Motion, options: ConvertOptions, *, name: str = "motion", extent: bool = True
) -> PreparedMotion:
    """Apply units, up axis, frame range, root motion and resampling (module notes).

    ``motion`` is in the BVH file's units and axes; ``name`` names it in
    messages; ``extent``: also measure the joints' box over every frame (a
    forward-kinematics pass: a quarter of a 10k-frame conversion). Raises
    InputError when the frame range selects no frame.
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
    elif up == "y" and tallest_axis(motion) == 2:
        log.warning("%s: the figure is tallest along Z; if it is a Z-up capture use --up z", name)

    out = scaled(cut, mpu)
    if up == "z":
        out = z_up_to_y_up(out)
    if not options.root_motion:
        out = without_root_travel(out)
    out, times, tcps = resample_to(out, frames, options.fps, name=name)
    box = None
    if extent:
        points = out.world_matrices()[..., 3, :3].reshape(-1, 3)
        box = np.stack([points.min(axis=0), points.max(axis=0)])
    return PreparedMotion(out, times, tcps, box, mpu)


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

    # the SkelRoot's extent is UsdSkel's bound of the joints at every frame: no FK pass here
    prepared = prepare_motion(motion, options or ConvertOptions(), name=name, extent=False)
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
    from usdanim.usd.bvh_record import record_rotation_orders
    from usdanim.usd.stage import check_usd_suffix, save_stage

    options = options or ConvertOptions()
    check_usd_suffix(dst)
    check_not_input(dst, [src])
    bvh = read_bvh(src)
    motion = bvh.to_motion(end_sites=options.end_sites)
    comment = f"converted by usdanim bvh2usd from {Path(src).name}"
    stage = motion_to_stage(motion, options, name=str(src), comment=comment)
    record_rotation_orders(stage, bvh.rotation_orders())
    return save_stage(stage, dst)


def _bvh_names(names: tuple[str, ...]) -> tuple[str, ...]:
    """Joint names a BVH file can hold: no whitespace, unique."""
    taken: set[str] = set()
    return tuple(unique_name("_".join(str(n).split()) or "joint", taken) for n in names)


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
    from usdanim.usd.bvh_record import recorded_rotation_orders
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
    kept = None if rotation_order is not None else recorded_rotation_orders(stage, source, order)
    motion = scaled(source.motion, 1.0 / UNITS[units])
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
    from usdanim.app.batch import guarded
    from usdanim.errors import OutputError
    from usdanim.fileio import transaction

    def work() -> None:
        try:
            dst.parent.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise OutputError.from_os(dst, exc) from None
        with transaction():  # this file goes into place now, whatever the others do
            bvh_to_usd(src, dst, options)

    _, error, detail = guarded(work, src)
    return BatchResult(str(src), str(dst), error, detail)


def convert_many(
    pairs: list[tuple[Path, Path]], options: ConvertOptions, *, jobs: int = 1
) -> Iterator[BatchResult]:
    """Convert every ``(src, dst)`` pair, yielding results as files finish.

    Never stops at a failed file. ``jobs > 1`` uses that many worker
    processes (spawned, so no USD thread state is forked); each file's output
    is the same bytes whatever ``jobs`` is (:func:`usdanim.app.batch.run_batch`).
    """
    from usdanim.app.batch import run_batch

    yield from run_batch(_convert_one, [(src, dst, options) for src, dst in pairs], jobs=jobs)
