"""Validation of what OpenUSD cannot know about: asset paths by prim, and our fitting record.

:func:`check_assets` reports every ``asset`` / ``asset[]`` attribute value that
does not resolve, naming the prim and attribute (OpenUSD's
``MissingReferenceValidator`` reports the same paths per layer only).
UDIM paths (``<UDIM>``) are not resolved tile by tile and are skipped.

:func:`check_fit_records` checks every prim with ``UsdanimPictureAPI`` or
``UsdanimFitAPI`` applied (normally ``/Character/Fit``). The checks are data: the rule
tables below name attributes of :mod:`usdanim.names`, and a rule runs only
when every attribute it names is a property of the applied schema as
registered (``schemas/schema.usda``) and is authored; so the record can grow
without this module changing. Token attributes are checked against the
schema's ``allowedTokens`` for every attribute that declares them. Authored
``usdanim:`` schema attributes on a prim without the schema applied are a
warning (readers look for the applied schema).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pxr import Sdf, Usd, UsdGeom, UsdSkel

from usdanim import names as n
from usdanim.usd.finding import Finding

__all__ = ["check_assets", "check_fit_records", "RECORD_RULES", "REQUIRED"]

_APIS = (n.PICTURE_API, n.FIT_API)
# Tolerances: barycentrics sum to 1, D'/D matches the stored ratio, pixels may
# sit this far outside the working picture (contours run along its border).
_BARY_TOL = 1e-4
_RATIO_TOL = 1e-4
_PIXEL_TOL = 1.0


@dataclass(frozen=True)
class Rule:
    """One consistency rule of the fitting record.

    ``kind`` is one of ``loops`` (counts, values, parts: counts sum to the
    number of values, one part per count, parts unique, loops of >= 3), ``parallel``
    (same length), ``per_joint`` / ``per_vertex`` (one value per joint of the
    fitted Skeleton that is not a blend joint - the record is the template's fit, the
    blend joints come after it - / point of the fitted mesh), ``vertex_index`` (indices of
    mesh points), ``pixels`` (inside the working picture), ``positive``,
    ``finite``, ``barycentric`` (rows sum to 1, none negative), ``ratio``
    (third = second / first), ``subset`` (the first's values all occur in the
    second's), ``joint_names`` (names of the fitted Skeleton's joints) and
    ``target`` (the relationship targets one prim of type ``arg``).
    """

    kind: str
    attrs: tuple[str, ...]
    severity: str = "error"
    arg: str = ""


RECORD_RULES: tuple[Rule, ...] = (
    Rule("target", (n.REL_CAMERA,), arg="Camera"),
    Rule("target", (n.REL_FIT_SKELETON,), arg="Skeleton"),
    Rule("target", (n.REL_FIT_MESH,), arg="Mesh"),
    Rule("positive", (n.ATTR_PICTURE_WORKING_SIZE,)),
    Rule("positive", (n.ATTR_PICTURE_SIZE,)),
    Rule("positive", (n.ATTR_PICTURE_WORKING_SCALE,)),
    Rule("positive", (n.ATTR_CAMERA_METERS_PER_PIXEL,)),
    Rule("positive", (n.ATTR_CAMERA_DISTANCE,)),
    Rule("finite", (n.ATTR_CAMERA_CENTER,)),
    Rule("finite", (n.ATTR_CAMERA_PLANE_Z,)),
    Rule("loops", (n.ATTR_CONTOUR_COUNTS, n.ATTR_CONTOUR_POINTS, n.ATTR_CONTOUR_PARTS)),
    Rule("pixels", (n.ATTR_CONTOUR_POINTS,), "warning"),
    Rule("pixels", (n.ATTR_PICTURE_RECT,), "warning"),
    Rule("per_joint", (n.ATTR_FIT_TEMPLATE_REST,)),
    Rule("finite", (n.ATTR_FIT_TEMPLATE_REST,)),
    Rule("finite", (n.ATTR_FIT_PLACEMENT,)),
    Rule("per_vertex", (n.ATTR_FIT_TEMPLATE_POINTS,)),
    Rule("finite", (n.ATTR_FIT_TEMPLATE_POINTS,)),
    Rule("per_joint", (n.ATTR_FIT_TEMPLATE_BIND,)),
    Rule("finite", (n.ATTR_FIT_TEMPLATE_BIND,)),
    Rule("loops", (n.ATTR_SILHOUETTE_COUNTS, n.ATTR_SILHOUETTE_INDICES, n.ATTR_SILHOUETTE_PARTS)),
    Rule("subset", (n.ATTR_SILHOUETTE_PARTS, n.ATTR_CONTOUR_PARTS)),
    Rule("vertex_index", (n.ATTR_SILHOUETTE_INDICES,)),
    Rule("parallel", (n.ATTR_SILHOUETTE_INDICES, n.ATTR_SILHOUETTE_TARGETS)),
    Rule("pixels", (n.ATTR_SILHOUETTE_TARGETS,), "warning"),
    Rule("parallel", (n.ATTR_ANCHOR_VERTICES, n.ATTR_ANCHOR_POINTS, n.ATTR_ANCHOR_NAMES)),
    Rule("vertex_index", (n.ATTR_ANCHOR_VERTICES,)),
    Rule("subset", (n.ATTR_ANCHOR_VERTICES, n.ATTR_SILHOUETTE_INDICES), "warning"),
    Rule("pixels", (n.ATTR_ANCHOR_POINTS,), "warning"),
    Rule("finite", (n.ATTR_ANCHOR_POINTS,)),  # NaN passes the pixel test; fit --from needs these
    Rule("finite", (n.ATTR_CONTOUR_POINTS,)),
    Rule("finite", (n.ATTR_SILHOUETTE_TARGETS,)),
    Rule("finite", (n.ATTR_JOINT_BARYCENTRICS,)),
    Rule("parallel", (n.ATTR_JOINT_TRIANGLES, n.ATTR_JOINT_BARYCENTRICS)),
    Rule("per_joint", (n.ATTR_JOINT_TRIANGLES,)),
    Rule("vertex_index", (n.ATTR_JOINT_TRIANGLES,)),
    Rule("barycentric", (n.ATTR_JOINT_BARYCENTRICS,)),
    Rule(
        "parallel",
        (
            n.ATTR_BONE_NAMES,
            n.ATTR_BONE_DISTANCE_BEFORE,
            n.ATTR_BONE_DISTANCE_AFTER,
            n.ATTR_BONE_RATIO,
        ),
    ),
    Rule("joint_names", (n.ATTR_BONE_NAMES,)),
    Rule("positive", (n.ATTR_BONE_DISTANCE_BEFORE,)),
    Rule("positive", (n.ATTR_BONE_DISTANCE_AFTER,)),
    Rule("ratio", (n.ATTR_BONE_DISTANCE_BEFORE, n.ATTR_BONE_DISTANCE_AFTER, n.ATTR_BONE_RATIO)),
    Rule("per_vertex", (n.ATTR_VERTEX_THICKNESS_RATIO,)),
    Rule("positive", (n.ATTR_VERTEX_THICKNESS_RATIO,)),
    Rule("positive", (n.ATTR_BINDING_HEAT,)),
    Rule("positive", (n.ATTR_BINDING_INFLUENCES,)),
    Rule("finite", (n.ATTR_BINDING_SMOOTH,)),
    Rule("finite", (n.ATTR_BINDING_BLEND_FRACTIONS,)),
    Rule("finite", (n.ATTR_BINDING_BLEND_SMOOTH,)),
    Rule("joint_names", (n.ATTR_BINDING_BLEND_DRIVERS,)),
)

#: Properties a complete record has, per applied schema (what its readers need).
REQUIRED: dict[str, tuple[str, ...]] = {
    n.PICTURE_API: (
        n.ATTR_PICTURE_WORKING_SIZE,
        n.ATTR_CAMERA_METERS_PER_PIXEL,
        n.ATTR_CAMERA_CENTER,
        n.ATTR_CONTOUR_POINTS,
        n.ATTR_CONTOUR_COUNTS,
        n.ATTR_CONTOUR_PARTS,
    ),
    n.FIT_API: (n.REL_FIT_SKELETON, n.REL_FIT_MESH, n.ATTR_FIT_TEMPLATE_REST),
}


# -- asset paths ----------------------------------------------------------------


def check_assets(stage: Usd.Stage) -> list[Finding]:
    """Every asset-valued attribute whose value does not resolve (one finding each)."""
    findings = []
    predicate = Usd.TraverseInstanceProxies(Usd.PrimDefaultPredicate)
    for prim in stage.Traverse(predicate):
        for attr in prim.GetAttributes():
            type_name = attr.GetTypeName()
            if type_name not in (Sdf.ValueTypeNames.Asset, Sdf.ValueTypeNames.AssetArray):
                continue
            if not attr.HasAuthoredValue():
                continue
            samples = attr.GetTimeSamples()
            times = [Usd.TimeCode(t) for t in samples] or [Usd.TimeCode.Default()]
            missing: list[str] = []
            for t in times:
                value = attr.Get(t)
                values = [value] if type_name == Sdf.ValueTypeNames.Asset else list(value or [])
                for v in values:
                    if v is None or not v.path or "<UDIM>" in v.path.upper():
                        continue
                    if not v.resolvedPath and v.path not in missing:
                        missing.append(v.path)
            for path in missing:
                findings.append(
                    Finding(
                        "error",
                        "usdanim:AssetPath",
                        f"{attr.GetName()} = @{path}@ does not resolve to a file "
                        "(paths are relative to the layer that authors them)",
                        (str(attr.GetPath()),),
                    )
                )
    return findings


# -- the fitting record ---------------------------------------------------------


def _definition(api: str):
    return Usd.SchemaRegistry().FindAppliedAPIPrimDefinition(api)


def check_fit_records(stage: Usd.Stage) -> list[Finding]:
    """Check every prim with one of our API schemas (see the module notes)."""
    from usdanim.usd import schema

    schema.register()  # a no-op when the stage was opened through usdanim
    definitions = {api: _definition(api) for api in _APIS}
    schema_props = {
        api: set(d.GetPropertyNames()) if d else set() for api, d in definitions.items()
    }
    findings: list[Finding] = []
    predicate = Usd.TraverseInstanceProxies(Usd.PrimDefaultPredicate)
    for prim in stage.Traverse(predicate):
        applied = [api for api in _APIS if api in prim.GetAppliedSchemas()]
        findings += _stray_properties(prim, applied, schema_props)
        if applied:
            props = set().union(*(schema_props[api] for api in applied))
            findings += _check_record(prim, applied, props, definitions)
    return findings


def _stray_properties(prim, applied, schema_props) -> list[Finding]:
    out = []
    for api, props in schema_props.items():
        if api in applied:
            continue
        authored = sorted(p.GetName() for p in prim.GetAuthoredProperties() if p.GetName() in props)
        if authored:
            out.append(
                Finding(
                    "warning",
                    "usdanim:RecordSchemaNotApplied",
                    f"{len(authored)} {api} propert(ies) authored ({authored[0]} …) but {api} "
                    "is not applied; apply it so readers find the record",
                    (str(prim.GetPath()),),
                )
            )
    return out


class _Record:
    """Authored values of one record prim, and the prims it points at."""

    def __init__(self, prim: Usd.Prim, props: set[str]) -> None:
        self.prim = prim
        self.props = props
        self.where = str(prim.GetPath())

    def authored(self, name: str) -> bool:
        rel = self.prim.GetRelationship(name)
        if rel:
            return bool(rel.GetTargets())
        attr = self.prim.GetAttribute(name)
        return bool(attr) and attr.HasAuthoredValue()

    def value(self, name: str):
        return self.prim.GetAttribute(name).Get()

    def array(self, name: str) -> np.ndarray:
        value = self.value(name)
        if isinstance(value, str | bytes):
            return np.array([value])
        try:
            return np.asarray(value if value is not None else [])
        except (TypeError, ValueError):
            return np.array(list(value or []))

    def target(self, rel: str) -> Usd.Prim | None:
        if rel not in self.props or not self.authored(rel):
            return None
        targets = self.prim.GetRelationship(rel).GetForwardedTargets()
        prim = self.prim.GetStage().GetPrimAtPath(targets[0]) if len(targets) == 1 else None
        return prim if prim and prim.IsValid() else None

    def joint_tokens(self) -> list[str] | None:
        skel = self.target(n.REL_FIT_SKELETON)
        if skel is None or not skel.IsA(UsdSkel.Skeleton):
            return None
        return [str(t) for t in UsdSkel.Skeleton(skel).GetJointsAttr().Get() or []]

    def n_points(self) -> int | None:
        mesh = self.target(n.REL_FIT_MESH)
        if mesh is None or not mesh.IsA(UsdGeom.PointBased):
            return None
        return len(UsdGeom.PointBased(mesh).GetPointsAttr().Get() or [])

    def working_size(self) -> np.ndarray | None:
        name = n.ATTR_PICTURE_WORKING_SIZE
        if name not in self.props or not self.authored(name):
            return None
        return np.asarray(self.value(name), dtype=np.float64)


def _check_record(prim, applied, props, definitions) -> list[Finding]:
    record = _Record(prim, props)
    out: list[Finding] = []
    for api in applied:
        for name in REQUIRED.get(api, ()):
            if name in props and not record.authored(name):
                out.append(
                    Finding(
                        "error",
                        "usdanim:RecordIncomplete",
                        f"{api} record lacks {name}",
                        (record.where,),
                    )
                )
        out += _check_allowed_tokens(record, definitions[api])
    for rule in RECORD_RULES:
        if not all(a in props for a in rule.attrs):
            continue  # the schema does not (yet) have these properties
        if rule.kind == "parallel":
            out += _parallel(record, rule)
            continue
        if not all(record.authored(a) for a in rule.attrs):
            continue
        message = _RULES[rule.kind](record, rule)
        if message:
            site = f"{record.where}.{rule.attrs[0]}"
            out.append(Finding(rule.severity, f"usdanim:Record.{rule.kind}", message, (site,)))
    return out


def _check_allowed_tokens(record: _Record, definition) -> list[Finding]:
    out: list[Finding] = []
    if not definition:
        return out
    for name in definition.GetPropertyNames():
        allowed = definition.GetPropertyMetadata(name, "allowedTokens")
        if not allowed or not record.authored(name):
            continue
        value = record.value(name)
        values = [value] if isinstance(value, str) else list(value or [])
        bad = [str(v) for v in values if str(v) not in {str(a) for a in allowed}]
        if bad:
            out.append(
                Finding(
                    "error",
                    "usdanim:Record.allowedTokens",
                    f"{name} = {bad[0]!r} is not one of {', '.join(map(str, allowed))}",
                    (f"{record.where}.{name}",),
                )
            )
    return out


def _parallel(record: _Record, rule: Rule) -> list[Finding]:
    present = [a for a in rule.attrs if record.authored(a)]
    if not present:
        return []
    site = (f"{record.where}.{present[0]}",)
    missing = [a for a in rule.attrs if a not in present]
    if missing:
        return [
            Finding(
                rule.severity,
                "usdanim:RecordIncomplete",
                f"{present[0]} is authored without {', '.join(missing)}",
                site,
            )
        ]
    lengths = {a: len(record.array(a)) for a in rule.attrs}
    if len(set(lengths.values())) > 1:
        shown = ", ".join(f"{a} {k}" for a, k in lengths.items())
        return [
            Finding(
                rule.severity,
                "usdanim:Record.parallel",
                f"these must have one value each for the same items: {shown}",
                site,
            )
        ]
    return []


def _loops(record: _Record, rule: Rule) -> str | None:
    counts = record.array(rule.attrs[0]).astype(np.int64).ravel()
    n_values = len(record.array(rule.attrs[1]))
    parts = [str(p) for p in record.array(rule.attrs[2]).ravel()]
    if np.any(counts < 3):
        return f"{rule.attrs[0]}: every loop needs at least 3 points, got {counts.min()}"
    if int(counts.sum()) != n_values:
        return f"{rule.attrs[0]} sum to {int(counts.sum())} but {rule.attrs[1]} has {n_values}"
    if len(parts) != len(counts):
        return f"{len(counts)} loop(s) but {len(parts)} name(s) in {rule.attrs[2]}"
    if len(set(parts)) != len(parts):
        return f"{rule.attrs[2]} repeats a part name ({', '.join(parts)})"
    return None


def _count(record: _Record, rule: Rule, expected: int | None, what: str) -> str | None:
    if expected is None:
        return None
    got = len(record.array(rule.attrs[0]))
    return None if got == expected else f"has {got} values for {expected} {what}"


def _per_joint(record: _Record, rule: Rule) -> str | None:
    tokens = record.joint_tokens()
    if tokens is None:
        return _count(record, rule, None, "joints")
    from usdanim.usd.skel import original_joint_names, recorded_blends

    skel = record.target(n.REL_FIT_SKELETON)
    blend = 0
    if skel is not None:
        parents = np.array(UsdSkel.Topology(tokens).GetParentIndices(), dtype=np.int64)
        blend = len(recorded_blends(skel, original_joint_names(skel, tokens), parents))
    return _count(record, rule, len(tokens) - blend, "joints (blend joints aside)")


def _per_vertex(record: _Record, rule: Rule) -> str | None:
    return _count(record, rule, record.n_points(), "mesh points")


def _vertex_index(record: _Record, rule: Rule) -> str | None:
    count = record.n_points()
    values = record.array(rule.attrs[0]).astype(np.int64).ravel()
    if count is None or not len(values):
        return None
    bad = np.flatnonzero((values < 0) | (values >= count))
    if bad.size:
        return f"{bad.size} vertex index(es) outside 0..{count - 1}, e.g. {int(values[bad[0]])}"
    return None


def _pixels(record: _Record, rule: Rule) -> str | None:
    size = record.working_size()
    values = record.array(rule.attrs[0]).astype(np.float64)
    if size is None or not values.size:
        return None
    if rule.attrs[0] == n.ATTR_PICTURE_RECT:  # x, y, w, h
        x, y, w, h = values.ravel()[:4]
        values = np.array([[x, y], [x + w, y + h]])
    xy = values.reshape(-1, 2)
    outside = np.any((xy < -_PIXEL_TOL) | (xy > size + _PIXEL_TOL), axis=1)
    if np.any(outside):
        return (
            f"{int(outside.sum())} point(s) outside the {int(size[0])}x{int(size[1])} "
            "working picture"
        )
    return None


def _positive(record: _Record, rule: Rule) -> str | None:
    values = record.array(rule.attrs[0]).astype(np.float64)
    if not np.all(np.isfinite(values)) or np.any(values <= 0):
        return "must be positive and finite"
    return None


def _finite(record: _Record, rule: Rule) -> str | None:
    values = record.array(rule.attrs[0]).astype(np.float64)
    if np.all(np.isfinite(values)):
        return None
    bad = int(values.size - np.count_nonzero(np.isfinite(values)))
    return f"{rule.attrs[0]}: {bad} NaN or infinite value(s); must be finite"


def _barycentric(record: _Record, rule: Rule) -> str | None:
    values = record.array(rule.attrs[0]).astype(np.float64).reshape(-1, 3)
    bad = np.flatnonzero(
        (np.abs(values.sum(axis=1) - 1.0) > _BARY_TOL) | np.any(values < -_BARY_TOL, axis=1)
    )
    if bad.size:
        return f"{bad.size} row(s) are not barycentric (non-negative, summing to 1), first {bad[0]}"
    return None


def _ratio(record: _Record, rule: Rule) -> str | None:
    before, after, ratio = (record.array(a).astype(np.float64) for a in rule.attrs)
    if not (len(before) == len(after) == len(ratio)):
        return None  # reported by the parallel rule
    with np.errstate(divide="ignore", invalid="ignore"):
        expected = after / before
    bad = np.flatnonzero(~np.isclose(ratio, expected, rtol=_RATIO_TOL, atol=1e-7))
    if bad.size:
        i = int(bad[0])
        return f"{bad.size} ratio(s) differ from {rule.attrs[1]}/{rule.attrs[0]}, e.g. item {i}"
    return None


def _subset(record: _Record, rule: Rule) -> str | None:
    values = {str(v) for v in record.array(rule.attrs[0]).ravel()}
    pool = {str(v) for v in record.array(rule.attrs[1]).ravel()}
    extra = sorted(values - pool)
    if extra:
        return f"{len(extra)} value(s) not in {rule.attrs[1]}, e.g. {extra[0]}"
    return None


def _joint_names(record: _Record, rule: Rule) -> str | None:
    tokens = record.joint_tokens()
    skel = record.target(n.REL_FIT_SKELETON)
    if tokens is None or skel is None:  # joint_tokens is None without a skeleton
        return None
    known = set(tokens) | {t.rsplit("/", 1)[-1] for t in tokens}
    for extra in (
        UsdSkel.Skeleton(skel).GetJointNamesAttr(),
        skel.GetAttribute(n.ATTR_ORIGINAL_JOINT_NAMES),
    ):
        if extra and extra.HasAuthoredValue():
            known |= {str(v) for v in extra.Get() or []}
    unknown = [str(v) for v in record.array(rule.attrs[0]).ravel() if str(v) not in known]
    if unknown:
        return f"{len(unknown)} name(s) are not joints of {skel.GetPath()}, e.g. {unknown[0]!r}"
    return None


def _target(record: _Record, rule: Rule) -> str | None:
    rel = record.prim.GetRelationship(rule.attrs[0])
    targets = rel.GetForwardedTargets()
    if len(targets) != 1:
        return f"must target exactly one {rule.arg} prim, has {len(targets)} targets"
    prim = record.prim.GetStage().GetPrimAtPath(targets[0])
    if not prim or not prim.IsValid():
        return f"targets {targets[0]}, which does not exist"
    if prim.GetTypeName() != rule.arg and not _is_a(prim, rule.arg):
        return f"targets {targets[0]}, a {prim.GetTypeName() or 'typeless prim'}, not a {rule.arg}"
    return None


def _is_a(prim: Usd.Prim, type_name: str) -> bool:
    schema_type = Usd.SchemaRegistry.GetTypeFromName(type_name)
    return bool(schema_type) and prim.IsA(schema_type)


_RULES = {
    "loops": _loops,
    "per_joint": _per_joint,
    "per_vertex": _per_vertex,
    "vertex_index": _vertex_index,
    "pixels": _pixels,
    "positive": _positive,
    "finite": _finite,
    "barycentric": _barycentric,
    "ratio": _ratio,
    "subset": _subset,
    "joint_names": _joint_names,
    "target": _target,
}
