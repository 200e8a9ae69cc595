"""Offscreen video of a replay: MuJoCo's renderer through the model's ``track`` camera.

`render_video` samples the recorded states at the video's frame times (real time at 30 fps by
default, or slowed down), renders each one offscreen, optionally draws time, step and contact
phase onto it, and streams the frames to ffmpeg (the one shipped by ``imageio-ffmpeg``; no system
ffmpeg is needed) through `mediapy`. The file is written under a temporary name and renamed when
complete.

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
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import imageio_ffmpeg
import mediapy
import mujoco
import numpy as np
from PIL import Image, ImageDraw, ImageFont

from gaitsim import models
from gaitsim.atomic import atomic_path
from replay.sim import ReplayResult

__all__ = ["CAMERA", "frame_samples", "render_frames", "render_video"]

CAMERA = "track"  # every scene has a trackcom camera of this name
_CONTACT = 1.0  # N, normal force above which a foot counts as in contact in the overlay
_FONT_SIZE = 0.04  # overlay text height as a fraction of the frame height
_MAX_GEOM = 10_000


@functools.cache
def _use_ffmpeg_from_imageio() -> None:
    mediapy.set_ffmpeg(imageio_ffmpeg.get_ffmpeg_exe())


def _gl_context_class() -> type:
    """Returns the OpenGL context class for offscreen rendering (see the module docstring)."""
    chosen = getattr(mujoco, "GLContext", None)
    headless = sys.platform.startswith("linux") and not (
        os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")
    )
    if chosen is None or (headless and chosen.__module__.startswith("mujoco.glfw")):
        from mujoco import egl  # imported only when needed: it sets PYOPENGL_PLATFORM

        return egl.GLContext
    return chosen


class _Offscreen:
    """An offscreen MuJoCo renderer (the steps of `mujoco.Renderer`, with a chosen context)."""

    def __init__(self, model: mujoco.MjModel, width: int, height: int, camera: str) -> None:
        self._model = model
        self._ctx = _gl_context_class()(width, height)
        self._ctx.make_current()
        self._con: mujoco.MjrContext | None = mujoco.MjrContext(
            model, mujoco.mjtFontScale.mjFONTSCALE_150.value
        )
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN.value, self._con)
        self._scene = mujoco.MjvScene(model, maxgeom=_MAX_GEOM)
        self._option = mujoco.MjvOption()
        self._camera = mujoco.MjvCamera()
        self._camera.type = mujoco.mjtCamera.mjCAMERA_FIXED
        self._camera.fixedcamid = model.camera(camera).id
        self._rect = mujoco.MjrRect(0, 0, width, height)
        self._rgb = np.empty((height, width, 3), dtype=np.uint8)

    def render(self, data: mujoco.MjData, *, shadows: bool) -> np.ndarray:
        """Returns the frame of ``data``, (height, width, 3) uint8."""
        self._ctx.make_current()
        mujoco.mjv_updateScene(
            self._model,
            data,
            self._option,
            None,
            self._camera,
            mujoco.mjtCatBit.mjCAT_ALL.value,
            self._scene,
        )
        self._scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = shadows
        mujoco.mjr_render(self._rect, self._scene, self._con)
        mujoco.mjr_readPixels(self._rgb, None, self._rect, self._con)
        return np.flipud(self._rgb).copy()

    def close(self) -> None:
        """Frees the GL resources."""
        if self._con is not None:
            self._ctx.make_current()
            self._con.free()
            self._con = None
            self._ctx.free()

    def __enter__(self) -> _Offscreen:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()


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


@functools.cache
def _font(size: int) -> ImageFont.ImageFont | ImageFont.FreeTypeFont:
    try:
        return ImageFont.load_default(size=size)
    except (TypeError, OSError):  # Pillow without FreeType: the fixed bitmap font
        return ImageFont.load_default()


def _draw_overlay(frame: np.ndarray, lines: list[str]) -> np.ndarray:
    """Draws text lines in the top-left corner over a darkened box; returns a new frame."""
    size = max(10, int(round(_FONT_SIZE * frame.shape[0])))
    font = _font(size)
    pad = size // 3
    boxes = [font.getbbox(line) for line in lines]
    step = max(b[3] for b in boxes) + pad
    w = min(frame.shape[1], max(b[2] for b in boxes) + 2 * pad)
    h = min(frame.shape[0], step * len(lines) + pad)
    out = frame.copy()
    out[:h, :w] = (out[:h, :w] * 0.35).astype(np.uint8)
    image = Image.fromarray(out)
    draw = ImageDraw.Draw(image)
    for k, line in enumerate(lines):
        draw.text((pad, pad + k * step), line, fill=(255, 255, 255), font=font)
    return np.asarray(image)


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
) -> Iterator[np.ndarray]:
    """Returns an iterator over the video frames of a replay, each (height, width, 3) uint8.

    The options are checked when this is called; frames are rendered as they are drawn.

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

    Returns:
        An iterator yielding one RGB frame per entry of `frame_samples`.

    Raises:
        ValueError: bad size, fps, slowmo or camera, or a result without samples.
    """
    if not isinstance(result, ReplayResult):
        raise TypeError(f"result must be a replay.ReplayResult, got {type(result).__name__}")
    biped = models.load_model(result.model, **result.variant)
    m = biped.model
    camera = biped.camera if camera is None else camera
    _check_options(result, width, height, fps, slowmo, m)
    if mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_CAMERA, camera) < 0:
        cameras = [m.camera(c).name for c in range(m.ncam)]
        raise ValueError(f"unknown camera {camera!r} in {result.model!r}; available: {cameras}")
    return _frames(result, m, width, height, fps, slowmo, shadows, overlay, camera)


def _frames(
    result: ReplayResult,
    m: mujoco.MjModel,
    width: int,
    height: int,
    fps: float,
    slowmo: float,
    shadows: bool,
    overlay: bool,
    camera: str,
) -> Iterator[np.ndarray]:
    data = mujoco.MjData(m)
    samples = frame_samples(result, fps=fps, slowmo=slowmo)
    with _Offscreen(m, width, height, camera) as renderer:
        for i in samples:
            data.time = float(result.t[i])
            data.qpos[:] = result.qpos[i]
            data.qvel[:] = result.qvel[i]
            mujoco.mj_forward(m, data)
            frame = renderer.render(data, shadows=shadows)
            if overlay:
                lines = [
                    f"t = {result.t[i]:6.3f} s   step {int(result.step[i])}",
                    _phase_label(result, i),
                ]
                if slowmo != 1:
                    lines.append(
                        f"{slowmo:g}x slow motion"
                        if slowmo > 1
                        else f"{1 / slowmo:g}x fast forward"
                    )
                frame = _draw_overlay(frame, lines)
            yield frame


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

    Returns:
        The path written.

    Raises:
        ValueError: bad size, fps or slowmo, or a result without samples.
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
    )
    with contextlib.closing(frames), atomic_path(path) as tmp:  # closing frees the GL context
        with mediapy.VideoWriter(tmp, shape=(height, width), fps=fps) as writer:
            for frame in frames:
                writer.add_image(frame)
    return path
