"""The pinned 4-DOF ``roussel4`` of Roussel, Canudas-de-Wit & Goswami (1998) and its two dynamics.

With the stance tip held, ``roussel4`` has 4 DOF. The paper writes them as joint coordinates
``theta = (stance ankle, stance knee, hip, swing knee)`` with torques ``u`` conjugate to them.
gaitsim's absolute link angles ``a = (a1, a2, a3, a4)`` (stance shin, stance thigh, swing thigh,
swing shin; `gaitsim.coordinates`, zero standing, positive swings the foot backward) map to them
linearly, ``theta = E a``:

* ``theta1 = a1``: the stance shin against the vertical (the pinned ankle);
* ``theta2 = a1 - a2``: stance knee flexion (MuJoCo's knee hinge, > 0 with the knee forward);
* ``theta3 = a3 - a2``: swing thigh relative to stance thigh (the hip joint);
* ``theta4 = a4 - a3``: swing knee flexion.

Our motors act on ``m = E_m a`` = (stance hip = a2, stance knee, swing hip = a3, swing knee).
Both torque sets give the generalised forces ``Q_a = E^T u = E_m^T tau`` on the pinned system
(virtual work), so ``u = E^{-T} E_m^T tau``. The paper's cost J = int u^T u dt is always
evaluated in ``u``.

Two dynamics, selectable by name:

* ``"simplified"``: the paper's (2), ``H theta_dd + g(theta) = u`` with H constant diagonal:
  the diagonal of the full pinned inertia matrix in ``theta`` at the standing pose
  (``qpos = 0``, straight vertical legs; a documented choice), and g the model's exact gravity;
* ``"full"``: the multibody dynamics of the MJCF model with the stance tip held, read from
  MuJoCo through `gaitsim.dynamics` (mass matrix, bias forces) and reduced to the 4 pinned
  coordinates: ``u = J_theta^T (M qacc + h)``, ``J_theta = d qpos / d theta``.
"""

from __future__ import annotations

import numpy as np

from gaitsim import dynamics
from gaitsim.errors import ModelError
from gaitsim.models import Biped

__all__ = ["DYNAMICS", "E_JOINT", "E_MOTOR", "PinnedRoussel"]

DYNAMICS = ("simplified", "full")

# theta = E_JOINT @ a (paper joint coordinates from absolute angles)
E_JOINT = np.array(
    [[1.0, 0.0, 0.0, 0.0], [1.0, -1.0, 0.0, 0.0], [0.0, -1.0, 1.0, 0.0], [0.0, 0.0, -1.0, 1.0]]
)
# motor coordinates (stance hip, stance knee, swing hip, swing knee) = E_MOTOR @ a
E_MOTOR = np.array(
    [[0.0, 1.0, 0.0, 0.0], [1.0, -1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0], [0.0, 0.0, -1.0, 1.0]]
)
_E_INV = np.linalg.inv(E_JOINT)
_COS_KNEE_MIN = float(np.cos(1e-4))  # IK never returns an exactly straight (singular) leg


def _check_dynamics(name: str) -> str:
    if name not in DYNAMICS:
        raise ModelError(f"dynamics must be one of {list(DYNAMICS)}, got {name!r}")
    return name


