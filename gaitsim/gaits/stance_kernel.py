"""Compiled stance dynamics and integrators of the ballistic BVP (numba over MuJoCo's C API).

`gaitsim.gaits.ballistic.StanceDynamics.accel` costs ~30 us a call in Python, ~5 us of which is
MuJoCo's work; the rest is the Python and numpy overhead of a 14-state right-hand side, and
scipy's `solve_ivp` adds ~14 us a call. Here the same right-hand side calls the same MuJoCo C
functions (``mj_kinematics``, ``mj_comPos``, ``mj_jacSite``, ``mj_crb``, ``mj_factorM``,
``mj_comVel``, ``mj_rne``, ``mj_passive``, ``mj_jacDot``, ``mj_solveM``) on the same
``mjModel``/``mjData`` from numba-compiled code, resolved by symbol in MuJoCo's own shared library
(`gaitsim.mjc`; no C compiler; the machine code is cached next to this module), and `dop853` is
scipy's DOP853 step for step: the tableau of ``scipy.integrate._ivp.dop853_coefficients``, the
initial step of ``select_initial_step``, the error norm and the step-size control of
``RungeKutta._step_impl``. The results agree with scipy's to rounding (the tests compare).

The arrays passed in are views of the `mujoco.MjData` fields (the kernels write ``qpos`` and
``qvel`` through them) and a scratch block ``work`` (13, nv): rows 0-2 the site Jacobian,
3-5 its time derivative, 6 the bias forces, 7-9 the right-hand sides of ``mj_solveM`` and
10-12 its solutions.
"""

from __future__ import annotations

import mujoco
import numba
import numpy as np
from scipy.integrate._ivp import dop853_coefficients as _dop

from gaitsim import mjc

__all__ = ["Context", "accel", "dop853", "rk4"]

_kinematics, _com_pos, _crb, _factor_m = mjc.kinematics, mjc.com_pos, mjc.crb, mjc.factor_m
_com_vel, _passive, _rne, _jac_site = mjc.com_vel, mjc.passive, mjc.rne, mjc.jac_site
_jac_dot, _solve_m = mjc.jac_dot, mjc.solve_m

_N_STAGES = _dop.N_STAGES
_A = np.ascontiguousarray(_dop.A[:_N_STAGES, :_N_STAGES], dtype=float)
_B = np.ascontiguousarray(_dop.B, dtype=float)
_C = np.ascontiguousarray(_dop.C[:_N_STAGES], dtype=float)
_E3 = np.ascontiguousarray(_dop.E3, dtype=float)
_E5 = np.ascontiguousarray(_dop.E5, dtype=float)
_A_EXTRA = np.ascontiguousarray(_dop.A[_N_STAGES + 1 :], dtype=float)  # dense output stages
_C_EXTRA = np.ascontiguousarray(_dop.C[_N_STAGES + 1 :], dtype=float)
_D = np.ascontiguousarray(_dop.D, dtype=float)
_SAFETY, _MIN_FACTOR, _MAX_FACTOR = 0.9, 0.2, 10.0  # scipy's RungeKutta constants
_ERROR_EXPONENT = -1.0 / 8.0  # DOP853: error estimator of order 7


class Context:
    """The arguments every kernel takes, built once per `StanceDynamics`."""

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData, site: int, ctrl: np.ndarray):
        nv = model.nv
        self.work = np.zeros((13, nv))
        self.ints = np.array(
            [
                model._address,
                data._address,
                site,
                model.site_bodyid[site],
                int(bool(np.any(model.jnt_stiffness))),
            ],
            dtype=np.intp,
        )
        self.args = (
            self.ints,
            data.qpos,
            data.qvel,
            data.site_xpos,
            data.qfrc_passive,
            np.ascontiguousarray(ctrl, dtype=float),
            self.work,
        )


