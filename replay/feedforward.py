"""Feedforward-plus-PD tracking: the reference torques plus inertia-scaled joint feedback.

``ctrl = ctrl_ref + diag(M)_a (kp (q_ref - q) + kd (qd_ref - qd))`` on the actuated joints, with
``ctrl_ref`` the reference's own torques (a generator's contact-consistent inverse dynamics) and
``diag(M)_a`` the joint-space inertia of each actuated joint at the current state, so the gains
keep their meaning (s^-2, s^-1) on light and heavy links alike.

Unlike `replay.controller.ComputedTorque` it solves no contact-consistent inverse dynamics at the
simulated state: under MuJoCo's soft contacts a closed chain (Kaddar's double support on a heel
and a toe) drifts off the rigid-contact model that the state-based solve assumes, and the solve
then demands impossible reactions; the feedforward controller stays bounded there.
"""

from __future__ import annotations

import mujoco
import numpy as np

from gaitsim.models import Biped
from replay.controller import Gains, ctrl_bounds, default_gains, pd_feedback

__all__ = ["FeedforwardPD"]


class FeedforwardPD:
    """Reference torques plus inertia-scaled PD on the actuated joints."""

    def __init__(self, biped: Biped, gains: Gains | None = None):
        self.biped = biped
        self.gains = gains or default_gains()
        self.dofs = biped.actuated_dofs
        self._mass = np.zeros((biped.nv, biped.nv))
        self.lo, self.hi = ctrl_bounds(biped)
        self.clipped_steps = 0

    def __call__(
        self,
        data: mujoco.MjData,
        qpos_ref: np.ndarray,
        qvel_ref: np.ndarray,
        ctrl_ref: np.ndarray,
    ) -> np.ndarray:
        """Returns ``ctrl`` (nu,) for the state in ``data`` (position stage computed)."""
        g, dofs = self.gains, self.dofs
        mujoco.mj_fullM(self.biped.model, data, self._mass)
        inertia = np.diag(self._mass)[dofs]
        # 0 + kd e_v + kp e_q: the same bits as kp e_q + kd e_v (IEEE addition commutes)
        ctrl = np.asarray(ctrl_ref, float) + inertia * pd_feedback(
            g, 0.0, qpos_ref[dofs], data.qpos[dofs], qvel_ref[dofs], data.qvel[dofs]
        )
        out = np.clip(ctrl, self.lo, self.hi)
        if np.any(out != ctrl):
            self.clipped_steps += 1
        return out

    def torques(self, model: mujoco.MjModel, data: mujoco.MjData, reference, phase) -> np.ndarray:
        """`replay.control.Controller`: the clipped torques at the state in ``data``."""
        return self(data, reference.qpos, reference.qvel, reference.ctrl)
