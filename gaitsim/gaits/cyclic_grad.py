"""Exact gradients of the kaddar9 cyclic step: a differentiated twin of `cyclic_eval.evaluate`.

`cyclic_eval.evaluate` builds one step with MuJoCo calls sample by sample; an optimiser needs
the derivatives of its criterion and of every constraint. This module computes the same
quantities from a planar rigid-body model read off the compiled `mujoco.MjModel` (body
offsets, centres of mass, masses, the inertia about y, joint springs, sites), in numpy, and
differentiates them in forward mode (`gaitsim.gaits.dual`): exact to rounding, one vectorised
pass for the value and all the columns (no compiler: JAX was measured first, and its one-time
XLA compilation of this evaluation took over a minute on the 2-core machine). The motion
(cubics (7), closed chains, impact (3)-(5), passive arms by RK4, eq. (9)) is that of
`cyclic_eval.motion`, line for line; the tests check that both give the same cost and
constraints, and the derivatives against central differences.

Exact for the rigid impact's rank-deficient set (heel and toe of a flat foot): the x rows of
the two points coincide, so the solve keeps heel x, heel z and toe z, and splits the x impulse
equally (the minimum-norm solution that `gaitsim.dynamics.impact_map` returns).

Size: one traced evaluation, in the order `cyclic_eval.evaluate` builds it (kept side by side
with it for review); the planar dynamics it needs sit at the top.
"""

from __future__ import annotations

import dataclasses
import functools

import numpy as np

from gaitsim.gaits import dual as xp
from gaitsim.gaits import kaddar_step as ks
from gaitsim.gaits.cyclic_eval import _ARM_MARGIN, _LEGS, _RELABEL, StepProblem, landing_rows

__all__ = ["Planar", "planar_model", "value_and_jacobian", "values"]


# --- planar rigid-body dynamics -----------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class Planar:
    """The static structure of a planar MuJoCo tree (hashable: the compile key).

    Attributes:
        parent: per body (world excluded) its parent's index, -1 for the root.
        joints: per body its joints as (dof, kind, sign): kind "x"/"z" slide, "y" hinge.
        sites: site name -> body index.
        nv: number of dofs.
    """

    parent: tuple[int, ...]
    joints: tuple[tuple[tuple[int, str, float], ...], ...]
    sites: tuple[tuple[str, int], ...]
    nv: int

    def site_body(self, name: str) -> int:
        """The body index of a site."""
        return dict(self.sites)[name]


def planar_model(model) -> tuple[Planar, dict[str, np.ndarray]]:
    """The planar structure and the numeric parameters of a compiled planar `mujoco.MjModel`.

    Raises:
        ValueError: a joint or body frame that is not in the x-z plane.
    """
    import mujoco

    parent, joints = [], []
    for b in range(1, model.nbody):
        parent.append(int(model.body_parentid[b]) - 1)
        if abs(model.body_quat[b][0] - 1.0) > 1e-12:
            raise ValueError(f"body {b}: rotated body frames are not supported")
        js = []
        for j in range(model.body_jntadr[b], model.body_jntadr[b] + model.body_jntnum[b]):
            ax = model.jnt_axis[j]
            if np.any(np.abs(model.jnt_pos[j]) > 1e-12):
                raise ValueError(f"joint {j}: an offset hinge anchor is not supported")
            if model.jnt_type[j] == mujoco.mjtJoint.mjJNT_SLIDE:
                kind = "x" if abs(ax[0]) == 1.0 else "z"
                js.append((int(model.jnt_dofadr[j]), kind, float(ax[0] + ax[2])))
            elif model.jnt_type[j] == mujoco.mjtJoint.mjJNT_HINGE and abs(ax[1]) == 1.0:
                js.append((int(model.jnt_dofadr[j]), "y", float(ax[1])))
            else:
                raise ValueError(f"joint {j}: only x/z slides and y hinges are planar")
        joints.append(tuple(js))
    inertia = np.zeros(model.nbody - 1)
    for b in range(1, model.nbody):
        rot = np.zeros(9)
        mujoco.mju_quat2Mat(rot, model.body_iquat[b])
        rot = rot.reshape(3, 3)
        inertia[b - 1] = (rot @ np.diag(model.body_inertia[b]) @ rot.T)[1, 1]
    sites = tuple((model.site(s).name, int(model.site_bodyid[s]) - 1) for s in range(model.nsite))
    prm = {
        "body_pos": np.array(model.body_pos[1:, [0, 2]]),
        "ipos": np.array(model.body_ipos[1:, [0, 2]]),
        "mass": np.array(model.body_mass[1:]),
        "inertia": inertia,
        "stiffness": np.array(model.jnt_stiffness[model.dof_jntid]),
        "springref": np.array(model.qpos_spring),
        "site_pos": np.array(model.site_pos[:, [0, 2]]),
        "gravity": np.array(model.opt.gravity[[0, 2]]),
    }
    return Planar(tuple(parent), tuple(joints), sites, int(model.nv)), prm