@numba.njit(cache=True)
def accel(ints, qpos, qvel, sxpos, passive, ctrl, work, y, qacc, lam):
    """Writes ``qacc`` (nv,) and the tip force ``lam`` (2,) at the reduced state ``y``.

    `gaitsim.gaits.ballistic.StanceDynamics.accel` in compiled form (same C calls, same order).
    """
    m, d, site, body, springs = ints[0], ints[1], np.int32(ints[2]), np.int32(ints[3]), ints[4]
    nv = qpos.size
    n = nv - 2
    qpos[0] = 0.0
    qpos[1] = 0.0
    for i in range(n):
        qpos[2 + i] = y[i]
    base = work.ctypes.data
    row = nv * 8  # bytes per row of work
    _kinematics(m, d)
    _com_pos(m, d)
    _jac_site(m, d, base, 0, site)  # rows 0-2: jacp
    vx = 0.0
    vz = 0.0
    for i in range(n):
        vx -= work[0, 2 + i] * y[n + i]
        vz -= work[2, 2 + i] * y[n + i]
    qvel[0] = vx
    qvel[1] = vz
    for i in range(n):
        qvel[2 + i] = y[n + i]
    _crb(m, d)
    _factor_m(m, d)
    _com_vel(m, d)
    _rne(m, d, np.int32(0), base + 6 * row)
    if springs:
        _passive(m, d)
    for j in range(nv):
        work[7, j] = work[0, j]
        work[8, j] = work[2, j]
        r = ctrl[j] - work[6, j]
        if springs:
            r += passive[j]
        work[9, j] = r
    _jac_dot(m, d, base + 3 * row, 0, sxpos.ctypes.data + 3 * 8 * site, body)
    jdx = 0.0
    jdz = 0.0
    for j in range(nv):
        jdx += work[3, j] * qvel[j]
        jdz += work[5, j] * qvel[j]
    _solve_m(m, d, base + 10 * row, base + 7 * row, np.int32(3))
    s00 = s01 = s10 = s11 = 0.0
    bx = -jdx
    bz = -jdz
    for j in range(nv):
        s00 += work[7, j] * work[10, j]
        s01 += work[7, j] * work[11, j]
        s10 += work[8, j] * work[10, j]
        s11 += work[8, j] * work[11, j]
        bx -= work[7, j] * work[12, j]
        bz -= work[8, j] * work[12, j]
    det = s00 * s11 - s01 * s10
    lx = (s11 * bx - s01 * bz) / det
    lz = (s00 * bz - s10 * bx) / det
    lam[0] = lx
    lam[1] = lz
    for j in range(nv):
        qacc[j] = work[12, j] + lx * work[10, j] + lz * work[11, j]


@numba.njit(cache=True)
def _rhs(ints, qpos, qvel, sxpos, passive, ctrl, work, y, out, qacc, lam):
    accel(ints, qpos, qvel, sxpos, passive, ctrl, work, y, qacc, lam)
    n = y.size // 2
    for i in range(n):
        out[i] = y[n + i]
        out[n + i] = qacc[2 + i]


@numba.njit(cache=True)
def rk4(ints, qpos, qvel, sxpos, passive, ctrl, work, y0, t0, t1, steps):
    """``steps`` classical RK4 steps from ``y0`` at ``t0`` to ``t1`` (as `StanceDynamics.rk4`)."""
    size = y0.size
    qacc = np.empty(qpos.size)
    lam = np.empty(2)
    k1 = np.empty(size)
    k2 = np.empty(size)
    k3 = np.empty(size)
    k4 = np.empty(size)
    tmp = np.empty(size)
    y = y0.copy()
    h = (t1 - t0) / steps
    for _ in range(steps):
        _rhs(ints, qpos, qvel, sxpos, passive, ctrl, work, y, k1, qacc, lam)
        tmp[:] = y + h / 2 * k1
        _rhs(ints, qpos, qvel, sxpos, passive, ctrl, work, tmp, k2, qacc, lam)
        tmp[:] = y + h / 2 * k2
        _rhs(ints, qpos, qvel, sxpos, passive, ctrl, work, tmp, k3, qacc, lam)
        tmp[:] = y + h * k3
        _rhs(ints, qpos, qvel, sxpos, passive, ctrl, work, tmp, k4, qacc, lam)
        y = y + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return y


@numba.njit(cache=True)
def _norm(x):
    return np.sqrt(np.sum(x * x) / x.size)


@numba.njit(cache=True)
def _stage_state(K, a, y, h, s, out):
    """``out = y + h * sum_j<s a[j] K[j]``: the state at which stage ``s`` is evaluated."""
    for i in range(y.size):
        acc = 0.0
        for j in range(s):
            acc += K[j, i] * a[j]
        out[i] = y[i] + acc * h


@numba.njit(cache=True)
def _dense(ints, qpos, qvel, sxpos, passive, ctrl, work, K, F, y_old, y_new, t_old, h):
    """The extra stages and the interpolant ``F`` of one accepted step (scipy's order)."""
    qacc = np.empty(qpos.size)
    lam = np.empty(2)
    size = y_old.size
    first = _A.shape[0] + 1
    ytmp = np.empty(size)
    for e in range(_A_EXTRA.shape[0]):
        s = first + e
        _stage_state(K, _A_EXTRA[e], y_old, h, s, ytmp)
        _rhs(ints, qpos, qvel, sxpos, passive, ctrl, work, ytmp, K[s], qacc, lam)
    for i in range(size):
        dy = y_new[i] - y_old[i]
        F[0, i] = dy
        F[1, i] = h * K[0, i] - dy
        F[2, i] = 2 * dy - h * (K[first - 1, i] + K[0, i])
        for r in range(_D.shape[0]):
            acc = 0.0
            for j in range(K.shape[0]):
                acc += _D[r, j] * K[j, i]
            F[3 + r, i] = h * acc
    return _A_EXTRA.shape[0]


