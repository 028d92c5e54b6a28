"""Frame writers (context managers): GIF through Pillow, MP4 (H.264, yuv420p) through imageio-ffmpeg.

Both take the renderer's RGBA buffers as they are. GIF frame delays are whole hundredths of a
second, so a frame rate that does not divide 100 cannot be held frame by frame: frame k is given
``round(100 (k + 1) / fps) - round(100 k / fps)`` cs, so the clip's total is ``round(100 n / fps)``
cs and no frame is off by more than half a hundredth (30 fps: 3, 3, 4, 3, 3, 4 ... cs, not 3 cs
each, which would play 10 % fast). Browsers play delays under 2 cs as 10 cs: hence MAX_FPS["gif"].

The GIF frames are quantized to one fixed palette as they come and kept zlib-compressed until
the file is written (Pillow writes a GIF in one call), so a long clip needs little memory. The MP4
frames stream straight into the bundled static ffmpeg (libx264, yuv420p, +faststart).

Either writes a :class:`walker_analysis.outputs.Temporary` beside the target (``.<name>.<random>.tmp``)
and moves it onto the target (``os.replace``) only once the file is complete: a failure, a full disk
or Ctrl-C removes the temporary and leaves an existing target as it was.
"""

from __future__ import annotations

import os
import zlib
from collections.abc import Iterator
from pathlib import Path
from types import TracebackType
from typing import Any

from walker_analysis.animate.errors import AnimateError
from walker_analysis.outputs import OutputError, Temporary, reason

SUFFIXES = (".gif", ".mp4")
MIN_FPS = 1.0
MAX_FPS = {".gif": 50.0, ".mp4": 60.0}


def gif_delays_cs(n: int, fps: float) -> list[int]:
    """Per-frame delays [1/100 s] of n frames at fps whose sum is round(100 n / fps)."""
    edges = [round(100.0 * k / fps) for k in range(n + 1)]
    return [max(1, edges[k + 1] - edges[k]) for k in range(n)]


def _palette() -> list[int]:
    """256 RGB entries: a 6x6x6 colour cube, 40 greys (antialiased black on white)."""
    levels = (0, 51, 102, 153, 204, 255)
    pal = [c for r in levels for g in levels for b in levels for c in (r, g, b)]
    for i in range(40):
        v = round(255 * i / 39)
        pal += [v, v, v]
    return pal


class FrameWriter:
    """Base: ``with writer: writer.write(rgba)`` for each frame; the file is complete on exit.

    The frames go to ``self.temporary`` (made here, so an unwritable target fails before the first
    frame is rendered), which close() moves onto the target once the subclass's _finish says it
    holds a whole file, and removes on every other way out (an error, Ctrl-C, ``failed``)."""

    def __init__(self, path: Path, width: int, height: int, fps: float) -> None:
        self.path, self.width, self.height, self.fps = Path(path), width, height, fps
        self.frames = 0
        try:
            self.temporary = Temporary(self.path)
        except OutputError as exc:
            raise AnimateError(str(exc)) from None

    def __enter__(self) -> FrameWriter:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close(failed=exc_type is not None)

    def write(self, rgba: memoryview | bytes) -> None:
        raise NotImplementedError

    def _finish(self, failed: bool) -> bool:
        """Complete the temporary (or stop at once when ``failed``); True if it holds a whole file."""
        raise NotImplementedError

    def close(self, failed: bool = False) -> None:
        """Move the finished file onto the target (the old target stays until then), or remove it."""
        try:
            if self._finish(failed):
                self.temporary.commit()
        except OutputError as exc:
            raise AnimateError(str(exc)) from None
        finally:
            self.temporary.discard()  # a no-op once committed; never the target

    def _check(self, rgba: memoryview | bytes) -> bytes:
        data = bytes(rgba)
        if len(data) != self.width * self.height * 4:
            raise AnimateError(
                f"{self.path}: frame {self.frames} has {len(data)} bytes, expected "
                f"{self.width}x{self.height} RGBA ({self.width * self.height * 4})"
            )
        return data


