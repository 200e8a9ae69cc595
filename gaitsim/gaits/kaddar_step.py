"""Kinematics of one kaddar9 step: cubic joint motion, closed chains, phases (Kaddar §2.2, §3.1).

One step with stance foot 1 = ``left`` and foot 2 = ``right``:

* double support ``[0, T_ds]``: foot 1 rotates on its heel, foot 2 on its toe (both pinned);
* toe impact of foot 1 at ``T_ds`` (flat contact, eqs 3-5), foot 2 takes off;
* single support ``[T_ds, T]`` on the flat foot 1, heel still at the same point;
* impactless heel landing of foot 2 at ``T``, ``d`` ahead of where foot 1's heel is.

The motion is written in *chain coordinates*, absolute link angles (rad, gaitsim's signs: a
positive angle swings a leg link's distal end backward and turns a foot toe-down)::

    phi1, phi2   feet 1 and 2
    a1, a2       shin 1, thigh 1 (stance leg)
    a3           trunk
    a4, a5       thigh 2, shin 2
    a6, a7       shoulders (relative to the trunk, as MuJoCo's hinges), absent with bound arms

The hip position follows from foot 1's heel and the stance leg; the swing leg's (a4, a5) follow
from a two-link closure wherever foot 2's position is imposed (double support: its toe pinned;
the end of the step: its heel on the landing point with zero velocity). Velocities and
accelerations of the closures are exact (analytic derivatives), so the samples satisfy the
contact constraints J qacc + Jdot qvel = 0 to rounding.

Geometry: foot 1's ankle, once flat, is at x = 0; its heel at x = -l_p; foot 2's toe, pinned in
double support, at x = l_d - d (foot 2 lay flat with its ankle at x = -d); foot 2 lands with its
heel at x = d - l_p.
"""

from __future__ import annotations

import dataclasses
import functools

import numpy as np

from gaitsim import params

__all__ = [
    "CHAIN",
    "Closure",
    "Geometry",
    "KinematicError",
    "hermite",
    "hip_motion",
    "leg_closure",
    "rotate",
]

# |cos| bound of the knee half-angle: keeps the closure Jacobian regular out of reach. It must
# stay inactive wherever the knee is bent by the optimiser's knee_min (0.05 rad: 1 - cos 0.025
# = 3.1e-4): a bound of 1e-3 was active there, left the rear toe 0.5 mm above the floor in
# double support, and no soft-contact replay could load it.
_CLAMP = 1e-7
CHAIN = ("phi1", "phi2", "a1", "a2", "a3", "a4", "a5", "a6", "a7")


class KinematicError(ValueError):
    """The swing leg cannot reach the imposed foot position (the two-link closure fails)."""


@dataclasses.dataclass(frozen=True)
class Geometry:
    """Lengths of the kaddar9 chain (Kaddar et al. 2015, Table 1), m."""

    shin: float
    thigh: float
    l_p: float
    l_d: float
    h_p: float
    hip_height0: float  # trunk body height at qpos = 0 (the standing pose)

    @classmethod
    @functools.cache
    def kaddar9(cls) -> Geometry:
        """The lengths of Table 1 (mjcf/kaddar9/README.md, "Parameters")."""
        p = params.KADDAR9
        h_p = p["h_p"].value
        shin, thigh = p["l_tibia"].value, p["l_femur"].value
        return cls(shin, thigh, p["l_p"].value, p["l_d"].value, h_p, h_p + shin + thigh)

    @property
    def heel(self) -> np.ndarray:
        """Heel point in the foot frame (x, z) from the ankle."""
        return np.array([-self.l_p, -self.h_p])

    @property
    def toe(self) -> np.ndarray:
        """Toe point in the foot frame (x, z) from the ankle."""
        return np.array([self.l_d, -self.h_p])