def _rot(angle, vec):
    """R(angle) vec and R(angle) perp(vec) for a constant vec (2,) or (..., 2): (..., 2) each.

    d/dangle R vec = R perp(vec) and d/dangle R perp(vec) = -R vec give the tangents directly.
    """
    vec = np.asarray(vec, float)
    th = xp.value(angle)
    c, s = np.cos(th), np.sin(th)
    vx, vz = vec[..., 0], vec[..., 1]
    r = np.stack([vx * c + vz * s, -vx * s + vz * c], -1)
    p = np.stack([vz * c - vx * s, -vz * s - vx * c], -1)
    if not isinstance(angle, xp.Dual):
        return r, p
    dt = np.broadcast_to(angle.t, r.shape[:-1] + angle.t.shape[-1:])[..., None, :]
    return xp.Dual(r, p[..., None] * dt), xp.Dual(p, -r[..., None] * dt)


def _frames(st: Planar, prm, q, qd, qdd):
    """Per body: angle, rate, acceleration (N,) and origin position, velocity, acc (N, 2)."""
    n = q.shape[0]
    out = []
    for b, par in enumerate(st.parent):
        if par < 0:
            zero, zero2 = np.zeros(n), np.zeros((n, 2))
            th, om, al = zero, zero, zero
            o, v, a = np.broadcast_to(prm["body_pos"][b], (n, 2)), zero2, zero2
        else:
            th, om, al, op, vp, ap = out[par]
            r, p = _rot(th, prm["body_pos"][b])
            o = op + r
            v = vp + om[:, None] * p
            a = ap + al[:, None] * p - (om**2)[:, None] * r
        for dof, kind, sign in st.joints[b]:
            if kind == "y":
                th, om, al = th + sign * q[:, dof], om + sign * qd[:, dof], al + sign * qdd[:, dof]
            else:
                e = np.array([sign, 0.0] if kind == "x" else [0.0, sign])
                o, v, a = (
                    o + q[:, dof, None] * e,
                    v + qd[:, dof, None] * e,
                    a + qdd[:, dof, None] * e,
                )
        out.append((th, om, al, o, v, a))
    return out


def _point(frame, local):
    """Position, velocity, acceleration (N, 2) of a body-fixed point ``local`` (2,)."""
    th, om, al, o, v, a = frame
    r, p = _rot(th, local)
    return o + r, v + om[:, None] * p, a + al[:, None] * p - (om**2)[:, None] * r


def _chain(st: Planar, b: int) -> list[tuple[int, str, float, int]]:
    """The dofs moving body ``b``: (dof, kind, sign, owning body), root first."""
    bodies = []
    while b >= 0:
        bodies.append(b)
        b = st.parent[b]
    return [(dof, kind, s, k) for k in reversed(bodies) for dof, kind, s in st.joints[k]]


@functools.lru_cache(maxsize=8)
def _static(st: Planar) -> dict[str, np.ndarray]:
    """Constant arrays of a structure: ancestor masks, hinge selection, slide columns, rates."""
    nb = len(st.parent)
    hinges = [(dof, s, k) for k in range(nb) for dof, kind, s in st.joints[k] if kind == "y"]
    mask = np.zeros((nb, len(hinges)))
    slides = np.zeros((nb, 2, st.nv))
    rates = np.zeros((nb, st.nv))
    for b in range(nb):
        chain = _chain(st, b)
        for dof, kind, s, _ in chain:
            if kind == "y":
                rates[b, dof] = s
                mask[b, [h[0] for h in hinges].index(dof)] = s
            else:
                slides[b, 0 if kind == "x" else 1, dof] = s
    select = np.zeros((len(hinges), st.nv))
    select[np.arange(len(hinges)), [h[0] for h in hinges]] = 1.0
    return {"owners": np.array([h[2] for h in hinges]), "mask": mask, "select": select,
            "slides": slides, "rates": rates}  # fmt: skip


def _jacobians(st: Planar, frames, pos, bodies=None):
    """Translational Jacobians (N, p, 2, nv) of points of ``bodies`` (default all) at ``pos``.

    ``pos``: world positions (N, p, 2), one point per listed body.
    """
    c = _static(st)
    bodies = list(range(len(st.parent))) if bodies is None else list(bodies)
    origins = xp.stack([frames[k][3] for k in c["owners"]], 1)  # (N, nh, 2)
    w = pos[:, :, None, :] - origins[:, None, :, :]
    cols = xp.stack([w[..., 1], -w[..., 0]], -1) * c["mask"][bodies][None, :, :, None]
    return xp.einsum("nbhk,hv->nbkv", cols, c["select"]) + c["slides"][bodies]


