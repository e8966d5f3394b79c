"""Reading and writing pictures and masks with OpenImageIO.

Working space
-------------
Every picture is read into **sRGB-encoded (display-referred) float32 RGB in
[0, 1]**, shape (H, W, 3), rows top to bottom: the space in which drawings
and photos are made and looked at, and the one OpenCV's GrabCut and
inpainting expect (they are tuned for 8-bit display images).

- 8-bit and 16-bit integer files are normalised to [0, 1]; their values are
  taken as sRGB-encoded unless the file's ``oiio:ColorSpace`` says otherwise.
- Float files (EXR, float TIFF, HDR) are taken as linear Rec.709 unless their
  colour space says otherwise, converted to sRGB with OpenImageIO's colour
  management, and clipped to [0, 1] (values above 1 are display white).
- Grey is repeated into three channels; an alpha channel (grey+alpha, RGBA)
  is kept separately as (H, W) float32 in [0, 1].
- EXIF/TIFF orientation is applied (``ImageBufAlgo.reorient``), so row 0 is
  the top of the picture as a viewer sees it.
- Pictures larger than ``max_side`` pixels (default 2048) are resized (in
  linear light) to a *working resolution* whose longer side is ``max_side``;
  :attr:`Picture.scale` records working pixels per original pixel.
- A picture that would need more than :data:`MAX_PICTURE_BYTES` as float (from its
  header) is decoded in strips of scanlines, each area-averaged in linear light
  straight to the working resolution; above :data:`MAX_HUGE_PICTURE_BYTES` it is
  refused before decoding.

Writing goes through :func:`usdanim.fileio.atomic_output`: PNG as 8-bit,
EXR as half float; a failed write leaves nothing behind.
"""

from __future__ import annotations

import contextlib
import logging
import os
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from usdanim.color import linear_to_srgb, srgb_to_linear
from usdanim.errors import InputError, OutputError, os_reason
from usdanim.fileio import atomic_output, check_readable

__all__ = [
    "Picture",
    "DEFAULT_MAX_SIDE",
    "read_picture",
    "read_mask",
    "write_image",
    "linear_to_srgb",
    "srgb_to_linear",
]

log = logging.getLogger(__name__)

#: Longest side of the working resolution, pixels.
DEFAULT_MAX_SIDE = 2048
_SRGB = "srgb_rec709_scene"
_LINEAR = "lin_rec709_scene"


@dataclass(frozen=True)
class Picture:
    """A picture at its working resolution.

    Attributes
    ----------
    rgb
        (H, W, 3) float32, sRGB-encoded, in [0, 1]; read-only.
    alpha
        (H, W) float32 in [0, 1], or None when the file has no alpha channel. The
        colours are the file's own (unassociated, not premultiplied by alpha).
    path
        The file it was read from (None for pictures made in memory).
    original_size
        (width, height) of the file after orientation, before resizing (keyword-only).
    scale
        Working pixels per original pixel (1.0 unless the picture was resized).
    colorspace
        The colour space the file's values were interpreted in.
    """

    rgb: np.ndarray
    alpha: np.ndarray | None = None
    path: str | None = None
    original_size: tuple[int, int] = field(kw_only=True)
    scale: float = 1.0
    colorspace: str = _SRGB

    def __post_init__(self) -> None:
        rgb = np.asarray(self.rgb, dtype=np.float32)
        if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.shape[0] < 1 or rgb.shape[1] < 1:
            raise ValueError(f"rgb must have shape (H, W, 3), got {rgb.shape}")
        rgb = np.ascontiguousarray(rgb)
        rgb.flags.writeable = False
        object.__setattr__(self, "rgb", rgb)
        if self.alpha is not None:
            a = np.ascontiguousarray(self.alpha, dtype=np.float32)
            if a.shape != rgb.shape[:2]:
                raise ValueError(f"alpha must have shape {rgb.shape[:2]}, got {a.shape}")
            a.flags.writeable = False
            object.__setattr__(self, "alpha", a)
        if not self.scale > 0:
            raise ValueError("scale must be > 0")

    @property
    def width(self) -> int:
        return int(self.rgb.shape[1])

    @property
    def height(self) -> int:
        return int(self.rgb.shape[0])

    @property
    def size(self) -> tuple[int, int]:
        """(width, height) of the working picture, pixels."""
        return self.width, self.height

    def to_uint8(self) -> np.ndarray:
        """(H, W, 3) uint8 copy (sRGB), as OpenCV wants it (RGB order, not BGR)."""
        return np.round(self.rgb * 255.0).astype(np.uint8)


