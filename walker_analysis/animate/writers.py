"""Frame writers (context managers): GIF through Pillow, MP4 (H.264, yuv420p) through imageio-ffmpeg.

Both take the renderer's RGBA buffers as they are. GIF frame delays are whole hundredths of a
second, so a frame rate that does not divide 100 cannot be held frame by frame: frame k is given
``round(100 (k + 1) / fps) - round(100 k / fps)`` cs, so the clip's total is ``round(100 n / fps)``
cs and no frame is off by more than half a hundredth (30 fps: 3, 3, 4, 3, 3, 4 ... cs, not 3 cs
each, which would play 10 % fast). Browsers play delays under 2 cs as 10 cs: hence MAX_FPS["gif"].

The GIF frames are quantized to one fixed palette as they come and kept zlib-compressed until
the file is written (Pillow writes a GIF in one call), so a long clip needs little memory. The MP4
frames stream straight into the bundled static ffmpeg (libx264, yuv420p, +faststart).

Either writes a temporary ``.<name>.partial-<pid>`` beside the target and moves it onto the target
(``os.replace``) only once the file is complete: a failure, a full disk or Ctrl-C removes the
temporary and leaves an existing target as it was.
"""

from __future__ import annotations

import contextlib
import os
import zlib
from collections.abc import Iterator
from pathlib import Path
from types import TracebackType
from typing import Any

from walker_analysis.animate.errors import AnimateError

SUFFIXES = (".gif", ".mp4")
MIN_FPS = 1.0
MAX_FPS = {".gif": 50.0, ".mp4": 60.0}
NAME_MAX = 255  # bytes of one file name (ext4, xfs, btrfs, tmpfs)


def partial_path(path: Path) -> Path:
    """The temporary beside ``path`` the writers fill: ``.<name>.partial-<pid>`` (name cut to fit)."""
    tail = f".partial-{os.getpid()}"
    name = path.name
    while len(os.fsencode(f".{name}{tail}")) > NAME_MAX:
        name = name[:-1]
    return path.with_name(f".{name}{tail}")


def _remove(path: Path) -> None:
    with contextlib.suppress(OSError):
        path.unlink(missing_ok=True)


def _why(exc: OSError) -> str:
    return exc.strerror or str(exc)


def check_writable(path: Path) -> None:
    """Raise AnimateError (one line) unless a file can be written at ``path``: its directory exists,
    is a directory and is writable, its name is not too long, it is not a directory itself."""
    path = Path(path)
    parent = path.parent
    size = len(os.fsencode(path.name))
    if size > NAME_MAX:
        raise AnimateError(
            f"cannot write {parent / (path.name[:24] + '...' + path.suffix)}: the file name is {size} "
            f"bytes long: expected at most {NAME_MAX}"
        )
    if not parent.exists():
        raise AnimateError(f"cannot write {path}: the directory {parent} does not exist: create it first")
    if not parent.is_dir():
        raise AnimateError(f"cannot write {path}: {parent} is a file, not a directory")
    if path.is_dir():
        raise AnimateError(
            f"cannot write {path}: it is a directory: expected a file name ending in .gif or .mp4"
        )
    probe = partial_path(path)
    try:
        fd = os.open(probe, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
    except FileExistsError:
        return  # a temporary of this very process: the directory is writable
    except OSError as exc:
        raise AnimateError(f"cannot write {path}: {_why(exc)}") from None
    os.close(fd)
    _remove(probe)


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
    """Base: ``with writer: writer.write(rgba)`` for each frame; the file is complete on exit."""

    def __init__(self, path: Path, width: int, height: int, fps: float) -> None:
        self.path, self.width, self.height, self.fps = Path(path), width, height, fps
        self.partial = partial_path(self.path)  # written, then moved onto self.path when complete
        self.frames = 0

    def __enter__(self) -> FrameWriter:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close(failed=exc_type is not None)

    def write(self, rgba: memoryview | bytes) -> None:
        raise NotImplementedError

    def close(self, failed: bool = False) -> None:
        raise NotImplementedError

    def _commit(self) -> None:
        """Move the complete temporary onto the target (the old target stays until this)."""
        try:
            os.replace(self.partial, self.path)
        except OSError as exc:
            _remove(self.partial)
            raise AnimateError(f"{self.path}: cannot replace it with the new file: {_why(exc)}") from None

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
        super().__init__(path, width, height, fps)
        from PIL import Image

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

    def close(self, failed: bool = False) -> None:
        frames, self._frames = self._frames, []
        if failed or not frames:
            return
        self._frames = frames
        durations = [10 * d for d in gif_delays_cs(len(frames), self.fps)]  # Pillow takes ms
        try:
            self._decode(frames[0]).save(
                self.partial,
                format="GIF",
                save_all=True,
                append_images=self._images(),
                duration=durations,
                loop=0,
                optimize=False,
                disposal=1,
            )
        except OSError as exc:
            _remove(self.partial)  # never the target: an old GIF stays as it was
            raise AnimateError(f"{self.path}: cannot write the GIF: {_why(exc)}") from None
        except BaseException:  # Ctrl-C, MemoryError ...: no half-written temporary left behind
            _remove(self.partial)
            raise
        finally:
            self._frames = []
        self._commit()


class Mp4Writer(FrameWriter):
    def __init__(self, path: Path, width: int, height: int, fps: float) -> None:
        super().__init__(path, width, height, fps)
        import imageio_ffmpeg

        if width % 2 or height % 2:
            raise AnimateError(f"{path}: H.264 yuv420p needs an even frame size, got {width}x{height}")
        self._gen = imageio_ffmpeg.write_frames(
            str(self.partial),
            (width, height),
            pix_fmt_in="rgba",
            pix_fmt_out="yuv420p",
            fps=fps,
            codec="libx264",
            quality=None,
            macro_block_size=2,
            output_params=["-crf", "23", "-preset", "veryfast", "-movflags", "+faststart", "-f", "mp4"],
        )
        try:
            self._gen.send(None)
        except (OSError, RuntimeError) as exc:
            _remove(self.partial)
            raise AnimateError(f"{path}: cannot start ffmpeg: {exc}") from None
        except BaseException:
            _remove(self.partial)
            raise

    def write(self, rgba: memoryview | bytes) -> None:
        data = self._check(rgba)
        try:
            self._gen.send(data)
        except (OSError, RuntimeError, StopIteration) as exc:
            raise AnimateError(f"{self.path}: ffmpeg failed at frame {self.frames}: {exc}") from None
        self.frames += 1

    def close(self, failed: bool = False) -> None:
        try:
            self._gen.close()
        except (OSError, RuntimeError) as exc:
            _remove(self.partial)
            if not failed:
                raise AnimateError(f"{self.path}: ffmpeg failed to finish the file: {exc}") from None
        except BaseException:  # Ctrl-C while ffmpeg finishes
            _remove(self.partial)
            raise
        if failed:
            _remove(self.partial)  # never the target: an old MP4 stays as it was
            return
        why = _mp4_incomplete(self.partial)
        if why:
            _remove(self.partial)
            raise AnimateError(f"{self.path}: ffmpeg did not finish the file ({why}); the old one is kept")
        self._commit()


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
        return _why(exc)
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
