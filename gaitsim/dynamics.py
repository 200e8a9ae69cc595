"""Rigid-body dynamics of a biped, thin and exact over MuJoCo, for a named contact set.

The equations of motion are those of the papers (Aoustin eq. 1, Kaddar eq. 1), written in
MuJoCo's generalised coordinates::

    M(q) qacc + h(q, qvel) = B ctrl + J_c(q)^T lambda,        J_c qacc + Jdot_c qvel = 0,

with ``h = qfrc_bias - qfrc_passive`` (Coriolis, centrifugal, gravity, minus joint springs), ``B``
the actuation matrix and ``J_c`` the Jacobian of the contact points of the contact set. A contact
set is a tuple of site names (``("left_tip",)``, ``("left_heel", "right_toe")``, a flat foot
``("left_heel", "left_toe")``). Each contact point carries a planar force ``lambda_i = (F_x, F_z)``
in the world frame, exerted by the ground on the foot: ``F_x`` tangential, ``F_z`` normal.

Every function takes a `mujoco.MjData` on which `mujoco.mj_forward` has run at the state of
interest (`state` builds one). Nothing here steps the simulation.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import mujoco
import numpy as np
import scipy.optimize

from gaitsim.errors import ModelError
from gaitsim.models import Biped

__all__ = [
    "ForwardDynamics",
    "ImpulseResult",
    "InverseDynamics",
    "bias_force",
    "contact_forces_matrix",
    "contact_jacobian",
    "contact_jacobian_dot_qvel",
    "contact_velocity",
    "forward_dynamics",
    "floor_friction",
    "impact_map",
    "impulsive_jump",
    "inverse_dynamics",
    "mass_matrix",
    "state",
]

_RANK_TOL = 1e-9  # relative singular-value threshold for ranks and pseudo-inverses
_FEAS_TOL = 1e-9  # N, slack allowed on friction-cone inequalities


def state(biped: Biped, qpos: np.ndarray, qvel: np.ndarray | None = None) -> mujoco.MjData:
    """Returns a fresh `mujoco.MjData` at ``(qpos, qvel)`` (nq,), (nv,) with `mj_forward` run."""
    qpos = np.asarray(qpos, dtype=float)
    if qpos.shape != (biped.nq,):
        raise ModelError(f"qpos must have shape ({biped.nq},) for {biped.name!r}, got {qpos.shape}")
    data = mujoco.MjData(biped.model)
    data.qpos[:] = qpos
    if qvel is not None:
        qvel = np.asarray(qvel, dtype=float)
        if qvel.shape != (biped.nv,):
            raise ModelError(
                f"qvel must have shape ({biped.nv},) for {biped.name!r}, got {qvel.shape}"
            )
        data.qvel[:] = qvel
    mujoco.mj_forward(biped.model, data)
    return data


def _check_contacts(biped: Biped, contacts: Sequence[str]) -> tuple[str, ...]:
    contacts = tuple(contacts)
    known = biped.all_contact_sites
    for site in contacts:
        if site not in known:
            raise ModelError(
                f"unknown contact site {site!r} for {biped.name!r}; available: {list(known)}"
            )
    if len(set(contacts)) != len(contacts):
        raise ModelError(f"contact set has repeated sites: {list(contacts)}")
    return contacts


def mass_matrix(biped: Biped, data: mujoco.MjData) -> np.ndarray:
    """Returns the joint-space inertia matrix M, (nv, nv), kg and kg*m^2."""
    out = np.zeros((biped.nv, biped.nv))
    mujoco.mj_fullM(biped.model, data, out)
    return out


def bias_force(biped: Biped, data: mujoco.MjData) -> np.ndarray:
    """Returns h = Coriolis + centrifugal + gravity - passive (springs), (nv,)."""
    return np.array(data.qfrc_bias) - np.array(data.qfrc_passive)


def contact_jacobian(biped: Biped, data: mujoco.MjData, contacts: Sequence[str]) -> np.ndarray:
    """Returns J_c, (2k, nv): rows (x, z) of each contact site's world position, in set order."""
    contacts = _check_contacts(biped, contacts)
    jac = np.zeros((2 * len(contacts), biped.nv))
    jacp = np.zeros((3, biped.nv))
    for i, site in enumerate(contacts):
        mujoco.mj_jacSite(biped.model, data, jacp, None, biped.model.site(site).id)
        jac[2 * i] = jacp[0]
        jac[2 * i + 1] = jacp[2]
    return jac


