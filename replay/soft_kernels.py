"""The soft-contact controllers' inner loops as compiled kernels over MuJoCo's C API (numba).

`replay.soft_contact.SoftContactComputedTorque` solves the unactuated rows of MuJoCo's inverse
dynamics by Newton's method with a finite-difference Jacobian, and `replay.wbc.SoftWholeBody`
linearises the inverse dynamics in all accelerations: both are dozens of ``mj_inverse`` calls a
control step, each a few microseconds of C wrapped in a few more of Python. Here the same
arithmetic runs in one compiled call: `newton_unactuated` is the Newton loop (the same
probes, the same backtracking, the same stopping rule; each step solved by least squares as
``numpy.linalg.lstsq`` does), and `inverse_jacobian` is ``∂qfrc_inverse/∂q̈`` by MuJoCo's own
forward differences (`mujoco.mjd_inverseFD`, which probes each acceleration as the Python loop
did). ``ptrs`` holds the ``mjModel*`` and ``mjData*`` of the Python bindings (``_address``);
``qacc_d`` and ``qfrc_d`` are live views of the MjData's ``qacc`` and ``qfrc_inverse``.
"""

from __future__ import annotations

import numba
import numpy as np

from gaitsim import mjc
from replay.kernels import _solve_many, _solve_small

__all__ = ["inverse_jacobian", "newton_unactuated", "soft_law", "whole_body_torques"]

_VEL = 2  # mjSTAGE_VEL: the position and velocity stages are current
_EPS = np.finfo(np.float64).eps


@numba.njit(cache=True)
def _qfrc(m, d, qacc_d, qfrc_d, qacc, out) -> None:
    """``out`` = MuJoCo's inverse dynamics ``qfrc_inverse(qacc)`` at the data's state."""
    for j in range(qacc.size):
        qacc_d[j] = qacc[j]
    mjc.inverse_skip(m, d, _VEL, 1)
    for j in range(out.size):
        out[j] = qfrc_d[j]


@numba.njit(cache=True)
def _columns(m, d, qacc_d, qfrc_d, qacc, base, un, step, probe, fp, cols) -> None:
    """The Jacobian's columns in the directions ``un`` by forward differences.

    ``cols[c, i] = (qfrc_inverse_i(qacc + step e_un[c]) − base_i) / step``, ``base`` being
    ``qfrc_inverse`` at ``qacc`` (the unactuated directions, or every one).
    """
    for c in range(un.size):
        for i in range(qacc.size):
            probe[i] = qacc[i]
        probe[un[c]] += step
        _qfrc(m, d, qacc_d, qfrc_d, probe, fp)
        for i in range(qacc.size):
            cols[c, i] = (fp[i] - base[i]) / step


@numba.njit(cache=True)
def newton_unactuated(ptrs, qacc_d, qfrc_d, qacc, un, tol, max_newton, fd_step, frc):  # noqa: D417
    """Solves the unactuated rows ``un`` of ``qfrc_inverse(qacc) = 0`` for ``qacc[un]``.

    `replay.soft_contact.SoftContactComputedTorque`'s Newton loop: forward-difference Jacobian
    columns of step ``fd_step``, the least-squares Newton step, backtracking by halves on the
    largest residual (down to 1e-4), a stop below ``tol`` or without progress, at most
    ``max_newton`` iterations. ``qacc`` (nv,) is updated in place (its actuated entries are
    kept); ``frc`` (nv,) receives ``qfrc_inverse`` at the solution. Returns the largest residual.
    """
    m, d = ptrs[0], ptrs[1]
    nv, k = qacc.size, un.size
    probe = np.empty(nv)
    trial = np.empty(nv)
    frc_p = np.empty(nv)
    frc_t = np.empty(nv)
    jac = np.empty((k, k))
    cols = np.empty((k, nv))
    res = np.empty(k)
    _qfrc(m, d, qacc_d, qfrc_d, qacc, frc)
    size = 0.0
    for i in range(k):
        res[i] = frc[un[i]]
        size = max(size, abs(res[i]))
    for _ in range(max_newton):
        if size < tol:
            break
        _columns(m, d, qacc_d, qfrc_d, qacc, frc, un, fd_step, probe, frc_p, cols)
        for j in range(k):
            for i in range(k):
                jac[i, j] = cols[j, un[i]]
        step = np.linalg.lstsq(jac, res, rcond=_EPS * k)[0]  # numpy's rcond=None
        alpha = 1.0
        while True:
            for i in range(nv):
                trial[i] = qacc[i]
            for i in range(k):
                trial[un[i]] -= alpha * step[i]
            _qfrc(m, d, qacc_d, qfrc_d, trial, frc_t)
            size_t = 0.0
            for i in range(k):
                size_t = max(size_t, abs(frc_t[un[i]]))
            if size_t < size or alpha < 1e-4:
                break
            alpha *= 0.5
        if size_t >= size:
            break
        for i in range(nv):
            qacc[i] = trial[i]
            frc[i] = frc_t[i]
        for i in range(k):
            res[i] = frc_t[un[i]]
        size = size_t
    worst = 0.0
    for i in range(k):
        worst = max(worst, abs(frc[un[i]]))
    return worst


