"""Contact-consistent computed torque (shared DESIGN.md, "Replay").

Desired accelerations on the actuated joints are
``qacc_ref + K_d (qvel_ref - qvel) + K_p (qpos_ref - qpos)``; the full desired acceleration
follows from the held contacts (``J qacc + Jdot qvel = 0``), and
`gaitsim.dynamics.inverse_dynamics` returns the torques: in point-foot single support the stance
angle is free (underactuated) and evolves with the dynamics; in double support the redundancy is
resolved by least torque within the friction cones (Kaddar Appendix A).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import mujoco
import numpy as np

from gaitsim import dynamics
from gaitsim.models import Biped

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


class ComputedTorque:
    """Computed-torque controller for one biped; stateless between calls except statistics."""

    def __init__(self, biped: Biped, gains: Gains | None = None, *, mu: float | None = None):
        self.biped = biped
        self.gains = gains or default_gains()
        self.mu = mu
        self.dofs = biped.actuated_dofs
        m = biped.model
        self.limited = m.actuator_ctrllimited.astype(bool)
        self.lo = np.where(self.limited, m.actuator_ctrlrange[:, 0], -np.inf)
        self.hi = np.where(self.limited, m.actuator_ctrlrange[:, 1], np.inf)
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
        g = self.gains
        dofs = self.dofs
        a_des = (
            qacc_ref[dofs]
            + g.kd * (qvel_ref[dofs] - data.qvel[dofs])
            + g.kp * (qpos_ref[dofs] - data.qpos[dofs])
        )
        nv = self.biped.nv
        sel = np.zeros((dofs.size, nv))
        sel[np.arange(dofs.size), dofs] = 1.0
        if contacts:
            jac = dynamics.contact_jacobian(self.biped, data, contacts)
            jdq = dynamics.contact_jacobian_dot_qvel(self.biped, data, contacts)
            a = np.vstack([jac, sel])
            b = np.r_[-jdq, a_des]
        else:
            a, b = sel, a_des
        qacc, *_ = np.linalg.lstsq(a, b, rcond=None)  # minimum norm where the rows leave freedom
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
        sel = np.zeros((dofs.size, self.biped.nv))
        sel[np.arange(dofs.size), dofs] = 1.0
        c = sel - np.outer(d1, phase_row)
        r = (
            d2 * s_dot**2
            + g.kd * (d1 * s_dot - data.qvel[dofs])
            + g.kp * (qpos_ref[dofs] - data.qpos[dofs])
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
