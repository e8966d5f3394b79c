"""Stage creation, opening and atomic saving (``.usda``, ``.usdc``, ``.usdz``).

Every stage we create has upAxis, metersPerUnit, defaultPrim and (for
animated stages) timeCodesPerSecond, framesPerSecond and start/end time codes
authored. Saving goes through a temporary file in the target folder that is
renamed into place, so a failure leaves no partial output.
"""

from __future__ import annotations

import logging
import os
import re
from pathlib import Path

from pxr import Sdf, Tf, Usd, UsdGeom, UsdUtils

from usdanim import fileio
from usdanim.errors import InputError, OutputError, os_reason
from usdanim.fileio import atomic_output, check_readable, scratch_folder
from usdanim.names import USD_SUFFIXES
from usdanim.usd import schema

__all__ = [
    "USD_SUFFIXES",
    "new_stage",
    "open_stage",
    "save_stage",
    "package_usdz",
    "check_usd_suffix",
]

log = logging.getLogger(__name__)
# The packager (usd-core 26.11) re-reads the layer it has just remapped and warns that
# its own "<n>/file" paths do not resolve, though the package holds them and they
# resolve inside it (measured): those warnings are noise, anything else is passed on.
_REMAPPED = re.compile(r"Failed to resolve reference @\d+/")
_NOT_ADDED = re.compile(r"Failed to add file '([^']+)'")


def check_usd_suffix(path: str | os.PathLike[str]) -> str:
    """Return the lower-case suffix of ``path`` or raise InputError if it is not USD."""
    suffix = Path(path).suffix.lower()
    if suffix not in USD_SUFFIXES:
        raise InputError(
            f"unsupported output format {suffix or '(none)'!r}; use one of "
            + ", ".join(USD_SUFFIXES),
            path=path,
        )
    return suffix


def new_stage(
    *,
    up_axis: str = "Y",
    meters_per_unit: float = 1.0,
    time_codes_per_second: float | None = None,
    start: float | None = None,
    end: float | None = None,
) -> Usd.Stage:
    """An in-memory stage with its metadata set (defaultPrim is set by the writer).

    Parameters
    ----------
    up_axis
        ``"Y"`` or ``"Z"``.
    meters_per_unit
        Metres per scene unit (1.0 for our metric stages).
    time_codes_per_second
        Also used as framesPerSecond; leave None for a stage without animation.
    start, end
        Start and end time codes, if the stage is animated.
    """
    schema.register()
    stage = Usd.Stage.CreateInMemory()
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y if up_axis.upper() == "Y" else UsdGeom.Tokens.z)
    UsdGeom.SetStageMetersPerUnit(stage, float(meters_per_unit))
    if time_codes_per_second is not None:
        stage.SetTimeCodesPerSecond(float(time_codes_per_second))
        stage.SetFramesPerSecond(float(time_codes_per_second))
    if start is not None:
        stage.SetStartTimeCode(float(start))
    if end is not None:
        stage.SetEndTimeCode(float(end))
    return stage


def open_stage(path: str | os.PathLike[str]) -> Usd.Stage:
    """Open a USD file for reading, with our plugin registered; InputError if it fails."""
    schema.register()
    p = check_readable(path, "USD file")
    try:
        stage = Usd.Stage.Open(str(p))
    except Exception as exc:  # pxr raises Tf.ErrorException with a multi-line text
        raise InputError(
            f"cannot open as USD: {usd_error_cause(exc)}; is it a complete .usda, .usdc or "
            ".usdz file?",
            path=p,
        ) from None
    if stage is None:
        raise InputError("cannot open as USD", path=p)
    return stage


_TF_ERROR = re.compile(
    r"Error in '[^']*' at line \d+ in file [^\n]*? : '(.*?)'\s*(?=\n\s*Error in |\Z)", re.S
)


def usd_error_cause(exc: BaseException) -> str:
    """The first (causing) message of an OpenUSD error, without its C++ location.

    ``Tf.ErrorException`` texts list every error as ``Error in 'function' at line N
    in file F : 'message'``, the cause first (a parser's ``file:line:column: ...``).
    """
    text = str(exc)
    m = _TF_ERROR.search(text)
    if m:
        return " ".join(m.group(1).split())
    return text.strip().splitlines()[-1].strip() if text.strip() else type(exc).__name__


