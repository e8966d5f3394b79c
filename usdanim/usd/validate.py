"""Validation: every ``pxr.UsdValidation`` validator, plus our UsdSkel checks.

:func:`validate_stage` runs all validators the ``UsdValidation`` registry
knows (core, UsdGeom, UsdSkel, UsdShade, UsdUtils/usdz, UsdPhysics, UsdLux,
UsdMedia …, whatever this OpenUSD build registers) through one
``UsdValidation.ValidationContext`` over the whole stage and all time codes.
Ours add what OpenUSD does not check:

- :func:`check_skeletons`: a valid ``UsdSkel.Topology``, joint tokens that are
  valid prim paths (Topology accepts ``mixamorig:Hips``), transform arrays of
  the right length, SkelAnimations whose translations, rotations and scales
  are all authored on the same time samples with one value per joint (OpenUSD
  yields no joint transforms without scales), animationSource targets that
  are SkelAnimations.
- :func:`check_skinning`: every prim with skinning influences: both
  ``jointIndices`` and ``jointWeights``, the same elementSize and
  interpolation, ``elementSize × points`` values, indices within the joint
  order, finite non-negative weights summing to 1 per point, a bound Skeleton
  that has bindTransforms.
- :mod:`usdanim.usd.validate_record`: asset paths that do not resolve (named
  by prim and attribute) and the fitting record on prims with our API schemas.
- :func:`check_variants`: the UsdSkel checks again in every variant that is
  not selected (one stage can hold several motions in a variant set).

:func:`validate` runs them all on a stage; :func:`validate_file` opens a file
(``.usdz`` included) and runs them all.
"""

from __future__ import annotations

import os

import numpy as np
from pxr import Sdf, Usd, UsdGeom, UsdSkel, UsdValidation

from usdanim.usd.finding import Finding
from usdanim.usd.stage import open_stage
from usdanim.usd.validate_record import check_assets, check_fit_records

__all__ = [
    "Finding",
    "WEIGHT_SUM_TOLERANCE",
    "validate",
    "validate_stage",
    "check_skeletons",
    "check_skinning",
    "check_variants",
    "check_finite",
    "validate_file",
    "errors_only",
    "site_prim",
]

#: How far a point's joint weights may sum away from 1 (float32 storage of 4-8
#: weights is good to ~1e-6; a renormalisation error is much larger).
WEIGHT_SUM_TOLERANCE = 1e-4

_SEVERITY = {
    UsdValidation.ValidationErrorType.Error: "error",
    UsdValidation.ValidationErrorType.Warn: "warning",
    UsdValidation.ValidationErrorType.Info: "info",
}
_ORDER = {"error": 0, "warning": 1, "info": 2}


def _sort(findings: list[Finding]) -> list[Finding]:
    return sorted(findings, key=lambda f: (_ORDER.get(f.severity, 3), f.check, f.sites, f.message))


def _site(site) -> str:
    if site.IsProperty():
        return str(site.GetProperty().GetPath())
    if site.IsPrim():
        return str(site.GetPrim().GetPath())
    layer = site.GetLayer()
    return layer.identifier if layer else ""


def validate_stage(stage: Usd.Stage) -> list[Finding]:
    """Run every registered ``UsdValidation`` validator on ``stage`` (sorted findings)."""
    registry = UsdValidation.ValidationRegistry()
    validators = registry.GetOrLoadAllValidators()
    context = UsdValidation.ValidationContext(validators)
    findings = []
    for error in context.Validate(stage):
        if error.HasNoError():
            continue
        sites = tuple(s for s in (_site(x) for x in error.GetSites()) if s)
        severity = _SEVERITY.get(error.GetType(), "info")
        findings.append(Finding(severity, error.GetIdentifier(), error.GetMessage(), sites))
    return _sort(findings)


def check_skeletons(stage: Usd.Stage) -> list[Finding]:
    """Our UsdSkel checks on every Skeleton and SkelAnimation (see the module notes)."""
    findings: list[Finding] = []
    predicate = Usd.TraverseInstanceProxies(Usd.PrimDefaultPredicate)
    for prim in stage.Traverse(predicate):
        if prim.IsA(UsdSkel.Skeleton):
            findings += _check_skeleton(UsdSkel.Skeleton(prim))
        elif prim.IsA(UsdSkel.Animation):
            findings += _check_animation(UsdSkel.Animation(prim))
    return _sort(findings)


