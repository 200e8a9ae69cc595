"""One evaluation of a kaddar9 cyclic step: motion, impact, torques, C_Gamma and constraints.

Kaddar, Aoustin & Chevallereau (2015) §2-3 and Appendix A. The optimisation variables (Table 2)
fix the boundary states of the two phases; `evaluate` builds the cubic motion (7) with the
closed chains (`gaitsim.gaits.kaddar_step`), the toe impact (3)-(5), the contact-consistent
torques (double support: the r2x split of A.5-A.7 clipped to the friction cones), the sthenic
criterion (11) and the constraint values (13)-(18), each scaled to order one, ``>= 0`` when
satisfied. Passive arms follow eq. (9) by RK4 from initial values that are optimisation
variables, with the cyclic conditions (10) as equality constraints.

Size: one evaluation of the optimiser's objective and constraints, in the order the paper
builds them; splitting it would scatter the shared per-phase arrays.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import mujoco
import numpy as np

from gaitsim import dynamics
from gaitsim.gaits import kaddar_step as ks
from gaitsim.models import Biped

__all__ = ["ARM_MODES", "Layout", "Evaluation", "StepProblem", "evaluate", "motion", "site_heights"]

ARM_MODES = ("active", "bound", "passive")
_LEGS = ("phi2", "a1", "a2", "a3")
_ARM_MARGIN = np.deg2rad(0.5)  # rad kept from the arm limit at the nodes


@dataclasses.dataclass(frozen=True)
class Layout:
    """Names of the optimisation variables (Table 2), in vector order."""

    names: tuple[str, ...]

    @classmethod
    def for_arms(cls, arms: str) -> Layout:
        """The layout for an arm mode: 27 (active), 19 (bound), 19 + 4 (passive)."""
        arm = ("a6", "a7") if arms == "active" else ()
        names = [f"{c}@Tds" for c in _LEGS + arm]
        names += [f"{c}d@Tds" for c in ("phi1",) + _LEGS + arm]
        names += [f"{c}@T" for c in _LEGS + arm]
        names += [f"{c}d@T" for c in _LEGS + arm]
        names += ["d", "Tds/T"]
        if arms == "passive":  # initial arm state of eq. (9), fixed by the cyclic conditions (10)
            names += ["a6@0", "a7@0", "a6d@0", "a7d@0"]
        return cls(tuple(names))

    def unpack(self, x: np.ndarray) -> dict[str, float]:
        """Variables by name from a vector."""
        return {n: float(v) for n, v in zip(self.names, x, strict=True)}

    def pack(self, values: dict[str, float]) -> np.ndarray:
        """A vector from variables by name (extra names are ignored)."""
        return np.array([values[n] for n in self.names], float)


@dataclasses.dataclass(frozen=True)
class StepProblem:
    """A cyclic-step problem: model variant, speed and the constraint options.

    Attributes:
        biped: the kaddar9 variant (``arms`` active, bound or passive; spring ``k``).
        speed: walking speed V, m/s (T = d / V).
        mu: friction coefficient of (13).
        n_ds, n_ss: Simpson intervals of the double and single support grids (even numbers of
            sub-intervals: each has a midpoint).
        arm_limit: |q6|, |q7| bound, rad (Fig. 4: 60 deg), or None.
        torque_limit: |Gamma_i| bound, N*m, or None (17).
        velocity_limit: |qdot_i| joint-rate bound, rad/s, or None (17).
        clearance_margin: swing heel and toe height kept at the single-support nodes, m (the
            fine-grid re-check then finds the motion between nodes above the floor).
        zmp_margin: distance kept between the ZMP and the heel and toe at the nodes, m.
        dense_clearance: swing clearance on a grid ten times denser than the nodes (cheap:
            kinematics only); False checks it at the nodes (`optimize`'s first stage).
        knee_min: minimum knee flexion of the closed legs (the rear leg in double support, both
            legs at the end of the step), rad: keeps the two-link closures regular and on the
            knee-forward branch (a modelling choice; the paper is silent).
        d_max: upper bound of the step length d, m (ours, not the paper's: 1.0 m keeps the
            search box bounded; a sweep lifts it to show whether an optimum depends on it).
        takeoff_margin: least vertical velocity of the rear foot just after the impact, m/s
            (the paper's take-off condition is 0; a margin is ours, opt-in: an optimum on the
            bound 0 has none for a simulated touchdown that differs from the reference's).
        landing_decel: the swing heel's approach envelope, m/s^2, or None: over the last
            tenth of the single support its speed stays below ``landing_decel * (T - t)``
            (the paper bounds only its height and asks it to arrive at rest; ours, opt-in: the
            fast optima bring it from 1–1.3 m/s to rest within their last 10 ms).
    """

    biped: Biped
    speed: float
    mu: float = 0.7
    n_ds: int = 6
    n_ss: int = 12
    arm_limit: float | None = np.deg2rad(60.0)
    torque_limit: float | None = None
    velocity_limit: float | None = None
    knee_min: float = 0.05
    clearance_margin: float = 0.002
    zmp_margin: float = 0.002
    dense_clearance: bool = True
    d_max: float = 1.0
    takeoff_margin: float = 0.0
    landing_decel: float | None = None

    @property
    def arms(self) -> str:
        """The arm mode of the model variant."""
        return str(self.biped.variant["arms"])

    @property
    def layout(self) -> Layout:
        """The variable layout of the arm mode."""
        return Layout.for_arms(self.arms)

    @property
    def has_arms(self) -> bool:
        """Whether the model has shoulder joints (active or passive)."""
        return self.arms != "bound"


@dataclasses.dataclass(frozen=True)
class PhaseSamples:
    """Samples of one phase: times from the step start, MuJoCo qpos/qvel/qacc (N, nv)."""

    t: np.ndarray
    qpos: np.ndarray
    qvel: np.ndarray
    qacc: np.ndarray
    chain: dict[str, np.ndarray]
    reach: np.ndarray


@dataclasses.dataclass(frozen=True)
class Evaluation:
    """Everything one variable vector gives.

    Attributes:
        cost: C_Gamma (11), N^2*m*s.
        ineq: inequality constraint values (>= 0 when satisfied), scaled.
        eq: equality constraint values (passive arms: (10)), scaled.
        groups: name -> slice of ``ineq`` (for reports).
        ds, ss: the phase samples; ``ss`` starts just after the impact.
        ctrl_ds, ctrl_ss: torques (N, nu); ``forces_ds`` (N, 4) r1x r1z r2x r2z;
            ``forces_ss`` (N, 3): heel x, heel z, toe z of foot 1.
        impact: the toe impact (`gaitsim.dynamics.ImpulseResult`).
        d, T, T_ds: step length and durations.
    """

    cost: float
    ineq: np.ndarray
    eq: np.ndarray
    groups: dict[str, slice]
    ds: PhaseSamples
    ss: PhaseSamples
    ctrl_ds: np.ndarray
    ctrl_ss: np.ndarray
    forces_ds: np.ndarray
    forces_ss: np.ndarray
    impact: dynamics.ImpulseResult
    d: float
    T: float
    T_ds: float

    def worst(self) -> dict[str, float]:
        """Worst (smallest) scaled margin of each constraint group."""
        return {g: float(np.min(self.ineq[s])) for g, s in self.groups.items() if s.stop > s.start}


class _Terms:
    """M, bias - passive and contact Jacobians from MuJoCo at many states (no collision)."""

    def __init__(self, biped: Biped):
        self.biped = biped
        self.m = biped.model
        self.d = mujoco.MjData(self.m)
        self.sites = {s: self.m.site(s).id for s in biped.all_contact_sites}
        self._jac = np.zeros((3, self.m.nv))

    def at(self, qpos: np.ndarray, qvel: np.ndarray, sites: Sequence[str]):
        m, d = self.m, self.d
        n, nv = len(qpos), m.nv
        mm = np.zeros((n, nv, nv))
        h = np.zeros((n, nv))
        jac = np.zeros((n, 2 * len(sites), nv))
        for i in range(n):
            d.qpos[:] = qpos[i]
            d.qvel[:] = qvel[i]
            mujoco.mj_kinematics(m, d)
            mujoco.mj_comPos(m, d)
            mujoco.mj_crb(m, d)
            mujoco.mj_fullM(m, d, mm[i])
            mujoco.mj_comVel(m, d)
            mujoco.mj_passive(m, d)
            mujoco.mj_rne(m, d, 0, h[i])
            h[i] -= d.qfrc_passive
            for j, s in enumerate(sites):
                mujoco.mj_jacSite(m, d, self._jac, None, self.sites[s])
                jac[i, 2 * j] = self._jac[0]
                jac[i, 2 * j + 1] = self._jac[2]
        return mm, h, jac


_TERMS: dict[int, _Terms] = {}


def _terms(biped: Biped) -> _Terms:
    key = id(biped.model)
    if key not in _TERMS:
        _TERMS.clear()
        _TERMS[key] = _Terms(biped)
    return _TERMS[key]


def _simpson(y: np.ndarray, duration: float) -> float:
    n = (len(y) - 1) // 2
    h = duration / (2 * n)
    return float(h / 3 * (y[0] + y[-1] + 4 * y[1:-1:2].sum() + 2 * y[2:-1:2].sum()))


def _assemble(geo, chain, rates, accs, hip, arms: bool) -> tuple[np.ndarray, ...]:
    qpos = ks.to_qpos(geo, chain, hip[0], arms=arms)
    qpos[:, 1] -= geo.hip_height0
    qvel = ks.to_qpos(geo, rates, hip[1], arms=arms)
    qacc = ks.to_qpos(geo, accs, hip[2], arms=arms)
    return qpos, qvel, qacc


@dataclasses.dataclass(frozen=True)
class _Boundary:
    q: dict[str, float]
    v: dict[str, float]


def _end_state(geo: ks.Geometry, v: dict[str, float], arms: bool) -> tuple[_Boundary, float]:
    """State at T from the variables: foot 1 flat, foot 2's heel landed with zero velocity."""
    d = v["d"]
    one = np.ones(1)
    q = {c: v[f"{c}@T"] * one for c in _LEGS}
    qd = {c: v[f"{c}d@T"] * one for c in _LEGS}
    q["phi1"], qd["phi1"] = 0 * one, 0 * one
    zero = {k: 0 * one for k in q}
    hip = ks.hip_motion(geo, -geo.l_p, q, qd, zero)
    ankle = ks.ankle_from_point(geo, d - geo.l_p, (q["phi2"], qd["phi2"], 0 * one), geo.heel)
    cl = ks.leg_closure(geo, hip, ankle)
    q["a4"], q["a5"], qd["a4"], qd["a5"] = cl.a4, cl.a5, cl.a4d, cl.a5d
    if arms:
        for c in ("a6", "a7"):
            q[c], qd[c] = v[f"{c}@T"] * one, v[f"{c}d@T"] * one
    return _Boundary(
        {k: float(a[0]) for k, a in q.items()}, {k: float(a[0]) for k, a in qd.items()}
    ), float(cl.reach[0])


_RELABEL = {"phi1": "phi2", "phi2": "phi1", "a1": "a5", "a2": "a4", "a3": "a3", "a4": "a2",
            "a5": "a1", "a6": "a7", "a7": "a6"}  # fmt: skip


def _relabel(b: _Boundary) -> _Boundary:
    """The state at t = 0 of a step from the state at T of the previous one (legs swapped)."""
    return _Boundary({k: b.q[_RELABEL[k]] for k in b.q}, {k: b.v[_RELABEL[k]] for k in b.v})


def _ds_locomotion(
    geo, start: _Boundary, v: dict[str, float], t: np.ndarray, T_ds: float, d: float
):
    """Double-support cubics of the independent legs and the closed rear leg, at times t."""
    names = ("phi1",) + _LEGS
    end = _Boundary(
        {"phi1": 0.0, **{c: v[f"{c}@Tds"] for c in _LEGS}}, {c: v[f"{c}d@Tds"] for c in names}
    )
    chain, rates, accs = _cubics(names, start, end, t, T_ds)
    hip = ks.hip_motion(geo, -geo.l_p, chain, rates, accs)
    ankle = ks.ankle_from_point(
        geo, geo.l_d - d, (chain["phi2"], rates["phi2"], accs["phi2"]), geo.toe
    )
    cl = ks.leg_closure(geo, hip, ankle)
    chain["a4"], chain["a5"] = cl.a4, cl.a5
    rates["a4"], rates["a5"] = cl.a4d, cl.a5d
    accs["a4"], accs["a5"] = cl.a4dd, cl.a5dd
    return chain, rates, accs, hip, cl.reach


def _ss_locomotion(geo, start: _Boundary, end: _Boundary, t: np.ndarray, T_ss: float):
    """Single-support cubics of every joint with foot 1 flat, at times t from T_ds."""
    names = ("phi2",) + tuple(f"a{i}" for i in range(1, 6))
    chain, rates, accs = _cubics(names, start, end, t, T_ss)
    zero = np.zeros(len(t))
    chain["phi1"], rates["phi1"], accs["phi1"] = zero, zero, zero
    hip = ks.hip_motion(geo, -geo.l_p, chain, rates, accs)
    return chain, rates, accs, hip


def _cubics(names, start: _Boundary, end: _Boundary, t: np.ndarray, duration: float):
    """Cubics (7) of the named coordinates between two boundary states: three dicts by name."""
    p0, v0 = (np.array([b[c] for c in names]) for b in (start.q, start.v))
    p1, v1 = (np.array([b[c] for c in names]) for b in (end.q, end.v))
    q, qd, qdd = ks.hermite(t, duration, p0, v0, p1, v1)
    return tuple({c: x[:, i] for i, c in enumerate(names)} for x in (q, qd, qdd))


def _passive_arms(
    terms: _Terms,
    fine: tuple[np.ndarray, np.ndarray, np.ndarray],
    h: float,
    arm0: np.ndarray,
    armd0: np.ndarray,
) -> None:
    """Integrates eq. (9) by RK4 along a phase, filling the arm columns of ``fine`` in place.

    ``fine`` holds qpos/qvel/qacc at 2m + 1 times spaced h/2: the locomotor columns drive the
    arms, and RK4 steps of h use the even samples as ends and the odd ones as midpoints. The
    arm accelerations at the even samples are recomputed at the integrated arm state.
    """
    qpos, qvel, qacc = fine
    u = np.array([9, 10])
    ell = np.arange(9)

    def arm_acc(i: int, qa: np.ndarray, va: np.ndarray) -> np.ndarray:
        qp, qv = qpos[i].copy(), qvel[i].copy()
        qp[u], qv[u] = qa, va
        mm, bias, _ = terms.at(qp[None], qv[None], ())
        mm, bias = mm[0], bias[0]
        return np.linalg.solve(mm[np.ix_(u, u)], -mm[np.ix_(u, ell)] @ qacc[i, ell] - bias[u])

    qa, va = np.array(arm0, float), np.array(armd0, float)
    last = len(qpos) - 1
    for i0 in range(0, last, 2):
        im, i1 = i0 + 1, i0 + 2
        qpos[i0, u], qvel[i0, u] = qa, va
        k1q, k1v = va, arm_acc(i0, qa, va)
        qacc[i0, u] = k1v
        k2q, k2v = va + 0.5 * h * k1v, arm_acc(im, qa + 0.5 * h * k1q, va + 0.5 * h * k1v)
        k3q, k3v = va + 0.5 * h * k2v, arm_acc(im, qa + 0.5 * h * k2q, va + 0.5 * h * k2v)
        k4q, k4v = va + h * k3v, arm_acc(i1, qa + h * k3q, va + h * k3v)
        qa = qa + h / 6 * (k1q + 2 * k2q + 2 * k3q + k4q)
        va = va + h / 6 * (k1v + 2 * k2v + 2 * k3v + k4v)
    qpos[last, u], qvel[last, u] = qa, va
    qacc[last, u] = arm_acc(last, qa, va)


# --- torques ----------------------------------------------------------------------------------
def _rows(problem: StepProblem) -> np.ndarray:
    """Equations kept in the torque solve: every dof but the passive shoulders."""
    nv = problem.biped.nv
    return np.arange(9) if problem.arms == "passive" else np.arange(nv)


def _ds_torques(problem: StepProblem, mm, h, jac, qacc):
    """Double support: Gamma = F1 + F2 r2x (A.5), r2x from (A.7) clipped to the cones (A.2).

    ``jac`` rows: front heel x, z, rear toe x, z. Returns ctrl (N, nu), forces (N, 4) as
    r1x, r1z, r2x, r2z, and the cone margins (N, 4) (mu r_z -+ r_x of each point).
    """
    b = problem.biped.actuation_matrix
    rows = _rows(problem)
    nu = b.shape[1]
    f = (np.einsum("nij,nj->ni", mm, qacc) + h)[:, rows]
    jt = np.transpose(jac, (0, 2, 1))[:, rows]  # (N, nr, 4)
    g = np.concatenate([np.broadcast_to(b[rows], (len(f), len(rows), nu)), jt[:, :, [0, 1, 3]]], 2)
    rhs = np.stack([f, jt[:, :, 2]], axis=-1)
    sol = np.linalg.solve(g, rhs)  # unknowns = p - q r2x
    p, q = sol[..., 0], sol[..., 1]
    f1, f2 = p[:, :nu], -q[:, :nu]
    r_opt = -np.einsum("ni,ni->n", f1, f2) / np.einsum("ni,ni->n", f2, f2)  # (A.7)
    mu = problem.mu
    # forces as a + c r2x: r1x, r1z, r2z from the solve, r2x itself
    a = np.stack([p[:, nu], p[:, nu + 1], np.zeros(len(p)), p[:, nu + 2]], 1)
    c = np.stack([-q[:, nu], -q[:, nu + 1], np.ones(len(p)), -q[:, nu + 2]], 1)
    # cones: mu z - x >= 0, mu z + x >= 0 for points 1 (cols 0, 1) and 2 (cols 2, 3)
    ca = np.stack([mu * a[:, 1] - a[:, 0], mu * a[:, 1] + a[:, 0],
                   mu * a[:, 3] - a[:, 2], mu * a[:, 3] + a[:, 2]], 1)  # fmt: skip
    cc = np.stack([mu * c[:, 1] - c[:, 0], mu * c[:, 1] + c[:, 0],
                   mu * c[:, 3] - c[:, 2], mu * c[:, 3] + c[:, 2]], 1)  # fmt: skip
    with np.errstate(divide="ignore", invalid="ignore"):
        bound = -ca / cc
    lo = np.where(cc > 0, bound, -np.inf).max(1)
    hi = np.where(cc < 0, bound, np.inf).min(1)
    r2x = np.clip(r_opt, lo, hi)
    bad = lo > hi
    if np.any(bad):  # no feasible split: the value of least worst violation (A.2 fallback)
        for i in np.flatnonzero(bad):
            cand = [r_opt[i]]
            for j in range(4):
                for k in range(j + 1, 4):
                    if cc[i, j] != cc[i, k]:
                        cand.append((ca[i, k] - ca[i, j]) / (cc[i, j] - cc[i, k]))
            cand = np.array(cand)
            worst = np.min(ca[i][None] + cc[i][None] * cand[:, None], axis=1)
            r2x[i] = cand[np.argmax(worst)]
    ctrl = f1 + f2 * r2x[:, None]
    forces = a + c * r2x[:, None]
    margins = ca + cc * r2x[:, None]
    return ctrl, forces, margins


def _ss_torques(problem: StepProblem, mm, h, jac, qacc):
    """Flat-foot single support: unique torques and foot-1 reactions (heel x, z, toe z)."""
    b = problem.biped.actuation_matrix
    rows = _rows(problem)
    nu = b.shape[1]
    f = (np.einsum("nij,nj->ni", mm, qacc) + h)[:, rows]
    jt = np.transpose(jac, (0, 2, 1))[:, rows][:, :, [0, 1, 3]]
    g = np.concatenate([np.broadcast_to(b[rows], (len(f), len(rows), nu)), jt], 2)
    sol = np.linalg.solve(g, f[..., None])[..., 0]
    return sol[:, :nu], sol[:, nu:]


# --- the evaluation ---------------------------------------------------------------------------
def _with_arms(problem, terms, legs, t, ends, arm0):
    """MuJoCo samples of a phase from its leg motion and the arms of the mode.

    Active arms: cubics between ``ends`` (two `_Boundary`); bound: none; passive: eq. (9)
    integrated from ``arm0`` = (angles, rates) on ``t`` (2 m + 1 times holding the RK4
    midpoints), returning every other sample.
    """
    geo = ks.Geometry.kaddar9()
    chain, rates, accs, hip = legs
    if problem.has_arms:
        if arm0 is not None:
            for c in ("a6", "a7"):
                chain[c], rates[c], accs[c] = (np.zeros(len(t)) for _ in range(3))
        else:
            for out, arm in zip(
                (chain, rates, accs), _cubics(("a6", "a7"), *ends, t, t[-1]), strict=True
            ):
                out.update(arm)
    qpos, qvel, qacc = _assemble(geo, chain, rates, accs, hip, problem.has_arms)
    if arm0 is None:
        return qpos, qvel, qacc
    _passive_arms(terms, (qpos, qvel, qacc), 2 * (t[1] - t[0]), arm0[0], arm0[1])
    return qpos[::2], qvel[::2], qacc[::2]


def motion(
    problem: StepProblem, x: np.ndarray, *, refine: int = 1
) -> tuple[PhaseSamples, PhaseSamples, dynamics.ImpulseResult, dict]:
    """The step's samples (double support, single support after the impact) and the impact.

    Args:
        problem: the step problem.
        x: optimisation variables (`Layout`).
        refine: grid refinement factor (the fine-grid re-check uses 10).

    Returns:
        ``(ds, ss, impact, info)``; ``info`` holds d, T, T_ds, the boundary states and the
        closure margin at T.
    """
    geo = ks.Geometry.kaddar9()
    biped = problem.biped
    arms = problem.has_arms
    v = problem.layout.unpack(x)
    d = v["d"]
    T = d / problem.speed
    T_ds = v["Tds/T"] * T
    T_ss = T - T_ds
    end, reach_T = _end_state(geo, v, problem.arms == "active")
    if problem.arms == "passive":
        end.q.update({"a6": 0.0, "a7": 0.0})
        end.v.update({"a6": 0.0, "a7": 0.0})
    start = _relabel(end)
    terms = _terms(biped)
    n_ds, n_ss = problem.n_ds * refine, problem.n_ss * refine
    passive = problem.arms == "passive"
    sub = 2 if passive else 1  # passive arms: RK4 midpoints between samples
    t_ds = np.linspace(0.0, T_ds, sub * 2 * n_ds + 1)
    chain, rates, accs, hip, reach = _ds_locomotion(geo, start, v, t_ds, T_ds, d)
    arm0 = (
        (np.array([v["a6@0"], v["a7@0"]]), np.array([v["a6d@0"], v["a7d@0"]])) if passive else None
    )
    qpos, qvel, qacc = _with_arms(
        problem,
        terms,
        (chain, rates, accs, hip),
        t_ds,
        (start, _ds_end_arms(v) if problem.arms == "active" else None),
        arm0,
    )
    if passive:
        t_ds, reach = t_ds[::2], reach[::2]
    ds_chain = ks.from_qpos(qpos, arms=arms)
    ds = PhaseSamples(t_ds, qpos, qvel, qacc, ds_chain, reach)
    # toe impact (3)-(5): foot 1 lands flat, foot 2 leaves
    data = terms.d
    data.qpos[:] = qpos[-1]
    data.qvel[:] = qvel[-1]
    mujoco.mj_forward(biped.model, data)
    impact = dynamics.impact_map(biped, data, ("left_heel", "left_toe"))
    after = ks.from_qpos(impact.qvel_after, arms=arms)
    s0 = _Boundary({k: float(a[-1]) for k, a in ds_chain.items()},
                   {k: float(a[0]) for k, a in after.items()})  # fmt: skip
    t_ss = np.linspace(0.0, T_ss, sub * 2 * n_ss + 1)
    chain, rates, accs, hip = _ss_locomotion(geo, s0, end, t_ss, T_ss)
    arm0 = (ds.qpos[-1, [9, 10]], impact.qvel_after[[9, 10]]) if passive else None
    qpos, qvel, qacc = _with_arms(problem, terms, (chain, rates, accs, hip), t_ss, (s0, end), arm0)
    if passive:
        t_ss = t_ss[::2]
    ss = PhaseSamples(t_ss + T_ds, qpos, qvel, qacc, ks.from_qpos(qpos, arms=arms),
                      np.ones(len(t_ss)))  # fmt: skip
    info = {"d": d, "T": T, "T_ds": T_ds, "reach_T": reach_T, "start": start, "end": end,
            "ss_start": s0, "n_ss": n_ss}  # fmt: skip
    return ds, ss, impact, info


def _dense_swing(info: dict, t: np.ndarray) -> tuple:
    """The swing ankle's and foot angle's (pos, vel, acc) at single-support times ``t``."""
    geo = ks.Geometry.kaddar9()
    T_ss = info["T"] - info["T_ds"]
    chain, rates, accs, hip = _ss_locomotion(geo, info["ss_start"], info["end"], t, T_ss)
    ankle = ks.swing_ankle(geo, hip, *((chain[c], rates[c], accs[c]) for c in ("a4", "a5")))
    return ankle, (chain["phi2"], rates["phi2"], accs["phi2"])


def _dense_swing_heights(info: dict) -> np.ndarray:
    """Swing heel and toe heights (M, 2) on a grid ten times denser than the nodes (cheap)."""
    geo = ks.Geometry.kaddar9()
    t = np.linspace(0.0, info["T"] - info["T_ds"], 20 * info["n_ss"] + 1)
    ankle, phi2 = _dense_swing(info, t)
    return np.column_stack(
        [ks.point_motion(ankle, phi2, point)[0][:, 1] for point in (geo.heel, geo.toe)]
    )


def _landing_envelope(problem: StepProblem, info: dict) -> np.ndarray:
    """``landing_decel``'s rows: (a_max (T - t))^2 - |v_heel|^2 over the last tenth, / 0.01."""
    T_ss = info["T"] - info["T_ds"]
    s = np.linspace(0.0, 1.0, 20 * problem.n_ss + 1)
    ankle, phi2 = _dense_swing(info, T_ss * s)
    tail = landing_rows(s.size)
    vel = ks.point_motion(ankle, phi2, ks.Geometry.kaddar9().heel)[1][tail]
    reach = problem.landing_decel * T_ss * (1.0 - s[tail])
    return (reach**2 - (vel**2).sum(1)) / 0.01


def landing_rows(n: int) -> slice:
    """The samples of a dense grid of ``n`` that ``landing_decel`` bounds: its last tenth.

    The touchdown itself is left out: the heel is at rest there, a row 0 <= 0 with a zero
    gradient.
    """
    return slice(int(0.9 * n), n - 1)


def _ds_end_arms(v: dict[str, float]) -> _Boundary:
    return _Boundary(
        {"a6": v["a6@Tds"], "a7": v["a7@Tds"]}, {"a6": v["a6d@Tds"], "a7": v["a7d@Tds"]}
    )


def evaluate(problem: StepProblem, x: np.ndarray, *, refine: int = 1) -> Evaluation:
    """Evaluates C_Gamma (11) and the constraints (13)-(18), (10) at the variables ``x``.

    Raises:
        gaitsim.gaits.kaddar_step.KinematicError: a closure is out of reach.
    """
    biped = problem.biped
    ds, ss, impact, info = motion(problem, x, refine=refine)
    d, T, T_ds = info["d"], info["T"], info["T_ds"]
    terms = _terms(biped)
    mm, h, jac = terms.at(ds.qpos, ds.qvel, ("left_heel", "right_toe"))
    ctrl_ds, forces_ds, cones_ds = _ds_torques(problem, mm, h, jac, ds.qacc)
    mm, h, jac = terms.at(ss.qpos, ss.qvel, ("left_heel", "left_toe"))
    ctrl_ss, forces_ss = _ss_torques(problem, mm, h, jac, ss.qacc)
    cost = (_simpson(np.sum(ctrl_ds**2, 1), T_ds) + _simpson(np.sum(ctrl_ss**2, 1), T - T_ds)) / d
    weight = biped.total_mass * 9.81
    mu = problem.mu
    groups: dict[str, np.ndarray] = {}
    groups["ds_friction"] = cones_ds.ravel() / weight
    fx, fz = forces_ss[:, 0], forces_ss[:, 1] + forces_ss[:, 2]
    groups["ss_friction"] = np.r_[mu * fz - fx, mu * fz + fx] / weight
    # (14): the CoP (the ZMP on flat ground) of foot 1 in [-l_p, l_d], kept zmp_margin inside
    # at the nodes so that the motion between them stays inside too (fine-grid re-check)
    geo = ks.Geometry.kaddar9()
    fz_safe = np.maximum(fz, 1e-9 * weight)
    zmp = (-geo.l_p * forces_ss[:, 1] + geo.l_d * forces_ss[:, 2]) / fz_safe
    dz = problem.zmp_margin
    groups["ss_zmp"] = np.r_[zmp + geo.l_p - dz, geo.l_d - dz - zmp] / 0.01
    imp = impact.impulses  # heel, toe of foot 1: (I_x, I_z)
    ix, iz = imp[:, 0].sum(), imp[:, 1].sum()
    groups["impact_friction"] = np.array([mu * iz - ix, mu * iz + ix]) / (weight * 0.01)
    groups["impact_zmp"] = imp[:, 1] / (weight * 0.01)
    data = terms.d
    data.qpos[:] = ds.qpos[-1]
    data.qvel[:] = impact.qvel_after
    mujoco.mj_kinematics(biped.model, data)
    mujoco.mj_comPos(biped.model, data)
    vz = dynamics.contact_velocity(biped, data, ("right_heel", "right_toe"))[:, 1]
    groups["takeoff"] = (vz - problem.takeoff_margin) / 0.1
    # feet above the floor: double support front toe and rear heel (interior nodes), and the
    # rear heel at the end of the double support too (the front toe lands there; the rear heel
    # must not: unchecked, optima at 0.4-0.5 m/s put it 30 um under the floor at take-off)
    heights_ds = site_heights(biped, ds.qpos, ("left_toe", "right_heel"))
    groups["ds_clearance"] = np.r_[heights_ds[1:-1].ravel(), heights_ds[-1, 1]] / 0.01
    # swing heel and toe on the dense grid (interior samples; the heel lands at T), with a
    # small margin except over the first tenth of the phase (the foot has just taken off) and,
    # for the heel, the last tenth (it comes down to land)
    if problem.dense_clearance:
        heights_ss = _dense_swing_heights(info)
    else:
        heights_ss = site_heights(biped, ss.qpos, ("right_heel", "right_toe"))
    margin = np.full(heights_ss.shape, problem.clearance_margin)
    margin[: int(0.1 * len(margin))] = 0.0  # the rear foot has just left the floor
    margin[int(0.9 * len(margin)) :, 0] = 0.0
    groups["ss_clearance"] = (heights_ss - margin)[1:-1].ravel() / 0.01
    groups["toe_at_T"] = np.array([heights_ss[-1, 1]]) / 0.01
    # the heel lands from above: upward acceleration at T (zero height and velocity there)
    data.qpos[:], data.qvel[:] = ss.qpos[-1], ss.qvel[-1]
    mujoco.mj_kinematics(biped.model, data)
    mujoco.mj_comPos(biped.model, data)
    acc_heel = dynamics.contact_jacobian(biped, data, ("right_heel",))[1] @ ss.qacc[-1]
    acc_heel += dynamics.contact_jacobian_dot_qvel(biped, data, ("right_heel",))[1]
    groups["heel_landing"] = np.array([acc_heel]) / 10.0
    if problem.landing_decel is not None:  # the heel's approach, opt-in (`StepProblem`)
        groups["landing_decel"] = _landing_envelope(problem, info)
    # knee flexion >= knee_min on the closed legs: reach = 1 - cos(flexion / 2)
    reach_min = 1.0 - np.cos(problem.knee_min / 2)
    groups["reach"] = (np.r_[ds.reach, info["reach_T"]] - reach_min) / 0.01
    end = info["end"]  # the stance leg at T closes the rear leg of the next double support
    groups["knee"] = np.array([end.q["a1"] - end.q["a2"] - problem.knee_min]) / 0.1
    if problem.arm_limit is not None and problem.has_arms:
        arm = np.r_[ds.qpos[:, 9:11].ravel(), ss.qpos[:, 9:11].ravel()]
        groups["arm_limit"] = (problem.arm_limit - _ARM_MARGIN - np.abs(arm)) / 0.1
    ctrl_all = np.r_[ctrl_ds, ctrl_ss]
    if problem.torque_limit is not None:
        groups["torque_limit"] = (problem.torque_limit - np.abs(ctrl_all).ravel()) / 10.0
    if problem.velocity_limit is not None:
        rate = np.r_[ds.qvel[:, 3:], ss.qvel[:, 3:]]
        groups["velocity_limit"] = (problem.velocity_limit - np.abs(rate).ravel()) / 1.0
    eq = np.zeros(0)
    if problem.arms == "passive":  # (10): x_u(0) = P x_u(T), xdot_u(0) = P xdot_u(T)
        v = problem.layout.unpack(x)
        a_T, ad_T = ss.qpos[-1, [9, 10]], ss.qvel[-1, [9, 10]]
        eq = np.array([v["a6@0"] - a_T[1], v["a7@0"] - a_T[0],
                       (v["a6d@0"] - ad_T[1]) / 5, (v["a7d@0"] - ad_T[0]) / 5])  # fmt: skip
    slices, parts, at = {}, [], 0
    for name, vals in groups.items():
        slices[name] = slice(at, at + len(vals))
        parts.append(vals)
        at += len(vals)
    return Evaluation(
        cost=float(cost),
        ineq=np.concatenate(parts),
        eq=eq,
        groups=slices,
        ds=ds,
        ss=ss,
        ctrl_ds=ctrl_ds,
        ctrl_ss=ctrl_ss,
        forces_ds=forces_ds,
        forces_ss=forces_ss,
        impact=impact,
        d=d,
        T=T,
        T_ds=T_ds,
    )


def site_heights(biped: Biped, qpos: np.ndarray, sites: Sequence[str]) -> np.ndarray:
    """Heights of the named sites, (N, len(sites)) m, by MuJoCo forward kinematics of ``qpos``."""
    terms = _terms(biped)
    m, d = terms.m, terms.d
    out = np.zeros((len(qpos), len(sites)))
    ids = [terms.sites[s] for s in sites]
    for i, q in enumerate(qpos):
        d.qpos[:] = q
        mujoco.mj_kinematics(m, d)
        out[i] = d.site_xpos[ids, 2]
    return out
