"""replay: online physics replay of a gait in MuJoCo (the online layer above `gaitsim`).

`replay.replay(trajectory, steps=10)` tracks a `gaitsim.trajectory.GaitTrajectory` under
contact-consistent computed torque with impulsive velocity resets at the actual touchdowns and
judges the reference and the measured run with `gaitsim.checks`. It imports `gaitsim`; `gaitsim`
never imports it.
"""

from replay.controller import ComputedTorque, Gains, default_gains
from replay.reset import ResetRecord
from replay.sim import ReplayOptions, ReplayResult, replay

__all__ = [
    "ComputedTorque",
    "Gains",
    "ReplayOptions",
    "ReplayResult",
    "ResetRecord",
    "default_gains",
    "replay",
]
