"""The controller protocol of the replay and the per-step torques of a group of copies.

A replay controller implements `Controller`: ``torques(model, data, reference, phase)`` returns
the clipped torques (nu,) at the state in ``data`` (its position and velocity stages computed,
for the controller's own model ``model``), given the reference sample at the current clock and
the contact set the reference holds; ``clipped_steps`` counts the calls whose torques were
clipped to the actuator limits. `replay.controller.ComputedTorque` (rigid contacts),
`replay.soft_contact.SoftContactComputedTorque` (MuJoCo's soft contacts) and
`replay.feedforward.FeedforwardPD` implement it; a new controller (e.g. a whole-body QP) plugs
in by implementing it and being chosen in `ControlSet.select`. All of them share one PD law
(`replay.controller.pd_feedback`) and one selection matrix (`replay.controller.selection`).

`control_group` computes the torques of many copies at once: where the contact set is point-foot
single support it uses the compiled kernel over the stack (`replay.controller.
BatchComputedTorque`; a fresh pass of copies that read their own simulation reads the backend's
fields in place, `BatchComputedTorque.pass_torques`), elsewhere each copy's `Controller` on a
reused MjData of its controller's model.
"""

from __future__ import annotations

import dataclasses
from typing import Protocol

import mujoco
import numpy as np

from gaitsim.models import Biped
from replay.controller import (
    KINEMATIC_FIELDS,
    BatchComputedTorque,
    ComputedTorque,
    Gains,
    Kinematics,
)
from replay.feedforward import FeedforwardPD
from replay.soft_contact import SoftContactComputedTorque
from replay.steps import StepInfo
from replay.wbc import SoftWholeBody, WbcWeights, WholeBodyQP

__all__ = [
    "ControlSet",
    "Controller",
    "Phase",
    "ReferenceSample",
    "control_group",
    "default_controller",
]

#: the controllers that track the floating base (and so read the reference's hip position)
BASE_TRACKING = ("wbc", "wbc-soft")


def default_controller(biped: Biped) -> str:
    """The controller ``"auto"`` stands for on ``biped``, chosen by measurement.

    ``"wbc-soft"`` for a biped with flat feet (kaddar9: of the 50 committed speed-sweep optima
    that pass their fine-grid re-check it holds every check for 10 steps on 33, the rigid QP
    ``"wbc"`` on 18, computed torque on 17; of the 41 k-scan optima 29, 17 and 5),
    ``"computed-torque"`` for point feet (the aoustin7 demo gait holds under computed torque and
    fails tracking under ``"wbc-soft"``; the roussel4 steps agree under all controllers). See the
    model cards.
    """
    return "wbc-soft" if biped.zmp_feet else "computed-torque"


@dataclasses.dataclass(frozen=True)
class ReferenceSample:
    """The reference at the current clock: position, velocity, acceleration (nv,) and torques."""

    qpos: np.ndarray
    qvel: np.ndarray
    qacc: np.ndarray
    ctrl: np.ndarray


@dataclasses.dataclass(frozen=True)
class Phase:
    """The contact points the reference holds, and the phase variable's row (None: time)."""

    contacts: tuple[str, ...]
    row: np.ndarray | None = None


class Controller(Protocol):
    """A replay controller; see the module."""

    clipped_steps: int

    def torques(
        self, model: mujoco.MjModel, data: mujoco.MjData, reference: ReferenceSample, phase: Phase
    ) -> np.ndarray:
        """The clipped torques (nu,) at the state in ``data``."""
        ...


class ControlSet:
    """The controllers of one controller model, and the rule that picks one per contact set.

    ``controller`` is ``"computed-torque"`` (the compiled kernel in point-foot single support,
    MuJoCo's soft contacts where more than one point holds under the time clock, rigid contacts
    otherwise), ``"feedforward"``, or a whole-body controller of `replay.wbc` for every phase:
    ``"wbc"`` (the rigid-contact QP) or ``"wbc-soft"`` (floating-base tracking through MuJoCo's
    soft contacts).
    """

    def __init__(
        self,
        biped: Biped,
        gains: Gains,
        *,
        mu: float | None,
        controller: str,
        wbc_weights: WbcWeights | None = None,
    ):
        self.biped = biped
        self.rigid = ComputedTorque(biped, gains, mu=mu)
        self.soft = SoftContactComputedTorque(biped, gains)
        self.feedforward = FeedforwardPD(biped, gains) if controller == "feedforward" else None
        self.fast = BatchComputedTorque(biped, gains)
        self.whole: Controller | None = None
        if controller == "wbc":
            self.whole = WholeBodyQP(biped, gains, wbc_weights, mu=mu)
        elif controller == "wbc-soft":
            self.whole = SoftWholeBody(biped, gains, wbc_weights)
        self.lo, self.hi = self.rigid.lo, self.rigid.hi
        self.scratch = mujoco.MjData(biped.model)
        self._chosen: dict[tuple, Controller | None] = {}

    def select(self, phase: Phase) -> Controller | None:
        """The per-copy controller of ``phase``, or None where the compiled kernel applies."""
        key = (phase.contacts, phase.row is None)
        if key not in self._chosen:
            self._chosen[key] = self._select(phase)
        return self._chosen[key]

    def _select(self, phase: Phase) -> Controller | None:
        if self.feedforward is not None:
            return self.feedforward
        if self.whole is not None:
            return self.whole
        if self.fast.covers(phase.contacts):
            return None
        if len(phase.contacts) > 1 and phase.row is None:
            return self.soft
        return self.rigid

    def data_at(self, qpos: np.ndarray, qvel: np.ndarray) -> mujoco.MjData:
        """The reused MjData of the controller's model at a state, position and velocity staged.

        Those stages are what the controllers read; the acceleration stage (MuJoCo's
        constraint solve) would cost a third of a step for nothing.
        """
        m, d = self.biped.model, self.scratch
        d.qpos[:], d.qvel[:] = qpos, qvel
        mujoco.mj_fwdPosition(m, d)
        mujoco.mj_fwdVelocity(m, d)
        return d