class GifWriter(FrameWriter):
    def __init__(self, path: Path, width: int, height: int, fps: float) -> None:
        from PIL import Image

        super().__init__(path, width, height, fps)
        self._image = Image
        self._pal = Image.new("P", (1, 1))
        self._pal.putpalette(_palette())
        self._frames: list[bytes] = []

    def write(self, rgba: memoryview | bytes) -> None:
        data = self._check(rgba)
        im = self._image.frombuffer("RGBA", (self.width, self.height), data, "raw", "RGBA", 0, 1)
        p = im.convert("RGB").quantize(palette=self._pal, dither=self._image.Dither.NONE)
        self._frames.append(zlib.compress(p.tobytes(), 1))
        self.frames += 1

    def _images(self) -> Iterator[Any]:
        for blob in self._frames[1:]:
            yield self._decode(blob)

    def _decode(self, blob: bytes) -> Any:
        im = self._image.frombytes("P", (self.width, self.height), zlib.decompress(blob))
        im.putpalette(_palette())
        return im

    def _finish(self, failed: bool) -> bool:
        if failed or not self._frames:
            self._frames = []
            return False
        durations = [10 * d for d in gif_delays_cs(len(self._frames), self.fps)]  # Pillow takes ms
        try:
            self._decode(self._frames[0]).save(
                self.temporary.path,
                format="GIF",
                save_all=True,
                append_images=self._images(),
                duration=durations,
                loop=0,
                optimize=False,
                disposal=1,
            )
        except OSError as exc:
            raise AnimateError(f"{self.path}: cannot write the GIF: {reason(exc)}") from None
        finally:
            self._frames = []
        return True


class Mp4Writer(FrameWriter):
    def __init__(self, path: Path, width: int, height: int, fps: float) -> None:
        import imageio_ffmpeg

        if width % 2 or height % 2:
            raise AnimateError(f"{path}: H.264 yuv420p needs an even frame size, got {width}x{height}")
        super().__init__(path, width, height, fps)
        try:
            self._gen = imageio_ffmpeg.write_frames(
                str(self.temporary.path),
                (width, height),
                pix_fmt_in="rgba",
                pix_fmt_out="yuv420p",
                fps=fps,
                codec="libx264",
                quality=None,
                macro_block_size=2,
                output_params=["-crf", "23", "-preset", "veryfast", "-movflags", "+faststart", "-f", "mp4"],
            )
            self._gen.send(None)
        except (OSError, RuntimeError) as exc:
            self.temporary.discard()
            raise AnimateError(f"{path}: cannot start ffmpeg: {exc}") from None
        except BaseException:
            self.temporary.discard()
            raise

    def write(self, rgba: memoryview | bytes) -> None:
        data = self._check(rgba)
        try:
            self._gen.send(data)
        except (OSError, RuntimeError, StopIteration) as exc:
            raise AnimateError(f"{self.path}: ffmpeg failed at frame {self.frames}: {exc}") from None
        self.frames += 1

    def _finish(self, failed: bool) -> bool:
        try:
            self._gen.close()
        except (OSError, RuntimeError) as exc:
            if not failed:
                raise AnimateError(f"{self.path}: ffmpeg failed to finish the file: {exc}") from None
        if failed:
            return False
        why = _mp4_incomplete(self.temporary.path)
        if why:
            raise AnimateError(f"{self.path}: ffmpeg did not finish the file ({why}); the old one is kept")
        return True


def _mp4_incomplete(path: Path) -> str:
    """'' when the file's top-level MP4 boxes span it exactly and include moov and mdat (ffmpeg
    finished it), else what is wrong (ffmpeg died, the disk filled up)."""
    try:
        size = os.path.getsize(path)
        seen: set[bytes] = set()
        with open(path, "rb") as f:
            pos = 0
            while pos < size:
                f.seek(pos)
                head = f.read(16)
                if len(head) < 8:
                    return f"a truncated box at byte {pos}"
                n, kind = int.from_bytes(head[:4], "big"), head[4:8]
                if n == 1 and len(head) == 16:
                    n = int.from_bytes(head[8:16], "big")
                elif n == 0:
                    n = size - pos
                if n < 8 or pos + n > size:
                    return f"the {kind.decode('latin-1')!r} box at byte {pos} is cut short"
                seen.add(kind)
                pos += n
    except OSError as exc:
        return reason(exc)
    missing = [k.decode() for k in (b"moov", b"mdat") if k not in seen]
    return f"no {' or '.join(missing)} box" if missing else ""


def open_writer(path: Path, width: int, height: int, fps: float) -> FrameWriter:
    """The writer for the path's suffix (.gif or .mp4). Raises AnimateError for another one."""
    suffix = Path(path).suffix.lower()
    if suffix == ".gif":
        return GifWriter(path, width, height, fps)
    if suffix == ".mp4":
        return Mp4Writer(path, width, height, fps)
    raise AnimateError(
        f"{path}: unknown suffix {suffix or '(none)'!r}: expected one of {', '.join(SUFFIXES)}"
    )
