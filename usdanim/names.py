"""Names in one place: prim paths, attribute names, USD file suffixes, and the reversible
name sanitiser.

USD prim names (and so UsdSkel joint path elements) must be identifiers:
``[A-Za-z_][A-Za-z0-9_]*``. Names from BVH files and rigs often are not
(``mixamorig:Hips``, ``Left Arm``, ``1stJoint``). :func:`sanitize_name` escapes
every other character as ``_x<hex>_`` (and a literal ``_x`` as ``_x5f_x``), so
:func:`unsanitize_name` recovers the original exactly. The original names are
also stored on the Skeleton (``usdanim:originalJointNames``).
"""

from __future__ import annotations

import re
from collections.abc import Sequence

__all__ = [
    "CHARACTER_PATH",
    "SKELETON_NAME",
    "ANIMATION_NAME",
    "BODY_NAME",
    "LOOKS_NAME",
    "PICTURE_PATH",
    "FIT_PATH",
    "LEGACY_PICTURE_PATH",
    "LEGACY_FIT_PATH",
    "ATTR_ORIGINAL_JOINT_NAMES",
    "ATTR_BLEND_DRIVERS",
    "ATTR_BLEND_FRACTIONS",
    "ATTR_BONE_TAILS",
    "ATTR_BONE_TAIL_JOINTS",
    "ATTR_TEMPLATE_CONVERSION",
    "ATTR_TEMPLATE_SOURCE",
    "PICTURE_API",
    "FIT_API",
    "PICTURE_CAMERA_NAME",
    "PLATE_NAME",
    "SHOT_CAMERA_NAME",
    "SHOT_PLATE_NAME",
    "CONTOURS_NAME",
    "ATTR_PICTURE_SOURCE",
    "ATTR_PICTURE_MASK",
    "ATTR_PICTURE_PLATE",
    "ATTR_PICTURE_SIZE",
    "ATTR_PICTURE_WORKING_SIZE",
    "ATTR_PICTURE_WORKING_SCALE",
    "ATTR_PICTURE_KIND",
    "ATTR_PICTURE_CUTOUT_METHOD",
    "ATTR_PICTURE_RECT",
    "REL_CAMERA",
    "ATTR_CAMERA_METERS_PER_PIXEL",
    "ATTR_CAMERA_CENTER",
    "ATTR_CAMERA_PLANE_Z",
    "ATTR_CAMERA_DISTANCE",
    "ATTR_CONTOUR_POINTS",
    "ATTR_CONTOUR_COUNTS",
    "ATTR_CONTOUR_PARTS",
    "ATTR_FIT_TEMPLATE",
    "REL_FIT_SKELETON",
    "REL_FIT_MESH",
    "ATTR_FIT_PLACEMENT",
    "ATTR_FIT_TEMPLATE_REST",
    "ATTR_FIT_TEMPLATE_POINTS",
    "ATTR_FIT_TEMPLATE_BIND",
    "SILHOUETTES_NAME",
    "ANCHORS_NAME",
    "ATTR_SILHOUETTE_INDICES",
    "ATTR_SILHOUETTE_COUNTS",
    "ATTR_SILHOUETTE_PARTS",
    "ATTR_SILHOUETTE_TARGETS",
    "ATTR_ANCHOR_VERTICES",
    "ATTR_ANCHOR_POINTS",
    "ATTR_ANCHOR_NAMES",
    "ATTR_ANCHOR_SOURCE",
    "ATTR_JOINT_TRIANGLES",
    "ATTR_JOINT_BARYCENTRICS",
    "ATTR_BONE_NAMES",
    "ATTR_BONE_DISTANCE_BEFORE",
    "ATTR_BONE_DISTANCE_AFTER",
    "ATTR_BONE_RATIO",
    "ATTR_VERTEX_THICKNESS_RATIO",
    "ATTR_QUALITY_IOU",
    "ATTR_QUALITY_JOINT_RESIDUAL",
    "ATTR_QUALITY_DISTORTION",
    "ATTR_QUALITY_STRETCH",
    "ATTR_QUALITY_FORCED",
    "ATTR_WEIGHTS_SOURCE",
    "ATTR_FIT_SHAPE",
    "SHAPE_INFLATED",
    "SHAPE_FLAT",
    "ATTR_BINDING_BUILTIN_TEMPLATE",
    "ATTR_BINDING_OUTPUT",
    "ATTR_BINDING_HEAT",
    "ATTR_BINDING_INFLUENCES",
    "ATTR_BINDING_SMOOTH",
    "ATTR_BINDING_BLEND_DRIVERS",
    "ATTR_BINDING_BLEND_FRACTIONS",
    "ATTR_BINDING_BLEND_SMOOTH",
    "ATTR_GIVEN_JOINT_NAMES",
    "ATTR_GIVEN_JOINT_POINTS",
    "ATTR_FIT_TEMPLATE_JOINT_INDICES",
    "ATTR_FIT_TEMPLATE_JOINT_WEIGHTS",
    "sanitize_name",
    "unsanitize_name",
    "sanitize_names",
    "unique_name",
    "USD_SUFFIXES",
]

