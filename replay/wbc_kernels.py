"""The rigid-contact whole-body QP (`replay.wbc.WholeBodyQP`) as one compiled call (numba).

`rigid_whole_body_torques` builds the programme of `replay.wbc` at MuJoCo's state (``mj_fullM``,
the held points' ``mj_jacSite`` and ``mj_jacDot``, their anchors, the independent contact rows
by Gram-Schmidt) and solves it with `active_set_qp`, Goldfarb and Idnani's dual active-set
method for a strictly convex QP with equalities and inequalities, its steps solved densely (the
programmes here have at most ~20 variables and ~20 rows). It stops at the optimum or reports
failure (infeasible, degenerate, or no convergence within its iterations); the Python caller
then solves the programme with DAQP. ``ptrs`` holds the ``mjModel*`` and ``mjData*`` of the
Python bindings.
"""

from __future__ import annotations

import numba
import numpy as np

from gaitsim import mjc
from replay.kernels import _solve_small

__all__ = ["active_set_qp", "rigid_law", "rigid_whole_body_torques"]

_PRIMAL_TOL = 1e-9  # of an inequality row's violation (its units: N for the cones)
_DUAL_TOL = 1e-12  # a multiplier below -this leaves the working set
_RANK_TOL = 1e-9  # relative singular value below which a contact row is dependent


@numba.njit(cache=True)
def _gram(normals, hn_all, rows, count, out) -> None:
    """``out[a, q] = n_a · H⁻¹ n_q`` over the first ``count`` constraints of ``rows``."""
    for a in range(count):
        for q in range(count):
            acc = 0.0
            for i in range(normals.shape[1]):
                acc += normals[rows[a], i] * hn_all[rows[q], i]
            out[a, q] = acc


@numba.njit(cache=True)
def _step(normals, hn_all, active, na, p, z, r, big) -> bool:
    """The primal step ``z`` and the dual step ``r`` of adding constraint ``p``.

    ``z = H⁻¹ (n_p − N r)`` with ``(Nᵀ H⁻¹ N) r = Nᵀ H⁻¹ n_p``, N the active normals;
    ``hn_all`` holds ``H⁻¹ n_j`` for every constraint. False where ``Nᵀ H⁻¹ N`` is singular.
    """
    n = z.size
    if na:
        sub = big[:na, :na]
        for a in range(na):
            ja = active[a]
            acc = 0.0
            for i in range(n):
                acc += normals[ja, i] * hn_all[p, i]
            r[a] = acc
        _gram(normals, hn_all, active, na, sub)
        if not _solve_small(sub, r[:na]):
            return False
    for i in range(n):
        acc = hn_all[p, i]
        for q in range(na):
            acc -= hn_all[active[q], i] * r[q]
        z[i] = acc
    return True


@numba.njit(cache=True)
def _polish(h, lin, normals, rhs_all, active, na, x) -> None:
    """``x`` solved afresh from the KKT system of the final active set, where it is regular.

    The steps' rounding leaves the equalities ~1e-8 off; this solve puts them at ~1e-12.
    """
    n = x.size
    size = n + na
    kkt = np.zeros((size, size))
    rhs = np.zeros(size)
    for r in range(n):
        for c in range(n):
            kkt[r, c] = h[r, c]
        rhs[r] = -lin[r]
    for e in range(na):
        j = active[e]
        for c in range(n):
            kkt[n + e, c] = normals[j, c]
            kkt[c, n + e] = normals[j, c]
        rhs[n + e] = rhs_all[j]
    if _solve_small(kkt, rhs):
        for c in range(n):
            x[c] = rhs[c]