def _dynamics(st: Planar, prm, q, qd):
    """M (N, nv, nv) and bias - passive (N, nv), as `cyclic_eval._Terms` from MuJoCo."""
    frames = _frames(st, prm, q, qd, np.zeros(q.shape))
    nb = len(st.parent)
    pts = [_point(frames[b], prm["ipos"][b]) for b in range(nb)]
    pos, acc = xp.stack([p[0] for p in pts], 1), xp.stack([p[2] for p in pts], 1)
    jac = _jacobians(st, frames, pos)
    mjac = jac * prm["mass"][None, :, None, None]
    rates = _static(st)["rates"]
    mm = xp.einsum("nbki,nbkj->nij", mjac, jac) + np.einsum(
        "b,bi,bj->ij", prm["inertia"], rates, rates
    )
    h = prm["stiffness"] * (q - prm["springref"]) + xp.einsum(
        "nbki,nbk->ni", mjac, acc - prm["gravity"]
    )
    return mm, h


def _sites(st: Planar, prm, q, qd, qdd, names, *, jacobian: bool = False):
    """Per site (pos, vel, acc) (N, 2) each, and its Jacobian (N, 2, nv) with ``jacobian``."""
    frames = _frames(st, prm, q, qd, qdd)
    idx = {n: i for i, (n, _) in enumerate(st.sites)}
    out = []
    for name in names:
        b = st.site_body(name)
        pva = _point(frames[b], prm["site_pos"][idx[name]])
        out.append(
            pva + ((_jacobians(st, frames, pva[0][:, None], [b])[:, 0],) if jacobian else ())
        )
    return out


# --- kinematics of the step (kaddar_step on dual numbers) -------------------------------------
def _hermite(t, duration, p0, v0, p1, v1):
    s = t[:, None] / duration
    dp = p1 - p0
    a2 = 3 * dp - duration * (2 * v0 + v1)
    a3 = -2 * dp + duration * (v0 + v1)
    q = p0 + duration * v0 * s + a2 * s**2 + a3 * s**3
    qd = v0 + (2 * a2 * s + 3 * a3 * s**2) / duration
    qdd = (2 * a2 + 6 * a3 * s) / duration**2
    return q, qd, qdd


def _term(angle, rate, acc, vec):
    r, p = _rot(angle, vec)
    return r, p * rate[:, None], p * acc[:, None] - r * (rate**2)[:, None]


def _hip(geo, heel1_x, q, qd, qdd):
    n = q["a1"].shape[0]
    pos = np.broadcast_to(np.array([heel1_x, 0.0]), (n, 2))
    vel, acc = np.zeros((n, 2)), np.zeros((n, 2))
    link = np.array([0.0, -1.0])
    for name, vec in (("phi1", geo.heel), ("a1", geo.shin * link), ("a2", geo.thigh * link)):
        p, v, a = _term(q[name], qd[name], qdd[name], vec)
        pos, vel, acc = pos - p, vel - v, acc - a
    return pos, vel, acc


def _closure(geo, hip, ankle):
    (ph, vh, ah), (pa, va, aa) = hip, ankle
    w = pa - ph
    r = xp.sqrt(w[:, 0] ** 2 + w[:, 1] ** 2)
    lt, ls = geo.thigh, geo.shin
    reach = 1.0 - r / (lt + ls)
    cos_b = xp.clip((lt**2 + r**2 - ls**2) / (2 * lt * r), -1.0 + ks._CLAMP, 1.0 - ks._CLAMP)
    a4 = xp.arctan2(-w[:, 0], -w[:, 1]) - xp.arccos(cos_b)
    kx, kz = ph[:, 0] - lt * xp.sin(a4), ph[:, 1] - lt * xp.cos(a4)
    a5 = xp.arctan2(-(pa[:, 0] - kx), -(pa[:, 1] - kz))
    jac = xp.stack(
        [
            xp.stack([lt * xp.cos(a4), ls * xp.cos(a5)], -1),
            xp.stack([-lt * xp.sin(a4), -ls * xp.sin(a5)], -1),
        ],
        1,
    )
    rates = xp.linalg_solve(jac, -(va - vh)[..., None])[..., 0]
    a4d, a5d = rates[:, 0], rates[:, 1]
    cent = xp.stack(
        [
            lt * xp.sin(a4) * a4d**2 + ls * xp.sin(a5) * a5d**2,
            lt * xp.cos(a4) * a4d**2 + ls * xp.cos(a5) * a5d**2,
        ],
        -1,
    )
    accs = xp.linalg_solve(jac, (-(aa - ah) + cent)[..., None])[..., 0]
    return (a4, a5), (a4d, a5d), (accs[:, 0], accs[:, 1]), reach


def _ankle_from_point(base_x, angle, point):
    p, v, a = _term(angle[0], angle[1], angle[2], point)
    return xp.stack([base_x, 0.0]) - p, -v, -a


