"""The compiled passes of a single replay between events (`replay.kernels.quiet_steps`).

A pass of `replay.engine.Engine` for one copy under the point-foot computed torque (the
compiled kernel's contact sets) costs ~200 us in Python against ~10 us for MuJoCo's step. Most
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

from replay import kernels
from replay.backends import RECORD_STATE, SingleBackend
from replay.control import Phase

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

    def _step_args(self, engine, kk: int) -> tuple | None:
        """Step ``kk``'s contact set and the kernel's reference and controller arguments.

        Made once per step; None where the quiet passes do not apply (a passive impact, several
        phases, a contact set the compiled controller does not cover).
        """
        if kk not in self._steps:
            st = engine.info(kk)
            args = None
            if st.phase is not None and st.impact is None:
                contacts = tuple(st.phase.contacts)
                cs = engine.controls[0]
                if cs.select(Phase(contacts, st.row)) is None:
                    fast = cs.fast
                    sid, body, root, chain = fast._site_info[contacts[0]]
                    phase = st.row is not None
                    args = (contacts, (
                        st.table, st._ctrl, st.t_rel, st.s_ref if phase else st.t_rel,
                        st.row if phase else fast._no_row, phase, fast._where, fast.act,
                        fast.unact, chain, sid, body, root, float(fast.gains.kp),
                        float(fast.gains.kd),
                    ))  # fmt: skip
            self._steps[kk] = args
        return self._steps[kk]

    def run(self, engine) -> None:
        """Takes the copy's quiet passes from its current state (none where they do not apply)."""
        kk = int(engine.k[0])
        args = self._step_args(engine, kk)
        if args is None:
            return
        contacts, step_args = args
        window, watch, after = engine.quiet_window(0, kk, engine.info(kk))
        rec = engine.runs[0].record
        c = self.count
        while True:
            c[:] = (engine.since[0], engine.clipped[0], engine.samples[0], rec.size)
            first = rec.size
            code = kernels.quiet_steps(
                self.ptrs, self.warn, self.warn_out, self.data_ctrl, *self.kin, *step_args,
                engine.bounds[0][0], engine.bounds[1][0], window, watch, after,
                int(engine.options.control_every), engine.ctrl[0], c, rec.state,
                rec.qref, rec.ctrl, rec.step, kk, self.x, self.u, self.raw, self.tau,
            )  # fmt: skip
            engine.since[0], engine.clipped[0], engine.samples[0] = c[0], c[1], c[2]
            rec.size = int(c[3])
            rec.held.extend([contacts] * (rec.size - first))
            if code == kernels.QUIET_FULL:
                rec.grow()
                continue
            if code == kernels.QUIET_DIVERGED:
                names = [mujoco.mjtWarning(w).name for w in np.flatnonzero(self.warn_out)]
                engine.diverged_at(0, names or ["non-finite qvel"])
            return
