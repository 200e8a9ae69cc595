"""Whole-body inverse dynamics as a QP over MuJoCo's model and state (``controller="wbc"``).

At every control step one quadratic programme is solved over the joint accelerations q̈ (nv)
and the ground reactions f of the held contact points (2 per point: world x, z; the reaction
on the foot), the actuator controls u being linear in them:

* equations of motion, split by rows: the unactuated rows (floating base, passive joints)
  ``M_U q̈ + h_U = J_Uᵀ f`` are equalities; the actuated rows give
  ``u = B_A⁻¹ (M_A q̈ + h_A − J_Aᵀ f)`` (h = bias − passive forces, B = actuation matrix);
* held contacts with contact stabilisation against the soft floor's sinkage and slip:
  ``J q̈ + J̇ q̇ = −K_p (p − p_anchor) − K_d J q̇``, the anchor being where the point was when
  the controller first held it;
* inequalities: friction cones ``|f_x| ≤ μ f_z``, ``f_z ≥ f_min`` and the actuators'
  ``ctrlrange``;
* objective: weighted tracking of the desired accelerations of every actuated joint and of the
  floating base (hip x, z and trunk pitch, each ``q̈_ref + K_d ė + K_p e``), plus small
  regularisation of the controls and the forces.

Built and solved in one compiled call (`replay.wbc_kernels.rigid_whole_body_torques`:
Goldfarb and Idnani's dual active-set method, ~30 µs with the build on the development machine,
the single replay's quiet passes in one compiled loop, `replay.quiet`), which agrees with DAQP
to ~1e-8 (tested). Where it does not solve the programme (degenerate, or infeasible), DAQP (a
dual active-set QP solver, a wheel) solves the numpy build through its direct API (34 µs per
solve against 133 µs through `qpsolvers` for 19 variables and 39 constraints); counted in
`WholeBodyQP.daqp_steps`. If the programme is infeasible (a plan that needs more torque than the
actuators have), it is solved again without the torque bounds and the controls are clipped;
each such step is counted in `WholeBodyQP.infeasible_steps`.
"""

from __future__ import annotations

import dataclasses
from ctypes import c_int

import daqp
import mujoco
import numpy as np

from gaitsim import dynamics
from gaitsim.models import Biped
from replay import soft_contact, soft_kernels, wbc_kernels
from replay.controller import Gains, ctrl_bounds

__all__ = ["WbcWeights", "WholeBodyQP", "default_task_gains", "default_weights"]

_EQUALITY = 5  # DAQP sense flags: ACTIVE | IMMUTABLE
_FREE = 1e30  # DAQP's infinite bound
_RANK_TOL = 1e-9  # relative singular value below which a contact row is dependent
_G_STEP = 1e-3  # m/s^2 or rad/s^2: G's difference step (the soft contacts are smooth on it)


@dataclasses.dataclass(frozen=True)
class WbcWeights:
    """Weights and gains of the whole-body QP.

    Attributes:
        joints: weight of the actuated joints' acceleration tracking, (rad/s^2)^-2.
        base: weight of the hip position tracking (rootx, rootz), (m/s^2)^-2.
        trunk: weight of the trunk pitch tracking (rooty), (rad/s^2)^-2.
        ctrl: regularisation of the actuator controls, (N*m)^-2.
        force: regularisation of the contact forces, N^-2.
        contact_kp: contact position stabilisation gain, 1/s^2.
        contact_kd: contact velocity stabilisation gain, 1/s.
        f_min: least normal force of a held contact point, N.
        hold: weight of the held points' stabilised accelerations in `SoftWholeBody`'s
            objective, (m/s^2)^-2 (the rigid QP holds them as equalities).
        ctrl_ref: weight of the controls' distance to the reference's own torques in
            `SoftWholeBody`'s objective, (N*m)^-2, where the reference has torques. Off (0)
            by default, by measurement (kaddar9; the card's "Active 2.0 and 2.1 m/s"): of the
            109 consistent committed optima 72 hold every check without it, and 73, 72, 73,
            79, 75, 71, 72 with 3e-4 ... 3e-3, verdicts near a tolerance moving both ways; at
            1e-3 the gait-margins experiment's re-optimised gaits hold less (22 of the 30 then
            failing optima against 34 of 37 without it: four 1.8 m/s gaits that hold without
            it fail with it).
    """

    joints: float = 1.0
    base: float = 10.0
    trunk: float = 10.0
    ctrl: float = 1e-6
    force: float = 1e-8
    contact_kp: float = 100.0
    contact_kd: float = 20.0
    f_min: float = 1.0
    hold: float = 0.0
    ctrl_ref: float = 0.0