def contact_jacobian_dot_qvel(
    biped: Biped, data: mujoco.MjData, contacts: Sequence[str]
) -> np.ndarray:
    """Returns Jdot_c qvel, (2k,): the contact points' acceleration at zero qacc, m/s^2."""
    contacts = _check_contacts(biped, contacts)
    out = np.zeros(2 * len(contacts))
    jacp = np.zeros((3, biped.nv))
    m = biped.model
    for i, site in enumerate(contacts):
        sid = m.site(site).id
        mujoco.mj_jacDot(m, data, jacp, None, data.site_xpos[sid], m.site_bodyid[sid])
        out[2 * i] = jacp[0] @ data.qvel
        out[2 * i + 1] = jacp[2] @ data.qvel
    return out


def contact_velocity(biped: Biped, data: mujoco.MjData, contacts: Sequence[str]) -> np.ndarray:
    """Returns the contact points' world velocities (k, 2), (v_x, v_z) in m/s."""
    return (contact_jacobian(biped, data, contacts) @ data.qvel).reshape(-1, 2)


def floor_friction(biped: Biped) -> float:
    """Returns the model's floor friction coefficient mu (MuJoCo takes the max over a pair)."""
    m = biped.model
    floor = m.geom(biped.floor_geom).id
    feet = [m.geom(g).id for g in biped.all_contact_geoms]
    return float(max(m.geom_friction[floor, 0], *(m.geom_friction[g, 0] for g in feet)))


def contact_forces_matrix(lam: np.ndarray) -> np.ndarray:
    """Returns stacked contact forces (2k,) as (k, 2) rows of (F_x, F_z)."""
    return np.asarray(lam).reshape(-1, 2)


def _pinv_solve(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, int]:
    """Minimum-norm least-squares solution of a x = b and the numerical rank of a."""
    x, _, rank, _ = np.linalg.lstsq(a, b, rcond=_RANK_TOL)
    return x, int(rank)


def _rank(a: np.ndarray) -> int:
    if a.size == 0:
        return 0
    s = np.linalg.svd(a, compute_uv=False)
    return int(np.sum(s > _RANK_TOL * max(1.0, s[0])))


def _null_space(a: np.ndarray) -> np.ndarray:
    """Orthonormal basis (n, d) of the null space of a (m, n)."""
    if a.shape[0] == 0:
        return np.eye(a.shape[1])
    _, s, vt = np.linalg.svd(a)
    rank = int(np.sum(s > _RANK_TOL * max(1.0, s[0] if s.size else 1.0)))
    return vt[rank:].T


# --- forward dynamics -----------------------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class ForwardDynamics:
    """Constrained forward dynamics at one state.

    Attributes:
        qacc: accelerations with the contacts held, (nv,).
        forces: ground force on each contact point, (k, 2) rows (F_x, F_z), N. For a rank-deficient
            set (two points of one rigid foot) the statically indeterminate part is the
            minimum-norm split; the net force and moment are exact.
        contacts: the contact set.
        rank: rank of J_c (2k for independent points, 3 for a flat foot).
    """

    qacc: np.ndarray
    forces: np.ndarray
    contacts: tuple[str, ...]
    rank: int


