"""Writing rendered frames: PNG/EXR images, MP4, GIF and contact sheets, all atomic.

Frames arrive as the raster's linear, premultiplied RGBA float32 (H, W, 4).

- **PNG**: 8-bit sRGB with straight alpha (RGBA when the frame has any
  transparency, else RGB), through OpenImageIO.
- **EXR**: half-float linear RGBA, premultiplied (the EXR convention).
- **MP4**: H.264 (libx264, yuv420p, CRF 18, ``+faststart``, bit-exact flags so
  the same frames give the same bytes) through the ffmpeg that the
  ``imageio-ffmpeg`` wheel ships (OpenCV's wheels encode only MPEG-4 Part 2,
  which browsers and QuickTime do not play); 8-bit sRGB, any transparency
  flattened over the ``matte`` colour. 4:2:0 needs an even width and height:
  an odd-sized frame is padded by one column / row repeating its last one
  (:func:`pad_even`). ffmpeg's exit status and error output are checked.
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
import logging
import math
import os
import tempfile
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from usdanim.errors import InputError, ProcessingError
from usdanim.fileio import atomic_output, staged_folder
from usdanim.render.color import linear_to_srgb8, unpremultiply

if TYPE_CHECKING:
    import OpenImageIO as oiio  # noqa: N813 (the conventional name)

log = logging.getLogger(__name__)

__all__ = [
    "IMAGE_SUFFIXES",
    "MOVIE_SUFFIXES",
    "to_srgb8",
    "write_frame",
    "MovieWriter",
    "FrameFolderWriter",
    "contact_sheet",
    "sheet_indices",
    "write_frames",
    "pad_even",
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
        if (a == 1.0).all():  # opaque: adding 0 · matte changes no value
            return linear_to_srgb8(rgba[..., :3])
        rgb = rgba[..., :3] + (1.0 - a) * np.asarray(matte, np.float32)
        return linear_to_srgb8(rgb)
    straight = unpremultiply(rgba)
    out = np.empty(rgba.shape[:2] + (4,), np.uint8)
    out[..., :3] = linear_to_srgb8(straight[..., :3])
    out[..., 3] = np.round(np.clip(straight[..., 3], 0, 1) * 255).astype(np.uint8)
    return out


def _write_oiio(path: Path, pixels: np.ndarray, fmt, target: Path | None = None) -> None:
    """Write ``pixels`` to ``path``; an OutputError naming ``target`` (else ``path``) on failure."""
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
    ok = out.open(str(path), spec) and out.write_image(pixels)
    error = "" if ok else out.geterror()
    if not out.close() and ok:  # the last bytes are written at close (a full disk shows here)
        ok, error = False, out.geterror()
    if not ok:
        raise _oiio_error(target or path, error, path)
    verify_image(path, target or path)


def write_frame(
    path: str | os.PathLike[str], rgba: np.ndarray, *, target: Path | None = None
) -> Path:
    """Write one frame as PNG (8-bit sRGB) or EXR (half, linear, premultiplied).

    ``target`` is the file's final name, when ``path`` is a staged folder's file
    (errors name it); without it the frame goes through :func:`atomic_output`.
    """
    import OpenImageIO as oiio  # noqa: N813 (the conventional name)

    suffix = Path(path).suffix.lower()
    if suffix not in IMAGE_SUFFIXES:
        raise InputError(f"frames are written as {' or '.join(IMAGE_SUFFIXES)}", path=path)
    rgba = np.asarray(rgba, dtype=np.float32)
    staged = contextlib.nullcontext(Path(path)) if target is not None else atomic_output(path)
    target = target or Path(path)
    with staged as tmp:
        if suffix == ".exr":
            _write_oiio(tmp, np.ascontiguousarray(rgba), oiio.HALF, target)
        else:
            opaque = bool((rgba[..., 3] >= 1.0).all())
            pixels = to_srgb8(rgba, matte=(0, 0, 0)) if opaque else to_srgb8(rgba, matte=None)
            _write_oiio(tmp, np.ascontiguousarray(pixels), oiio.UINT8, target)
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
        self._ffmpeg: _Ffmpeg | None = None  # the .mp4 encoder
        self._gif: oiio.ImageOutput | None = None  # the .gif writer
        self._size: tuple[int, int] | None = None
        self._last: tuple[np.ndarray, np.ndarray] | None = None  # previous frame, its pixels

    def __enter__(self) -> MovieWriter:
        self._tmp = self._stack.enter_context(atomic_output(self.path))
        return self

    def write(self, rgba: np.ndarray) -> None:
        """Append one premultiplied linear RGBA frame (all frames the same size)."""
        pixels = self._encode(np.asarray(rgba, dtype=np.float32))
        h, w = pixels.shape[:2]
        if self._size is None:
            self._size = (w, h)
            self._open(w, h)
        elif self._size != (w, h):
            raise ValueError("every frame of a movie must have the same size")
        if self._ffmpeg is not None:
            self._ffmpeg.write(pad_even(pixels))
        else:
            self._write_gif_frame(pixels)
        self.count += 1

    def _encode(self, rgba: np.ndarray) -> np.ndarray:
        """:func:`to_srgb8` of the frame; only the rows and columns that differ from the
        previous frame are converted again (a character moving over a still plate)."""
        prev = self._last
        if prev is None or prev[0].shape != rgba.shape:
            pixels = to_srgb8(rgba, matte=self.matte)
        else:
            changed = rgba != prev[0]
            rows = np.flatnonzero(changed.any(axis=(1, 2)))
            pixels = prev[1].copy()
            if len(rows):
                cols = np.flatnonzero(changed[rows[0] : rows[-1] + 1].any(axis=(0, 2)))
                box = (slice(rows[0], rows[-1] + 1), slice(cols[0], cols[-1] + 1))
                pixels[box] = to_srgb8(rgba[box], matte=self.matte)
        self._last = (rgba.copy(), pixels)
        return pixels

    def _open(self, w: int, h: int) -> None:
        if self.suffix == ".mp4":
            self._ffmpeg = _Ffmpeg(self._tmp, self.path, w + w % 2, h + h % 2, self.fps)
        else:
            import OpenImageIO as oiio  # noqa: N813 (the conventional name)

            self._gif = oiio.ImageOutput.create(str(self._tmp))
            if self._gif is None or not self._gif.supports("appendsubimage"):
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
        out = self._gif
        assert out is not None  # _open made it before the first frame
        if not out.open(str(self._tmp), spec, mode) or not out.write_image(
            np.ascontiguousarray(pixels)
        ):
            raise _oiio_error(self.path, out.geterror(), self._tmp)

    def __exit__(self, exc_type, exc, tb) -> None:
        error: BaseException | None = None
        try:
            if self._ffmpeg is not None:
                self._ffmpeg.close(abort=exc_type is not None)  # checks ffmpeg's status
            elif self._gif is not None:
                if not self._gif.close() and exc_type is None:
                    raise _oiio_error(self.path, self._gif.geterror(), self._tmp)
                elif exc_type is None:
                    verify_image(self._tmp, self.path, self.count)
            if exc_type is None and self.count == 0:
                raise ValueError("no frames were written")
        except BaseException as e:  # closing failed: remove the temporary file, then raise
            error = e
        if error is not None and exc_type is None:
            self._stack.__exit__(type(error), error, error.__traceback__)
            raise error
        self._stack.__exit__(exc_type, exc, tb)  # keep on success, drop on error


def pad_even(pixels: np.ndarray) -> np.ndarray:
    """(H, W, C) grown to even H and W by repeating the last row / column (H.264's 4:2:0
    needs even sizes); even sizes come back unchanged."""
    h, w = pixels.shape[:2]
    if h % 2 == 0 and w % 2 == 0:
        return np.ascontiguousarray(pixels)
    return np.pad(pixels, ((0, h % 2), (0, w % 2), (0, 0)), mode="edge")


class _Ffmpeg:
    """The ``imageio-ffmpeg`` wheel's ffmpeg encoding rgb24 frames from a pipe to H.264.

    Its stderr goes to a file that is read at close: a non-zero exit status or
    an error text (a full disk: "Error writing trailer") is an OutputError.
    """

    def __init__(self, tmp: Path, target: Path, w: int, h: int, fps: float) -> None:
        import subprocess
        from fractions import Fraction

        import imageio_ffmpeg

        self.target = target
        rate = str(Fraction(fps).limit_denominator())
        cmd = [
            imageio_ffmpeg.get_ffmpeg_exe(), "-y", "-f", "rawvideo", "-vcodec", "rawvideo",
            "-s", f"{w}x{h}", "-pix_fmt", "rgb24", "-r", rate, "-i", "-",
            "-vcodec", "libx264", "-pix_fmt", "yuv420p", "-v", "error",
            "-crf", "18", "-preset", "medium", "-movflags", "+faststart",
            "-fflags", "+bitexact", "-flags:v", "+bitexact", "-map_metadata", "-1",
            str(tmp),
        ]  # fmt: skip
        self._log = tempfile.TemporaryFile()  # noqa: SIM115 (closed in close())
        self._proc: subprocess.Popen[bytes] | None
        try:
            self._proc = subprocess.Popen(
                cmd, stdin=subprocess.PIPE, stdout=subprocess.DEVNULL, stderr=self._log
            )
        except OSError as exc:
            self._log.close()
            raise ProcessingError(f"cannot start ffmpeg to write {target}: {exc}") from None

    def write(self, pixels: np.ndarray) -> None:
        assert self._proc is not None and self._proc.stdin is not None  # open, stdin a pipe
        try:
            self._proc.stdin.write(pixels.tobytes())
        except (BrokenPipeError, OSError):
            self.close()  # ffmpeg stopped: its status and stderr say why
            raise ProcessingError(f"ffmpeg stopped while writing {self.target}") from None

    def close(self, abort: bool = False) -> None:
        if self._proc is None:
            return
        proc, self._proc = self._proc, None
        assert proc.stdin is not None  # stdin is a pipe
        try:
            if abort:
                proc.kill()
            with contextlib.suppress(OSError):
                proc.stdin.close()
            status = proc.wait()
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
            self._log.seek(0)
            text = self._log.read().decode("utf-8", "replace")
            self._log.close()
        if abort:
            return
        lines = [line.strip() for line in text.splitlines() if line.strip()]
        for line in lines:
            log.debug("ffmpeg: %s", line)
        if status != 0 or lines:
            from usdanim.errors import OutputError, os_reason

            reason = os_reason(text) or (
                f"ffmpeg failed (exit status {status}): {lines[-1] if lines else 'no message'}"
            )
            raise OutputError(self.target, reason)


def verify_image(path: Path, target: Path, subimages: int = 1) -> None:
    """Read a just-written image back; OutputError naming ``target`` if it is incomplete.

    Some of OpenImageIO's writers (PNG, GIF) report success when the disk
    filled up under them (their buffered writes' errors are lost at close),
    so the file itself is checked: every subimage must decode.
    """
    import OpenImageIO as oiio  # noqa: N813 (the conventional name)

    from usdanim.errors import OutputError

    inp = oiio.ImageInput.open(str(path))
    ok = inp is not None
    if inp is not None:
        for i in range(subimages):
            if not inp.seek_subimage(i, 0) or inp.read_image() is None:
                ok = False
                break
        error = inp.geterror()
        inp.close()
    else:
        error = oiio.geterror()
    if not ok:
        raise OutputError(target, _incomplete_reason(path, error))


def _incomplete_reason(path: Path, error: str) -> str:
    first = error.strip().splitlines()[0] if error.strip() else "unreadable"
    return write_failure_reason(path, f"the written file is incomplete ({first})")


def write_failure_reason(path: Path, text: str) -> str:
    """Why a writer that does not say so failed: a full disk if ``path``'s file system has
    (almost) no room left, else the writer's first line of ``text``."""
    from usdanim.errors import os_reason

    try:
        st = os.statvfs(Path(path).parent)
        if st.f_bavail * st.f_frsize < 65536:
            return os_reason(28) or "no space left on the device"
    except OSError:
        pass
    first = text.strip().splitlines()[0] if text.strip() else "the writer failed"
    return first


def _oiio_error(path: Path, text: str, written: Path | None = None):
    """An OpenImageIO write failure as an OutputError naming ``path`` (``written``: where
    the file was being written, whose file system is checked for room)."""
    from usdanim.errors import OutputError, os_reason

    return OutputError(path, os_reason(text) or write_failure_reason(written or path, text))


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
        self._stack = contextlib.ExitStack()
        self._tmp = self._stack.enter_context(staged_folder(self.folder))
        return self

    def name(self, frame: float) -> str:
        label = f"{int(round(frame)):04d}" if float(frame).is_integer() else f"{frame:09.3f}"
        return f"{self.stem}.{label}{self.suffix}"

    def write(self, frame: float, rgba: np.ndarray) -> Path:
        path = self._tmp / self.name(frame)
        write_frame(path, rgba, target=self.folder / path.name)
        self.written.append(self.folder / path.name)
        return path

    def __exit__(self, exc_type, exc, tb) -> None:
        self._stack.__exit__(exc_type, exc, tb)  # the files go in with the transaction


def _labelled(tile: np.ndarray, label: str) -> np.ndarray:
    """(h, w, 3) uint8 ``tile`` with ``label`` in white, outlined in black, bottom left.

    One text mask, the outline its dilation: text drawn twice at two thicknesses does
    not line up (Hershey glyphs advance by the stroke thickness)."""
    import cv2

    th = tile.shape[0]
    text = np.zeros(tile.shape[:2], np.uint8)
    cv2.putText(text, label, (5, th - 7), cv2.FONT_HERSHEY_SIMPLEX, max(0.35, th / 400), 255, 1,
                cv2.LINE_AA)  # fmt: skip
    halo = cv2.dilate(text, np.ones((3, 3), np.uint8), iterations=2)
    out = tile.astype(np.float32) * (1 - halo[..., None] / 255.0)
    a = text[..., None] / 255.0
    return np.round(out * (1 - a) + 255 * a).astype(np.uint8)


def write_frames(
    target: str | os.PathLike[str],
    kind: str,
    frames: Iterable[tuple[float, np.ndarray]],
    *,
    fps: float = 24.0,
    stem: str = "frame",
    frame_suffix: str = ".png",
) -> str:
    """Write ``(time code, premultiplied linear RGBA)`` frames to ``target`` as ``kind``:
    ``"movie"`` (an .mp4 or .gif at ``fps``, :class:`MovieWriter`), ``"folder"`` (one
    ``stem.<time>`` image each, :class:`FrameFolderWriter`), ``"sheet"``
    (:func:`contact_sheet`) or ``"image"`` (the first frame, :func:`write_frame`).
    Returns what was written, for a message."""
    if kind == "movie":
        with MovieWriter(target, fps) as movie:
            for _, rgba in frames:
                movie.write(rgba)
        return f"{movie.count} frames at {fps:g} fps"
    if kind == "folder":
        with FrameFolderWriter(target, stem, frame_suffix) as folder:
            for t, rgba in frames:
                folder.write(t, rgba)
        return f"{len(folder.written)} frames ({folder.written[0].name} ...)"
    if kind == "sheet":
        pairs = list(frames)
        sw, sh = contact_sheet(target, [f for _, f in pairs], [f"{t:g}" for t, _ in pairs])
        return f"contact sheet of {len(pairs)} frames, {sw}x{sh}"
    if kind == "image":
        t, rgba = next(iter(frames))
        write_frame(target, rgba)
        return f"frame {t:g}"
    raise ValueError(f"kind must be movie, folder, sheet or image, got {kind!r}")


def sheet_indices(n: int, count: int) -> list[int]:
    """Up to ``count`` indices of ``n`` frames, evenly spread from the first to the last
    (all of them when ``count >= n``): the frames a contact sheet shows."""
    if count >= n:
        return list(range(n))
    return np.unique(np.round(np.linspace(0, n - 1, count)).astype(int)).tolist()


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
        sheet[y0 : y0 + th, x0 : x0 + tw] = _labelled(tile, label)
    target = Path(path)
    if target.suffix.lower() != ".png":
        raise InputError("a contact sheet is written as .png", path=target)
    with atomic_output(target) as tmp:
        _write_oiio(tmp, sheet, oiio.UINT8, target)
    return sheet.shape[1], sheet.shape[0]
