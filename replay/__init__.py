"""replay: online physics replay of a gait in MuJoCo (the online layer above `gaitsim`).

`replay.replay(trajectory, steps=10)` tracks a `gaitsim.trajectory.GaitTrajectory` under
contact-consistent computed torque (planned with MuJoCo's soft contacts wherever more than one
point holds) with impulsive velocity resets and passive impact maps at the actual touchdowns, and
judges the reference and the measured run with `gaitsim.checks`. `replay.write_rrd` logs the
result to a Rerun recording and `replay.render_video` renders it offscreen to an ``.mp4``. It
imports the core of `gaitsim` only (never a generator of `gaitsim.gaits`); of `gaitsim`, only
the application layer `gaitsim.app` imports it (tests/test_layers.py checks both).
"""

from __future__ import annotations

import importlib
import importlib.abc
import importlib.util
import sys
from typing import TYPE_CHECKING, Any

from replay.controller import ComputedTorque, Gains, default_gains
from replay.reset import ResetRecord
from replay.sim import ReplayOptions, ReplayResult, replay
from replay.soft_contact import SoftContactComputedTorque

if TYPE_CHECKING:
    from replay.rerun_log import log_replay, write_rrd
    from replay.video import render_video

__all__ = [
    "ComputedTorque",
    "Gains",
    "ReplayOptions",
    "ReplayResult",
    "ResetRecord",
    "SoftContactComputedTorque",
    "default_gains",
    "log_replay",
    "render_video",
    "replay",
    "write_rrd",
]

# imported on first use: rerun (pyarrow) and mediapy add about a second to `import replay`
_LAZY = {
    "log_replay": "replay.rerun_log",
    "write_rrd": "replay.rerun_log",
    "render_video": "replay.video",
}


def _set_mediapy_ffmpeg(mediapy: Any) -> None:
    """Points `mediapy` at the ffmpeg binary that `imageio-ffmpeg` ships (no system ffmpeg)."""
    import imageio_ffmpeg

    mediapy.set_ffmpeg(imageio_ffmpeg.get_ffmpeg_exe())


class _MediapyFfmpegHook(importlib.abc.MetaPathFinder):
    """Calls `_set_mediapy_ffmpeg` right after `mediapy` is imported, whoever imports it.

    `import mediapy` costs about 2 s, so `import replay` does not import it; this finder (it only
    ever answers for the name ``mediapy``) lets `mediapy.read_video` find ffmpeg in a session that
    imported `replay` first, without the renderer having run.
    """

    def find_spec(self, fullname, path, target=None):  # noqa: D102 (importlib protocol)
        if fullname != "mediapy":
            return None
        sys.meta_path.remove(self)  # find the real spec without us; one import is enough
        spec = importlib.util.find_spec(fullname)
        if spec is None or spec.loader is None:
            return spec
        exec_module = spec.loader.exec_module

        def exec_and_configure(module):
            exec_module(module)
            _set_mediapy_ffmpeg(module)

        spec.loader.exec_module = exec_and_configure
        return spec


if "mediapy" in sys.modules:
    _set_mediapy_ffmpeg(sys.modules["mediapy"])
elif not any(isinstance(f, _MediapyFfmpegHook) for f in sys.meta_path):
    sys.meta_path.insert(0, _MediapyFfmpegHook())


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        value = getattr(importlib.import_module(_LAZY[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'replay' has no attribute {name!r}")