def _to_qpos(c, hip, arms):
    cols = [hip[:, 0], hip[:, 1], c["a3"], c["a2"] - c["a3"], c["a1"] - c["a2"],
            c["phi1"] - c["a1"], c["a4"] - c["a3"], c["a5"] - c["a4"],
            c["phi2"] - c["a5"]]  # fmt: skip
    if arms:
        cols += [c["a6"], c["a7"]]
    return xp.stack(cols, -1)


def _from_qpos(q, arms):
    a3 = q[:, 2]
    a2, a4 = a3 + q[:, 3], a3 + q[:, 6]
    a1, a5 = a2 + q[:, 4], a4 + q[:, 7]
    out = {"a3": a3, "a2": a2, "a1": a1, "phi1": a1 + q[:, 5], "a4": a4, "a5": a5,
           "phi2": a5 + q[:, 8]}  # fmt: skip
    if arms:
        out["a6"], out["a7"] = q[:, 9], q[:, 10]
    return out


def _cubics(names, start, end, t, duration):
    p0, v0 = (xp.stack([b[c] for c in names]) for b in start)
    p1, v1 = (xp.stack([b[c] for c in names]) for b in end)
    return tuple(
        {c: x[:, i] for i, c in enumerate(names)} for x in _hermite(t, duration, p0, v0, p1, v1)
    )


# --- the traced evaluation ----------------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class _Key:
    """What fixes the shapes of one evaluation."""

    st: Planar
    arms: str
    n_ds: int
    n_ss: int
    dense: bool
    arm_limit: bool
    torque_limit: bool
    velocity_limit: bool
    names: tuple[str, ...]
    rows: int
    nu: int
    landing: bool = False


def _key_and_args(problem: StepProblem) -> tuple[_Key, dict]:
    biped = problem.biped
    st, prm = _planar(biped.model)
    prm = dict(prm)
    prm.update(
        {
            "speed": problem.speed,
            "mu": problem.mu,
            "b": biped.actuation_matrix,
            "weight": biped.total_mass * 9.81,
            "knee_min": problem.knee_min,
            "clearance_margin": problem.clearance_margin,
            "zmp_margin": problem.zmp_margin,
            "arm_limit": problem.arm_limit or 0.0,
            "torque_limit": problem.torque_limit or 0.0,
            "velocity_limit": problem.velocity_limit or 0.0,
            "takeoff_margin": problem.takeoff_margin,
            "landing_decel": problem.landing_decel or 0.0,
        }
    )
    rows = 9 if problem.arms == "passive" else biped.nv
    key = _Key(st, problem.arms, problem.n_ds, problem.n_ss, problem.dense_clearance,
               problem.arm_limit is not None and problem.has_arms,
               problem.torque_limit is not None, problem.velocity_limit is not None,
               problem.layout.names, rows, biped.nu,
               problem.landing_decel is not None)  # fmt: skip
    return key, {k: np.asarray(v, float) for k, v in prm.items()}


_PLANAR: dict[int, tuple] = {}


def _planar(model) -> tuple[Planar, dict[str, np.ndarray]]:
    """`planar_model` of a model, cached while the model lives (the model is kept with it)."""
    key = id(model)
    if key not in _PLANAR or _PLANAR[key][0] is not model:
        if len(_PLANAR) > 8:
            _PLANAR.clear()
        _PLANAR[key] = (model, planar_model(model))
    return _PLANAR[key][1]


def _end_state(geo, v, active):
    d = v["d"]
    q = {c: v[f"{c}@T"][None] for c in _LEGS}
    qd = {c: v[f"{c}d@T"][None] for c in _LEGS}
    q["phi1"], qd["phi1"] = np.zeros(1), np.zeros(1)
    zero = {k: np.zeros(1) for k in q}
    hip = _hip(geo, -geo.l_p, q, qd, zero)
    ankle = _ankle_from_point(d - geo.l_p, (q["phi2"], qd["phi2"], np.zeros(1)), geo.heel)
    (q["a4"], q["a5"]), (qd["a4"], qd["a5"]), _, reach = _closure(geo, hip, ankle)
    if active:
        for c in ("a6", "a7"):
            q[c], qd[c] = v[f"{c}@T"][None], v[f"{c}d@T"][None]
    else:
        for c in ("a6", "a7"):
            q[c], qd[c] = np.zeros(1), np.zeros(1)
    return ({k: a[0] for k, a in q.items()}, {k: a[0] for k, a in qd.items()}), reach[0]