def _kinematics(fields, g, view, own) -> Kinematics:
    kin = Kinematics.from_arrays(fields, g)
    if view is None or own[g].all():
        return kin
    other = ~own[g]
    return Kinematics(
        **{
            name: np.where(
                other.reshape((-1,) + (1,) * (getattr(kin, name).ndim - 1)),
                view.fields[name][g],
                getattr(kin, name),
            )
            for name in KINEMATIC_FIELDS
        }
    )


def control_group(
    st: StepInfo,
    g: np.ndarray,
    tau: np.ndarray,
    fields: dict,
    view,
    own: np.ndarray,
    controls: list[ControlSet],
    fresh: np.ndarray,
    held: np.ndarray,
    bounds: tuple[np.ndarray, np.ndarray],
    shift: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, list]:
    """Torques of the copies ``g`` of step ``st``, ``tau`` (s) into it.

    Copies where ``fresh`` is False keep their ``held`` torques (control decimation);
    ``bounds`` are every copy's (lower, upper) torque bounds, (n_all, nu) each; ``shift``
    (n,), where given, moves each copy's reference hip x by that much (the step's reference
    re-anchored at the actual foothold, `replay.engine.Engine`).

    Returns:
        ``(qpos_ref (n, nq), ctrl (n, nu), clipped (n,), contact set of each copy)``.
    """
    if st.phase is not None and shift is None and (view is None or own[g].all()):
        contacts = tuple(st.phase.contacts)
        first = controls[g[0]]
        if fresh.all() and first.select(Phase(contacts, st.row)) is None:
            # the compiled kernels over the copies' own fields (the arithmetic of the path below)
            x, ctrl, clip = first.fast.pass_torques(
                fields, g, tau, st.kernel_reference(), contacts[0], *bounds
            )
            return x[:, : st.ref.qpos.shape[1]], ctrl, clip, [contacts] * g.size
    kin = _kinematics(fields, g, view, own)
    qr, vr, ar, ur = st.lookup(kin.qpos, tau)
    if shift is not None:  # the reference moved to the actual foothold (`Engine.shift`)
        qr[:, st.x_index] += shift
    if st.phase is not None:
        sets = {tuple(st.phase.contacts): np.arange(g.size)}
        per_copy = [tuple(st.phase.contacts)] * g.size
    else:
        per_copy = [st.contacts(float(x)) for x in st.reference_time(kin.qpos, tau)]
        by: dict[tuple, list[int]] = {}
        for j, c in enumerate(per_copy):
            by.setdefault(c, []).append(j)
        sets = {c: np.array(js) for c, js in by.items()}
    ctrl = np.array(held[g])
    clip = np.zeros(g.size, int)
    for contacts, js in sets.items():
        if not fresh.all():
            js = js[fresh[js]]
            if not js.size:
                continue
        phase = Phase(contacts, st.row)
        first = controls[g[js[0]]]
        if first.select(phase) is None:  # the kernel depends on the model's structure only
            sub = kin
            if js.size < g.size:
                sub = Kinematics(**{name: getattr(kin, name)[js] for name in KINEMATIC_FIELDS})
            raw = first.fast(sub, qr[js], vr[js], ar[js], contacts, phase_row=st.row)
            out = np.clip(raw, bounds[0][g[js]], bounds[1][g[js]])
            ctrl[js] = out
            clip[js] = np.any(out != raw, axis=1)
            continue
        for j in js:
            cs = controls[g[j]]
            ctl = cs.select(phase)
            data = cs.data_at(kin.qpos[j], kin.qvel[j])
            ref = ReferenceSample(qr[j], vr[j], ar[j], ur[j])
            before = ctl.clipped_steps
            ctrl[j] = ctl.torques(cs.biped.model, data, ref, phase)
            clip[j] = ctl.clipped_steps - before
    return qr, ctrl, clip, per_copy
