"""The video's figures: what each part of a frame costs, and how near each antialiasing is to MSAA.

    MUJOCO_GL=egl .venv/bin/python docs/video_figures.py
    MUJOCO_GL=egl LP_NUM_THREADS=0 .venv/bin/python docs/video_figures.py features

On the demo of ``gaitsim bench --only validate`` (aoustin7, 10 steps, 150 frames at 640x480):

1. ``parts``: milliseconds per frame of each part of a render process's loop (medians over the
   150 frames, after a first pass over them): the state and ``mj_forward``, the two
   ``mjv_updateScene``, ``mjr_render`` up to ``glFinish``, the readback, the antialiasing and
   flip, the overlay, and the frame's trip through a pipe (write and read); for each
   antialiasing;
2. ``encoder``: ffmpeg's CPU time per frame (all its threads) for mediapy's default H.264
   settings and for the video's (`replay.video._encoder_args`), on the same frames;
3. ``start``: seconds from `replay.video.render_frames` to its first frame, forked render
   processes or fresh interpreters;
4. ``look``: PSNR and mean absolute error (of 255) of ``"fxaa"`` and ``"none"`` frames against
   ``"msaa"`` frames of the same states, over all pixels and over the silhouette pixels (those
   that multisampling changes);
5. ``grid``: milliseconds per frame of `replay._video_worker.Offscreen.render` (one process)
   with MuJoCo's own 200 x 200 grid for the infinite floor and with the video's grid
   (`replay._video_worker.plane_grids`), and how near the two frames are (PSNR, the share of
   pixels that differ, the largest difference), for each antialiasing;
6. ``features`` (run alone): the CPU time of ``mjr_render`` with the reflection, the skybox or
   the haze off, or the shadows on.

Timings depend on the machine and its load; the load average is printed with them.
"""

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import resource  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402

import imageio_ffmpeg  # noqa: E402
import mujoco  # noqa: E402
import numpy as np  # noqa: E402

import replay  # noqa: E402
from gaitsim.app import bench_replay  # noqa: E402
from replay import _render_pool, fxaa, video  # noqa: E402
from replay import _video_worker as worker  # noqa: E402

PARTS = ("state+mj_forward", "mjv_updateScene x2", "mjr_render", "readback", "AA+flip",
         "overlay", "pipe")  # fmt: skip


def _frame_parts(renderer, job, j, data, out, pipe) -> list[float]:
    """The seconds of each of `PARTS` for frame ``j``."""
    from OpenGL import GL  # PyOpenGL, mujoco's: glFinish parts the render from its readback

    m, f, t = job.view.model, job.frames, [time.perf_counter()]
    data.time, data.qpos[:], data.qvel[:] = f.time[j], f.qpos[j], f.qvel[j]
    mujoco.mj_forward(m, data)
    t.append(time.perf_counter())
    for _ in range(2):
        mujoco.mjv_updateScene(
            m, data, renderer._option, None, renderer._camera, 7, renderer._scene
        )
    renderer._scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = False
    t.append(time.perf_counter())
    mujoco.mjr_render(renderer._rect, renderer._scene, renderer._con)
    GL.glFinish()
    t.append(time.perf_counter())
    if job.view.antialias == "fxaa":
        mujoco.mjr_readPixels(renderer._raw, renderer._depth, renderer._rect, renderer._con)
        t.append(time.perf_counter())
        cam = renderer._scene.camera[0]
        near, far, ortho = cam.frustum_near, cam.frustum_far, bool(cam.orthographic)
        fxaa.fxaa_flip(renderer._raw, renderer._depth, out, near, far, ortho)
    else:
        renderer.read_colour()
        t.append(time.perf_counter())
        fxaa.flip(renderer._raw, out)
    t.append(time.perf_counter())
    worker.draw_overlay(out, job.frames.overlay[j])
    t.append(time.perf_counter())
    worker.write_all(pipe[1], out.data)
    _render_pool._read_into(pipe[0], memoryview(np.empty_like(out)).cast("B"))
    t.append(time.perf_counter())
    return list(np.diff(t))


def parts(result) -> None:
    """Prints `PARTS` per frame in one process (this one: it renders here), per antialiasing."""
    pipe = os.pipe()
    _render_pool._set_pipe_size(pipe[1])
    for aa in worker.ANTIALIAS:
        job = video._job(result, 640, 480, 30.0, 1.0, False, True, None, aa)
        data, out = mujoco.MjData(job.view.model), np.empty((480, 640, 3), np.uint8)
        with worker.Offscreen(job.view.model, 640, 480, job.view.camera, aa) as r:
            for j in range(job.frames.time.size):  # warm-up pass
                _frame_parts(r, job, j, data, out, pipe)
            rows = [_frame_parts(r, job, j, data, out, pipe) for j in range(job.frames.time.size)]
        med = 1000 * np.median(rows, axis=0)
        cells = "  ".join(f"{n} {v:.2f}" for n, v in zip(PARTS, med, strict=True))
        print(f"parts {aa} ms/frame: {cells}  total {med.sum():.1f}")


