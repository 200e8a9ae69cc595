"""Computed torque through MuJoCo's own soft-contact inverse dynamics (`mujoco.mj_inverse`).

`replay.controller.ComputedTorque` plans with rigid contacts: it asks for accelerations that
hold every contact point still and splits the reactions by least torque. MuJoCo's contacts are
soft: a reaction needs a penetration that grows with it, and the friction force a slip velocity
that grows with it. On more than one contact point (double support, a flat foot) the rigid plan
and the soft physics disagree by exactly those sub-millimetre motions, nothing in joint space
feeds them back, and the run tips off a heel or a toe within tens of milliseconds (measured on
the kaddar9 cyclic gaits, see its model card).

This controller plans with the contact model the simulation uses. The actuated joints'
accelerations are the computed-torque law ``qacc_ref + K_d (qvel_ref - qvel) + K_p (qpos_ref -
qpos)``; the unactuated ones (the floating base, passive joints) are the unknowns, found by
Newton's method so that the unactuated rows of MuJoCo's inverse dynamics ``qfrc_inverse`` vanish
at the current state. The torques are the actuated rows. Since MuJoCo's forward and inverse
dynamics agree for soft constraints, the simulation then realises the planned joint
accelerations exactly, and the reactions (their split between the feet included) are MuJoCo's.
"""

from __future__ import annotations

import mujoco
import numpy as np

from gaitsim.models import Biped
from replay import soft_kernels
from replay.controller import Gains, ctrl_bounds, default_gains, pd_feedback

__all__ = ["SoftContactComputedTorque"]

TOL = 1e-9  # N or N*m: residual of the unactuated rows of qfrc_inverse
MAX_NEWTON = 30
FD_STEP = 1e-6  # m/s^2 or rad/s^2: finite-difference step of the unactuated accelerations


class SoftContactComputedTorque:
    """Computed torque for one biped with MuJoCo's inverse dynamics; see the module."""

    def __init__(self, biped: Biped, gains: Gains | None = None):
        self.biped = biped
        self.gains = gains or default_gains()
        self.act = np.asarray(biped.actuated_dofs)
        self.unact = np.setdiff1d(np.arange(biped.nv), self.act)
        self.lo, self.hi = ctrl_bounds(biped)
        self.bplus = np.linalg.pinv(np.asarray(biped.actuation_matrix))
        self.calls = 0
        self.clipped_steps = 0
        self.worst_residual = 0.0

    def __call__(
        self,
        data: mujoco.MjData,
        qpos_ref: np.ndarray,
        qvel_ref: np.ndarray,
        qacc_ref: np.ndarray,
    ) -> np.ndarray:
        """Returns the torques (nu,) at the state in ``data`` (position and velocity stages).

        ``data``'s acceleration-stage fields are overwritten (the next `mujoco.mj_step2`
        recomputes them).
        """
        g, act = self.gains, self.act
        qacc_act = pd_feedback(
            g, qacc_ref[act], qpos_ref[act], data.qpos[act], qvel_ref[act], data.qvel[act]
        )
        return self.realise(data, qacc_act, actuated=True)

    def realise(
        self,
        data: mujoco.MjData,
        qacc: np.ndarray,
        *,
        actuated: bool = False,
        start: np.ndarray | None = None,
    ) -> np.ndarray:
        """The torques (nu,) that realise the actuated accelerations of ``qacc`` at ``data``.

        ``qacc`` is (nv,), or the actuated accelerations alone with ``actuated``; the
        unactuated ones are solved for (see the module), by Newton's method from those of
        ``start`` (nv,), or from rest.
        """
        act, un = self.act, self.unact
        # Newton starts from rest (computed torque: no state between calls) or from a plan
        plan = np.zeros(self.biped.nv) if start is None else np.array(start, float)
        plan[act] = qacc if actuated else qacc[act]
        # Newton's method with backtracking on |residual|: the residual is the gradient of a
        # strictly convex function of the unknowns (M is positive definite and the soft
        # contacts' inverse is the gradient of a convex penalty), piecewise smooth where contacts
        # switch or friction saturates, so the Jacobian is refreshed at every iteration
        # (`replay.soft_kernels.newton_unactuated`, compiled)
        frc = np.empty(self.biped.nv)
        residual = soft_kernels.newton_unactuated(
            np.array([self.biped.model._address, data._address], np.intp), data.qacc,
            data.qfrc_inverse, plan, un, TOL, MAX_NEWTON, FD_STEP, frc,
        )  # fmt: skip
        self.worst_residual = max(self.worst_residual, float(residual))
        raw = self.bplus @ frc
        ctrl = np.clip(raw, self.lo, self.hi)
        self.calls += 1
        self.clipped_steps += bool(np.any(ctrl != raw))
        return ctrl

    def torques(self, model: mujoco.MjModel, data: mujoco.MjData, reference, phase) -> np.ndarray:
        """`replay.control.Controller`: the clipped torques at the state in ``data``."""
        return self(data, reference.qpos, reference.qvel, reference.qacc)
