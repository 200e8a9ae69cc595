"""The ballistic gait of Aoustin & Formal'skii as a `GaitTrajectory`, and its arm-swing sweep.

One step = a ballistic single support on the left tip over [0, T] followed by the optimal
impulsive double support at T (an ``impulsive_reset`` event); the cyclic relabelling swaps legs
and arms and advances by L, so the replay can chain steps.
"""

from __future__ import annotations

import dataclasses
import time
from typing import Any

import numpy as np

from gaitsim import impulsive, limits, models
from gaitsim.gaits import ballistic
from gaitsim.trajectory import Cyclic, Event, GaitTrajectory, Phase, Provenance

__all__ = ["BallisticGait", "generate_ballistic", "gait_from_solutions"]


@dataclasses.dataclass(frozen=True)
class BallisticGait:
    """The solved step: the trajectory plus both solutions and a JSON-able report."""

    trajectory: GaitTrajectory
    single_support: ballistic.BallisticSolution
    double_support: impulsive.DoubleSupportSolution
    report: dict[str, Any]


def _report(
    step: ballistic.BallisticSolution, ds: impulsive.DoubleSupportSolution
) -> dict[str, Any]:
    return {
        "W": ds.W,
        "single_support": {
            "branch": step.branch,
            "endpoint_residual": step.residual,
            "min_normal_force": step.min_normal_force,
            "min_clearance": step.min_clearance,
            "com_excursion": step.com_excursion,
            "energy_drift": step.energy_drift,
            "admissible": step.admissible,
            "max_friction_ratio": float(
                np.max(np.abs(step.ground_force[:, 0]) / step.ground_force[:, 1])
            ),
            "solver": step.report,
        },
        "double_support": {
            "residual_eqs_4_7": ds.residual,
            "margins": ds.margins,
            "hind_takeoff_velocity": ds.hind_takeoff_velocity,
            "landing_velocity": ds.landing_velocity,
            "friction_ratios": {
                name: float(abs(v[0]) / v[1]) if v[1] > 0 else float("inf")
                for name, v in (
                    ("R1_minus", ds.impulse_R1_minus),
                    ("R2", ds.impulse_R2),
                    ("R2_plus", ds.impulse_R2_plus),
                )
            },
            "options": ds.options,
            "solver": ds.report,
        },
    }


def gait_from_solutions(
    biped: models.Biped,
    step: ballistic.BallisticSolution,
    ds: impulsive.DoubleSupportSolution,
    *,
    parameters: dict[str, Any],
) -> BallisticGait:
    """Packs a solved ballistic step and its double support into a `GaitTrajectory`."""
    stance, swing = f"{step.stance}_tip", ("right_tip" if step.stance == "left" else "left_tip")
    zeros = np.zeros_like(step.ground_force)
    event = Event(
        kind="impulsive_reset",
        t=step.T,
        contacts=(swing, stance),
        data=ds.event_data(),  # the stance tip is the hind one
    )
    report = _report(step, ds)
    traj = GaitTrajectory(
        model=biped.name,
        variant=dict(biped.variant),
        joint_names=biped.joint_names,
        t=step.t,
        qpos=step.qpos,
        qvel=step.qvel,
        qacc=step.qacc,
        ctrl=np.zeros((step.t.size, biped.nu)),
        phases=(Phase(0.0, step.T, "single_support", (stance,)),),
        events=(event,),
        contact_forces={stance: step.ground_force, swing: zeros},
        cyclic=Cyclic(mirror=True, advance_x=step.L),
        provenance=Provenance(
            generator="ballistic", parameters=parameters, costs={"W": ds.W}, solver=report
        ),
    )
    return BallisticGait(trajectory=traj, single_support=step, double_support=ds, report=report)


def double_support(
    biped: models.Biped, step: ballistic.BallisticSolution, **options: Any
) -> impulsive.DoubleSupportSolution:
    """The least-work impulsive double support that closes a ballistic step into a cyclic gait.

    The pre-impulse state is the step's end, the target the mirrored start (the next step's
    relabelled initial velocity); the stance tip is the hind tip and the swing tip lands.
    ``options`` go to `gaitsim.impulsive.solve_double_support` (``mu``, ``approach``,
    ``starts``, ...).
    """
    return impulsive.solve_double_support(
        biped,
        step.qpos[-1],
        step.qvelT,
        biped.mirror(step.qvel0),
        hind=f"{step.stance}_tip",
        landing="right_tip" if step.stance == "left" else "left_tip",
        **options,
    )


def generate_ballistic(
    *,
    params_set: str = "winter",
    L: float = 0.45,
    T: float = 0.5,
    arm_amplitude: float = float(np.radians(36.8)),
    branch: str = "knee-forward",
    mu: float | None = None,
    approach: bool = False,
    starts: int = 32,
    warm_start: ballistic.BallisticSolution | None = None,
) -> BallisticGait:
    """Generates the optimal ballistic step of ``aoustin7``.

    Args:
        params_set: ``winter``, ``printed`` or ``decimal``.
        L: half-step length, m.
        T: single-support duration, s.
        arm_amplitude: a, rad.
        branch: ballistic solution branch (`ballistic.BRANCHES`).
        mu: friction coefficient imposed on the impulsive reactions (None: as the paper).
        approach: require the landing tip to approach the floor before the impact.
        starts: local solves of the double-support minimisation.
        warm_start: neighbouring ballistic solution (continuation).

    Raises:
        gaitsim.limits.LimitError: a number outside its documented limit (`gaitsim.limits`:
            the same rules as the CLI), before any integration starts.
    """
    limits.check("L", L)
    limits.check("T", T)
    limits.check("arm_amplitude_deg", float(np.degrees(arm_amplitude)), field="arm_amplitude (deg)")
    limits.check("mu", mu, optional=True)
    limits.check("starts", starts)
    t0 = time.perf_counter()
    biped = models.load_model("aoustin7", params_set=params_set)
    step = ballistic.solve_ballistic(
        biped, L=L, T=T, arm_amplitude=arm_amplitude, branch=branch, warm_start=warm_start
    )
    ds = double_support(biped, step, mu=mu, approach=approach, starts=starts)
    parameters = {
        "params_set": params_set,
        "L": float(L),
        "T": float(T),
        "arm_amplitude_deg": float(np.degrees(arm_amplitude)),
        "branch": branch,
        "mu": mu,
        "approach": bool(approach),
        "starts": int(starts),
    }
    gait = gait_from_solutions(biped, step, ds, parameters=parameters)
    gait.report["wall_time"] = time.perf_counter() - t0
    return gait
