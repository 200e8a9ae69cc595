"""The render processes of one video, and their frames back in order (`replay.video`'s engine).

`Pool` starts ``count`` processes of `replay._video_worker` for a `View`, each with its own
OpenGL context, set up and ready before the video's states exist (`replay.video.Renderers`
starts them ahead of a replay); `Pool.frames` sends them the video's `Frames`, hands each the
next frame numbers as it finishes the previous ones (at most
`DEPTH` asked ahead, so a process that started late or runs on a busier core simply renders
fewer frames), and yields the frames in their order, holding at most `AHEAD` frames per process
that arrived before their turn. When the generator ends, fails or is closed early, every process
is stopped and reaped: none is left behind, running or as a zombie.

Start method (`start_method`): a child forked from this process (``"fork"``) has mujoco, numpy,
numba (with the compiled `replay.fxaa` kernel) and Pillow loaded already; a fresh interpreter
(``"spawn"``) has to import them and load the kernel from numba's cache. On the demo (2 cores,
llvmpipe) the first frame comes 0.4-0.6 s after the call when forked (the EGL context, MuJoCo's
context with its textures, 0.3 s of it mostly Mesa compiling its shaders, and the first frame)
and 1.5-2 s from fresh interpreters. Fork is used only where it is safe: on Linux, with the EGL
backend, and while no OpenGL driver is loaded in this process (`gl_driver_loaded`: a child of
a process that has initialised EGL deadlocks in Mesa's driver, measured). The parent never
renders, so a video after a video still forks. The forked child closes every descriptor it
inherited but its own two pipes (another worker's pipe or ffmpeg's stdin held open by a child
would keep the reader of that pipe waiting), sends its stdout to stderr through fresh stream
objects, ignores Ctrl-C (the parent stops it), never collects the parent's garbage
(``gc.freeze``), touches no lock another thread of the parent may hold (it writes to its pipes
with ``os.write``, runs no BLAS and no numba threading layer, compiles nothing) and ends with
``os._exit``. Python 3.12+ warns about forking a process that has threads (Rerun's, the
progress display's); that warning is silenced here because of these guarantees. The fresh
interpreter imports `replay._video_worker` without ``replay/__init__`` (which imports the whole
replay engine) and receives the model pickled (``pickle.dumps(MjModel)``, 5 MB for aoustin7's
scene with its skybox).
"""

from __future__ import annotations

import collections
import contextlib
import dataclasses
import gc
import os
import pickle
import re
import selectors
import signal
import subprocess
import sys
import time
import warnings
from collections.abc import Iterator
from pathlib import Path

import mujoco
import numpy as np

from replay import _video_worker as worker

__all__ = [
    "AHEAD",
    "DEPTH",
    "Pool",
    "default_workers",
    "gl_driver_loaded",
    "ordered_frames",
    "start_method",
]

DEPTH = 2  # frames asked of a process ahead of its answers
AHEAD = 4  # frames per process that may arrive before their turn
_PIPE_BYTES = 1 << 20  # a frame pipe's capacity: a whole 640x480 frame fits (Linux)
_REAP_S = 5.0  # a process that does not end this long after its pipes closed is killed
_STALL_S = 120.0  # no frame from any process for this long: the render is given up
_BOOT = (
    "import sys, types\n"
    "package = types.ModuleType('replay')\n"
    "package.__path__ = [sys.argv[1]]\n"
    "sys.modules['replay'] = package\n"
    "from replay import _video_worker\n"
    "_video_worker.main(sys.argv[2:])\n"
)
_DRIVERS = re.compile(r"_dri\.so|libnvidia-(egl|gl)core|libOSMesa")  # loaded once GL is initialised
_ERRORS: dict[str, type[BaseException]] = {
    "FatalError": mujoco.FatalError,
    "ImportError": ImportError,
    "ModuleNotFoundError": ImportError,
    "OSError": OSError,
    "FileNotFoundError": OSError,
    "RuntimeError": RuntimeError,
    "ValueError": ValueError,
    "MemoryError": MemoryError,
}


def default_workers() -> int:
    """Two render processes, or one on a single core (the cores this process may use)."""
    try:
        cores = len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        cores = os.cpu_count() or 1
    return max(1, min(2, cores))


def gl_driver_loaded() -> bool:
    """Whether an OpenGL driver is mapped into this process (Linux).

    EGL loads its driver (Mesa's ``*_dri.so``, NVIDIA's ``libnvidia-eglcore``) when a display
    is initialised: by `mujoco.Renderer`, by ``import dm_control.mujoco`` (which
    ``gaitsim.envs`` imports) under ``MUJOCO_GL=egl``, or by any other renderer.
    """
    try:
        maps = Path("/proc/self/maps").read_text()
    except OSError:
        return True  # unknown: assume it is
    return bool(_DRIVERS.search(maps))


