"""A video's render process: its own OpenGL context, rendering the frames `replay.video` asks for.

`replay.video` starts one or more of these (`serve` in a forked child, or `main` in a fresh
interpreter) with a `View` (the model, the frame size, the camera, the antialiasing). Each opens
its OpenGL context and renders the model once at rest (Mesa compiles its shaders on the first
frame), so that a process started early, before the replay has made its states, is ready when
they come. Then it receives the `Frames` (each frame's state and overlay text, pickled, through
the requests pipe) and frame numbers; each frame comes back through another pipe as its number
and its pixels, (height, width, 3) uint8, top row first, with the overlay drawn. A frame depends
only on its own state, so which process renders it, and when it started, changes no pixel. An
error (no OpenGL, a MuJoCo error) is sent back as its type and message, and the process ends.

This module imports only numpy, mujoco, numba (through `replay.fxaa`) and Pillow, never the rest
of `replay` or `gaitsim`: a fresh interpreter loads only what rendering needs.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import os
import pickle
import signal
import struct
import sys
from typing import Any

import mujoco
import numpy as np
from PIL import Image, ImageDraw, ImageFont

from replay import fxaa

__all__ = [
    "ANTIALIAS",
    "PLANE_CELLS",
    "Frames",
    "Job",
    "Offscreen",
    "draw_overlay",
    "gl_context_class",
    "main",
    "plane_grids",
    "prepare",
    "read_exact",
    "read_blob",
    "read_job",
    "serve",
    "View",
    "write_all",
    "write_blob",
]

ANTIALIAS = ("fxaa", "msaa", "none")
HEADER = struct.Struct("<iI")  # frame number (ERROR: an error follows), payload bytes
REQUEST = struct.Struct("<i")  # frame number
ERROR = -1
_FONT_SIZE = 0.04  # overlay text height as a fraction of the frame height
_MAX_GEOM = 10_000
PLANE_CELLS = 50  # cells across an infinite plane's grid (MuJoCo's own: mjMAXPLANEGRID)
_MAX_PLANE_GRID = 200  # mjMAXPLANEGRID


@dataclasses.dataclass(frozen=True)
class View:
    """What a render process sets up before it has any frame: the scene and how it is seen.

    Attributes:
        model: the scene (`Offscreen` sets its ``offsamples`` and offscreen buffer size).
        width: frame width, pixels.
        height: frame height, pixels.
        camera: the model camera to render through.
        shadows: render shadows.
        antialias: one of `ANTIALIAS` (see `replay.video.render_frames`).
    """

    model: mujoco.MjModel
    width: int
    height: int
    camera: str
    shadows: bool
    antialias: str


@dataclasses.dataclass(frozen=True)
class Frames:
    """The frames of one video: each one's state and overlay text.

    Attributes:
        time: simulation time of each frame, (nframes,).
        qpos: joint positions of each frame, (nframes, nq).
        qvel: joint velocities of each frame, (nframes, nv).
        overlay: the text lines drawn on each frame, or None for no overlay.
    """

    time: np.ndarray
    qpos: np.ndarray
    qvel: np.ndarray
    overlay: list[list[str]] | None


@dataclasses.dataclass(frozen=True)
class Job:
    """A whole video: its `View` and its `Frames` (`replay.video` builds it)."""

    view: View
    frames: Frames


def gl_context_class() -> type:
    """Returns the OpenGL context class for offscreen rendering (see `replay.video`)."""
    chosen = getattr(mujoco, "GLContext", None)
    headless = sys.platform.startswith("linux") and not (
        os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")
    )
    if chosen is None or (headless and chosen.__module__.startswith("mujoco.glfw")):
        from mujoco import egl  # imported only when needed: it sets PYOPENGL_PLATFORM

        return egl.GLContext
    return chosen


def plane_grids(model: mujoco.MjModel, cells: int) -> tuple[np.ndarray, dict[int, np.ndarray]]:
    """Gives ``model``'s infinite planes a grid of ``cells`` squares across for their drawing.

    MuJoCo draws an infinite plane (size 0 0) as a grid of mjMAXPLANEGRID x mjMAXPLANEGRID
    (200 x 200) quads, 190 m across on these scenes, built when the OpenGL context is made from
    the model's ``geom_size``; on a CPU renderer (Mesa llvmpipe) transforming and lighting its
    160,000 vertices, drawn twice a frame (the floor, and its mask for the reflection) though
    most lie outside the view, is ~40 % of a frame. Here each infinite plane is given, for the
    context being made, the finite size of a grid at least as large, of ``cells`` squares
    across, and its texture repeat is scaled so that its texture coordinates equal those of
    MuJoCo's grid (`Offscreen.render` sets the returned repeats in the scene). The plane is
    then drawn with the same pixels but for rounding: its lighting is uniform over a flat plane
    (directional lights) but for a negligible specular term, and its texture and depth are
    interpolated exactly on any grid. On the three scenes (demo frames, 640x480, FXAA) 0.4 % of
    the pixels differ, by 1-2 levels almost all (PSNR 75 dB against MuJoCo's grid), for a frame
    of ~12 ms against ~18 ms. With shadows the plane's lit and shadowed parts differ by a few
    levels over the grid's triangles (30 % of the pixels, PSNR 49 dB) for 7 % less time: a video
    with shadows keeps MuJoCo's grid (`serve`).

    Args:
        model: the scene; its ``geom_size`` is changed for its infinite planes: restore it
            (from the returned copy) once the context is made, before the scene is updated,
            so that MuJoCo still places the planes around the camera and draws their haze.
        cells: squares across a plane's grid.

    Returns:
        (the ``geom_size`` before, {plane geom id: its texture repeat in the scene}).
    """
    saved = model.geom_size.copy()
    zfar = model.vis.map.zfar * model.stat.extent
    repeats: dict[int, np.ndarray] = {}
    for i in np.flatnonzero(model.geom_type == mujoco.mjtGeom.mjGEOM_PLANE):
        if model.geom_size[i, 0] > 0 or model.geom_size[i, 1] > 0:
            continue  # finite in a direction: MuJoCo's grid is its own
        mat = model.geom_matid[i]
        half, rep = np.empty(2), np.empty(2)
        for k in range(2):
            texrepeat = float(model.mat_texrepeat[mat, k]) if mat >= 0 else 0.0
            # MuJoCo's size increment sX along k (makePlane) and the texture's period
            step = 2 / texrepeat if texrepeat > 0 else 2.1 * zfar / (_MAX_PLANE_GRID - 2)
            period = 2 / texrepeat if texrepeat > 0 else 2.0
            # a whole number of texture periods, covering MuJoCo's grid (2.1 zfar + 2 step)
            half[k] = math.ceil((1.05 * zfar + step) / period) * period
            # a finite grid's texture coordinate runs 0..1 over 2 half, an infinite one x / 2
            rep[k] = (texrepeat if texrepeat > 0 else 1.0) * half[k]
        model.geom_size[i] = (half[0], half[1], half.min() / cells)
        repeats[int(i)] = rep
    return saved, repeats


class Offscreen:
    """An offscreen MuJoCo renderer (the steps of `mujoco.Renderer`) of one process's model.

    With ``aa="msaa"`` the scene's multisampling (``<quality offsamples>``, MuJoCo's default 4)
    is kept. Otherwise the scene renders with one sample per pixel; ``"fxaa"`` reads the depth
    too (0.3 ms) and antialiases the geometry's edges (`replay.fxaa`). Infinite planes are drawn
    on a grid of ``plane_cells`` squares across (`plane_grids`; None: MuJoCo's own grid, the
    pixels of `mujoco.Renderer`). The model is changed in place (its ``offsamples`` and its
    offscreen buffer's size): pass this process's own copy.
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        width: int,
        height: int,
        camera: str,
        aa: str,
        plane_cells: int | None = PLANE_CELLS,
    ):
        if aa != "msaa":
            model.vis.quality.offsamples = 0
        # a buffer of the frame's size renders the same pixels, 5% faster than 1280x960
        model.vis.global_.offwidth, model.vis.global_.offheight = width, height
        self._model, self._aa = model, aa
        self._ctx = gl_context_class()(width, height)
        self._ctx.make_current()
        self._planes: dict[int, np.ndarray] = {}
        sizes = None
        if plane_cells is not None:
            sizes, self._planes = plane_grids(model, plane_cells)
        try:
            self._con: mujoco.MjrContext | None = mujoco.MjrContext(
                model, mujoco.mjtFontScale.mjFONTSCALE_150.value
            )
        finally:
            if sizes is not None:
                model.geom_size[:] = sizes
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN.value, self._con)
        self._scene = mujoco.MjvScene(model, maxgeom=_MAX_GEOM)
        self._option = mujoco.MjvOption()
        self._camera = mujoco.MjvCamera()
        self._camera.type = mujoco.mjtCamera.mjCAMERA_FIXED
        self._camera.fixedcamid = model.camera(camera).id
        self._rect = mujoco.MjrRect(0, 0, width, height)
        self._raw = np.empty((height, width, 3), dtype=np.uint8)  # bottom row first
        self._depth = np.empty((height, width), dtype=np.float32)  # bottom row first

    def render(self, data: mujoco.MjData, shadows: bool, out: np.ndarray) -> None:
        """Renders ``data`` into ``out``, (height, width, 3) uint8, top row first."""
        self._ctx.make_current()
        for _ in range(2):  # an infinite plane is placed around the camera of the last update
            mujoco.mjv_updateScene(
                self._model,
                data,
                self._option,
                None,
                self._camera,
                mujoco.mjtCatBit.mjCAT_ALL.value,
                self._scene,
            )
        if self._planes:
            self._set_plane_repeats()
        self._scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = shadows
        mujoco.mjr_render(self._rect, self._scene, self._con)
        if self._aa == "fxaa":
            mujoco.mjr_readPixels(self._raw, self._depth, self._rect, self._con)
            cam = self._scene.camera[0]
            near, far, ortho = cam.frustum_near, cam.frustum_far, bool(cam.orthographic)
            fxaa.fxaa_flip(self._raw, self._depth, out, near, far, ortho)
        else:
            self.read_colour()
            fxaa.flip(self._raw, out)

    def _set_plane_repeats(self) -> None:
        """Gives the scene's infinite planes the texture repeats of their grids (`plane_grids`)."""
        left = len(self._planes)
        geom = mujoco.mjtObj.mjOBJ_GEOM
        for j in range(self._scene.ngeom):
            g = self._scene.geoms[j]
            if g.objtype == geom and g.objid in self._planes:
                g.texrepeat[:] = self._planes[g.objid]
                left -= 1
                if not left:
                    return

    def read_colour(self) -> None:
        """Reads the rendered colour buffer into the raw frame (bottom row first)."""
        mujoco.mjr_readPixels(self._raw, None, self._rect, self._con)

    def close(self) -> None:
        """Frees the GL resources."""
        if self._con is not None:
            self._ctx.make_current()
            self._con.free()
            self._con = None
            self._ctx.free()

    def __enter__(self) -> Offscreen:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()


