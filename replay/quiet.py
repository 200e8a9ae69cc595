"""The compiled passes of a single replay between events (`replay.kernels.quiet_steps`).

A pass of `replay.engine.Engine` for one copy under the point-foot computed torque (the
compiled kernel's contact sets) or under the soft-contact whole-body controller in its closed
form (`replay.wbc.SoftWholeBody`) or the rigid-contact QP (`replay.wbc.WholeBodyQP`; both in
`replay.quiet_kernels.quiet_whole_body_steps`) costs
~200 us in Python against ~10 us for MuJoCo's step. Most
passes change nothing but the state: no event test fires. `QuietStepping` hands those passes
to one compiled loop that calls MuJoCo's C functions (`gaitsim.mjc`) and the same controller
and reference kernels in the same order, so the run is the same bit for bit; the loop returns
before any pass an event test could act on, and the engine takes that pass as before. The
engine says which passes are quiet (`replay.engine.Engine.quiet_window`), next to the tests
themselves; the event logic stays written once.
"""

from __future__ import annotations

import mujoco
import numpy as np

from replay import kernels, quiet_kernels, soft_contact
from replay.backends import RECORD_STATE, SingleBackend
from replay.control import Phase
from replay.wbc import SoftWholeBody, WholeBodyQP

__all__ = ["QuietStepping"]


