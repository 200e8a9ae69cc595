"""Ballistic single support of the point-foot biped (Aoustin & Formal'skii 2008, sec. III-A).

With zero torque and the stance tip fixed, find the initial velocity that carries the biped from
the boundary configuration X(0) (legs straight, tips a half step L apart, trunk vertical,
arms at q6 = a, q7 = -a) to the mirrored configuration X(T) in time T. The boundary value
problem is solved in the 7 angles of the biped (the hip position follows from the fixed tip):
multiple shooting (8 segments) from a shaped initial guess or a neighbouring solution, Newton
with Broyden updates on MuJoCo's constrained dynamics (DOP853, rtol 1e-9 then 1e-12), then a
single-shooting polish drives the endpoint residual of one integration below 1e-8. The
integrations run compiled (`gaitsim.gaits.stance_kernel`: the right-hand side on MuJoCo's C
functions, scipy's DOP853 step for step); `StanceDynamics.accel` and `StanceDynamics.flow` are
the Python references they are tested against.

The problem is symmetric under reflection x -> -x combined with time reversal, so solutions come
in three kinds (branches):

* ``"knee-forward"``: non-symmetric, the swing knee flexes with the knee ahead of the foot, as
  in human walking and in the paper (its Figs. 6-8). The default.
* ``"knee-backward"``: the reflected, time-reversed image of the first (a bird-like knee).
* ``"symmetric"``: symmetric about T/2; it passes through the all-vertical configuration at
  T/2, where the straight swing leg grazes the floor, so it is never admissible.

Coordinates: MuJoCo ``qpos``/``qvel`` of the `Biped`; the reduced coordinates are
``qpos[2:]`` (``rooty`` and the six joints), the stance tip is at the world origin.

Size: the stance dynamics, the shooting BVP and the finite-pulse check of the impulsive model
share `StanceDynamics` and its integrators.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Mapping
from typing import Any

import mujoco
import numpy as np
import scipy.integrate
import threadpoolctl

from gaitsim import dynamics, impulsive
from gaitsim.errors import GaitsimError, ModelError
from gaitsim.gaits import stance_kernel
from gaitsim.models import Biped

__all__ = [
    "BRANCHES",
    "BallisticSolution",
    "StanceDynamics",
    "boundary_configurations",
    "classify_branch",
    "solve_ballistic",
]

BRANCHES = ("knee-forward", "knee-backward", "symmetric")
_RTOL = 1e-12  # DOP853 relative tolerance of the final integration
_ATOL = 1e-12
_JAC_STEPS = 6  # fixed RK4 steps per segment of the finite-difference segment Jacobians
_RTOL_COARSE = 1e-9  # Newton residuals until the defects fall below _SWITCH
_SWITCH = 1e-8  # rad, rad/s
_FD_STEP = 1e-6  # rad/s
_SAMPLE_DT = 1e-3  # s, dense output sampling
_NO_SAMPLES = np.zeros(0)


class BallisticError(GaitsimError):
    """The boundary value problem did not converge."""


def _check_model(biped: Biped) -> tuple[str, str]:
    if biped.name != "aoustin7":
        raise ModelError(
            "the ballistic gait needs a point-foot biped with arms ('aoustin7'),"
            f" got {biped.name!r}"
        )
    return "left_tip", "right_tip"


def boundary_configurations(
    biped: Biped, *, L: float, arm_amplitude: float, stance: str = "left"
) -> tuple[np.ndarray, np.ndarray]:
    """Returns ``(qpos0, qposT)`` (nq,), the boundary configurations of a ballistic half step.

    At t = 0 the stance leg is in front (its tip at the world origin), the swing leg behind, both
    straight, the tips ``L`` apart; trunk vertical; stance-side arm at ``+a`` (swung back),
    swing-side arm at ``-a`` (swung forward), the normal arm mode. At T the legs and arms have
    swapped roles (the mirror image).

    Args:
        biped: ``aoustin7``.
        L: half-step length (distance between the tips), m.
        arm_amplitude: a, rad.
        stance: physical stance leg.
    """
    _check_model(biped)
    p = {row.symbol: row.value for row in biped.parameters}
    leg = p["l1"] + p["l2"]
    if not 0 < L < 2 * leg:
        raise ModelError(f"L must be in (0, {2 * leg:.3f}) m for straight legs, got {L!r}")
    alpha = float(np.arcsin(L / 2 / leg))
    out = []
    for sign in (-1.0, 1.0):  # -1: start (stance foot forward), +1: end
        x = np.zeros(biped.nq)
        names = biped.coordinates.names
        x[names.index("x")] = sign * L / 2
        x[names.index("y")] = leg * np.cos(alpha)
        x[names.index("q1")] = x[names.index("q2")] = sign * alpha
        x[names.index("q4")] = x[names.index("q5")] = -sign * alpha
        x[names.index("q6")] = -sign * arm_amplitude
        x[names.index("q7")] = sign * arm_amplitude
        out.append(biped.from_paper(x, stance=stance))
    return out[0], out[1]


class StanceDynamics:
    """Dynamics with one tip fixed, in the reduced coordinates ``qpos[2:]``, under constant torque.

    Calls only the MuJoCo pipeline stages it needs (kinematics, COM, composite inertia,
    velocities, RNE, passive forces); the hip translation does not enter the dynamics, so it is
    placed afterwards to put the stance tip at the world origin. Owns one `mujoco.MjData`;
    not thread-safe (build one per thread).
    """

    def __init__(self, biped: Biped, stance_site: str, *, ctrl: np.ndarray | None = None):
        self.biped = biped
        self.model = biped.model
        self.data = mujoco.MjData(self.model)
        self.site = self.model.site(stance_site).id
        self.body = self.model.site_bodyid[self.site]
        ctrl = np.zeros(biped.nu) if ctrl is None else np.asarray(ctrl, dtype=float)
        self.generalized_ctrl = biped.actuation_matrix @ ctrl
        self._jac = np.zeros((3, biped.nv))
        self._jacdot = np.zeros((3, biped.nv))
        self._bias = np.zeros(biped.nv)
        self._stack = np.zeros((3, biped.nv))
        self._minv = np.zeros((3, biped.nv))
        self._springs = bool(np.any(self.model.jnt_stiffness))
        self._kernel = stance_kernel.Context(
            self.model, self.data, self.site, self.generalized_ctrl
        )
        self._qacc = np.zeros(biped.nv)
        self._lam = np.zeros(2)
        self.nfev = 0

    def _position(self, th: np.ndarray) -> np.ndarray:
        m, d = self.model, self.data
        d.qpos[:2] = 0.0
        d.qpos[2:] = th
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        mujoco.mj_jacSite(m, d, self._jac, None, self.site)
        return self._jac[::2]  # rows x and z (a view)

    def full_state(self, th: np.ndarray, thd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Returns ``(qpos, qvel)`` with the stance tip at the world origin and at rest."""
        jac = self._position(th)
        tip = self.data.site_xpos[self.site]
        return np.r_[-tip[0], -tip[2], th], np.r_[-jac[:, 2:] @ thd, thd]

    def accel(self, th: np.ndarray, thd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Returns ``(qacc (nv,), ground force (F_x, F_z))`` at a reduced state."""
        m, d = self.model, self.data
        jac = self._position(th)
        d.qvel[:2] = -jac[:, 2:] @ thd
        d.qvel[2:] = thd
        mujoco.mj_crb(m, d)
        mujoco.mj_factorM(m, d)  # sparse L^T D L of M, reused by the three solves below
        mujoco.mj_comVel(m, d)
        mujoco.mj_rne(m, d, 0, self._bias)
        rhs = self.generalized_ctrl - self._bias
        if self._springs:
            mujoco.mj_passive(m, d)
            rhs = rhs + d.qfrc_passive
        mujoco.mj_jacDot(m, d, self._jacdot, None, d.site_xpos[self.site], self.body)
        jdq = self._jacdot[::2] @ d.qvel
        self._stack[:2] = jac
        self._stack[2] = rhs
        mujoco.mj_solveM(m, d, self._minv, self._stack)  # M^-1 [J^T, rhs], rows
        # 2 x 2 Schur complement J M^-1 J^T, solved in closed form
        s = jac @ self._minv[:2].T
        b = -jdq - jac @ self._minv[2]
        det = s[0, 0] * s[1, 1] - s[0, 1] * s[1, 0]
        lam = np.array(
            [(s[1, 1] * b[0] - s[0, 1] * b[1]) / det, (s[0, 0] * b[1] - s[1, 0] * b[0]) / det]
        )
        self.nfev += 1
        return self._minv[2] + lam @ self._minv[:2], lam

    def rhs(self, t: float, y: np.ndarray) -> np.ndarray:
        """First-order reduced dynamics, y = (th, thd) (14,): `accel` compiled.

        `gaitsim.gaits.stance_kernel.accel` makes the same MuJoCo calls as `accel` (equal to
        rounding, ~1e-13 in qacc; a test compares).
        """
        n = y.size // 2
        out = np.empty_like(y)
        out[:n] = y[n:]
        stance_kernel.accel(*self._kernel.args, y, self._qacc, self._lam)
        self.nfev += 1
        out[n:] = self._qacc[2:]
        return out

    def rk4(self, y: np.ndarray, t0: float, t1: float, steps: int) -> np.ndarray:
        """The state at ``t1`` from ``y`` at ``t0`` by ``steps`` classical RK4 steps.

        A fixed step sequence makes the flow a smooth map of ``y``, so its finite differences
        carry no step-size-control noise (the segment Jacobians of the shooting Newton).
        """
        self.nfev += 4 * steps
        return stance_kernel.rk4(
            *self._kernel.args, np.asarray(y, float), float(t0), float(t1), int(steps)
        )

    def flow_end(
        self,
        y: np.ndarray,
        t0: float,
        t1: float,
        *,
        rtol: float = _RTOL,
        samples: np.ndarray | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """``(state at t1, states at samples (len(samples), 14))``: `flow` in compiled code.

        scipy's DOP853 step for step (`gaitsim.gaits.stance_kernel.dop853`), the samples from
        its dense output; equal to `flow` to rounding.
        """
        samples = _NO_SAMPLES if samples is None else np.asarray(samples, float)
        out = np.empty((samples.size, np.size(y)))
        end, nfev, ok = stance_kernel.dop853(
            *self._kernel.args,
            np.asarray(y, float),
            float(t0),
            float(t1),
            rtol,
            _ATOL,
            samples,
            out,
        )
        self.nfev += nfev
        if not ok:
            raise BallisticError("integration failed: required step size is less than spacing")
        return end, out

    def flow(
        self, y: np.ndarray, t0: float, t1: float, *, rtol: float = _RTOL, dense: bool = False
    ):
        """Integrates the reduced dynamics from ``y`` at ``t0`` to ``t1`` with scipy's DOP853.

        The reference of `flow_end`, which the BVP uses.
        """
        sol = scipy.integrate.solve_ivp(
            self.rhs, (t0, t1), y, method="DOP853", rtol=rtol, atol=_ATOL, dense_output=dense
        )
        if not sol.success:
            raise BallisticError(f"integration failed: {sol.message}")
        return sol


@dataclasses.dataclass(frozen=True)
class BallisticSolution:
    """A ballistic half step.

    Attributes:
        branch: ``"knee-forward"``, ``"knee-backward"`` or ``"symmetric"`` (see module doc).
        L, T, arm_amplitude: the problem, m, s, rad.
        stance: physical stance leg.
        t: sample times, (N,), s, from 0 to T.
        qpos, qvel, qacc: MuJoCo coordinates along the motion, (N, nq).
        ground_force: stance-tip ground reaction (F_x, F_z), (N, 2), N.
        swing_height: swing tip height, (N,), m.
        com: centre of mass (x, z), (N, 2), m.
        qvel0: X-dot^a, the initial velocity, (nv,).
        qvelT: X-dot^b, the final velocity, (nv,).
        residual: max endpoint error of the 7 angles, rad.
        min_normal_force: min F_z over the motion, N (admissible: > 0).
        min_clearance: min swing-tip height over 0 < t < T (admissible: > 0), m.
        com_excursion: max - min of the COM height over the step, m.
        energy_drift: max |E(t) - E(0)| along the samples, J.
        admissible: both admissibility conditions of sec. III-A hold.
        report: solver report (iterations, residual history, evaluations, wall time).
    """

    branch: str
    L: float
    T: float
    arm_amplitude: float
    stance: str
    t: np.ndarray
    qpos: np.ndarray
    qvel: np.ndarray
    qacc: np.ndarray
    ground_force: np.ndarray
    swing_height: np.ndarray
    com: np.ndarray
    qvel0: np.ndarray
    qvelT: np.ndarray
    residual: float
    min_normal_force: float
    min_clearance: float
    com_excursion: float
    energy_drift: float
    admissible: bool
    report: dict


def classify_branch(
    biped: Biped, qpos_mid: np.ndarray, qvel0: np.ndarray, qvelT: np.ndarray, *, stance: str
) -> str:
    """Returns the branch of a solution from its mid-step pose and boundary velocities."""
    if np.max(np.abs(qvelT[2:] - qvel0[2:])) < 1e-6 * max(1.0, np.max(np.abs(qvel0))):
        return "symmetric"
    swing = "right" if stance == "left" else "left"
    knee = qpos_mid[biped.joint_index(f"{swing}_knee")]
    return "knee-forward" if knee > 0 else "knee-backward"


def _guess(
    branch: str, th0: np.ndarray, th_t: np.ndarray, tm: np.ndarray, idx: dict[str, int]
) -> np.ndarray:
    """Initial node states (14, K+1): linear motion plus a swing-knee flexion bump per branch."""
    s = tm / tm[-1]
    y = np.zeros((2 * th0.size, tm.size))
    y[: th0.size] = th0[:, None] + (th_t - th0)[:, None] * s[None]
    dy = np.tile(((th_t - th0) / tm[-1])[:, None], (1, tm.size))
    sign = {"knee-forward": 1.0, "knee-backward": -1.0, "symmetric": 0.0}[branch]
    for key, amp in (("hip", -0.5), ("knee", 1.2)):  # thigh ahead, shin trailing: knee forward
        y[idx[key]] += sign * amp * np.sin(np.pi * s)
        dy[idx[key]] += sign * amp * np.pi / tm[-1] * np.cos(np.pi * s)
    y[th0.size :] = dy
    return y


def _chain_sensitivity(jac: np.ndarray, n: int, segments: int) -> np.ndarray:
    """d(final angles)/d(initial velocities), (n, n), from the multiple-shooting Jacobian blocks."""
    sens = jac[: 2 * n, :n] if segments > 1 else jac[:n, :n]
    for k in range(1, segments):
        row = 2 * n * k
        col = n + 2 * n * (k - 1)
        nrow = 2 * n if k < segments - 1 else n
        sens = jac[row : row + nrow, col : col + 2 * n] @ sens
    return sens


def solve_ballistic(
    biped: Biped,
    *,
    L: float,
    T: float,
    arm_amplitude: float,
    branch: str = "knee-forward",
    stance: str = "left",
    tol: float = 1e-8,
    warm_start: BallisticSolution | Mapping[str, Any] | None = None,
    segments: int = 8,
    max_iter: int = 30,
) -> BallisticSolution:
    """Solves the ballistic boundary value problem of one half step by multiple shooting.

    The unknowns are the initial angular velocities and the reduced states at ``segments - 1``
    interior nodes; Newton's method (a finite-difference Jacobian of fixed-step RK4 segment maps,
    or a warm start's Broyden Jacobian, then Broyden updates; damped by halving) drives the
    continuity defects and the final configuration error to ~1e-12 (DOP853 at rtol 1e-9 until
    they fall below 1e-8, then 1e-12). The reported ``residual`` is the endpoint error of one single
    integration from the initial state over [0, T] at rtol 1e-12, the honest figure: the flow
    amplifies initial errors by up to ~1e4 (the largest singular value of the shooting map).

    Args:
        biped: ``aoustin7`` (any parameter set).
        L: half-step length, m.
        T: duration of the single support, s.
        arm_amplitude: a, rad (q6(0) = a, q7(0) = -a).
        branch: which solution to find (`BRANCHES`).
        stance: physical stance leg.
        tol: required endpoint residual on the 7 angles, rad.
        warm_start: a neighbouring solution (continuation) whose node states seed the Newton
            iteration instead of the shaped guess; a `BallisticSolution` or a mapping with its
            ``t``, ``qpos``, ``qvel`` samples and ``T`` (and optionally ``jacobian``, its
            ``report["jacobian"]``, reused when T and the segments are the same).
        segments: number of shooting segments.
        max_iter: Newton iterations.

    Raises:
        ModelError: bad problem parameters.
        BallisticError: no convergence, or convergence to another branch than requested.

    Size: the shooting BVP with its branch choice, continuation and admissibility report;
    the steps share the segment state and are easier to follow in order.
    """
    with threadpoolctl.threadpool_limits(1):  # 9 x 9 and 105 x 105 solves: threads only contend
        return _solve_ballistic(
            biped,
            L=L,
            T=T,
            arm_amplitude=arm_amplitude,
            branch=branch,
            stance=stance,
            tol=tol,
            warm_start=warm_start,
            segments=segments,
            max_iter=max_iter,
        )


def _solve_ballistic(
    biped: Biped,
    *,
    L: float,
    T: float,
    arm_amplitude: float,
    branch: str,
    stance: str,
    tol: float,
    warm_start: BallisticSolution | Mapping[str, Any] | None,
    segments: int,
    max_iter: int,
) -> BallisticSolution:
    """`solve_ballistic` under a one-thread BLAS.

    Size: the shooting BVP with its branch choice, continuation and admissibility report;
    the steps share the segment state and are easier to follow in order.
    """
    stance_site, swing_site = _check_model(biped)
    if stance == "right":
        stance_site, swing_site = swing_site, stance_site
    if branch not in BRANCHES:
        raise ModelError(f"branch must be one of {list(BRANCHES)}, got {branch!r}")
    if not (np.isfinite(T) and T > 0):
        raise ModelError(f"T must be a finite duration > 0 s, got {T!r}")
    t_start = time.perf_counter()
    q0, q_t = boundary_configurations(biped, L=L, arm_amplitude=arm_amplitude, stance=stance)
    dyn = StanceDynamics(biped, stance_site)
    th0, th_t = q0[2:], q_t[2:]
    n = th0.size
    swing = "right" if stance == "left" else "left"
    idx = {
        "hip": biped.joint_index(f"{swing}_hip") - 2,
        "knee": biped.joint_index(f"{swing}_knee") - 2,
    }
    nodes = np.linspace(0.0, T, segments + 1)
    if warm_start is not None:
        get = (
            warm_start.get if isinstance(warm_start, Mapping) else lambda k: getattr(warm_start, k)
        )
        w_qpos, w_qvel = np.asarray(get("qpos"), float), np.asarray(get("qvel"), float)
        w_t, w_T = np.asarray(get("t"), float), float(get("T"))
        y_w = np.vstack([w_qpos[:, 2:].T, w_qvel[:, 2:].T])
        s_w = w_t / w_t[-1]
        guess = np.array([np.interp(nodes / T, s_w, row) for row in y_w])
        guess[n:] *= w_T / T  # same shape in normalised time
        guess[:n, 0], guess[:n, -1] = th0, th_t
    else:
        guess = _guess(branch, th0, th_t, nodes, idx)
    x = np.r_[guess[n:, 0], guess[:, 1:segments].T.ravel()]

    def states(x: np.ndarray) -> list[np.ndarray]:
        return [np.r_[th0, x[:n]]] + [
            x[n + 2 * n * i : n + 2 * n * (i + 1)] for i in range(segments - 1)
        ]

    def residual(x: np.ndarray, rtol: float) -> tuple[np.ndarray, list[np.ndarray]]:
        ys = states(x)
        out, ends = [], []
        for k in range(segments):
            end = dyn.flow_end(ys[k], nodes[k], nodes[k + 1], rtol=rtol)[0]
            ends.append(end)
            out.append(end - ys[k + 1] if k < segments - 1 else end[:n] - th_t)
        return np.concatenate(out), ends

    def jacobian(x: np.ndarray) -> np.ndarray:
        ys = states(x)
        jac = np.zeros((x.size, x.size))
        row = 0
        for k in range(segments):
            nrow = 2 * n if k < segments - 1 else n
            base = dyn.rk4(ys[k], nodes[k], nodes[k + 1], _JAC_STEPS)[:nrow]
            first = n if k == 0 else 0  # the first segment varies only the velocities
            col0 = 0 if k == 0 else n + 2 * n * (k - 1)
            for c in range(2 * n - first):
                dy = np.zeros(2 * n)
                dy[first + c] = _FD_STEP
                moved = dyn.rk4(ys[k] + dy, nodes[k], nodes[k + 1], _JAC_STEPS)[:nrow]
                jac[row : row + nrow, col0 + c] = (moved - base) / _FD_STEP
            if k < segments - 1:
                jac[row : row + nrow, n + 2 * n * k : n + 2 * n * (k + 1)] -= np.eye(2 * n)
            row += nrow
        return jac

    history: list[float] = []
    jac = None
    if warm_start is not None:
        if isinstance(warm_start, Mapping):
            w_jac, w_T = warm_start.get("jacobian"), float(warm_start["T"])
        else:
            w_jac, w_T = warm_start.report.get("jacobian"), warm_start.T
        w_jac = None if w_jac is None else np.asarray(w_jac, float)
        if w_jac is not None and w_jac.shape == (x.size, x.size) and w_T == T:
            jac = w_jac.copy()  # the neighbour's Broyden Jacobian: no finite differences
    rtol = _RTOL_COARSE  # coarse integration while far from the solution, then tight
    r, _ = residual(x, rtol)
    jac_fresh = 0
    for _ in range(max_iter):
        history.append(float(np.max(np.abs(r))))
        if rtol > _RTOL and history[-1] < _SWITCH:
            rtol = _RTOL
            r, _ = residual(x, rtol)
            history[-1] = float(np.max(np.abs(r)))
        if history[-1] <= 1e-11:
            break
        if jac is None:
            jac, jac_fresh = jacobian(x), jac_fresh + 1
        step = np.linalg.solve(jac, -r)
        lam = 1.0
        while True:
            r_new, _ = residual(x + lam * step, rtol)
            if np.max(np.abs(r_new)) < history[-1] or lam < 1e-4:
                break
            lam /= 2.0
        if np.max(np.abs(r_new)) >= history[-1]:
            jac = None  # stale Broyden Jacobian: recompute next iteration
            if lam < 1e-4 and len(history) > 2 and history[-1] == history[-2]:
                break
            continue
        dx = lam * step
        # Broyden rank-one update keeps the Jacobian consistent with the step just taken
        jac = jac + np.outer(r_new - r - jac @ dx, dx) / (dx @ dx)
        x, r = x + dx, r_new
    defect = float(np.max(np.abs(r)))
    # single-shooting polish of the initial velocity with the chained segment sensitivities
    w = x[:n].copy()
    err = dyn.flow_end(np.r_[th0, w], 0.0, T)[0][:n] - th_t
    endpoint = float(np.max(np.abs(err)))
    polish = [endpoint]
    # the Broyden-updated Jacobian first; a fresh finite-difference one only if that stalls
    sens = _chain_sensitivity(jac, n, segments) if jac is not None else None
    fresh = False
    for _ in range(4):
        if endpoint <= 0.01 * tol:
            break
        stalled = len(polish) > 1 and polish[-1] >= polish[-2]
        if sens is None or (stalled and not fresh):
            if endpoint <= tol:
                break  # converged: a fresh Jacobian (the costliest step) would only polish
            sens, fresh = _chain_sensitivity(jacobian(x), n, segments), True
            jac_fresh += 1
        trial = w - np.linalg.solve(sens, err)
        err_trial = dyn.flow_end(np.r_[th0, trial], 0.0, T)[0][:n] - th_t
        e_trial = float(np.max(np.abs(err_trial)))
        if e_trial >= endpoint:
            if fresh:
                break
            polish.append(endpoint)  # stalled: retry once with a fresh Jacobian
            continue
        w, err, endpoint = trial, err_trial, e_trial
        polish.append(endpoint)
    x[:n] = w
    report: dict = {
        "branch_requested": branch,
        "method": f"multiple shooting, {segments} segments, DOP853 rtol {_RTOL:g}",
        "iterations": len(history),
        "defect_history": history,
        "max_defect": defect,
        "endpoint_residual": endpoint,
        "polish_history": polish,
        "warm_start": warm_start is not None,
        "fresh_jacobians": jac_fresh,
        "jacobian": jac,  # the final Broyden Jacobian, reused by a warm-started neighbour
    }
    if endpoint > tol:
        raise BallisticError(
            f"endpoint residual {endpoint:.2e} rad > tol {tol:.0e}"
            f" for L={L}, T={T}, a={arm_amplitude}"
            f" (defects {[f'{h:.1e}' for h in history]})"
        )
    # dense samples: the single integration from X-dot^a whose endpoint error is `residual`
    count = int(round(T / _SAMPLE_DT))
    t = np.linspace(0.0, T, count + 1)
    y = dyn.flow_end(np.r_[th0, w], 0.0, T, samples=t)[1]
    qpos, qvel, qacc, force, height, energy, com = _samples(biped, dyn, y, swing_site)
    chosen = classify_branch(biped, qpos[count // 2], qvel[0], qvel[-1], stance=stance)
    report.update(nfev=dyn.nfev, wall_time=time.perf_counter() - t_start, branch_found=chosen)
    if chosen != branch:
        raise BallisticError(
            f"converged to the {chosen!r} branch, not {branch!r},"
            f" for L={L}, T={T}, a={arm_amplitude}"
        )
    interior = height[1:-1]
    min_clear = float(interior.min()) if interior.size else 0.0
    min_fz = float(force[:, 1].min())
    return BallisticSolution(
        branch=chosen,
        L=float(L),
        T=float(T),
        arm_amplitude=float(arm_amplitude),
        stance=stance,
        t=t,
        qpos=qpos,
        qvel=qvel,
        qacc=qacc,
        ground_force=force,
        swing_height=height,
        com=com,
        qvel0=qvel[0].copy(),
        qvelT=qvel[-1].copy(),
        residual=endpoint,
        min_normal_force=min_fz,
        min_clearance=min_clear,
        com_excursion=float(com[:, 1].max() - com[:, 1].min()),
        energy_drift=float(np.max(np.abs(energy - energy[0]))),
        admissible=bool(min_fz > 0 and min_clear > 0),
        report=report,
    )


def _samples(biped: Biped, dyn: StanceDynamics, y: np.ndarray, swing_site: str) -> tuple:
    """``qpos, qvel, qacc, force, height, energy, com`` at the reduced states ``y`` (N, 14)."""
    n = y.shape[1] // 2
    size = y.shape[0]
    qpos = np.empty((size, biped.nq))
    qvel = np.empty((size, biped.nv))
    qacc = np.empty((size, biped.nv))
    force = np.empty((size, 2))
    height = np.empty(size)
    energy = np.empty(size)
    com = np.empty((size, 2))
    m, d = biped.model, dyn.data
    root = m.body("trunk").id
    swing_id = m.site(swing_site).id
    args = dyn._kernel.args
    d_qpos, d_qvel, xpos, energies, subtree = d.qpos, d.qvel, d.site_xpos, d.energy, d.subtree_com
    for i in range(size):
        # the kernel leaves the tip-at-rest velocity in qvel and the kinematics at qpos[:2] = 0
        stance_kernel.accel(*args, y[i], qacc[i], force[i])
        tip = xpos[dyn.site]
        height[i] = xpos[swing_id][2] - tip[2]
        qpos[i, :2] = -tip[0], -tip[2]
        qpos[i, 2:] = y[i, :n]
        qvel[i] = d_qvel
        d_qpos[:] = qpos[i]
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        mujoco.mj_crb(m, d)  # what mj_energyPos and mj_energyVel read (no tendons, no flex)
        mujoco.mj_energyPos(m, d)
        mujoco.mj_energyVel(m, d)
        energy[i] = energies[0] + energies[1]
        com[i] = subtree[root][[0, 2]]
    dyn.nfev += size
    return qpos, qvel, qacc, force, height, energy, com


def pulse_work(
    biped: Biped,
    solution: impulsive.DoubleSupportSolution,
    *,
    width: float,
    steps: int = 200,
) -> tuple[float, np.ndarray]:
    """Integrates |Gamma . theta-dot| over finite pulses of the optimal impulses, J.

    The impulses I^- then I^+ are applied as constant torques I / width over ``width`` s each,
    with gravity and all velocity terms, the hind tip held during the first pulse and the landing
    tip during the second, and the passive impact between them (the rigid impact map). As
    ``width`` -> 0 the work converges to `gaitsim.impulsive.DoubleSupportSolution.W` (eq. 10).

    Returns:
        ``(work, qvel_after)``: the integrated work and the velocity after the second pulse.
    """
    if not (np.isfinite(width) and width > 0):
        raise ModelError(f"pulse width must be a finite value > 0 s, got {width!r}")
    dofs = biped.actuated_dofs
    qpos = solution.qpos.copy()
    qvel = solution.qvel_b.copy()
    total = 0.0
    for impulse, site in (
        (solution.I_minus, solution.hind_tip),
        (solution.I_plus, solution.landing_tip),
    ):
        torque = impulse / width
        dyn = StanceDynamics(biped, site, ctrl=torque)
        # reduced coordinates about the held tip, which stays where it is
        tip0 = dynamics.state(biped, qpos).site(site).xpos.copy()
        y = np.r_[qpos[2:], qvel[2:]]
        h = width / steps

        def power(yy: np.ndarray, torque: np.ndarray = torque) -> float:
            return float(np.abs(torque * yy[7:][dofs - 2]).sum())

        for _ in range(steps):  # RK4 on the state and Simpson on the work
            k1 = dyn.rhs(0.0, y)
            k2 = dyn.rhs(0.0, y + h / 2 * k1)
            k3 = dyn.rhs(0.0, y + h / 2 * k2)
            k4 = dyn.rhs(0.0, y + h * k3)
            y_next = y + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
            y_mid = y + h / 2 * k2
            total += h / 6 * (power(y) + 4 * power(y_mid) + power(y_next))
            y = y_next
        qpos, qvel = dyn.full_state(y[:7], y[7:])
        qpos[0] += tip0[0]
        qpos[1] += tip0[2]
        if site == solution.hind_tip:
            qvel = dynamics.impact_map(
                biped, dynamics.state(biped, qpos, qvel), (solution.landing_tip,)
            ).qvel_after
    return total, qvel