def _passive(key: _Key, prm, qpos, qvel, qacc, h, qa0, va0):
    """RK4 of eq. (9) on 2m + 1 samples (odd ones are midpoints): the even samples, filled.

    Each arm is a leaf body on the trunk: its hinge equation, the Newton-Euler balance of the arm
    projected on its hinge, gives its angular acceleration from the shoulder's acceleration
    (set by the locomotor motion alone) and the arm's own angle, spring and inertia.
    """
    st = key.st
    frames = _frames(st, prm, qpos, qvel, qacc)
    bodies = [
        next(b for b, js in enumerate(st.joints) if any(j[0] == u for j in js)) for u in (9, 10)
    ]
    signs = np.array([st.joints[b][0][2] for b in bodies])
    par = [st.parent[b] for b in bodies]
    th_p = xp.stack([frames[p][0] for p in par], 1)  # (N, 2): the trunk's angle at each arm
    al_p = xp.stack([frames[p][2] for p in par], 1)
    a_sh = xp.stack([frames[b][5] for b in bodies], 1) - prm["gravity"]  # (N, 2, 2)
    com = prm["ipos"][bodies]  # (2, 2)
    mass = prm["mass"][bodies]
    total = prm["inertia"][bodies] + mass * (com**2).sum(1)
    k, ref = prm["stiffness"][[9, 10]], prm["springref"][[9, 10]]

    def acc(i, qa, va):
        _, perp = _rot(th_p[i] + signs * qa, com)
        torque = mass * (perp * a_sh[i]).sum(1) + signs * k * (qa - ref)
        return signs * (-torque / total - al_p[i])

    qa, va = qa0, va0
    arm_q, arm_v, arm_a = [], [], []
    for i0 in range(0, len(qpos.v) - 1, 2):
        im, i1 = i0 + 1, i0 + 2
        k1q, k1v = va, acc(i0, qa, va)
        arm_q.append(qa)
        arm_v.append(va)
        arm_a.append(k1v)
        k2q, k2v = va + 0.5 * h * k1v, acc(im, qa + 0.5 * h * k1q, va + 0.5 * h * k1v)
        k3q, k3v = va + 0.5 * h * k2v, acc(im, qa + 0.5 * h * k2q, va + 0.5 * h * k2v)
        k4q, k4v = va + h * k3v, acc(i1, qa + h * k3q, va + h * k3v)
        qa = qa + h / 6 * (k1q + 2 * k2q + 2 * k3q + k4q)
        va = va + h / 6 * (k1v + 2 * k2v + 2 * k3v + k4v)
    arm_q.append(qa)
    arm_v.append(va)
    arm_a.append(acc(len(qpos.v) - 1, qa, va))
    cols = (slice(None), slice(9, 11))
    return tuple(a[::2].set(cols, xp.stack(arm)) for a, arm in
                 ((qpos, arm_q), (qvel, arm_v), (qacc, arm_a)))  # fmt: skip


def _phase(key, prm, geo, legs, t, ends, arm0):
    """MuJoCo-ordered samples of a phase with the arms of the mode (`cyclic_eval._with_arms`)."""
    chain, rates, accs, hip = legs
    arms = key.arms != "bound"
    if arms:
        if arm0 is not None:
            for c in ("a6", "a7"):
                chain[c], rates[c], accs[c] = (np.zeros(t.shape[0]) for _ in range(3))
        else:
            for out, arm in zip(
                (chain, rates, accs), _cubics(("a6", "a7"), *ends, t, t[-1]), strict=True
            ):
                out.update(arm)
    qpos = _to_qpos(chain, hip[0], arms)
    qpos = qpos.add_at((slice(None), 1), -geo.hip_height0)
    qvel, qacc = _to_qpos(rates, hip[1], arms), _to_qpos(accs, hip[2], arms)
    if arm0 is None:
        return qpos, qvel, qacc
    return _passive(key, prm, qpos, qvel, qacc, 2 * (t[1] - t[0]), arm0[0], arm0[1])