@numba.njit(cache=True)
def active_set_qp(h, lin, a, b, g, gb, x, max_iter) -> bool:  # noqa: D417
    """``x`` = argmin ½xᵀhx + linᵀx subject to ``a x = b`` and ``g x ≤ gb``; True on success.

    Goldfarb and Idnani's dual method (Math. Programming 27, 1983) with the steps solved
    densely: from the minimum under the equalities (all active, multipliers free), the most
    violated inequality is added at a time, by full and partial steps that keep the active
    inequalities' multipliers non-negative (dropping the one that reaches zero). ``h`` must be
    positive definite. False: dependent equalities, infeasible, degenerate, or no convergence
    within ``max_iter`` steps.
    """
    n, me, mi = lin.size, b.size, gb.size
    m_all = me + mi
    normals = np.zeros((m_all, n))  # n_jᵀ x >= rhs_j (an equality: = rhs_j)
    rhs_all = np.zeros(m_all)
    for e in range(me):
        normals[e] = a[e]
        rhs_all[e] = b[e]
    for j in range(mi):
        normals[me + j] = -g[j]
        rhs_all[me + j] = -gb[j]
    hinv = np.linalg.inv(h)
    hn_all = np.ascontiguousarray((hinv @ normals.T).T)  # row j: H⁻¹ n_j
    active = np.empty(m_all, np.intp)
    u = np.zeros(m_all + 1)
    z = np.empty(n)
    r = np.empty(m_all)
    big = np.empty((m_all, m_all))
    # the minimum under the equalities: x = -H⁻¹ lin + H⁻¹ Aᵀ u, (A H⁻¹ Aᵀ) u = b + A H⁻¹ lin
    for i in range(n):
        acc = 0.0
        for c in range(n):
            acc -= hinv[i, c] * lin[c]
        x[i] = acc
    if me:
        sub = big[:me, :me]
        for e in range(me):
            active[e] = e
            acc = rhs_all[e]
            for i in range(n):
                acc -= normals[e, i] * x[i]
            u[e] = acc
        _gram(normals, hn_all, active, me, sub)
        if not _solve_small(sub, u[:me]):
            return False
        for i in range(n):
            for e in range(me):
                x[i] += hn_all[e, i] * u[e]
    na = me
    steps = 0
    while True:
        p, worst = -1, -_PRIMAL_TOL
        for j in range(me, m_all):
            s_j = -rhs_all[j]
            for i in range(n):
                s_j += normals[j, i] * x[i]
            if s_j < worst:
                p, worst = j, s_j
        if p < 0:
            _polish(h, lin, normals, rhs_all, active, na, x)
            return True
        u[na] = 0.0
        while True:
            steps += 1
            if steps > max_iter or not _step(normals, hn_all, active, na, p, z, r, big):
                return False
            t1, k = np.inf, -1
            for q in range(me, na):
                if r[q] > 0.0 and u[q] / r[q] < t1:
                    t1, k = u[q] / r[q], q
            zn, s_p = 0.0, -rhs_all[p]
            for i in range(n):
                zn += z[i] * normals[p, i]
                s_p += normals[p, i] * x[i]
            t2 = -s_p / zn if zn > 1e-14 * (1.0 + abs(s_p)) else np.inf
            t = min(t1, t2)
            if not np.isfinite(t):
                return False  # infeasible
            if np.isfinite(t2):
                for i in range(n):
                    x[i] += t * z[i]
            for q in range(na):
                u[q] -= t * r[q]
            u[na] += t
            if t == t2:
                active[na] = p
                na += 1
                break
            for q in range(k, na):  # a partial step: active constraint k leaves
                active[q] = active[q + 1] if q + 1 < na else active[q]
                u[q] = u[q + 1]
            na -= 1


@numba.njit(cache=True)
def _range_basis(jac, basis) -> int:
    """An orthonormal basis of the range of ``jac`` (its rows in ``basis``); returns its size.

    Modified Gram-Schmidt over the columns, twice per column; a column whose remainder is
    below ``_RANK_TOL`` of the largest column norm adds nothing (the held rows of two points
    of one rigid foot span 3 of their 4 dimensions).
    """
    rows, cols = jac.shape
    scale = 0.0
    for c in range(cols):
        norm = 0.0
        for r in range(rows):
            norm += jac[r, c] ** 2
        scale = max(scale, np.sqrt(norm))
    rank = 0
    v = np.empty(rows)
    for c in range(cols):
        if rank == rows:
            break
        for r in range(rows):
            v[r] = jac[r, c]
        for _ in range(2):
            for q in range(rank):
                dot = 0.0
                for r in range(rows):
                    dot += basis[q, r] * v[r]
                for r in range(rows):
                    v[r] -= dot * basis[q, r]
        norm = 0.0
        for r in range(rows):
            norm += v[r] ** 2
        norm = np.sqrt(norm)
        if norm > _RANK_TOL * scale:
            for r in range(rows):
                basis[rank, r] = v[r] / norm
            rank += 1
    return rank