class QuietStepping:
    """The quiet passes of the one copy of an engine over a `SingleBackend`."""

    def __init__(self, engine) -> None:
        be: SingleBackend = engine.backend
        m, d = be.model, be.data
        self.ptrs = np.array([m._address, d._address, engine.hip, int(RECORD_STATE)], np.intp)
        self.warn = d.warning.number  # a live view of the warning counters
        self.warn_out = np.zeros(self.warn.size, np.int32)
        f = be.fields
        self.kin = (
            f["M"], f["qfrc_bias"], f["qfrc_passive"], f["cdof"], f["cdof_dot"], f["cvel"],
            f["subtree_com"], f["site_xpos"], f["qpos"], f["qvel"],
        )  # fmt: skip
        self.data_ctrl = d.ctrl
        nq, nu = engine.nominal.nq, engine.nominal.nu
        self.x = np.zeros((1, 3 * nq))
        self.u = np.zeros((1, nu))
        self.raw = np.zeros((1, nu))
        self.out = np.zeros(nu)  # a whole-body law's controls
        self.tau = np.zeros(1)
        self.count = np.zeros(4, np.int64)
        self.held_rec = np.zeros(0, np.intp)  # each quiet sample's contact set (its index)
        self._steps: dict[int, tuple | None] = {}

    @classmethod
    def make(cls, engine) -> QuietStepping | None:
        """The quiet passes of ``engine`` where they apply, else None.

        They apply to one recorded copy in one MjData whose controller reads its own simulation.
        """
        if not (isinstance(engine.backend, SingleBackend) and engine.view is None):
            return None
        if engine.runs[0].record is None:
            return None
        return cls(engine)

    def _whole_body(self, engine) -> SoftWholeBody | WholeBodyQP | None:
        """The copy's whole-body controller where its compiled form applies, else None."""
        whole = engine.controls[0].whole
        if isinstance(whole, SoftWholeBody):
            return whole if whole.closed_form else None
        return whole if isinstance(whole, WholeBodyQP) and whole.compiled else None

    def _step_args(self, engine, kk: int) -> tuple | None:
        """Step ``kk``'s kernel, contact sets and kernel arguments.

        Made once per step; None where the quiet passes do not apply (computed torque: a passive
        impact, several phases, a contact set the compiled controller does not cover).
        """
        if kk not in self._steps:
            st = engine.info(kk)
            whole = self._whole_body(engine)
            args = None
            if whole is not None:
                args = self._whole_body_args(engine, st, whole)
            elif st.phase is not None and st.impact is None:
                contacts = tuple(st.phase.contacts)
                cs = engine.controls[0]
                if cs.select(Phase(contacts, st.row)) is None:
                    law = cs.fast.kernel_args(contacts[0])
                    args = (None, [contacts], (*st.kernel_reference(), *law))
            self._steps[kk] = args
        return self._steps[kk]

    def _whole_body_args(self, engine, st, whole) -> tuple:
        """`_step_args` under a whole-body controller: every step, every phase."""
        sd = engine.controls[0].scratch
        phases = [st.phase] if st.phase is not None else list(st.ref.phases)
        ref = (*st.kernel_reference(), int(st.x_index))
        clock = (
            np.array([p.t0 for p in phases]), float(st.ref.t[0]), float(st.duration),
            st.phase is not None,
        )  # fmt: skip
        sets = [tuple(p.contacts) for p in phases]
        g = whole.gains
        nv = whole.biped.nv
        if isinstance(whole, SoftWholeBody):
            ex = whole.exact
            plan, frc, _ = whole.buffers
            soft = (
                sd.qacc, sd.qfrc_inverse, sd.qpos, sd.qvel, float(g.kp), float(g.kd),
                whole.tracking_weight, float(whole.weights.ctrl_ref), whole.unact, whole.g_step,
                soft_contact.TOL, soft_contact.MAX_NEWTON, soft_contact.FD_STEP, ex.bplus, ex.lo,
                ex.hi, plan, frc,
            )  # fmt: skip
            unused = quiet_kernels.empty_like_args(self._rigid_args(whole, sd, [()], 0.0))
            law = (False, soft, unused)
        else:
            rigid = self._rigid_args(whole, sd, sets, whole.mu)
            soft = (
                sd.qacc, sd.qfrc_inverse, sd.qpos, sd.qvel, 0.0, 0.0, whole.tracking_weight, 0.0,
                whole.unact, 0.0, 0.0, 0, 0.0, np.zeros((nv, nv)), whole.lo, whole.hi,
                np.zeros(nv), np.zeros(nv),
            )  # fmt: skip
            law = (True, quiet_kernels.empty_like_args(soft), rigid)
        return (whole, sets, (ref, clock, law))

    @staticmethod
    def _rigid_args(whole, sd, sets, mu: float) -> tuple:
        """`replay.wbc_kernels.rigid_law`'s arguments for the phases' contact ``sets``.

        Built from either whole-body controller (their shared index sets, weights and anchors):
        the soft one's, emptied, stand in for the law that does not run.
        """
        m, w, g = whole.biped.model, whole.weights, whole.gains
        kmax = max(len(c) for c in sets)
        sites = np.zeros((len(sets), kmax), np.intp)
        for i, c in enumerate(sets):
            sites[i, : len(c)] = [m.site(name).id for name in c]
        return (
            sd.qpos, sd.qvel, sd.site_xpos, sd.qfrc_bias, sd.qfrc_passive, float(g.kp),
            float(g.kd), np.asarray(whole.tracking_weight, float), np.asarray(whole.act, np.intp),
            np.asarray(whole.unact, np.intp), np.asarray(whole.inv_gear, float), float(w.ctrl),
            float(w.force), float(w.contact_kp), float(w.contact_kd), float(w.f_min),
            float(mu), sites, np.ascontiguousarray(m.site_bodyid[sites]),
            np.array([len(c) for c in sets], np.intp), whole.anchors.anchor,
            whole.anchors.anchored, np.asarray(whole.lo, float), np.asarray(whole.hi, float),
            whole.limited,
            np.empty(whole.biped.nv + 2 * kmax),
        )  # fmt: skip

    def run(self, engine) -> None:
        """Takes the copy's quiet passes from its current state (none where they do not apply)."""
        kk = int(engine.k[0])
        args = self._step_args(engine, kk)
        if args is None:
            return
        whole, sets, step_args = args
        window, watch, after = engine.quiet_window(0, kk, engine.info(kk))
        rec = engine.runs[0].record
        c = self.count
        while True:
            c[:] = (engine.since[0], engine.clipped[0], engine.samples[0], rec.size)
            first = rec.size
            if whole is None:
                code = kernels.quiet_steps(
                    self.ptrs, self.warn, self.warn_out, self.data_ctrl, *self.kin, *step_args,
                    engine.bounds[0][0], engine.bounds[1][0], window, watch, after,
                    int(engine.options.control_every), engine.ctrl[0], c, rec.state,
                    rec.qref, rec.ctrl, rec.step, kk, self.x, self.u, self.raw, self.tau,
                )  # fmt: skip
                rec.size = int(c[3])
                rec.held.extend([sets[0]] * (rec.size - first))
            else:
                code = self._whole_body_passes(engine, whole, kk, step_args, window, watch, after)
                rec.size = int(c[3])
                rec.held.extend([sets[j] for j in self.held_rec[first : rec.size]])
            engine.since[0], engine.clipped[0], engine.samples[0] = c[0], c[1], c[2]
            if code == kernels.QUIET_FULL:
                rec.grow()
                continue
            if code == kernels.QUIET_DIVERGED:
                names = [mujoco.mjtWarning(w).name for w in np.flatnonzero(self.warn_out)]
                engine.diverged_at(0, names or ["non-finite qvel"])
            return

    def _whole_body_passes(self, engine, whole, kk, step_args, window, watch, after) -> int:
        """`replay.quiet_kernels.quiet_whole_body_steps` from the copy's state; its code."""
        ref, clock, (rigid, soft_args, rigid_args) = step_args
        rec = engine.runs[0].record
        if self.held_rec.size < rec.state.shape[0]:
            grown = np.zeros(rec.state.shape[0], np.intp)
            grown[: self.held_rec.size] = self.held_rec
            self.held_rec = grown
        sd = engine.controls[0].scratch
        ptrs = np.append(self.ptrs, sd._address)
        reanchor = bool(engine.reanchor)
        shift = float(engine.shift[0]) if reanchor else 0.0
        stats = np.zeros(4)
        try:
            return quiet_kernels.quiet_whole_body_steps(
                ptrs, self.warn, self.warn_out, self.data_ctrl, self.kin[7], self.kin[8],
                self.kin[9], sd.qpos, sd.qvel, *ref, shift, reanchor, *clock, rigid, soft_args,
                rigid_args, window, watch, after, int(engine.options.control_every), engine.ctrl[0],
                self.count, stats, rec.state, rec.qref, rec.ctrl, rec.step, self.held_rec, kk,
                self.x, self.u, self.tau, self.out,
            )  # fmt: skip
        finally:
            whole.count_compiled(stats)