@functools.cache
def _font(size: int) -> ImageFont.ImageFont | ImageFont.FreeTypeFont:
    try:
        return ImageFont.load_default(size=size)
    except (TypeError, OSError):  # Pillow without FreeType: the fixed bitmap font
        return ImageFont.load_default()


def _font_size(height: int) -> int:
    return max(10, int(round(_FONT_SIZE * height)))


def draw_overlay(frame: np.ndarray, lines: list[str]) -> None:
    """Draws text lines in the top-left corner of ``frame`` over a darkened box, in place.

    Only the box is converted to an image and back (the text lies inside it).
    """
    size = _font_size(frame.shape[0])
    font = _font(size)
    pad = size // 3
    boxes = [font.getbbox(line) for line in lines]
    step = max(b[3] for b in boxes) + pad
    w = min(frame.shape[1], max(b[2] for b in boxes) + 2 * pad)
    h = min(frame.shape[0], step * len(lines) + pad)
    image = Image.fromarray((frame[:h, :w] * 0.35).astype(np.uint8))
    draw = ImageDraw.Draw(image)
    for k, line in enumerate(lines):
        draw.text((pad, pad + k * step), line, fill=(255, 255, 255), font=font)
    frame[:h, :w] = np.asarray(image)


def prepare(antialias: str, height: int | None) -> None:
    """Imports and compiles in this process what `serve` needs, so that a forked child has it.

    Args:
        antialias: the job's antialiasing.
        height: the frame height when an overlay is drawn (its font is loaded), else None.
    """
    gl_context_class()  # imports the GL backend's module
    if antialias == "fxaa":
        src = np.zeros((4, 4, 3), np.uint8)
        fxaa.fxaa_flip(src, np.ones((4, 4), np.float32), np.empty_like(src), 0.1, 10.0)
    if height is not None:
        _font(_font_size(height))


