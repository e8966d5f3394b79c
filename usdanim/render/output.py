"""Writing rendered frames: PNG/EXR images, MP4, GIF and contact sheets, all atomic.

Frames arrive as the raster's linear, premultiplied RGBA float32 (H, W, 4).

- **PNG**: 8-bit sRGB with straight alpha (RGBA when the frame has any
  transparency, else RGB), through OpenImageIO.
- **EXR**: half-float linear RGBA, premultiplied (the EXR convention).
- **MP4**: H.264 (libx264, yuv420p, CRF 18, ``+faststart``, bit-exact flags so
  the same frames give the same bytes) through the ffmpeg that the
  ``imageio-ffmpeg`` wheel ships (OpenCV's wheels encode only MPEG-4 Part 2,
  which browsers and QuickTime do not play); 8-bit sRGB, any transparency
  flattened over the ``matte`` colour.
- **GIF**: OpenImageIO's GIF writer (one subimage per frame, looping, its own
  palette per frame), frames as for MP4.
- **Contact sheet**: a grid of frames on dark grey, each labelled with its
  time code, as one PNG.

Every writer goes to a temporary file beside the target and renames it into
place at the end (:func:`usdanim.fileio.atomic_output`); a folder of frames
is written into a temporary folder whose files are moved in at the end.
"""

from __future__ import annotations

import contextlib
import math
import os
import shutil
import tempfile
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from usdanim.errors import InputError, ProcessingError
from usdanim.fileio import atomic_output
from usdanim.render.color import linear_to_srgb8, unpremultiply

__all__ = [
    "IMAGE_SUFFIXES",
    "MOVIE_SUFFIXES",
    "to_srgb8",
    "write_frame",
    "MovieWriter",
    "FrameFolderWriter",
    "contact_sheet",
]

IMAGE_SUFFIXES = (".png", ".exr")
MOVIE_SUFFIXES = (".mp4", ".gif")
DEFAULT_MATTE = (0.45, 0.45, 0.45)  # linear grey behind transparent pixels in MP4/GIF


def to_srgb8(rgba: np.ndarray, *, matte: Sequence[float] | None = DEFAULT_MATTE) -> np.ndarray:
    """Premultiplied linear RGBA → uint8 sRGB.

    With ``matte`` (linear RGB), the frame is flattened over it and (H, W, 3)
    is returned; with None, (H, W, 4) with straight alpha.
    """
    rgba = np.asarray(rgba, dtype=np.float32)
    if matte is not None:
        a = rgba[..., 3:4]
        rgb = rgba[..., :3] + (1.0 - a) * np.asarray(matte, np.float32)
        return linear_to_srgb8(rgb)
    straight = unpremultiply(rgba)
    out = np.empty(rgba.shape[:2] + (4,), np.uint8)
    out[..., :3] = linear_to_srgb8(straight[..., :3])
    out[..., 3] = np.round(np.clip(straight[..., 3], 0, 1) * 255).astype(np.uint8)
    return out


def _write_oiio(path: Path, pixels: np.ndarray, fmt) -> None:
    import OpenImageIO as oiio  # noqa: N813 (the conventional name)

    h, w, c = pixels.shape
    spec = oiio.ImageSpec(w, h, c, fmt)
    spec.attribute("DateTime", "")  # no time stamp: the same frame gives the same bytes
    if c == 4:
        spec.channelnames = ("R", "G", "B", "A")
        spec.alpha_channel = 3
    out = oiio.ImageOutput.create(str(path))
    if out is None:
        raise ProcessingError(f"OpenImageIO cannot write {path.suffix} files: {oiio.geterror()}")
    try:
        if not out.open(str(path), spec) or not out.write_image(pixels):
            raise ProcessingError(f"cannot write {path}: {out.geterror()}")
    finally:
        out.close()


def write_frame(path: str | os.PathLike[str], rgba: np.ndarray) -> Path:
    """Write one frame as PNG (8-bit sRGB) or EXR (half, linear, premultiplied)."""
    import OpenImageIO as oiio  # noqa: N813 (the conventional name)

    target = Path(path)
    suffix = target.suffix.lower()
    if suffix not in IMAGE_SUFFIXES:
        raise InputError(f"frames are written as {' or '.join(IMAGE_SUFFIXES)}", path=target)
    rgba = np.asarray(rgba, dtype=np.float32)
    with atomic_output(target) as tmp:
        if suffix == ".exr":
            _write_oiio(tmp, np.ascontiguousarray(rgba), oiio.HALF)
        else:
            opaque = bool((rgba[..., 3] >= 1.0).all())
            pixels = to_srgb8(rgba, matte=(0, 0, 0)) if opaque else to_srgb8(rgba, matte=None)
            _write_oiio(tmp, np.ascontiguousarray(pixels), oiio.UINT8)
    return target


