"""The embedded default job behind ``gaitsim demo``.

Until the physics replay lands, the demo lists the models and measures, in MuJoCo, the arm
pendulum period of each model that has shoulder joints against the closed form of Kaddar
eq. (22). The replay issue turns this into the end-to-end run: the optimal ballistic gait of
``aoustin7`` generated, replayed 10 steps, checked, logged to Rerun and rendered to video.
"""

from __future__ import annotations

import sys

from gaitsim import models, pendulum

__all__ = ["run"]

_CASES = (
    ("aoustin7", {"params_set": "winter"}),
    ("aoustin7", {"params_set": "printed"}),
    ("aoustin7", {"params_set": "decimal"}),
    ("kaddar9", {"arms": "active"}),
    ("kaddar9", {"arms": "passive", "k": 4.8}),
)


def run(*, out=None) -> int:
    """Runs the demo, printing to ``out``; returns 0 when every measured period is within 0.5 %."""
    out = out or sys.stdout
    from gaitsim.cli import main as cli_main

    cli_main(["models"], out=out)
    print("\nArm pendulum, trunk held fixed: MuJoCo simulation vs Kaddar eq. (22)", file=out)
    ok = True
    for name, variant in _CASES:
        biped = models.load_model(name, **variant)
        expected = models.summary(biped)["arm_period"]
        measured = pendulum.measure_arm_period(biped)
        err = measured / expected - 1.0
        ok &= abs(err) < 5e-3
        label = ",".join(f"{k}={v}" for k, v in variant.items())
        print(
            f"  {name:<9} {label:<22} simulated {measured:.4f} s"
            f"  formula {expected:.4f} s  ({err:+.2e})",
            file=out,
        )
    print(
        "\nNext (physics replay issue): generate the optimal ballistic gait of aoustin7 at"
        " L = 0.45 m, T = 0.5 s, replay it 10 steps in MuJoCo under computed torque with impulsive"
        " resets, check every contact condition, and write runs/demo/run.rrd and run.mp4.",
        file=out,
    )
    return 0 if ok else 1