def forward_dynamics(
    biped: Biped, data: mujoco.MjData, ctrl: np.ndarray, contacts: Sequence[str]
) -> ForwardDynamics:
    """Returns accelerations and contact forces for torques ``ctrl`` (nu,) with ``contacts`` held.

    Solves M qacc + h = B ctrl + J^T lambda, J qacc + Jdot qvel = 0 by the operational-space
    (Schur complement) route, with a pseudo-inverse where J is rank-deficient.
    """
    contacts = _check_contacts(biped, contacts)
    ctrl = np.asarray(ctrl, dtype=float)
    if ctrl.shape != (biped.nu,):
        raise ModelError(f"ctrl must have shape ({biped.nu},) for {biped.name!r}, got {ctrl.shape}")
    m = mass_matrix(biped, data)
    rhs = biped.actuation_matrix @ ctrl - bias_force(biped, data)
    if not contacts:
        return ForwardDynamics(np.linalg.solve(m, rhs), np.zeros((0, 2)), contacts, 0)
    jac = contact_jacobian(biped, data, contacts)
    minv_jt = np.linalg.solve(m, jac.T)
    minv_rhs = np.linalg.solve(m, rhs)
    lam, rank = _pinv_solve(
        jac @ minv_jt, -contact_jacobian_dot_qvel(biped, data, contacts) - jac @ minv_rhs
    )
    qacc = minv_rhs + minv_jt @ lam
    return ForwardDynamics(qacc, contact_forces_matrix(lam), contacts, rank)


# --- inverse dynamics -----------------------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class InverseDynamics:
    """Contact-consistent inverse dynamics at one state.

    Attributes:
        ctrl: actuator torques, (nu,), N*m.
        forces: ground force on each contact point, (k, 2) rows (F_x, F_z), N.
        qacc: the accelerations realised, (nv,). Equal to the request where the system is fully
            actuated; in the underactuated case the free coordinates follow from the dynamics.
        contacts: the contact set.
        status: ``"determined"`` (unique torques), ``"underactuated"`` (the free coordinates are
            not controlled), ``"optimal"`` (redundant: the unconstrained minimum of ctrl^T ctrl
            satisfies the friction cones), ``"clipped"`` (redundant: the minimum of ctrl^T ctrl on
            the friction-feasible set lies on its boundary), ``"infeasible"`` (redundant: no split
            satisfies the friction cones; the closest one, least worst violation, is returned).
        free_coordinates: paper coordinates left free in the underactuated case (e.g. ``("q1",)``,
            the stance angle), else empty.
        redundancy: dimension of the torque-affecting family of solutions (0 when determined).
        mu: friction coefficient used for the cones.
        constraint_residual: max |J qacc + Jdot qvel| of the realised qacc, m/s^2.
        friction_margin: min over points of mu F_z - |F_x|, N (inf without contacts).
    """

    ctrl: np.ndarray
    forces: np.ndarray
    qacc: np.ndarray
    contacts: tuple[str, ...]
    status: str
    free_coordinates: tuple[str, ...]
    redundancy: int
    mu: float
    constraint_residual: float
    friction_margin: float


def _friction_rows(k: int, mu: float) -> np.ndarray:
    """Rows C with C lambda <= 0 for the planar cones |F_x| <= mu F_z of k points, (3k, 2k)."""
    c = np.zeros((3 * k, 2 * k))
    for i in range(k):
        c[3 * i, 2 * i : 2 * i + 2] = [1.0, -mu]
        c[3 * i + 1, 2 * i : 2 * i + 2] = [-1.0, -mu]
        c[3 * i + 2, 2 * i + 1] = -1.0
    return c


def _friction_margin(forces: np.ndarray, mu: float) -> float:
    if forces.size == 0:
        return float("inf")
    return float(np.min(mu * forces[:, 1] - np.abs(forces[:, 0])))