def _joint_findings(tokens, where: str, check: str) -> list[Finding]:
    out = []
    bad = [str(t) for t in tokens if not _is_joint_path(str(t))]
    if bad:
        shown = ", ".join(repr(b) for b in bad[:3]) + (" …" if len(bad) > 3 else "")
        out.append(
            Finding(
                "error",
                check,
                f"{len(bad)} joint token(s) are not valid prim paths: {shown}",
                (where,),
            )
        )
    return out


def _is_joint_path(token: str) -> bool:
    if not token or not Sdf.Path.IsValidPathString(token):
        return False
    path = Sdf.Path(token)
    return not path.IsAbsolutePath() and path.IsPrimPath()


def _check_skeleton(skel: UsdSkel.Skeleton) -> list[Finding]:
    where = str(skel.GetPath())
    tokens = skel.GetJointsAttr().Get() or []
    out = _joint_findings(tokens, where + ".joints", "usdanim:SkeletonJoints")
    ok, why = UsdSkel.Topology(tokens).Validate()
    if not ok:
        out.append(Finding("error", "usdanim:SkeletonTopology", why, (where + ".joints",)))
    for name, attr in (
        ("restTransforms", skel.GetRestTransformsAttr()),
        ("bindTransforms", skel.GetBindTransformsAttr()),
    ):
        value = attr.Get() if attr.HasAuthoredValue() else None
        if value is not None and len(value) != len(tokens):
            out.append(
                Finding(
                    "error",
                    "usdanim:SkeletonTransforms",
                    f"{name} has {len(value)} entries for {len(tokens)} joints",
                    (f"{where}.{name}",),
                )
            )
    rel = UsdSkel.BindingAPI(skel.GetPrim()).GetAnimationSourceRel()
    if rel:
        for target in rel.GetForwardedTargets():
            prim = skel.GetPrim().GetStage().GetPrimAtPath(target)
            if not prim or not prim.IsA(UsdSkel.Animation):
                out.append(
                    Finding(
                        "error",
                        "usdanim:AnimationSource",
                        f"skel:animationSource targets {target}, which is not a SkelAnimation",
                        (str(rel.GetPath()),),
                    )
                )
    return out


def _check_animation(anim: UsdSkel.Animation) -> list[Finding]:
    where = str(anim.GetPath())
    tokens = anim.GetJointsAttr().Get() or []
    out = _joint_findings(tokens, where + ".joints", "usdanim:AnimationJoints")
    attrs = {
        "translations": anim.GetTranslationsAttr(),
        "rotations": anim.GetRotationsAttr(),
        "scales": anim.GetScalesAttr(),
    }
    authored = {k: a for k, a in attrs.items() if a and a.HasAuthoredValue()}
    if not authored:
        return out
    missing = sorted(set(attrs) - set(authored))
    if missing:
        out.append(
            Finding(
                "error",
                "usdanim:AnimationComponents",
                f"{' and '.join(missing)} not authored: OpenUSD computes no joint transforms "
                "unless translations, rotations and scales are all authored",
                (where,),
            )
        )
    samples = {k: tuple(a.GetTimeSamples()) for k, a in authored.items()}
    # A component with a default value and no samples is constant: nothing to line up.
    if len({v for v in samples.values() if v}) > 1:
        counts = ", ".join(f"{k} {len(v)}" for k, v in samples.items())
        out.append(
            Finding(
                "warning",
                "usdanim:AnimationTimeSamples",
                f"components are sampled at different times ({counts} samples)",
                (where,),
            )
        )
    for name, attr in authored.items():
        times = samples[name] or (Usd.TimeCode.Default(),)
        for t in times:
            value = attr.Get(t)
            if value is not None and len(value) != len(tokens):
                out.append(
                    Finding(
                        "error",
                        "usdanim:AnimationArraySize",
                        f"{name} has {len(value)} values for {len(tokens)} joints at time "
                        f"{t if isinstance(t, float) else 'default'}",
                        (f"{where}.{name}",),
                    )
                )
                break
    return out


_SKEL_PREFIXES = ("skel:", "primvars:skel:")


def check_skinning(stage: Usd.Stage) -> list[Finding]:
    """Our checks on every prim that carries skinning influences (see the module notes)."""
    findings: list[Finding] = []
    predicate = Usd.TraverseInstanceProxies(Usd.PrimDefaultPredicate)
    for prim in stage.Traverse(predicate):
        binding = UsdSkel.BindingAPI(prim)
        indices = binding.GetJointIndicesPrimvar()
        weights = binding.GetJointWeightsPrimvar()
        has_i = bool(indices) and indices.HasAuthoredValue()
        has_w = bool(weights) and weights.HasAuthoredValue()
        if has_i or has_w:
            findings += _check_influences(
                prim, binding, indices if has_i else None, weights if has_w else None
            )
    return _sort(findings)