def start_method() -> str:
    """``"fork"`` where forking a render process is safe (see the module), else ``"spawn"``."""
    if not sys.platform.startswith("linux") or not hasattr(os, "fork"):
        return "spawn"
    if not worker.gl_context_class().__module__.startswith("mujoco.egl"):
        return "spawn"  # GLFW or OSMesa: a forked child would share their state
    if gl_driver_loaded():
        return "spawn"  # this process has opened an EGL display: it cannot be forked
    return "fork"


@dataclasses.dataclass
class _Worker:
    """A render process: its id, the write end of its requests, the read end of its frames."""

    pid: int
    requests: int
    frames: int
    process: subprocess.Popen | None = None  # a fresh interpreter's
    pending: collections.deque = dataclasses.field(default_factory=collections.deque)


def _set_pipe_size(fd: int) -> None:
    """Makes a frames pipe hold a whole frame (Linux; elsewhere the default pipe works too)."""
    with contextlib.suppress(ImportError, OSError, AttributeError):
        import fcntl  # POSIX

        fcntl.fcntl(fd, fcntl.F_SETPIPE_SZ, _PIPE_BYTES)


def _pipes() -> tuple[int, int, int, int]:
    """(requests read, requests write, frames read, frames write) descriptors."""
    req_r, req_w = os.pipe()
    out_r, out_w = os.pipe()
    _set_pipe_size(out_w)
    return req_r, req_w, out_r, out_w


def _close_inherited(keep: set[int]) -> None:
    """Closes every descriptor of this (forked) process above stderr but those in ``keep``."""
    for name in os.listdir("/proc/self/fd"):
        fd = int(name)
        if fd > 2 and fd not in keep:
            with contextlib.suppress(OSError):  # the listing's own descriptor, already closed
                os.close(fd)


def _fork(view: worker.View) -> _Worker:
    req_r, req_w, out_r, out_w = _pipes()
    gc.freeze()  # the child never collects (and finalises) the parent's garbage
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", DeprecationWarning)  # see the module docstring
            pid = os.fork()
    except BaseException:
        gc.unfreeze()
        for fd in (req_r, req_w, out_r, out_w):
            os.close(fd)
        raise
    if pid == 0:  # the child
        try:
            signal.signal(signal.SIGINT, signal.SIG_IGN)
            _close_inherited({req_r, out_w})
            os.dup2(2, 1)
            # fresh stream objects: a parent thread may have held the old ones' locks
            sys.stdout = sys.stderr = open(2, "w", buffering=1, closefd=False)  # noqa: SIM115
            worker.serve(view, req_r, out_w)
        finally:
            os._exit(0)
    gc.unfreeze()
    os.close(req_r)
    os.close(out_w)
    return _Worker(pid, req_w, out_r)


def _spawn() -> _Worker:
    req_r, req_w, out_r, out_w = _pipes()
    here = str(Path(worker.__file__).resolve().parent)
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(p for p in sys.path if p))
    try:
        process = subprocess.Popen(
            [sys.executable, "-c", _BOOT, here, str(req_r), str(out_w)],
            pass_fds=(req_r, out_w),
            stdin=subprocess.DEVNULL,
            stdout=2,
            env=env,
        )
    finally:
        os.close(req_r)
        os.close(out_w)
    return _Worker(process.pid, req_w, out_r, process)


def _send(w: _Worker, blob: bytes) -> None:
    """Sends a process a pickled message; a process that died already says why later."""
    with contextlib.suppress(BrokenPipeError):
        worker.write_blob(w.requests, blob)


def _read_into(fd: int, view: memoryview) -> bool:
    """Fills ``view`` from ``fd``; False at the end of the stream."""
    while view.nbytes:
        got = os.readv(fd, [view])
        if not got:
            return False
        view = view[got:]
    return True


def _error(w: _Worker, size: int) -> BaseException:
    """The exception a render process sent (its type when it is one the callers expect)."""
    text = worker.read_exact(w.frames, size) or b"\n"
    kind, _, message = text.decode(errors="replace").partition("\n")
    name = kind.rpartition(".")[2]
    if name in _ERRORS:
        return _ERRORS[name](message)
    return RuntimeError(f"{name}: {message}")


def _ended(w: _Worker) -> RuntimeError:
    return RuntimeError(f"the video's render process {w.pid} ended before sending its frames")


