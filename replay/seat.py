"""The replay's initial state seated on the floor: the held feet's collision geoms on it, not in it.

A reference places its held contact *points* (sites) on the floor. MuJoCo collides the feet's
*geoms*; the bundled models' are spheres whose surface passes through the site, 0.5 mm (kaddar9)
or 5 mm (the point feet) above it in the foot's frame. When the foot is pitched by θ, the sphere's
lowest point lies r (1 − cos θ) below the site: kaddar9's front foot lands toe-up by up to 49°,
its heel sphere 0.17 mm in the floor in the reference's own initial state. On a stiff contact
that is a large initial force (active 2.1 m/s on a 0.625 ms contact: 2.7 kN on the front heel in
the first physics step, 6 body weights) and the heel bounces off; later steps land from the
air and have no such start.

`seat` moves the configuration by the least change in the mass-matrix metric that puts each
held geom's distance to the floor at 0, keeps each held site's x and keeps the height of every
other foot geom within `_NEAR` of the floor (a swing foot just lifting off, the rear heel of a
flat rear foot: moved, they could start in the floor). Velocities are kept. When no held geom
is off by more than `TOLERANCE` the state is left untouched (bit for bit). The roussel4 step
starts with its stance tip's 5 mm sphere 0.14 mm in the floor, aoustin7's 0.16 mm.

Where it matters: on stiff contacts (`ReplayOptions.contact_timeconst` well below the model's),
opt-in (`ReplayOptions.seat`, ``--seat``). On the models' own soft contacts an unseated start's
sub-millimetre penetration is part of the sinkage the stance needs, and seating there held fewer
committed kaddar9 optima (measured: the card).
"""

from __future__ import annotations

from collections.abc import Sequence

import mujoco
import numpy as np

from gaitsim import models

__all__ = ["TOLERANCE", "held_geoms", "seat"]

#: a held geom's distance to the floor left as it is, m
TOLERANCE = 1e-9
_ITERATIONS = 5
_NEAR = 0.001  # m: a foot geom this close to the floor is kept at its height
_DIST_MAX = 0.01  # m: mj_geomDistance's search bound (held geoms are within microns)


def held_geoms(biped: models.Biped, sites: Sequence[str]) -> list[tuple[int, int]]:
    """(site id, collision geom id) of each held contact site.

    The geom is the site's foot geom of the same name (the bundled models), else the foot's
    collision geom whose centre is nearest to the site at the model's reference pose.
    """
    m = biped.model
    d = None
    pairs = []
    for site in sites:
        geoms = (biped.contact_geoms or biped.contact_sites)[biped.side_of(site)]
        sid = m.site(site).id
        if site in geoms:
            pairs.append((sid, m.geom(site).id))
            continue
        if d is None:  # the reference pose, once, and only for a user's feet
            d = mujoco.MjData(m)
            mujoco.mj_kinematics(m, d)
        ids = [m.geom(g).id for g in geoms]
        gap = [np.linalg.norm(d.geom_xpos[g] - d.site_xpos[sid]) for g in ids]
        pairs.append((sid, ids[int(np.argmin(gap))]))
    return pairs


def seat(biped: models.Biped, data: mujoco.MjData, sites: Sequence[str]) -> float:
    """Seats ``data``'s configuration on the floor at the held ``sites``.

    Gauss–Newton on the constraints (held geom distances 0, held sites' x, the heights of the
    other foot geoms at the floor), each step the minimum-norm change in the metric of the
    mass matrix, ``δq = M⁻¹ Aᵀ (A M⁻¹ Aᵀ)⁺ b``. Returns the held geom distance to the floor
    farthest from 0 before, m (negative: in the floor).
    """
    m = biped.model
    floor = m.geom(biped.floor_geom).id
    pairs = held_geoms(biped, sites)
    held = list(dict.fromkeys(g for _, g in pairs))  # one distance per geom (box feet)
    fromto = np.zeros(6)
    jac, mass = np.zeros((3, m.nv)), np.zeros((m.nv, m.nv))
    first = 0.0
    for it in range(_ITERATIONS):
        mujoco.mj_kinematics(m, data)
        mujoco.mj_comPos(m, data)
        dists = [mujoco.mj_geomDistance(m, data, floor, g, _DIST_MAX, fromto) for g in held]
        if it == 0:  # the targets: the sites' x and the other foot geoms at the floor
            first = dists[int(np.argmax(np.abs(dists)))]
            x_held = {sid: float(data.site_xpos[sid][0]) for sid, _ in pairs}
            kept = {  # those in the air are free
                g: float(data.geom_xpos[g][2])
                for g in (m.geom(n).id for n in biped.all_contact_geoms)
                if g not in held
                and mujoco.mj_geomDistance(m, data, floor, g, _DIST_MAX, fromto) < _NEAR
            }
        if max(abs(v) for v in dists) <= TOLERANCE:
            break
        rows, rhs = [], []
        for g, dist in zip(held, dists, strict=True):
            mujoco.mj_jac(m, data, jac, None, data.geom_xpos[g], m.geom_bodyid[g])
            rows.append(jac[2].copy())
            rhs.append(-dist)
        for sid, _ in pairs:
            mujoco.mj_jacSite(m, data, jac, None, sid)
            rows.append(jac[0].copy())
            rhs.append(x_held[sid] - data.site_xpos[sid][0])
        for g, z in kept.items():
            mujoco.mj_jac(m, data, jac, None, data.geom_xpos[g], m.geom_bodyid[g])
            rows.append(jac[2].copy())
            rhs.append(z - data.geom_xpos[g][2])
        a = np.array(rows)
        mujoco.mj_crb(m, data)
        mujoco.mj_fullM(m, data, mass)
        minv_at = np.linalg.solve(mass, a.T)
        dq = minv_at @ (np.linalg.pinv(a @ minv_at, rcond=1e-10) @ np.array(rhs))
        mujoco.mj_integratePos(m, data.qpos, dq, 1.0)
    else:
        mujoco.mj_kinematics(m, data)  # the last step's positions
    return float(first)
