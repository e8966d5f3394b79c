"""Authoring and reading UsdSkel SkelAnimations.

Writing: :func:`define_skel_animation` authors ``joints``, ``translations``
(float3[]) and ``rotations`` (quatf[]) with time samples on the same time
codes, and ``scales`` (half3[], all 1) once, as a default value: OpenUSD
yields no joint transforms at all for an animation without ``scales``, and a
constant needs no samples (UsdSkel reads the default at every time), and
:func:`bind_skel_animation` binds it to a Skeleton through ``SkelBindingAPI``
(the API schema applied, then ``skel:animationSource``), as OpenUSD ≥ 23.08
requires.

Reading: :func:`read_skel_animation` reads any SkelAnimation bound to a
Skeleton, ours or anyone's, through ``UsdSkel.SkeletonQuery`` /
``UsdSkel.AnimQuery``: the animation's joint order is remapped onto the
skeleton's (joints the animation leaves out keep their rest transform), and
times are read in time codes and converted with the stage's timeCodesPerSecond.

Quaternions: numpy arrays are scalar-last ``(x, y, z, w)``. ``Vt.QuatfArray``
stores each ``Gf.Quatf`` as imaginary then real, so ``FromNumpy`` takes
``(x, y, z, w)`` rows directly, although ``Gf.Quatf(w, x, y, z)`` is real-first
(tests/test_bvh2usd.py checks this).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np
from pxr import Sdf, Usd, UsdGeom, UsdSkel, Vt

from usdanim.errors import InputError
from usdanim.skeleton import Motion, Skeleton, joint_paths
from usdanim.usd.geometry import JointValues
from usdanim.usd.skel import original_joint_names, recorded_blends, vt_to_matrices

__all__ = [
    "AnimationSource",
    "define_skel_animation",
    "skel_animation_values",
    "bind_skel_animation",
    "read_skel_animation",
    "read_skel_animation_source",
]

log = logging.getLogger(__name__)

_SCALE_TOLERANCE = 1e-4


def define_skel_animation(
    stage: Usd.Stage,
    path: str,
    motion: Motion,
    *,
    times: np.ndarray | None = None,
    joints: list[str] | None = None,
    skeleton: UsdSkel.Skeleton | None = None,
    values: JointValues | None = None,
) -> UsdSkel.Animation:
    """Define a SkelAnimation at ``path`` playing ``motion``.

    Parameters
    ----------
    motion
        Local joint rotations (F, J, 4) ``(x, y, z, w)`` and translations
        (F, J, 3), in the stage's units.
    times
        (F,) strictly increasing time codes of the frames; default ``0 … F-1``.
    joints
        J joint tokens (valid relative USD paths); default
        ``joint_paths(motion.skeleton)``, as :func:`usdanim.usd.skel.define_skeleton`.
    skeleton
        If given, the animation is bound to it (:func:`bind_skel_animation`).
    values
        :func:`skel_animation_values` of ``motion`` when the caller has it already
        (default: computed here).

    Everything is validated before anything is authored: on a ValueError the
    stage is untouched.
    """
    n_frames, n_joints = motion.rotations.shape[:2]
    t = np.arange(n_frames, dtype=np.float64) if times is None else np.asarray(times, np.float64)
    if t.shape != (n_frames,):
        raise ValueError(f"times must have shape ({n_frames},), got {t.shape}")
    if n_frames > 1 and not np.all(np.diff(t) > 0):
        raise ValueError("times must be strictly increasing")
    tokens = joint_paths(motion.skeleton) if joints is None else list(joints)
    if len(tokens) != n_joints:
        raise ValueError(f"expected {n_joints} joint tokens, got {len(tokens)}")
    bad = [tok for tok in tokens if not Sdf.Path.IsValidPathString(tok)]
    if bad:
        raise ValueError(f"joint tokens are not valid USD paths: {bad[:3]}")
    if not np.all(np.isfinite(t)):
        raise ValueError("times must be finite")
    values = skel_animation_values(motion) if values is None else values
    rotations, translations = values.rotations, values.translations
    if rotations.shape != (n_frames, n_joints, 4) or translations.shape != (n_frames, n_joints, 3):
        raise ValueError("values must hold a rotation and a translation per frame and joint")

    anim = UsdSkel.Animation.Define(stage, Sdf.Path(path))
    anim.CreateJointsAttr(Vt.TokenArray(tokens))
    rot_attr = anim.CreateRotationsAttr()
    tra_attr = anim.CreateTranslationsAttr()
    # Unit scales at every time: one default value, not a sample per frame.
    anim.CreateScalesAttr(Vt.Vec3hArray.FromNumpy(values.scales))
    target = stage.GetEditTarget()
    if target.GetMapFunction().timeOffset.IsIdentity():  # samples straight into the layer
        layer = target.GetLayer()
        rot_spec = target.MapToSpecPath(rot_attr.GetPath())
        tra_spec = target.MapToSpecPath(tra_attr.GetPath())
        with Sdf.ChangeBlock():
            for time, rot, tra in zip(t.tolist(), rotations, translations, strict=True):
                layer.SetTimeSample(rot_spec, time, Vt.QuatfArray.FromNumpy(rot))
                layer.SetTimeSample(tra_spec, time, Vt.Vec3fArray.FromNumpy(tra))
    else:
        with Sdf.ChangeBlock():
            for f in range(n_frames):
                code = Usd.TimeCode(float(t[f]))
                rot_attr.Set(Vt.QuatfArray.FromNumpy(rotations[f]), code)
                tra_attr.Set(Vt.Vec3fArray.FromNumpy(translations[f]), code)
    if skeleton is not None:
        bind_skel_animation(skeleton, anim)
    return anim


def skel_animation_values(motion: Motion) -> JointValues:
    """The values :func:`define_skel_animation` authors for ``motion``, per frame and joint.

    Translations (F, J, 3) and rotations (F, J, 4) ``(x, y, z, w)``, normalised, as float32
    (``Vt.QuatfArray.FromNumpy`` takes ``(x, y, z, w)`` rows: ``Gf.Quatf``'s memory
    layout); unit scales (J, 3) float16. Units those of ``motion``. Raises ValueError
    for a non-finite translation or a non-finite or zero quaternion.
    """
    norms = np.linalg.norm(motion.rotations, axis=-1, keepdims=True)
    if not np.all(np.isfinite(motion.translations)):
        raise ValueError("translations must be finite")
    if not np.all(np.isfinite(norms)) or np.any(norms < 1e-12):
        raise ValueError("rotations must be finite, non-zero quaternions")
    return JointValues(
        translations=np.ascontiguousarray(motion.translations, dtype=np.float32),
        rotations=np.ascontiguousarray(motion.rotations / norms, dtype=np.float32),
        scales=np.ones((motion.rotations.shape[1], 3), dtype=np.float16),
    )


def bind_skel_animation(skeleton: UsdSkel.Skeleton, animation: UsdSkel.Animation) -> None:
    """Apply ``SkelBindingAPI`` to ``skeleton`` and point its animationSource at ``animation``."""
    binding = UsdSkel.BindingAPI.Apply(skeleton.GetPrim())
    binding.CreateAnimationSourceRel().SetTargets([animation.GetPrim().GetPath()])


@dataclass(frozen=True)
class AnimationSource:
    """A SkelAnimation read back as a motion, with where it came from.

    Attributes
    ----------
    motion : Motion
        Local rotations/translations in the skeleton's joint order; see
        :func:`read_skel_animation` for units and frame.
    times : (F,) float64
        The time codes that were sampled.
    time_codes_per_second : float
    skeleton_path, animation_path : str
    """

    motion: Motion
    times: np.ndarray
    time_codes_per_second: float
    skeleton_path: str
    animation_path: str


def read_skel_animation(
    source: Usd.Stage | Usd.Prim, *, skeleton: str | None = None, world: bool = True
) -> Motion:
    """Read a SkelAnimation as a :class:`~usdanim.skeleton.Motion`.

    See :func:`read_skel_animation_source`, which this wraps.
    """
    return read_skel_animation_source(source, skeleton=skeleton, world=world).motion


def read_skel_animation_source(
    source: Usd.Stage | Usd.Prim, *, skeleton: str | None = None, world: bool = True
) -> AnimationSource:
    """Read the animation bound to a Skeleton (of a stage, SkelRoot or Skeleton prim).

    Parameters
    ----------
    source
        A stage (its first Skeleton with a bound animation, or ``skeleton``), a
        SkelRoot or any ancestor prim (its first animated Skeleton), a Skeleton
        prim, or a SkelAnimation prim (the first Skeleton bound to it).
    skeleton
        Path of the Skeleton to read, when ``source`` is a stage.
    world
        If True (default) the result is in **metres, Y up, world space**: the
        Skeleton prim's local-to-world transform (time-sampled if it varies,
        uniform scale only), the stage's metersPerUnit and a Z-up stage's
        rotation to Y-up are baked into the root joints and translations. If
        False it is in the skeleton's own space and the stage's units.

    Sampling: at the animation's own time samples when they are evenly
    spaced at most one time code apart, otherwise at every time code from the
    first sample to the last (what a player shows). ``frame_time`` is that
    step divided by timeCodesPerSecond. Joints the animation does not drive
    keep their rest transform (restTransforms, else the local bind pose).
    Non-unit scales are dropped with a warning (a Motion has none).
    """
    skel_prim, stage = _find_skeleton(source, skeleton)
    where = str(skel_prim.GetPath())
    query = UsdSkel.Cache().GetSkelQuery(UsdSkel.Skeleton(skel_prim))
    if not query:
        raise InputError("invalid Skeleton (check its joints and transforms)", element=where)
    anim_query = query.GetAnimQuery()
    if not anim_query:
        raise InputError("this Skeleton has no bound SkelAnimation", element=where)
    topology = query.GetTopology()
    ok, why = topology.Validate()
    if not ok:
        raise InputError(f"invalid joint hierarchy: {why}", element=where)
    tokens = [str(t) for t in query.GetJointOrder()]
    parents = np.array(topology.GetParentIndices(), dtype=np.int64)
    if np.any(parents >= np.arange(len(tokens))):
        raise InputError("joints are not ordered parents-first", element=where)

    rest_local = _rest_local(query, parents, where)
    times = _sample_times(anim_query)
    tcps = float(stage.GetTimeCodesPerSecond()) or 24.0
    step = float(times[1] - times[0]) if len(times) > 1 else 1.0
    rotations, translations = _sample_components(query, anim_query, rest_local, times, where)

    if world:
        rotations, translations, rest_local = _to_world_metres(
            stage, skel_prim, times, parents, rotations, translations, rest_local
        )
    names = original_joint_names(skel_prim, tokens)
    blend = [j for j, _, _ in recorded_blends(skel_prim, names, parents)]
    if blend:  # blend joints follow their drivers: not part of the motion
        keep = np.setdiff1d(np.arange(len(parents)), blend)
        new = np.full(len(parents), -1, dtype=np.int64)
        new[keep] = np.arange(len(keep))
        parents = np.array([new[p] if p >= 0 else -1 for p in parents[keep]], dtype=np.int64)
        names = tuple(names[j] for j in keep)
        rest_local, rotations, translations = (
            rest_local[keep],
            rotations[:, keep],
            translations[:, keep],
        )
    skel = Skeleton(names, parents, rest_local)
    motion = Motion(skel, rotations, translations, step / tcps)
    anim_path = str(anim_query.GetPrim().GetPath())
    log.info(
        "read %s: %d joints, %d frames at %.6g fps from %s",
        where,
        len(tokens),
        len(times),
        tcps / step,
        anim_path,
    )
    return AnimationSource(motion, times, tcps, where, anim_path)


def _find_skeleton(
    source: Usd.Stage | Usd.Prim, skeleton: str | None
) -> tuple[Usd.Prim, Usd.Stage]:
    if isinstance(source, Usd.Stage):
        stage = source
        if skeleton is not None:
            prim = stage.GetPrimAtPath(skeleton) if Sdf.Path.IsValidPathString(skeleton) else None
            if not prim or not prim.IsA(UsdSkel.Skeleton):
                raise InputError("no Skeleton prim at this path", element=skeleton)
            return prim, stage
        root = stage.GetPseudoRoot()
    else:
        root, stage = source, source.GetStage()
        if root.IsA(UsdSkel.Skeleton):
            return root, stage
        if root.IsA(UsdSkel.Animation):
            target = root.GetPath()
            for prim in stage.Traverse(Usd.TraverseInstanceProxies(Usd.PrimDefaultPredicate)):
                if prim.IsA(UsdSkel.Skeleton):
                    rel = UsdSkel.BindingAPI(prim).GetAnimationSourceRel()
                    if rel and target in rel.GetForwardedTargets():
                        return prim, stage
            raise InputError("no Skeleton is bound to this SkelAnimation", element=str(target))
    cache = UsdSkel.Cache()
    first_skeleton = None
    for prim in Usd.PrimRange(root, Usd.TraverseInstanceProxies(Usd.PrimDefaultPredicate)):
        if prim.IsA(UsdSkel.Skeleton):
            first_skeleton = first_skeleton or prim
            query = cache.GetSkelQuery(UsdSkel.Skeleton(prim))
            if query and query.GetAnimQuery():
                return prim, stage
    if first_skeleton is not None:
        raise InputError(
            "no Skeleton here has a bound SkelAnimation (skel:animationSource)",
            element=str(first_skeleton.GetPath()),
        )
    raise InputError("no Skeleton found", element=str(root.GetPath()))


def _rest_local(query: UsdSkel.SkeletonQuery, parents: np.ndarray, where: str) -> np.ndarray:
    n = len(parents)
    if query.HasRestPose():
        rest = vt_to_matrices(query.ComputeJointLocalTransforms(Usd.TimeCode.Default(), True))
    elif query.HasBindPose():
        bind = vt_to_matrices(query.GetJointWorldBindTransforms())
        rest = bind.copy()
        for j, p in enumerate(parents):
            if p >= 0:
                rest[j] = bind[j] @ np.linalg.inv(bind[p])
    else:
        rest = np.tile(np.eye(4), (n, 1, 1))
    if rest.shape != (n, 4, 4) or not np.all(np.isfinite(rest)):
        raise InputError("rest transforms are missing or not finite", element=where)
    return rest


def _sample_times(anim_query: UsdSkel.AnimQuery) -> np.ndarray:
    samples = np.array(anim_query.GetJointTransformTimeSamples(), dtype=np.float64)
    if samples.size == 0:
        return np.array([Usd.TimeCode.EarliestTime().GetValue()])
    if samples.size == 1:
        return samples
    steps = np.diff(samples)
    if steps.max() <= 1.0 + 1e-9 and np.allclose(steps, steps[0], rtol=1e-6, atol=1e-9):
        return samples
    count = int(np.floor(samples[-1] - samples[0] + 1e-9)) + 1
    return samples[0] + np.arange(count, dtype=np.float64)


def _sample_components(query, anim_query, rest_local, times, where):
    """(F, J, 4) rotations and (F, J, 3) translations in skeleton order at ``times``."""
    n_joints = rest_local.shape[0]
    mapper = query.GetMapper()
    n_anim = len(anim_query.GetJointOrder())
    # For each skeleton joint, the animation joint driving it (-1: none).
    index = np.array(
        mapper.Remap(Vt.IntArray(list(range(n_anim))), Vt.IntArray([-1] * n_joints)), np.int64
    )
    if index.shape != (n_joints,):
        raise InputError("cannot map the animation's joints onto the skeleton", element=where)
    driven = index >= 0
    rest_rot, rest_tra = _decompose(rest_local)
    rotations = np.tile(rest_rot, (len(times), 1, 1))
    translations = np.tile(rest_tra, (len(times), 1, 1))
    max_scale_error = 0.0
    for f, t in enumerate(times):
        components = anim_query.ComputeJointLocalTransformComponents(Usd.TimeCode(float(t)))
        if not components or len(components) != 3:
            raise InputError(f"cannot evaluate the animation at time {t:g}", element=where)
        tra, rot, sca = (np.asarray(c, dtype=np.float64) for c in components)
        if tra.shape != (n_anim, 3) or rot.shape != (n_anim, 4) or sca.shape != (n_anim, 3):
            raise InputError(
                f"translations/rotations/scales at time {t:g} do not have one value per joint",
                element=str(anim_query.GetPrim().GetPath()),
            )
        translations[f, driven] = tra[index[driven]]
        rotations[f, driven] = rot[index[driven]]  # numpy view of Gf.Quatf: (x, y, z, w)
        max_scale_error = max(max_scale_error, float(np.abs(sca - 1.0).max(initial=0.0)))
    norms = np.linalg.norm(rotations, axis=-1, keepdims=True)
    if not np.all(np.isfinite(translations)) or not np.all(norms > 1e-12):
        raise InputError("animation has non-finite or zero rotations/translations", element=where)
    if max_scale_error > _SCALE_TOLERANCE:
        log.warning("%s: non-unit joint scales (up to %.3g off) dropped", where, max_scale_error)
    return rotations / norms, translations


def _decompose(matrices: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(J, 4, 4) row-vector matrices → (J, 4) rotations (x, y, z, w), (J, 3) translations."""
    from scipy.spatial.transform import Rotation  # here: bvh2usd must not import scipy

    linear = matrices[:, :3, :3]
    # Row-vector 3×3 is the transpose of the column-vector rotation; scipy makes it orthonormal.
    rot = Rotation.from_matrix(np.transpose(linear, (0, 2, 1))).as_quat()
    return rot, matrices[:, 3, :3].copy()


