"""Instantaneous double support with impulsive torques (Aoustin & Formal'skii 2008, III-B, IV).

At the end T of a ballistic half step on leg 1 (velocity X-dot^b), three sub-phases bring the
biped to the initial velocity X-dot^a of the next half step on leg 2:

1. impulsive torques I^- with the hind tip 1 held (eq. 4):
   A (X-^ - Xb) = D I^- + J1^T I_R1^-,  J1 X-^ = 0;
2. a passive inelastic impact of tip 2, tip 1 taking off (eqs 5-6):
   A (X+ - X-) = J2^T I_R2,  J2 X+ = 0;
3. impulsive torques I^+ with tip 2 held (eq. 7):
   A (Xa - X+) = D I^+ + J2^T I_R2^+.

These are 31 linear equations in the 36 unknowns z = (X-, I^-, I_R1^-, X+, I_R2, I^+, I_R2^+);
their solutions form a 5-dimensional affine family z = z0 + N p. Over it we minimise the work of
the impulsive torques W (eqs 9-10, non-regenerative drives, with the sign-change case) subject to
non-negative vertical impulsive reactions and an upward hind-tip velocity after the impact
(take-off); optionally friction cones |I_x| <= mu I_z on the three impulsive reactions and an
``approach`` condition (the landing tip moves toward the floor just before the passive impact).

W is piecewise smooth and non-convex (|I_i| times a rate term, eq. 10), so the global minimum is
searched, not assumed (`solve_double_support`):

1. the family is parameterised in a basis orthonormal in the pre-impact velocity X-dot^-
   (every other unknown is an affine function of it), with p = 0 the member whose X-dot^- is
   nearest X-dot^b: a unit of p is 1 rad/s of joint rate, whatever the impulse units;
2. a dense scrambled Sobol cover of the box |p|_inf <= `search_radius` (4 x the largest joint
   rate before or after, at least twice the least-norm feasible point) is evaluated batched;
3. local solves start from the least-norm feasible point (an LP) and the best feasible points of
   the cover; each solves the C^1 epigraph form min sum_i t_i phi_i(p), t_i >= +-I_i(p), with
   the analytic gradient (`work_and_gradient`; phi_i is C^1, only |I_i| has kinks);
4. the best few minima are re-solved at a tighter tolerance.

The report is the certificate: how many starts reached the best value (within 1e-6 relative),
the median and worst local minima, and where the best point lies in the box (it must be inside,
away from its faces). `cross_check` is an independent global method (differential evolution
over the same box) for tests and benchmarks. This is numerical evidence, not a proof of global
optimality.

Size: the linear system, its family, the search and the certificate are one algorithm; split,
each part would only be called from the others.
"""

from __future__ import annotations

import dataclasses
import functools
import time
from collections.abc import Mapping
from typing import Any

import mujoco
import numba
import numpy as np
import scipy.optimize
import scipy.stats
import threadpoolctl

from gaitsim import dynamics
from gaitsim.errors import ModelError
from gaitsim.models import Biped

__all__ = [
    "DoubleSupportSolution",
    "Family",
    "warm_point",
    "cross_check",
    "double_support_family",
    "impulse_work",
    "search_radius",
    "solve_double_support",
    "work_and_gradient",
]

_FEAS_TOL = 1e-9
_POLISH = 3  # best local minima re-solved at a tighter tolerance
_SAMPLES = 4096  # dense Sobol cover of the search box
_RADIUS_FACTOR = 4.0  # box half-width in multiples of the largest joint rate before/after


def impulse_work(impulse: np.ndarray, v_before: np.ndarray, v_after: np.ndarray) -> np.ndarray:
    """Returns the work |Gamma theta-dot| of each impulsive joint torque, eq. (10), J.

    During the impulse the joint rate varies linearly from ``v_before`` to ``v_after``; the
    integral of |I delta(t) theta-dot| is |I| (|v0 + v1| / 2) when the rate keeps its sign and
    |I| (v0^2 + v1^2) / (2 |v0 - v1|) when it changes sign.

    Args:
        impulse: joint impulses I, (..., n), N*m*s.
        v_before: joint rates before, (..., n), rad/s.
        v_after: joint rates after, (..., n), rad/s.
    """
    i, v0, v1 = np.broadcast_arrays(
        np.asarray(impulse, float), np.asarray(v_before, float), np.asarray(v_after, float)
    )
    same = v0 * v1 >= 0
    denom = np.where(same, 1.0, np.abs(v0 - v1))
    per = np.where(same, np.abs(v0 + v1) / 2.0, (v0**2 + v1**2) / (2.0 * denom))
    return np.abs(i) * per


