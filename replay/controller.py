"""Contact-consistent computed torque (README.md, "What a user does").

Desired accelerations on the actuated joints are
``qacc_ref + K_d (qvel_ref - qvel) + K_p (qpos_ref - qpos)``; the full desired acceleration
follows from the held contacts (``J qacc + Jdot qvel = 0``), and
`gaitsim.dynamics.inverse_dynamics` returns the torques: in point-foot single support the stance
angle is free (underactuated) and evolves with the dynamics; in double support the redundancy is
resolved by least torque within the friction cones (Kaddar Appendix A).

`BatchComputedTorque` is the same controller over a stack of simulations for one contact point,
through the compiled kernel `replay.kernels.single_support_torques`; the engine
(`replay.engine`) uses it for one copy or many wherever it applies, so that a copy in a batch and
the single run compute bit-identical torques. `pd_feedback` is the one PD law and `selection`
the one selection matrix of the replay's controllers (`replay.control` has their protocol).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import mujoco
import numpy as np

from gaitsim import dynamics
from gaitsim.models import Biped
from replay import kernels

__all__ = ["ComputedTorque", "Gains", "default_gains"]


@dataclasses.dataclass(frozen=True)
class Gains:
    """PD gains on the actuated joints' tracking error.

    Attributes:
        kp: proportional gain, 1/s^2 (default: natural frequency 20 rad/s).
        kd: derivative gain, 1/s (default: critically damped, 2 * 20).
    """

    kp: float = 400.0
    kd: float = 40.0


def default_gains() -> Gains:
    """Returns the documented default gains (kp = 400 1/s^2, kd = 40 1/s)."""
    return Gains()


def ctrl_bounds(biped: Biped) -> tuple[np.ndarray, np.ndarray]:
    """Each actuator's (lower, upper) torque bound, (nu,) each; infinite where unlimited."""
    m = biped.model
    limited = m.actuator_ctrllimited.astype(bool)
    return (
        np.where(limited, m.actuator_ctrlrange[:, 0], -np.inf),
        np.where(limited, m.actuator_ctrlrange[:, 1], np.inf),
    )


def selection(biped: Biped) -> np.ndarray:
    """The selection matrix S (nu, nv) of the actuated joints: ``S qacc = qacc[actuated_dofs]``.

    The one selection matrix of the replay's controllers.
    """
    dofs = np.asarray(biped.actuated_dofs)
    sel = np.zeros((dofs.size, biped.nv))
    sel[np.arange(dofs.size), dofs] = 1.0
    return sel


def pd_feedback(
    gains: Gains,
    acc_ref: np.ndarray | float,
    qpos_ref: np.ndarray,
    qpos: np.ndarray,
    qvel_ref: np.ndarray,
    qvel: np.ndarray,
) -> np.ndarray:
    """The PD law of every replay controller.

    ``acc_ref + K_d (qvel_ref - qvel) + K_p (qpos_ref - qpos)``, in that order of sums (the
    compiled kernel `replay.kernels` uses the same).
    """
    return acc_ref + gains.kd * (qvel_ref - qvel) + gains.kp * (qpos_ref - qpos)


_CONSISTENT = 1e-9  # m/s^2: contact rows met by the plain least-squares acceleration


def _constrained_lstsq(
    jac: np.ndarray, rhs: np.ndarray, sel: np.ndarray, target: np.ndarray
) -> np.ndarray:
    """Argmin |sel qacc - target| subject to jac qacc = rhs (null-space method)."""
    base, *_ = np.linalg.lstsq(jac, rhs, rcond=None)
    _, sv, vt = np.linalg.svd(jac)
    rank = int(np.sum(sv > 1e-10 * max(sv[0], 1.0)))
    null = vt[rank:].T
    z, *_ = np.linalg.lstsq(sel @ null, target - sel @ base, rcond=None)
    return base + null @ z