@contextlib.contextmanager
def _native_stderr_silenced() -> Iterator[None]:
    """Silence C libraries (libpng, libjpeg) that print to file descriptor 2 while
    OpenImageIO reads: their messages are collected through ``geterror`` instead."""
    try:
        saved = os.dup(2)
    except OSError:  # no fd 2 (embedded interpreters)
        yield
        return
    try:
        with open(os.devnull, "w") as devnull:
            os.dup2(devnull.fileno(), 2)
            yield
    finally:
        os.dup2(saved, 2)
        os.close(saved)


def _first_line(text: str) -> str:
    lines = [ln.strip() for ln in text.strip().splitlines() if ln.strip()]
    return lines[0] if lines else "unknown error"


def _read_buf(path: Path, what: str, checked: bool = False):
    """Read a whole file into an ImageBuf (float), oriented; InputError on any failure
    (``checked``: :func:`_check_header` has passed already)."""
    import OpenImageIO as oiio  # noqa: N813 (the conventional name)

    if not checked:
        _check_header(path, what)
    # Keep the file's own (unassociated) colour values under a partial alpha.
    config = oiio.ImageSpec()
    config.attribute("oiio:UnassociatedAlpha", 1)
    with _native_stderr_silenced():
        buf = oiio.ImageBuf(str(path), 0, 0, config)
        ok = buf.read(subimage=0, miplevel=0, force=True, convert=oiio.FLOAT)
        err = buf.geterror() if (not ok or buf.has_error) else ""
    if not ok or err:
        raise InputError(
            f"cannot read the {what} ({_first_line(err)}); is it a complete PNG, JPEG, TIFF "
            "or EXR file?",
            path=path,
        )
    spec = buf.spec()
    if spec.width < 1 or spec.height < 1 or spec.nchannels < 1:
        raise InputError(f"the {what} has no pixels", path=path)
    file_format = spec.get_string_attribute("oiio:SourceFileFormat", "")
    colorspace = _source_colorspace(buf.nativespec(), file_format)
    orientation = spec.get_int_attribute("Orientation", 1)
    if orientation != 1:
        buf = oiio.ImageBufAlgo.reorient(buf)
        if buf.has_error:
            raise InputError(f"cannot apply the {what}'s orientation", path=path)
    return buf, colorspace


#: The most pixel memory a picture may need as float32 (bytes) to be decoded whole: 1 GiB
#: is about 89 megapixels RGB. A larger picture read at a smaller working resolution
#: (``max_side``) is decoded in strips of scanlines instead (:func:`_read_in_strips`).
MAX_PICTURE_BYTES = 1 << 30
#: Above this (as float32 for the whole picture) even the strip read is refused: the
#: matte written at the picture file's size (``cutout --mask-out``) and the decode time
#: grow with the pixel count; 4 GiB is about 358 megapixels RGB (e.g. 19000 x 19000).
MAX_HUGE_PICTURE_BYTES = 4 << 30
#: Scanlines are decoded this many bytes (as float32) at a time by the strip read.
STRIP_BYTES = 64 << 20


def _too_big(path: Path, what: str, spec, need: int, limit: int) -> InputError:
    return InputError(
        f"the {what} is {spec.width}x{spec.height} pixels, which would need "
        f"{need / (1 << 30):.1f} GiB to decode (the limit is "
        f"{limit / (1 << 30):.0f} GiB); scale it down first, e.g. "
        f"oiiotool {path.name} --resize 25% -o smaller.png",
        path=path,
    )