@dataclasses.dataclass(frozen=True)
class DoubleSupportSolution:
    """The optimal impulsive double support.

    Attributes:
        qpos: configuration at T, (nq,).
        qvel_b, qvel_minus, qvel_plus, qvel_a: X-dot^b, X-dot^-, X-dot^+, X-dot^a, (nv,).
        I_minus, I_plus: joint impulses, (nu,), N*m*s, in actuator order.
        impulse_R1_minus: hind-tip impulse during I^-, (2,) (I_x, I_z), N*s.
        impulse_R2: landing-tip impulse of the passive impact, (2,).
        impulse_R2_plus: landing-tip impulse during I^+, (2,).
        W: work of the impulsive torques, eq. (10), J.
        W_terms: per joint (W^-_i, W^+_i), (nu, 2), J.
        hind_takeoff_velocity: vertical velocity of the hind tip after the impact, m/s (>= 0).
        landing_velocity: vertical velocity of the landing tip before the impact, m/s.
        residual: max |A z - c| over the 31 equations (4)-(7).
        margins: each inequality's slack (>= 0 when it holds), by name.
        hind_tip, landing_tip: site names.
        options: mu (None: no friction constraint) and approach.
        report: starts, local minima spread, null-space dimension, wall time.
    """

    qpos: np.ndarray
    qvel_b: np.ndarray
    qvel_minus: np.ndarray
    qvel_plus: np.ndarray
    qvel_a: np.ndarray
    I_minus: np.ndarray
    I_plus: np.ndarray
    impulse_R1_minus: np.ndarray
    impulse_R2: np.ndarray
    impulse_R2_plus: np.ndarray
    W: float
    W_terms: np.ndarray
    hind_takeoff_velocity: float
    landing_velocity: float
    residual: float
    margins: dict
    hind_tip: str
    landing_tip: str
    options: dict
    report: dict

    def event_data(self) -> dict[str, np.ndarray]:
        """The ``data`` of the trajectory's ``impulsive_reset`` event for this double support.

        The four velocities, the joint impulses, the net impulse on each tip and the three
        ground impulses.
        """
        return {
            "qvel_b": self.qvel_b,
            "qvel_minus": self.qvel_minus,
            "qvel_plus": self.qvel_plus,
            "qvel_a": self.qvel_a,
            "I_minus": self.I_minus,
            "I_plus": self.I_plus,
            f"impulse_{self.hind_tip}": self.impulse_R1_minus,
            f"impulse_{self.landing_tip}": self.impulse_R2 + self.impulse_R2_plus,
            "ground_R1_minus": self.impulse_R1_minus,
            "ground_R2": self.impulse_R2,
            "ground_R2_plus": self.impulse_R2_plus,
        }


@dataclasses.dataclass(frozen=True)
class _System:
    """The 31 x 36 linear system and the index blocks of z."""

    a: np.ndarray
    c: np.ndarray
    blocks: dict[str, slice]
    j1: np.ndarray
    j2: np.ndarray
    qvel_b: np.ndarray
    qvel_a: np.ndarray