def _inherited_joints(prim: Usd.Prim) -> list[str] | None:
    """``skel:joints`` authored on ``prim`` or its nearest ancestor (it is inherited)."""
    while prim and not prim.IsPseudoRoot():
        attr = UsdSkel.BindingAPI(prim).GetJointsAttr()
        if attr and attr.HasAuthoredValue():
            return [str(t) for t in attr.Get() or []]
        prim = prim.GetParent()
    return None


def _check_influences(prim, binding, indices, weights) -> list[Finding]:
    where = str(prim.GetPath())
    out: list[Finding] = []

    def add(severity, check, message, site=where):
        out.append(Finding(severity, check, message, (site,)))

    if indices is None or weights is None:
        have, lack = (
            ("jointIndices", "jointWeights")
            if weights is None
            else ("jointWeights", "jointIndices")
        )
        add(
            "error",
            "usdanim:SkinningInfluences",
            f"primvars:skel:{have} is authored without primvars:skel:{lack}",
        )
        return out
    skel = binding.GetInheritedSkeleton()
    if not skel:
        add(
            "error",
            "usdanim:SkinningSkeleton",
            "has joint influences but no skel:skeleton binding on it or an ancestor "
            "(bind it to a Skeleton)",
        )
    elif not skel.GetBindTransformsAttr().HasAuthoredValue():
        add(
            "error",
            "usdanim:SkinningBindTransforms",
            f"is skinned by {skel.GetPath()}, which has no bindTransforms (UsdSkel cannot "
            "skin without them)",
            str(skel.GetPath()),
        )
    i_size, w_size = indices.GetElementSize(), weights.GetElementSize()
    i_interp, w_interp = indices.GetInterpolation(), weights.GetInterpolation()
    if i_size != w_size or i_interp != w_interp:
        add(
            "error",
            "usdanim:SkinningLayout",
            f"jointIndices (elementSize {i_size}, {i_interp}) and jointWeights "
            f"(elementSize {w_size}, {w_interp}) must have the same elementSize and "
            "interpolation",
        )
        return out
    if i_interp not in (UsdGeom.Tokens.vertex, UsdGeom.Tokens.constant):
        add(
            "error",
            "usdanim:SkinningLayout",
            f"joint influences have interpolation {i_interp!r}; UsdSkel needs vertex or constant",
        )
        return out
    idx = np.asarray(indices.Get() or [], dtype=np.int64)
    wts = np.asarray(weights.Get() or [], dtype=np.float64)
    n_points = None
    if prim.IsA(UsdGeom.PointBased):
        n_points = len(UsdGeom.PointBased(prim).GetPointsAttr().Get() or [])
    expected = (
        i_size
        if i_interp == UsdGeom.Tokens.constant
        else (None if n_points is None else i_size * n_points)
    )
    for name, values in (("jointIndices", idx), ("jointWeights", wts)):
        if expected is not None and len(values) != expected:
            what = "constant" if i_interp == UsdGeom.Tokens.constant else f"{n_points} points"
            add(
                "error",
                "usdanim:SkinningArraySize",
                f"primvars:skel:{name} has {len(values)} values; elementSize {i_size} x "
                f"{what} needs {expected}",
                f"{where}.primvars:skel:{name}",
            )
    if len(idx) != len(wts) or len(idx) % max(i_size, 1):
        return out
    joints = _inherited_joints(prim)
    if joints is None and skel:
        joints = [str(t) for t in skel.GetJointsAttr().Get() or []]
    if joints is not None and len(idx):
        bad = np.flatnonzero((idx < 0) | (idx >= len(joints)))
        if bad.size:
            add(
                "error",
                "usdanim:SkinningJointIndices",
                f"{bad.size} joint index(es) outside 0..{len(joints) - 1} (the joint order "
                f"has {len(joints)} joints), first at element {int(bad[0])}",
                f"{where}.primvars:skel:jointIndices",
            )
    w = wts.reshape(-1, max(i_size, 1))
    if not np.all(np.isfinite(w)) or np.any(w < 0):
        add(
            "error",
            "usdanim:SkinningWeights",
            "joint weights must be finite and non-negative",
            f"{where}.primvars:skel:jointWeights",
        )
    elif len(w):
        error = np.abs(w.sum(axis=1) - 1.0)
        bad = np.flatnonzero(error > WEIGHT_SUM_TOLERANCE)
        if bad.size:
            add(
                "error",
                "usdanim:SkinningWeights",
                f"joint weights of {bad.size} of {len(w)} point(s) do not sum to 1 "
                f"(worst {float(w.sum(axis=1)[bad[np.argmax(error[bad])]]):.6g} at point "
                f"{int(bad[np.argmax(error[bad])])}); normalise them "
                "(UsdSkel.NormalizeWeights)",
                f"{where}.primvars:skel:jointWeights",
            )
    return out