def _check_header(path: Path, what: str, limit: int = MAX_PICTURE_BYTES) -> bool:
    """From the header, before decoding: InputError if the picture would need more than
    ``limit`` bytes of memory; and a JPEG whose data ends early (libjpeg only
    warns and fills the rest with grey) is refused as truncated. True when the picture
    needs more than :data:`MAX_PICTURE_BYTES` (and so must be read in strips)."""
    import OpenImageIO as oiio  # noqa: N813 (the conventional name)

    with _native_stderr_silenced():
        inp = oiio.ImageInput.open(str(path))
    if inp is None:
        return False  # the full read reports why
    try:
        spec = inp.spec()
        need = int(spec.width) * int(spec.height) * max(1, int(spec.nchannels)) * 4
        if need > limit:
            raise _too_big(path, what, spec, need, limit)
        if need > MAX_PICTURE_BYTES:
            return True  # the strip read checks the scanlines as it decodes them
        if inp.format_name() == "jpeg":
            with _native_stderr_silenced():
                pixels = inp.read_image(oiio.UINT8)
            err = inp.geterror()
            if pixels is None or "premature end" in err.lower() or "corrupt" in err.lower():
                raise InputError(
                    f"the {what} is truncated or corrupt ({_first_line(err)}); "
                    "give the complete JPEG file",
                    path=path,
                )
    finally:
        inp.close()
    return False


def _to_linear(rgb: np.ndarray, colorspace: str, path: Path, what: str) -> np.ndarray | None:
    """(H, W, 3) file colour values in linear Rec.709 (None: they are sRGB-encoded)."""
    import OpenImageIO as oiio  # noqa: N813 (the conventional name)

    if oiio.ColorConfig().equivalent(colorspace, _SRGB):
        return None
    if oiio.ColorConfig().equivalent(colorspace, _LINEAR):
        return np.maximum(rgb, 0.0)
    h, w = rgb.shape[:2]
    conv = oiio.ImageBuf(oiio.ImageSpec(w, h, 3, oiio.FLOAT))
    conv.set_pixels(oiio.ROI(), np.ascontiguousarray(rgb))
    conv = oiio.ImageBufAlgo.colorconvert(conv, colorspace, _LINEAR)
    if conv.has_error:
        raise InputError(
            f"unknown colour space {colorspace!r} in the {what}: " + _first_line(conv.geterror()),
            path=path,
        )
    return np.maximum(_float_pixels(conv, path, what), 0)


def _float_pixels(buf, path: Path, what: str) -> np.ndarray:
    """(H, W, C) float32 pixels of an OpenImageIO ImageBuf (which answers None, not an
    exception, when it cannot produce them)."""
    import OpenImageIO as oiio  # noqa: N813 (the conventional name)

    px = buf.get_pixels(oiio.FLOAT)
    if px is None:
        raise InputError(f"cannot read the {what} ({_first_line(buf.geterror())})", path=path)
    spec = buf.spec()
    return np.asarray(px, dtype=np.float32).reshape(spec.height, spec.width, spec.nchannels)


def _channels(spec) -> tuple[int, list[int]]:
    """(alpha channel or -1, up to three colour channels) of an image spec."""
    alpha_index = spec.alpha_channel
    if alpha_index < 0 and spec.nchannels in (2, 4):
        alpha_index = spec.nchannels - 1
    return alpha_index, [c for c in range(spec.nchannels) if c != alpha_index][:3]


def _rgb3(colour: np.ndarray) -> np.ndarray:
    """(H, W, 1-3) colour channels as (H, W, 3): grey (or an odd two-channel file) repeated."""
    if colour.shape[2] == 3:
        return colour
    return np.repeat(colour[..., :1], 3, axis=2)