class PinnedRoussel:
    """The pinned 4-DOF ``roussel4`` in the paper's joint coordinates ``theta`` (rad).

    Geometry, masses and gravity are read from the compiled `mujoco.MjModel`; the stance tip is
    at world ``(tip_x, 0)``. All kinematic functions are vectorised over leading axes.

    Args:
        biped: ``load_model("roussel4")``.
        stance: ``"left"`` (only left stance is built; the right is its mirror).
        tip_x: world x of the held stance tip, m.

    Raises:
        ModelError: not ``roussel4`` or a stance other than ``"left"``.
    """

    def __init__(self, biped: Biped, *, stance: str = "left", tip_x: float = 0.0) -> None:
        if biped.name != "roussel4":
            raise ModelError(f"model must be 'roussel4', got {biped.name!r}")
        if stance != "left":
            raise ModelError(f"stance must be 'left' (mirror for the right), got {stance!r}")
        m = biped.model
        self.biped = biped
        self.stance = stance
        self.tip_x = float(tip_x)
        self.l_thigh = float(abs(m.body("left_shin").pos[2]))
        self.l_shank = float(abs(m.site("left_tip").pos[2]))
        self.m_thigh = float(m.body_mass[m.body("left_thigh").id])
        self.m_shank = float(m.body_mass[m.body("left_shin").id])
        self.m_trunk = float(m.body_mass[m.body("trunk").id])
        self.s_thigh = float(abs(m.body_ipos[m.body("left_thigh").id][2]))
        self.s_shank = float(abs(m.body_ipos[m.body("left_shin").id][2]))
        self.gravity = float(-m.opt.gravity[2])
        lt, ls, st, ss = self.l_thigh, self.l_shank, self.s_thigh, self.s_shank
        mt, ms, mtr = self.m_thigh, self.m_shank, self.m_trunk
        # V(a) = g sum K_i cos a_i (+ const): dV/da_i = -g K_i sin a_i
        self._k_grav = np.array(
            [
                ms * (ls - ss) + (2 * mt + mtr + ms) * ls,
                mt * (lt - st) + (mtr + mt + ms) * lt,
                -(mt * st + ms * lt),
                -ms * ss,
            ]
        )
        self._data = biped.make_data(key=None)
        self._p_inv = np.linalg.inv(biped.coordinates.matrix(stance=stance))
        self.h_diag = np.diag(self.mass_matrix_full(np.zeros(4)))

    # --- coordinates -------------------------------------------------------------------------
    @staticmethod
    def theta_from_abs(a: np.ndarray) -> np.ndarray:
        """Returns theta (..., 4) from absolute angles a (..., 4)."""
        return np.asarray(a) @ E_JOINT.T

    @staticmethod
    def abs_from_theta(theta: np.ndarray) -> np.ndarray:
        """Returns absolute angles a (..., 4) from theta (..., 4)."""
        return np.asarray(theta) @ _E_INV.T

    @staticmethod
    def paper_torques(tau: np.ndarray) -> np.ndarray:
        """Returns the paper's torques u (..., 4) from our motor torques tau (..., 4), N*m.

        ``tau`` is in actuator order (left_hip, left_knee, right_hip, right_knee) for the left
        stance: u = E^{-T} E_m^T tau.
        """
        return np.asarray(tau) @ (E_MOTOR @ _E_INV)  # row form of E^{-T} E_m^T tau

    @staticmethod
    def motor_torques(u: np.ndarray) -> np.ndarray:
        """Returns our motor torques tau (..., 4) from the paper's torques u (..., 4), N*m."""
        return np.asarray(u) @ (E_JOINT @ np.linalg.inv(E_MOTOR))

    def hip(self, theta: np.ndarray) -> np.ndarray:
        """Returns the hip position (..., 2), (x, z) in the world frame, m."""
        a = self.abs_from_theta(theta)
        x = self.tip_x + self.l_shank * np.sin(a[..., 0]) + self.l_thigh * np.sin(a[..., 1])
        z = self.l_shank * np.cos(a[..., 0]) + self.l_thigh * np.cos(a[..., 1])
        return np.stack([x, z], axis=-1)

    def swing_foot(self, theta: np.ndarray) -> np.ndarray:
        """Returns the swing tip position (..., 2), (x, z) in the world frame, m."""
        a = self.abs_from_theta(theta)
        h = self.hip(theta)
        dx = self.l_thigh * np.sin(a[..., 2]) + self.l_shank * np.sin(a[..., 3])
        dz = self.l_thigh * np.cos(a[..., 2]) + self.l_shank * np.cos(a[..., 3])
        return np.stack([h[..., 0] - dx, h[..., 1] - dz], axis=-1)

    def leg_ik(self, v: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Inverse kinematics of one leg, knee forward (flexion >= 0).

        Args:
            v: hip minus foot, (..., 2) (x, z), m.

        Returns:
            ``(a_thigh, a_shank, margin)``: absolute angles (...,) rad and ``l_t + l_s - |v|``
            (...,) m (<= 0: out of reach, the angles are those of the straight leg).
        """
        lt, ls = self.l_thigh, self.l_shank
        d = np.hypot(v[..., 0], v[..., 1])
        c = np.clip((d**2 - lt**2 - ls**2) / (2 * lt * ls), -1.0, _COS_KNEE_MIN)
        kappa = np.arccos(c)
        beta = np.arctan2(v[..., 0], v[..., 1])
        a_t = beta - np.arctan2(ls * np.sin(kappa), lt + ls * np.cos(kappa))
        return a_t, a_t + kappa, lt + ls - d

    def boundary_pose(self, *, step: float, knee_bend: float) -> tuple[np.ndarray, np.ndarray]:
        """Returns the symmetric boundary joint angles ``(theta_0, theta_T)``, (4,) each.

        Both tips on the ground ``step`` apart, hip midway, both knees flexed by ``knee_bend``
        (rad); the stance leg starts in front. ``theta_T`` is ``theta_0`` with the legs' roles
        exchanged (the paper's symmetric boundary configurations).
        """
        lt, ls = self.l_thigh, self.l_shank
        d = np.sqrt(lt**2 + ls**2 + 2 * lt * ls * np.cos(knee_bend))
        if not 0 < step / 2 < d:
            raise ModelError(f"step must be in (0, {2 * d:.4f}) m for this knee bend, got {step}")
        h = np.sqrt(d**2 - (step / 2) ** 2)
        front = self.leg_ik(np.array([-step / 2, h]))  # hip behind the foot
        back = self.leg_ik(np.array([step / 2, h]))
        a0 = np.array([front[1], front[0], back[0], back[1]])
        a_t = np.array([back[1], back[0], front[0], front[1]])
        return self.theta_from_abs(a0), self.theta_from_abs(a_t)

    def mujoco_state(
        self, theta: np.ndarray, omega: np.ndarray, alpha: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Returns MuJoCo ``(qpos, qvel, qacc)``, (..., 6) each, of a pinned motion in theta."""
        theta, omega, alpha = (np.asarray(x, float) for x in (theta, omega, alpha))
        a = self.abs_from_theta(theta)
        ad = self.abs_from_theta(omega)
        add = self.abs_from_theta(alpha)
        ls, lt = self.l_shank, self.l_thigh
        s1, c1, s2, c2 = np.sin(a[..., 0]), np.cos(a[..., 0]), np.sin(a[..., 1]), np.cos(a[..., 1])
        hip = self.hip(theta)
        hv = np.stack(
            [
                ls * c1 * ad[..., 0] + lt * c2 * ad[..., 1],
                -ls * s1 * ad[..., 0] - lt * s2 * ad[..., 1],
            ],
            axis=-1,
        )
        ha = np.stack(
            [
                ls * (c1 * add[..., 0] - s1 * ad[..., 0] ** 2)
                + lt * (c2 * add[..., 1] - s2 * ad[..., 1] ** 2),
                -ls * (s1 * add[..., 0] + c1 * ad[..., 0] ** 2)
                - lt * (s2 * add[..., 1] + c2 * ad[..., 1] ** 2),
            ],
            axis=-1,
        )
        coords = self.biped.coordinates
        qpos = coords.from_paper(np.concatenate([hip, a], axis=-1), stance=self.stance)
        qvel = np.concatenate([hv, ad], axis=-1) @ self._p_inv.T
        qacc = np.concatenate([ha, add], axis=-1) @ self._p_inv.T
        return qpos, qvel, qacc

    def _jac_theta(self, theta: np.ndarray) -> np.ndarray:
        """Returns d qpos / d theta, (6, 4), at one configuration."""
        a = self.abs_from_theta(theta)
        jh = np.array(
            [
                [self.l_shank * np.cos(a[0]), self.l_thigh * np.cos(a[1]), 0.0, 0.0],
                [-self.l_shank * np.sin(a[0]), -self.l_thigh * np.sin(a[1]), 0.0, 0.0],
            ]
        )
        return self._p_inv @ np.vstack([jh, np.eye(4)]) @ _E_INV

    def _forwarded(self, qpos: np.ndarray, qvel: np.ndarray):
        import mujoco

        d = self._data
        d.qpos[:] = qpos
        d.qvel[:] = qvel
        mujoco.mj_forward(self.biped.model, d)
        return d

    # --- dynamics ----------------------------------------------------------------------------
    def gravity_torque(self, theta: np.ndarray) -> np.ndarray:
        """Returns g(theta) (..., 4), the gravity generalised force in theta, N*m."""
        a = self.abs_from_theta(theta)
        g_a = -self.gravity * self._k_grav * np.sin(a)
        return g_a @ _E_INV  # E^{-T} g_a, row-vector form

    def potential_energy(self, theta: np.ndarray) -> np.ndarray:
        """Returns V(theta) - V(standing) (...,), J."""
        a = self.abs_from_theta(theta)
        return self.gravity * (np.cos(a) - 1.0) @ self._k_grav

    def mass_matrix_full(self, theta: np.ndarray) -> np.ndarray:
        """Returns the full pinned inertia matrix in theta, (4, 4), at one configuration."""
        qpos, _, _ = self.mujoco_state(theta, np.zeros(4), np.zeros(4))
        d = self._forwarded(qpos, np.zeros(6))
        jt = self._jac_theta(theta)
        return jt.T @ dynamics.mass_matrix(self.biped, d) @ jt

    def inverse(
        self, theta: np.ndarray, omega: np.ndarray, alpha: np.ndarray, *, model: str
    ) -> np.ndarray:
        """Returns the paper's torques u (n, 4) realising the motion (n, 4) arrays, N*m."""
        _check_dynamics(model)
        theta, omega, alpha = (np.atleast_2d(np.asarray(x, float)) for x in (theta, omega, alpha))
        if model == "simplified":
            return alpha * self.h_diag + self.gravity_torque(theta)
        qpos, qvel, qacc = self.mujoco_state(theta, omega, alpha)
        out = np.empty_like(theta)
        for i in range(theta.shape[0]):
            d = self._forwarded(qpos[i], qvel[i])
            f = dynamics.mass_matrix(self.biped, d) @ qacc[i] + dynamics.bias_force(self.biped, d)
            out[i] = self._jac_theta(theta[i]).T @ f
        return out

    def forward(
        self, theta: np.ndarray, omega: np.ndarray, u: np.ndarray, *, model: str
    ) -> np.ndarray:
        """Returns theta_dd (4,) under torques u (4,) at one state, rad/s^2."""
        _check_dynamics(model)
        if model == "simplified":
            return (u - self.gravity_torque(theta)) / self.h_diag
        qpos, qvel, qacc0 = self.mujoco_state(theta, omega, np.zeros(4))
        d = self._forwarded(qpos, qvel)
        jt = self._jac_theta(theta)
        mm = dynamics.mass_matrix(self.biped, d)
        rhs = u - jt.T @ (mm @ qacc0 + dynamics.bias_force(self.biped, d))
        return np.linalg.solve(jt.T @ mm @ jt, rhs)

    def kinetic_energy(self, theta: np.ndarray, omega: np.ndarray, *, model: str) -> float:
        """Returns the kinetic energy at one state under the chosen dynamics, J."""
        _check_dynamics(model)
        if model == "simplified":
            return float(0.5 * np.sum(self.h_diag * omega**2))
        return float(0.5 * omega @ self.mass_matrix_full(theta) @ omega)