#: The file suffixes OpenUSD reads and writes (text, crate, either, package).
USD_SUFFIXES = (".usda", ".usdc", ".usd", ".usdz")

# Prim layout (see docs/DESIGN.md, "USD layout"): one root, the default prim, so a shot that
# references the file gets the character with its picture camera, plate and fit record.
CHARACTER_PATH = "/Character"
SKELETON_NAME = "Skeleton"
ANIMATION_NAME = "Motion"
BODY_NAME = "Body"
LOOKS_NAME = "Looks"
PICTURE_PATH = CHARACTER_PATH + "/Picture"
FIT_PATH = CHARACTER_PATH + "/Fit"
#: Where stages written before the one-root layout keep them (read, never written).
LEGACY_PICTURE_PATH = "/Picture"
LEGACY_FIT_PATH = "/Fit"

# Custom attributes outside the applied schema.
ATTR_ORIGINAL_JOINT_NAMES = "usdanim:originalJointNames"
#: On a Skeleton with blend joints (usdanim.motion.blend), one value per joint: the
#: original name of the joint a blend joint follows ("" for an ordinary joint), and the
#: share of its driver's turn it takes (0 for an ordinary joint).
ATTR_BLEND_DRIVERS = "usdanim:blend:drivers"
ATTR_BLEND_FRACTIONS = "usdanim:blend:fractions"
#: On a Skeleton made by bvh2usd: each joint's Euler channel order in the source BVH
#: ("ZXY"; "" for a joint without rotation channels), so usd2bvh writes it back alike.
ATTR_BVH_ROTATION_ORDERS = "usdanim:bvh:rotationOrders"
# On a template's Skeleton (usd/template_io, usd/template_read): what UsdSkel has no slot for.
#: The far end of the bones that have one (world, stage units), one per joint index in
#: ATTR_BONE_TAIL_JOINTS (the Skeleton's joint order); older files: one per joint, NaN
#: where none (unreadable by some parsers, so no longer written).
ATTR_BONE_TAILS = "usdanim:boneTails"
ATTR_BONE_TAIL_JOINTS = "usdanim:boneTailJoints"
#: How an imported template was converted (units, axes), and the file it came from.
ATTR_TEMPLATE_CONVERSION = "usdanim:importConversion"
ATTR_TEMPLATE_SOURCE = "usdanim:templateSource"