class ComputedTorque:
    """Computed-torque controller for one biped; stateless between calls except statistics."""

    def __init__(self, biped: Biped, gains: Gains | None = None, *, mu: float | None = None):
        self.biped = biped
        self.gains = gains or default_gains()
        self.mu = mu
        self.dofs = biped.actuated_dofs
        self.sel = selection(biped)
        self.lo, self.hi = ctrl_bounds(biped)
        self.clipped_steps = 0
        self.calls = 0
        self.statuses: dict[str, int] = {}

    def desired_qacc(
        self,
        data: mujoco.MjData,
        qpos_ref: np.ndarray,
        qvel_ref: np.ndarray,
        qacc_ref: np.ndarray,
        contacts: Sequence[str],
    ) -> np.ndarray:
        """Returns the full desired acceleration (nv,) consistent with the held contacts."""
        dofs = self.dofs
        a_des = pd_feedback(
            self.gains, qacc_ref[dofs], qpos_ref[dofs], data.qpos[dofs], qvel_ref[dofs],
            data.qvel[dofs],
        )  # fmt: skip
        sel = self.sel
        if contacts:
            jac = dynamics.contact_jacobian(self.biped, data, contacts)
            jdq = dynamics.contact_jacobian_dot_qvel(self.biped, data, contacts)
            a = np.vstack([jac, sel])
            b = np.r_[-jdq, a_des]
        else:
            a, b = sel, a_des
        qacc, *_ = np.linalg.lstsq(a, b, rcond=None)  # minimum norm where the rows leave freedom
        if contacts and np.max(np.abs(jac @ qacc + jdq)) > _CONSISTENT:
            # closed chain (double support on two feet): the joint targets over-determine the
            # motion, and plain least squares would trade contact accelerations against them;
            # hold the contacts exactly and track the joints in least squares
            qacc = _constrained_lstsq(jac, -jdq, sel, a_des)
        return qacc

    def phase_task(
        self,
        data: mujoco.MjData,
        qpos_ref: np.ndarray,
        qvel_ref: np.ndarray,
        qacc_ref: np.ndarray,
        phase_row: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Virtual constraints: the actuated joints follow the reference along the phase variable.

        The phase variable is s = phase_row . qpos (the stance angle), q_a = q_a,ref(s).
        With q_a' = dq_a/ds and q_a'' from the reference samples at the current s, the desired
        q_a-dd = q_a' s-dd + q_a'' s-dot^2 + K_d (q_a' s-dot - q_a-dot) + K_p (q_a,ref - q_a)
        is linear in qacc: returns ``(C, r)`` with C = S - q_a' phase_row.
        """
        g, dofs = self.gains, self.dofs
        s_dot_ref = float(phase_row @ qvel_ref)
        s_dd_ref = float(phase_row @ qacc_ref)
        d1 = qvel_ref[dofs] / s_dot_ref
        d2 = (qacc_ref[dofs] - d1 * s_dd_ref) / s_dot_ref**2
        s_dot = float(phase_row @ data.qvel)
        c = self.sel - np.outer(d1, phase_row)
        r = pd_feedback(
            g, d2 * s_dot**2, qpos_ref[dofs], data.qpos[dofs], d1 * s_dot, data.qvel[dofs]
        )
        return c, r

    def __call__(
        self,
        data: mujoco.MjData,
        qpos_ref: np.ndarray,
        qvel_ref: np.ndarray,
        qacc_ref: np.ndarray,
        contacts: Sequence[str],
        *,
        phase_row: np.ndarray | None = None,
    ) -> tuple[np.ndarray, dynamics.InverseDynamics]:
        """Returns ``(ctrl (nu,), inverse-dynamics result)`` for the current state in ``data``.

        ``data`` must hold the position and velocity stages of the current state
        (`mujoco.mj_forward` or `mujoco.mj_step1`). With ``phase_row`` the reference is a
        function of the phase variable (see `phase_task`), else of time.
        """
        qacc = self.desired_qacc(data, qpos_ref, qvel_ref, qacc_ref, contacts)
        task = (
            None
            if phase_row is None
            else self.phase_task(data, qpos_ref, qvel_ref, qacc_ref, phase_row)
        )
        inv = dynamics.inverse_dynamics(self.biped, data, qacc, contacts, mu=self.mu, task=task)
        ctrl = np.clip(inv.ctrl, self.lo, self.hi)
        self.calls += 1
        self.statuses[inv.status] = self.statuses.get(inv.status, 0) + 1
        if np.any(ctrl != inv.ctrl):
            self.clipped_steps += 1
        return ctrl, inv

    def torques(self, model: mujoco.MjModel, data: mujoco.MjData, reference, phase) -> np.ndarray:
        """`replay.control.Controller`: the clipped torques at the state in ``data``."""
        ctrl, _ = self(
            data, reference.qpos, reference.qvel, reference.qacc, phase.contacts,
            phase_row=phase.row,
        )  # fmt: skip
        return ctrl


# --- the computed torque over a stack of simulations ----------------------------------------------
# The torques come from one compiled kernel that loops over the copies with scalar code (its own
# Gaussian elimination, no LAPACK): each simulation's torques are bit-identical whether it is
# computed alone (n = 1, `replay.replay`) or inside a stack of any size (`replay.batch`).

#: MjData fields `Kinematics` reads (position and velocity stages).
KINEMATIC_FIELDS = (
    "qpos",
    "qvel",
    "M",
    "qfrc_bias",
    "qfrc_passive",
    "cdof",
    "cdof_dot",
    "cvel",
    "subtree_com",
    "site_xpos",
)


@dataclasses.dataclass(frozen=True)
class Kinematics:
    """Position- and velocity-stage quantities of n simulations, each array (n, ...).

    ``M`` is MuJoCo's sparse (CSR) inertia ``MjData.M``, (n, nM); the other names are the
    `mujoco.MjData` fields of the same name.
    """

    qpos: np.ndarray
    qvel: np.ndarray
    M: np.ndarray
    qfrc_bias: np.ndarray
    qfrc_passive: np.ndarray
    cdof: np.ndarray
    cdof_dot: np.ndarray
    cvel: np.ndarray
    subtree_com: np.ndarray
    site_xpos: np.ndarray

    @classmethod
    def from_data(cls, data: mujoco.MjData) -> Kinematics:
        """One simulation (n = 1) from an MjData after `mujoco.mj_step1` or `mj_forward`."""
        return cls(**{f: np.array(getattr(data, f))[None] for f in KINEMATIC_FIELDS})

    @classmethod
    def from_arrays(cls, arrays: dict[str, np.ndarray], ids: np.ndarray) -> Kinematics:
        """The simulations ``ids`` of (nsim, ...) arrays named as the fields (`mujoco.batch`).

        All of them in order are the arrays themselves (not copies).
        """
        first = next(iter(arrays.values()))
        if ids.size == first.shape[0]:  # sorted distinct indices (np.flatnonzero): all of them
            return cls(**{f: arrays[f] for f in KINEMATIC_FIELDS})
        return cls(**{f: arrays[f][ids] for f in KINEMATIC_FIELDS})


def _dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Sum over the last axis, term by term in index order: a[..., 0] b[..., 0] + ..."""
    acc = a[..., 0] * b[..., 0]
    for j in range(1, a.shape[-1]):
        acc = acc + a[..., j] * b[..., j]
    return acc