def _motion(key: _Key, prm, x):
    """`cyclic_eval.motion` traced: (ds, ss) as (qpos, qvel, qacc, reach), the impact, info."""
    geo = ks.Geometry.kaddar9()
    v = {n: x[i] for i, n in enumerate(key.names)}
    arms, passive = key.arms != "bound", key.arms == "passive"
    d = v["d"]
    T = d / prm["speed"]
    T_ds = v["Tds/T"] * T
    T_ss = T - T_ds
    end, reach_T = _end_state(geo, v, key.arms == "active")
    start = ({k: end[0][_RELABEL[k]] for k in end[0]}, {k: end[1][_RELABEL[k]] for k in end[1]})
    sub = 2 if passive else 1
    t_ds = T_ds * np.linspace(0.0, 1.0, sub * 2 * key.n_ds + 1)
    names = ("phi1",) + _LEGS
    ds_end = ({"phi1": np.zeros(()), **{c: v[f"{c}@Tds"] for c in _LEGS}},
              {c: v[f"{c}d@Tds"] for c in names})  # fmt: skip
    chain, rates, accs = _cubics(names, start, ds_end, t_ds, T_ds)
    hip = _hip(geo, -geo.l_p, chain, rates, accs)
    ankle = _ankle_from_point(geo.l_d - d, (chain["phi2"], rates["phi2"], accs["phi2"]), geo.toe)
    (chain["a4"], chain["a5"]), (rates["a4"], rates["a5"]), (accs["a4"], accs["a5"]), reach = (
        _closure(geo, hip, ankle)
    )
    arm0 = (
        (xp.stack([v["a6@0"], v["a7@0"]]), xp.stack([v["a6d@0"], v["a7d@0"]])) if passive else None
    )
    arm_end = None
    if key.arms == "active":
        arm_end = (
            {c: v[f"{c}@Tds"] for c in ("a6", "a7")},
            {c: v[f"{c}d@Tds"] for c in ("a6", "a7")},
        )
    ds = _phase(key, prm, geo, (chain, rates, accs, hip), t_ds, (start, arm_end), arm0)
    if passive:
        reach = reach[::2]
    # toe impact (3)-(5): heel x, heel z, toe z held (the toe x row repeats heel x on a flat foot)
    qe, ve = ds[0][-1:], ds[1][-1:]
    mm, _ = _dynamics(key.st, prm, qe, ve)
    (_, _, _, jh), (_, _, _, jt) = _sites(
        key.st, prm, qe, ve, ve * 0, ("left_heel", "left_toe"), jacobian=True
    )
    jac = xp.stack([jh[0, 0], jh[0, 1], jt[0, 1]])
    minv_jt = xp.linalg_solve(mm[0], jac.T)
    lam = xp.linalg_solve(jac @ minv_jt, -jac @ ve[0])
    qvel_after = ve[0] + minv_jt @ lam
    impulses = np.array([[0.5, 0, 0], [0, 1, 0], [0.5, 0, 0], [0, 0, 1]]) @ lam
    ds_chain, after = _from_qpos(ds[0], arms), _from_qpos(qvel_after[None], arms)
    s0 = ({k: a[-1] for k, a in ds_chain.items()}, {k: a[0] for k, a in after.items()})
    t_ss = T_ss * np.linspace(0.0, 1.0, sub * 2 * key.n_ss + 1)
    legs = _ss_legs(geo, s0, end, t_ss, T_ss)
    arm0 = (ds[0][-1, 9:11], qvel_after[9:11]) if passive else None
    ss = _phase(key, prm, geo, legs, t_ss, (s0, end), arm0)
    info = {"d": d, "T": T, "T_ds": T_ds, "T_ss": T_ss, "reach_T": reach_T, "end": end, "s0": s0}
    return (ds, reach), ss, (impulses.reshape(2, 2), qvel_after), info


def _ss_legs(geo, s0, end, t, T_ss):
    names = ("phi2",) + tuple(f"a{i}" for i in range(1, 6))
    chain, rates, accs = _cubics(names, s0, end, t, T_ss)
    zero = np.zeros(t.shape[0])
    chain["phi1"], rates["phi1"], accs["phi1"] = zero, zero, zero
    return chain, rates, accs, _hip(geo, -geo.l_p, chain, rates, accs)


def _ds_torques(key: _Key, prm, mm, h, jac, qacc):
    """`cyclic_eval._ds_torques` traced (A.5-A.7, the split clipped to the cones)."""
    nu, rows = key.nu, key.rows
    f = (xp.einsum("nij,nj->ni", mm, qacc) + h)[:, :rows]
    jt = xp.transpose(jac, (0, 2, 1))[:, :rows]
    n = f.shape[0]
    g = xp.concatenate([np.broadcast_to(prm["b"][:rows], (n, rows, nu)), jt[:, :, [0, 1, 3]]], 2)
    sol = xp.linalg_solve(g, xp.stack([f, jt[:, :, 2]], -1))
    p, q = sol[..., 0], sol[..., 1]
    f1, f2 = p[:, :nu], -q[:, :nu]
    r_opt = -(f1 * f2).sum(1) / (f2 * f2).sum(1)
    mu = prm["mu"]
    a = xp.stack([p[:, nu], p[:, nu + 1], np.zeros(n), p[:, nu + 2]], 1)
    c = xp.stack([-q[:, nu], -q[:, nu + 1], np.ones(n), -q[:, nu + 2]], 1)
    ca = xp.stack([mu * a[:, 1] - a[:, 0], mu * a[:, 1] + a[:, 0],
                    mu * a[:, 3] - a[:, 2], mu * a[:, 3] + a[:, 2]], 1)  # fmt: skip
    cc = xp.stack([mu * c[:, 1] - c[:, 0], mu * c[:, 1] + c[:, 0],
                    mu * c[:, 3] - c[:, 2], mu * c[:, 3] + c[:, 2]], 1)  # fmt: skip
    bound = -ca / xp.where(cc == 0, 1.0, cc)
    lo = xp.where(cc > 0, bound, -np.inf).max(1)
    hi = xp.where(cc < 0, bound, np.inf).min(1)
    r2x = xp.minimum(xp.maximum(r_opt, lo), hi)
    # no feasible split: the value of least worst violation among the pairwise crossings
    cands = [r_opt]
    for j in range(4):
        for k in range(j + 1, 4):
            den = cc[:, j] - cc[:, k]
            ok = den != 0
            cands.append(xp.where(ok, (ca[:, k] - ca[:, j]) / xp.where(ok, den, 1.0), r_opt))
    cand = xp.stack(cands, 1)
    worst = xp.value(ca[:, None, :] + cc[:, None, :] * cand[:, :, None]).min(2)
    best = xp.take_along_axis(cand, np.argmax(worst, 1)[:, None], 1)[:, 0]
    r2x = xp.where(lo > hi, best, r2x)
    return f1 + f2 * r2x[:, None], a + c * r2x[:, None], ca + cc * r2x[:, None]


