"""Robustness of a gait in physics: many perturbed replays, survival versus perturbation size.

Each copy is a replay of the gait on a perturbed simulated biped (the controller keeps the
nominal model): initial-state noise, link-mass and inertia scaling, friction, actuator torque
limits, and a horizontal push of a given impulse at a given phase. All copies of all push sizes
run together in `mujoco.batch` (`replay.batch.replay_batch`: one batched step for every copy,
the computed torque vectorised across the copies, the impulsive resets applied per copy). The
single-run replay `replay.replay` takes the same code path with one simulation, so a copy's
states are bit-identical to `replay.replay` with the same perturbation (an unperturbed copy to
the plain replay).

A copy reports how its run ended (survived, steps completed, the failure, and ``completed`` among
the failed checks when it ended early); the per-sample checks of `replay.replay` (friction cone,
slip, clearance, tracking, limits) are not evaluated in the batch: `run_copy` replays one copy
with all of them.
"""

from __future__ import annotations

import dataclasses
import os
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from gaitsim import jsonio, limits
from gaitsim.atomic import atomic_path
from gaitsim.errors import TrajectoryError
from gaitsim.trajectory import GaitTrajectory
from replay.batch import replay_batch
from replay.perturb import Perturbation
from replay.sim import replay

__all__ = ["plot_path", "robustness", "run_copy", "write_report"]


def run_copy(
    trajectory: GaitTrajectory, steps: int, perturbation: Perturbation, friction: float | None
) -> dict:
    """Replays one perturbed copy with `replay.replay` (every check) and returns its summary."""
    res = replay(trajectory, steps=steps, perturbation=perturbation, friction=friction)
    survived = (not res.fell) and res.steps_completed == steps
    return {
        "survived": bool(survived),
        "steps_survived": int(res.steps_completed),
        "failure": res.failure,
        "failed_checks": sorted({c.name for c in res.failed_checks() if c.source == "simulation"}),
        "perturbation": dataclasses.asdict(perturbation),
    }


def _check_arguments(**kw: Any) -> None:
    """The limits of `gaitsim.limits`, and a push step inside the run (else it never applies)."""
    steps, n, pushes = kw["steps"], kw["n"], kw["pushes"]
    limits.check("steps", steps, field="steps")
    limits.check("copies", n, field="n")
    limits.check("workers", kw["workers"], field="workers", optional=True)
    if isinstance(pushes, str) or not len(pushes):
        raise TrajectoryError("pushes must hold at least one push impulse, N*s")
    if n * len(pushes) > limits.MAX_COPIES:
        raise TrajectoryError(
            f"n x len(pushes) must be at most {limits.MAX_COPIES} copies, got {n} x {len(pushes)}"
        )
    for push in pushes:
        limits.check("push", push, field="push")
    ps = kw["push_step"]
    if isinstance(ps, bool) or not isinstance(ps, int | np.integer):
        raise TrajectoryError(f"push_step must be an integer, got {ps!r}")
    if any(float(p) != 0.0 for p in pushes) and not 0 <= ps < steps:
        raise TrajectoryError(
            f"push_step must be a step of the run, 0 .. {steps - 1} (steps {steps}), got {ps!r}:"
            " a push outside the run is never applied"
        )
    for name in ("push_phase", "mass_scale", "inertia_scale", "qpos_noise", "qvel_noise"):
        limits.check(name, kw[name], field=name)
    limits.check("friction", kw["friction"], field="friction", optional=True)
    limits.check("torque_limit", kw["torque_limit"], field="torque_limit", optional=True)


def plot_path(path: str | os.PathLike[str]) -> Path:
    """The survival plot written beside the JSON report ``path`` (its suffix replaced by .png)."""
    return Path(path).with_suffix(".png")