def _build_system(
    biped: Biped,
    data: mujoco.MjData,
    hind: str,
    landing: str,
    qvel_b: np.ndarray,
    qvel_a: np.ndarray,
) -> _System:
    nv, nu = biped.nv, biped.nu
    m = dynamics.mass_matrix(biped, data)
    b = biped.actuation_matrix
    j1 = dynamics.contact_jacobian(biped, data, (hind,))
    j2 = dynamics.contact_jacobian(biped, data, (landing,))
    sizes = [
        ("qvel_minus", nv),
        ("I_minus", nu),
        ("R1_minus", 2),
        ("qvel_plus", nv),
        ("R2", 2),
        ("I_plus", nu),
        ("R2_plus", 2),
    ]
    blocks, start = {}, 0
    for name, size in sizes:
        blocks[name] = slice(start, start + size)
        start += size
    a = np.zeros((3 * nv + 4, start))
    c = np.zeros(3 * nv + 4)
    r = 0
    # (4): A (X- - Xb) = D I- + J1^T R1-;  J1 X- = 0
    a[r : r + nv, blocks["qvel_minus"]] = m
    a[r : r + nv, blocks["I_minus"]] = -b
    a[r : r + nv, blocks["R1_minus"]] = -j1.T
    c[r : r + nv] = m @ qvel_b
    r += nv
    a[r : r + 2, blocks["qvel_minus"]] = j1
    r += 2
    # (5): A (X+ - X-) = J2^T R2
    a[r : r + nv, blocks["qvel_plus"]] = m
    a[r : r + nv, blocks["qvel_minus"]] = -m
    a[r : r + nv, blocks["R2"]] = -j2.T
    r += nv
    # (6): J2 X+ = 0
    a[r : r + 2, blocks["qvel_plus"]] = j2
    r += 2
    # (7): A (Xa - X+) = D I+ + J2^T R2+
    a[r : r + nv, blocks["qvel_plus"]] = -m
    a[r : r + nv, blocks["I_plus"]] = -b
    a[r : r + nv, blocks["R2_plus"]] = -j2.T
    c[r : r + nv] = -m @ qvel_a
    return _System(a=a, c=c, blocks=blocks, j1=j1, j2=j2, qvel_b=qvel_b, qvel_a=qvel_a)


@dataclasses.dataclass(frozen=True, eq=False)
class Family:
    """The 5-dimensional affine family z = z0 + N p of eqs (4)-(7) and its inequalities.

    The basis is orthonormal in the pre-impact velocity X-dot^- (rad/s): ``N[qvel_minus]`` has
    orthonormal columns, and p = 0 is the member whose X-dot^- is nearest X-dot^b. Every other
    unknown (the impulses, X-dot^+) is an affine function of X-dot^-, so p is a well-scaled
    coordinate: a unit step in p changes the pre-impact joint rates by 1 rad/s.

    Attributes:
        z0: the member at p = 0, (36,).
        basis: N, (36, 5).
        g_p, g_0: the inequalities g(p) = g_p p + g_0 >= 0 (names in ``names``).
        names: one name per inequality.
        system: the linear system (4)-(7).
        rank: rank of the 31 x 36 matrix.
        vb, va: actuated rates before and after (nu,), rad/s.
    """

    z0: np.ndarray
    basis: np.ndarray
    g_p: np.ndarray
    g_0: np.ndarray
    names: tuple[str, ...]
    system: _System
    rank: int
    vb: np.ndarray
    va: np.ndarray
    dofs: np.ndarray

    def affine(self, name: str, actuated: bool = False) -> tuple[np.ndarray, np.ndarray]:
        """Returns ``(slope (k, 5), offset (k,))`` of block ``name`` of z as a function of p."""
        blk = self.system.blocks[name]
        slope, offset = self.basis[blk], self.z0[blk]
        if actuated:
            slope, offset = slope[self.dofs], offset[self.dofs]
        return slope, offset

    @functools.cached_property
    def terms(self) -> tuple[np.ndarray, ...]:
        """The 2 nu work terms: impulse and moving-rate slopes/offsets, and the fixed rates."""
        si = np.vstack([self.affine("I_minus")[0], self.affine("I_plus")[0]])
        oi = np.r_[self.affine("I_minus")[1], self.affine("I_plus")[1]]
        sr = np.vstack([self.affine("qvel_minus", True)[0], self.affine("qvel_plus", True)[0]])
        orate = np.r_[self.affine("qvel_minus", True)[1], self.affine("qvel_plus", True)[1]]
        return si, oi, sr, orate, np.r_[self.vb, self.va]

    def z(self, p: np.ndarray) -> np.ndarray:
        """The unknowns z (36,) of the member p."""
        return self.z0 + self.basis @ p

    def work(self, p: np.ndarray) -> np.ndarray:
        """W at one point p (5,) or a batch (k, 5), eq. (10), J."""
        return work_and_gradient(self, p)[0]