def save_stage(stage: Usd.Stage, path: str | os.PathLike[str]) -> Path:
    """Write ``stage``'s root layer to ``path`` atomically; ``.usdz`` is packaged.

    For ``.usdz`` the root layer is exported as ``<stem>.usdc`` in a temporary
    folder, its relative asset paths are anchored (made absolute) at the
    output's folder, where the caller wrote the assets (or, while they are
    staged by this run's output transaction, at their staged copies), and
    ``UsdUtils.CreateNewUsdzPackage`` collects every one of them into the
    package. Relative paths that reach outside the folder (``../``) work too.
    A failed write (a full disk, a read-only folder ...) is an OutputError
    naming ``path``.
    """
    target = Path(path)
    suffix = check_usd_suffix(target)
    if suffix != ".usdz":
        with atomic_output(target) as tmp:
            export_layer(stage.GetRootLayer(), tmp, target)
        return target
    folder = target.parent if str(target.parent) else Path(".")
    with scratch_folder(target) as tmpdir:
        root = Path(tmpdir) / (target.stem + ".usdc")
        _export_anchored(stage.GetRootLayer(), root, folder, target)
        _package(root, target)
    return target


def _export_anchored(layer: Sdf.Layer, path: Path, folder: Path, target: Path) -> None:
    """Export ``layer`` to ``path`` with its relative asset paths anchored at ``folder``."""
    export_layer(layer, path, target)
    copy = Sdf.Layer.FindOrOpen(str(path))
    UsdUtils.ModifyAssetPaths(copy, lambda asset: _anchored(asset, folder))
    _checked(copy.Save, target)


def export_layer(layer: Sdf.Layer, path: Path, target: Path) -> None:
    """``layer.Export(path)``; OutputError naming ``target`` if OpenUSD fails or refuses."""
    _checked(lambda: layer.Export(str(path)), target)


def _checked(call, target: Path) -> None:
    """Run an OpenUSD write; its Tf errors and a False result become one OutputError."""
    diagnostics = UsdUtils.CoalescingDiagnosticDelegate()  # keeps Tf's text off stderr
    try:
        ok = call()
    except Tf.ErrorException as exc:
        raise OutputError(target, _write_reason(str(exc))) from None
    finally:
        texts = [d.commentary for d in diagnostics.TakeUncoalescedDiagnostics()]
        del diagnostics
    for text in texts:
        log.debug("OpenUSD: %s", text)
    if not ok:
        raise OutputError(target, _write_reason(" ".join(texts)) or "OpenUSD could not save it")


def _write_reason(text: str) -> str:
    return os_reason(text) or (usd_error_cause(Exception(text)) if text.strip() else "")


def _anchored(asset: str, folder: Path) -> str:
    """``asset`` made absolute at ``folder`` if it is a relative path to an existing file."""
    if not asset or os.path.isabs(asset) or ":" in asset or "[" in asset:
        return asset  # absolute, anonymous, a URI or a path inside a package: leave it
    candidate = fileio.resolve((folder / asset).resolve())
    return str(candidate) if candidate.is_file() else asset


def package_usdz(src: str | os.PathLike[str], dst: str | os.PathLike[str]) -> Path:
    """Package the USD file ``src`` and every asset it references as ``dst`` (.usdz), atomically.

    ``src`` may be an output of this run still staged by the output
    transaction: it is packaged from there, its relative assets anchored at
    the folder it is going to (at their staged copies when those are staged
    too). The packager's warnings about the paths it remaps itself are logged
    at debug level; any other diagnostic is logged as a warning.
    """
    target = Path(dst)
    staged = fileio.resolve(src)
    if staged == Path(src):
        return _package(Path(src), target)
    with scratch_folder(target) as tmpdir:
        root = Path(tmpdir) / Path(src).name
        folder = Path(src).parent if str(Path(src).parent) else Path(".")
        layer = Sdf.Layer.FindOrOpen(str(staged))
        _export_anchored(layer, root, folder, target)
        return _package(root, target)


def _package(src: Path, target: Path) -> Path:
    with atomic_output(target) as tmp:
        diagnostics = UsdUtils.CoalescingDiagnosticDelegate()  # holds them off stderr
        try:
            ok = UsdUtils.CreateNewUsdzPackage(Sdf.AssetPath(str(src)), str(tmp))
        except Tf.ErrorException as exc:
            del diagnostics
            raise OutputError(target, _write_reason(str(exc))) from None
        missing, texts = [], []
        for d in diagnostics.TakeUncoalescedDiagnostics():
            spurious = _REMAPPED.match(d.commentary)
            (log.debug if spurious else log.warning)("usdz packaging: %s", d.commentary)
            missing += _NOT_ADDED.findall(d.commentary)
            texts.append(d.commentary)
        del diagnostics
        reason = os_reason(" ".join(texts))
        if not ok and reason:
            raise OutputError(target, reason)
        if not ok:
            why = f": referenced files not found: {', '.join(missing)}" if missing else ""
            raise InputError(f"could not package usdz{why}", path=target)
    return target