def robustness(
    trajectory: GaitTrajectory,
    *,
    steps: int = 5,
    pushes: Sequence[float] = (0.0,),
    n: int = 1,
    push_step: int = 1,
    push_phase: float = 0.5,
    mass_scale: float = 1.0,
    inertia_scale: float = 1.0,
    friction: float | None = None,
    torque_limit: float | None = None,
    qpos_noise: float = 0.0,
    qvel_noise: float = 0.0,
    workers: int | None = None,
) -> dict[str, Any]:
    """Replays ``n`` copies per push size in one `mujoco.batch` run and reports survival.

    Args:
        trajectory: the gait (with a cyclic relabelling for several steps).
        steps: steps each copy must complete to survive.
        pushes: horizontal push impulses to try, N*s.
        n: copies per push size; copy i uses noise seed i (the same seeds for every size).
        push_step: step of the push, 0 .. ``steps`` - 1 (a non-zero push outside the run is
            refused: it would never be applied, and the copies would be reported as surviving
            it).
        push_phase: fraction of that step at which the push is applied, in [0, 1).
        mass_scale: factor on the simulated link masses.
        inertia_scale: factor on the simulated link inertias.
        friction: floor friction override, or None.
        torque_limit: actuator torque limit in N*m, or None.
        qpos_noise: initial joint-angle noise, rad.
        qvel_noise: initial joint-rate noise, rad/s.
        workers: threads of the batch (default: the machine's cores).

    Raises:
        TrajectoryError: a number outside its `gaitsim.limits` limit or a push step outside
            the run (checked before any replay).

    Returns:
        The report: per push size the survival rate, mean steps survived and the failing checks,
        the largest push every copy survived, and the timing.
    """
    _check_arguments(**{k: v for k, v in locals().items() if k != "trajectory"})
    t0 = time.perf_counter()
    jobs = []
    for push in pushes:
        for i in range(n):
            p = Perturbation(
                mass_scale=mass_scale,
                inertia_scale=inertia_scale,
                torque_limit=torque_limit,
                qpos_noise=qpos_noise,
                qvel_noise=qvel_noise,
                seed=i,
                push_impulse=float(push),
                push_step=push_step,
                push_phase=push_phase,
            )
            jobs.append((float(push), p))
    workers = workers or os.cpu_count() or 1
    run = replay_batch(
        trajectory, [p for _, p in jobs], steps=steps, friction=friction, nthread=workers
    )
    outcomes = [
        {
            "survived": c.survived,
            "steps_survived": c.steps_completed,
            "failure": c.failure,
            "failed_checks": c.failed_checks(),
        }
        for c in run.copies
    ]
    curve = []
    for push in pushes:
        rows = [o for (size, _), o in zip(jobs, outcomes, strict=True) if size == float(push)]
        failures: dict[str, int] = {}
        for o in rows:
            for name in o["failed_checks"]:
                failures[name] = failures.get(name, 0) + 1
        curve.append(
            {
                "push_impulse": float(push),
                "survival_rate": float(np.mean([o["survived"] for o in rows])),
                "mean_steps_survived": float(np.mean([o["steps_survived"] for o in rows])),
                "failed_checks": failures,
                "failures": sorted({o["failure"] for o in rows if o["failure"]}),
            }
        )
    survived_all = [c["push_impulse"] for c in curve if c["survival_rate"] == 1.0]
    wall = time.perf_counter() - t0
    return {
        "steps": steps,
        "copies_per_size": n,
        "push_step": push_step,
        "push_phase": push_phase,
        "perturbation": {
            "mass_scale": mass_scale,
            "inertia_scale": inertia_scale,
            "friction": friction,
            "torque_limit": torque_limit,
            "qpos_noise": qpos_noise,
            "qvel_noise": qvel_noise,
        },
        "curve": curve,
        "largest_push_survived": max(survived_all, key=abs) if survived_all else None,
        "copies": len(jobs),
        "engine": "mujoco.batch",
        "sim_steps": run.sim_steps,
        "sim_steps_per_s": run.sim_steps / wall if wall > 0 else 0.0,
        "wall_time": wall,
        "workers": run.nthread,
    }


def write_report(report: dict[str, Any], path: str | os.PathLike[str]) -> tuple[Path, Path]:
    """Writes the report as JSON and a survival plot (PNG) beside it, both atomically.

    The JSON follows `gaitsim.jsonio` (indent 2, sorted keys; NaN and inf written as null).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    path = Path(path)
    png = plot_path(path)
    if png.absolute() == path.absolute():
        raise TrajectoryError(
            f"the report {str(path)!r} and its plot would be the same file: name it .json"
        )
    jsonio.write_json(path, report)
    fig, ax1 = plt.subplots(figsize=(6, 4))
    x = [c["push_impulse"] for c in report["curve"]]
    ax1.plot(x, [c["survival_rate"] for c in report["curve"]], "o-", label="survival rate")
    ax1.set_xlabel("horizontal push on the trunk [N s]")
    ax1.set_ylabel("survival rate")
    ax1.set_ylim(-0.05, 1.05)
    ax2 = ax1.twinx()
    ax2.plot(x, [c["mean_steps_survived"] for c in report["curve"]], "s--", color="tab:orange")
    ax2.set_ylabel("mean steps survived", color="tab:orange")
    ax1.set_title(f"{report['copies_per_size']} copies per push, {report['steps']} steps")
    fig.tight_layout()
    with atomic_path(png) as tmp:
        fig.savefig(tmp, format="png")
    plt.close(fig)
    return path, png