def _ss_torques(key: _Key, prm, mm, h, jac, qacc):
    nu, rows = key.nu, key.rows
    f = (xp.einsum("nij,nj->ni", mm, qacc) + h)[:, :rows]
    jt = xp.transpose(jac, (0, 2, 1))[:, :rows][:, :, [0, 1, 3]]
    g = xp.concatenate([np.broadcast_to(prm["b"][:rows], (f.shape[0], rows, nu)), jt], 2)
    sol = xp.linalg_solve(g, f[..., None])[..., 0]
    return sol[:, :nu], sol[:, nu:]


def _dense_swing(geo, info, n: int):
    """The swing ankle's (pos, vel, acc) and the swing foot angle's on the dense grid of n."""
    t = info["T_ss"] * np.linspace(0.0, 1.0, n)
    chain, rates, accs, hip = _ss_legs(geo, info["s0"], info["end"], t, info["T_ss"])
    ankle = hip
    link = np.array([0.0, -1.0])
    for c, length in (("a4", geo.thigh), ("a5", geo.shin)):
        p, vv, aa = _term(chain[c], rates[c], accs[c], length * link)
        ankle = (ankle[0] + p, ankle[1] + vv, ankle[2] + aa)
    return ankle, (chain["phi2"], rates["phi2"], accs["phi2"])


def _simpson(y, duration):
    n = (y.shape[0] - 1) // 2
    w = np.ones(2 * n + 1)
    w[1:-1:2], w[2:-1:2] = 4.0, 2.0
    return duration / (6 * n) * xp.dot(w, y)