@numba.njit(cache=True)
def dop853(ints, qpos, qvel, sxpos, passive, ctrl, work, y0, t0, t1, rtol, atol, samples, out):
    """Integrates from ``y0`` at ``t0`` to ``t1`` (> t0) as scipy's DOP853 does.

    ``samples`` (increasing times in [t0, t1], may be empty) are written to ``out``
    (len(samples), size) from scipy's dense output (``Dop853DenseOutput``; a sample on a step
    boundary from the step that ends there, as ``OdeSolution``). Returns ``(y(t1),
    right-hand-side evaluations, ok)``; ``ok`` is False where the step fell below scipy's
    minimum step (its failure).
    """
    size = y0.size
    qacc = np.empty(qpos.size)
    lam = np.empty(2)
    stages = _A.shape[0]
    K = np.empty((stages + 1 + _A_EXTRA.shape[0], size))
    F = np.empty((3 + _D.shape[0], size))
    yi = np.empty(size)
    si = 0
    while si < samples.size and samples[si] <= t0:
        out[si, :] = y0
        si += 1
    ytmp = np.empty(size)
    f = np.empty(size)
    y = y0.copy()
    t = t0
    _rhs(ints, qpos, qvel, sxpos, passive, ctrl, work, y, f, qacc, lam)
    nfev = 1
    # select_initial_step (Hairer, Norsett, Wanner II.4), order 7
    interval = abs(t1 - t0)
    scale = atol + np.abs(y) * rtol
    d0 = _norm(y / scale)
    d1 = _norm(f / scale)
    h0 = 1e-6 if (d0 < 1e-5 or d1 < 1e-5) else 0.01 * d0 / d1
    h0 = min(h0, interval)
    ytmp[:] = y + h0 * f
    f1 = np.empty(size)
    _rhs(ints, qpos, qvel, sxpos, passive, ctrl, work, ytmp, f1, qacc, lam)
    nfev += 1
    d2 = _norm((f1 - f) / scale) / h0
    if d1 <= 1e-15 and d2 <= 1e-15:
        h1 = max(1e-6, h0 * 1e-3)
    else:
        h1 = (0.01 / max(d1, d2)) ** (1.0 / 8.0)
    h_abs = min(100 * h0, h1, interval)
    while t < t1:
        min_step = 10 * abs(np.nextafter(t, np.inf) - t)
        if h_abs < min_step:
            h_abs = min_step
        rejected = False
        while True:
            if h_abs < min_step:
                return y, nfev, False
            t_new = t + h_abs
            if t_new - t1 > 0:
                t_new = t1
            h = t_new - t
            h_abs = abs(h)
            K[0, :] = f
            for s in range(1, stages):
                _stage_state(K, _A[s], y, h, s, ytmp)
                _rhs(ints, qpos, qvel, sxpos, passive, ctrl, work, ytmp, K[s], qacc, lam)
            y_new = np.empty(size)
            for i in range(size):
                acc = 0.0
                for j in range(stages):
                    acc += K[j, i] * _B[j]
                y_new[i] = y[i] + h * acc
            _rhs(ints, qpos, qvel, sxpos, passive, ctrl, work, y_new, K[stages], qacc, lam)
            nfev += stages
            e5 = 0.0
            e3 = 0.0
            for i in range(size):
                sc = atol + max(abs(y[i]), abs(y_new[i])) * rtol
                a5 = 0.0
                a3 = 0.0
                for j in range(stages + 1):
                    a5 += K[j, i] * _E5[j]
                    a3 += K[j, i] * _E3[j]
                e5 += (a5 / sc) ** 2
                e3 += (a3 / sc) ** 2
            if e5 == 0.0 and e3 == 0.0:
                err = 0.0
            else:
                err = h_abs * e5 / np.sqrt((e5 + 0.01 * e3) * size)
            if err < 1:
                if err == 0:
                    factor = _MAX_FACTOR
                else:
                    factor = min(_MAX_FACTOR, _SAFETY * err**_ERROR_EXPONENT)
                if rejected:
                    factor = min(1.0, factor)
                h_abs *= factor
                break
            h_abs *= max(_MIN_FACTOR, _SAFETY * err**_ERROR_EXPONENT)
            rejected = True
        if si < samples.size and samples[si] <= t_new:
            nfev += _dense(ints, qpos, qvel, sxpos, passive, ctrl, work, K, F, y, y_new, t, h)
            while si < samples.size and (samples[si] <= t_new or t_new >= t1):
                x = (samples[si] - t) / h
                yi[:] = 0.0
                for i in range(F.shape[0]):
                    yi += F[F.shape[0] - 1 - i]
                    if i % 2 == 0:
                        yi *= x
                    else:
                        yi *= 1 - x
                out[si, :] = yi + y
                si += 1
        t = t_new
        y = y_new
        f[:] = K[stages]
    return y, nfev, True
