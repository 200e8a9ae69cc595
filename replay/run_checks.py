"""The per-sample checks of a recorded run (`replay.ReplayResult`): one code for every copy.

`simulation_checks` judges each step's phases (the runs of one held contact set): unilateral
force, friction cone, slip and (flat foot) the ZMP on the feet holding contacts, clearance on a
foot holding none, tracking, the fall, the model's limits, and each reset's impulses and
take-off.
"""

from __future__ import annotations

from typing import Any

import mujoco
import numpy as np

from gaitsim import checks, dynamics, models

__all__ = ["segments", "simulation_checks", "takeoffs"]

_SETTLE = 0.02  # s after a reset during which soft-contact transients are not judged
_SLIP_TOL = 2e-3  # m, stance-tip drift allowed per step
_GRAZE_TOL = 1e-3  # m, how far below z = 0 a swing point may dip (stance-point sinkage)
_FORCE_TOL = 1e-3  # N, friction and unilateral slack for soft contacts
_RMS_TOL = np.radians(1.0)
_MAX_TOL = np.radians(5.0)


def segments(held: list, first: int, last: int) -> list[tuple[int, int, tuple[str, ...]]]:
    """The runs of one contact set among samples ``first:last``: (first, last, contacts) each."""
    out: list[tuple[int, int, tuple[str, ...]]] = []
    for i in range(first, last):
        if out and held[i] == out[-1][2]:
            out[-1] = (out[-1][0], i + 1, out[-1][2])
        else:
            out.append((i, i + 1, held[i]))
    return out