def hermite(
    t: np.ndarray, duration: float, p0: np.ndarray, v0: np.ndarray, p1: np.ndarray, v1: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Cubic (7) with the boundary positions and velocities: values, rates, accelerations.

    Args:
        t: times from the phase start, (N,), s.
        duration: phase duration, s.
        p0: positions at the start, (m,).
        v0: rates at the start, (m,).
        p1: positions at the end, (m,).
        v1: rates at the end, (m,).

    Returns:
        ``(q, qd, qdd)``, each (N, m).
    """
    s = np.asarray(t, float)[:, None] / duration
    h = duration
    dp = p1 - p0
    a2 = 3 * dp - h * (2 * v0 + v1)  # q = p0 + h v0 s + a2 s^2 + a3 s^3
    a3 = -2 * dp + h * (v0 + v1)
    q = p0 + h * v0 * s + a2 * s**2 + a3 * s**3
    qd = v0 + (2 * a2 * s + 3 * a3 * s**2) / h
    qdd = (2 * a2 + 6 * a3 * s) / h**2
    return q, qd, qdd


def rotate(angle: np.ndarray, vec: np.ndarray) -> np.ndarray:
    """World (x, z) of a body-frame vector ``vec`` (2,) on a link at ``angle`` (N,): (N, 2)."""
    c, s = np.cos(angle), np.sin(angle)
    return np.stack([vec[0] * c + vec[1] * s, -vec[0] * s + vec[1] * c], axis=-1)


def _term(angle, rate, acc, vec):
    """Position, velocity and acceleration of R(angle) vec, each (N, 2)."""
    perp = np.array([vec[1], -vec[0]])  # d/dangle R(angle) vec = R(angle) perp
    p = rotate(angle, vec)
    dp = rotate(angle, perp)
    return p, dp * rate[:, None], dp * acc[:, None] - p * (rate**2)[:, None]


def hip_motion(
    geo: Geometry,
    heel1_x: float,
    q: dict[str, np.ndarray],
    qd: dict[str, np.ndarray],
    qdd: dict[str, np.ndarray],
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Hip position, velocity, acceleration (N, 2) from foot 1's pinned heel and the stance leg."""
    link = np.array([0.0, -1.0])
    pos = np.zeros((len(q["a1"]), 2))
    pos[:, 0] = heel1_x
    vel, acc = np.zeros_like(pos), np.zeros_like(pos)
    for name, vec in (("phi1", geo.heel), ("a1", geo.shin * link), ("a2", geo.thigh * link)):
        p, v, a = _term(q[name], qd[name], qdd[name], vec)
        pos -= p
        vel -= v
        acc -= a
    return pos, vel, acc


@dataclasses.dataclass(frozen=True)
class Closure:
    """Swing-leg angles from a two-link closure: values, rates, accelerations, margin."""

    a4: np.ndarray
    a5: np.ndarray
    a4d: np.ndarray
    a5d: np.ndarray
    a4dd: np.ndarray
    a5dd: np.ndarray
    reach: np.ndarray  # 1 - |ankle - hip| / (thigh + shin): > 0 while the knee is bent


def leg_closure(
    geo: Geometry,
    hip: tuple[np.ndarray, np.ndarray, np.ndarray],
    ankle: tuple[np.ndarray, np.ndarray, np.ndarray],
    *,
    strict: bool = False,
) -> Closure:
    """Thigh and shin angles (a4, a5) that join ``hip`` to ``ankle`` (each (pos, vel, acc)).

    The knee bends forward (a5 >= a4, knee flexion a5 - a4 >= 0). Out of reach, `Closure.reach`
    is negative and the angles are those of the nearly straight leg (an optimiser sees the
    violation as a constraint); ``strict=True`` raises `KinematicError` instead.
    """
    (ph, vh, ah), (pa, va, aa) = hip, ankle
    w = pa - ph
    r = np.hypot(w[:, 0], w[:, 1])
    lt, ls = geo.thigh, geo.shin
    reach = 1.0 - r / (lt + ls)
    cos_b = (lt**2 + r**2 - ls**2) / (2 * lt * r)  # angle between thigh and hip->ankle
    if strict and (np.any(np.abs(cos_b) >= 1.0) or np.any(reach <= 0)):
        raise KinematicError(
            f"swing leg out of reach: |ankle - hip| up to {r.max():.4f} m,"
            f" legs {lt + ls:.4f} m long"
        )
    cos_b = np.clip(cos_b, -1.0 + _CLAMP, 1.0 - _CLAMP)  # out of reach: reported by `reach`
    alpha = np.arctan2(-w[:, 0], -w[:, 1])  # w = r (-sin alpha, -cos alpha)
    beta = np.arccos(cos_b)
    a4 = alpha - beta  # knee ahead of the hip-ankle line
    kx, kz = ph[:, 0] - lt * np.sin(a4), ph[:, 1] - lt * np.cos(a4)
    a5 = np.arctan2(-(pa[:, 0] - kx), -(pa[:, 1] - kz))
    # rates: L4 (cos a4, -sin a4) a4d + L5 (cos a5, -sin a5) a5d = -(w')  (w = -L4 u4 - L5 u5)
    jac = np.empty((len(r), 2, 2))
    jac[:, 0, 0], jac[:, 1, 0] = lt * np.cos(a4), -lt * np.sin(a4)
    jac[:, 0, 1], jac[:, 1, 1] = ls * np.cos(a5), -ls * np.sin(a5)
    wd = va - vh
    rates = np.linalg.solve(jac, -wd[..., None])[..., 0]
    a4d, a5d = rates[:, 0], rates[:, 1]
    wdd = aa - ah
    centripetal = np.stack(
        [
            lt * np.sin(a4) * a4d**2 + ls * np.sin(a5) * a5d**2,
            lt * np.cos(a4) * a4d**2 + ls * np.cos(a5) * a5d**2,
        ],
        axis=-1,
    )
    accs = np.linalg.solve(jac, (-wdd + centripetal)[..., None])[..., 0]
    return Closure(a4, a5, a4d, a5d, accs[:, 0], accs[:, 1], reach)


def ankle_from_point(
    geo: Geometry,
    base_x: float,
    angle: tuple[np.ndarray, np.ndarray, np.ndarray],
    point: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Ankle (pos, vel, acc) of a foot pivoting with ``point`` pinned at (base_x, 0)."""
    p, v, a = _term(angle[0], angle[1], angle[2], point)
    pos = -p
    pos[:, 0] += base_x
    return pos, -v, -a


def point_motion(
    ankle: tuple[np.ndarray, np.ndarray, np.ndarray],
    angle: tuple[np.ndarray, np.ndarray, np.ndarray],
    point: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A foot point's (pos, vel, acc) from its ankle's and the foot angle's motion."""
    p, v, a = _term(angle[0], angle[1], angle[2], point)
    return ankle[0] + p, ankle[1] + v, ankle[2] + a


def swing_ankle(
    geo: Geometry,
    hip: tuple[np.ndarray, np.ndarray, np.ndarray],
    thigh: tuple[np.ndarray, np.ndarray, np.ndarray],
    shin: tuple[np.ndarray, np.ndarray, np.ndarray],
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Swing ankle (pos, vel, acc) from the hip and the swing thigh and shin angles."""
    link = np.array([0.0, -1.0])
    pos, vel, acc = (np.array(x, float) for x in hip)
    for ang, length in ((thigh, geo.thigh), (shin, geo.shin)):
        p, v, a = _term(ang[0], ang[1], ang[2], length * link)
        pos, vel, acc = pos + p, vel + v, acc + a
    return pos, vel, acc


def to_qpos(
    geo: Geometry,
    chain: dict[str, np.ndarray],
    hip: np.ndarray,
    *,
    arms: bool,
) -> np.ndarray:
    """MuJoCo (qpos, qvel or qacc) rows (N, nq) from chain values and the hip's (N, 2).

    The same linear map serves positions, rates and accelerations (pass the rates and the hip
    velocity, ...); for positions the hip height is taken from the standing pose's height by
    the caller (``hip[:, 1] - hip_height0``).
    """
    c = chain
    cols = [
        hip[:, 0],
        hip[:, 1],
        c["a3"],
        c["a2"] - c["a3"],  # left_hip
        c["a1"] - c["a2"],  # left_knee
        c["phi1"] - c["a1"],  # left_ankle
        c["a4"] - c["a3"],  # right_hip
        c["a5"] - c["a4"],  # right_knee
        c["phi2"] - c["a5"],  # right_ankle
    ]
    if arms:
        cols += [c["a6"], c["a7"]]
    return np.stack(cols, axis=-1)


def from_qpos(q: np.ndarray, *, arms: bool) -> dict[str, np.ndarray]:
    """Chain values from MuJoCo rows (N, nq) of positions, rates or accelerations."""
    q = np.atleast_2d(q)
    a3 = q[:, 2]
    a2 = a3 + q[:, 3]
    a1 = a2 + q[:, 4]
    a4 = a3 + q[:, 6]
    a5 = a4 + q[:, 7]
    out = {
        "a3": a3,
        "a2": a2,
        "a1": a1,
        "phi1": a1 + q[:, 5],
        "a4": a4,
        "a5": a5,
        "phi2": a5 + q[:, 8],
    }
    if arms:
        out["a6"], out["a7"] = q[:, 9], q[:, 10]
    return out