@numba.njit(cache=True)
def inverse_jacobian(ptrs, qacc_d, qfrc_d, qacc, eps, r0, jac_t):  # noqa: D417
    """``r0`` = ``qfrc_inverse(qacc)`` and ``jac_t`` = its Jacobian, transposed (nv, nv).

    ``jac_t[j, i] = (qfrc_inverse_i(qacc + eps e_j) − r0_i) / eps`` (`mujoco.mjd_inverseFD`'s
    layout), without the actuator forces.
    """
    m, d = ptrs[0], ptrs[1]
    _qfrc(m, d, qacc_d, qfrc_d, qacc, r0)
    mjc.inverse_fd(m, d, eps, np.uint8(0), 0, 0, jac_t.ctypes.data, 0, 0, 0, 0)


@numba.njit(cache=True)
def whole_body_torques(  # noqa: D417
    ptrs, qacc_d, qfrc_d, qpos, qvel, qr, vr, ar, ur, kp, kd, weight, w_ctrl, un, eps, tol,
    max_newton, fd_step, bplus, lo, hi, plan, frc, out,
):  # fmt: skip
    """`replay.wbc.SoftWholeBody`'s controls where no actuator bound enters its programme.

    The desired accelerations ``des = ar + kd (vr - qvel) + kp (qr - qpos)``; the residual
    ``r0 = qfrc_inverse(des)`` and the unactuated rows of its Jacobian ``G_U`` (its columns in
    the unactuated directions, forward differences of step ``eps``: ``G`` is symmetric, the
    Hessian of MuJoCo's convex inverse-dynamics cost); the least step ``d`` in the metric
    ``diag(weight)`` with ``r0_U + G_U d = 0`` in closed form,
    ``d = -W⁻¹ G_Uᵀ (G_U W⁻¹ G_Uᵀ)⁻¹ r0_U``; then `newton_unactuated` from ``plan = des + d``
    and the controls ``out = bplus @ frc`` clipped to ``lo``/``hi``. ``plan`` (nv,) and ``frc``
    (nv,) receive the plan and ``qfrc_inverse`` at it.

    With ``w_ctrl`` > 0 and reference torques ``ur`` (nu,) that are not all zero, the objective
    also has ``w_ctrl |u(d) − ur|²``, ``u(d) = B⁺ (r0 + G d)`` (`_with_reference_torques`: every
    column of ``G`` by forward differences, the same probes in the unactuated directions).

    Returns (largest unactuated residual, 1 if ``G_U W⁻¹ G_Uᵀ`` was singular (``d = 0``),
    1 if a control was clipped).
    """
    m, d = ptrs[0], ptrs[1]
    nv, k = qvel.size, un.size
    r0 = np.empty(nv)
    for i in range(nv):
        plan[i] = ar[i] + kd * (vr[i] - qvel[i]) + kp * (qr[i] - qpos[i])
    _qfrc(m, d, qacc_d, qfrc_d, plan, r0)
    if w_ctrl > 0.0 and np.any(ur != 0.0):  # the reference has torques: the dense programme
        singular = _with_reference_torques(
            m, d, qacc_d, qfrc_d, plan, r0, ur, weight, w_ctrl, un, eps, bplus
        )  # fmt: skip
        residual = newton_unactuated(
            ptrs, qacc_d, qfrc_d, plan, un, tol, max_newton, fd_step, frc
        )  # fmt: skip
        return residual, singular, _controls(bplus, frc, lo, hi, out)
    probe = np.empty(nv)
    fp = np.empty(nv)
    col = np.empty((k, nv))  # col[c, i] = d qfrc_i / d qacc_un[c] = G_U[c, i]
    hinv = np.empty(nv)
    s = np.empty((k, k))
    lam = np.empty(k)
    for i in range(nv):
        hinv[i] = 1.0 / (weight[i] + 1e-9)  # strictly convex where a weight is zero
    _columns(m, d, qacc_d, qfrc_d, plan, r0, un, eps, probe, fp, col)
    for a in range(k):
        lam[a] = r0[un[a]]
        for b in range(k):
            acc = 0.0
            for i in range(nv):
                acc += col[a, i] * hinv[i] * col[b, i]
            s[a, b] = acc
    singular = 0
    if _solve_small(s, lam):
        for i in range(nv):
            acc = 0.0
            for a in range(k):
                acc += col[a, i] * lam[a]
            plan[i] -= hinv[i] * acc
    else:
        singular = 1
    residual = newton_unactuated(
        ptrs, qacc_d, qfrc_d, plan, un, tol, max_newton, fd_step, frc
    )  # fmt: skip
    return residual, singular, _controls(bplus, frc, lo, hi, out)


