"""Contact and tracking conditions of a gait, applied to the reference and to a simulated run.

Every check is a pure function over arrays (so the same code judges the model-based reference
and the measured physics) and returns a `CheckResult`: name, source (``"reference"`` or
``"simulation"``), step, passed, worst value, margin (>= 0 when the condition holds, in the
check's unit), tolerance, time of worst, and a detail string. Near-zero violations are reported
as they are; the tolerance says how much is forgiven and why.

Conditions (paper, equation): unilateral (Aoustin III, Kaddar 13), friction cone (Kaddar
13, continuous and impulsive), ZMP (Kaddar 14), take-off (Aoustin III-B, Kaddar 15), clearance
(Aoustin III-A, Kaddar 16), limits (Kaddar 17-18), no slip and tracking (physics only).
"""

from __future__ import annotations

import dataclasses
import math
import re
from collections.abc import Sequence
from typing import Any

import numpy as np

__all__ = [
    "CheckResult",
    "clearance",
    "fall",
    "friction_cone",
    "impulsive_friction",
    "impulsive_unilateral",
    "limits",
    "model_limits",
    "no_slip",
    "slip_path",
    "slip_split",
    "summarize",
    "takeoff",
    "tracking",
    "unilateral",
    "zmp",
]


@dataclasses.dataclass(frozen=True)
class CheckResult:
    """The verdict of one condition over one step (or a whole run when ``step`` is None)."""

    name: str
    source: str
    step: int | None
    passed: bool
    worst: float
    margin: float
    tolerance: float
    time: float | None
    unit: str
    detail: str = ""

    def to_json(self) -> dict[str, Any]:
        """Returns the result as JSON data (non-finite numbers as strings)."""
        out = dataclasses.asdict(self)
        out["passed"] = bool(out["passed"])
        for key in ("worst", "margin", "tolerance", "time"):
            v = out[key]
            if v is not None:
                v = float(v)
                out[key] = v if math.isfinite(v) else str(v)
        return out


def _result(
    name, source, step, margin_series, t, tol, unit, worst_series=None, detail=""
) -> CheckResult:
    """Builds a result from a margin time series (>= -tol passes)."""
    margin_series = np.asarray(margin_series, dtype=float)
    if margin_series.size == 0:
        return CheckResult(
            name,
            source,
            step,
            True,
            float("nan"),
            float("inf"),
            tol,
            None,
            unit,
            detail or "no samples",
        )
    i = int(np.nanargmin(margin_series))
    worst = (
        float(np.asarray(worst_series, dtype=float)[i])
        if worst_series is not None
        else float(margin_series[i])
    )
    margin = float(margin_series[i])
    return CheckResult(
        name,
        source,
        step,
        bool(margin >= -tol),
        worst,
        margin,
        float(tol),
        float(np.asarray(t)[i]) if t is not None else None,
        unit,
        detail,
    )


def unilateral(
    t: np.ndarray,
    normal: np.ndarray,
    *,
    source: str,
    step: int | None = None,
    tol: float = 0.0,
    contact: str = "",
) -> CheckResult:
    """Normal force >= 0 on a contact that should hold, (N,) samples, N."""
    return _result("unilateral", source, step, normal, t, tol, "N", detail=contact)


def friction_cone(
    t: np.ndarray,
    forces: np.ndarray,
    *,
    mu: float,
    source: str,
    step: int | None = None,
    tol: float = 0.0,
    contact: str = "",
) -> CheckResult:
    """Mu F_n - |F_t| >= 0, forces (N, 2) rows (F_t, F_n), N.

    The detail states the friction coefficient the motion requires (max |F_t| / F_n over samples
    with F_n > 0).
    """
    forces = np.asarray(forces, dtype=float).reshape(-1, 2)
    margin = mu * forces[:, 1] - np.abs(forces[:, 0])
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where(forces[:, 1] > 0, np.abs(forces[:, 0]) / forces[:, 1], np.inf)
    required = float(np.max(ratio)) if ratio.size else float("nan")
    res = _result(
        "friction_cone",
        source,
        step,
        margin,
        t,
        tol,
        "N",
        detail=f"{contact} requires mu >= {required:.4g}",
    )
    return dataclasses.replace(res, worst=required)


