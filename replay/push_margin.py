"""Robustness margin of a gait: the largest horizontal trunk push it survives.

`push_margin(trajectory, options)` pushes the trunk (`replay.perturb.Perturbation`'s
``push_impulse``, applied by the engine through `replay.perturb.apply_push`) at a fraction
``push_phase`` of one step (default: the middle of the single support of step 1,
`mid_single_support`) and asks whether the copy
survives the rest of the replay: it completes every remaining step without a fall, a missed
touchdown or impact, or a diverging simulation (`replay.batch.CopyResult.survived`; the
per-sample checks are not part of survival).

It runs a ladder of pushes forward and backward (``ladder``, N*s, plus the unpushed copy) as one
batch of copies (`replay.batch.replay_batch`), then refines each direction's bracket (the
largest rung survived below the first rung that failed) by rounds of ``split`` evenly spaced
pushes per direction, both directions in one batch per round, until the bracket is at most
``max(abs_tol, rel_tol * lower)`` wide. The margin of a direction is the lower end of its
bracket: every push tried up to it survived. A gait that survives the ladder's largest rung
reports that rung with ``bounded`` False.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Sequence
from typing import Any

import numpy as np

from gaitsim.errors import TrajectoryError
from gaitsim.trajectory import GaitTrajectory
from replay.batch import replay_batch
from replay.perturb import Perturbation
from replay.sim import resolved

__all__ = ["LADDER", "PushMargin", "mid_single_support", "push_margin"]

LADDER = (0.5, 1.0, 2.0, 4.0, 8.0, 16.0, 32.0, 64.0, 128.0)  # N*s


@dataclasses.dataclass(frozen=True)
class PushMargin:
    """The push margin of a gait (see the module).

    Attributes:
        forward, backward: the largest push survived in each direction, N*s (>= 0; None when
            the unpushed replay does not survive, so no margin is defined).
        forward_failed, backward_failed: the smallest push tried that failed, N*s (None: none
            failed up to the ladder's largest rung).
        resolution: the widest final bracket (failed - survived) of the two directions, N*s.
        push_step: the step pushed.
        push_phase: the fraction of that step at which the push acts.
        steps: steps of each replay.
        steps_after_push: whole steps after the pushed one that a survivor completes.
        controller: the controller of the replays.
        copies: replays run in all.
        rounds: batches run (the ladder and each refinement round).
        wall_time: s (kept out of `to_json`, so identical inputs give identical reports).
    """

    forward: float | None
    backward: float | None
    forward_failed: float | None
    backward_failed: float | None
    resolution: float
    push_step: int
    push_phase: float
    steps: int
    steps_after_push: int
    controller: str
    copies: int
    rounds: int
    wall_time: float = 0.0

    def to_json(self) -> dict[str, Any]:
        """JSON data, without the wall time."""
        out = dataclasses.asdict(self)
        out.pop("wall_time")
        out["unit"] = "N*s"
        out["bounded"] = self.forward_failed is not None and self.backward_failed is not None
        return out

    def text(self) -> str:
        """``push margin: forward 36 N*s, backward 21 N*s (+- 1, mid step 1, 8 steps after)``."""
        if self.forward is None:
            return "push margin: none (the unpushed replay does not survive)"

        def one(v: float, failed: float | None) -> str:
            return f"{v:.3g} N*s" if failed is not None else f">= {v:.3g} N*s"

        return (
            f"push margin: forward {one(self.forward, self.forward_failed)}, backward"
            f" {one(self.backward, self.backward_failed)} (resolution {self.resolution:.2g} N*s,"
            f" at {self.push_phase:g} of step {self.push_step}, {self.steps_after_push} steps"
            " after)"
        )


def _survived(trajectory, pushes, options, push_step, push_phase, nthread) -> list[bool]:
    perts = [
        Perturbation(push_impulse=float(p), push_step=push_step, push_phase=push_phase)
        for p in pushes
    ]
    run = replay_batch(
        trajectory,
        perts,
        steps=options.steps,
        friction=options.friction,
        gains=options.gains,
        clock=options.clock,
        nthread=nthread,
        control_every=options.control_every,
        controller=options.controller,
        reanchor=options.reanchor,
        timestep=options.timestep,
        contact_timeconst=options.contact_timeconst,
        wbc_weights=options.wbc_weights,
        seat=options.seat,
    )
    return [c.survived for c in run.copies]


def mid_single_support(trajectory: GaitTrajectory) -> float:
    """The middle of the reference step's longest single support, as a fraction of the step.

    0.5 when the step has no single support phase.
    """
    t0, t1 = float(trajectory.t[0]), float(trajectory.t[-1])
    single = [p for p in trajectory.phases if p.kind == "single_support"]
    if not single or t1 <= t0:
        return 0.5
    ph = max(single, key=lambda p: p.t1 - p.t0)
    return float(np.clip((0.5 * (ph.t0 + ph.t1) - t0) / (t1 - t0), 0.0, 1.0))


def _bracket(pushes: Sequence[float], ok: Sequence[bool], lo: float, hi: float | None):
    """The new (survived, failed) bracket of one direction from pushes tried in it (ascending)."""
    for p, s in zip(pushes, ok, strict=True):
        if not s:
            return lo, p
        lo = p
    return lo, hi


def push_margin(
    trajectory: GaitTrajectory,
    options: Any,
    *,
    push_step: int | None = None,
    push_phase: float | None = None,
    ladder: Sequence[float] = LADDER,
    rel_tol: float = 0.05,
    abs_tol: float = 0.5,
    split: int = 3,
    nthread: int = 0,
    unpushed: bool | None = None,
) -> PushMargin:
    """The largest trunk push (N*s) forward and backward that the gait survives.

    Args:
        trajectory: the gait.
        options: the `replay.ReplayOptions` of the replays (steps, friction, gains, clock,
            controller, control decimation; the reset is ``ideal``, the batch's only one).
        push_step: the step pushed (default: 1, or 0 for a one-step replay).
        push_phase: fraction of that step at which the push acts (default:
            `mid_single_support`).
        ladder: the first pushes tried in each direction, N*s, > 0 and ascending.
        rel_tol: relative resolution: the refinement ends when a bracket is at most
            ``max(abs_tol, rel_tol * survived)`` wide.
        abs_tol: absolute resolution, N*s (see ``rel_tol``).
        split: pushes per direction in each refinement round (>= 1; 1 is a bisection).
        nthread: threads of the batch (0: all cores).
        unpushed: whether the unpushed replay under ``options`` survived, when the caller
            knows it (a `replay.replay` run is bit-identical to the unpushed copy); False
            returns the undefined margin without running any copy.

    Raises:
        TrajectoryError: a ``pulse`` reset, a push step outside the run, or a bad ladder.
    """
    t0 = time.perf_counter()
    options = resolved(options, trajectory)  # the report names the controller "auto" chose
    steps = int(options.steps)
    if push_step is None:
        push_step = 1 if steps > 1 else 0
    if options.reset != "ideal":
        raise TrajectoryError("the push margin runs batched replays, which reset 'ideal' only")
    if not 0 <= push_step < steps:
        raise TrajectoryError(f"push_step must be a step of the run, 0 .. {steps - 1}")
    ladder = [float(p) for p in ladder]
    if not ladder or any(p <= 0 for p in ladder) or ladder != sorted(ladder):
        raise TrajectoryError(f"ladder must hold ascending pushes > 0 N*s, got {ladder}")
    if split < 1 or not (rel_tol >= 0 and abs_tol > 0):
        raise TrajectoryError("split must be >= 1, abs_tol > 0 and rel_tol >= 0")
    if push_phase is None:
        push_phase = mid_single_support(trajectory)
    run = (options, push_step, push_phase, nthread)
    if unpushed is False:
        ok, copies, rounds = [False], 0, 0
    else:
        ok = _survived(trajectory, [0.0, *ladder, *(-p for p in ladder)], *run)
        copies, rounds = 1 + 2 * len(ladder), 1
    n = len(ladder)
    brackets = None
    if ok[0]:
        brackets = [
            _bracket(ladder, ok[1 : 1 + n], 0.0, None),
            _bracket(ladder, ok[1 + n :], 0.0, None),
        ]

        def wide(b) -> bool:
            return b[1] is not None and b[1] - b[0] > max(abs_tol, rel_tol * b[0])

        while any(wide(b) for b in brackets):
            tries = [
                list(np.linspace(b[0], b[1], split + 2)[1:-1]) if wide(b) else [] for b in brackets
            ]
            got = _survived(trajectory, [*tries[0], *(-p for p in tries[1])], *run)
            k = len(tries[0])
            brackets = [
                _bracket(tries[0], got[:k], *brackets[0]) if tries[0] else brackets[0],
                _bracket(tries[1], got[k:], *brackets[1]) if tries[1] else brackets[1],
            ]
            copies, rounds = copies + len(got), rounds + 1
    widths = [b[1] - b[0] for b in brackets or [] if b[1] is not None]
    return PushMargin(
        forward=None if brackets is None else float(brackets[0][0]),
        backward=None if brackets is None else float(brackets[1][0]),
        forward_failed=None
        if brackets is None or brackets[0][1] is None
        else float(brackets[0][1]),
        backward_failed=None
        if brackets is None or brackets[1][1] is None
        else float(brackets[1][1]),
        resolution=float(max(widths, default=0.0)),
        push_step=int(push_step),
        push_phase=float(push_phase),
        steps=steps,
        steps_after_push=steps - push_step - 1,
        controller=options.controller,
        copies=copies,
        rounds=rounds,
        wall_time=time.perf_counter() - t0,
    )