class BatchComputedTorque:
    """`ComputedTorque` for n simulations at once, for contact sets that leave it underactuated.

    It covers the contact sets for which `gaitsim.dynamics.inverse_dynamics` takes its
    underactuated branch whatever the configuration: one contact point (``nu + 2 < nv``, actuators
    that drive single joints with unit gear), i.e. point-foot single support. There the
    square system of ``inverse_dynamics`` (dynamics, held contacts, and the tracking task on the
    actuated joints) is solved exactly after eliminating the actuated accelerations, which leaves
    one (nv - nu + 2)-square solve per simulation. Other contact sets (`covers` is False) go
    through `ComputedTorque`.
    """

    def __init__(self, biped: Biped, gains: Gains | None = None):
        self.biped = biped
        self.gains = gains or default_gains()
        m = biped.model
        self.act = np.asarray(biped.actuated_dofs)
        self.unact = np.setdiff1d(np.arange(biped.nv), self.act)
        self._selection = np.array_equal(np.asarray(biped.actuation_matrix), selection(biped).T)
        rows = np.repeat(np.arange(m.nv), m.M_rownnz)
        self._m_rows, self._m_cols = rows, np.asarray(m.M_colind)
        # position of each dense entry in the CSR values, nM for a structural zero
        where = np.full((m.nv, m.nv), m.nM)
        where[rows, self._m_cols] = np.arange(m.nM)
        where[self._m_cols, rows] = np.arange(m.nM)
        self._where = where
        self._no_row = np.zeros(biped.nv)
        # the dofs that move each body (its own and its ancestors'), for the Jacobians
        self._chain = np.zeros((m.nbody, m.nv), bool)
        for b in range(1, m.nbody):
            node = b
            while node > 0:
                adr, num = m.body_dofadr[node], m.body_dofnum[node]
                self._chain[b, adr : adr + num] = True
                node = m.body_parentid[node]
        self._site = {s: int(m.site(s).id) for s in biped.all_contact_sites}
        self._site_info = {}
        for s, sid in self._site.items():
            body = int(m.site_bodyid[sid])
            chain = np.flatnonzero(self._chain[body])
            self._site_info[s] = (sid, body, int(m.body_rootid[body]), chain)

    def covers(self, contacts: Sequence[str]) -> bool:
        """True when this class computes the torques for ``contacts`` (see the class)."""
        # one contact point: its (x, z) rows are independent through the root's slides, so the
        # reduced system is regular; more points can leave it singular (a flat foot, or double
        # support with passive joints), where `ComputedTorque`'s pseudo-inverse is needed
        return (
            self._selection
            and len(contacts) == 1
            and contacts[0] in self._site
            and self.biped.nu + 2 < self.biped.nv
        )

    def dense_mass(self, kin: Kinematics) -> np.ndarray:
        """The inertia matrices (n, nv, nv) from the CSR rows (a copy, no arithmetic)."""
        nv = self.biped.nv
        out = np.zeros((kin.M.shape[0], nv, nv))
        out[:, self._m_rows, self._m_cols] = kin.M
        out[:, self._m_cols, self._m_rows] = kin.M
        return out

    def site_terms(self, kin: Kinematics, site: str) -> tuple[np.ndarray, np.ndarray]:
        """Returns ``(J (n, 2, nv), Jdot qvel (n, 2))`` of a site's world (x, z) (as mj_jacDot)."""
        sid, body, root, chain = self._site_info[site]  # the columns off the chain are zero
        off = kin.site_xpos[:, sid] - kin.subtree_com[:, root]  # (n, 3)
        o0, o1, o2 = off[:, 0, None], off[:, 1, None], off[:, 2, None]
        c, cd = kin.cdof[:, chain], kin.cdof_dot[:, chain]  # rotation, then translation
        n = off.shape[0]
        jac = np.zeros((n, 2, self.biped.nv))
        jac[:, 0, chain] = c[..., 3] + (c[..., 1] * o2 - c[..., 2] * o1)
        jac[:, 1, chain] = c[..., 5] + (c[..., 0] * o1 - c[..., 1] * o0)
        # translational velocity of the point: cvel moved from the subtree com to the point
        v = kin.cvel[:, body]
        p0 = (v[:, 3] - (off[:, 1] * v[:, 2] - off[:, 2] * v[:, 1]))[:, None]
        p1 = (v[:, 4] - (off[:, 2] * v[:, 0] - off[:, 0] * v[:, 2]))[:, None]
        p2 = (v[:, 5] - (off[:, 0] * v[:, 1] - off[:, 1] * v[:, 0]))[:, None]
        djac = np.stack(
            [
                cd[..., 3]
                + (cd[..., 1] * o2 - cd[..., 2] * o1)
                + (c[..., 1] * p2 - c[..., 2] * p1),
                cd[..., 5]
                + (cd[..., 0] * o1 - cd[..., 1] * o0)
                + (c[..., 0] * p1 - c[..., 1] * p0),
            ],
            axis=1,
        )  # (n, 2, chain)
        return jac, _dot(djac, kin.qvel[:, None, chain])

    def kernel_args(self, site: str) -> tuple:
        """The law's arguments of the compiled kernels for one contact ``site``.

        ``(where, act, unact, chain, site id, body, root, kp, kd)``, as `replay.kernels.
        single_support_torques` and `replay.kernels.quiet_steps` take them.
        """
        sid, body, root, chain = self._site_info[site]
        return (
            self._where, self.act, self.unact, chain, sid, body, root, float(self.gains.kp),
            float(self.gains.kd),
        )  # fmt: skip

    def pass_torques(
        self,
        fields: dict,
        ids: np.ndarray,
        tau: np.ndarray,
        reference: tuple,
        site: str,
        lo: np.ndarray,
        hi: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """One pass of the copies ``ids`` of (n_all, ...) ``fields``, read in place.

        ``reference`` is `replay.steps.StepInfo.kernel_reference`'s tuple; ``lo``/``hi`` every
        copy's torque bounds (n_all, nu). Returns ``(x, ctrl, clipped)``: the reference rows
        (n, 3 nq) (qpos | qvel | qacc), the torques clipped with ``np.clip`` (n, nu) and which
        copies they clipped (n,). The arithmetic of `replay.steps.StepInfo.lookup`, `__call__`
        and ``np.clip`` on the gathered copies, without gathering them.
        """
        n, nq = ids.size, fields["qpos"].shape[1]
        x = np.empty((n, reference[0].shape[1]))
        u = np.empty((n, reference[1].shape[1]))
        kernels.reference_rows(*reference, ids, fields["qpos"], tau, x, u)
        row, phase = reference[4:6]
        ref = (x[:, :nq], x[:, nq : 2 * nq], x[:, 2 * nq :])
        raw = self._torques(ids, fields, *ref, site, row, phase)
        out = np.clip(raw, lo[ids], hi[ids])
        return x, out, np.any(out != raw, axis=1)

    def __call__(
        self,
        kin: Kinematics,
        qpos_ref: np.ndarray,
        qvel_ref: np.ndarray,
        qacc_ref: np.ndarray,
        contacts: Sequence[str],
        *,
        phase_row: np.ndarray | None = None,
    ) -> np.ndarray:
        """Returns the unclipped torques (n, nu); the references are (n, nv) each.

        With ``phase_row`` the task is `ComputedTorque.phase_task` (virtual constraints on the
        phase variable), else the actuated joints' desired accelerations of
        `ComputedTorque.desired_qacc`. A simulation whose system is singular gets NaN torques.
        The arithmetic is the compiled kernel `replay.kernels.single_support_torques`.
        """
        (site,) = contacts
        phase = phase_row is not None
        row = np.asarray(phase_row, float) if phase else self._no_row
        ids = np.arange(kin.qpos.shape[0])
        return self._torques(ids, vars(kin), qpos_ref, qvel_ref, qacc_ref, site, row, phase)

    def _torques(self, ids, arrays, qpos_ref, qvel_ref, qacc_ref, site, row, phase) -> np.ndarray:
        """Unclipped torques (n, nu) of the copies ``ids`` of ``arrays`` (`KINEMATIC_FIELDS`).

        The references are (n, nv) each; the arithmetic is `replay.kernels.
        single_support_torques`.
        """
        out = np.empty((ids.size, self.act.size))
        kernels.single_support_torques(
            ids, *(arrays[f] for f in KINEMATIC_FIELDS[2:]), arrays["qpos"], arrays["qvel"],
            np.ascontiguousarray(qpos_ref), np.ascontiguousarray(qvel_ref),
            np.ascontiguousarray(qacc_ref), *self.kernel_args(site), row, phase, out,
        )  # fmt: skip
        return out


def _dot_sparse(a: np.ndarray, terms: list[tuple[int, float]]) -> np.ndarray:
    """Sum of a[..., j] c over ``terms`` (j, c), in order (zero when there are none)."""
    if not terms:
        return np.zeros(a.shape[:-1])
    j, c = terms[0]
    acc = a[..., j] * c
    for j, c in terms[1:]:
        acc = acc + a[..., j] * c
    return acc
