"""Offscreen video of a replay: MuJoCo's renderer through the model's ``track`` camera.

`render_video` samples the recorded states at the video's frame times (real time at 30 fps by
default, or slowed down), renders each one offscreen, optionally draws time, step and contact
phase onto it, and streams the frames to ffmpeg (the one shipped by ``imageio-ffmpeg``; no system
ffmpeg is needed) through `replay.h264` (mediapy's command line, without importing mediapy). The
file is written under a temporary name and renamed when complete.

The frames are rendered by separate processes (two by default, `replay._render_pool`), each
with its own OpenGL context, and written in order; a frame depends only on its own state, so the
number of processes changes no pixel. By default the scene renders with one sample per pixel and
the edges of its geometry are antialiased afterwards (FXAA, `replay.fxaa`): on a CPU renderer the
video is about twice as fast as with MuJoCo's 4x multisampling, and close to it (see
`render_frames`).

A render process spends 0.4-0.7 s (2 cores, Mesa llvmpipe) opening its OpenGL context and
drawing its first frame, a fifth of the demo's video. `start_renderers` starts them before the
states exist: `gaitsim validate` starts them before its replay, which runs on one core, and its
video then renders at 67-81 frames/s against 56-66 with processes started for it (demo,
640x480, 2 cores; `gaitsim bench --only validate`: ``render_fps``, ``render_fps_cold``). A
frame costs ~17 ms of CPU in Mesa single-threaded (the floor's reflection, which renders the
scene twice, ~5 ms of it) and ~2.7 ms in x264: the two render processes and the encoder fill
both cores. The render processes draw an infinite floor on a coarser grid than MuJoCo's, with
the same pixels but for rounding (`replay._video_worker.plane_grids`: 24-25 ms a frame before).

Headless rendering needs an OpenGL context without a display. MuJoCo picks its GL backend from
``MUJOCO_GL`` when ``mujoco`` is first imported, and ``import gaitsim`` already imports it, so the
variable must be set before that (``MUJOCO_GL=egl gaitsim ...``, or
``os.environ.setdefault("MUJOCO_GL", "egl")`` at the top of a script or ``conftest.py``). When it
was not set, and there is no display, MuJoCo's default (GLFW) cannot work; `render_video` then
opens an EGL context itself instead of failing.
"""

from __future__ import annotations

import contextlib
import math
import os
from collections.abc import Iterator
from pathlib import Path

import mujoco
import numpy as np

from gaitsim import models
from gaitsim.atomic import atomic_path
from replay import _render_pool
from replay._video_worker import ANTIALIAS, Frames, Job, View
from replay.h264 import H264Writer
from replay.sim import ReplayResult

__all__ = [
    "CAMERA",
    "Renderers",
    "frame_samples",
    "render_frames",
    "render_video",
    "start_renderers",
]

CAMERA = "track"  # every scene has a trackcom camera of this name
_CONTACT = 1.0  # N, normal force above which a foot counts as in contact in the overlay


def _check_size(model_name: str, model: mujoco.MjModel, width: int, height: int) -> None:
    """Checks a frame size: even integers >= 2 within the scene's offscreen buffer."""
    for name, value in (("width", width), ("height", height)):
        if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 2:
            raise ValueError(f"{name} must be an integer >= 2 pixels, got {value!r}")
        if value % 2:
            raise ValueError(f"{name} must be even (H.264 with yuv420p), got {value}")
    if width > model.vis.global_.offwidth or height > model.vis.global_.offheight:
        raise ValueError(
            f"{width}x{height} exceeds the offscreen buffer of {model_name!r} "
            f"({model.vis.global_.offwidth}x{model.vis.global_.offheight}); raise "
            "<visual><global offwidth=... offheight=.../> in its scene.xml or render smaller"
        )


