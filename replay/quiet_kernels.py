"""The whole-body controllers' quiet passes as one compiled loop (numba).

`quiet_whole_body_steps` is `replay.kernels.quiet_steps` for a whole-body control law:
`replay.soft_kernels.soft_law` (``"wbc-soft"``) or `replay.wbc_kernels.rigid_law` (``"wbc"``),
chosen by ``rigid``, each with its arguments (the other's are empty arrays of the same types,
`empty_like_args`: one compiled loop, cached on disk; numba cannot cache a loop that takes the
law as a first-class function). The law runs on the controller model's scratch MjData, staged
as `replay.control.ControlSet.data_at` stages it.
"""

from __future__ import annotations

import numba
import numpy as np

from gaitsim import mjc
from replay import kernels, soft_kernels, wbc_kernels

__all__ = ["LAW_UNSOLVED", "empty_like_args", "quiet_whole_body_steps"]

#: what a law returns when the Python pass must take over (e.g. DAQP for the rigid QP)
LAW_UNSOLVED = 2


@numba.njit(cache=True)
def quiet_whole_body_steps(
    ptrs, warn, warn_out, data_ctrl, site_xpos, qpos, qvel, s_qpos, s_qvel, table, ctrl_ref,
    t_rel, s_ref, row, phase, x_index, shift, reanchor, phase_t0, ref_t0, duration, single,
    rigid, soft_args, rigid_args, window, watch, watch_after, every, held, count, stats, state,
    qref, ctrl_rec, step_rec, held_rec, step, x, u, tau, out,
):  # fmt: skip
    """`replay.kernels.quiet_steps` under a whole-body control ``law``.

    Each pass is the engine's: the reference at the clock (`replay.kernels.reference_rows`), its
    hip x moved by ``shift`` with ``reanchor``; the contact set the reference holds (the index
    of its phase, by the phases' start times ``phase_t0``, into ``held_rec``; 0 for a
    ``single`` phase); the controller model's state staged in the scratch MjData ``ptrs[4]``
    (``mj_fwdPosition``, ``mj_fwdVelocity``; ``s_qpos``, ``s_qvel`` are live views of its
    fields) and the law there, ``law(scratch ptrs, reference row, nq, phase index, args, out,
    stats)``: the controls in ``out``, 1 if clipped, `LAW_UNSOLVED` to leave the pass to the
    engine. Returns as `replay.kernels.quiet_steps`.
    """
    m, d, hip, sig, sd = ptrs[0], ptrs[1], ptrs[2], np.int32(ptrs[3]), ptrs[4]
    nq, nu = qpos.shape[1], data_ctrl.size
    absurd = window[3]
    scratch = np.array([m, sd], np.intp)
    one = np.zeros(1, np.intp)  # the copy's row
    while True:
        size = count[3]
        if size == state.shape[0]:
            return kernels.QUIET_FULL
        if kernels.pass_opens(
            m, d, sig, state, size, window, site_xpos, hip, watch, watch_after, tau
        ):  # fmt: skip
            return kernels.QUIET_EVENT
        kernels.reference_rows(table, ctrl_ref, t_rel, s_ref, row, phase, one, qpos, tau, x, u)
        if reanchor:
            x[0, x_index] += shift
        ph = 0
        if not single:
            ph = np.searchsorted(phase_t0, ref_t0 + min(tau[0], duration), "right") - 1
        held_rec[size] = ph
        fresh = every == 1 or count[0] % every == 0
        clipped = False
        if fresh:
            for j in range(nq):
                s_qpos[j] = qpos[0, j]
            for j in range(qvel.shape[1]):
                s_qvel[j] = qvel[0, j]
            mjc.fwd_position(m, sd)
            mjc.fwd_velocity(m, sd)
            if rigid:
                code = wbc_kernels.rigid_law(scratch, x[0], nq, ph, rigid_args, out, stats)
            else:
                code = soft_kernels.soft_law(scratch, x[0], u[0], nq, ph, soft_args, out, stats)
            if code == LAW_UNSOLVED:
                return kernels.QUIET_EVENT
            for k in range(nu):
                if not abs(out[k]) <= absurd:
                    return kernels.QUIET_EVENT
                u[0, k] = out[k]
            clipped = code == 1
        else:
            for k in range(nu):
                u[0, k] = held[k]
        if kernels.pass_closes(
            m, d, warn, warn_out, data_ctrl, qvel, u, x, held, count, clipped, qref, ctrl_rec,
            step_rec, step, size,
        ):  # fmt: skip
            return kernels.QUIET_DIVERGED


def empty_like_args(args: tuple) -> tuple:
    """``args`` with every array empty (same dtype and dimensions) and every number kept."""
    return tuple(np.zeros((0,) * a.ndim, a.dtype) if isinstance(a, np.ndarray) else a for a in args)
