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


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        value = getattr(importlib.import_module(_LAZY[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'replay' has no attribute {name!r}")