def default_weights() -> WbcWeights:
    """Returns the documented default weights (see `WbcWeights`)."""
    return WbcWeights()


def default_task_gains() -> Gains:
    """The whole-body controllers' default tracking gains: K_p = 1600 /s², K_d = 80 /s.

    Critically damped like computed torque's 400/40, four times stiffer. Chosen by measurement
    (kaddar9: the 37 consistent committed speed-sweep optima under re-anchored ``"wbc-soft"``,
    10 steps; held every check / completed 10 steps): 400/40 13/27, 900/60 15/27, 1225/70
    14/33, 1600/80 15/35, 2025/90 11/34, 2500/100 9/34, 3600/120 7/35; the rigid ``"wbc"``
    7/22 at 400/40, 8/24 at 1600/80. The gains were chosen on the gaits they are judged on.
    """
    return Gains(kp=1600.0, kd=80.0)


class ContactAnchors:
    """Held contact points, their anchors and their stabilised accelerations.

    A point's anchor is where it was when it was first held (the soft floor's sinkage
    included); it is forgotten when the point is no longer held. The desired acceleration of a
    held point is ``−K_p (p − p_anchor) − K_d v`` (world x, z).
    """

    def __init__(self, biped: Biped, weights: WbcWeights):
        self.biped = biped
        self.weights = weights
        self._jac = np.zeros((3, biped.nv))
        self._jdot = np.zeros((3, biped.nv))
        nsite = biped.model.nsite
        self.anchor = np.zeros((nsite, 2))  # by site id, where ``anchored``
        self.anchored = np.zeros(nsite, np.uint8)

    def rows(
        self, data: mujoco.MjData, contacts: tuple[str, ...]
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """J (2k, nv), J̇q̇ (2k,) and the desired accelerations (2k,) of the held points."""
        m, w = self.biped.model, self.weights
        k = len(contacts)
        jac, jdq, acc = np.zeros((2 * k, self.biped.nv)), np.zeros(2 * k), np.zeros(2 * k)
        sids = [m.site(site).id for site in contacts]
        self.anchored[np.setdiff1d(np.arange(m.nsite), sids)] = 0
        for i, sid in enumerate(sids):
            pos = data.site_xpos[sid][[0, 2]]
            if not self.anchored[sid]:
                self.anchor[sid], self.anchored[sid] = pos, 1
            anchor = self.anchor[sid]
            mujoco.mj_jacSite(m, data, self._jac, None, sid)
            mujoco.mj_jacDot(m, data, self._jdot, None, data.site_xpos[sid], m.site_bodyid[sid])
            rows = self._jac[[0, 2]]
            jac[2 * i : 2 * i + 2] = rows
            jdq[2 * i : 2 * i + 2] = self._jdot[[0, 2]] @ data.qvel
            acc[2 * i : 2 * i + 2] = -w.contact_kp * (pos - anchor) - w.contact_kd * (
                rows @ data.qvel
            )
        return jac, jdq, acc


def _has_torques(ctrl_ref: np.ndarray | None) -> bool:
    """Whether a reference sample gives torques (a gait imported without them has zeros)."""
    return ctrl_ref is not None and bool(np.any(np.asarray(ctrl_ref) != 0.0))


class _WholeBody:
    """What both whole-body controllers share: the biped's index sets, gains and weights."""

    def __init__(self, biped: Biped, gains: Gains | None, weights: WbcWeights | None):
        self.biped = biped
        self.gains = gains or default_task_gains()
        self.weights = weights or default_weights()
        self.act = np.asarray(biped.actuated_dofs)
        self.unact = np.setdiff1d(np.arange(biped.nv), self.act)
        self.base = np.array([biped.root_index(r) for r in ("x", "z")])
        # the trunk pitch where the root has one (roussel4's hips carry no trunk: no rooty)
        pitch = biped.root_joints.get("pitch")
        self.pitch = biped.root_index("pitch") if pitch in biped.joint_names else None
        gear = np.asarray(biped.actuation_matrix)[self.act, np.arange(biped.nu)]
        self.inv_gear = 1.0 / gear
        self.lo, self.hi = ctrl_bounds(biped)
        self.limited = np.isfinite(self.lo) | np.isfinite(self.hi)  # actuators with a bound
        self.anchors = ContactAnchors(biped, self.weights)
        w = self.weights
        self.tracking_weight = np.zeros(biped.nv)  # of each coordinate's desired acceleration
        self.tracking_weight[self.act] = w.joints
        self.tracking_weight[self.base] = w.base
        if self.pitch is not None:
            self.tracking_weight[self.pitch] = w.trunk
        self.infeasible_steps = 0
        self.calls = 0

    def torques(self, model: mujoco.MjModel, data: mujoco.MjData, reference, phase) -> np.ndarray:
        """`replay.control.Controller`: the controls at the reference sample and phase."""
        return self(data, reference.qpos, reference.qvel, reference.qacc, tuple(phase.contacts))

    def _desired(
        self, data: mujoco.MjData, qpos_ref: np.ndarray, qvel_ref: np.ndarray, qacc_ref: np.ndarray
    ) -> np.ndarray:
        """The desired accelerations (PD law on every coordinate), (nv,).

        The objective weighs them by `tracking_weight`.
        """
        g = self.gains
        return qacc_ref + g.kd * (qvel_ref - data.qvel) + g.kp * (qpos_ref - data.qpos)


class WholeBodyQP(_WholeBody):
    """The whole-body QP controller of one biped; see the module docstring."""

    def __init__(
        self,
        biped: Biped,
        gains: Gains | None = None,
        weights: WbcWeights | None = None,
        *,
        mu: float | None = None,
    ):
        super().__init__(biped, gains, weights)
        self.mu = dynamics.floor_friction(biped) if mu is None else float(mu)
        self._m = np.zeros((biped.nv, biped.nv))
        self.compiled = True  # the compiled active-set solve first (False: DAQP only)
        self.daqp_steps = 0  # calls solved by DAQP
        self.clipped_steps = 0
        self.last: dict[str, np.ndarray] = {}

    def __call__(
        self,
        data: mujoco.MjData,
        qpos_ref: np.ndarray,
        qvel_ref: np.ndarray,
        qacc_ref: np.ndarray,
        contacts: tuple[str, ...],
    ) -> np.ndarray:
        """Returns the actuator controls (nu,) at the state in ``data``.

        ``data`` must hold the position and velocity stages (`mujoco.mj_step1` or
        `mujoco.mj_forward`); ``contacts`` are the contact sites the phase holds. The solution
        (qacc, forces by site, controls, solver status) is kept in `last`.
        """
        b, w = self.biped, self.weights
        nv, nu, k = b.nv, b.nu, len(contacts)
        n = nv + 2 * k
        m = b.model
        sites = np.array([m.site(c).id for c in contacts], np.intp)
        x, raw = np.empty(n), np.empty(nu)
        solved = self.compiled and wbc_kernels.rigid_whole_body_torques(
            np.array([m._address, data._address], np.intp), data.qpos, data.qvel,
            data.site_xpos, data.qfrc_bias, data.qfrc_passive, qpos_ref, qvel_ref, qacc_ref,
            float(self.gains.kp), float(self.gains.kd), self.tracking_weight, self.act,
            self.unact, self.inv_gear, w.ctrl, w.force, w.contact_kp, w.contact_kd, w.f_min,
            self.mu, sites, m.site_bodyid[sites], self.anchors.anchor, self.anchors.anchored,
            self.lo, self.hi, self.limited, raw, x,
        )  # fmt: skip
        if solved:
            return self._controls(x, raw, contacts, "optimal")
        mujoco.mj_fullM(b.model, data, self._m)
        h = np.asarray(data.qfrc_bias) - np.asarray(data.qfrc_passive)
        jac, jdq, acc = self.anchors.rows(data, tuple(contacts))
        # controls as a linear map of x = [qacc, f]: u = T x + t0
        T = np.zeros((nu, n))
        T[:, :nv] = self._m[self.act] * self.inv_gear[:, None]
        T[:, nv:] = -jac[:, self.act].T * self.inv_gear[:, None]
        t0 = h[self.act] * self.inv_gear
        # objective 1/2 x'Hx + f'x
        desired, weight = self._desired(data, qpos_ref, qvel_ref, qacc_ref), self.tracking_weight
        H = np.zeros((n, n))
        H[:nv, :nv] = np.diag(weight)
        H[nv:, nv:] += w.force * np.eye(2 * k)
        H += w.ctrl * T.T @ T
        lin = np.zeros(n)
        lin[:nv] = -weight * desired
        lin += w.ctrl * T.T @ t0
        H[np.diag_indices(n)] += 1e-10  # strictly convex also where a weight is zero
        # equalities: unactuated rows of the equations of motion, held contacts
        a_eq = [np.hstack([self._m[self.unact], -jac[:, self.unact].T])]
        b_eq = [-h[self.unact]]
        if k:  # independent rows only: two points of one rigid foot give 3 of their 4 rows
            u_svd, sv, _ = np.linalg.svd(jac, full_matrices=False)
            basis = u_svd[:, sv > _RANK_TOL * sv[0]].T
            a_eq.append(np.hstack([basis @ jac, np.zeros((basis.shape[0], 2 * k))]))
            b_eq.append(basis @ (acc - jdq))
        # inequalities: cones and f_min per point, then the controls' bounds
        a_in, up, low = [], [], []
        for i in range(k):
            row = np.zeros((3, n))
            row[0, nv + 2 * i], row[0, nv + 2 * i + 1] = 1.0, -self.mu  # f_x - mu f_z <= 0
            row[1, nv + 2 * i], row[1, nv + 2 * i + 1] = -1.0, -self.mu  # -f_x - mu f_z <= 0
            row[2, nv + 2 * i + 1] = 1.0  # f_z >= f_min
            a_in.append(row)
            up += [0.0, 0.0, _FREE]
            low += [-_FREE, -_FREE, w.f_min]
        limited = self.limited
        a_lim = T[limited]
        lim_lo = np.where(np.isfinite(self.lo), self.lo, -_FREE)[limited] - t0[limited]
        lim_hi = np.where(np.isfinite(self.hi), self.hi, _FREE)[limited] - t0[limited]
        x, status = self._solve(H, lin, a_eq, b_eq, a_in, up, low, a_lim, lim_lo, lim_hi)
        self.daqp_steps += 1
        return self._controls(x, T @ x + t0, contacts, status)

    def count_compiled(self, stats: np.ndarray) -> None:
        """Adds the compiled passes' counts (calls, left to DAQP, clipped; `replay.quiet`)."""
        self.calls += int(stats[0]) - int(stats[1])  # an unsolved call is taken again
        self.clipped_steps += int(stats[2])

    def _controls(self, x, ctrl, contacts, status: str) -> np.ndarray:
        """The clipped controls of a solution ``x``, its record in `last` and the counters."""
        nv = self.biped.nv
        clipped = np.clip(ctrl, self.lo, self.hi)
        self.clipped_steps += bool(np.any(clipped != ctrl))
        self.calls += 1
        self.last = {
            "qacc": x[:nv],
            "forces": {s: x[nv + 2 * i : nv + 2 * i + 2] for i, s in enumerate(contacts)},
            "ctrl": ctrl,
            "status": status,
        }
        return clipped

    def _solve(self, H, lin, a_eq, b_eq, a_in, up, low, a_lim, lim_lo, lim_hi):
        """Solves the QP with DAQP; without the torque bounds if it is infeasible with them."""
        eq = np.vstack(a_eq)
        beq = np.concatenate(b_eq)
        blocks = [eq, *a_in]
        upper = [beq, np.asarray(up, float)]
        lower = [beq, np.asarray(low, float)]
        sense = [np.full(eq.shape[0], _EQUALITY), np.zeros(len(up))]
        for with_limits in (True, False):
            rows = blocks + ([a_lim] if with_limits else [])
            u = upper + ([lim_hi] if with_limits else [])
            lo = lower + ([lim_lo] if with_limits else [])
            s = sense + ([np.zeros(a_lim.shape[0])] if with_limits else [])
            x, _, flag, _ = daqp.solve(
                np.ascontiguousarray(H),
                np.ascontiguousarray(lin),
                np.ascontiguousarray(np.vstack(rows)),
                np.ascontiguousarray(np.concatenate(u)),
                np.ascontiguousarray(np.concatenate(lo)),
                np.ascontiguousarray(np.concatenate(s).astype(c_int)),
            )
            if flag == 1:
                return np.asarray(x), "optimal" if with_limits else "torque-limits-relaxed"
            if with_limits:
                self.infeasible_steps += 1
        return np.asarray(x), f"infeasible ({flag})"


class SoftWholeBody(_WholeBody):
    """Whole-body tracking through MuJoCo's own soft contacts (``controller="wbc-soft"``).

    The rigid QP of `WholeBodyQP` plans reactions that MuJoCo's soft contacts only give with
    sub-millimetre penetrations and slip nothing feeds back (measured: the kaddar9 active-arm
    optimum at 1 m/s, which computed torque through `mujoco.mj_inverse` holds for 10 steps,
    misses a toe impact at step 3 under the rigid QP even with pure joint tracking). Here the
    contact forces are MuJoCo's: the unknowns are the joint accelerations q̈ alone, and the
    unactuated rows of MuJoCo's inverse dynamics ``qfrc_inverse(q̈)`` (floating base, passive
    joints; soft contacts and friction cones included, as MuJoCo models them) must vanish.
    One Gauss-Newton step of

        min  Σ_i w_i (q̈_i − q̈des_i)²   s.t.  qfrc_inverse_U(q̈) = 0,  lo ≤ u(q̈) ≤ hi

    linearised at q̈des (``G = ∂qfrc_inverse/∂q̈`` by finite differences in MuJoCo) gives the
    actuated accelerations, which trade joint tracking against floating-base tracking (hip x, z,
    trunk pitch); `replay.soft_contact.SoftContactComputedTorque` then solves the unactuated
    rows exactly for them by Newton's method from the plan, so that the simulation realises it.

    Without actuator bounds (every bundled model: ``ctrllimited="false"``) and without the held
    points' term (``hold`` = 0, the default) the programme is an equality-constrained least
    squares with a closed form, ``d = −W⁻¹ G_Uᵀ (G_U W⁻¹ G_Uᵀ)⁻¹ r0_U``, and the whole control
    law is one compiled call (`replay.soft_kernels.whole_body_torques`, `closed_form`). Its
    ``G_U`` needs only the Jacobian's columns in the unactuated directions: ``G`` is symmetric,
    the Hessian of MuJoCo's convex inverse-dynamics cost (3 forward differences for kaddar9
    instead of ``mjd_inverseFD``'s 11). Otherwise DAQP solves it over ``mjd_inverseFD``'s
    Jacobian. The two agree to 1e-7 (tested); the single replay then takes its quiet passes
    in one compiled loop (`replay.quiet`).

    With `WbcWeights.ctrl_ref` > 0 (opt-in, `replay.ReplayOptions.wbc_weights`) and a reference
    that gives torques, the objective also pulls the controls toward them, ``ctrl_ref |u(q̈) −
    u_ref|²`` with ``u(q̈) = B⁺ qfrc_inverse(q̈)`` linearised: the tracking alone leaves free
    how a flat foot's load is shared between heel and toe, which the gait's own torques carry
    (measured on the kaddar9 active optimum at 2 m/s: the stance ankle's torque 4-6 N·m from
    the reference's over most of the single support, the toe lifting). The programme is then
    dense and needs every column of ``G`` (11 forward differences for kaddar9 instead of 3;
    still in closed form and compiled).
    """

    def __init__(
        self,
        biped: Biped,
        gains: Gains | None = None,
        weights: WbcWeights | None = None,
    ):
        from replay.soft_contact import SoftContactComputedTorque

        super().__init__(biped, gains, weights)
        self.exact = SoftContactComputedTorque(biped, self.gains)
        # what does not change between calls: the weights, the bounds' rows, the senses
        self._h0 = np.diag(self.tracking_weight + 1e-9)  # strictly convex where a weight is zero
        lim = self.limited
        self._hi_lim = np.where(np.isfinite(self.hi), self.hi, _FREE)[lim]
        self._lo_lim = np.where(np.isfinite(self.lo), self.lo, -_FREE)[lim]
        # without actuator bounds and the held points' term, the programme has a closed form
        self.closed_form = not lim.any() and self.weights.hold == 0
        self.g_step = _G_STEP
        self.buffers = (np.empty(biped.nv), np.empty(biped.nv), np.empty(biped.nu))
        self._no_ctrl = np.zeros(biped.nu)  # no reference torques: no such term
        self._sense = np.concatenate(
            [np.full(self.unact.size, _EQUALITY), np.zeros(int(lim.sum()))]
        ).astype(c_int)

    @property
    def clipped_steps(self) -> int:
        """Controller calls whose controls were clipped to ``ctrlrange``."""
        return self.exact.clipped_steps

    def torques(self, model: mujoco.MjModel, data: mujoco.MjData, reference, phase) -> np.ndarray:
        """`replay.control.Controller`: the controls at the reference sample and phase."""
        return self(
            data, reference.qpos, reference.qvel, reference.qacc, tuple(phase.contacts),
            ctrl_ref=reference.ctrl,
        )  # fmt: skip

    def __call__(
        self,
        data: mujoco.MjData,
        qpos_ref: np.ndarray,
        qvel_ref: np.ndarray,
        qacc_ref: np.ndarray,
        contacts: tuple[str, ...] = (),
        ctrl_ref: np.ndarray | None = None,
    ) -> np.ndarray:
        """Returns the actuator controls (nu,) at the state in ``data`` (position, velocity).

        ``ctrl_ref`` (nu,): the reference's torques at the sample, pulled toward with weight
        `WbcWeights.ctrl_ref` (None, or all zeros: a gait without torques, no such term).
        """
        w, nv = self.weights, self.biped.nv
        if self.closed_form:
            return self._fast(data, qpos_ref, qvel_ref, qacc_ref, ctrl_ref)
        des = self._desired(data, qpos_ref, qvel_ref, qacc_ref)
        # r0 = qfrc_inverse(des) and G = its forward differences, in MuJoCo (mjd_inverseFD)
        r0, g_t = np.empty(nv), np.empty((nv, nv))
        soft_kernels.inverse_jacobian(
            np.array([self.biped.model._address, data._address], np.intp), data.qacc,
            data.qfrc_inverse, des, _G_STEP, r0, g_t,
        )  # fmt: skip
        G = g_t.T
        # the step d from des: min d'Wd + hold |J (des + d) + J̇q̇ - a_hold|^2 (+ regularisation)
        # s.t. r0_U + G_U d = 0 and bounds on u
        H = self._h0.copy()
        lin = np.zeros(nv)
        if contacts and w.hold > 0:
            jac, jdq, acc = self.anchors.rows(data, tuple(contacts))
            miss = jac @ des + jdq - acc
            H += w.hold * jac.T @ jac
            lin += w.hold * jac.T @ miss
        if w.ctrl_ref > 0 and _has_torques(ctrl_ref):  # w |B⁺(r0 + G d) − u_ref|²
            bplus = self.exact.bplus
            A = bplus @ G
            H += w.ctrl_ref * A.T @ A
            lin += w.ctrl_ref * A.T @ (bplus @ r0 - np.asarray(ctrl_ref, float))
        lim = self.limited
        t0 = r0[self.act] * self.inv_gear
        rows = np.vstack([G[self.unact], (G[self.act] * self.inv_gear[:, None])[lim]])
        free = -r0[self.unact]
        d, _, flag, _ = daqp.solve(
            H,
            lin,
            rows,
            np.concatenate([free, self._hi_lim - t0[lim]]),
            np.concatenate([free, self._lo_lim - t0[lim]]),
            self._sense,
        )
        if flag != 1:  # no step within the torque bounds: track the joints as computed torque
            self.infeasible_steps += 1
            d = np.zeros(nv)
        plan = des + np.asarray(d)
        self.calls += 1
        # the exact soft-contact solve for the planned actuated accelerations, from the plan
        return self.exact.realise(data, plan, start=plan)

    def count_compiled(self, stats: np.ndarray) -> None:
        """Adds the compiled passes' counts (calls, singular, clipped, worst residual)."""
        ex, calls = self.exact, int(stats[0])
        self.calls += calls
        self.infeasible_steps += int(stats[1])
        ex.calls += calls
        ex.clipped_steps += int(stats[2])
        ex.worst_residual = max(ex.worst_residual, float(stats[3]))

    def _fast(self, data, qpos_ref, qvel_ref, qacc_ref, ctrl_ref) -> np.ndarray:
        """`__call__` in one compiled call (`replay.soft_kernels.whole_body_torques`)."""
        ex, g = self.exact, self.gains
        ur = self._no_ctrl if ctrl_ref is None else np.asarray(ctrl_ref, float)
        residual, singular, clipped = soft_kernels.whole_body_torques(
            np.array([self.biped.model._address, data._address], np.intp), data.qacc,
            data.qfrc_inverse, data.qpos, data.qvel, qpos_ref, qvel_ref, qacc_ref, ur,
            float(g.kp), float(g.kd), self.tracking_weight, float(self.weights.ctrl_ref),
            self.unact, _G_STEP, soft_contact.TOL, soft_contact.MAX_NEWTON, soft_contact.FD_STEP,
            ex.bplus, ex.lo, ex.hi, *self.buffers,
        )  # fmt: skip
        self.calls += 1
        self.infeasible_steps += singular
        ex.calls += 1
        ex.clipped_steps += clipped
        ex.worst_residual = max(ex.worst_residual, float(residual))
        return self.buffers[2].copy()
