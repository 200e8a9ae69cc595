"""The computed torque of point-foot single support as one compiled kernel (numba).

`single_support_torques` is `replay.controller.BatchComputedTorque`'s law written as scalar
loops over the copies: the contact site's Jacobian and ``Jdot qvel`` from MuJoCo's ``cdof``,
``cdof_dot`` and ``cvel`` (as ``mj_jacDot``), the desired actuated accelerations (time clock) or
the virtual constraint on the phase variable, and the (nv - nu + 2)-square system of the
unactuated dynamics rows and the contact rows, solved by Gaussian elimination with partial
pivoting. Each copy's torques come from the same scalar code whatever the number of copies, so a
copy of a batch and the single replay get the same bits. numba compiles it on first use (and
caches the machine code next to this module); no C compiler is needed.
"""

from __future__ import annotations

import numba
import numpy as np

from gaitsim import mjc

__all__ = [
    "QUIET_DIVERGED",
    "QUIET_EVENT",
    "QUIET_FULL",
    "pass_closes",
    "pass_opens",
    "quiet_steps",
    "reference_rows",
    "single_support_torques",
]


@numba.njit(cache=True)
def _solve_small(a: np.ndarray, b: np.ndarray) -> bool:
    """Solves ``a x = b`` in place (x in ``b``) by partial pivoting; False when singular."""
    return _solve_many(a, b.reshape((b.size, 1)))


@numba.njit(cache=True)
def _solve_many(a: np.ndarray, b: np.ndarray) -> bool:
    """Solves ``a x = b`` for every column of ``b`` (n, m) in place, by partial pivoting."""
    n, m = b.shape
    for c in range(n):
        p = c
        big = abs(a[c, c])
        for r in range(c + 1, n):
            if abs(a[r, c]) > big:
                big, p = abs(a[r, c]), r
        if not big > 0.0:
            return False
        if p != c:
            for j in range(n):
                a[c, j], a[p, j] = a[p, j], a[c, j]
            for j in range(m):
                b[c, j], b[p, j] = b[p, j], b[c, j]
        for r in range(c + 1, n):
            f = a[r, c] / a[c, c]
            if f != 0.0:
                for j in range(c, n):
                    a[r, j] -= f * a[c, j]
                for j in range(m):
                    b[r, j] -= f * b[c, j]
    for c in range(n - 1, -1, -1):
        for j in range(m):
            s = b[c, j]
            for i in range(c + 1, n):
                s -= a[c, i] * b[i, j]
            b[c, j] = s / a[c, c]
    return True