def impulsive_unilateral(
    t: float,
    impulses: dict[str, np.ndarray],
    *,
    source: str,
    step: int | None = None,
    tol: float = 0.0,
) -> CheckResult:
    """Every impulsive normal reaction >= 0, impulses by name (2,) (I_t, I_n), N*s."""
    names = list(impulses)
    normals = np.array([impulses[n][1] for n in names])
    res = _result("impulsive_unilateral", source, step, normals, np.full(len(names), t), tol, "N*s")
    i = int(np.argmin(normals)) if names else 0
    return dataclasses.replace(res, detail=names[i] if names else "")


def impulsive_friction(
    t: float,
    impulses: dict[str, np.ndarray],
    *,
    mu: float,
    source: str,
    step: int | None = None,
    tol: float = 0.0,
) -> CheckResult:
    """|I_t| <= mu I_n for every impulsive reaction; detail names the mu required."""
    names = list(impulses)
    arr = np.array([impulses[n] for n in names]).reshape(-1, 2)
    margin = mu * arr[:, 1] - np.abs(arr[:, 0])
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where(arr[:, 1] > 0, np.abs(arr[:, 0]) / arr[:, 1], np.inf)
    res = _result("impulsive_friction", source, step, margin, np.full(len(names), t), tol, "N*s")
    i = int(np.argmin(margin)) if names else 0
    return dataclasses.replace(
        res,
        worst=float(ratio.max()) if names else float("nan"),
        detail=f"{names[i] if names else ''} requires mu >= {ratio.max() if names else 0:.4g}",
    )


def zmp(
    t: np.ndarray,
    zmp_x: np.ndarray,
    ankle_x: np.ndarray,
    *,
    heel: float,
    toe: float,
    source: str,
    step: int | None = None,
    tol: float = 0.0,
) -> CheckResult:
    """-heel <= ZMP_x - x_ankle <= toe in flat-foot support (Kaddar 14), m."""
    rel = np.asarray(zmp_x) - np.asarray(ankle_x)
    margin = np.minimum(rel + heel, toe - rel)
    return _result("zmp", source, step, margin, t, tol, "m", worst_series=rel)


def takeoff(
    t: float,
    vz_after: float,
    *,
    source: str,
    step: int | None = None,
    tol: float = 0.0,
    contact: str = "",
    later_force: float = 0.0,
    force_tol: float = 1e-6,
) -> CheckResult:
    """The leaving contact moves up after the impact (v_z >= 0, m/s) and carries no force later.

    ``later_force`` is the max normal force on it during the following single support, N.
    """
    res = _result("takeoff", source, step, [vz_after], [t], tol, "m/s", detail=contact)
    if later_force > force_tol:
        res = dataclasses.replace(
            res, passed=False, detail=f"{contact} still loaded: {later_force:.3g} N after take-off"
        )
    return res


def clearance(
    t: np.ndarray,
    height: np.ndarray,
    *,
    source: str,
    step: int | None = None,
    tol: float = 0.0,
    contact: str = "",
) -> CheckResult:
    """Swing contact point height > 0 during single support (interior samples), m."""
    return _result("clearance", source, step, height, t, tol, "m", detail=contact)