def _area_rows(n_in: int, n_out: int, lo: int, hi: int) -> tuple[int, np.ndarray]:
    """Box-filter weights of input rows ``lo:hi`` onto the output rows they overlap.

    Returns (first output row, (k, hi - lo) weights); output row i averages the input
    interval [i * n_in / n_out, (i + 1) * n_in / n_out), as cv2.INTER_AREA does.
    """
    f = n_in / n_out
    first, last = int(lo // f), min(n_out - 1, int(np.ceil(hi / f)) - 1)
    starts = np.arange(first, last + 1)[:, None] * f
    rows = np.arange(lo, hi)[None, :]
    overlap = np.clip(np.minimum(rows + 1, starts + f) - np.maximum(rows, starts), 0.0, None)
    return first, overlap / f


def _read_in_strips(path: Path, what: str, max_side: int) -> Picture:
    """A picture too big to decode whole, read at the working resolution (longer side
    ``max_side``): scanlines are decoded :data:`STRIP_BYTES` at a time, each strip taken
    to linear light and area-averaged (cv2.INTER_AREA across, box weights down) into
    the result, so peak memory is one strip plus the working-resolution picture."""
    import cv2
    import OpenImageIO as oiio  # noqa: N813 (the conventional name)

    config = oiio.ImageSpec()
    config.attribute("oiio:UnassociatedAlpha", 1)
    with _native_stderr_silenced():
        inp = oiio.ImageInput.open(str(path), config)
    if inp is None:
        raise InputError(f"cannot read the {what} ({_first_line(oiio.geterror())})", path=path)
    try:
        spec = inp.spec()
        w, h, nch = spec.width, spec.height, spec.nchannels
        need = w * h * nch * 4
        if not max_side or max(w, h) <= max_side:
            raise _too_big(path, what, spec, need, MAX_PICTURE_BYTES)
        colorspace = _source_colorspace(spec, inp.format_name())
        orientation = spec.get_int_attribute("Orientation", 1)
        alpha_index, colour = _channels(spec)
        scale = max_side / max(w, h)
        new_w, new_h = max(1, round(w * scale)), max(1, round(h * scale))
        planes = 3 + (alpha_index >= 0)
        out = np.zeros((new_h, new_w * planes), np.float64)
        step = max(1, STRIP_BYTES // (w * nch * 4))
        # 8-bit sRGB (most huge pictures): decoded as bytes, to linear by a table
        lut = None
        if spec.format == oiio.UINT8 and oiio.ColorConfig().equivalent(colorspace, _SRGB):
            lut = srgb_to_linear(np.arange(256, dtype=np.float32) / 255).astype(np.float32)
        for y0 in range(0, h, step):
            y1 = min(h, y0 + step)
            fmt = oiio.UINT8 if lut is not None else oiio.FLOAT
            with _native_stderr_silenced():
                raw = inp.read_scanlines(0, 0, spec.y + y0, spec.y + y1, 0, 0, nch, fmt)
            err = inp.geterror()
            if raw is None or err:
                raise InputError(
                    f"cannot read the {what} ({_first_line(err)}); is it a complete file?",
                    path=path,
                )
            px: np.ndarray = np.asarray(raw).reshape(y1 - y0, w, nch)
            if lut is not None:
                lin = _rgb3(lut[px[..., colour]])
                px = px.astype(np.float32) / 255 if alpha_index >= 0 else px
            else:
                rgb = np.nan_to_num(_rgb3(px[..., colour]), nan=0.0, posinf=1.0, neginf=0.0)
                known = _to_linear(rgb, colorspace, path, what)
                lin = srgb_to_linear(np.clip(rgb, 0.0, 1.0)) if known is None else known
            parts = [lin] if alpha_index < 0 else [lin, px[..., alpha_index : alpha_index + 1]]
            strip: np.ndarray = np.ascontiguousarray(np.concatenate(parts, axis=2), np.float32)
            strip = cv2.resize(strip, (new_w, y1 - y0), interpolation=cv2.INTER_AREA)
            first, weights = _area_rows(h, new_h, y0, y1)
            out[first : first + len(weights)] += weights @ strip.reshape(y1 - y0, -1)
    finally:
        inp.close()
    small = out.reshape(new_h, new_w, planes).astype(np.float32)
    if orientation != 1:
        buf = oiio.ImageBuf(oiio.ImageSpec(new_w, new_h, planes, oiio.FLOAT))
        buf.set_pixels(oiio.ROI(), small)
        buf.specmod().attribute("Orientation", orientation)
        buf = oiio.ImageBufAlgo.reorient(buf)
        small = _float_pixels(buf, path, what)
        if orientation >= 5:
            w, h = h, w
    log.info("%s: %dx%d read in strips at the working resolution %dx%d", path, w, h,
             small.shape[1], small.shape[0])  # fmt: skip
    return Picture(
        rgb=linear_to_srgb(small[..., :3]),
        alpha=None if alpha_index < 0 else np.clip(small[..., 3], 0.0, 1.0),
        path=str(path),
        original_size=(w, h),
        scale=scale,
        colorspace=colorspace,
    )


def _source_colorspace(nativespec, file_format: str) -> str:
    """The declared colour space, else linear for float data and sRGB for integers."""
    declared = nativespec.get_string_attribute("oiio:ColorSpace", "")
    if declared:
        return declared
    if str(nativespec.format) in ("half", "float", "double") or file_format.lower() == "hdr":
        return _LINEAR
    return _SRGB


def read_picture(
    path: str | os.PathLike[str], *, max_side: int = DEFAULT_MAX_SIDE, what: str = "picture"
) -> Picture:
    """Read any picture OpenImageIO reads into the working space (see module notes).

    Parameters
    ----------
    path
        PNG, JPEG, TIFF, EXR, ... file.
    max_side
        Longest side of the working resolution in pixels; larger pictures are
        resized down (in linear light) and :attr:`Picture.scale` records the
        factor. ``0`` keeps the full resolution.

    Raises
    ------
    InputError
        The file is missing, unreadable, truncated or has no pixels, or too big:
        over :data:`MAX_HUGE_PICTURE_BYTES`, or over :data:`MAX_PICTURE_BYTES` with
        no smaller working resolution (``max_side`` 0 or not below its longer side).
    """
    import OpenImageIO as oiio  # noqa: N813 (the conventional name)

    p = check_readable(path, what)
    if _check_header(p, what, MAX_HUGE_PICTURE_BYTES if max_side else MAX_PICTURE_BYTES):
        return _read_in_strips(p, what, max_side)
    buf, colorspace = _read_buf(p, what, checked=True)
    spec = buf.spec()
    alpha_index, colour = _channels(spec)
    pixels = _float_pixels(buf, p, what)
    rgb = _rgb3(pixels[..., colour])
    alpha = np.clip(pixels[..., alpha_index], 0.0, 1.0) if alpha_index >= 0 else None
    if not np.all(np.isfinite(rgb)):
        rgb = np.nan_to_num(rgb, nan=0.0, posinf=1.0, neginf=0.0)
        log.warning("%s: non-finite pixel values replaced", p)

    # Into linear light (for the resize), then to the sRGB working space.
    linear = _to_linear(rgb, colorspace, p, what)

    width, height = spec.width, spec.height
    scale = 1.0
    if max_side and max(width, height) > max_side:
        scale = max_side / max(width, height)
        new_w, new_h = max(1, round(width * scale)), max(1, round(height * scale))
        lin = srgb_to_linear(rgb) if linear is None else linear
        planes = [lin] if alpha is None else [lin, alpha[..., None]]
        stacked = np.ascontiguousarray(np.concatenate(planes, axis=2))
        src = oiio.ImageBuf(oiio.ImageSpec(width, height, stacked.shape[2], oiio.FLOAT))
        src.set_pixels(oiio.ROI(), stacked)
        dst = oiio.ImageBufAlgo.resize(src, roi=oiio.ROI(0, new_w, 0, new_h, 0, 1, 0, 4))
        out = _float_pixels(dst, p, what)
        linear = out[..., :3]
        alpha = None if alpha is None else np.clip(out[..., 3], 0.0, 1.0)
        log.info(
            "%s: %dx%d resized to the working resolution %dx%d", p, width, height, new_w, new_h
        )
    rgb = np.clip(rgb, 0.0, 1.0) if linear is None else linear_to_srgb(linear)
    return Picture(
        rgb=rgb,
        alpha=alpha,
        path=str(p),
        original_size=(width, height),
        scale=scale,
        colorspace=colorspace,
    )


def read_mask(
    path: str | os.PathLike[str],
    size: tuple[int, int],
    *,
    original_size: tuple[int, int] | None = None,
    what: str = "mask",
    soft: bool = False,
) -> np.ndarray:
    """Read a mask image as (H, W) bool, True = character.

    The mask is its colour channels' mean (or, when those are constant, its
    alpha) thresholded at 0.5. It must be ``size`` = (width, height) pixels, or
    ``original_size`` when the picture was resized (the mask is then resized
    the same way). With ``soft`` the value is returned unthresholded, (H, W)
    float32 in [0, 1] (an antialiased matte keeps its sub-pixel edge).
    """
    import cv2

    p = check_readable(path, what)
    if original_size is not None and _check_header(p, what, MAX_HUGE_PICTURE_BYTES):
        # a mask of a huge picture: read in strips straight to the working size
        img = _read_in_strips(p, what, max(size))
        if tuple(img.original_size) != tuple(original_size) or tuple(img.size) != tuple(size):
            w, h = img.original_size
            raise InputError(
                f"the {what} is {w}x{h} pixels but the picture is "
                f"{original_size[0]}x{original_size[1]}; give a mask of the picture's size",
                path=p,
            )
    else:
        img = read_picture(p, max_side=0, what=what)
    w, h = img.size
    value = img.rgb.mean(axis=2)
    if img.alpha is not None and float(np.ptp(value)) == 0.0:
        value = img.alpha
    if (w, h) != tuple(size):
        if original_size is not None and (w, h) == tuple(original_size):
            value = cv2.resize(value, tuple(size), interpolation=cv2.INTER_AREA)
        else:
            raise InputError(
                f"the {what} is {w}x{h} pixels but the picture is {size[0]}x{size[1]}; "
                "give a mask of the picture's size",
                path=p,
            )
    if soft:
        return np.clip(np.asarray(value, dtype=np.float32), 0.0, 1.0)
    return np.asarray(value >= 0.5)


def write_image(path: str | os.PathLike[str], image: np.ndarray) -> Path:
    """Write an image atomically; the format follows the suffix.

    ``image`` is (H, W), (H, W, 1), (H, W, 3) or (H, W, 4): bool, uint8, or
    float in [0, 1] (sRGB-encoded for PNG/JPEG/TIFF; EXR stores the values as
    given, as half floats). PNG, JPEG and TIFF are written as 8-bit.
    """
    import OpenImageIO as oiio  # noqa: N813 (the conventional name)

    target = Path(path)
    arr = np.asarray(image)
    if arr.ndim == 2:
        arr = arr[..., None]
    if arr.ndim != 3 or arr.shape[2] not in (1, 3, 4):
        raise ValueError(f"image must be (H, W[, 1|3|4]), got {np.shape(image)}")
    suffix = target.suffix.lower()
    data: np.ndarray
    if suffix == ".exr":
        data = np.ascontiguousarray(arr, dtype=np.float32)
        fmt = oiio.HALF
    elif suffix in (".png", ".jpg", ".jpeg", ".tif", ".tiff"):
        if arr.dtype == bool:
            data = arr.astype(np.uint8) * 255
        elif arr.dtype == np.uint8:
            data = arr
        else:
            data = np.round(np.clip(arr.astype(np.float64), 0, 1) * 255).astype(np.uint8)
        data = np.ascontiguousarray(data)
        fmt = oiio.UINT8
    else:
        raise InputError(
            f"unsupported image format {suffix or '(none)'!r}; use .png, .exr, .jpg or .tif",
            path=target,
        )
    h, w, c = data.shape
    spec = oiio.ImageSpec(w, h, c, fmt)
    if suffix == ".exr":
        spec.attribute("compression", "zip")
    with atomic_output(target) as tmp:
        out = oiio.ImageOutput.create(str(tmp))
        if out is None:
            raise InputError(f"cannot write image: {_first_line(oiio.geterror())}", path=target)
        ok = out.open(str(tmp), spec) and out.write_image(data)
        err = out.geterror() if not ok else ""
        if not out.close() and ok:  # the last bytes go out at close: a full disk shows here
            ok, err = False, out.geterror()
        if not ok:
            from usdanim.render.output import write_failure_reason

            raise OutputError(target, os_reason(err) or write_failure_reason(tmp, err))
        from usdanim.render.output import verify_image

        verify_image(tmp, target)  # a full disk can pass unnoticed by the writer
    return target