@numba.njit(cache=True)
def _controls(bplus, frc, lo, hi, out) -> int:
    """``out`` = ``bplus @ frc`` clipped to ``lo``/``hi``; returns 1 if a control was clipped."""
    clipped = 0
    for r in range(out.size):
        acc = 0.0
        for i in range(frc.size):
            acc += bplus[r, i] * frc[i]
        c = min(max(acc, lo[r]), hi[r]) if acc == acc else acc
        clipped = 1 if c != acc else clipped
        out[r] = c
    return clipped


@numba.njit(cache=True)
def _with_reference_torques(m, d, qacc_d, qfrc_d, plan, r0, ur, weight, w_ctrl, un, eps, bplus):
    """`whole_body_torques`' step with the reference torques' term, added to ``plan``.

    ``min d'Wd + w_ctrl |B⁺(r0 + G d) − ur|²`` s.t. ``r0_U + G_U d = 0``: with ``A = B⁺G``,
    ``H = W + w_ctrl AᵀA`` and ``l = w_ctrl Aᵀ(B⁺r0 − ur)``, ``d = −H⁻¹(l + G_Uᵀλ)`` and
    ``(G_U H⁻¹ G_Uᵀ) λ = r0_U − G_U H⁻¹ l``. ``G``'s column j is the forward difference in
    ``qacc_j`` (its rows ``G_U`` the closed form's probes, by symmetry). Returns 1
    if a system was singular (then ``plan`` is left at the desired accelerations), else 0.
    """
    nv, k, nu = plan.size, un.size, ur.size
    dofs = np.arange(nv)
    probe, fp = np.empty(nv), np.empty(nv)
    cols = np.empty((nv, nv))  # cols[j, i] = d qfrc_i / d qacc_j = G[i, j]
    _columns(m, d, qacc_d, qfrc_d, plan, r0, dofs, eps, probe, fp, cols)
    a = np.zeros((nu, nv))  # A = B⁺ G
    miss = np.zeros(nu)  # B⁺ r0 − ur
    for r in range(nu):
        for i in range(nv):
            b = bplus[r, i]
            if b != 0.0:
                miss[r] += b * r0[i]
                for j in range(nv):
                    a[r, j] += b * cols[j, i]
        miss[r] -= ur[r]
    h = np.zeros((nv, nv))
    rhs = np.zeros((nv, k + 1))  # [G_Uᵀ | l]
    for i in range(nv):
        h[i, i] = weight[i] + 1e-9  # strictly convex where a weight is zero
        for j in range(nv):
            acc = 0.0
            for r in range(nu):
                acc += a[r, i] * a[r, j]
            h[i, j] += w_ctrl * acc
        for c in range(k):
            rhs[i, c] = cols[un[c], i]
        acc = 0.0
        for r in range(nu):
            acc += a[r, i] * miss[r]
        rhs[i, k] = w_ctrl * acc
    if not _solve_many(h, rhs):  # rhs = H⁻¹ [G_Uᵀ | l]
        return 1
    s = np.empty((k, k))
    lam = np.empty(k)
    for c in range(k):
        acc = 0.0
        for i in range(nv):
            acc += cols[un[c], i] * rhs[i, k]
        lam[c] = r0[un[c]] - acc
        for e in range(k):
            acc = 0.0
            for i in range(nv):
                acc += cols[un[c], i] * rhs[i, e]
            s[c, e] = acc
    if not _solve_small(s, lam):
        return 1
    for i in range(nv):
        acc = rhs[i, k]
        for c in range(k):
            acc += rhs[i, c] * lam[c]
        plan[i] -= acc
    return 0


@numba.njit(cache=True)
def soft_law(scratch, xr, ur, nq, phase_index, args, out, stats) -> int:  # noqa: D417
    """`whole_body_torques` as a law of `replay.quiet_kernels.quiet_whole_body_steps`.

    ``xr`` is the reference row (qpos, qvel, qacc) and ``ur`` its torques; ``args`` = (qacc,
    qfrc_inverse, qpos, qvel views of the scratch data, K_p, K_d, weights, the reference
    torques' weight, unactuated dofs, G's step, Newton's tolerance, iterations and step, B⁺,
    lo, hi, plan, frc). ``stats`` accumulates calls, singular programmes, clipped calls, the
    largest residual. Returns 1 if a control was clipped, else 0.
    """
    s_qacc, s_qfrc, s_qpos, s_qvel, kp, kd, weight, w_ctrl, un, eps, tol = args[:11]
    max_newton, fd_step, bplus, lo, hi, plan, frc = args[11:]
    residual, singular, clip = whole_body_torques(
        scratch, s_qacc, s_qfrc, s_qpos, s_qvel, xr[:nq], xr[nq : 2 * nq], xr[2 * nq :], ur,
        kp, kd, weight, w_ctrl, un, eps, tol, max_newton, fd_step, bplus, lo, hi, plan, frc,
        out,
    )  # fmt: skip
    stats[0] += 1.0
    stats[1] += singular
    stats[2] += clip
    stats[3] = max(stats[3], residual)
    return clip
