"""Model-based checks of a reference gait, before any simulation (the same `gaitsim.checks`).

Every sample is evaluated in one reused `mujoco.MjData`.
"""

from __future__ import annotations

import mujoco
import numpy as np

from gaitsim import checks, dynamics, models
from gaitsim.trajectory import GaitTrajectory

__all__ = ["check_reference"]

_ROUNDING = 1e-9  # m
#: a reaction put on its cone or at zero by an optimiser, judged to its tolerance: this share of
#: the body weight (0.43 mN on kaddar9), the tolerance the kaddar9 optimiser's fine-grid
#: re-check grants its scaled constraints (`gaitsim.gaits.cyclic.fine_check`), so that the two
#: checks of the same forces agree (at 1e-9 N they did not: a consistent bound-arm optimum at
#: 2.2 m/s, on its cone at the nodes, leaves it by 4.7e-8 N between them)
_FORCE_TOL_SHARE = 1e-6
_IMPACT_ROUNDING = 1e-7  # N*s and m/s: a passive impact's impulses and take-off, to rounding


def check_reference(
    trajectory: GaitTrajectory, biped: models.Biped, *, mu: float
) -> list[checks.CheckResult]:
    """Checks one step of the reference.

    Checks the reference contact forces (unilateral, friction), swing clearance by forward
    kinematics, the impulsive reactions and take-off of each reset and each passive impact
    (the feet of a ``takeoff`` event at its instant leave), and joint/torque limits. When the
    trajectory has no reference forces, they are recomputed by contact-consistent inverse
    dynamics.
    """
    src = "reference"
    out: list[checks.CheckResult] = []
    t = trajectory.t
    d = mujoco.MjData(biped.model)  # one MjData for every sample below
    f_tol = _FORCE_TOL_SHARE * biped.total_mass * 9.81  # N

    def at(q: np.ndarray, v: np.ndarray | None = None) -> mujoco.MjData:
        d.qpos[:] = q
        d.qvel[:] = 0.0 if v is None else v
        mujoco.mj_forward(biped.model, d)
        return d

    for ph in trajectory.phases:
        mask = (t >= ph.t0) & (t <= ph.t1)
        solved = None  # (samples, contacts, 2): one inverse dynamics per sample for every site
        for site in ph.contacts:
            f = None
            if trajectory.contact_forces is not None and site in trajectory.contact_forces:
                f = np.asarray(trajectory.contact_forces[site])[mask]
            if f is None:
                if solved is None:
                    solved = np.array(
                        [
                            dynamics.inverse_dynamics(biped, at(q, v), a, ph.contacts, mu=mu).forces
                            for q, v, a in zip(
                                trajectory.qpos[mask],
                                trajectory.qvel[mask],
                                trajectory.qacc[mask],
                                strict=True,
                            )
                        ]
                    ).reshape(int(mask.sum()), len(ph.contacts), 2)
                f = solved[:, ph.contacts.index(site)]
            on = {"source": src, "step": 0, "tol": f_tol, "contact": site}
            out.append(checks.unilateral(t[mask], f[:, 1], **on))
            out.append(checks.friction_cone(t[mask], f, mu=mu, **on))
        # clearance of the feet that are not in contact, interior samples of the phase
        sides = {biped.side_of(s) for s in ph.contacts}
        free = [s for s in biped.all_contact_sites if biped.side_of(s) not in sides]
        if free:
            idx = np.flatnonzero(mask)[1:-1]
            heights = []
            sids = [biped.model.site(s).id for s in free]
            for i in idx:
                heights.append(min(at(trajectory.qpos[i]).site_xpos[sid][2] for sid in sids))
            out.append(
                checks.clearance(
                    t[idx],
                    np.array(heights),
                    source=src,
                    step=0,
                    tol=_ROUNDING,  # a foot that just took off is at the floor, to rounding
                    contact=",".join(free),
                )
            )
    for ev in trajectory.events:
        if ev.kind not in ("impulsive_reset", "impact"):
            continue
        imp = {k: np.asarray(v) for k, v in ev.data.items() if k.startswith("ground_")}
        if not imp:
            imp = {k: np.asarray(v) for k, v in ev.data.items() if k.startswith("impulse_")}
        # a passive impact's reaction and take-off were found by an optimiser: judged to its
        # rounding (an impulse or a take-off velocity on its bound at 0, to 1e-7)
        tol = 1e-9 if ev.kind == "impulsive_reset" else _IMPACT_ROUNDING
        if imp:
            out.append(checks.impulsive_unilateral(ev.t, imp, source=src, step=0, tol=tol))
            out.append(checks.impulsive_friction(ev.t, imp, mu=mu, source=src, step=0, tol=tol))
        # the feet that leave: an impulsive reset's hind foot, a passive impact's take-off event
        if ev.kind == "impulsive_reset":
            leaving = list(ev.contacts[1:])
        else:
            at_once = [
                o for o in trajectory.events if o.kind == "takeoff" and abs(o.t - ev.t) <= 1e-9
            ]
            leaving = list(dict.fromkeys(s for o in at_once for s in o.contacts))
        if "qvel_plus" in ev.data and (leaving or ev.kind == "impulsive_reset"):
            i = int(np.argmin(np.abs(t - ev.t)))
            d = at(trajectory.qpos[i], np.asarray(ev.data["qvel_plus"]))
            vz = (
                min(float(dynamics.contact_velocity(biped, d, (s,))[0, 1]) for s in leaving)
                if leaving
                else 0.0
            )
            out.append(
                checks.takeoff(ev.t, vz, source=src, step=0, tol=tol, contact=",".join(leaving))
            )
    out += checks.model_limits(biped, t, trajectory.qpos, trajectory.ctrl, source=src, step=0)
    return out