def _check_options(result: ReplayResult, fps: float, slowmo: float) -> None:
    if result.t.size == 0:
        raise ValueError("result has no samples: the replay ended before its first step")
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
    renderers: Renderers | None = None,
) -> Iterator[np.ndarray]:
    """Returns an iterator over the video frames of a replay, each (height, width, 3) uint8.

    The options are checked when this is called; the render processes start when the first
    frame is drawn, and end when the last one is, or when the iterator is closed (``close()``,
    or garbage-collected) or fails.

    Antialiasing: ``"fxaa"`` renders one sample per pixel and blends the pixels along the
    geometry's edges afterwards (`replay.fxaa`); ``"msaa"`` renders with the scene's
    multisampling (``<visual><quality offsamples=.../>``, MuJoCo's default 4), the frames of
    MuJoCo's own ``mujoco.Renderer`` but for the rounding of the floor's coarser grid (0.4 % of
    the pixels, by at most 2 levels of 255: `replay._video_worker.plane_grids`); ``"none"``
    renders one sample per pixel as it is. On the 150 frames of the demo (aoustin7, 640x480)
    against ``"msaa"``: ``"fxaa"`` PSNR 48.3 dB, mean absolute error 0.057 of 255 (4.09 on the
    1.3 % of pixels multisampling changes), ``"none"`` 46.6 dB, 0.059 (4.63); the video renders
    about twice as fast with ``"fxaa"`` as with ``"msaa"`` on a CPU (Mesa llvmpipe,
    `docs/video_figures.py`).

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
        renderers: render through processes started ahead (`start_renderers`, with the same
            size, camera, shadows and antialiasing; ``workers`` is then theirs); they are
            stopped when the frames end.

    Returns:
        An iterator yielding one RGB frame per entry of `frame_samples`.

    Raises:
        ValueError: bad size, fps, slowmo, camera, antialias or workers, or a result without
            samples; renderers started for another model or view, or used already.
    """
    if renderers is None:
        job = _job(result, width, height, fps, slowmo, shadows, overlay, camera, antialias)
        return _render_pool.ordered_frames(job, _check_workers(workers))
    if not isinstance(renderers, Renderers):
        raise TypeError(f"renderers must be a video.Renderers, got {type(renderers).__name__}")
    if not isinstance(result, ReplayResult):
        raise TypeError(f"result must be a replay.ReplayResult, got {type(result).__name__}")
    renderers.check(result, {"width": width, "height": height, "camera": camera,
                             "shadows": bool(shadows), "antialias": antialias})  # fmt: skip
    _check_options(result, fps, slowmo)
    return _pool_frames(renderers.take(), _frames(result, fps, slowmo, overlay))


def _pool_frames(pool: _render_pool.Pool, frames: Frames) -> Iterator[np.ndarray]:
    try:
        yield from pool.frames(frames)
    finally:
        pool.close()


def _view(
    model_name: str,
    variant: dict,
    width: int,
    height: int,
    shadows: bool,
    camera: str | None,
    antialias: str,
) -> tuple[View, models.Biped]:
    """The `View` of a model, with the options that do not depend on a replay checked."""
    if antialias not in ANTIALIAS:
        raise ValueError(f"antialias must be one of {list(ANTIALIAS)}, got {antialias!r}")
    biped = models.load_model(model_name, **variant)
    m = biped.model
    camera = biped.camera if camera is None else camera
    _check_size(model_name, m, width, height)
    if mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_CAMERA, camera) < 0:
        cameras = [m.camera(c).name for c in range(m.ncam)]
        raise ValueError(f"unknown camera {camera!r} in {model_name!r}; available: {cameras}")
    view = View(
        model=m, width=int(width), height=int(height), camera=camera, shadows=bool(shadows),
        antialias=antialias,
    )  # fmt: skip
    return view, biped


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
    _check_options(result, fps, slowmo)
    view, _ = _view(result.model, result.variant, width, height, shadows, camera, antialias)
    return Job(view=view, frames=_frames(result, fps, slowmo, overlay))


def _frames(result: ReplayResult, fps: float, slowmo: float, overlay: bool) -> Frames:
    samples = frame_samples(result, fps=fps, slowmo=slowmo)
    return Frames(
        time=result.t[samples],
        qpos=result.qpos[samples],
        qvel=result.qvel[samples],
        overlay=[_overlay_lines(result, i, slowmo) for i in samples] if overlay else None,
    )