def validate(stage: Usd.Stage) -> list[Finding]:
    """Every check: OpenUSD's validators and ours (sorted findings)."""
    return _sort(
        validate_stage(stage)
        + check_skeletons(stage)
        + check_skinning(stage)
        + check_finite(stage)
        + check_assets(stage)
        + check_fit_records(stage)
        + check_variants(stage)
    )


_REAL = ("float", "double", "half")
# Attributes whose NaN rows are a documented "none" (a joint without a bone tail).
_NAN_MEANS_NONE = ("usdanim:boneTails",)


def _is_real(type_name) -> bool:
    """Floating-point attribute types: scalars, vectors, matrices, quaternions, arrays."""
    cpp = str(type_name.scalarType.type.typeName).lower()
    return any(word in cpp for word in _REAL) or cpp.startswith("gf")


def check_finite(stage: Usd.Stage) -> list[Finding]:
    """``usdanim:finiteValues``: every floating-point attribute (points, transforms,
    animation channels, our record ...) at its default and every time sample holds
    only finite numbers; NaN or inf is an error naming the attribute and the time."""
    findings: list[Finding] = []
    predicate = Usd.TraverseInstanceProxies(Usd.PrimDefaultPredicate)
    for prim in stage.Traverse(predicate):
        for attr in prim.GetAttributes():
            if attr.GetName() in _NAN_MEANS_NONE:
                continue
            if not attr.HasAuthoredValue() or not _is_real(attr.GetTypeName()):
                continue
            times = [Usd.TimeCode.Default()] + [Usd.TimeCode(t) for t in attr.GetTimeSamples()]
            for time in times:
                value = attr.Get(time)
                if value is None:
                    continue
                try:
                    values = np.asarray(value, dtype=np.float64)
                except (TypeError, ValueError):
                    continue
                bad = int(np.size(values) - np.count_nonzero(np.isfinite(values)))
                if bad:
                    when = "default" if time.IsDefault() else f"time {time.GetValue():g}"
                    findings.append(Finding(
                        "error", "usdanim:finiteValues",
                        f"{attr.GetName()}: {bad} NaN or infinite number(s) at {when}; "
                        "the file is damaged "
                        "(re-export it)", (str(attr.GetPath()),),
                    ))  # fmt: skip
                    break
    return _sort(findings)


def check_variants(stage: Usd.Stage) -> list[Finding]:
    """Our UsdSkel checks in every variant that is not selected (e.g. ``motion`` variants).

    Each variant is selected in turn in the session layer (the stage's layers
    are not touched); findings name the variant. Nested variant sets are
    checked one level deep.
    """
    findings: list[Finding] = []
    predicate = Usd.TraverseInstanceProxies(Usd.PrimDefaultPredicate)
    holders = [p for p in stage.Traverse(predicate) if p.GetVariantSets().GetNames()]
    for prim in holders:
        path = prim.GetPath()
        for set_name in prim.GetVariantSets().GetNames():
            vset = prim.GetVariantSets().GetVariantSet(set_name)
            selected = vset.GetVariantSelection()
            for variant in vset.GetVariantNames():
                if variant == selected:
                    continue
                with Usd.EditContext(stage, stage.GetSessionLayer()):
                    stage.GetPrimAtPath(path).GetVariantSets().SetSelection(set_name, variant)
                try:
                    tag = f" (in variant {set_name}={variant})"
                    for f in check_skeletons(stage) + check_skinning(stage):
                        findings.append(Finding(f.severity, f.check, f.message + tag, f.sites))
                finally:
                    with Usd.EditContext(stage, stage.GetSessionLayer()):
                        spec = stage.GetSessionLayer().GetPrimAtPath(path)
                        if spec and set_name in spec.variantSelections:
                            del spec.variantSelections[set_name]
    return findings


def validate_file(path: str | os.PathLike[str]) -> list[Finding]:
    """Open ``path`` (InputError if it cannot be opened) and run every check."""
    return validate(open_stage(path))


def errors_only(findings: list[Finding]) -> list[Finding]:
    """The findings of severity ``"error"``."""
    return [f for f in findings if f.severity == "error"]


def site_prim(site: str) -> str:
    """The prim path of a finding's site (``/`` for a layer or the whole stage)."""
    if site.startswith("/") and Sdf.Path.IsValidPathString(site):
        return str(Sdf.Path(site).GetPrimPath())
    return "/"
