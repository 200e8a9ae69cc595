"""Optimal cyclic gaits of kaddar9: double support, toe impact, flat-foot single support (§3.2).

`optimize` minimises the sthenic criterion C_Gamma (11) over the variables of Table 2 (27 with
active arms, 19 with bound arms; passive arms add the 4 initial arm values of eq. (9), fixed by
the cyclic conditions (10) as equality constraints) under the constraints (13)-(18), with SLSQP.
Gradients are exact: forward-mode automatic differentiation of a numpy twin of the evaluation
(`gaitsim.gaits.cyclic_grad`); `check_gradient` compares them against central differences of
`evaluate`. The systematic multi-start is `gaitsim.gaits.cyclic_multistart`.

`CyclicGait.trajectory` rebuilds the optimum on a grid ``refine`` times finer and `fine_check`
re-checks it there with `gaitsim.checks` (a constraint met only at the optimiser's nodes is a
known failure of other tools).
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Mapping
from typing import Any

import numpy as np
import scipy.optimize
import threadpoolctl

from gaitsim import checks, limits, models
from gaitsim.errors import GaitsimError
from gaitsim.gaits import cyclic_grad
from gaitsim.gaits import kaddar_step as ks
from gaitsim.gaits.cyclic_eval import Evaluation, Layout, StepProblem, evaluate, site_heights
from gaitsim.trajectory import Cyclic, Event, GaitTrajectory, Phase, Provenance

__all__ = [
    "CyclicGait",
    "check_gradient",
    "fine_check",
    "initial_guess",
    "optimize",
    "problem_for",
]

_COST_SCALE = 1e-3
_TOL = 1e-6  # accepted violation of the scaled constraints (feasibility)


def problem_for(
    arms: str = "active",
    *,
    speed: float = 1.0,
    k: float = 0.0,
    mu: float = 0.7,
    arm_limit_deg: float | None = 60.0,
    torque_limit: float | None = None,
    velocity_limit: float | None = None,
    d_max: float = 1.0,
    takeoff_margin: float = 0.0,
    landing_decel: float | None = None,
) -> StepProblem:
    """Builds the step problem for a kaddar9 variant at speed V (m/s).

    ``d_max`` bounds the step length d (m; default 1.0, our bound, not the paper's);
    ``takeoff_margin`` (m/s, default 0: the paper's) and ``landing_decel`` (m/s^2, default None:
    unbounded) are the opt-in gait margins of `StepProblem`.

    Raises:
        gaitsim.limits.LimitError: a number outside its documented limit (`gaitsim.limits`, the
            CLI's rules), before any work.
    """
    limits.check("speed", speed)
    limits.check("k", k)
    limits.check("mu", mu)
    limits.check("arm_limit_deg", arm_limit_deg, optional=True)
    limits.check("torque_limit", torque_limit, optional=True)
    limits.check("velocity_limit", velocity_limit, optional=True)
    limits.check("d_max", d_max)
    limits.check("takeoff_margin", takeoff_margin)
    limits.check("landing_decel", landing_decel, optional=True)
    variant: dict[str, Any] = {"arms": arms}
    if arms != "bound":
        variant["k"] = float(k)
    elif k:
        raise GaitsimError("k needs shoulder joints: use --arms active or passive with --k")
    biped = models.load_model("kaddar9", **variant)
    return StepProblem(
        biped,
        float(speed),
        mu=float(mu),
        arm_limit=None if arm_limit_deg is None else float(np.deg2rad(arm_limit_deg)),
        torque_limit=torque_limit,
        velocity_limit=velocity_limit,
        d_max=float(d_max),
        takeoff_margin=float(takeoff_margin),
        landing_decel=None if landing_decel is None else float(landing_decel),
    )


def _stance(geo: ks.Geometry, hip: tuple[float, float]) -> tuple[float, float]:
    """Shin and thigh angles (a1, a2) of a stance leg from its flat-foot ankle to ``hip``."""
    z = np.zeros((1, 2))
    cl = ks.leg_closure(geo, (np.array([hip]), z, z), (np.array([[0.0, geo.h_p]]), z, z))
    return float(cl.a5[0]), float(cl.a4[0])


#: The starts of a multi-start (`start_point`): step-length factor and arm-swing sign (relative
#: to `initial_guess`'s default arm phase).
STARTS = ((1.0, 1.0), (1.0, -1.0), (0.8, 1.0), (1.2, 1.0), (0.8, -1.0), (1.2, -1.0))

#: The default arm phase of `initial_guess` per arm mode. Measured at V = 1 m/s, active arms,
#: with the exact-gradient optimiser: +1 reaches C_Gamma 601.0 (d 0.496 m), -1 a local optimum at
#: 608.3 (d 0.419 m). (With the earlier finite-difference gradients it was the other way round:
#: +1 stopped infeasible at 610, -1 reached 601.) Passive arms are kept at +1.
ARM_SIGN = {"active": 1.0, "passive": 1.0, "bound": 1.0}


def start_point(problem: StepProblem, j: int) -> np.ndarray:
    """Start ``j`` of a multi-start: `initial_guess` with `STARTS` [j] (0 is the default)."""
    if not 0 <= j < len(STARTS):
        raise ValueError(f"start must lie in [0, {len(STARTS) - 1}], got {j}")
    factor, sign = STARTS[j]
    return initial_guess(
        problem, d=factor * _default_d(problem.speed), arm_sign=sign * ARM_SIGN[problem.arms]
    )


def _default_d(speed: float) -> float:
    """The start's step length, m: 0.45 m scaled as V^0.5 (longer steps at higher speed)."""
    return 0.45 * np.sqrt(speed)


def initial_guess(
    problem: StepProblem, *, d: float | None = None, arm_sign: float | None = None
) -> np.ndarray:
    """A walking-like start: the hip 0.80 m high, the stance leg swept under it at V.

    The step length defaults to 0.45 m scaled as V^0.5 (longer steps at higher speed);
    ``arm_sign`` (default `ARM_SIGN` of the arm mode) -1 swings the arms the other way.
    """
    arm_sign = ARM_SIGN[problem.arms] if arm_sign is None else float(arm_sign)
    geo = ks.Geometry.kaddar9()
    v_ = problem.speed
    d = _default_d(v_) if d is None else d
    d = float(np.clip(d, 0.3, 0.75))
    back, front = -0.27 * d, 0.38 * d
    height = 0.80 - 0.05 * max(0.0, d - 0.45) / 0.3
    a1s, a2s = _stance(geo, (back, height))
    a1e, a2e = _stance(geo, (front, height))
    rate = v_ / 0.8
    vals = {
        "phi2@Tds": 0.4, "a1@Tds": a1s, "a2@Tds": a2s, "a3@Tds": 0.05,
        "phi1d@Tds": 2.0, "phi2d@Tds": 3.0, "a1d@Tds": rate, "a2d@Tds": rate, "a3d@Tds": 0.0,
        "phi2@T": -0.25, "a1@T": a1e, "a2@T": a2e, "a3@T": 0.05,
        "phi2d@T": 2.0, "a1d@T": rate, "a2d@T": rate, "a3d@T": 0.0,
        "d": d, "Tds/T": 0.2,
        "a6@Tds": -0.2, "a7@Tds": 0.2, "a6d@Tds": 1.0, "a7d@Tds": -1.0,
        "a6@T": 0.2, "a7@T": -0.2, "a6d@T": 0.0, "a7d@T": 0.0,
        "a6@0": -0.2, "a7@0": 0.2, "a6d@0": 0.0, "a7d@0": 0.0,
    }  # fmt: skip
    if arm_sign != 1.0:
        vals.update({n: arm_sign * v for n, v in vals.items() if n[:2] in ("a6", "a7")})
    return problem.layout.pack(vals)


def _scales(layout: Layout) -> np.ndarray:
    return np.array([5.0 if "d@" in n else 1.0 for n in layout.names])


def _bounds(layout: Layout, d_max: float = 1.0) -> list[tuple[float, float]]:
    out = []
    for n in layout.names:
        if n == "d":
            out.append((0.2, d_max))
        elif n == "Tds/T":
            out.append((0.03, 0.6))
        elif "d@" in n:
            out.append((-20.0, 20.0))
        else:
            out.append((-1.5, 1.5))
    return out


class _Cache:
    """Values and exact Jacobians per point, shared by SLSQP's calls (scaled z = x / scale).

    Values come from `evaluate` (MuJoCo), Jacobians from `cyclic_grad` (forward mode).
    """

    def __init__(self, problem: StepProblem, scale: np.ndarray):
        self.problem, self.scale = problem, scale
        self.x: np.ndarray | None = None
        self.ev: Evaluation | None = None
        self.gx: np.ndarray | None = None
        self.grad: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
        self.evaluations = 0
        self.jacobians = 0

    def at(self, z: np.ndarray) -> Evaluation:
        if self.x is None or not np.array_equal(z, self.x):
            self.evaluations += 1
            self.x, self.ev = np.array(z), evaluate(self.problem, z * self.scale)
        return self.ev

    def jac(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        if self.gx is None or not np.array_equal(z, self.gx):
            self.jacobians += 1
            _, (gc, gi, ge) = cyclic_grad.value_and_jacobian(self.problem, z * self.scale)
            self.gx, self.grad = np.array(z), (gc * self.scale, gi * self.scale, ge * self.scale)
        return self.grad

    def violation(self, z: np.ndarray) -> float:
        ev = self.at(z)
        return max(-float(np.min(ev.ineq, initial=0.0)), float(np.max(np.abs(ev.eq), initial=0.0)))


@dataclasses.dataclass(frozen=True)
class CyclicGait:
    """An optimised cyclic step.

    Attributes:
        problem: the step problem.
        x: optimal variables (`Layout` order).
        evaluation: the evaluation at ``x`` (optimiser grid).
        cost: C_Gamma (11), N^2*m*s.
        feasible: every constraint holds at the nodes (worst scaled margin >= -tol).
        solver: SLSQP report (status, message, iterations, evaluations, wall time).
    """

    problem: StepProblem
    x: np.ndarray
    evaluation: Evaluation
    cost: float
    feasible: bool
    solver: Mapping[str, Any]

    @property
    def variables(self) -> dict[str, float]:
        """The optimal variables by name (Table 2)."""
        return self.problem.layout.unpack(self.x)

    def arm_amplitude(self) -> float:
        """Max |q6| over the step, rad (0 for bound arms)."""
        if not self.problem.has_arms:
            return 0.0
        ev = self.evaluation
        return float(np.max(np.abs(np.r_[ev.ds.qpos[:, 9], ev.ss.qpos[:, 9]])))

    def trajectory(self, *, refine: int = 10) -> GaitTrajectory:
        """The optimum as a `GaitTrajectory` sampled ``refine`` times finer than the optimiser."""
        return to_trajectory(self, refine=refine)


def optimize(
    problem: StepProblem,
    x0: np.ndarray | None = None,
    *,
    maxiter: int = 200,
    ftol: float = 1e-7,
    tol: float = 1e-6,
    stop_when_feasible: bool = False,
) -> CyclicGait:
    """Minimises C_Gamma for the problem from ``x0`` (default `initial_guess`) with SLSQP.

    ``maxiter`` 0 evaluates the start point without optimising (quick looks, smoke tests).
    Gradients are exact (`cyclic_grad`). With the dense swing clearance, a first stage with the
    clearance at the nodes only runs until its first feasible iterate (``stop_when_feasible``)
    and starts the second. BLAS runs on one thread: the problems are small, threads only
    contend (3.5x the CPU time for the same wall time, measured) and change the rounding, so
    the optimum would depend on the machine's thread count.
    """
    with threadpoolctl.threadpool_limits(1):
        return _optimize(problem, x0, maxiter=maxiter, ftol=ftol, tol=tol,
                         stop_when_feasible=stop_when_feasible)  # fmt: skip


def _optimize(
    problem: StepProblem,
    x0: np.ndarray | None,
    *,
    maxiter: int,
    ftol: float,
    tol: float,
    stop_when_feasible: bool,
) -> CyclicGait:
    """`optimize` on the calling thread's BLAS settings."""
    layout = problem.layout
    x0 = initial_guess(problem) if x0 is None else np.asarray(x0, float)
    if x0.shape != (len(layout.names),):
        raise GaitsimError(
            f"x0 must have {len(layout.names)} values for arms={problem.arms!r}, got {x0.shape}"
        )
    if maxiter == 0:
        t0 = time.perf_counter()
        ev = evaluate(problem, x0)
        solver = {
            "method": "none",
            "message": "not optimised (maxiter 0): the start point evaluated",
            "iterations": 0,
            "wall_time_s": time.perf_counter() - t0,
        }
        return _gait(problem, x0, ev, solver, tol)
    scale = _scales(layout)
    cache = _Cache(problem, scale)
    bounds = [
        (lo / s, hi / s) for (lo, hi), s in zip(_bounds(layout, problem.d_max), scale, strict=True)
    ]
    z0 = np.clip(x0 / scale, [b[0] for b in bounds], [b[1] for b in bounds])
    cons = [
        {
            "type": "ineq",
            "fun": lambda z: cache.at(z).ineq,
            "jac": lambda z: cache.jac(z)[1],
        }
    ]
    if problem.arms == "passive":
        cons.append(
            {"type": "eq", "fun": lambda z: cache.at(z).eq, "jac": lambda z: cache.jac(z)[2]}
        )
    wall = time.perf_counter()

    stopped = []

    def feasible_stop(xk: np.ndarray) -> None:
        if stop_when_feasible and cache.violation(xk) <= tol:
            stopped.append(np.array(xk))
            raise StopIteration

    def slsqp(start: np.ndarray):
        res = scipy.optimize.minimize(
            lambda z: cache.at(z).cost * _COST_SCALE,
            start,
            jac=lambda z: cache.jac(z)[0] * _COST_SCALE,
            bounds=bounds,
            constraints=cons,
            method="SLSQP",
            options={"maxiter": maxiter, "ftol": ftol},
            callback=feasible_stop,
        )
        if stopped:  # the stage-1 stop: a feasible iterate is all the next stage needs
            res.x, res.status, res.message = stopped[-1], 0, "stopped at the first feasible iterate"
        return res

    violation = cache.violation

    stages = []
    if problem.dense_clearance:
        # stage 1: swing clearance at the nodes only (a much easier start), then the dense grid
        coarse = _optimize(dataclasses.replace(problem, dense_clearance=False), x0,
                          maxiter=maxiter, ftol=ftol, tol=tol, stop_when_feasible=True)  # fmt: skip
        stages.append(dict(coarse.solver))
        z0 = np.clip(coarse.x / scale, [b[0] for b in bounds], [b[1] for b in bounds])
    res = slsqp(z0)
    restored = False
    if violation(res.x) > tol or res.status != 0:
        # feasibility restoration: least squares of the violations, then SLSQP again from there
        restored = True
        lo, hi = np.array([b[0] for b in bounds]), np.array([b[1] for b in bounds])

        def residual(z: np.ndarray) -> np.ndarray:
            ev = cache.at(z)
            return np.r_[np.minimum(ev.ineq, 0.0), ev.eq]

        def residual_jac(z: np.ndarray) -> np.ndarray:
            _, gi, ge = cache.jac(z)
            return np.r_[gi * (cache.at(z).ineq < 0.0)[:, None], ge]

        start = z0 if violation(z0) < violation(res.x) else res.x
        fea = scipy.optimize.least_squares(residual, np.clip(start, lo, hi), jac=residual_jac,
                                           bounds=(lo, hi), max_nfev=60 * len(z0))  # fmt: skip
        res2 = slsqp(fea.x)
        if violation(res2.x) <= tol or violation(res2.x) < violation(res.x):
            res = res2
    wall = time.perf_counter() - wall
    ev = cache.at(res.x)
    solver = {
        "method": "SLSQP",
        "gradients": "exact (forward-mode automatic differentiation, gaitsim.gaits.cyclic_grad)",
        "status": int(res.status),
        "message": str(res.message),
        "success": bool(res.success),
        "iterations": int(res.nit),
        "evaluations": int(cache.evaluations),
        "jacobians": int(cache.jacobians),
        "wall_time_s": wall,
        "feasibility_restoration": restored,
        "stages": stages,
    }
    return _gait(problem, res.x * scale, ev, solver, tol)


def _gait(
    problem: StepProblem, x: np.ndarray, ev: Evaluation, solver: dict[str, Any], tol: float
) -> CyclicGait:
    """The `CyclicGait` at ``x`` with its feasibility and margins added to the solver report."""
    worst = float(np.min(ev.ineq)) if ev.ineq.size else 0.0
    eq = float(np.max(np.abs(ev.eq))) if ev.eq.size else 0.0
    solver.update(
        {
            "worst_margin": worst,
            "worst_equality": eq,
            "worst_by_group": ev.worst(),
            "n_variables": len(problem.layout.names),
            "n_inequalities": int(ev.ineq.size),
            "n_equalities": int(ev.eq.size),
        }
    )
    return CyclicGait(problem, x, ev, ev.cost, worst >= -tol and eq <= 1e-5, solver)


def check_gradient(problem: StepProblem, x: np.ndarray, *, step: float = 1e-6) -> dict[str, float]:
    """Exact Jacobians (`cyclic_grad`) against central differences of `evaluate` at ``x``.

    Steps of ``step`` in the scaled variables (5x larger on the rates). Returns, for the cost,
    the inequalities and the equalities, the largest difference relative to the largest entry
    of that central-difference Jacobian (0 where it is empty).
    """
    scale = _scales(problem.layout)
    x = np.asarray(x, float)
    _, exact = cyclic_grad.value_and_jacobian(problem, x)
    cols = [[], [], []]
    for j in range(len(x)):
        h = step * scale[j]
        xp_, xm = np.array(x), np.array(x)
        xp_[j] += h
        xm[j] -= h
        ep, em = evaluate(problem, xp_), evaluate(problem, xm)
        for i, (a, b) in enumerate(((ep.cost, em.cost), (ep.ineq, em.ineq), (ep.eq, em.eq))):
            cols[i].append((np.asarray(a) - np.asarray(b)) / (2 * h))
    out = {}
    for name, ex, col in zip(("cost", "ineq", "eq"), exact, cols, strict=True):
        central = np.stack(col, -1)
        big = float(np.max(np.abs(central), initial=0.0))
        out[name] = float(np.max(np.abs(ex - central), initial=0.0)) / big if big > 0 else 0.0
    return out


# --- output ------------------------------------------------------------------------------------
_SPLIT = 1e-6  # s between the pre- and post-impact samples (times must increase strictly)


def to_trajectory(gait: CyclicGait, *, refine: int = 10) -> GaitTrajectory:
    """Samples the optimum ``refine`` times finer than the optimiser's grid, with its torques."""
    problem = gait.problem
    biped = problem.biped
    ev = evaluate(problem, gait.x, refine=refine) if refine != 1 else gait.evaluation
    ds, ss = ev.ds, ev.ss
    t = np.r_[ds.t, ss.t + _SPLIT]
    t[len(ds.t) :] = np.maximum(t[len(ds.t) :], ds.t[-1] + _SPLIT)
    t[-1] = ev.T  # the last sample ends the step
    n_ds, n_ss = len(ds.t), len(ss.t)
    # the flat foot's tangential force split in proportion to the normal ones: the heel and toe
    # cones then hold exactly when the foot's cone (13) does (all of it on the heel made the
    # per-point reference check fail wherever the heel unloads, as the ZMP nears the toe)
    fss = ev.forces_ss
    fz = fss[:, 1] + fss[:, 2]
    share = np.where(np.abs(fz) > 1e-12, fss[:, 1] / np.where(np.abs(fz) > 1e-12, fz, 1.0), 1.0)
    forces = {
        "left_heel": np.column_stack([np.r_[ev.forces_ds[:, 0], fss[:, 0] * share],
                                      np.r_[ev.forces_ds[:, 1], fss[:, 1]]]),
        "left_toe": np.column_stack([np.r_[np.zeros(n_ds), fss[:, 0] * (1.0 - share)],
                                     np.r_[np.zeros(n_ds), fss[:, 2]]]),
        "right_toe": np.column_stack([np.r_[ev.forces_ds[:, 2], np.zeros(n_ss)],
                                      np.r_[ev.forces_ds[:, 3], np.zeros(n_ss)]]),
    }  # fmt: skip
    imp = ev.impact
    event = Event(
        kind="impact",
        t=float(ds.t[-1]),
        contacts=("left_heel", "left_toe", "right_heel", "right_toe"),
        data={
            "qvel_minus": ds.qvel[-1],
            "qvel_plus": imp.qvel_after,
            "impulse_left_heel": imp.impulses[0],
            "impulse_left_toe": imp.impulses[1],
        },
    )
    takeoff = Event(kind="takeoff", t=float(ds.t[-1]), contacts=("right_heel", "right_toe"))
    fine = fine_check(gait, ev)
    solver = dict(gait.solver)
    solver["fine_check"] = fine
    return GaitTrajectory.from_biped(
        biped,
        t=t,
        qpos=np.r_[ds.qpos, ss.qpos],
        qvel=np.r_[ds.qvel, ss.qvel],
        qacc=np.r_[ds.qacc, ss.qacc],
        ctrl=np.r_[ev.ctrl_ds, ev.ctrl_ss],
        phases=(
            Phase(0.0, float(ds.t[-1]), "double_support", ("left_heel", "right_toe")),
            Phase(float(ds.t[-1]), float(ev.T), "single_support", ("left_heel", "left_toe")),
        ),
        events=(event, takeoff),
        contact_forces=forces,
        cyclic=Cyclic(advance_x=float(ev.d)),
        provenance=Provenance(
            generator="cyclic",
            parameters={
                "model": "kaddar9",
                "arms": problem.arms,
                "k": float(biped.variant.get("k", 0.0)),
                "speed": problem.speed,
                "mu": problem.mu,
                "arm_limit_rad": problem.arm_limit,
                "variables": gait.variables,
                "d": float(ev.d),
                "T": float(ev.T),
                "Tds_over_T": float(ev.T_ds / ev.T),
                "refine": refine,
            },
            costs={"C_Gamma": float(gait.cost), "C_Gamma_fine": float(ev.cost)},
            solver=solver,
        ),
    )


def fine_check(gait: CyclicGait, fine: Evaluation) -> dict[str, Any]:
    """Re-checks the optimum on a finer grid with `gaitsim.checks`; reports the worst margins.

    Tolerances are the optimiser's own (1e-6 of its scaled constraints: 0.44 mN on forces,
    4.4 uN*s on impulses, 0.1 um/s on the take-off velocity); its node margins (clearance, ZMP,
    arm limit) are not granted here.

    Returns JSON data: per check its pass/fail and worst margin (N, N*s, m or m/s), and the
    worst scaled margin of each optimiser constraint group on the fine grid.
    """
    problem = gait.problem
    # the optimiser's own tolerance on its scaled constraints, in physical units
    weight = problem.biped.total_mass * 9.81
    f_tol, i_tol = _TOL * weight, _TOL * weight * 0.01  # N, N*s
    mu = problem.mu
    ds, ss = fine.ds, fine.ss
    res: list[checks.CheckResult] = []
    fd = fine.forces_ds
    res.append(checks.friction_cone(ds.t, fd[:, 0:2], mu=mu, source="reference", tol=f_tol,
                                    contact="left_heel"))  # fmt: skip
    res.append(checks.friction_cone(ds.t, fd[:, 2:4], mu=mu, source="reference", tol=f_tol,
                                    contact="right_toe"))  # fmt: skip
    res.append(checks.unilateral(ds.t, fd[:, 1], source="reference", tol=f_tol,
                                 contact="left_heel"))  # fmt: skip
    res.append(checks.unilateral(ds.t, fd[:, 3], source="reference", tol=f_tol,
                                 contact="right_toe"))  # fmt: skip
    fs = fine.forces_ss
    total = np.column_stack([fs[:, 0], fs[:, 1] + fs[:, 2]])
    res.append(checks.friction_cone(ss.t, total, mu=mu, source="reference", tol=f_tol,
                                    contact="left_foot"))  # fmt: skip
    geo = ks.Geometry.kaddar9()
    zmp = (fs[:, 1] * (-geo.l_p) + fs[:, 2] * geo.l_d) / np.maximum(total[:, 1], 1e-12)
    res.append(
        checks.zmp(ss.t, zmp, np.zeros(len(zmp)), heel=geo.l_p, toe=geo.l_d, source="reference")
    )
    imp = {f"impulse_{s}": fine.impact.impulses[i] for i, s in enumerate(("left_heel", "left_toe"))}
    res.append(checks.impulsive_unilateral(fine.T_ds, imp, source="reference", tol=i_tol))
    res.append(checks.impulsive_friction(fine.T_ds, imp, mu=mu, source="reference", tol=i_tol))
    g = fine.groups
    takeoff_v = float(np.min(fine.ineq[g["takeoff"]])) * 0.1 + problem.takeoff_margin
    res.append(checks.takeoff(fine.T_ds, takeoff_v, source="reference", tol=_TOL * 0.1,
                              contact="right_heel,right_toe"))  # fmt: skip
    # double support: the front toe above the floor until it lands at the end, the rear heel
    # above it throughout, the end included (the optimiser's ds_clearance, 1e-8 m tolerance)
    hds = site_heights(problem.biped, ds.qpos, ("left_toe", "right_heel"))
    res.append(checks.clearance(ds.t[1:], np.r_[hds[1:-1].min(axis=1), hds[-1, 1]],
                                source="reference", tol=_TOL * 0.01,
                                contact="left_toe,right_heel"))  # fmt: skip
    heights = site_heights(problem.biped, ss.qpos, ("right_heel", "right_toe")).min(axis=1)
    res.append(checks.clearance(ss.t[1:-1], heights[1:-1], source="reference",
                                contact="right_heel,right_toe"))  # fmt: skip
    out = {"refine": int(len(ss.t) // max(len(gait.evaluation.ss.t) - 1, 1)), "checks": {}}
    for r in res:
        key = r.name
        while key in out["checks"]:
            key += "'"
        out["checks"][key] = {
            k: v
            for k, v in r.to_json().items()
            if k in ("passed", "margin", "worst", "unit", "detail")
        }
    out["passed"] = all(r.passed for r in res)
    out["worst_by_group"] = fine.worst()
    out["cost_fine"] = float(fine.cost)
    out["cost_nodes"] = float(gait.cost)
    return out