def limits(
    t: np.ndarray,
    values: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    *,
    what: str,
    source: str,
    step: int | None = None,
    tol: float = 0.0,
    names: Sequence[str] = (),
) -> CheckResult:
    """Lower <= value <= upper per column, (N, n); infinite bounds mean no limit."""
    values = np.asarray(values, dtype=float)
    lo, hi = np.asarray(lower, float), np.asarray(upper, float)
    margin = np.minimum(values - lo, hi - values)  # (N, n)
    if not np.isfinite(margin).any():
        return CheckResult(
            f"limits_{what}",
            source,
            step,
            True,
            float("nan"),
            float("inf"),
            tol,
            None,
            "",
            "model has no limits",
        )
    flat = np.where(np.isfinite(margin), margin, np.inf)
    i, j = np.unravel_index(int(np.argmin(flat)), flat.shape)
    col = names[j] if names else str(j)
    return CheckResult(
        f"limits_{what}",
        source,
        step,
        bool(flat[i, j] >= -tol),
        float(values[i, j]),
        float(flat[i, j]),
        tol,
        float(np.asarray(t)[i]),
        "",
        col,
    )


def model_limits(
    biped: Any,
    t: np.ndarray,
    qpos: np.ndarray,
    ctrl: np.ndarray,
    *,
    source: str,
    step: int | None = None,
) -> list[CheckResult]:
    """Joint-position and torque limits of a `gaitsim.models.Biped` (Kaddar 17-18).

    Args:
        biped: the model whose ``jnt_range`` and ``actuator_ctrlrange`` bound the motion.
        t: times, (N,).
        qpos: positions, (N, nq).
        ctrl: torques, (N, nu).
        source: ``"reference"`` or ``"simulation"``.
        step: the step judged.
    """
    m = biped.model
    dofs = biped.actuated_dofs
    names = [biped.joint_names[i] for i in dofs]
    ids = [m.joint(n).id for n in names]
    lo = np.where(m.jnt_limited, m.jnt_range[:, 0], -np.inf)[ids]
    hi = np.where(m.jnt_limited, m.jnt_range[:, 1], np.inf)[ids]
    clo = np.where(m.actuator_ctrllimited, m.actuator_ctrlrange[:, 0], -np.inf)
    chi = np.where(m.actuator_ctrllimited, m.actuator_ctrlrange[:, 1], np.inf)
    return [
        limits(
            t,
            np.asarray(qpos)[:, dofs],
            lo,
            hi,
            what="position",
            source=source,
            step=step,
            names=names,
        ),
        limits(
            t,
            ctrl,
            clo,
            chi,
            what="torque",
            source=source,
            step=step,
            names=list(biped.actuator_names),
        ),
    ]


#: a loaded point is at its friction cone when |F_t| >= this fraction of mu F_n (MuJoCo saturates
#: a sliding contact's force on the cone, so within 2 % of it means sliding)
AT_CONE = 0.98


#: a failing `no_slip`'s detail with its path split, and how `slip_split` reads it back
_SLIP_DETAIL = (
    "{contact}: its path to the worst drift {inside:.2f} mm inside the friction cone,"
    " {cone:.2f} at the cone, {unloaded:.2f} unloaded"
)
_SLIP_SPLIT = re.compile(
    r": its path to the worst drift (\d+\.\d+) mm inside the friction cone,"
    r" (\d+\.\d+) at the cone, (\d+\.\d+) unloaded"
)


def slip_path(
    tangential_position: np.ndarray,
    force: np.ndarray,
    *,
    mu: float,
    force_tol: float = 1e-3,
) -> tuple[float, float, float]:
    """How a held point moved on its way to its worst drift: (inside, at_cone, unloaded), m.

    The path ``sum |x_i - x_(i-1)|`` up to the sample of largest ``|x - x_0|`` is split by the
    force on the point at the start of each interval (``force`` (N, 2): tangential, normal):
    unloaded (normal <= ``force_tol``, the point has bounced off), at the friction cone
    (``|F_t| >= AT_CONE * mu * F_n``: Coulomb sliding) or inside it. A soft contact moves inside
    its cone too: MuJoCo's friction rows damp a point's tangential velocity v only at the rate
    2 / solref[0], so it travels about v (solref[0] / 2 - timestep) whatever mu.
    """
    x = np.asarray(tangential_position, float)
    f = np.asarray(force, float)
    if x.size < 2:
        return 0.0, 0.0, 0.0
    w = int(np.argmax(np.abs(x - x[0])))
    dx = np.abs(np.diff(x[: w + 1]))
    ft, fn = np.abs(f[:w, 0]), f[:w, 1]
    unloaded = fn <= force_tol
    cone = ~unloaded & (ft >= AT_CONE * mu * fn)
    inside = ~unloaded & ~cone
    return float(dx[inside].sum()), float(dx[cone].sum()), float(dx[unloaded].sum())


