"""Offscreen video of a replay: MuJoCo's renderer through the model's ``track`` camera.

`render_video` samples the recorded states at the video's frame times (real time at 30 fps by
default, or slowed down), renders each one offscreen, optionally draws time, step and contact
phase onto it, and streams the frames to ffmpeg (the one shipped by ``imageio-ffmpeg``; no system
ffmpeg is needed) through `mediapy`. The file is written under a temporary name and renamed when
complete.

The frames are rendered by separate processes (two by default, `replay._render_pool`), each
with its own OpenGL context, and written in order; a frame depends only on its own state, so the
number of processes changes no pixel. By default the scene renders with one sample per pixel and
the edges of its geometry are antialiased afterwards (FXAA, `replay.fxaa`): on a CPU renderer the
video is about twice as fast as with MuJoCo's 4x multisampling, and close to it (see
`render_frames`).

Headless rendering needs an OpenGL context without a display. MuJoCo picks its GL backend from
``MUJOCO_GL`` when ``mujoco`` is first imported, and ``import gaitsim`` already imports it, so the
variable must be set before that (``MUJOCO_GL=egl gaitsim ...``, or
``os.environ.setdefault("MUJOCO_GL", "egl")`` at the top of a script or ``conftest.py``). When it
was not set, and there is no display, MuJoCo's default (GLFW) cannot work; `render_video` then
opens an EGL context itself instead of failing.
"""

from __future__ import annotations

import contextlib
import functools
import math
import os
from collections.abc import Iterator
from pathlib import Path

import imageio_ffmpeg
import mediapy
import mujoco
import numpy as np

from gaitsim import models
from gaitsim.atomic import atomic_path
from replay import _render_pool
from replay._video_worker import ANTIALIAS, Job
from replay.sim import ReplayResult

__all__ = ["CAMERA", "frame_samples", "render_frames", "render_video"]

CAMERA = "track"  # every scene has a trackcom camera of this name
_CONTACT = 1.0  # N, normal force above which a foot counts as in contact in the overlay


@functools.cache
def _use_ffmpeg_from_imageio() -> None:
    mediapy.set_ffmpeg(imageio_ffmpeg.get_ffmpeg_exe())


def _check_options(
    result: ReplayResult,
    width: int,
    height: int,
    fps: float,
    slowmo: float,
    model: mujoco.MjModel,
) -> None:
    if result.t.size == 0:
        raise ValueError("result has no samples: the replay ended before its first step")
    for name, value in (("width", width), ("height", height)):
        if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 2:
            raise ValueError(f"{name} must be an integer >= 2 pixels, got {value!r}")
        if value % 2:
            raise ValueError(f"{name} must be even (H.264 with yuv420p), got {value}")
    if width > model.vis.global_.offwidth or height > model.vis.global_.offheight:
        raise ValueError(
            f"{width}x{height} exceeds the offscreen buffer of {result.model!r} "
            f"({model.vis.global_.offwidth}x{model.vis.global_.offheight}); raise "
            "<visual><global offwidth=... offheight=.../> in its scene.xml or render smaller"
        )
    if not (math.isfinite(fps) and fps > 0):
        raise ValueError(f"fps must be a finite value > 0, got {fps!r}")
    if not (math.isfinite(slowmo) and slowmo > 0):
        raise ValueError(f"slowmo must be a finite value > 0 (2 = half speed), got {slowmo!r}")


def frame_samples(result: ReplayResult, *, fps: float = 30.0, slowmo: float = 1.0) -> np.ndarray:
    """Returns the sample shown in each video frame, (nframes,) indices into ``result.t``.

    Frame j shows simulation time ``t[0] + j / (fps * slowmo)``: the video plays ``slowmo``
    times slower than real time, so it has ``floor(duration * fps * slowmo) + 1`` frames. Each
    frame shows the last sample at or before its time.

    Args:
        result: the replay.
        fps: frames per second of the video.
        slowmo: slow-motion factor (1 = real time, 4 = four times slower, 0.5 = twice as fast).

    Returns:
        Sample indices, (nframes,).
    """
    t = result.t
    duration = float(t[-1] - t[0])
    count = int(math.floor(duration * fps * slowmo + 1e-9)) + 1
    times = t[0] + np.arange(count) / (fps * slowmo)
    idx = np.searchsorted(t, times + 1e-9, side="right") - 1
    return np.clip(idx, 0, t.size - 1)