@numba.njit(cache=True)
def _held_rows(
    m, d, qvel, site_xpos, sites, bodies, anchor, anchored, contact_kp, contact_kd, jac, jdq, acc
):  # fmt: skip
    """The held points' J (2k, nv), J̇q̇ and stabilised accelerations (x, z rows) at the data.

    The anchors of points no longer held are forgotten, a newly held point is anchored where it
    is (`replay.wbc.ContactAnchors`).
    """
    nv, k = qvel.size, sites.size
    for s in range(anchored.size):
        held = False
        for i in range(k):
            held = held or sites[i] == s
        if not held:
            anchored[s] = 0
    jp = np.zeros((3, nv))
    jd = np.zeros((3, nv))
    for i in range(k):
        sid = sites[i]
        if anchored[sid] == 0:
            anchor[sid, 0], anchor[sid, 1] = site_xpos[sid, 0], site_xpos[sid, 2]
            anchored[sid] = 1
        mjc.jac_site(m, d, jp.ctypes.data, 0, sid)
        mjc.jac_dot(m, d, jd.ctypes.data, 0, site_xpos[sid:].ctypes.data, bodies[i])
        for r in range(2):
            row = 0 if r == 0 else 2
            v, dq = 0.0, 0.0
            for c in range(nv):
                jac[2 * i + r, c] = jp[row, c]
                v += jp[row, c] * qvel[c]
                dq += jd[row, c] * qvel[c]
            jdq[2 * i + r] = dq
            p = site_xpos[sid, row] - anchor[sid, r]
            acc[2 * i + r] = -contact_kp * p - contact_kd * v


@numba.njit(cache=True)
def _inequalities(nv, k, mu, f_min, t, t0, lo, hi, limited):
    """The inequality rows ``g x <= gb`` of the programme.

    Each held point's two cone rows and its f_min, then the bounds of the ``limited`` controls
    ``u = t x + t0``.
    """
    n, nu = t.shape[1], t0.size
    nlim = 0
    for r in range(nu):
        nlim += 1 if limited[r] else 0
    g = np.zeros((3 * k + 2 * nlim, n))
    gb = np.zeros(3 * k + 2 * nlim)
    for i in range(k):
        fx, fz = nv + 2 * i, nv + 2 * i + 1
        g[3 * i, fx], g[3 * i, fz] = 1.0, -mu  # f_x - mu f_z <= 0
        g[3 * i + 1, fx], g[3 * i + 1, fz] = -1.0, -mu  # -f_x - mu f_z <= 0
        g[3 * i + 2, fz] = -1.0  # f_z >= f_min
        gb[3 * i + 2] = -f_min
    row = 3 * k
    for r in range(nu):
        if limited[r]:
            for c in range(n):
                g[row, c] = t[r, c]
                g[row + 1, c] = -t[r, c]
            gb[row], gb[row + 1] = hi[r] - t0[r], -(lo[r] - t0[r])
            row += 2
    return g, gb


