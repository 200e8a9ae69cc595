"""Energy-optimal single support of ``roussel4`` by the three methods of Roussel et al. (1998).

Problem 1 of the paper: given symmetric boundary joint angles (step S = 0.6 m, T = 1 s) and free
boundary velocities, minimise J = int_0^T u^T u dt (4) over the dynamics and the admissible set
Omega_x. The three parameterisations (Problems 2-4):

* ``pctc``: piecewise-constant torques on N = 10 intervals, the state propagated by the paper's
  explicit (Euler) discretisation of the 2n-dimensional state (``integrator="rk4"``: classical
  Runge-Kutta with substeps). Decision variables: U (n x N = 40) and the free initial velocity
  (4); the terminal angles are equality constraints.
* ``polynomial``: hip and swing-foot Cartesian coordinates y = (z_h, x_h, z_f, x_f) as degree
  m = 5 time polynomials (n x m = 20 coefficients p_1..p_m), joint motion by inverse kinematics
  (11)-(13). p_0 is the initial pose and p_m is eliminated by the terminal pose, so the boundary
  angles hold by construction (16 free).
* ``fourier``: joint angles as a_0 + c t + sum_k a_k cos(k w t) + b_k sin(k w t), K = 4,
  w = 2 pi / T (15) (n (2K + 2) = 40 coefficients). a_0 and c follow from the boundary angles
  (exact by construction; 32 free).

Documented choices (the paper gives none): boundary pose = both tips on the ground S apart, hip
midway, both knees flexed by ``knee_bend`` = 0.25 rad (straight knees are singular for the
inverse kinematics of the polynomial method); Omega_x = swing tip at or above the ground at the
interior samples and both knee flexions in [``knee_min``, ``knee_max``] = [0.02, 2.4] rad (no
singular or hyperextended knee, no shank folding through its thigh); the cost of the polynomial
and Fourier methods uses Gauss-Legendre quadrature.
All three minimisations use SLSQP (sequential quadratic programming, like the paper's solver)
with finite-difference gradients.

Each generator returns ``(trajectory, report)``: a `GaitTrajectory` with one single-support phase
on ``left_tip`` whose ``ctrl`` are our motor torques from full inverse dynamics
(`gaitsim.dynamics.inverse_dynamics`, stance tip held), and a JSON-able report.

Size: the three parameterisations of one problem share its setup, its admissible set
Omega_x, the solver wrapper and the packing into a trajectory, and Table I compares them; kept
in one module so the comparison cannot drift apart.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from typing import IO, Any

import numpy as np
import scipy.interpolate
import scipy.optimize

from gaitsim import dynamics, limits, models
from gaitsim.errors import GaitsimError, ModelError
from gaitsim.gaits.roussel_model import DYNAMICS, PinnedRoussel
from gaitsim.trajectory import GaitTrajectory, Phase, Provenance

__all__ = [
    "COLUMNS",
    "METHODS",
    "compare_methods",
    "format_table",
    "write_csv",
    "PAPER_TABLE",
    "Problem",
    "default_problem",
    "generate",
    "generate_fourier",
    "generate_pctc",
    "generate_polynomial",
    "paper_cost",
]

METHODS = ("pctc", "polynomial", "fourier")
INTEGRATORS = ("euler", "rk4")
# Table I of the paper: J in N^2 m^2 s, parameter count, CPU time in s
PAPER_TABLE: dict[str, dict[str, float]] = {
    "pctc": {"J": 2e-4, "H0": 53.2, "params": 40, "cpu": 37.0},
    "polynomial": {"J": 2121.0, "H0": 47.9, "params": 20, "cpu": 137.0},
    "fourier": {"J": 1565.0, "H0": 48.1, "params": 40, "cpu": 451.0},
}
_N_OUT = 201  # samples of the returned trajectory over [0, T]
_N_QUAD = 30  # Gauss-Legendre nodes of the cost of the polynomial / Fourier methods
_N_GRID = 41  # uniform samples where Omega_x is imposed (polynomial / Fourier)
_OMEGA_ABSURD = 1e3  # rad/s: a PCTC propagation this fast has diverged (NaN from here on)
_COST_SCALE = 1e-3  # SLSQP sees J * this (J is O(1e3) N^2 m^2 s)


@dataclasses.dataclass(frozen=True)
class Problem:
    """Problem 1 of the paper for ``roussel4``.

    Attributes:
        step: step length S, m.
        period: single-support duration T, s.
        knee_bend: knee flexion of both legs in the boundary pose, rad (documented choice).
        knee_min: smallest admissible knee flexion, rad (Omega_x: no singular leg).
        knee_max: largest admissible knee flexion, rad (Omega_x: the shank never folds through
            the thigh; 2.4 rad is about the human range).
        clearance: smallest admissible swing-tip height at interior samples, m.
        tip_x: world x of the held stance tip, m (0.3: the hip starts at ``rootx = 0``).
    """

    step: float = 0.6
    period: float = 1.0
    knee_bend: float = 0.25
    knee_min: float = 0.02
    knee_max: float = 2.4
    clearance: float = 0.0
    tip_x: float = 0.3

    def __post_init__(self) -> None:
        for name in ("step", "period", "knee_bend"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0):
                raise ModelError(f"Problem.{name} must be a finite value > 0, got {value!r}")
        # the documented limits of the CLI (gaitsim.limits): a step shorter than two legs, ...
        limits.check("S", self.step, field="Problem.step")
        limits.check("roussel_T", self.period, field="Problem.period")
        limits.check("knee_bend", self.knee_bend, field="Problem.knee_bend")
        if not (np.isfinite(self.knee_min) and 0 <= self.knee_min < self.knee_bend):
            raise ModelError(
                f"Problem.knee_min must be in [0, knee_bend = {self.knee_bend}),"
                f" got {self.knee_min}"
            )
        if not (np.isfinite(self.knee_max) and self.knee_bend < self.knee_max):
            raise ModelError(
                f"Problem.knee_max must be > knee_bend = {self.knee_bend}, got {self.knee_max}"
            )


def default_problem() -> Problem:
    """Returns the paper's problem: S = 0.6 m, T = 1 s, knees flexed 0.25 rad at the ends."""
    return Problem()