class Renderers:
    """Render processes started ahead of a video, for one model and view (`start_renderers`).

    Each process opens its OpenGL context and draws a first frame (Mesa compiles its shaders
    then: 0.4-0.7 s of the demo's video on 2 cores) while the caller runs the replay that the
    video will show; `render_video` (or `render_frames`) with ``renderers=`` then renders
    through them. They render one video and are stopped after it; `close` (or leaving the
    ``with`` block) stops them when no video is made. The frames are the same pixels as those
    of processes started for the video.

    Attributes:
        model: the model's name.
        variant: its variant keywords.
        view: the processes' `replay._video_worker.View`.
        workers: the number of processes.
    """

    def __init__(self, model: str, variant: dict, view: View, workers: int) -> None:
        self.model, self.variant, self.view, self.workers = model, dict(variant), view, workers
        self._pool: _render_pool.Pool | None = _render_pool.Pool(view, workers)

    def check(self, result: ReplayResult, options: dict) -> None:
        """Raises ValueError unless these renderers can render ``result`` under ``options``."""
        if self._pool is None:
            raise ValueError("these renderers rendered a video already, or were closed")
        if (result.model, dict(result.variant)) != (self.model, self.variant):
            raise ValueError(
                f"renderers were started for {self.model!r} {self.variant}, got a replay of "
                f"{result.model!r} {dict(result.variant)}"
            )
        v = self.view
        mine = {"width": v.width, "height": v.height, "camera": v.camera,
                "shadows": v.shadows, "antialias": v.antialias}  # fmt: skip
        for key, value in options.items():
            if value is not None and value != mine[key]:
                raise ValueError(
                    f"{key}: the renderers were started with {mine[key]!r}, got {value!r}"
                )

    def take(self) -> _render_pool.Pool:
        """The processes, for one video (after `check`): these renderers hold them no more."""
        if self._pool is None:
            raise ValueError("these renderers rendered a video already, or were closed")
        pool, self._pool = self._pool, None
        return pool

    def close(self) -> None:
        """Stops the processes unless a video took them."""
        if self._pool is not None:
            self._pool.close()
            self._pool = None

    def __enter__(self) -> Renderers:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def start_renderers(
    model: str,
    variant: dict | None = None,
    *,
    width: int = 640,
    height: int = 480,
    shadows: bool = False,
    camera: str | None = None,
    antialias: str = "fxaa",
    workers: int | None = None,
) -> Renderers:
    """Starts the render processes of a coming video of ``model`` now (see `Renderers`).

    Args:
        model: the model's name (`gaitsim.models.load_model`).
        variant: its variant keywords (a replay's ``variant``).
        width: frame width (as in `render_video`, which must ask the same).
        height: frame height (likewise).
        shadows: render shadows (likewise).
        camera: the model camera (likewise; None: the model's tracking camera).
        antialias: ``"fxaa"``, ``"msaa"`` or ``"none"`` (likewise).
        workers: render processes (default: 2, or 1 on a single core).

    Returns:
        The started `Renderers`; close them (``with``) when no video is rendered.

    Raises:
        ValueError: bad size, camera, antialias or workers.
    """
    view, biped = _view(model, dict(variant or {}), width, height, shadows, camera, antialias)
    return Renderers(biped.name, dict(biped.variant), view, _check_workers(workers))


def _encoder_args(width: int, height: int, workers: int) -> dict:
    """The H.264 settings: x264's ``ultrafast`` preset at qp 16 up to 640x480, else ``superfast``.

    mediapy's default (preset ``medium``, qp 20 up to 640x480, else 28) spends 16 ms of CPU per
    640x480 frame, as much as half a frame's rendering. On the demo's 150 frames (2 cores,
    three runs each): ``superfast`` at qp 18 spends 4.3-5.1 ms a frame for a PSNR of 41.51 dB
    against the rendered frames (0.89 MB); ``ultrafast`` at qp 16 spends 2.6-2.8 ms for 41.57 dB
    (2.31 MB): the same closeness to the frames for half the encoder's CPU, in a file 2.6 times
    larger (``ultrafast`` at qp 18: 41.00 dB). Above 640x480 (not measured so) ``superfast`` at
    qp 26. x264 gets the cores the ``workers`` render processes leave (at least one): its frame
    threads on cores that render cost CPU (0.4 ms a frame on 2 cores) and decode to the same
    frames.
    """
    threads = max(1, (os.cpu_count() or 1) - workers)
    small = width * height <= 640 * 480
    return {
        "qp": 16 if small else 26,
        "ffmpeg_args": ["-preset", "ultrafast" if small else "superfast", "-threads", str(threads)],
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
    renderers: Renderers | None = None,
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
        renderers: render through processes started ahead of the replay (`start_renderers`:
            `gaitsim validate` starts them before its replay, so that their setup overlaps it).

    Returns:
        The path written.

    Raises:
        ValueError: bad size, fps, slowmo, camera, antialias or workers, or a result without
            samples.
    """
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
        renderers=renderers,
    )
    with contextlib.closing(frames), atomic_path(path) as tmp:  # closing stops the renderers
        busy = renderers.workers if renderers is not None else _check_workers(workers)
        with H264Writer(
            tmp, (height, width), fps=fps, **_encoder_args(width, height, busy)
        ) as writer:
            for frame in frames:
                writer.add_image(frame)
    return path
