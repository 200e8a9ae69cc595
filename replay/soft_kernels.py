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

__all__ = ["inverse_jacobian", "newton_unactuated"]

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
    res = np.empty(k)
    _qfrc(m, d, qacc_d, qfrc_d, qacc, frc)
    size = 0.0
    for i in range(k):
        res[i] = frc[un[i]]
        size = max(size, abs(res[i]))
    for _ in range(max_newton):
        if size < tol:
            break
        for j in range(k):
            for i in range(nv):
                probe[i] = qacc[i]
            probe[un[j]] += fd_step
            _qfrc(m, d, qacc_d, qfrc_d, probe, frc_p)
            for i in range(k):
                jac[i, j] = (frc_p[un[i]] - res[i]) / fd_step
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