def _phase_label(result: ReplayResult, i: int) -> str:
    on = {s: result.contact_forces[s][i, 1] > _CONTACT for s in ("left", "right")}
    if on["left"] and on["right"]:
        return "double support"
    if on["left"] or on["right"]:
        return f"{'left' if on['left'] else 'right'} stance"
    return "flight"


def _overlay_lines(result: ReplayResult, i: int, slowmo: float) -> list[str]:
    lines = [f"t = {result.t[i]:6.3f} s   step {int(result.step[i])}", _phase_label(result, i)]
    if slowmo != 1:
        lines.append(f"{slowmo:g}x slow motion" if slowmo > 1 else f"{1 / slowmo:g}x fast forward")
    return lines


def _check_workers(workers: int | None) -> int:
    """Checks ``workers``; returns the number of render processes."""
    if workers is None:
        return _render_pool.default_workers()
    if isinstance(workers, bool) or not isinstance(workers, int | np.integer) or workers < 1:
        raise ValueError(f"workers must be an integer >= 1 (render processes), got {workers!r}")
    return int(workers)


def render_frames(
    result: ReplayResult,
    *,
    width: int = 640,
    height: int = 480,
    fps: float = 30.0,
    slowmo: float = 1.0,
    shadows: bool = False,
    overlay: bool = True,
    camera: str | None = None,
    antialias: str = "fxaa",
    workers: int | None = None,
) -> Iterator[np.ndarray]:
    """Returns an iterator over the video frames of a replay, each (height, width, 3) uint8.

    The options are checked when this is called; the render processes start when the first
    frame is drawn, and end when the last one is, or when the iterator is closed (``close()``,
    or garbage-collected) or fails.

    Antialiasing: ``"fxaa"`` renders one sample per pixel and blends the pixels along the
    geometry's edges afterwards (`replay.fxaa`); ``"msaa"`` renders with the scene's
    multisampling (``<visual><quality offsamples=.../>``, MuJoCo's default 4), the frames of
    MuJoCo's own ``mujoco.Renderer`` bit for bit; ``"none"`` renders one sample per pixel as it
    is. On the 150 frames of the demo (aoustin7, 640x480) against ``"msaa"``: ``"fxaa"`` PSNR
    48.3 dB, mean absolute error 0.057 of 255 (4.09 on the 1.3 % of pixels multisampling
    changes), ``"none"`` 46.6 dB, 0.059 (4.63); the video renders about twice as fast with
    ``"fxaa"`` as with ``"msaa"`` on a CPU (Mesa llvmpipe, `docs/video_figures.py`).

    A frame depends only on its own state: the scene is updated twice per frame, because
    MuJoCo places an infinite plane around the camera of the previous update.

    Args:
        result: the replay.
        width: frame width in pixels (even, at most the scene's ``offwidth``).
        height: frame height in pixels (even, at most the scene's ``offheight``).
        fps: frames per second of the video the frames are meant for.
        slowmo: slow-motion factor (see `render_video`).
        shadows: render shadows.
        overlay: draw time, step and contact phase.
        camera: the model camera to render through (default: the model's tracking camera,
            `CAMERA` for the bundled models).
        antialias: ``"fxaa"`` (default), ``"msaa"`` or ``"none"`` (above).
        workers: render processes (default: 2, or 1 on a single core); the frames do not
            depend on it.

    Returns:
        An iterator yielding one RGB frame per entry of `frame_samples`.

    Raises:
        ValueError: bad size, fps, slowmo, camera, antialias or workers, or a result without
            samples.
    """
    job = _job(result, width, height, fps, slowmo, shadows, overlay, camera, antialias)
    return _render_pool.ordered_frames(job, _check_workers(workers))