def read_exact(fd: int, size: int) -> bytes | None:
    """``size`` bytes from ``fd``, or None at the end of the stream."""
    chunks, left = [], size
    while left:
        chunk = os.read(fd, left)
        if not chunk:
            return None
        chunks.append(chunk)
        left -= len(chunk)
    return b"".join(chunks)


def write_all(fd: int, data: bytes | memoryview) -> None:
    """Writes all of ``data`` to ``fd``."""
    view = memoryview(data).cast("B")
    while view.nbytes:
        view = view[os.write(fd, view) :]


def _send_error(fd: int, exc: BaseException) -> None:
    kind = type(exc)
    text = f"{kind.__module__}.{kind.__qualname__}\n{exc}".encode(errors="replace")
    try:
        write_all(fd, HEADER.pack(ERROR, len(text)) + text)
    except OSError:
        pass  # the parent is gone


def serve(view: View, requests: int, frames: int) -> None:
    """Sets ``view`` up, then renders the frames asked for on fd ``requests`` into fd ``frames``.

    The renderer is ready (its first frame drawn, at the model's rest state) before the
    `Frames` are read from ``requests``. Runs until the parent closes the requests pipe; an error
    is written back (see the module docstring) and ends it. Returns normally too when the
    parent closed the frames pipe, or the requests pipe before sending the frames.
    """
    try:
        data = mujoco.MjData(view.model)
        out = np.empty((view.height, view.width, 3), dtype=np.uint8)
        # with shadows MuJoCo's grid: its lighting there is per vertex (see `plane_grids`)
        cells = None if view.shadows else PLANE_CELLS
        with Offscreen(
            view.model, view.width, view.height, view.camera, view.antialias, cells
        ) as r:
            mujoco.mj_forward(view.model, data)
            r.render(data, view.shadows, out)  # Mesa compiles its shaders here, before the states
            job = read_blob(requests)
            if job is None:
                return  # closed before any frame was wanted
            if not isinstance(job, Frames):
                raise TypeError(f"expected the video's Frames, got {type(job).__name__}")
            while (asked := read_exact(requests, REQUEST.size)) is not None:
                (j,) = REQUEST.unpack(asked)
                data.time = float(job.time[j])
                data.qpos[:] = job.qpos[j]
                data.qvel[:] = job.qvel[j]
                mujoco.mj_forward(view.model, data)
                r.render(data, view.shadows, out)
                if job.overlay is not None:
                    draw_overlay(out, job.overlay[j])
                write_all(frames, HEADER.pack(j, out.nbytes))
                write_all(frames, out.data)
    except BrokenPipeError:
        return  # the parent closed the video early
    except BaseException as exc:  # noqa: BLE001 - every error goes back to the parent
        _send_error(frames, exc)


def write_blob(fd: int, blob: bytes) -> None:
    """Writes a pickled message to ``fd``, after its length (8 bytes): see `read_blob`."""
    write_all(fd, struct.pack("<Q", len(blob)) + blob)


def read_blob(fd: int) -> Any:
    """The object `write_blob` wrote to the other end of ``fd``; None at the end of the stream."""
    head = read_exact(fd, 8)
    if head is None:
        return None
    body = read_exact(fd, struct.unpack("<Q", head)[0])
    if body is None:
        raise EOFError("a pickled message was cut short")
    return pickle.loads(body)


def read_job(fd: int) -> View:
    """The `View` a fresh interpreter's worker receives first (`write_blob`)."""
    view = read_blob(fd)
    if view is None:
        raise EOFError("no view received")
    if not isinstance(view, View):
        raise TypeError(f"expected the video's View, got {type(view).__name__}")
    return view


def main(argv: list[str]) -> None:
    """A fresh interpreter's worker: ``argv`` = [requests fd, frames fd]."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C stops the parent, which stops this
    requests, frames = int(argv[0]), int(argv[1])
    try:
        view = read_job(requests)
    except BaseException as exc:  # noqa: BLE001
        _send_error(frames, exc)
        return
    serve(view, requests, frames)
