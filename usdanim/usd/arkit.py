"""``.usdz`` packages that AR Quick Look / ARKit take (``--arkit``).

:func:`write_arkit_usdz` re-packages a stage of ours as Apple's rules want it
(OpenUSD's ARKit compliance rules, ``UsdUtils.ComplianceChecker(arkit=True)``):

- one flattened ``.usdc`` root layer (the selected ``motion`` variant only);
- only ARKit prim types: the guides (contour, silhouette and anchor curves and points)
  and the fitting record (``names.FIT_PATH``, no geometry; its picture and mask files
  would only weigh the package) are left out;
- textures as PNG or JPEG, at most :data:`MAX_TEXTURE_SIDE` pixels on their long side
  (others re-encoded as PNG, larger ones shrunk with OpenCV's area filter).
"""

from __future__ import annotations

import logging
import os
from collections.abc import Iterable
from pathlib import Path

import numpy as np
from pxr import Ar, Sdf, Usd, UsdGeom, UsdUtils

from usdanim import names
from usdanim.errors import InputError

__all__ = ["ARKIT_PRIM_TYPES", "MAX_TEXTURE_SIDE", "make_arkit_packages", "write_arkit_usdz"]

log = logging.getLogger(__name__)

#: Prim types OpenUSD's ARKit rules allow (ARKitPrimTypeChecker), the ones we write.
ARKIT_PRIM_TYPES = frozenset(
    {"", "Scope", "Xform", "Camera", "Shader", "Material", "Mesh", "GeomSubset", "Points",
     "SkelRoot", "Skeleton", "SkelAnimation", "BlendShape"}
)  # fmt: skip
#: Long side (pixels) textures are kept to: AR Quick Look's memory budget on phones.
MAX_TEXTURE_SIDE = 2048


def _texture_bytes(resolved: str) -> tuple[bytes, str]:
    """(bytes, extension) of a texture as PNG/JPEG within :data:`MAX_TEXTURE_SIDE`."""
    import cv2

    handle = Ar.GetResolver().OpenAsset(Ar.ResolvedPath(resolved))
    if handle is None:
        raise InputError("texture cannot be read", path=resolved)
    data = bytes(handle.GetBuffer())
    ext = (
        ".png"
        if data[:8] == b"\x89PNG\r\n\x1a\n"
        else ".jpg"
        if data[:3] == b"\xff\xd8\xff"
        else ""
    )
    pixels = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED)
    if pixels is None:
        raise InputError("texture is not an image OpenCV reads", path=resolved)
    long_side = max(pixels.shape[:2])
    if ext and long_side <= MAX_TEXTURE_SIDE:
        return data, ext
    if long_side > MAX_TEXTURE_SIDE:
        f = MAX_TEXTURE_SIDE / long_side
        size = (max(1, round(pixels.shape[1] * f)), max(1, round(pixels.shape[0] * f)))
        pixels = cv2.resize(pixels, size, interpolation=cv2.INTER_AREA)
    ext = ext or ".png"
    ok, encoded = cv2.imencode(ext, pixels)
    if not ok:
        raise InputError("texture cannot be re-encoded", path=resolved)
    return bytes(encoded), ext


def write_arkit_usdz(source: str | os.PathLike[str], target: str | os.PathLike[str]) -> Path:
    """Package the stage ``source`` as an ARKit ``.usdz`` at ``target`` (atomically).

    ``target`` may be ``source`` itself (a ``.usdz`` re-packaged in place). ``source``
    may be an output of this run still staged by the output transaction
    (:mod:`usdanim.fileio`): it is read from there, and ``target`` goes into place
    with the transaction.
    """
    from usdanim.fileio import resolve, scratch_folder
    from usdanim.usd.stage import open_stage, package_usdz

    out = Path(target)
    if out.suffix.lower() != ".usdz":
        raise InputError("an ARKit package must be a .usdz", path=out)
    stage = open_stage(resolve(source))
    flat = Usd.Stage.Open(stage.Flatten())
    dropped = []
    for prim in list(flat.Traverse(Usd.PrimAllPrimsPredicate)):
        if not prim.IsValid():
            continue
        guide = prim.IsA(UsdGeom.Imageable) and (
            UsdGeom.Imageable(prim).GetPurposeAttr().Get() == UsdGeom.Tokens.guide
        )
        record = prim.GetPath() in (Sdf.Path(names.FIT_PATH), Sdf.Path(names.LEGACY_FIT_PATH))
        if guide or record or prim.GetTypeName() not in ARKIT_PRIM_TYPES:
            dropped.append(str(prim.GetPath()))
            flat.RemovePrim(prim.GetPath())
    if dropped:
        log.info("ARKit package: left out %s", ", ".join(dropped))
    with scratch_folder(out) as tmpdir:
        work = Path(tmpdir)
        written: dict[str, str] = {}
        for prim in flat.Traverse(Usd.PrimAllPrimsPredicate):
            for attr in prim.GetAttributes():
                if attr.GetTypeName() != Sdf.ValueTypeNames.Asset or not attr.HasAuthoredValue():
                    continue
                value = attr.Get()
                resolved = stage.GetPrimAtPath(prim.GetPath()).GetAttribute(attr.GetName()).Get()
                where = resolved.resolvedPath if resolved is not None else ""
                if not value or not value.path:
                    continue
                if not where:
                    raise InputError(f"{value.path} does not resolve", path=source)
                if where not in written:
                    data, ext = _texture_bytes(where)
                    name = f"texture{len(written)}{ext}"
                    (work / name).write_bytes(data)
                    written[where] = name
                attr.Set(Sdf.AssetPath(written[where]))
        root = work / f"{out.stem}.usdc"
        flat.GetRootLayer().Export(str(root))
        diagnostics = UsdUtils.CoalescingDiagnosticDelegate()
        # staged like any output (OpenUSD's zip writer replaces the file by a rename, so
        # re-packaging the staged source in place is safe)
        package_usdz(root, out)
        del diagnostics
    return out


def make_arkit_packages(paths: Iterable[str | os.PathLike[str]]) -> list[Path]:
    """Re-package, in place, every ``.usdz`` among ``paths`` (a command's outputs) as an
    ARKit package (:func:`write_arkit_usdz`); the other files are left alone.

    What each command's ``--arkit`` calls; returns the packages re-made.
    """
    done = []
    for path in paths:
        p = Path(path)
        if p.suffix.lower() == ".usdz":
            done.append(write_arkit_usdz(p, p))
    return done