def _job(
    result: ReplayResult,
    width: int,
    height: int,
    fps: float,
    slowmo: float,
    shadows: bool,
    overlay: bool,
    camera: str | None,
    antialias: str,
) -> Job:
    """The render processes' `Job` of a replay, with its options checked."""
    if not isinstance(result, ReplayResult):
        raise TypeError(f"result must be a replay.ReplayResult, got {type(result).__name__}")
    if antialias not in ANTIALIAS:
        raise ValueError(f"antialias must be one of {list(ANTIALIAS)}, got {antialias!r}")
    biped = models.load_model(result.model, **result.variant)
    m = biped.model
    camera = biped.camera if camera is None else camera
    _check_options(result, width, height, fps, slowmo, m)
    if mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_CAMERA, camera) < 0:
        cameras = [m.camera(c).name for c in range(m.ncam)]
        raise ValueError(f"unknown camera {camera!r} in {result.model!r}; available: {cameras}")
    samples = frame_samples(result, fps=fps, slowmo=slowmo)
    return Job(
        model=m,
        width=width,
        height=height,
        camera=camera,
        shadows=bool(shadows),
        antialias=antialias,
        time=result.t[samples],
        qpos=result.qpos[samples],
        qvel=result.qvel[samples],
        overlay=[_overlay_lines(result, i, slowmo) for i in samples] if overlay else None,
    )


def _encoder_args(width: int, height: int) -> dict:
    """The H.264 settings: x264's ``superfast`` preset at a quantiser 2 finer than mediapy's.

    mediapy's default (preset ``medium``, qp 20 up to 640x480, else 28) spends 16 ms of CPU per
    640x480 frame, as much as half a frame's rendering; ``superfast`` at qp 18 spends 5 ms and
    keeps the video as close to its frames (PSNR 41.7 dB against 41.6 dB on the demo), in a file
    about 1.5 times larger (0.9 MB for the demo's 5 s).
    """
    return {
        "qp": 18 if width * height <= 640 * 480 else 26,
        "ffmpeg_args": ["-preset", "superfast"],
    }


def render_video(
    result: ReplayResult,
    path: str | os.PathLike[str],
    *,
    width: int = 640,
    height: int = 480,
    fps: float = 30.0,
    slowmo: float = 1.0,
    shadows: bool = False,
    overlay: bool = True,
    camera: str | None = None,
    antialias: str = "fxaa",
    workers: int | None = None,
) -> Path:
    """Renders a replay offscreen to an H.264 video (``.mp4``).

    Args:
        result: the replay.
        path: the video file to write; written under a temporary name and renamed when done.
        width: frame width in pixels (even; at most the scene's ``offwidth``, 1280).
        height: frame height in pixels (even; at most the scene's ``offheight``, 960).
        fps: frames per second.
        slowmo: slow-motion factor: the video plays ``slowmo`` times slower than real time
            (1 = real time, 4 = a quarter of real speed, 0.5 = twice as fast), so it has
            ``floor(duration * fps * slowmo) + 1`` frames (`frame_samples`).
        shadows: render shadows (about 2-5 times slower on a CPU renderer).
        overlay: draw time, step and contact phase (from the measured foot forces).
        camera: the model camera to render through.
        antialias: ``"fxaa"`` (default), ``"msaa"`` (MuJoCo's multisampling, about twice as
            slow on a CPU) or ``"none"`` (see `render_frames`).
        workers: render processes (default: 2, or 1 on a single core).

    Returns:
        The path written.

    Raises:
        ValueError: bad size, fps, slowmo, camera, antialias or workers, or a result without
            samples.
    """
    _use_ffmpeg_from_imageio()
    path = Path(path)
    frames = render_frames(  # checks the options before a file is created
        result,
        width=width,
        height=height,
        fps=fps,
        slowmo=slowmo,
        shadows=shadows,
        overlay=overlay,
        camera=camera,
        antialias=antialias,
        workers=workers,
    )
    with contextlib.closing(frames), atomic_path(path) as tmp:  # closing stops the renderers
        with mediapy.VideoWriter(
            tmp, shape=(height, width), fps=fps, **_encoder_args(width, height)
        ) as writer:
            for frame in frames:
                writer.add_image(frame)
    return path
