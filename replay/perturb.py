"""Perturbations of a replay: the simulated biped differs from the controller's model.

The controller and the impulsive reset keep the nominal model; the simulation gets scaled link
masses and inertias, actuator torque limits, initial-state noise and a horizontal push.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import mujoco
import numpy as np

from gaitsim import dynamics
from gaitsim.errors import TrajectoryError
from gaitsim.models import Biped

__all__ = ["Perturbation", "apply_push", "perturb_model", "perturb_state"]


@dataclasses.dataclass(frozen=True)
class Perturbation:
    """How the simulated biped departs from the reference's model.

    Attributes:
        mass_scale: factor on every link mass of the simulated model.
        inertia_scale: factor on every link inertia.
        torque_limit: symmetric actuator limit in N*m applied to the simulation and known to the
            controller (it clips to it); None keeps the model's.
        qpos_noise: standard deviation of noise on the joint angles at the start, rad (the root
            is moved so the stance contact stays on the floor).
        qvel_noise: standard deviation of noise on the joint rates at the start, rad/s.
        seed: seed of the noise.
        push_impulse: horizontal impulse on the trunk's centre of mass, N*s (positive forward).
        push_step: step during which the push is applied.
        push_phase: fraction of that step's duration at which it is applied.
    """

    mass_scale: float = 1.0
    inertia_scale: float = 1.0
    torque_limit: float | None = None
    qpos_noise: float = 0.0
    qvel_noise: float = 0.0
    seed: int = 0
    push_impulse: float = 0.0
    push_step: int = 0
    push_phase: float = 0.5

    def __post_init__(self) -> None:
        for name in ("mass_scale", "inertia_scale"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise TrajectoryError(f"{name} must be a finite value > 0, got {v!r}")
        for name in ("qpos_noise", "qvel_noise"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v >= 0):
                raise TrajectoryError(f"{name} must be a finite value >= 0, got {v!r}")
        if self.torque_limit is not None and not (
            np.isfinite(self.torque_limit) and self.torque_limit > 0
        ):
            raise TrajectoryError(
                f"torque_limit must be a finite value > 0 N*m, got {self.torque_limit!r}"
            )
        if not np.isfinite(self.push_impulse):
            raise TrajectoryError(f"push_impulse must be finite, got {self.push_impulse!r}")
        if not 0.0 <= self.push_phase <= 1.0:
            raise TrajectoryError(f"push_phase must be in [0, 1], got {self.push_phase!r}")

    def is_identity(self) -> bool:
        """True when the simulated biped equals the nominal one."""
        return (
            self.mass_scale == 1.0
            and self.inertia_scale == 1.0
            and self.torque_limit is None
            and self.qpos_noise == 0.0
            and self.qvel_noise == 0.0
            and self.push_impulse == 0.0
        )


def perturb_model(biped: Biped, p: Perturbation, *, controller: Biped) -> None:
    """Scales masses and inertias of ``biped.model`` in place; sets torque limits on both."""
    m = biped.model
    m.body_mass[1:] *= p.mass_scale
    m.body_inertia[1:] *= p.inertia_scale
    if p.torque_limit is not None:
        for model in (m, controller.model):
            model.actuator_ctrllimited[:] = 1
            model.actuator_ctrlrange[:] = [-p.torque_limit, p.torque_limit]
    mujoco.mj_setConst(m, mujoco.MjData(m))


def perturb_state(
    biped: Biped, data: mujoco.MjData, p: Perturbation, *, stance: Sequence[str]
) -> None:
    """Adds the initial-state noise to ``data`` in place; the stance contact stays on the floor."""
    if p.qpos_noise == 0.0 and p.qvel_noise == 0.0:
        return
    rng = np.random.default_rng(p.seed)
    dofs = biped.actuated_dofs
    data.qpos[dofs] += rng.normal(0.0, p.qpos_noise, dofs.size)
    data.qvel[dofs] += rng.normal(0.0, p.qvel_noise, dofs.size)
    mujoco.mj_kinematics(biped.model, data)
    lowest = min(data.site(s).xpos[2] for s in stance)
    data.qpos[biped.root_index("z")] -= lowest
    mujoco.mj_kinematics(biped.model, data)
    mujoco.mj_comPos(biped.model, data)  # what the site Jacobians read
    # the stance contact must not move: project the velocity onto J qvel = 0
    jac = dynamics.contact_jacobian(biped, data, tuple(stance))
    data.qvel[:] -= np.linalg.pinv(jac) @ (jac @ data.qvel)


def apply_push(biped: Biped, data: mujoco.MjData, impulse: float) -> None:
    """Applies a horizontal impulse (N*s) at the trunk's centre of mass: dqvel = M^-1 J^T p."""
    m = biped.model
    mujoco.mj_forward(m, data)
    jacp = np.zeros((3, m.nv))
    mujoco.mj_jacBodyCom(m, data, jacp, None, m.body(biped.root_body).id)
    mass = dynamics.mass_matrix(biped, data)
    data.qvel[:] += np.linalg.solve(mass, jacp.T @ np.array([impulse, 0.0, 0.0]))
    mujoco.mj_forward(m, data)
