"""The compiled passes of a single replay between events (`replay.kernels.quiet_steps`).

A pass of `replay.engine.Engine` for one copy under the point-foot computed torque (the
compiled kernel's contact sets) or under the soft-contact whole-body controller in its closed
form (`replay.wbc.SoftWholeBody`, `replay.soft_kernels.quiet_whole_body_steps`) costs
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

from replay import kernels, soft_contact, soft_kernels
from replay.backends import RECORD_STATE, SingleBackend
from replay.control import Phase
from replay.wbc import SoftWholeBody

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

    def _whole_body(self, engine) -> SoftWholeBody | None:
        """The copy's whole-body controller where its compiled form applies, else None."""
        whole = engine.controls[0].whole
        return whole if isinstance(whole, SoftWholeBody) and whole.closed_form else None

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
                    fast = cs.fast
                    sid, body, root, chain = fast._site_info[contacts[0]]
                    phase = st.row is not None
                    args = (None, [contacts], (
                        st.table, st._ctrl, st.t_rel, st.s_ref if phase else st.t_rel,
                        st.row if phase else fast._no_row, phase, fast._where, fast.act,
                        fast.unact, chain, sid, body, root, float(fast.gains.kp),
                        float(fast.gains.kd),
                    ))  # fmt: skip
            self._steps[kk] = args
        return self._steps[kk]

    def _whole_body_args(self, engine, st, whole: SoftWholeBody) -> tuple:
        """`_step_args` under `replay.wbc.SoftWholeBody`: every step, every phase."""
        cs = engine.controls[0]
        ex, sd = whole.exact, cs.scratch
        phase = st.row is not None
        phases = [st.phase] if st.phase is not None else list(st.ref.phases)
        scratch = (sd.qpos, sd.qvel, sd.qacc, sd.qfrc_inverse)
        ref = (
            st.table, st._ctrl, st.t_rel, st.s_ref if phase else st.t_rel,
            st.row if phase else st.t_rel[:0], phase, int(st.x_index),
        )  # fmt: skip
        clock = (
            np.array([p.t0 for p in phases]), float(st.ref.t[0]), float(st.duration),
            st.phase is not None,
        )  # fmt: skip
        law = (
            whole.tracking_weight, whole.unact, whole.g_step, soft_contact.TOL,
            soft_contact.MAX_NEWTON, soft_contact.FD_STEP, ex.bplus, ex.lo, ex.hi,
            float(whole.gains.kp), float(whole.gains.kd),
        )  # fmt: skip
        return (whole, [tuple(p.contacts) for p in phases], (scratch, ref, clock, law))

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
        """`replay.soft_kernels.quiet_whole_body_steps` from the copy's state; its code."""
        scratch, ref, clock, law = step_args
        rec = engine.runs[0].record
        if self.held_rec.size < rec.state.shape[0]:
            grown = np.zeros(rec.state.shape[0], np.intp)
            grown[: self.held_rec.size] = self.held_rec
            self.held_rec = grown
        ptrs = np.append(self.ptrs, engine.controls[0].scratch._address)
        reanchor = bool(engine.reanchor)
        shift = float(engine.shift[0]) if reanchor else 0.0
        stats = np.zeros(4)
        ex = whole.exact
        (plan, frc, out) = whole.buffers
        try:
            return soft_kernels.quiet_whole_body_steps(
                ptrs, self.warn, self.warn_out, self.data_ctrl, self.kin[7], self.kin[8],
                self.kin[9], *scratch, *ref, shift, reanchor, *clock, *law, window, watch,
                after, int(engine.options.control_every), engine.ctrl[0], self.count, stats,
                rec.state, rec.qref, rec.ctrl, rec.step, self.held_rec, kk, self.x, self.u,
                self.tau, plan, frc, out,
            )  # fmt: skip
        finally:
            calls = int(stats[0])
            whole.calls += calls
            whole.infeasible_steps += int(stats[1])
            ex.calls += calls
            ex.clipped_steps += int(stats[2])
            ex.worst_residual = max(ex.worst_residual, float(stats[3]))