def simulation_checks(
    biped: models.Biped, res: Any, bounds: list, *, mu: float
) -> list[checks.CheckResult]:
    """Checks of the measured run.

    Size: one block per check of the table in `gaitsim.checks`, per phase segment.

    ``bounds`` holds (step, first sample, last sample, phases), the phases as the runs of one
    held contact set, (first, last, contacts) each: the feet holding contacts are judged for
    unilateral force, friction, slip and (flat) the ZMP; a foot holding none for clearance.
    """
    out: list[checks.CheckResult] = []
    src = "simulation"
    dofs = biped.actuated_dofs
    names = [biped.joint_names[d] for d in dofs]
    for k, first, last, phases in bounds:
        if last <= first:
            continue
        sl = slice(first, last)
        t = res.t[sl]
        for j, (a, b, stance) in enumerate(phases):
            ts = res.t[a:b]
            # transients after a reset (a later step) or an impact (a later phase) are not judged
            settle = ts >= ts[0] + _SETTLE if (k or j) else np.ones(ts.size, bool)
            sides = list(dict.fromkeys(biped.side_of(c) for c in stance))
            for side in sides:
                f = res.contact_forces[side][a:b]
                on = {"source": src, "step": k, "tol": _FORCE_TOL, "contact": f"{side} foot"}
                out.append(checks.unilateral(ts[settle], f[settle, 1], **on))
                out.append(checks.friction_cone(ts[settle], f[settle], mu=mu, **on))
            for site in stance:  # the point's force splits a slip's path (`checks.slip_path`)
                x = res.contact_points[site][a:b, 0][settle]
                held = {"step": k, "contact": site, "force": res.point_forces[site][a:b][settle]}
                out.append(checks.no_slip(ts[settle], x, tol=_SLIP_TOL, mu=mu, **held))
            for side in sides:
                foot = biped.contact_sites[side]
                if side in biped.zmp_feet and set(foot) <= set(stance):  # flat: Kaddar (14)
                    ankle_site, heel, toe = biped.zmp_feet[side]
                    ankle = _ankle_x(biped, res.qpos[a:b], ankle_site)
                    z = res.zmp[side][a:b]
                    ok = settle & np.isfinite(z)
                    out.append(
                        checks.zmp(
                            ts[ok],
                            z[ok],
                            ankle[ok],
                            heel=heel,
                            toe=toe,
                            source=src,
                            step=k,
                            tol=1e-4,
                        )
                    )
            for side in ("left", "right"):
                if side in sides or side not in biped.contact_sites:
                    continue
                swing_sites = biped.contact_sites[side]
                heights = np.min(
                    np.stack([res.contact_points[s][a:b, 1] for s in swing_sites]), axis=0
                )
                interior = (ts > ts[0] + _SETTLE) & (np.arange(a, b) < last - 1)
                out.append(
                    checks.clearance(
                        ts[interior],
                        heights[interior],
                        source=src,
                        step=k,
                        tol=_GRAZE_TOL,
                        contact=f"{side} foot",
                    )
                )
        err = res.qpos_ref[sl][:, dofs] - res.qpos[sl][:, dofs]
        out.append(checks.tracking(t, err, rms_tol=_RMS_TOL, max_tol=_MAX_TOL, step=k, names=names))
        hip = res.qpos[sl][:, biped.root_index("z")] + biped.model.body(biped.root_body).pos[2]
        out.append(checks.fall(t, hip, min_height=biped.fall_height, step=k))
        out += checks.model_limits(biped, t, res.qpos[sl], res.ctrl[sl], source=src, step=k)
    if res.fell:
        last = bounds[-1][0] if bounds else 0
        out.append(
            checks.CheckResult(
                "completed",
                src,
                last,
                False,
                float(res.steps_completed),
                -1.0,
                0.0,
                float(res.t[-1]) if res.t.size else 0.0,
                "steps",
                res.failure,
            )
        )
    for r in res.resets:
        imp = {name: np.asarray(v) for name, v in r.ground_impulses.items()}
        if not r.feasible:
            out.append(
                checks.CheckResult(
                    "impulsive_unilateral",
                    src,
                    r.step,
                    False,
                    float("nan"),
                    float("-inf"),
                    0.0,
                    r.time,
                    "N*s",
                    r.detail.splitlines()[0][:200],
                )
            )
            continue
        out.append(checks.impulsive_unilateral(r.time, imp, source=src, step=r.step, tol=1e-9))
        out.append(checks.impulsive_friction(r.time, imp, mu=mu, source=src, step=r.step, tol=1e-9))
        # take-off: the hind contact leaves upward and carries no force in the next step
        d = dynamics.state(biped, r.qpos_after, r.qvel_after)
        hind = biped.contact_sites[biped.side_of(r.hind)]  # every point of the leaving foot
        vz = min(float(dynamics.contact_velocity(biped, d, (s,))[0, 1]) for s in hind)
        # the leaving foot's swing: the next step after a reset that ends a step, the rest of
        # the step after a passive impact within it
        nxt = res.step == (r.step if r.mode == "impact" else r.step + 1)
        side = biped.side_of(r.hind)
        window = nxt & (res.t >= r.time + _SETTLE)
        if window.any():  # up to 80 % of the swing: its own touchdown is not a take-off failure
            t_next = res.t[window]
            window &= res.t <= t_next[0] + 0.8 * (t_next[-1] - t_next[0])
        later = float(np.max(res.contact_forces[side][window, 1])) if window.any() else 0.0
        out.append(
            checks.takeoff(
                r.time,
                vz,
                source=src,
                step=r.step,
                tol=1e-9,
                contact=",".join(hind),
                later_force=later,
                force_tol=_FORCE_TOL,
            )
        )
    return out


def _ankle_x(biped: models.Biped, qpos: np.ndarray, site: str) -> np.ndarray:
    """World x of the ankle site of one foot along ``qpos`` (N, nq), m."""
    data = mujoco.MjData(biped.model)
    out = np.empty(len(qpos))
    sid = biped.model.site(site).id
    for i, q in enumerate(qpos):
        data.qpos[:] = q
        mujoco.mj_kinematics(biped.model, data)
        out[i] = data.site_xpos[sid][0]
    return out


def takeoffs(
    biped: models.Biped, t: np.ndarray, step: np.ndarray, forces: dict, resets: list
) -> list[tuple[int, float]]:
    """First sample after each reset at which the leaving foot carries no normal force."""
    out = []
    for r in resets:
        side = biped.side_of(r.hind)
        swing = (step == r.step) & (t >= r.time) if r.mode == "impact" else step == r.step + 1
        after = np.flatnonzero(swing & (forces[side][:, 1] <= 0.0)) if forces[side].size else []
        if len(after):
            out.append((r.step, float(t[after[0]])))
    return out
