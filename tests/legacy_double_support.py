"""The double-support solver as it was before issue 17 (commit 4fb4665), kept verbatim as the
baseline of `tests/test_ballistic.py`: the global solve must never be worse than this one.
The impulse system of eqs (4)-(7), the work (10) and the solution record are the core's own
(`gaitsim.impulsive`, unchanged by issue 17); only the former search is here.

Former design: SVD null-space basis (mixed units), SLSQP on the non-smooth W from a Sobol box of
half-width 2 max|p_feas| around the least-norm feasible point, Nelder-Mead polish.
"""

from __future__ import annotations

import time

import numpy as np
import scipy.optimize
import scipy.stats

from gaitsim import dynamics
from gaitsim.errors import ModelError
from gaitsim.impulsive import DoubleSupportSolution, _build_system, impulse_work
from gaitsim.models import Biped

__all__ = ["DoubleSupportSolution", "impulse_work", "solve_double_support"]

_FEAS_TOL = 1e-9
_POLISH = 3  # local minima polished by Nelder-Mead


def solve_double_support(
    biped: Biped,
    qpos: np.ndarray,
    qvel_b: np.ndarray,
    qvel_a: np.ndarray,
    *,
    hind: str,
    landing: str,
    mu: float | None = None,
    approach: bool = False,
    starts: int = 64,
    seed: int = 0,
    polish: int = _POLISH,
) -> DoubleSupportSolution:
    """Finds the impulsive double support of least work W, eqs (4)-(10).

    Args:
        biped: a point-foot model (``aoustin7``).
        qpos: configuration at the double support (both tips on the floor), (nq,).
        qvel_b: velocity at the end of the ballistic half step, X-dot^b, (nv,).
        qvel_a: initial velocity of the next half step, X-dot^a, (nv,).
        hind: the tip that takes off (site name, e.g. ``"left_tip"``).
        landing: the tip that lands (e.g. ``"right_tip"``).
        mu: friction coefficient for |I_x| <= mu I_z on the three impulsive reactions; None
            reproduces the paper (no friction constraint).
        approach: also require the landing tip to move toward the floor before the impact.
        starts: number of local solves (the first from the least-norm feasible point).
        seed: seed of the Sobol scrambling (deterministic results).
        polish: how many of the best local minima a derivative-free search refines.

    Raises:
        ModelError: bad arguments, or no feasible impulsive control exists.

    Size: the least-work search over the 5-dimensional affine family (LP start, local
    solves, polish) in one place, so its report counts every start.
    """
    t0 = time.perf_counter()
    for name, v in (("qvel_b", qvel_b), ("qvel_a", qvel_a)):
        if np.asarray(v).shape != (biped.nv,):
            raise ModelError(f"{name} must have shape ({biped.nv},), got {np.asarray(v).shape}")
    if mu is not None and not (np.isfinite(mu) and mu >= 0):
        raise ModelError(f"mu must be a finite value >= 0 or None, got {mu!r}")
    qvel_b, qvel_a = np.asarray(qvel_b, float), np.asarray(qvel_a, float)
    data = dynamics.state(biped, qpos)
    sysm = _build_system(biped, data, hind, landing, qvel_b, qvel_a)
    a, c, blk = sysm.a, sysm.c, sysm.blocks
    z0, *_ = np.linalg.lstsq(a, c, rcond=None)
    u, s, vt = np.linalg.svd(a)
    rank = int(np.sum(s > 1e-10 * s[0]))
    null = vt[rank:].T  # (36, 5)
    dofs = biped.actuated_dofs

    def part(z: np.ndarray, name: str) -> np.ndarray:
        return z[..., blk[name]]

    # inequalities g(z) >= 0, all linear in z: rows G, offsets h with g = G z + h
    rows: list[np.ndarray] = []
    names: list[str] = []

    def row(name: str, vec: np.ndarray) -> None:
        rows.append(vec)
        names.append(name)

    n_z = z0.size
    for key, label in (("R1_minus", "R1_minus"), ("R2", "R2"), ("R2_plus", "R2_plus")):
        e = np.zeros(n_z)
        e[blk[key].start + 1] = 1.0
        row(f"{label}_z >= 0", e)
        if mu is not None:
            for sign in (1.0, -1.0):
                f = np.zeros(n_z)
                f[blk[key].start + 1] = mu
                f[blk[key].start] = -sign
                row(f"{label} friction ({'+' if sign > 0 else '-'}x)", f)
    takeoff = np.zeros(n_z)
    takeoff[blk["qvel_plus"]] = sysm.j1[1]
    row("hind tip takeoff v_z >= 0", takeoff)
    if approach:
        app = np.zeros(n_z)
        app[blk["qvel_minus"]] = -sysm.j2[1]
        row("landing tip approach -v_z >= 0", app)
    g = np.array(rows)
    gp = g @ null  # in p
    gh = g @ z0

    vb = qvel_b[dofs]
    va = qvel_a[dofs]
    zn_minus = null[blk["I_minus"]], z0[blk["I_minus"]]
    zn_plus = null[blk["I_plus"]], z0[blk["I_plus"]]
    vm = null[blk["qvel_minus"]][dofs], z0[blk["qvel_minus"]][dofs]
    vp = null[blk["qvel_plus"]][dofs], z0[blk["qvel_plus"]][dofs]

    def work(p: np.ndarray) -> float:
        im = zn_minus[0] @ p + zn_minus[1]
        ip = zn_plus[0] @ p + zn_plus[1]
        v_minus = vm[0] @ p + vm[1]
        v_plus = vp[0] @ p + vp[1]
        return float(impulse_work(im, vb, v_minus).sum() + impulse_work(ip, v_plus, va).sum())

    # least-norm feasible point (LP: minimise the infinity norm of p subject to G p + h >= 0)
    dim = null.shape[1]
    lp = scipy.optimize.linprog(
        c=np.r_[np.zeros(dim), 1.0],
        A_ub=np.vstack(
            [
                np.hstack([-gp, np.zeros((gp.shape[0], 1))]),
                np.hstack([np.eye(dim), -np.ones((dim, 1))]),
                np.hstack([-np.eye(dim), -np.ones((dim, 1))]),
            ]
        ),
        b_ub=np.r_[gh, np.zeros(2 * dim)],
        bounds=[(None, None)] * (dim + 1),
        method="highs",
    )
    if not lp.success:
        raise ModelError(
            "no impulsive double support satisfies the constraints"
            f" ({', '.join(names)}): {lp.message}"
        )
    p_feas = lp.x[:dim]
    scale = max(1.0, 2.0 * float(np.max(np.abs(p_feas))))
    sobol = scipy.stats.qmc.Sobol(dim, scramble=True, seed=seed).random_base2(
        max(0, int(np.ceil(np.log2(max(starts - 1, 1)))))
    )[: max(starts - 1, 0)]
    start_points = [p_feas] + [p_feas + scale * (2.0 * sp - 1.0) for sp in sobol]
    cons = [{"type": "ineq", "fun": lambda p: gp @ p + gh, "jac": lambda p: gp}]
    results = []
    for p_start in start_points:
        res = scipy.optimize.minimize(
            work, p_start, method="SLSQP", constraints=cons, options={"maxiter": 300, "ftol": 1e-12}
        )
        if np.all(gp @ res.x + gh >= -_FEAS_TOL):
            results.append((work(res.x), res.x))
    # SLSQP can stall on the kinks of |.|: polish the best few with a derivative-free search
    polished = []
    for w_val, p in sorted(results, key=lambda item: item[0])[:polish]:
        nm = scipy.optimize.minimize(
            lambda q: work(q) + 1e6 * np.sum(np.minimum(gp @ q + gh, 0.0) ** 2),
            p,
            method="Nelder-Mead",
            options={"xatol": 1e-10, "fatol": 1e-12, "maxiter": 4000},
        )
        if np.all(gp @ nm.x + gh >= -_FEAS_TOL) and work(nm.x) < w_val:
            polished.append((work(nm.x), nm.x))
    start_values = np.array([w for w, _ in results])
    results += polished
    if not results:
        raise ModelError(
            "no local solve ended feasible; the impulsive double support has no solution"
        )
    results.sort(key=lambda item: item[0])
    best_w, best_p = results[0]
    z = z0 + null @ best_p
    im, ip = part(z, "I_minus"), part(z, "I_plus")
    v_minus, v_plus = part(z, "qvel_minus"), part(z, "qvel_plus")
    terms = np.column_stack(
        [impulse_work(im, vb, v_minus[dofs]), impulse_work(ip, v_plus[dofs], va)]
    )
    slack = g @ z
    return DoubleSupportSolution(
        qpos=np.asarray(qpos, float).copy(),
        qvel_b=qvel_b.copy(),
        qvel_minus=v_minus.copy(),
        qvel_plus=v_plus.copy(),
        qvel_a=qvel_a.copy(),
        I_minus=im.copy(),
        I_plus=ip.copy(),
        impulse_R1_minus=part(z, "R1_minus").copy(),
        impulse_R2=part(z, "R2").copy(),
        impulse_R2_plus=part(z, "R2_plus").copy(),
        W=float(terms.sum()),
        W_terms=terms,
        hind_takeoff_velocity=float(sysm.j1[1] @ v_plus),
        landing_velocity=float(sysm.j2[1] @ v_minus),
        residual=float(np.max(np.abs(a @ z - c))),
        margins={name: float(v) for name, v in zip(names, slack, strict=True)},
        hind_tip=hind,
        landing_tip=landing,
        options={"mu": mu, "approach": approach},
        report={
            "equations": int(a.shape[0]),
            "unknowns": int(a.shape[1]),
            "rank": rank,
            "family_dimension": int(null.shape[1]),
            "starts": len(start_points),
            "feasible_local_minima": len(results),
            "best_W": best_w,
            "median_W": float(np.median(start_values)),
            "worst_W": float(start_values.max()),
            "starts_within_1e-6_of_best": int(np.sum(start_values <= best_w * (1 + 1e-6) + 1e-9)),
            "wall_time": time.perf_counter() - t0,
        },
    )