class MovieWriter:
    """Write frames one by one to an MP4 or GIF; use as a context manager.

    Parameters
    ----------
    path
        ``.mp4`` or ``.gif`` target (replaced only when every frame is written).
    fps
        Frames per second.
    matte
        Linear RGB behind transparent pixels.
    """

    def __init__(self, path: str | os.PathLike[str], fps: float, *, matte=DEFAULT_MATTE) -> None:
        self.path = Path(path)
        self.suffix = self.path.suffix.lower()
        if self.suffix not in MOVIE_SUFFIXES:
            raise InputError(f"movies are written as {' or '.join(MOVIE_SUFFIXES)}", path=path)
        if not (math.isfinite(fps) and fps > 0):
            raise InputError(f"frames per second must be > 0, got {fps}", path=path)
        self.fps = float(fps)
        self.matte = matte
        self.count = 0
        self._stack = contextlib.ExitStack()
        self._writer = None
        self._size: tuple[int, int] | None = None

    def __enter__(self) -> MovieWriter:
        self._tmp = self._stack.enter_context(atomic_output(self.path))
        return self

    def write(self, rgba: np.ndarray) -> None:
        """Append one premultiplied linear RGBA frame (all frames the same size)."""
        pixels = to_srgb8(rgba, matte=self.matte)
        h, w = pixels.shape[:2]
        if self._size is None:
            self._size = (w, h)
            self._open(w, h)
        elif self._size != (w, h):
            raise ValueError("every frame of a movie must have the same size")
        if self.suffix == ".mp4":
            self._writer.send(np.ascontiguousarray(pixels).tobytes())  # rgb24 rows
        else:
            self._write_gif_frame(pixels)
        self.count += 1

    def _open(self, w: int, h: int) -> None:
        if self.suffix == ".mp4":
            import imageio_ffmpeg

            if w % 2 or h % 2:
                raise InputError(
                    f"MP4 frames need an even width and height, got {w}x{h}; change --size",
                    path=self.path,
                )
            self._writer = imageio_ffmpeg.write_frames(
                str(self._tmp),
                (w, h),
                fps=self.fps,
                codec="libx264",
                pix_fmt_out="yuv420p",
                quality=None,
                macro_block_size=1,  # sizes are checked even above; never rescale
                output_params=[
                    "-crf",
                    "18",
                    "-preset",
                    "medium",
                    "-movflags",
                    "+faststart",
                    "-fflags",
                    "+bitexact",
                    "-flags:v",
                    "+bitexact",
                    "-map_metadata",
                    "-1",
                ],  # fmt: skip
                ffmpeg_log_level="error",
            )
            try:
                self._writer.send(None)  # starts ffmpeg
            except (OSError, RuntimeError) as e:
                raise ProcessingError(f"ffmpeg cannot write {self.path}: {e}") from e
        else:
            import OpenImageIO as oiio  # noqa: N813 (the conventional name)

            self._writer = oiio.ImageOutput.create(str(self._tmp))
            if self._writer is None or not self._writer.supports("appendsubimage"):
                raise ProcessingError("this OpenImageIO cannot write animated GIFs")

    def _write_gif_frame(self, pixels: np.ndarray) -> None:
        import OpenImageIO as oiio  # noqa: N813 (the conventional name)

        h, w = pixels.shape[:2]
        spec = oiio.ImageSpec(w, h, 3, oiio.UINT8)
        spec.attribute("DateTime", "")
        num, den = _rational(self.fps)
        spec.attribute("FramesPerSecond", oiio.TypeDesc("rational"), (num, den))
        spec.attribute("gif:LoopCount", 0)  # loop forever
        mode = "Create" if self.count == 0 else "AppendSubimage"
        if not self._writer.open(str(self._tmp), spec, mode) or not self._writer.write_image(
            np.ascontiguousarray(pixels)
        ):
            raise ProcessingError(f"cannot write {self.path}: {self._writer.geterror()}")

    def __exit__(self, exc_type, exc, tb) -> None:
        error: BaseException | None = None
        try:
            if self._writer is not None:
                if self.suffix == ".mp4":
                    self._writer.close()  # waits for ffmpeg to finish the file
                else:
                    self._writer.close()
            if exc_type is None and self.count == 0:
                raise ValueError("no frames were written")
        except BaseException as e:  # closing failed: remove the temporary file, then raise
            error = e
        if error is not None:
            self._stack.__exit__(type(error), error, error.__traceback__)
            raise error
        self._stack.__exit__(exc_type, exc, tb)  # rename on success, remove on error


