"""Validation: every ``pxr.UsdValidation`` validator, plus our UsdSkel checks.

:func:`validate_stage` runs all validators the ``UsdValidation`` registry
knows (core, UsdGeom, UsdSkel, UsdShade, UsdUtils/usdz, UsdPhysics, UsdLux,
UsdMedia …, whatever this OpenUSD build registers) through one
``UsdValidation.ValidationContext`` over the whole stage and all time codes,
and :func:`check_skeletons` adds what OpenUSD does not check: a valid
``UsdSkel.Topology``, joint tokens that are valid prim paths (Topology accepts
``mixamorig:Hips``), transform arrays of the right length, and SkelAnimations
whose translations, rotations and scales are all authored on the same time
samples with one value per joint (OpenUSD yields no joint transforms without
scales). :func:`validate_file` opens a file (``.usdz`` included) and runs both.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

from pxr import Sdf, Usd, UsdSkel, UsdValidation

from usdanim.usd.stage import open_stage

__all__ = ["Finding", "validate_stage", "check_skeletons", "validate_file", "errors_only"]

_SEVERITY = {
    UsdValidation.ValidationErrorType.Error: "error",
    UsdValidation.ValidationErrorType.Warn: "warning",
    UsdValidation.ValidationErrorType.Info: "info",
}
_ORDER = {"error": 0, "warning": 1, "info": 2}


@dataclass(frozen=True, order=True)
class Finding:
    """One validation result.

    Attributes
    ----------
    severity : str
        ``"error"``, ``"warning"`` or ``"info"``.
    check : str
        The validator's identifier (``usdSkelValidators:…``) or ours (``usdanim:…``).
    message : str
    sites : tuple of str
        Prim or property paths (or layer identifiers) the finding is about.
    """

    severity: str
    check: str
    message: str
    sites: tuple[str, ...] = ()

    def format(self) -> str:
        where = f" [{', '.join(self.sites)}]" if self.sites else ""
        return f"{self.severity}: {self.check}: {self.message}{where}"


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
    if len(set(samples.values())) > 1:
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


def validate_file(path: str | os.PathLike[str]) -> list[Finding]:
    """Open ``path`` (InputError if it cannot be opened) and run both sets of checks."""
    stage = open_stage(path)
    return _sort(validate_stage(stage) + check_skeletons(stage))


def errors_only(findings: list[Finding]) -> list[Finding]:
    """The findings of severity ``"error"``."""
    return [f for f in findings if f.severity == "error"]