def no_slip(
    t: np.ndarray,
    tangential_position: np.ndarray,
    *,
    tol: float,
    source: str = "simulation",
    step: int | None = None,
    contact: str = "",
    force: np.ndarray | None = None,
    mu: float | None = None,
) -> CheckResult:
    """Drift of a held contact point along the floor stays below ``tol``, m.

    With the point's ``force`` ((N, 2): tangential, normal) and ``mu``, a failing result's
    detail splits the point's path to its worst drift (`slip_path`): inside the friction cone
    (soft-contact creep), at the cone (sliding), unloaded (bounced off).
    """
    x = np.asarray(tangential_position, float)
    drift = np.abs(x - x[0]) if x.size else x
    res = _result(
        "no_slip", source, step, tol - drift, t, 0.0, "m", worst_series=drift, detail=contact
    )
    if res.passed or force is None or mu is None:
        return res
    inside, cone, unloaded = (1e3 * v for v in slip_path(x, force, mu=mu))
    detail = _SLIP_DETAIL.format(contact=contact, inside=inside, cone=cone, unloaded=unloaded)
    return dataclasses.replace(res, detail=detail)


def slip_split(detail: str) -> tuple[float, float, float] | None:
    """The (inside, at_cone, unloaded) path, mm, of a failing `no_slip`'s detail; None if none."""
    found = _SLIP_SPLIT.search(detail)
    if found is None:
        return None
    inside, cone, unloaded = (float(v) for v in found.groups())
    return inside, cone, unloaded


def tracking(
    t: np.ndarray,
    error: np.ndarray,
    *,
    rms_tol: float,
    max_tol: float,
    source: str = "simulation",
    step: int | None = None,
    names: Sequence[str] = (),
) -> CheckResult:
    """RMS and max joint tracking error, (N, n) rad; passes when both are below tolerance."""
    err = np.abs(np.asarray(error, float))
    rms = float(np.sqrt(np.mean(err**2))) if err.size else 0.0
    i, j = np.unravel_index(int(np.argmax(err)), err.shape) if err.size else (0, 0)
    peak = float(err[i, j]) if err.size else 0.0
    passed = rms <= rms_tol and peak <= max_tol
    margin = min(rms_tol - rms, max_tol - peak)
    col = names[j] if names else str(j)
    return CheckResult(
        "tracking",
        source,
        step,
        passed,
        peak,
        margin,
        max_tol,
        float(np.asarray(t)[i]) if err.size else None,
        "rad",
        f"rms {rms:.3g} rad (tol {rms_tol:g}), max {peak:.3g} rad at {col} (tol {max_tol:g})",
    )


def fall(
    t: np.ndarray,
    hip_height: np.ndarray,
    *,
    min_height: float,
    source: str = "simulation",
    step: int | None = None,
) -> CheckResult:
    """The hip stays above ``min_height`` (fall detection), m."""
    return _result(
        "fall",
        source,
        step,
        np.asarray(hip_height) - min_height,
        t,
        0.0,
        "m",
        worst_series=hip_height,
        detail=f"hip must stay above {min_height:g} m",
    )


def summarize(results: Sequence[CheckResult]) -> dict[str, CheckResult]:
    """Returns the worst result of each (name, source) over steps."""
    out: dict[str, CheckResult] = {}
    for r in results:
        key = f"{r.source}:{r.name}"
        if (
            key not in out
            or (not r.passed and out[key].passed)
            or (r.passed == out[key].passed and r.margin < out[key].margin)
        ):
            out[key] = r
    return out