def _phi(u: np.ndarray, c: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per-unit-impulse work of a rate moving linearly from u to c, and d/du (eq. 10)."""
    same = u * c >= 0
    d = u - c
    dd = np.where(same, 1.0, d)
    phi = np.where(same, np.abs(u + c) / 2.0, (u**2 + c**2) / (2.0 * np.abs(dd)))
    dphi = np.where(
        same, np.sign(u + c) / 2.0, np.sign(dd) * (u**2 - 2.0 * u * c - c**2) / (2.0 * dd**2)
    )
    return phi, dphi


def work_and_gradient(family: Family, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """W(p) and its gradient dW/dp on the smooth pieces, for one p (5,) or a batch (k, 5).

    On each piece (fixed signs of the impulses and of the joint rates) W is smooth; at a kink
    the one-sided formula of the side the point lies on is returned (``np.sign(0) = 0``).
    """
    p = np.asarray(p, float)
    single = p.ndim == 1
    pp = np.atleast_2d(p)
    s_imp, o_imp, s_rate, o_rate, fixed = family.terms
    imp = pp @ s_imp.T + o_imp
    rate = pp @ s_rate.T + o_rate
    phi, dphi = _phi(rate, fixed)
    total = np.sum(np.abs(imp) * phi, axis=1)
    grad = (np.sign(imp) * phi) @ s_imp + (np.abs(imp) * dphi) @ s_rate
    if single:
        return total[0], grad[0]
    return total, grad


def double_support_family(
    biped: Biped,
    qpos: np.ndarray,
    qvel_b: np.ndarray,
    qvel_a: np.ndarray,
    *,
    hind: str,
    landing: str,
    mu: float | None = None,
    approach: bool = False,
) -> Family:
    """Builds the affine family of eqs (4)-(7) and the inequalities of the double support.

    Inequalities: R1^-_z, R2_z, R2^+_z >= 0; the hind tip's vertical velocity after the impact
    >= 0 (take-off); with ``mu`` the friction cones |I_x| <= mu I_z of the three reactions; with
    ``approach`` the landing tip's vertical velocity before the impact <= 0.
    """
    for name, v in (("qvel_b", qvel_b), ("qvel_a", qvel_a)):
        if np.asarray(v).shape != (biped.nv,):
            raise ModelError(f"{name} must have shape ({biped.nv},), got {np.asarray(v).shape}")
    if mu is not None and not (np.isfinite(mu) and mu >= 0):
        raise ModelError(f"mu must be a finite value >= 0 or None, got {mu!r}")
    qvel_b, qvel_a = np.asarray(qvel_b, float), np.asarray(qvel_a, float)
    data = dynamics.state(biped, qpos)
    sysm = _build_system(biped, data, hind, landing, qvel_b, qvel_a)
    a, c, blk = sysm.a, sysm.c, sysm.blocks
    z_ln, *_ = np.linalg.lstsq(a, c, rcond=None)
    _, s, vt = np.linalg.svd(a)
    rank = int(np.sum(s > 1e-10 * s[0]))
    null = vt[rank:].T  # (36, 5), orthonormal in z (mixed units)
    # re-basis: orthonormal in X-dot^-, origin at the X-dot^- nearest X-dot^b
    u, sv, wt = np.linalg.svd(null[blk["qvel_minus"]], full_matrices=False)
    if sv[-1] < 1e-12 * sv[0]:
        raise ModelError("the double-support family is degenerate in the pre-impact velocity")
    basis = null @ wt.T / sv  # basis[qvel_minus] = u (orthonormal columns)
    p_near = u.T @ (qvel_b - z_ln[blk["qvel_minus"]])
    z0 = z_ln + basis @ p_near
    rows: list[np.ndarray] = []
    names: list[str] = []

    def row(name: str, vec: np.ndarray) -> None:
        rows.append(vec)
        names.append(name)

    n_z = z0.size
    for key in ("R1_minus", "R2", "R2_plus"):
        e = np.zeros(n_z)
        e[blk[key].start + 1] = 1.0
        row(f"{key}_z >= 0", e)
        if mu is not None:
            for sign in (1.0, -1.0):
                f = np.zeros(n_z)
                f[blk[key].start + 1] = mu
                f[blk[key].start] = -sign
                row(f"{key} friction ({'+' if sign > 0 else '-'}x)", f)
    takeoff = np.zeros(n_z)
    takeoff[blk["qvel_plus"]] = sysm.j1[1]
    row("hind tip takeoff v_z >= 0", takeoff)
    if approach:
        app = np.zeros(n_z)
        app[blk["qvel_minus"]] = -sysm.j2[1]
        row("landing tip approach -v_z >= 0", app)
    g = np.array(rows)
    dofs = np.asarray(biped.actuated_dofs)
    return Family(
        z0=z0,
        basis=basis,
        g_p=g @ basis,
        g_0=g @ z0,
        names=tuple(names),
        system=sysm,
        rank=rank,
        vb=qvel_b[dofs],
        va=qvel_a[dofs],
        dofs=dofs,
    )


def _feasible_point(family: Family) -> np.ndarray:
    """The feasible p of least infinity norm (an LP), or a ModelError naming the constraints."""
    gp, gh = family.g_p, family.g_0
    dim = gp.shape[1]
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
            f" ({', '.join(family.names)}): {lp.message}"
        )
    return lp.x[:dim]


def search_radius(family: Family, p_feas: np.ndarray) -> float:
    """Half-width of the covered box in p, rad/s: beyond it W only grows (see module doc)."""
    scale = max(float(np.max(np.abs(family.vb))), float(np.max(np.abs(family.va))), 1.0)
    return max(_RADIUS_FACTOR * scale, 2.0 * float(np.max(np.abs(p_feas))))


@numba.njit(cache=True)
def _phi_compiled(u, c, phi, dphi):  # pragma: no cover - compiled
    """`_phi` element by element into ``phi``, ``dphi``: the same IEEE operations, same bits.

    `_phi`'s three ``np.where`` evaluate both branches over ~20 temporaries; here one pass.
    """
    for i in range(u.size):
        ui, ci = u[i], c[i]
        if ui * ci >= 0:
            phi[i] = abs(ui + ci) / 2.0
            dphi[i] = np.sign(ui + ci) / 2.0
        else:
            dd = ui - ci
            phi[i] = (ui * ui + ci * ci) / (2.0 * abs(dd))
            dphi[i] = np.sign(dd) * (ui * ui - 2.0 * ui * ci - ci * ci) / (2.0 * (dd * dd))


def _local(family: Family, p: np.ndarray, *, ftol: float = 1e-12) -> np.ndarray:
    """One local solve of the smooth epigraph form of W from ``p``.

    W = sum_i |I_i(p)| phi_i(p) has kinks where an impulse I_i vanishes (phi_i is C^1); with
    t_i >= +-I_i and phi_i >= 0 the problem min sum_i t_i phi_i(p) is C^1 with linear
    constraints and has the same minima, which SLSQP reaches in tens of iterations.
    """
    s_imp, o_imp, s_rate, o_rate, fixed = family.terms
    n, dim = s_imp.shape[0], p.size

    phi, dphi = np.empty(n), np.empty(n)

    def fun(x: np.ndarray) -> tuple[float, np.ndarray]:
        _phi_compiled(s_rate @ x[:dim] + o_rate, fixed, phi, dphi)
        return float(x[dim:] @ phi), np.concatenate(((x[dim:] * dphi) @ s_rate, phi))

    g_zero = np.zeros((family.g_p.shape[0], n))
    a = np.block([[-s_imp, np.eye(n)], [s_imp, np.eye(n)], [family.g_p, g_zero]])
    b = np.r_[-o_imp, o_imp, family.g_0]
    x0 = np.r_[p, np.abs(s_imp @ p + o_imp)]
    res = scipy.optimize.minimize(
        fun,
        x0,
        jac=True,
        method="SLSQP",
        constraints=[{"type": "ineq", "fun": lambda x: a @ x + b, "jac": lambda x: a}],
        options={"maxiter": 200, "ftol": ftol},
    )
    return res.x[:dim]


def _feasible(family: Family, p: np.ndarray) -> np.ndarray:
    return np.all(np.atleast_2d(p) @ family.g_p.T + family.g_0 >= -_FEAS_TOL, axis=1)


def _starts(
    family: Family, p_feas: np.ndarray, starts: int, samples: int, seed: int
) -> tuple[list[np.ndarray], float]:
    """p_feas and the ``starts - 1`` best points of a dense Sobol cover of the search box.

    Feasible points rank by W; when fewer than ``starts - 1`` are feasible (a thin polytope,
    e.g. with friction cones), the least-violating infeasible points fill the list.
    """
    radius = search_radius(family, p_feas)
    dim = family.basis.shape[1]
    cover = scipy.stats.qmc.Sobol(dim, scramble=True, seed=seed).random_base2(
        int(np.ceil(np.log2(max(samples, 2))))
    )
    pts = radius * (2.0 * cover - 1.0)
    violation = np.sum(np.maximum(-(pts @ family.g_p.T + family.g_0), 0.0), axis=1)
    score = np.where(violation <= _FEAS_TOL, family.work(pts), np.inf)
    order = np.lexsort((violation, score))
    return [p_feas] + list(pts[order[: max(starts - 1, 0)]]), radius


#: the blocks of z a known solution gives (`warm_point`), by the key of its event data
_WARM_BLOCKS = {
    "qvel_minus": "qvel_minus",
    "qvel_plus": "qvel_plus",
    "I_minus": "I_minus",
    "I_plus": "I_plus",
    "R1_minus": "ground_R1_minus",
    "R2": "ground_R2",
    "R2_plus": "ground_R2_plus",
}


def warm_point(family: Family, known: Mapping[str, Any]) -> np.ndarray | None:
    """The member p of ``family`` nearest (least squares in z) to a known solution's blocks.

    ``known`` is the ``data`` of an ``impulsive_reset`` event (`DoubleSupportSolution.
    event_data`), e.g. the reference's optimum at a nearby state; None when it has none of the
    blocks (`_WARM_BLOCKS`).
    """
    blk = family.system.blocks
    index = np.arange(family.z0.size)
    rows, values = [], []
    for block, key in _WARM_BLOCKS.items():
        if key in known:
            value = np.asarray(known[key], float).ravel()
            if value.size != index[blk[block]].size:
                continue
            rows.append(index[blk[block]])
            values.append(value)
    if not rows:
        return None
    r = np.concatenate(rows)
    p, *_ = np.linalg.lstsq(family.basis[r], np.concatenate(values) - family.z0[r], rcond=None)
    return p


@functools.cache
def _pools() -> threadpoolctl.ThreadpoolController:
    """The process's BLAS pools, found once (a scan of the loaded libraries costs ~3 ms)."""
    return threadpoolctl.ThreadpoolController()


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
    starts: int = 24,
    seed: int = 0,
    polish: int = _POLISH,
    samples: int = _SAMPLES,
    warm: Mapping[str, Any] | None = None,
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
        samples: size of the dense cover of the search box, rounded up to a power of 2.
        warm: a known solution at a nearby state (the ``data`` of an ``impulsive_reset``
            event, e.g. the reference's optimum when the replay solves its actual touchdown):
            the first local solve starts from its nearest member (`warm_point`) instead of the
            least-norm feasible point (the report says ``"warm": true``).

    Raises:
        ModelError: bad arguments, or no feasible impulsive control exists.
    """
    t0 = time.perf_counter()
    fam = double_support_family(
        biped, qpos, qvel_b, qvel_a, hind=hind, landing=landing, mu=mu, approach=approach
    )
    p_feas = _feasible_point(fam)
    start_points, radius = _starts(fam, p_feas, starts, samples, seed)
    p_warm = None if warm is None else warm_point(fam, warm)
    if p_warm is not None:  # the known solution's member replaces the least-norm start
        start_points[0] = p_warm
    results = []
    with _pools().limit(limits=1):  # tiny dense problems: BLAS threads only contend
        for p_start in start_points:
            p = _local(fam, p_start)
            if _feasible(fam, p)[0]:
                results.append((float(fam.work(p)), p))
        if not results:
            raise ModelError(
                "no local solve ended feasible; the impulsive double support has no solution"
            )
        start_values = np.array([w for w, _ in results])
        polished = []
        for w_val, p in sorted(results, key=lambda item: item[0])[:polish]:
            q = _local(fam, p, ftol=1e-15)
            if _feasible(fam, q)[0] and fam.work(q) < w_val:
                polished.append((float(fam.work(q)), q))
    results += polished
    results.sort(key=lambda item: item[0])
    best_w, best_p = results[0]
    within = start_values <= best_w * (1 + 1e-6) + 1e-9
    report = {
        "equations": int(fam.system.a.shape[0]),
        "unknowns": int(fam.system.a.shape[1]),
        "rank": fam.rank,
        "family_dimension": int(fam.basis.shape[1]),
        "samples": int(2 ** int(np.ceil(np.log2(max(samples, 2))))),
        "search_radius": radius,
        "best_p_norm_inf": float(np.max(np.abs(best_p))),
        "starts": len(start_points),
        "warm": p_warm is not None,
        "feasible_local_minima": len(results),
        "best_W": best_w,
        "median_W": float(np.median(start_values)),
        "worst_W": float(start_values.max()),
        "spread_W": float(start_values.max() - best_w),
        "starts_within_1e-6_of_best": int(np.sum(within)),
        "polish_gain": float(start_values.min() - best_w),
        "wall_time": time.perf_counter() - t0,
    }
    return _solution(fam, best_p, qpos, hind, landing, {"mu": mu, "approach": approach}, report)


def _solution(
    fam: Family, p: np.ndarray, qpos, hind: str, landing: str, options: dict, report: dict
) -> DoubleSupportSolution:
    blk, sysm = fam.system.blocks, fam.system
    z = fam.z(p)
    im, ip = z[blk["I_minus"]], z[blk["I_plus"]]
    v_minus, v_plus = z[blk["qvel_minus"]], z[blk["qvel_plus"]]
    dofs = fam.dofs
    terms = np.column_stack(
        [impulse_work(im, fam.vb, v_minus[dofs]), impulse_work(ip, v_plus[dofs], fam.va)]
    )
    slack = fam.g_p @ p + fam.g_0
    qvel_b = sysm.qvel_b
    return DoubleSupportSolution(
        qpos=np.asarray(qpos, float).copy(),
        qvel_b=qvel_b.copy(),
        qvel_minus=v_minus.copy(),
        qvel_plus=v_plus.copy(),
        qvel_a=sysm.qvel_a.copy(),
        I_minus=im.copy(),
        I_plus=ip.copy(),
        impulse_R1_minus=z[blk["R1_minus"]].copy(),
        impulse_R2=z[blk["R2"]].copy(),
        impulse_R2_plus=z[blk["R2_plus"]].copy(),
        W=float(terms.sum()),
        W_terms=terms,
        hind_takeoff_velocity=float(sysm.j1[1] @ v_plus),
        landing_velocity=float(sysm.j2[1] @ v_minus),
        residual=float(np.max(np.abs(sysm.a @ z - sysm.c))),
        margins={name: float(v) for name, v in zip(fam.names, slack, strict=True)},
        hind_tip=hind,
        landing_tip=landing,
        options=options,
        report=report,
    )


def cross_check(
    family: Family, *, radius: float, seed: int = 0, maxiter: int = 300
) -> tuple[float, np.ndarray]:
    """An independent global minimum: differential evolution over the box |p|_inf <= radius.

    The inequalities enter as a `scipy.optimize.LinearConstraint`; the result is refined by
    the same local solve. Returns ``(W, p)``. Slow (seconds): for tests and the bench.
    """
    dim = family.basis.shape[1]

    def batch(x: np.ndarray) -> np.ndarray:  # (dim, S) -> (S,)
        return family.work(np.asarray(x).T)

    de = scipy.optimize.differential_evolution(
        batch,
        [(-radius, radius)] * dim,
        constraints=scipy.optimize.LinearConstraint(family.g_p, -family.g_0, np.inf),
        seed=seed,
        maxiter=maxiter,
        popsize=30,
        tol=1e-12,
        polish=False,
        init="sobol",
        vectorized=True,
        updating="deferred",
    )
    with threadpoolctl.threadpool_limits(1):
        p = _local(family, de.x)
    if not _feasible(family, p)[0] or family.work(p) > family.work(de.x):
        p = de.x
    return float(family.work(p)), p