def grid(result) -> None:
    """Prints `grid` (see the module): the floor's grid, MuJoCo's and the video's."""
    for aa in worker.ANTIALIAS:
        frames, ms = {}, {}
        for name, cells in (("MuJoCo's grid", None), ("video's grid", worker.PLANE_CELLS)):
            job = video._job(result, 640, 480, 30.0, 1.0, False, False, None, aa)
            m, f = job.view.model, job.frames
            data, out = mujoco.MjData(m), np.empty((480, 640, 3), np.uint8)
            with worker.Offscreen(m, 640, 480, job.view.camera, aa, plane_cells=cells) as r:
                seconds, shown = [], []
                for rep in range(2):  # a warm-up pass, then the timed one
                    for j in range(f.time.size):
                        data.time, data.qpos[:], data.qvel[:] = f.time[j], f.qpos[j], f.qvel[j]
                        mujoco.mj_forward(m, data)
                        t0 = time.perf_counter()
                        r.render(data, False, out)
                        if rep:
                            seconds.append(time.perf_counter() - t0)
                            shown.append(out.copy())
            frames[name], ms[name] = np.stack(shown).astype(float), 1000 * np.median(seconds)
        a, b = frames.values()
        err = np.abs(a - b)
        psnr = 10 * np.log10(255**2 / np.mean(err**2))
        times = ", ".join(f"{k} {v:.1f} ms/frame" for k, v in ms.items())
        print(
            f"grid {aa}: {times}; PSNR {psnr:.2f} dB, {(err.max(-1) > 0).mean():.2%} of the "
            f"pixels differ, {(err.max(-1) > 2).mean():.4%} by more than 2, at most {err.max():.0f}"
        )


def features(result) -> None:
    """Prints the CPU time of ``mjr_render`` per frame with each scene feature off or on.

    One process, Mesa's rasteriser threads off (``LP_NUM_THREADS=0``, set before its first
    context: run this alone) so that CPU time is the rendering's own; one sample per pixel.
    """
    job = video._job(result, 640, 480, 30.0, 1.0, False, False, None, "none")
    flags = mujoco.mjtRndFlag
    cases = {"as rendered": {}, "no reflection": {flags.mjRND_REFLECTION: 0},
             "no skybox": {flags.mjRND_SKYBOX: 0}, "no haze": {flags.mjRND_HAZE: 0},
             "shadows": {flags.mjRND_SHADOW: 1}}  # fmt: skip
    m = job.view.model
    data = mujoco.MjData(m)
    with worker.Offscreen(m, 640, 480, job.view.camera, "none") as r:
        defaults = r._scene.flags.copy()
        for name, changes in [("warm-up", {}), *cases.items()]:
            cpu = []
            for j in range(job.frames.time.size):
                data.qpos[:] = job.frames.qpos[j]
                mujoco.mj_forward(m, data)
                mujoco.mjv_updateScene(m, data, r._option, None, r._camera, 7, r._scene)
                r._scene.flags[:] = defaults
                r._scene.flags[flags.mjRND_SHADOW] = 0
                for flag, value in changes.items():
                    r._scene.flags[flag] = value
                c0 = time.process_time()
                mujoco.mjr_render(r._rect, r._scene, r._con)
                mujoco.mjr_readPixels(r._raw, None, r._rect, r._con)
                cpu.append(time.process_time() - c0)
            if name != "warm-up":
                print(f"features {name}: {1000 * np.median(cpu):.1f} ms CPU/frame")


def encoder(result) -> None:
    """Prints ffmpeg's CPU time per frame for mediapy's default settings and the video's."""
    frames = np.stack(list(video.render_frames(result)))
    exe = imageio_ffmpeg.get_ffmpeg_exe()
    settings = {
        "mediapy default (medium, qp 20)": ["-qp", "20"],
        "video (superfast, qp 18)": ["-qp", "18", "-preset", "superfast"],
    }
    for name, args in settings.items():
        cmd = [exe, "-v", "error", "-f", "rawvideo", "-pix_fmt", "rgb24", "-s", "640x480",
               "-r", "30", "-i", "-", "-an", "-vcodec", "h264", "-pix_fmt", "yuv420p", *args,
               "-f", "mp4", "-y", os.devnull]  # fmt: skip
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        subprocess.run(cmd, input=frames.tobytes(), check=True)
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        cpu = after.ru_utime + after.ru_stime - before.ru_utime - before.ru_stime
        print(f"encoder {name}: {1000 * cpu / len(frames):.1f} ms CPU/frame")


def start(result) -> None:
    """Prints the seconds to the first frame, forked and fresh render processes."""
    for method in ("fork", "spawn"):
        job = video._job(result, 640, 480, 30.0, 1.0, False, True, None, "fxaa")
        t0 = time.perf_counter()
        frames = _render_pool.ordered_frames(job, 2, method)
        next(frames)
        first = time.perf_counter() - t0
        frames.close()
        print(f"start {method}: first frame after {first:.2f} s")


def look(result) -> None:
    """Prints PSNR and mean absolute error of "fxaa" and "none" against "msaa"."""
    frames = {
        aa: np.stack(list(video.render_frames(result, overlay=False, antialias=aa))).astype(float)
        for aa in worker.ANTIALIAS
    }
    silhouettes = (frames["none"] != frames["msaa"]).any(-1)
    for aa in ("fxaa", "none"):
        err = np.abs(frames[aa] - frames["msaa"])
        psnr = 10 * np.log10(255**2 / np.mean(err**2))
        print(
            f"look {aa}: PSNR {psnr:.2f} dB, mean abs error {err.mean():.4f}, on the "
            f"{silhouettes.mean():.1%} silhouette pixels {err[silhouettes].mean():.2f}"
        )


def main(which: str) -> None:
    """Prints the figures (``features``: the scene features' cost, alone, see `features`)."""
    gait = bench_replay._demo_gait()
    result = replay.replay(gait.trajectory, options=replay.ReplayOptions(steps=10))
    print(f"load average {os.getloadavg()[0]:.2f}, {os.cpu_count()} cores")
    if which == "features":
        features(result)
        return
    start(result)  # first: parts() opens an EGL display here, after which no child is forked
    look(result)
    encoder(result)
    parts(result)
    grid(result)


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "all")