def _rational(fps: float) -> tuple[int, int]:
    for den in (1, 1001, 100, 1000):
        num = fps * den
        if abs(num - round(num)) < 1e-6:
            return int(round(num)), den
    return int(round(fps * 1000)), 1000


class FrameFolderWriter:
    """Write numbered frames into a folder: ``<folder>/<stem>.<frame:04d>.<png|exr>``.

    Frames go to a temporary folder beside the target and are moved in when
    the writer closes without error; on error nothing is left behind. The
    target folder is created if its parent exists.
    """

    def __init__(self, folder: str | os.PathLike[str], stem: str, suffix: str = ".png") -> None:
        self.folder = Path(folder)
        self.stem = stem
        self.suffix = suffix.lower()
        if self.suffix not in IMAGE_SUFFIXES:
            raise InputError(f"frames are written as {' or '.join(IMAGE_SUFFIXES)}")
        parent = self.folder.resolve().parent
        if not parent.is_dir():
            raise InputError("the output folder's parent does not exist", path=parent)
        if self.folder.exists() and not self.folder.is_dir():
            raise InputError("the output exists and is not a folder", path=self.folder)
        self.written: list[Path] = []

    def __enter__(self) -> FrameFolderWriter:
        self._tmp = Path(tempfile.mkdtemp(prefix=".frames.", dir=self.folder.resolve().parent))
        return self

    def name(self, frame: float) -> str:
        label = f"{int(round(frame)):04d}" if float(frame).is_integer() else f"{frame:09.3f}"
        return f"{self.stem}.{label}{self.suffix}"

    def write(self, frame: float, rgba: np.ndarray) -> Path:
        path = self._tmp / self.name(frame)
        write_frame(path, rgba)
        self.written.append(self.folder / path.name)
        return path

    def __exit__(self, exc_type, exc, tb) -> None:
        try:
            if exc_type is None:
                self.folder.mkdir(exist_ok=True)
                for f in sorted(self._tmp.iterdir()):
                    os.replace(f, self.folder / f.name)
        finally:
            shutil.rmtree(self._tmp, ignore_errors=True)


def contact_sheet(
    path: str | os.PathLike[str],
    frames: Sequence[np.ndarray],
    labels: Sequence[str],
    *,
    max_width: int = 2048,
    matte=DEFAULT_MATTE,
) -> tuple[int, int]:
    """Write a PNG grid of frames (premultiplied linear RGBA), labelled; return its size.

    The grid has ``ceil(sqrt(N))`` columns; tiles keep the frames' size unless
    the sheet would be wider than ``max_width``, then they are scaled down.
    """
    import cv2
    import OpenImageIO as oiio  # noqa: N813 (the conventional name)

    if not frames:
        raise ValueError("a contact sheet needs at least one frame")
    h, w = frames[0].shape[:2]
    n = len(frames)
    cols = math.ceil(math.sqrt(n))
    rows = math.ceil(n / cols)
    gap = 4
    scale = min(1.0, (max_width - gap * (cols + 1)) / (cols * w))
    tw, th = max(1, int(w * scale)), max(1, int(h * scale))
    sheet = np.full((rows * th + gap * (rows + 1), cols * tw + gap * (cols + 1), 3), 40, np.uint8)
    for i, (frame, label) in enumerate(zip(frames, labels, strict=True)):
        tile = to_srgb8(frame, matte=matte)
        if (tw, th) != (w, h):
            tile = cv2.resize(tile, (tw, th), interpolation=cv2.INTER_AREA)
        r, c = divmod(i, cols)
        y0, x0 = gap + r * (th + gap), gap + c * (tw + gap)
        tile = np.ascontiguousarray(tile)
        font = max(0.35, th / 400)
        cv2.putText(tile, label, (4, th - 6), cv2.FONT_HERSHEY_SIMPLEX, font, (0, 0, 0), 3)
        cv2.putText(tile, label, (4, th - 6), cv2.FONT_HERSHEY_SIMPLEX, font, (255, 255, 255), 1)
        sheet[y0 : y0 + th, x0 : x0 + tw] = tile
    target = Path(path)
    if target.suffix.lower() != ".png":
        raise InputError("a contact sheet is written as .png", path=target)
    with atomic_output(target) as tmp:
        _write_oiio(tmp, sheet, oiio.UINT8)
    return sheet.shape[1], sheet.shape[0]