def _free_coordinates(biped: Biped, contacts: tuple[str, ...], count: int) -> tuple[str, ...]:
    """Names the paper coordinates left free: the absolute angle of the contact link(s)."""
    m = biped.model
    names: list[str] = []
    for site in contacts:
        body = m.body(m.site_bodyid[m.site(site).id]).name
        side = biped.side_of(site)
        coords = biped.coordinates
        for name, target in zip(coords.names, coords.targets, strict=True):
            if target.format(stance=side, swing="right" if side == "left" else "left") == body:
                if name not in names:
                    names.append(name)
    return tuple(names[:count])


def inverse_dynamics(
    biped: Biped,
    data: mujoco.MjData,
    qacc: np.ndarray,
    contacts: Sequence[str],
    *,
    mu: float | None = None,
    task: tuple[np.ndarray, np.ndarray] | None = None,
) -> InverseDynamics:
    """Returns torques and contact forces that realise ``qacc`` (nv,) with ``contacts`` held.

    Three cases, told apart by ranks:

    * fully actuated and not redundant: the unique torques (``status="determined"``);
    * underactuated (point-foot single support): the actuated joints' accelerations of ``qacc``
      are tracked, the remaining coordinates follow from the dynamics and the contacts, and
      `InverseDynamics.free_coordinates` names them (``status="underactuated"``);
    * redundant (double support): Kaddar Appendix A generalised: minimise ctrl^T ctrl over the
      family of solutions subject to the friction cones |F_x| <= mu F_z (A.2), falling back to the
      split of least worst cone violation (``status`` ``optimal``/``clipped``/``infeasible``).

    Args:
        biped: the model.
        data: MjData forwarded at the state.
        qacc: requested accelerations, (nv,); they should satisfy J qacc + Jdot qvel = 0 unless
            the system is underactuated (the residual is reported).
        contacts: sites held on the ground.
        mu: friction coefficient of the cones; default the model's floor friction.
        task: in the underactuated case, ``(C, r)`` with C (nu, nv) replacing the actuated-joint
            rows: the solution satisfies ``C qacc = r`` instead of the actuated joints of
            ``qacc`` (e.g. virtual constraints that slave the joints to the stance angle).
    """
    contacts = _check_contacts(biped, contacts)
    qacc = np.asarray(qacc, dtype=float)
    if qacc.shape != (biped.nv,):
        raise ModelError(f"qacc must have shape ({biped.nv},) for {biped.name!r}, got {qacc.shape}")
    mu = floor_friction(biped) if mu is None else float(mu)
    if not np.isfinite(mu) or mu < 0:
        raise ModelError(f"mu must be a finite value >= 0, got {mu!r}")
    nv, nu, k = biped.nv, biped.nu, len(contacts)
    m = mass_matrix(biped, data)
    h = bias_force(biped, data)
    b = biped.actuation_matrix
    jac = contact_jacobian(biped, data, contacts) if k else np.zeros((0, nv))
    jdq = contact_jacobian_dot_qvel(biped, data, contacts) if k else np.zeros(0)
    g = np.hstack([b, jac.T])  # (nv, nu + 2k)
    free: tuple[str, ...] = ()
    if _rank(g) < nv:
        # Underactuated: unknowns (qacc, ctrl, lambda); equations: dynamics, contacts, and the
        # actuated joints' accelerations as requested.
        sel = np.zeros((nu, nv))
        sel[np.arange(nu), biped.actuated_dofs] = 1.0
        top = np.hstack([m, -b, -jac.T])
        mid = np.hstack([jac, np.zeros((2 * k, nu + 2 * k))])
        rows, target = (sel, qacc[biped.actuated_dofs]) if task is None else task
        bot = np.hstack([np.asarray(rows, float), np.zeros((nu, nu + 2 * k))])
        rhs = np.concatenate([-h, -jdq, np.asarray(target, float)])
        sol, _ = _pinv_solve(np.vstack([top, mid, bot]), rhs)
        qacc_out, ctrl, lam = sol[:nv], sol[nv : nv + nu], sol[nv + nu :]
        n_free = nv - _rank(np.vstack([jac, bot[:, :nv]]))
        free = _free_coordinates(biped, contacts, n_free)
        status, redundancy = "underactuated", 0
    else:
        qacc_out = qacc
        f = m @ qacc + h
        z0, _ = _pinv_solve(g, f)
        basis = _null_space(g)
        # directions that change the torques (internal forces of a flat foot do not)
        tau_basis = basis[:nu]
        redundancy = _rank(tau_basis) if basis.shape[1] else 0
        if redundancy == 0:
            ctrl, lam = z0[:nu], z0[nu:]
            status = "determined"
        else:
            ctrl, lam, status = _min_torque_split(z0, basis, nu, k, mu)
    forces = contact_forces_matrix(lam)
    residual = float(np.max(np.abs(jac @ qacc_out + jdq))) if k else 0.0
    return InverseDynamics(
        ctrl=np.asarray(ctrl),
        forces=forces,
        qacc=np.asarray(qacc_out),
        contacts=contacts,
        status=status,
        free_coordinates=free,
        redundancy=redundancy,
        mu=mu,
        constraint_residual=residual,
        friction_margin=_friction_margin(forces, mu),
    )


