"""What a replay records per sample, and what is derived from it after the run.

A sample is the state MuJoCo steps from (`replay.backends.RECORD_STATE`, written by
``mj_getState`` into preallocated rows), the torques applied, the reference position and the
step and contact set the controller held. After the run, `derive` loads each sample into one
reused `mujoco.MjData` and runs ``mj_forward``: the same stages ``mj_step2`` ran on it, so the
contact sensors (per-foot force and centre of pressure), the per-point contact forces
(``mj_contactForce``), the contact-site positions and the centre of mass are those of the
stepped state, for a single replay and for every recorded copy of a batch alike.
"""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np

from gaitsim import models
from replay.backends import RECORD_STATE

__all__ = ["Derived", "Recorder", "derive"]

_FORCE_TOL = 1e-3  # N: a foot whose contacts carry less has no centre of pressure


class Recorder:
    """The samples of one copy, in arrays that grow by doubling."""

    def __init__(self, model: mujoco.MjModel, nq: int, nu: int, capacity: int = 2048):
        self.size = 0
        self.nstate = mujoco.mj_stateSize(model, RECORD_STATE)
        self.state = np.empty((capacity, self.nstate))
        self.qref = np.empty((capacity, nq))
        self.ctrl = np.empty((capacity, nu))
        self.step = np.empty(capacity, int)
        self.held: list[tuple[str, ...]] = []

    def next_row(self) -> int:
        """The index of a new sample (its state row is to be filled by the caller)."""
        if self.size == self.step.size:
            self.grow()
        self.size += 1
        return self.size - 1

    def grow(self) -> None:
        """Doubles the capacity, keeping the samples."""
        for name in ("state", "qref", "ctrl", "step"):
            old = getattr(self, name)
            new = np.empty((2 * old.shape[0], *old.shape[1:]), old.dtype)
            new[: old.shape[0]] = old
            setattr(self, name, new)

    def trimmed(self, name: str) -> np.ndarray:
        """The recorded samples of array ``name``."""
        return getattr(self, name)[: self.size]


@dataclasses.dataclass(frozen=True)
class Derived:
    """The per-sample arrays of a `replay.ReplayResult` (see its attributes)."""

    t: np.ndarray
    qpos: np.ndarray
    qvel: np.ndarray
    com: np.ndarray
    contact_forces: dict
    contact_points: dict
    point_forces: dict
    zmp: dict


def _geom_sites(biped: models.Biped) -> dict[int, list[int]]:
    """Foot collision geom id -> indices (into `Biped.all_contact_sites`) of its foot's points.

    A bundled model's contact geom is named like its one site; a user's foot geom carries the
    points of its foot (``<geom>_heel``, ``<geom>_toe``).
    """
    m = biped.model
    sites = biped.all_contact_sites
    if biped.contact_geoms is None:
        return {m.geom(s).id: [j] for j, s in enumerate(sites)}
    out: dict[int, list[int]] = {}
    for side, geoms in biped.contact_geoms.items():
        points = [sites.index(s) for s in biped.contact_sites[side]]
        for g in geoms:
            out[m.geom(g).id] = points
    return out


def _dist(d: mujoco.MjData, site: int, con) -> float:
    """Distance in the x-z plane from a site to a contact point, m."""
    return float(np.hypot(*(d.site_xpos[site][[0, 2]] - con.pos[[0, 2]])))


def derive(biped: models.Biped, rec: Recorder) -> Derived:
    """The per-sample arrays of the recorded run of ``biped`` (its simulated model)."""
    m = biped.model
    d = mujoco.MjData(m)
    n = rec.size
    sites = biped.all_contact_sites
    sid = [m.site(s).id for s in sites]
    floor = m.geom(biped.floor_geom).id
    geom_sites = _geom_sites(biped)
    adr = {side: m.sensor_adr[m.sensor(name).id] for side, name in biped.contact_sensors.items()}
    root = m.body(biped.root_body).id
    t, qpos, qvel = np.empty(n), np.empty((n, biped.nq)), np.empty((n, biped.nv))
    com = np.empty((n, 2))
    points = np.empty((len(sites), n, 2))
    pforce = np.zeros((len(sites), n, 2))
    sens = np.empty((n, m.nsensordata))
    wrench = np.zeros(6)
    states, ctrls = rec.trimmed("state"), rec.trimmed("ctrl")
    for i in range(n):
        mujoco.mj_setState(m, d, states[i], RECORD_STATE)
        d.ctrl[:] = ctrls[i]
        mujoco.mj_forward(m, d)
        t[i] = d.time
        qpos[i], qvel[i] = d.qpos, d.qvel
        com[i] = d.subtree_com[root][[0, 2]]
        points[:, i] = d.site_xpos[sid][:, [0, 2]]
        sens[i] = d.sensordata
        for c in range(d.ncon):
            con = d.contact[c]
            geom = con.geom2 if con.geom1 == floor else con.geom1
            near = geom_sites.get(geom)
            if near is not None:
                # a foot geom with several points (heel, toe): the point nearest the contact
                j = near[0] if len(near) == 1 else min(near, key=lambda k: _dist(d, sid[k], con))
                mujoco.mj_contactForce(m, d, c, wrench)
                f_world = con.frame.reshape(3, 3).T @ wrench[:3]  # force on geom2 by geom1
                sign = 1.0 if con.geom2 == geom else -1.0  # ground reaction on the foot
                pforce[j, i] += sign * f_world[[0, 2]]
    forces, zmp = {}, {}
    for side, a in adr.items():
        f = -sens[:, a + 1 : a + 4]  # ground reaction on the foot
        forces[side] = np.ascontiguousarray(f[:, [0, 2]])
        # the centre of pressure of a foot whose contacts carry no load is undefined (MuJoCo 0)
        loaded = (sens[:, a] > 0) & (f[:, 2] > _FORCE_TOL)
        zmp[side] = np.where(loaded, sens[:, a + 7], np.nan)
    return Derived(
        t=t,
        qpos=qpos,
        qvel=qvel,
        com=com,
        contact_forces=forces,
        contact_points={s: points[j] for j, s in enumerate(sites)},
        point_forces={s: pforce[j] for j, s in enumerate(sites)},
        zmp=zmp,
    )