# The applied API schemas (schemas/schema.usda) and their properties.
PICTURE_API = "UsdanimPictureAPI"
FIT_API = "UsdanimFitAPI"
PICTURE_CAMERA_NAME = "Camera"  # <PICTURE_PATH>/Camera
PLATE_NAME = "Plate"  # <PICTURE_PATH>/Plate, the card showing the inpainted background
SHOT_CAMERA_NAME = "ShotCamera"  # <PICTURE_PATH>/ShotCamera, framing the whole take (animate)
SHOT_PLATE_NAME = "ShotPlate"  # <PICTURE_PATH>/ShotPlate, the plate extended (mirrored) to the shot
CONTOURS_NAME = "Contours"  # <FIT_PATH>/Contours/<part>: BasisCurves drawing the contour loops
ATTR_PICTURE_SOURCE = "usdanim:picture:source"
ATTR_PICTURE_MASK = "usdanim:picture:mask"
ATTR_PICTURE_PLATE = "usdanim:picture:plate"
ATTR_PICTURE_SIZE = "usdanim:picture:size"
ATTR_PICTURE_WORKING_SIZE = "usdanim:picture:workingSize"
ATTR_PICTURE_WORKING_SCALE = "usdanim:picture:workingScale"
ATTR_PICTURE_KIND = "usdanim:picture:kind"
ATTR_PICTURE_CUTOUT_METHOD = "usdanim:picture:cutoutMethod"
ATTR_PICTURE_RECT = "usdanim:picture:rect"
REL_CAMERA = "usdanim:camera"
ATTR_CAMERA_METERS_PER_PIXEL = "usdanim:camera:metersPerPixel"
ATTR_CAMERA_CENTER = "usdanim:camera:center"
ATTR_CAMERA_PLANE_Z = "usdanim:camera:planeZ"
ATTR_CAMERA_DISTANCE = "usdanim:camera:distance"
ATTR_CONTOUR_POINTS = "usdanim:contour:points"
ATTR_CONTOUR_COUNTS = "usdanim:contour:counts"
ATTR_CONTOUR_PARTS = "usdanim:contour:parts"
ATTR_FIT_TEMPLATE = "usdanim:fit:template"
REL_FIT_SKELETON = "usdanim:fit:skeleton"
REL_FIT_MESH = "usdanim:fit:mesh"
ATTR_FIT_PLACEMENT = "usdanim:fit:placement"
ATTR_FIT_TEMPLATE_REST = "usdanim:fit:templateRestTransforms"
ATTR_FIT_TEMPLATE_POINTS = "usdanim:fit:templatePoints"
ATTR_FIT_TEMPLATE_BIND = "usdanim:fit:templateBindTransforms"
SILHOUETTES_NAME = "Silhouettes"  # <FIT_PATH>/Silhouettes/<part>: silhouette guide curves
ANCHORS_NAME = "Anchors"  # <FIT_PATH>/Anchors: guide points at the correspondences on the contour
ATTR_SILHOUETTE_INDICES = "usdanim:fit:silhouette:indices"
ATTR_SILHOUETTE_COUNTS = "usdanim:fit:silhouette:counts"
ATTR_SILHOUETTE_PARTS = "usdanim:fit:silhouette:parts"
ATTR_SILHOUETTE_TARGETS = "usdanim:fit:silhouette:targets"
ATTR_ANCHOR_VERTICES = "usdanim:fit:anchors:vertices"
ATTR_ANCHOR_POINTS = "usdanim:fit:anchors:points"
ATTR_ANCHOR_NAMES = "usdanim:fit:anchors:names"
ATTR_ANCHOR_SOURCE = "usdanim:fit:anchors:source"
ATTR_JOINT_TRIANGLES = "usdanim:fit:joints:triangles"
ATTR_JOINT_BARYCENTRICS = "usdanim:fit:joints:barycentrics"
ATTR_BONE_NAMES = "usdanim:fit:bones:names"
ATTR_BONE_DISTANCE_BEFORE = "usdanim:fit:bones:distanceBefore"
ATTR_BONE_DISTANCE_AFTER = "usdanim:fit:bones:distanceAfter"
ATTR_BONE_RATIO = "usdanim:fit:bones:ratio"
ATTR_VERTEX_THICKNESS_RATIO = "usdanim:fit:vertices:thicknessRatio"
ATTR_QUALITY_IOU = "usdanim:fit:quality:iou"
ATTR_QUALITY_JOINT_RESIDUAL = "usdanim:fit:quality:jointResidual"
ATTR_QUALITY_DISTORTION = "usdanim:fit:quality:distortion"
ATTR_QUALITY_STRETCH = "usdanim:fit:quality:stretch"
ATTR_QUALITY_FORCED = "usdanim:fit:quality:refusal"
ATTR_WEIGHTS_SOURCE = "usdanim:fit:weights"
ATTR_FIT_SHAPE = "usdanim:fit:shape"
SHAPE_INFLATED = "inflated"
SHAPE_FLAT = "flat"
ATTR_BINDING_BUILTIN_TEMPLATE = "usdanim:fit:binding:builtinTemplate"
ATTR_BINDING_OUTPUT = "usdanim:fit:binding:output"
ATTR_BINDING_HEAT = "usdanim:fit:binding:heat"
ATTR_BINDING_INFLUENCES = "usdanim:fit:binding:influences"
ATTR_BINDING_SMOOTH = "usdanim:fit:binding:smooth"
ATTR_BINDING_BLEND_DRIVERS = "usdanim:fit:binding:blendDrivers"
ATTR_BINDING_BLEND_FRACTIONS = "usdanim:fit:binding:blendFractions"
ATTR_BINDING_BLEND_SMOOTH = "usdanim:fit:binding:blendSmooth"
ATTR_GIVEN_JOINT_NAMES = "usdanim:fit:givenJoints:names"
ATTR_GIVEN_JOINT_POINTS = "usdanim:fit:givenJoints:points"
ATTR_FIT_TEMPLATE_JOINT_INDICES = "usdanim:fit:templateJointIndices"
ATTR_FIT_TEMPLATE_JOINT_WEIGHTS = "usdanim:fit:templateJointWeights"

_VALID = re.compile(r"[A-Za-z0-9_]")
_ESCAPE = re.compile(r"_x([0-9a-f]+)_")


def sanitize_name(name: str) -> str:
    """Return a valid USD identifier that :func:`unsanitize_name` maps back to ``name``.

    Raises ValueError for an empty name.
    """
    if not name:
        raise ValueError("an empty name cannot be a USD prim name")
    out = []
    for i, ch in enumerate(name):
        literal_escape = ch == "_" and name[i + 1 : i + 2] == "x"
        leading_digit = i == 0 and ch.isdigit()
        if literal_escape or leading_digit or not _VALID.fullmatch(ch):
            out.append(f"_x{ord(ch):x}_")
        else:
            out.append(ch)
    return "".join(out)


def unsanitize_name(token: str) -> str:
    """Invert :func:`sanitize_name`."""
    return _ESCAPE.sub(lambda m: chr(int(m.group(1), 16)), token)


def unique_name(base: str, taken: set[str], sep: str = "_") -> str:
    """``base``, else the first of ``base{sep}2``, ``base{sep}3`` … not in ``taken``;
    the name returned is added to ``taken``."""
    name, k = base, 1
    while name in taken:
        k += 1
        name = f"{base}{sep}{k}"
    taken.add(name)
    return name


def sanitize_names(names: Sequence[str]) -> list[str]:
    """Sanitise a list of sibling names; later duplicates get ``__2``, ``__3`` … suffixes."""
    taken: set[str] = set()
    return [unique_name(sanitize_name(name), taken, "__") for name in names]