@numba.njit(cache=True)
def single_support_torques(
    ids, mvals, bias, passive, cdof, cdof_dot, cvel, subtree_com, site_xpos, qpos, qvel,
    qr, vr, ar, where, act, unact, chain, sid, body, root, kp, kd, row, phase, out,
):  # fmt: skip
    """Unclipped torques ``out`` (n, nu) of the copies ``ids`` (n,) of stacked state arrays.

    Copy ``j``'s state is row ``ids[j]`` of the state arrays (``mvals`` to ``qvel``, which may
    hold more copies: a backend's fields, read in place), its reference and torques row ``j``
    of ``qr``, ``vr``, ``ar`` and ``out``. ``mvals`` is MuJoCo's CSR inertia ``MjData.M``
    (n_all, nM); ``where`` (nv, nv) the CSR index of each dense entry (nM for a structural
    zero); ``chain`` the dofs that move the contact site's body; ``row`` the phase variable's
    row (used when ``phase``). A singular system gives NaN.
    """
    n = ids.size
    nv = qvel.shape[1]
    nu, nun = act.size, unact.size
    nm = mvals.shape[1]
    ns = nun + 2
    jac = np.zeros((2, nv))
    h = np.zeros(nv)
    p0 = np.zeros(nu)
    d1 = np.zeros(nu)
    w = np.zeros(nun)
    qacc = np.zeros(nv)
    sys = np.zeros((ns, ns))
    rhs = np.zeros(ns)
    for o in range(n):
        i = ids[o]
        m = mvals[i]
        o0 = site_xpos[i, sid, 0] - subtree_com[i, root, 0]
        o1 = site_xpos[i, sid, 1] - subtree_com[i, root, 1]
        o2 = site_xpos[i, sid, 2] - subtree_com[i, root, 2]
        v = cvel[i, body]
        t0 = v[3] - (o1 * v[2] - o2 * v[1])
        t1 = v[4] - (o2 * v[0] - o0 * v[2])
        t2 = v[5] - (o0 * v[1] - o1 * v[0])
        jd0 = 0.0
        jd1 = 0.0
        for j in range(nv):
            jac[0, j] = 0.0
            jac[1, j] = 0.0
            h[j] = bias[i, j] - passive[i, j]
        for j in chain:
            c = cdof[i, j]
            cd = cdof_dot[i, j]
            jac[0, j] = c[3] + (c[1] * o2 - c[2] * o1)
            jac[1, j] = c[5] + (c[0] * o1 - c[1] * o0)
            jd0 += (cd[3] + (cd[1] * o2 - cd[2] * o1) + (c[1] * t2 - c[2] * t1)) * qvel[i, j]
            jd1 += (cd[5] + (cd[0] * o1 - cd[1] * o0) + (c[0] * t1 - c[1] * t0)) * qvel[i, j]
        if not phase:
            for k in range(nu):
                a = act[k]
                p0[k] = ar[o, a] + kd * (vr[o, a] - qvel[i, a]) + kp * (qr[o, a] - qpos[i, a])
        else:
            sdr = 0.0
            sddr = 0.0
            sd = 0.0
            for j in range(nv):
                if row[j] != 0.0:
                    sdr += vr[o, j] * row[j]
                    sddr += ar[o, j] * row[j]
                    sd += qvel[i, j] * row[j]
            den = 1.0
            ra = 0.0
            for k in range(nu):
                a = act[k]
                d1[k] = vr[o, a] / sdr
                d2 = (ar[o, a] - d1[k] * sddr) / sdr**2
                p0[k] = d2 * sd**2 + kd * (d1[k] * sd - qvel[i, a]) + kp * (qr[o, a] - qpos[i, a])
                den -= d1[k] * row[a]
                ra += p0[k] * row[a]
            for k in range(nu):
                p0[k] += d1[k] * (ra / den)
            for col in range(nun):
                w[col] = row[unact[col]] / den
        # rows: the unactuated dofs' dynamics, then the two contact rows; unknowns qacc_u, lambda
        for r in range(ns):
            rhs_r = 0.0
            ad1 = 0.0
            for k in range(nu):
                a = act[k]
                if r < nun:
                    e = where[unact[r], a]
                    coef = m[e] if e < nm else 0.0
                else:
                    coef = jac[r - nun, a]
                rhs_r += coef * p0[k]
                ad1 += coef * d1[k]
            for col in range(nun):
                u = unact[col]
                if r < nun:
                    e = where[unact[r], u]
                    coef = m[e] if e < nm else 0.0
                else:
                    coef = jac[r - nun, u]
                sys[r, col] = coef + (ad1 * w[col] if phase else 0.0)
            for col in range(2):
                sys[r, nun + col] = -jac[col, unact[r]] if r < nun else 0.0
            if r < nun:
                rhs[r] = -h[unact[r]] - rhs_r
            else:
                rhs[r] = -(jd0 if r == nun else jd1) - rhs_r
        if not _solve_small(sys, rhs):
            for k in range(nu):
                out[o, k] = np.nan
            continue
        wu = 0.0
        for col in range(nun):
            qacc[unact[col]] = rhs[col]
            wu += w[col] * rhs[col]
        for k in range(nu):
            qacc[act[k]] = p0[k] + (d1[k] * wu if phase else 0.0)
        for k in range(nu):
            a = act[k]
            s = h[a] - jac[0, a] * rhs[nun] - jac[1, a] * rhs[nun + 1]
            for j in range(nv):
                e = where[a, j]
                if e < nm:
                    s += m[e] * qacc[j]
            out[o, k] = s


@numba.njit(cache=True)
def reference_rows(
    table, ctrl, t_rel, s_ref, row, phase, ids, qpos, tau, out_x, out_u
):  # fmt: skip
    """The reference rows of ``table`` (qpos | qvel | qacc) and ``ctrl`` at each copy's clock.

    Copy ``j`` of ``ids`` (n,) reads row ``ids[j]`` of ``qpos`` (which may hold more copies)
    and ``tau[j]``, and gets row ``j`` of ``out_x`` and ``out_u``. The clock is ``tau`` (time
    into the step) or, with ``phase``, the reference time at which the phase variable
    ``row . qpos`` takes its value (linear in the samples ``s_ref``); it is clamped to the
    step, and each row is linear between the two samples around it (one bracket for both
    tables).
    """
    last = t_rel.size - 1
    for o in range(ids.size):
        i = ids[o]
        if phase:
            s = 0.0
            for j in range(row.size):
                if row[j] != 0.0:
                    s += qpos[i, j] * row[j]
            tr = np.interp(s, s_ref, t_rel)
        else:
            tr = tau[o]
        tr = min(max(tr, 0.0), t_rel[last])
        k = np.searchsorted(t_rel, tr) - 1
        k = min(max(k, 0), last - 1)
        w = (tr - t_rel[k]) / (t_rel[k + 1] - t_rel[k])
        for j in range(table.shape[1]):
            out_x[o, j] = (1 - w) * table[k, j] + w * table[k + 1, j]
        for j in range(ctrl.shape[1]):
            out_u[o, j] = (1 - w) * ctrl[k, j] + w * ctrl[k + 1, j]


#: why `quiet_steps` returned
QUIET_EVENT, QUIET_DIVERGED, QUIET_FULL = 0, 1, 2