class Pool:
    """Render processes set up for one `View`, started now, for one video (see the module).

    The processes open their OpenGL contexts and draw a first frame while the caller goes on
    (a replay, say); `frames` then sends them the video's states and yields its frames. A pool
    renders one video; `close` (or leaving its ``with`` block) stops the processes, whether or
    not they rendered anything.
    """

    def __init__(self, view: worker.View, count: int, start: str | None = None) -> None:
        if isinstance(count, bool) or not isinstance(count, int) or count < 1:
            raise ValueError(f"count must be an integer >= 1 (render processes), got {count!r}")
        self.view = view
        self._workers: list[_Worker] = []
        self._used = False
        start = start or start_method()
        try:
            worker.prepare(view.antialias, view.height)
            if start == "fork":
                for _ in range(count):
                    self._workers.append(_fork(view))
            else:
                for _ in range(count):
                    self._workers.append(_spawn())
                blob = pickle.dumps(view, protocol=pickle.HIGHEST_PROTOCOL)
                for w in self._workers:
                    _send(w, blob)
        except BaseException:
            self.close()
            raise

    def __enter__(self) -> Pool:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _ask(self, asked: int, limit: int) -> int:
        """Asks idle processes for the next frames below ``limit``; returns the next unasked."""
        for w in self._workers:
            while len(w.pending) < DEPTH and asked < limit:
                try:
                    os.write(w.requests, worker.REQUEST.pack(asked))
                except BrokenPipeError:
                    break  # it ended: its frames pipe says why
                w.pending.append(asked)
                asked += 1
        return asked

    def _receive(self, w: _Worker) -> tuple[int, np.ndarray]:
        head = worker.read_exact(w.frames, worker.HEADER.size)
        if head is None:
            raise _ended(w)
        j, size = worker.HEADER.unpack(head)
        if j == worker.ERROR:
            raise _error(w, size)
        frame = np.empty((self.view.height, self.view.width, 3), dtype=np.uint8)
        if size != frame.nbytes or not _read_into(w.frames, memoryview(frame).cast("B")):
            raise _ended(w)
        w.pending.remove(j)
        return j, frame

    def frames(self, frames: worker.Frames) -> Iterator[np.ndarray]:
        """Yields the frames of ``frames`` in order, each a new array (see the module).

        Raises:
            RuntimeError: the pool was used for a video already, or is closed.
        """
        if self._used or not self._workers:
            raise RuntimeError("a render pool renders one video: start another for this one")
        self._used = True
        blob = pickle.dumps(frames, protocol=pickle.HIGHEST_PROTOCOL)
        for w in self._workers:
            _send(w, blob)
        n = frames.time.size
        window = AHEAD * len(self._workers)
        done: dict[int, np.ndarray] = {}
        asked = 0
        with selectors.DefaultSelector() as selector:
            for w in self._workers:
                selector.register(w.frames, selectors.EVENT_READ, w)
            for j in range(n):
                while j not in done:
                    asked = self._ask(asked, min(n, j + window))
                    ready = selector.select(_STALL_S)
                    if not ready:
                        raise RuntimeError(f"no video frame rendered in {_STALL_S:g} s")
                    for key, _ in ready:
                        k, frame = self._receive(key.data)
                        done[k] = frame
                yield done.pop(j)

    def close(self) -> None:
        """Stops and reaps every process (closing its pipes ends it after its current frame)."""
        for w in self._workers:
            for fd in (w.requests, w.frames):
                with contextlib.suppress(OSError):
                    os.close(fd)
        deadline = time.monotonic() + _REAP_S
        for w in self._workers:
            _reap(w, deadline)
        self._workers = []


def _reap(w: _Worker, deadline: float) -> None:
    """Waits for a render process to end (killing it after ``deadline``), leaving no zombie."""
    if w.process is not None:
        try:
            w.process.wait(timeout=max(0.0, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            w.process.kill()
            w.process.wait()
        return
    try:
        while time.monotonic() < deadline:
            if os.waitpid(w.pid, os.WNOHANG)[0]:
                return
            time.sleep(0.005)
        os.kill(w.pid, signal.SIGKILL)
        os.waitpid(w.pid, 0)
    except (ChildProcessError, ProcessLookupError):
        pass  # already reaped (SIGCHLD ignored by the caller)


def ordered_frames(job: worker.Job, workers: int, start: str | None = None) -> Iterator[np.ndarray]:
    """Yields the frames of ``job`` in order, rendered by ``workers`` processes (see the module).

    Args:
        job: what to render.
        workers: the number of render processes (at most one per frame is started).
        start: ``"fork"`` or ``"spawn"``; default `start_method`.

    Yields:
        Each frame, (height, width, 3) uint8, a new array.
    """
    pool = Pool(job.view, max(1, min(workers, job.frames.time.size)), start)
    try:
        yield from pool.frames(job.frames)
    finally:
        pool.close()
