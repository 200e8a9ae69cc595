"""H.264 files from RGB frames, through the ffmpeg binary that `imageio-ffmpeg` ships.

`H264Writer` runs ffmpeg with the command line of ``mediapy.VideoWriter`` (raw ``rgb24`` frames
on its stdin, ``-vcodec h264 -pix_fmt yuv420p -qp Q`` and the caller's arguments), so a video
is the same file byte for byte as mediapy writes it (tested), without importing mediapy: its
import pulls in IPython and matplotlib, 0.75 s of every ``gaitsim validate`` on the 2-core
development machine. mediapy stays the project's reader (`mediapy.read_video`).
"""

from __future__ import annotations

import contextlib
import os
import subprocess
from collections.abc import Sequence
from pathlib import Path

import imageio_ffmpeg
import numpy as np

__all__ = ["H264Writer"]


class H264Writer:
    """Context that writes ``(height, width, 3)`` uint8 frames into an H.264 file.

    Args:
        path: the file (its suffix picks the container, e.g. ``.mp4``).
        shape: ``(height, width)`` of every frame, both even (4:2:0 chroma).
        fps: frames per second.
        qp: x264's constant quantiser.
        ffmpeg_args: more arguments before the output file, e.g. ``["-preset", "ultrafast"]``.

    Raises:
        ValueError: an odd or non-positive size, or fps <= 0 (here); a frame of another shape
            or type (`add_image`).
        RuntimeError: ffmpeg failed; the message names the file and has ffmpeg's error.
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        shape: tuple[int, int],
        *,
        fps: float,
        qp: int,
        ffmpeg_args: Sequence[str] = (),
    ) -> None:
        height, width = shape
        if min(height, width) < 2 or height % 2 or width % 2:
            raise ValueError(f"shape must be even (height, width) >= 2, got {shape!r}")
        if not fps > 0:
            raise ValueError(f"fps must be > 0, got {fps!r}")
        self.path, self.shape = Path(path), (int(height), int(width))
        self.command = [
            imageio_ffmpeg.get_ffmpeg_exe(), "-v", "error", "-f", "rawvideo", "-vcodec",
            "rawvideo", "-pix_fmt", "rgb24", "-s", f"{width}x{height}", "-r", f"{fps}", "-i",
            "-", "-an", "-vcodec", "h264", "-pix_fmt", "yuv420p", "-qp", f"{qp}",
            *ffmpeg_args, "-y", str(self.path),
        ]  # fmt: skip
        self._proc: subprocess.Popen[bytes] | None = None

    def __enter__(self) -> H264Writer:
        self._proc = subprocess.Popen(self.command, stdin=subprocess.PIPE, stderr=subprocess.PIPE)
        return self

    def __exit__(self, kind, value, tb) -> None:
        if kind is None:
            self.close()
        elif self._proc is not None:  # an error of the caller's: stop ffmpeg, raise that one
            self._proc.kill()
            self._finish()

    def add_image(self, image: np.ndarray) -> None:
        """Writes one frame, ``(height, width, 3)`` uint8."""
        if self._proc is None or self._proc.stdin is None:
            raise RuntimeError(f"{self.path}: the writer is not open")
        if image.dtype != np.uint8 or image.shape != (*self.shape, 3):
            raise ValueError(
                f"a frame must be uint8 {(*self.shape, 3)}, got {image.dtype} {image.shape}"
            )
        try:
            self._proc.stdin.write(np.ascontiguousarray(image).data)
        except BrokenPipeError:  # ffmpeg ended: say why
            self._raise(self._finish()[1])

    def close(self) -> None:
        """Finishes the file; raises RuntimeError when ffmpeg fails."""
        if self._proc is not None:
            code, err = self._finish()
            if code:
                self._raise(err)

    def _finish(self) -> tuple[int, bytes]:
        """Closes ffmpeg's stdin, waits for it and closes the writer: (exit code, its stderr)."""
        proc, self._proc = self._proc, None
        assert proc is not None and proc.stdin is not None and proc.stderr is not None
        with contextlib.suppress(BrokenPipeError):
            proc.stdin.close()
        code = proc.wait()
        with proc.stderr:
            return code, proc.stderr.read()

    def _raise(self, err: bytes) -> None:
        text = err.decode("utf-8", "replace").strip().replace("\n", " ")
        raise RuntimeError(f"Error writing '{self.path}': {text}")