def _min_torque_split(
    z0: np.ndarray, basis: np.ndarray, nu: int, k: int, mu: float
) -> tuple[np.ndarray, np.ndarray, str]:
    """Minimises ctrl^T ctrl over z = z0 + basis s subject to the friction cones.

    A tiny weight on the contact forces makes the internal (torque-free) directions unique.
    Returns ``(ctrl, lambda, status)``.
    """
    cones = _friction_rows(k, mu) @ basis[nu:]  # cone rows in s: cones s <= -C lambda0
    bound = -_friction_rows(k, mu) @ z0[nu:]
    weight = np.ones(z0.size)
    weight[nu:] = 1e-8
    a = basis * np.sqrt(weight)[:, None]
    c = z0 * np.sqrt(weight)
    s_opt, *_ = np.linalg.lstsq(a, -c, rcond=None)
    if np.all(cones @ s_opt <= bound + _FEAS_TOL):
        z = z0 + basis @ s_opt
        return z[:nu], z[nu:], "optimal"
    # feasibility: minimise the worst violation t over (s, t): cones s - t <= bound
    d = basis.shape[1]
    lp = scipy.optimize.linprog(
        c=np.r_[np.zeros(d), 1.0],
        A_ub=np.hstack([cones, -np.ones((cones.shape[0], 1))]),
        b_ub=bound,
        bounds=[(None, None)] * d + [(-1.0, None)],  # t >= -1 N: feasibility is all we ask
        method="highs",
    )
    worst = float(lp.x[-1]) if lp.success else np.inf
    if worst > _FEAS_TOL:
        # no feasible split: keep the least-violating one closest to the optimum
        cons = [{"type": "ineq", "fun": lambda s: worst + 1e-12 - (cones @ s - bound).max()}]
        s0 = lp.x[:d] if lp.success else s_opt
        res = scipy.optimize.minimize(
            lambda s: np.sum((a @ s + c) ** 2), s0, constraints=cons, method="SLSQP"
        )
        s = res.x if res.success else s0
        z = z0 + basis @ s
        return z[:nu], z[nu:], "infeasible"
    # feasible: convex QP min |a s + c|^2 s.t. cones s <= bound
    if d == 1:
        lo, hi = -np.inf, np.inf
        col = cones[:, 0]
        for ci, bi in zip(col, bound, strict=True):
            if ci > 0:
                hi = min(hi, bi / ci)
            elif ci < 0:
                lo = max(lo, bi / ci)
        s = np.array([np.clip(s_opt[0], lo, hi)])
    else:
        cons = [{"type": "ineq", "fun": lambda s: bound - cones @ s, "jac": lambda s: -cones}]
        res = scipy.optimize.minimize(
            lambda s: np.sum((a @ s + c) ** 2),
            lp.x[:d],
            jac=lambda s: 2 * a.T @ (a @ s + c),
            constraints=cons,
            method="SLSQP",
            options={"ftol": 1e-14, "maxiter": 500},
        )
        s = res.x
    z = z0 + basis @ s
    return z[:nu], z[nu:], "clipped"