@numba.njit(cache=True)
def pass_opens(m, d, sig, state, size, window, site_xpos, hip, watch, watch_after, tau):
    """The start of a quiet pass; True where an event test could act on it.

    The sample's state goes into ``state[size]`` (``mj_getState``), its time into the step
    into ``tau[0]``; the tests are `quiet_steps`'.
    """
    mjc.get_state(m, d, state.ctypes.data + 8 * state.shape[1] * size, sig)
    tau[0] = state[size, 0] - window[0]
    if tau[0] >= window[1] or site_xpos[0, hip, 2] < window[2]:
        return True
    for j in range(watch.size):
        if tau[0] > watch_after[j] and site_xpos[0, watch[j], 2] <= 0.0:
            return True
    return False


@numba.njit(cache=True)
def pass_closes(
    m, d, warn, warn_out, data_ctrl, qvel, u, x, held, count, clipped, qref, ctrl_rec,
    step_rec, step, size,
):  # fmt: skip
    """The end of a quiet pass; True after a step that diverged.

    The torques ``u[0]`` are held, applied and recorded with the reference position
    ``x[0, :nq]`` and the step, the counters advanced (see `quiet_steps`), then ``mj_step2``,
    the warning test and ``mj_step1``.
    """
    nu, nq = data_ctrl.size, qref.shape[1]
    for k in range(nu):
        held[k] = u[0, k]
        data_ctrl[k] = u[0, k]
        ctrl_rec[size, k] = u[0, k]
    for j in range(nq):
        qref[size, j] = x[0, j]
    step_rec[size] = step
    count[0] += 1
    count[1] += 1 if clipped else 0
    count[2] += 1
    count[3] = size + 1
    mjc.step2(m, d)
    bad = False
    for w in range(warn.size):
        warn_out[w] = warn[w]
        bad = bad or warn[w] > 0
    if not bad:
        for j in range(qvel.shape[1]):
            if not np.isfinite(qvel[0, j]):
                bad = True
    mjc.step1(m, d)
    return bad


@numba.njit(cache=True)
def quiet_steps(
    ptrs, warn, warn_out, data_ctrl, mvals, bias, passive, cdof, cdof_dot, cvel, subtree_com,
    site_xpos, qpos, qvel, table, ctrl_ref, t_rel, s_ref, row, phase, where, act, unact, chain,
    site, body, root, kp, kd, lo, hi, window, watch, watch_after, every, held, count, state,
    qref, ctrl_rec, step_rec, step, x, u, raw, tau,
):  # fmt: skip
    """Steps one copy in MjData while no event test of `replay.engine` can fire.

    Each pass is the engine's pass for a copy under this kernel's controller, in the same order
    and arithmetic: the sample's state into ``state`` (``mj_getState``), the reference at its
    clock (`reference_rows`), the torques (`single_support_torques`, clipped to ``lo``/``hi``,
    or the ``held`` ones between controller calls when ``every`` > 1) into ``data_ctrl`` and the
    record, then ``mj_step2``, the warning test and ``mj_step1``. It returns before a pass whose
    state an event test could act on: a time into the step ``tau`` at or past ``window[1]``,
    the hip below ``window[2]``, a watched site at or below the floor after its
    ``watch_after``, or torques beyond ``window[3]`` (NaN included); the engine then takes
    that pass itself. ``ptrs`` holds (mjModel*, mjData*, the hip site, the state
    signature); ``window[0]`` is the step's start time; ``count`` the controller calls since
    it last ran, the clipped calls, the samples and the record's size (updated in place).

    Returns `QUIET_EVENT`, `QUIET_DIVERGED` (after a step that raised a MuJoCo warning or made
    ``qvel`` non-finite; the warnings in ``warn_out``) or `QUIET_FULL` (the record is full).
    """
    m, d, hip, sig = ptrs[0], ptrs[1], ptrs[2], np.int32(ptrs[3])
    nq, nu = qpos.shape[1], data_ctrl.size
    absurd = window[3]
    one = np.zeros(1, np.intp)  # the copy's row
    while True:
        size = count[3]
        if size == state.shape[0]:
            return QUIET_FULL
        if pass_opens(m, d, sig, state, size, window, site_xpos, hip, watch, watch_after, tau):
            return QUIET_EVENT
        reference_rows(table, ctrl_ref, t_rel, s_ref, row, phase, one, qpos, tau, x, u)
        fresh = every == 1 or count[0] % every == 0
        clipped = False
        if fresh:
            single_support_torques(
                one, mvals, bias, passive, cdof, cdof_dot, cvel, subtree_com, site_xpos, qpos,
                qvel, x[:, :nq], x[:, nq : 2 * nq], x[:, 2 * nq :], where, act, unact, chain,
                site, body, root, kp, kd, row, phase, raw,
            )  # fmt: skip
            for k in range(nu):
                v = raw[0, k]
                c = min(max(v, lo[k]), hi[k]) if v == v else v
                if not abs(c) <= absurd:
                    return QUIET_EVENT
                clipped = clipped or c != v
                u[0, k] = c
        else:
            for k in range(nu):
                u[0, k] = held[k]
        if pass_closes(
            m, d, warn, warn_out, data_ctrl, qvel, u, x, held, count, clipped, qref, ctrl_rec,
            step_rec, step, size,
        ):  # fmt: skip
            return QUIET_DIVERGED