def _to_world_metres(stage, skel_prim, times, parents, rotations, translations, rest_local):
    """Bake the skeleton's world transform, metersPerUnit and up axis into the roots."""
    from scipy.spatial.transform import Rotation

    mpu = float(UsdGeom.GetStageMetersPerUnit(stage)) or 0.01
    up = np.eye(4)
    if UsdGeom.GetStageUpAxis(stage) == UsdGeom.Tokens.z:
        up[:3, :3] = Rotation.from_euler("x", -90, degrees=True).as_matrix().T
    times_varying = UsdGeom.Xformable(skel_prim).TransformMightBeTimeVarying() or any(
        UsdGeom.Xformable(p).TransformMightBeTimeVarying()
        for p in _ancestors(skel_prim)
        if p.IsA(UsdGeom.Xformable)
    )
    sample_at = times if times_varying else times[:1]
    per_time = []
    for t in sample_at:
        cache = UsdGeom.XformCache(Usd.TimeCode(float(t)))
        per_time.append(np.array(cache.GetLocalToWorldTransform(skel_prim), dtype=np.float64))
    worlds = np.array(per_time) @ up  # (T, 4, 4) row vectors, T = F or 1
    linear = worlds[:, :3, :3]
    scale = np.cbrt(np.linalg.det(linear))
    if np.any(scale <= 0):
        raise InputError(
            "the Skeleton's transform is mirrored or degenerate", element=str(skel_prim.GetPath())
        )
    pure = linear / scale[:, None, None]
    if not np.allclose(pure @ np.transpose(pure, (0, 2, 1)), np.eye(3), atol=1e-5):
        log.warning("%s: non-uniform scale or shear in its transform dropped", skel_prim.GetPath())
    n_frames = rotations.shape[0]
    pick = np.arange(n_frames) if times_varying else np.zeros(n_frames, dtype=np.int64)
    # Per frame: column-vector world rotation, metres per skeleton unit, world offset (m).
    world_rot = Rotation.from_matrix(np.transpose(pure, (0, 2, 1))[pick])
    factor = (scale * mpu)[pick]
    offset = worlds[pick, 3, :3] * mpu
    roots = parents < 0
    translations = translations * factor[:, None, None]
    rotations = rotations.copy()
    for j in np.flatnonzero(roots):
        translations[:, j] = world_rot.apply(translations[:, j]) + offset
        rotations[:, j] = (world_rot * Rotation.from_quat(rotations[:, j])).as_quat()
    rest = rest_local.copy()
    rest[:, 3, :3] *= factor[0]
    first = np.eye(4)  # the rest pose is placed with the first frame's transform
    first[:3, :3] = pure[0]
    first[3, :3] = offset[0]
    rest[roots] = rest[roots] @ first
    return rotations, translations, rest


def _ancestors(prim: Usd.Prim):
    parent = prim.GetParent()
    while parent and not parent.IsPseudoRoot():
        yield parent
        parent = parent.GetParent()