# --- impulsive events -----------------------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class ImpulseResult:
    """Velocity jump through an instantaneous event with a contact set held afterwards.

    Attributes:
        qvel_before: velocity before, (nv,).
        qvel_after: velocity after, (nv,); the held points' velocity is zero.
        impulses: ground impulse on each held point, (k, 2) rows (I_x, I_z), N*s.
        joint_impulses: actuator impulses applied, (nu,), N*m*s (zeros for a passive impact).
        contacts: the held contact set.
        rank: rank of the held set's Jacobian.
    """

    qvel_before: np.ndarray
    qvel_after: np.ndarray
    impulses: np.ndarray
    joint_impulses: np.ndarray
    contacts: tuple[str, ...]
    rank: int


def _impulsive(
    biped: Biped,
    data: mujoco.MjData,
    contacts: tuple[str, ...],
    qvel: np.ndarray,
    joint_impulses: np.ndarray,
) -> ImpulseResult:
    m = mass_matrix(biped, data)
    p = m @ qvel + biped.actuation_matrix @ joint_impulses
    if not contacts:
        return ImpulseResult(
            qvel, np.linalg.solve(m, p), np.zeros((0, 2)), joint_impulses, contacts, 0
        )
    jac = contact_jacobian(biped, data, contacts)
    minv_jt = np.linalg.solve(m, jac.T)
    minv_p = np.linalg.solve(m, p)
    imp, rank = _pinv_solve(jac @ minv_jt, -jac @ minv_p)
    return ImpulseResult(
        qvel, minv_p + minv_jt @ imp, contact_forces_matrix(imp), joint_impulses, contacts, rank
    )


def impact_map(
    biped: Biped, data: mujoco.MjData, landing: Sequence[str], *, qvel: np.ndarray | None = None
) -> ImpulseResult:
    """Returns the passive inelastic impact: post-impact velocity and ground impulses.

    Aoustin eqs (5)-(6), Kaddar eqs (3)-(5): M (qvel+ - qvel-) = J^T I, J qvel+ = 0, for the
    ``landing`` contact set (the points held after the impact); every other point is free (the
    leaving foot takes off). Uses the configuration of ``data``.

    Args:
        biped: the model.
        data: MjData at the impact configuration.
        landing: sites held after the impact (for a flat-foot landing, heel and toe).
        qvel: pre-impact velocity, (nv,); default ``data.qvel``.
    """
    landing = _check_contacts(biped, landing)
    qvel = np.array(data.qvel if qvel is None else qvel, dtype=float)
    return _impulsive(biped, data, landing, qvel, np.zeros(biped.nu))


def impulsive_jump(
    biped: Biped,
    data: mujoco.MjData,
    joint_impulses: np.ndarray,
    held: Sequence[str],
    *,
    qvel: np.ndarray | None = None,
) -> ImpulseResult:
    """Returns the velocity jump produced by joint impulses with a contact set held.

    Aoustin eqs (4) and (7): M (qvel_after - qvel_before) = B I + J^T I_R, J qvel_after = 0.

    Args:
        biped: the model.
        data: MjData at the configuration.
        joint_impulses: I, (nu,), N*m*s.
        held: sites held on the ground through the jump.
        qvel: velocity before, (nv,); default ``data.qvel``.
    """
    held = _check_contacts(biped, held)
    joint_impulses = np.asarray(joint_impulses, dtype=float)
    if joint_impulses.shape != (biped.nu,):
        raise ModelError(
            f"joint_impulses must have shape ({biped.nu},), got {joint_impulses.shape}"
        )
    qvel = np.array(data.qvel if qvel is None else qvel, dtype=float)
    return _impulsive(biped, data, held, qvel, joint_impulses)