def _evaluate(key: _Key, prm, x):
    """(cost, ineq, eq) of `cyclic_eval.evaluate`, traced; ``ineq`` in its group order."""
    geo = ks.Geometry.kaddar9()
    st = key.st
    (ds, reach), ss, (imp, qvel_after), info = _motion(key, prm, x)
    d, T, T_ds = info["d"], info["T"], info["T_ds"]
    mm, h = _dynamics(st, prm, ds[0], ds[1])
    sites = _sites(st, prm, ds[0], ds[1], ds[2], ("left_heel", "right_toe"), jacobian=True)
    jac = xp.concatenate([s[3] for s in sites], 1)
    ctrl_ds, forces_ds, cones_ds = _ds_torques(key, prm, mm, h, jac, ds[2])
    mm, h = _dynamics(st, prm, ss[0], ss[1])
    sites = _sites(st, prm, ss[0], ss[1], ss[2], ("left_heel", "left_toe"), jacobian=True)
    jac = xp.concatenate([s[3] for s in sites], 1)
    ctrl_ss, forces_ss = _ss_torques(key, prm, mm, h, jac, ss[2])
    cost = (_simpson((ctrl_ds**2).sum(1), T_ds) + _simpson((ctrl_ss**2).sum(1), T - T_ds)) / d
    weight, mu = prm["weight"], prm["mu"]
    g = {"ds_friction": cones_ds.ravel() / weight}
    fx, fz = forces_ss[:, 0], forces_ss[:, 1] + forces_ss[:, 2]
    g["ss_friction"] = xp.concatenate([mu * fz - fx, mu * fz + fx]) / weight
    zmp = (-geo.l_p * forces_ss[:, 1] + geo.l_d * forces_ss[:, 2]) / xp.maximum(fz, 1e-9 * weight)
    dz = prm["zmp_margin"]
    g["ss_zmp"] = xp.concatenate([zmp + geo.l_p - dz, geo.l_d - dz - zmp]) / 0.01
    ix, iz = imp[:, 0].sum(), imp[:, 1].sum()
    g["impact_friction"] = xp.stack([mu * iz - ix, mu * iz + ix]) / (weight * 0.01)
    g["impact_zmp"] = imp[:, 1] / (weight * 0.01)
    qe = ds[0][-1:]
    va = qvel_after[None]
    vz = [s[1][0, 1] for s in _sites(st, prm, qe, va, va * 0, ("right_heel", "right_toe"))]
    g["takeoff"] = (xp.stack(vz) - prm["takeoff_margin"]) / 0.1
    hd = _sites(st, prm, ds[0], ds[1], ds[2], ("left_toe", "right_heel"))
    heights_ds = xp.stack([s[0][:, 1] for s in hd], 1)
    g["ds_clearance"] = xp.concatenate([heights_ds[1:-1].ravel(), heights_ds[-1, 1:]]) / 0.01
    n_dense = 20 * key.n_ss + 1
    swing = _dense_swing(geo, info, n_dense) if key.dense or key.landing else None
    if key.dense:
        ankle, phi2 = swing
        heights = xp.stack(
            [ankle[0][:, 1] + _term(*phi2, pt)[0][:, 1] for pt in (geo.heel, geo.toe)], 1
        )
    else:
        hs = _sites(st, prm, ss[0], ss[1], ss[2], ("right_heel", "right_toe"))
        heights = xp.stack([s[0][:, 1] for s in hs], 1)
    margin = np.full(heights.shape, 1.0)
    margin[: int(0.1 * len(margin))] = 0.0
    margin[int(0.9 * len(margin)) :, 0] = 0.0
    g["ss_clearance"] = (heights - prm["clearance_margin"] * margin)[1:-1].ravel() / 0.01
    g["toe_at_T"] = heights[-1:, 1] / 0.01
    ((_, _, acc_heel),) = _sites(st, prm, ss[0][-1:], ss[1][-1:], ss[2][-1:], ("right_heel",))
    g["heel_landing"] = acc_heel[:, 1] / 10.0
    if key.landing:  # the swing heel's approach envelope over the last tenth (`StepProblem`)
        ankle, phi2 = swing
        heel_v = ankle[1] + _term(*phi2, geo.heel)[1]
        rows = landing_rows(n_dense)
        s_rows = np.linspace(0.0, 1.0, n_dense)[rows]
        envelope = prm["landing_decel"] * info["T_ss"] * (1.0 - s_rows)
        g["landing_decel"] = (envelope**2 - (heel_v[rows] ** 2).sum(1)) / 0.01
    reach_min = 1.0 - xp.cos(prm["knee_min"] / 2)
    g["reach"] = (xp.concatenate([reach, info["reach_T"][None]]) - reach_min) / 0.01
    end = info["end"][0]
    g["knee"] = (end["a1"] - end["a2"] - prm["knee_min"])[None] / 0.1
    if key.arm_limit:
        arm = xp.concatenate([ds[0][:, 9:11].ravel(), ss[0][:, 9:11].ravel()])
        g["arm_limit"] = (prm["arm_limit"] - _ARM_MARGIN - xp.abs(arm)) / 0.1
    if key.torque_limit:
        g["torque_limit"] = (
            prm["torque_limit"] - xp.abs(xp.concatenate([ctrl_ds, ctrl_ss])).ravel()
        ) / 10.0
    if key.velocity_limit:
        rate = xp.concatenate([ds[1][:, 3:], ss[1][:, 3:]])
        g["velocity_limit"] = (prm["velocity_limit"] - xp.abs(rate).ravel()) / 1.0
    eq = np.zeros(0)
    if key.arms == "passive":
        v = {n: x[i] for i, n in enumerate(key.names)}
        a_T, ad_T = ss[0][-1, 9:11], ss[1][-1, 9:11]
        eq = xp.stack([v["a6@0"] - a_T[1], v["a7@0"] - a_T[0],
                        (v["a6d@0"] - ad_T[1]) / 5, (v["a7d@0"] - ad_T[0]) / 5])  # fmt: skip
    return cost, xp.concatenate(list(g.values())), eq


def _run(problem: StepProblem, x: xp.Dual):
    key, prm = _key_and_args(problem)
    return _evaluate(key, prm, x)


def values(problem: StepProblem, x: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
    """(C_Gamma, inequalities, equalities) at ``x``: the numbers of `cyclic_eval.evaluate`."""
    x = np.asarray(x, float)
    out = _run(problem, xp.Dual(x, np.zeros(x.shape + (0,))))
    cost, ineq, eq = (xp.value(a) for a in out)
    return float(cost), ineq, eq


def value_and_jacobian(problem: StepProblem, x: np.ndarray):
    """The values of `values` and their exact Jacobians in ``x``: ((c, g, h), (dc, dg, dh))."""
    x = np.asarray(x, float)
    out = _run(problem, xp.variables(x))
    cost, ineq, eq = (xp.value(a) for a in out)
    dc, di, de = (xp.jacobian(a, x.size) for a in out)
    return (float(cost), ineq, eq), (dc, di, de)