@numba.njit(cache=True)
def rigid_whole_body_torques(  # noqa: D417
    ptrs, qpos, qvel, site_xpos, bias, passive, qr, vr, ar, kp, kd, weight, act, unact,
    inv_gear, w_ctrl, w_force, contact_kp, contact_kd, f_min, mu, sites, bodies, anchor,
    anchored, lo, hi, limited, ctrl, x,
):  # fmt: skip
    """`replay.wbc.WholeBodyQP`'s controls at the data's state (position and velocity stages).

    ``sites`` and ``bodies`` are the held contact sites and their bodies; ``anchor`` (nsite, 2)
    and ``anchored`` (nsite,) the anchors of `replay.wbc.ContactAnchors` (updated in place:
    a newly held site is anchored where it is, a site no longer held forgotten). ``ctrl`` (nu,)
    receives the unclipped controls ``T x + t0``, ``x`` (nv + 2k) the solution. Returns
    whether the programme was solved (with the actuators' bounds where ``limited``).
    """
    m, d = ptrs[0], ptrs[1]
    nv, nu, k = qvel.size, act.size, sites.size
    nun = unact.size
    n = nv + 2 * k
    mm = np.zeros((nv, nv))
    mjc.full_m(m, d, mm.ctypes.data)
    h = np.empty(nv)
    for i in range(nv):
        h[i] = bias[i] - passive[i]
    jac = np.zeros((2 * k, nv))
    jdq = np.zeros(2 * k)
    acc = np.zeros(2 * k)
    _held_rows(
        m, d, qvel, site_xpos, sites, bodies, anchor, anchored, contact_kp, contact_kd, jac, jdq,
        acc,
    )  # fmt: skip
    # controls as a linear map of x = [qacc, f]: u = T x + t0
    t = np.zeros((nu, n))
    t0 = np.empty(nu)
    for r in range(nu):
        a_r = act[r]
        for c in range(nv):
            t[r, c] = mm[a_r, c] * inv_gear[r]
        for c in range(2 * k):
            t[r, nv + c] = -jac[c, a_r] * inv_gear[r]
        t0[r] = h[a_r] * inv_gear[r]
    # objective 1/2 x'Hx + lin'x
    hess = np.zeros((n, n))
    lin = np.zeros(n)
    for i in range(nv):
        des = ar[i] + kd * (vr[i] - qvel[i]) + kp * (qr[i] - qpos[i])
        hess[i, i] = weight[i]
        lin[i] = -weight[i] * des
    for i in range(2 * k):
        hess[nv + i, nv + i] += w_force
    for r in range(n):
        for c in range(n):
            s = 0.0
            for q in range(nu):
                s += t[q, r] * t[q, c]
            hess[r, c] += w_ctrl * s
        s = 0.0
        for q in range(nu):
            s += t[q, r] * t0[q]
        lin[r] += w_ctrl * s
        hess[r, r] += 1e-10  # strictly convex also where a weight is zero
    # equalities: unactuated rows of the equations of motion, independent held-contact rows
    basis = np.zeros((2 * k, 2 * k))
    rank = _range_basis(jac, basis)
    a_eq = np.zeros((nun + rank, n))
    b_eq = np.zeros(nun + rank)
    for r in range(nun):
        u = unact[r]
        for c in range(nv):
            a_eq[r, c] = mm[u, c]
        for c in range(2 * k):
            a_eq[r, nv + c] = -jac[c, u]
        b_eq[r] = -h[u]
    for r in range(rank):
        for c in range(nv):
            s = 0.0
            for q in range(2 * k):
                s += basis[r, q] * jac[q, c]
            a_eq[nun + r, c] = s
        s = 0.0
        for q in range(2 * k):
            s += basis[r, q] * (acc[q] - jdq[q])
        b_eq[nun + r] = s
    g, gb = _inequalities(nv, k, mu, f_min, t, t0, lo, hi, limited)
    ok = active_set_qp(hess, lin, a_eq, b_eq, g, gb, x, 8 * (b_eq.size + gb.size + 1))
    for r in range(nu):
        s = t0[r]
        for c in range(n):
            s += t[r, c] * x[c]
        ctrl[r] = s
    return ok


@numba.njit(cache=True)
def rigid_law(scratch, xr, nq, phase_index, args, out, stats) -> int:  # noqa: D417
    """`rigid_whole_body_torques` as a law of `replay.quiet_kernels.quiet_whole_body_steps`.

    ``args`` = (qpos, qvel, site_xpos, qfrc_bias, qfrc_passive views of the scratch data,
    K_p, K_d, weights, actuated and unactuated dofs, 1/gear, the weights' ctrl, force,
    contact K_p and K_d, f_min, mu, each phase's held sites (padded) and their bodies, their
    numbers, the anchors and their flags, lo, hi, the limited actuators, a solution buffer).
    The controls are clipped into ``out``; ``stats`` accumulates calls, unsolved programmes
    and clipped calls. Returns 1 if clipped, 0, or 2 where the programme was not solved here.
    """
    s_qpos, s_qvel, s_xpos, s_bias, s_passive, kp, kd, weight, act, unact, inv_gear = args[:11]
    w_ctrl, w_force, c_kp, c_kd, f_min, mu, sites, bodies, counts = args[11:20]
    anchor, anchored, lo, hi, limited, xbuf = args[20:]
    k = counts[phase_index]
    nv = s_qvel.size
    stats[0] += 1.0
    if not rigid_whole_body_torques(
        scratch, s_qpos, s_qvel, s_xpos, s_bias, s_passive, xr[:nq], xr[nq : 2 * nq],
        xr[2 * nq :], kp, kd, weight, act, unact, inv_gear, w_ctrl, w_force, c_kp, c_kd, f_min,
        mu, sites[phase_index, :k], bodies[phase_index, :k], anchor, anchored, lo, hi, limited,
        out, xbuf[: nv + 2 * k],
    ):  # fmt: skip
        stats[1] += 1.0
        return 2
    clipped = 0
    for r in range(out.size):
        c = min(max(out[r], lo[r]), hi[r]) if out[r] == out[r] else out[r]
        clipped = 1 if c != out[r] else clipped
        out[r] = c
    stats[2] += clipped
    return clipped