@dataclasses.dataclass
class _Setup:
    pinned: PinnedRoussel
    problem: Problem
    theta0: np.ndarray
    theta_t: np.ndarray
    dynamics: str


def _setup(problem: Problem | None, dyn: str) -> _Setup:
    if dyn not in DYNAMICS:
        raise ModelError(f"dynamics must be one of {list(DYNAMICS)}, got {dyn!r}")
    problem = problem or default_problem()
    pinned = PinnedRoussel(models.load_model("roussel4"), tip_x=problem.tip_x)
    th0, tht = pinned.boundary_pose(step=problem.step, knee_bend=problem.knee_bend)
    return _Setup(pinned, problem, th0, tht, dyn)


def _check_int(name: str, value: Any, low: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < low:
        raise ModelError(f"{name} must be an integer >= {low}, got {value!r}")
    return int(value)


def _omega_constraints(s: _Setup, theta: np.ndarray) -> np.ndarray:
    """Omega_x margins (>= 0 admissible) at interior samples theta (n, 4)."""
    inner = theta[1:-1]
    foot = s.pinned.swing_foot(inner)[:, 1] - s.problem.clearance
    knees = inner[:, [1, 3]].ravel()
    return np.concatenate([foot, knees - s.problem.knee_min, s.problem.knee_max - knees])


def _margins(s: _Setup, theta: np.ndarray) -> dict[str, float]:
    inner = theta[1:-1]
    return {
        "min_clearance": float(np.min(s.pinned.swing_foot(inner)[:, 1])),
        "min_knee_flexion": float(np.min(inner[:, [1, 3]])),
        "max_knee_flexion": float(np.max(theta[:, [1, 3]])),
        "boundary_residual": float(
            max(np.max(np.abs(theta[0] - s.theta0)), np.max(np.abs(theta[-1] - s.theta_t)))
        ),
    }


def _solve(
    fun: Callable[[np.ndarray], float],
    x0: np.ndarray,
    *,
    eq: Callable[[np.ndarray], np.ndarray] | None,
    ineq: Callable[[np.ndarray], np.ndarray],
    maxiter: int,
    ftol: float,
) -> scipy.optimize.OptimizeResult:
    cons = [{"type": "ineq", "fun": ineq}]
    if eq is not None:
        cons.append({"type": "eq", "fun": eq})
    return scipy.optimize.minimize(
        fun, x0, method="SLSQP", constraints=cons, options={"maxiter": maxiter, "ftol": ftol}
    )


def _solver_report(res: scipy.optimize.OptimizeResult) -> dict[str, Any]:
    return {
        "success": bool(res.success),
        "status": int(res.status),
        "message": str(res.message),
        "nit": int(res.get("nit", 0)),
        "nfev": int(res.get("nfev", 0)),
    }


# --- piecewise-constant control (Problem 2) ------------------------------------------------------
def _pctc_nodes(
    s: _Setup, omega0: np.ndarray, u: np.ndarray, integrator: str, substeps: int
) -> tuple[np.ndarray, np.ndarray]:
    """Propagates (theta, omega) under piecewise-constant u (N, 4); returns the nodes."""
    n = u.shape[0]
    dt = s.problem.period / n
    f = s.pinned.forward
    th, om = s.theta0.copy(), np.asarray(omega0, float).copy()
    thetas, omegas = [th], [om]
    for k in range(n):
        if not (np.all(np.isfinite(om)) and np.max(np.abs(om)) < _OMEGA_ABSURD):
            thetas += [np.full(4, np.nan)] * (n - k) * (1 if integrator == "euler" else substeps)
            omegas += [np.full(4, np.nan)] * (n - k) * (1 if integrator == "euler" else substeps)
            break
        if integrator == "euler":
            th, om = th + dt * om, om + dt * f(th, om, u[k], model=s.dynamics)
            thetas.append(th)
            omegas.append(om)
            continue
        h = dt / substeps
        for _ in range(substeps):
            k1t, k1o = om, f(th, om, u[k], model=s.dynamics)
            k2t = om + 0.5 * h * k1o
            k2o = f(th + 0.5 * h * k1t, k2t, u[k], model=s.dynamics)
            k3t = om + 0.5 * h * k2o
            k3o = f(th + 0.5 * h * k2t, k3t, u[k], model=s.dynamics)
            k4t = om + h * k3o
            k4o = f(th + h * k3t, k4t, u[k], model=s.dynamics)
            th = th + h / 6 * (k1t + 2 * k2t + 2 * k3t + k4t)
            om = om + h / 6 * (k1o + 2 * k2o + 2 * k3o + k4o)
            thetas.append(th)
            omegas.append(om)
    return np.array(thetas), np.array(omegas)


def _polish_omega0(
    s: _Setup, omega0: np.ndarray, u: np.ndarray, integrator: str, substeps: int
) -> np.ndarray:
    """Newton on the free initial velocity so the terminal angles hold to round-off."""
    w = np.array(omega0, float)
    for _ in range(8):
        r = _pctc_nodes(s, w, u, integrator, substeps)[0][-1] - s.theta_t
        if np.max(np.abs(r)) < 1e-12:
            break
        jac = np.empty((4, 4))
        for j in range(4):
            e = np.zeros(4)
            e[j] = 1e-6
            jac[:, j] = (
                _pctc_nodes(s, w + e, u, integrator, substeps)[0][-1] - s.theta_t - r
            ) / 1e-6
        w = w - np.linalg.solve(jac, r)
    return w


def _pctc(
    s: _Setup, *, intervals: int, integrator: str, substeps: int, maxiter: int
) -> dict[str, Any]:
    if integrator not in INTEGRATORS:
        raise ModelError(f"integrator must be one of {list(INTEGRATORS)}, got {integrator!r}")
    n = _check_int("intervals", intervals, 1)
    substeps = _check_int("substeps", substeps, 1)
    dt = s.problem.period / n
    t_mid = (np.arange(n) + 0.5) * dt
    lin = s.theta0 + np.outer(t_mid / s.problem.period, s.theta_t - s.theta0)
    u0 = s.pinned.gravity_torque(lin)  # gravity compensation along the straight line
    w0 = (s.theta_t - s.theta0) / s.problem.period
    x0 = np.concatenate([w0, u0.ravel()])
    if s.dynamics == "full":  # continuation: start from the simplified-dynamics optimum
        warm = _pctc(
            dataclasses.replace(s, dynamics="simplified"),
            intervals=n,
            integrator=integrator,
            substeps=substeps,
            maxiter=maxiter,
        )
        x0 = np.concatenate([warm["omega0"], warm["controls"].ravel()])

    def unpack(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return x[:4], x[4:].reshape(n, 4)

    def cost(x: np.ndarray) -> float:
        return float(np.sum(unpack(x)[1] ** 2) * dt * _COST_SCALE)

    cache: dict[bytes, np.ndarray] = {}

    def nodes(x: np.ndarray) -> np.ndarray:
        key = x.tobytes()
        if key not in cache:
            cache.clear()
            cache[key] = _pctc_nodes(s, *unpack(x), integrator, substeps)[0]
        return cache[key]

    res = _solve(
        cost,
        x0,
        eq=lambda x: nodes(x)[-1] - s.theta_t,
        ineq=lambda x: _omega_constraints(s, nodes(x)),
        maxiter=maxiter,
        ftol=1e-14,
    )
    omega0, u = unpack(res.x)
    omega0 = _polish_omega0(s, omega0, u, integrator, substeps)
    theta, omega = _pctc_nodes(s, omega0, u, integrator, substeps)
    if not np.all(np.isfinite(theta)):
        raise GaitsimError(
            f"pctc propagation diverged under {s.dynamics} dynamics with {integrator};"
            " try integrator='rk4' or more substeps"
        )
    t_nodes = np.linspace(0.0, s.problem.period, theta.shape[0])
    spline = scipy.interpolate.CubicHermiteSpline(t_nodes, theta, omega)
    t = np.linspace(0.0, s.problem.period, _N_OUT)
    idx = np.minimum((t / dt).astype(int), n - 1)
    return {
        "t": t,
        "theta": spline(t),
        "omega": spline(t, 1),
        "alpha": spline(t, 2),
        "u": u[idx],
        "J": float(np.sum(u**2) * dt),
        "omega0": omega0,
        "node_theta": theta,
        "controls": u,
        "n_params": 4 * n,
        "n_free": 4 * n + 4,
        "solver": _solver_report(res),
        "options": {"intervals": n, "integrator": integrator, "substeps": substeps},
    }


# --- polynomial (Problem 3) ----------------------------------------------------------------------
def _cartesian(pinned: PinnedRoussel, theta: np.ndarray) -> np.ndarray:
    """Y = (z_h, x_h, z_f, x_f) (..., 4) of the pinned biped, m."""
    h, f = pinned.hip(theta), pinned.swing_foot(theta)
    return np.stack([h[..., 1], h[..., 0], f[..., 1], f[..., 0]], axis=-1)


def _poly_eval(coef: np.ndarray, t: np.ndarray, deriv: int) -> np.ndarray:
    """Evaluates sum_j coef[j] t^j (j = 0..m) or its derivative, coef (m + 1, 4) -> (nt, 4)."""
    out = np.zeros((t.size, coef.shape[1]))
    for j in range(deriv, coef.shape[0]):
        factor = np.prod(np.arange(j - deriv + 1, j + 1)) if deriv else 1.0
        out += np.outer(factor * t ** (j - deriv), coef[j])
    return out


def _leg_jacobian(pinned: PinnedRoussel, a_t: np.ndarray, a_s: np.ndarray) -> np.ndarray:
    """d(hip - foot)/d(a_t, a_s), (n, 2, 2)."""
    lt, ls = pinned.l_thigh, pinned.l_shank
    j = np.empty((a_t.size, 2, 2))
    j[:, 0, 0], j[:, 0, 1] = lt * np.cos(a_t), ls * np.cos(a_s)
    j[:, 1, 0], j[:, 1, 1] = -lt * np.sin(a_t), -ls * np.sin(a_s)
    return j


def _leg_rates(
    pinned: PinnedRoussel,
    a_t: np.ndarray,
    a_s: np.ndarray,
    v: np.ndarray,
    vd: np.ndarray,
    vdd: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Angle rates (11) of one leg from the hip-minus-foot vector's rates, (n, 2) each."""
    jac = _leg_jacobian(pinned, a_t, a_s)
    rate = np.linalg.solve(jac, vd[..., None])[..., 0]
    lt, ls = pinned.l_thigh, pinned.l_shank
    # v_dd = J a_dd + (-lt sin a_t at^2 - ls sin a_s as^2, -lt cos a_t at^2 - ls cos a_s as^2)
    quad = np.stack(
        [
            -lt * np.sin(a_t) * rate[:, 0] ** 2 - ls * np.sin(a_s) * rate[:, 1] ** 2,
            -lt * np.cos(a_t) * rate[:, 0] ** 2 - ls * np.cos(a_s) * rate[:, 1] ** 2,
        ],
        axis=-1,
    )
    acc = np.linalg.solve(jac, (vdd - quad)[..., None])[..., 0]
    return rate, acc


def _poly_motion(
    s: _Setup, free: np.ndarray, m: int, t: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Joint motion of the polynomial method at times t: (theta, omega, alpha, reach margin)."""
    y0 = _cartesian(s.pinned, s.theta0)
    yt = _cartesian(s.pinned, s.theta_t)
    period = s.problem.period
    coef = np.zeros((m + 1, 4))
    coef[0] = y0
    coef[1:m] = free.reshape(m - 1, 4)
    coef[m] = (yt - y0 - sum(coef[j] * period**j for j in range(1, m))) / period**m
    y, yd, ydd = (_poly_eval(coef, t, k) for k in range(3))
    tip = np.array([s.problem.tip_x, 0.0])
    hip, hip_d, hip_dd = y[:, [1, 0]], yd[:, [1, 0]], ydd[:, [1, 0]]
    foot, foot_d, foot_dd = y[:, [3, 2]], yd[:, [3, 2]], ydd[:, [3, 2]]
    a_st_t, a_st_s, r_st = s.pinned.leg_ik(hip - tip)
    a_sw_t, a_sw_s, r_sw = s.pinned.leg_ik(hip - foot)
    st_rate, st_acc = _leg_rates(s.pinned, a_st_t, a_st_s, hip - tip, hip_d, hip_dd)
    sw_rate, sw_acc = _leg_rates(
        s.pinned, a_sw_t, a_sw_s, hip - foot, hip_d - foot_d, hip_dd - foot_dd
    )
    a = np.stack([a_st_s, a_st_t, a_sw_t, a_sw_s], axis=-1)
    ad = np.stack([st_rate[:, 1], st_rate[:, 0], sw_rate[:, 0], sw_rate[:, 1]], axis=-1)
    add = np.stack([st_acc[:, 1], st_acc[:, 0], sw_acc[:, 0], sw_acc[:, 1]], axis=-1)
    p = s.pinned
    return p.theta_from_abs(a), p.theta_from_abs(ad), p.theta_from_abs(add), np.minimum(r_st, r_sw)


def _polynomial_initial(s: _Setup, m: int) -> np.ndarray:
    """Straight-line hip and foot plus a 5 cm foot-lift bump t^2 (T - t)^2."""
    y0, yt = _cartesian(s.pinned, s.theta0), _cartesian(s.pinned, s.theta_t)
    period = s.problem.period
    coef = np.zeros((m + 1, 4))
    coef[1] = (yt - y0) / period
    lift = 0.05 * 16 / period**4
    coef[2, 2] += lift * period**2
    coef[3, 2] += -2 * lift * period
    coef[4, 2] += lift
    return coef[1:m].ravel()


# --- Fourier (Problem 4) -------------------------------------------------------------------------
def _fourier_motion(
    s: _Setup, free: np.ndarray, k_max: int, t: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """theta, omega, alpha (nt, 4) of (15); free = (a_1..a_K, b_1..b_K) rows of (4,)."""
    period = s.problem.period
    w = 2 * np.pi / period
    ab = free.reshape(2 * k_max, 4)
    a, b = ab[:k_max], ab[k_max:]
    c = (s.theta_t - s.theta0) / period
    a0 = s.theta0 - a.sum(axis=0)
    k = np.arange(1, k_max + 1)
    ph = np.outer(t, k * w)  # (nt, K)
    cos, sin = np.cos(ph), np.sin(ph)
    theta = a0 + np.outer(t, c) + cos @ a + sin @ b
    omega = c + (-sin * (k * w)) @ a + (cos * (k * w)) @ b
    alpha = (-cos * (k * w) ** 2) @ a + (-sin * (k * w) ** 2) @ b
    return theta, omega, alpha


def _fourier_initial(s: _Setup, k_max: int) -> np.ndarray:
    """Straight line in joint space plus a swing-knee flexion bump (foot clear of the floor)."""
    free = np.zeros((2 * k_max, 4))
    free[0, 3] = -0.3  # a_1 of the swing knee: 0.3 (1 - cos w t) extra flexion
    return free.ravel()


def _shape_method(s: _Setup, method: str, order: int, maxiter: int) -> dict[str, Any]:
    period = s.problem.period
    nodes, weights = np.polynomial.legendre.leggauss(_N_QUAD)
    tq = 0.5 * period * (nodes + 1.0)
    wq = 0.5 * period * weights
    tg = np.linspace(0.0, period, _N_GRID)
    if method == "polynomial":
        m = _check_int("order", order, 2)
        x0 = _polynomial_initial(s, m)

        def motion(x: np.ndarray, t: np.ndarray) -> tuple[np.ndarray, ...]:
            return _poly_motion(s, x, m, t)

        n_params = 4 * m
    else:
        k_max = _check_int("harmonics", order, 1)
        x0 = _fourier_initial(s, k_max)

        def motion(x: np.ndarray, t: np.ndarray) -> tuple[np.ndarray, ...]:
            return _fourier_motion(s, x, k_max, t)

        n_params = 4 * (2 * k_max + 2)

    def cost_of(x: np.ndarray) -> float:
        th, om, al = motion(x, tq)[:3]
        u = s.pinned.inverse(th, om, al, model=s.dynamics)
        return float(np.sum(wq * np.sum(u**2, axis=1)))

    def ineq(x: np.ndarray) -> np.ndarray:
        out = motion(x, tg)
        margins = [_omega_constraints(s, out[0])]
        if len(out) == 4:  # reach margin of the inverse kinematics (no straight, singular leg)
            margins.append(out[3][1:-1] - 1e-3)
        return np.concatenate(margins)

    res = _solve(
        lambda x: cost_of(x) * _COST_SCALE, x0, eq=None, ineq=ineq, maxiter=maxiter, ftol=1e-10
    )
    t = np.linspace(0.0, period, _N_OUT)
    th, om, al = motion(res.x, t)[:3]
    return {
        "t": t,
        "theta": th,
        "omega": om,
        "alpha": al,
        "u": s.pinned.inverse(th, om, al, model=s.dynamics),
        "J": cost_of(res.x),
        "omega0": om[0],
        "coefficients": res.x,
        "n_params": n_params,
        "n_free": int(res.x.size),
        "solver": _solver_report(res),
        "options": {"order" if method == "polynomial" else "harmonics": int(order)},
    }


# --- packing -------------------------------------------------------------------------------------
def _trajectory(
    s: _Setup, sol: dict[str, Any], method: str, report: dict[str, Any]
) -> GaitTrajectory:
    p = s.pinned
    biped = p.biped
    qpos, qvel, qacc = p.mujoco_state(sol["theta"], sol["omega"], sol["alpha"])
    ctrl = np.empty((qpos.shape[0], biped.nu))
    force = np.empty((qpos.shape[0], 2))
    for i in range(qpos.shape[0]):
        inv = dynamics.inverse_dynamics(
            biped, dynamics.state(biped, qpos[i], qvel[i]), qacc[i], ("left_tip",)
        )
        ctrl[i], force[i] = inv.ctrl, inv.forces[0]
    report["motor_torques_max"] = float(np.max(np.abs(ctrl)))
    report["min_normal_force"] = float(np.min(force[:, 1]))
    report["max_friction_ratio"] = float(
        np.max(np.abs(force[:, 0]) / np.maximum(force[:, 1], 1e-9))
    )
    costs = {k: report[k] for k in ("J", "J_along_full", "J_along") if k in report}
    return GaitTrajectory.from_biped(
        biped,
        t=sol["t"],
        qpos=qpos,
        qvel=qvel,
        qacc=qacc,
        ctrl=ctrl,
        phases=(Phase(0.0, s.problem.period, "single_support", ("left_tip",)),),
        contact_forces={"left_tip": force, "right_tip": np.zeros_like(force)},
        provenance=Provenance(
            generator=f"roussel_{method}",
            parameters={
                **dataclasses.asdict(s.problem),
                "dynamics": s.dynamics,
                **sol["options"],
            },
            costs=costs,
            solver=dict(report["solver"]),
        ),
    )


def _quad(t: np.ndarray, u: np.ndarray) -> float:
    return float(np.trapezoid(np.sum(u**2, axis=1), t))


def paper_cost(t: np.ndarray, ctrl: np.ndarray) -> float:
    """The paper's cost J (eq. 4) of applied actuator torques ``ctrl`` (N, nu) at times ``t``."""
    return _quad(t, PinnedRoussel.paper_torques(ctrl))


def generate(
    method: str,
    *,
    dynamics: str = "simplified",
    problem: Problem | None = None,
    intervals: int = 10,
    integrator: str = "euler",
    substeps: int = 4,
    order: int = 5,
    harmonics: int = 4,
    maxiter: int = 300,
    verdict: Callable[[GaitTrajectory], dict[str, Any]] | None = None,
    log: IO[str] | None = None,
) -> tuple[GaitTrajectory, dict[str, Any]]:
    """Solves Problem 1 by one of the paper's methods.

    Args:
        method: ``"pctc"``, ``"polynomial"`` or ``"fourier"``.
        dynamics: ``"simplified"`` (paper's (2)) or ``"full"`` (MJCF multibody, tip held).
        problem: the boundary problem; default `default_problem`.
        intervals: N of the piecewise-constant method.
        integrator: ``"euler"`` (the paper's explicit discretisation) or ``"rk4"``.
        substeps: RK4 substeps per interval.
        order: polynomial order m.
        harmonics: Fourier order K.
        maxiter: SLSQP iteration limit.
        verdict: a physics verdict of the step (e.g. the app's
            `gaitsim.app.pipelines.roussel_verdict`), stored as ``report["replay"]``; None: none.
        log: stream for one progress line, or None.

    Returns:
        ``(trajectory, report)``. The report holds ``J`` (the method's cost under its dynamics,
        N^2 m^2 s), ``J_along`` (trapezoid quadrature of the same dynamics' inverse torques along
        the returned continuous motion: for ``pctc`` it differs from ``J`` by the discretisation
        error), ``J_along_full`` (the same with the full dynamics), ``H0`` (kinetic plus potential
        energy at t = 0 above standing, J), ``T0`` (kinetic), ``n_params`` (paper count),
        ``n_free`` (decision variables), ``cpu_time`` and ``wall_time`` (s), Omega_x ``margins``,
        ``solver``, the samples ``t`` (n,) and ``u`` (n, 4) of the method's torques, and
        ``replay`` when requested.

    Raises:
        ModelError: unknown method, dynamics or integrator; bad orders or problem.
        GaitsimError: the piecewise-constant propagation diverged (NaN states).
    """
    if method not in METHODS:
        raise ModelError(f"method must be one of {list(METHODS)}, got {method!r}")
    cpu0, wall0 = time.process_time(), time.perf_counter()
    s = _setup(problem, dynamics)
    if method == "pctc":
        sol = _pctc(
            s, intervals=intervals, integrator=integrator, substeps=substeps, maxiter=maxiter
        )
    else:
        sol = _shape_method(s, method, order if method == "polynomial" else harmonics, maxiter)
    cpu, wall = time.process_time() - cpu0, time.perf_counter() - wall0
    p = s.pinned
    t, th, om, al = sol["t"], sol["theta"], sol["omega"], sol["alpha"]
    kin0 = p.kinetic_energy(th[0], om[0], model=dynamics)
    report: dict[str, Any] = {
        "method": method,
        "dynamics": dynamics,
        "J": sol["J"],
        "J_along": _quad(t, p.inverse(th, om, al, model=dynamics)),
        "J_along_full": _quad(t, p.inverse(th, om, al, model="full")),
        "H0": kin0 + float(p.potential_energy(th[0])),
        "T0": kin0,
        "n_params": sol["n_params"],
        "n_free": sol["n_free"],
        "cpu_time": cpu,
        "wall_time": wall,
        "margins": _margins(s, th),
        "solver": sol["solver"],
        "options": sol["options"],
        "omega0": [float(v) for v in sol["omega0"]],
        "theta0": [float(v) for v in s.theta0],
        "thetaT": [float(v) for v in s.theta_t],
        "t": t,
        "u": sol["u"],
        "theta": th,
    }
    if method == "pctc":
        report["node_theta"] = sol["node_theta"]
        report["controls"] = sol["controls"]
    traj = _trajectory(s, sol, method, report)
    if verdict is not None:
        report["replay"] = verdict(traj)
    if log is not None:
        print(
            f"{method:<10} {dynamics:<10} J = {report['J']:.4g}  cpu {cpu:.2f} s"
            f"  ({report['solver']['message']})",
            file=log,
        )
    return traj, report


def generate_pctc(**kwargs: Any) -> tuple[GaitTrajectory, dict[str, Any]]:
    """Piecewise-constant control, N intervals (`generate` with ``method="pctc"``)."""
    return generate("pctc", **kwargs)


def generate_polynomial(**kwargs: Any) -> tuple[GaitTrajectory, dict[str, Any]]:
    """Cartesian polynomials of order m through IK (`generate` with ``method="polynomial"``)."""
    return generate("polynomial", **kwargs)


def generate_fourier(**kwargs: Any) -> tuple[GaitTrajectory, dict[str, Any]]:
    """Joint Fourier series, K harmonics plus a linear term (`generate` with ``"fourier"``)."""
    return generate("fourier", **kwargs)


# --- Table I -------------------------------------------------------------------------------------
COLUMNS = (
    "method",
    "dynamics",
    "J",
    "J_paper",
    "H0",
    "n_params",
    "n_params_paper",
    "n_free",
    "cpu_s",
    "cpu_paper_s",
    "cpu_ratio",
    "J_along_full",
    "replay_passed",
    "replay_failed",
    "replay_cause",
    "replay_ff_cause",
    "replay_wbc_cause",
    "replay_wbcs_cause",
)
#: the verdict-class columns (a controller's cause of failure, "" where the step holds)
CAUSE_COLUMNS = ("replay_cause", "replay_ff_cause", "replay_wbc_cause", "replay_wbcs_cause")


def compare_methods(
    *,
    dynamics: str = "simplified",
    quick: bool = False,
    verdict: Callable[[GaitTrajectory], dict[str, Any]] | None = None,
    problem: Problem | None = None,
    integrator: str | None = None,
    log: IO[str] | None = None,
) -> list[dict[str, Any]]:
    """Runs the three methods and returns Table I rows beside the paper's numbers.

    Args:
        dynamics: ``"simplified"`` or ``"full"``.
        quick: small iteration limits (for tests and notebooks; the optimum is not converged).
        verdict: the physics verdict of each optimum (see `generate`); None: none.
        problem: the boundary problem; default `default_problem`.
        integrator: PCTC integrator; default the paper's ``"euler"`` for the simplified
            dynamics and ``"rk4"`` (2 substeps) for the full dynamics, where the explicit Euler
            step of 0.1 s diverges.
        log: progress stream, or None.

    Returns:
        One row per method with the keys of `COLUMNS` (``cpu_ratio`` = ours / paper's).
    """
    maxiter = 25 if quick else 300
    if integrator is None:
        integrator = "euler" if dynamics == "simplified" else "rk4"
    rows = []
    for method in METHODS:
        paper = PAPER_TABLE[method]
        try:
            _, rep = generate(
                method,
                dynamics=dynamics,
                problem=problem,
                maxiter=maxiter,
                integrator=integrator,
                substeps=2,
                verdict=verdict,
                log=log,
            )
        except GaitsimError as exc:  # a diverged solve is a result row, not a crash
            nan = float("nan")
            rows.append(
                {
                    **dict.fromkeys(COLUMNS, nan),
                    "method": method,
                    "dynamics": dynamics,
                    "J_paper": paper["J"],
                    "n_params": 0,
                    "n_params_paper": int(paper["params"]),
                    "n_free": 0,
                    "cpu_paper_s": paper["cpu"],
                    "replay_passed": False,
                    "replay_failed": f"solver: {exc}",
                    **dict.fromkeys(CAUSE_COLUMNS, ""),
                }
            )
            continue
        physics = rep.get("replay", {})
        per = {}
        for fields in physics.get("controllers", {}).values():
            per.update({k: v for k, v in fields.items() if k.endswith("_cause")})
        rows.append(
            {
                "method": method,
                "dynamics": dynamics,
                "J": rep["J"],
                "J_paper": paper["J"],
                "H0": rep["H0"],
                "n_params": rep["n_params"],
                "n_params_paper": int(paper["params"]),
                "n_free": rep["n_free"],
                "cpu_s": rep["cpu_time"],
                "cpu_paper_s": paper["cpu"],
                "cpu_ratio": rep["cpu_time"] / paper["cpu"],
                "J_along_full": rep["J_along_full"],
                "replay_passed": physics.get("passed", ""),
                "replay_failed": ";".join(physics.get("failed", [])),
                **{c: per.get(c, "") if physics else "" for c in CAUSE_COLUMNS},
            }
        )
    return rows


def format_table(rows: list[dict[str, Any]]) -> str:
    """Returns Table I (ours beside the paper's) as fixed-width text, one line per method."""
    head = (
        f"{'method':<11}{'dyn':<11}{'J':>11}{'J paper':>10}{'H0 J':>8}{'par':>5}{'paper':>6}"
        f"{'free':>5}{'CPU s':>8}{'paper':>7}{'ratio':>8}{'J full':>11}  physics"
    )
    lines = [head, "-" * len(head)]
    for r in rows:
        verdict = r["replay_passed"]
        verdict = (
            "-" if verdict == "" else ("survives" if verdict else f"fails: {r['replay_failed']}")
        )
        ran = r.get("replay_passed", "") != "" and not str(r["replay_failed"]).startswith("solver")
        if ran:
            causes = [r.get(c, "") or "holds" for c in CAUSE_COLUMNS]
            verdict += " [CT/FF/WBC/WBC-soft: " + "/".join(causes) + "]"
        lines.append(
            f"{r['method']:<11}{r['dynamics']:<11}{r['J']:>11.4g}{r['J_paper']:>10.4g}"
            f"{r['H0']:>8.1f}{r['n_params']:>5d}{r['n_params_paper']:>6d}{r['n_free']:>5d}"
            f"{r['cpu_s']:>8.2f}{r['cpu_paper_s']:>7.0f}{r['cpu_ratio']:>8.4f}"
            f"{r['J_along_full']:>11.4g}  {verdict}"
        )
    return "\n".join(lines)


def write_csv(rows: list[dict[str, Any]], path: str) -> None:
    """Writes Table I rows to a CSV file with the `COLUMNS` header."""
    import csv

    with open(path, "w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=list(COLUMNS))
        writer.writeheader()
        for r in rows:
            writer.writerow({k: r[k] for k in COLUMNS})
