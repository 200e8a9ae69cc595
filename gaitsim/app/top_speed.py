"""The highest feasible walking speed of a kaddar9 arm mode, found by bisection.

Kaddar et al. (2015) report the highest speed with a feasible optimal cyclic gait: 2.1 m/s with
arms, 1.65 m/s with the arms bound. `highest_speed` brackets it between a feasible speed and an
infeasible one and bisects to ``resolution`` (m/s). A speed counts as feasible when its best
multi-start optimum (`gaitsim.app.sweep.solve_cyclic`, warm-started from the highest feasible
optimum found so far) satisfies every constraint at the nodes *and* on the fine grid. Each point
is a sweep point (the same parameters, keys and store as ``gaitsim sweep cyclic``, replay
verdicts included), so a bisection resumes and reuses the points of a speed sweep copied into
its store. From a feasible ``low`` the speed first rises in steps until an optimum is
infeasible; that last interval is bisected.

What bounds the speed is read off the optimum at the highest feasible speed: the constraint
groups at their bound (scaled margin within ``ACTIVE`` of zero), and whether the step length
sits on our ``d_max`` bound; and off the best (infeasible) optimum just above: its most violated
group. Bisection assumes feasibility is monotone in speed on the bracket; the result records
every point it evaluated so that a non-monotone case is visible.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

__all__ = ["ACTIVE", "bound_by", "highest_speed"]

#: A scaled constraint margin within this of zero is "at its bound" (the optimiser's tolerance).
ACTIVE = 1e-6


def _params(arms: str, k: float, speed: float, base: dict[str, Any]) -> dict[str, Any]:
    return {"arms": arms, "k": float(k), "speed": round(float(speed), 4), **base}


def _feasible(record: dict[str, Any]) -> bool:
    row = record.get("result") or {}
    return bool(
        record.get("status") == "ok" and row.get("feasible") and row.get("fine_check_passed")
    )


def bound_by(record: dict[str, Any], d_max: float) -> dict[str, Any]:
    """The constraint groups at their bound at a point's optimum, and whether d = ``d_max``.

    Re-evaluates the stored optimum (``state["x"]``) with `gaitsim.gaits.cyclic.evaluate` (one
    evaluation, no optimisation).
    """
    import numpy as np

    from gaitsim.app import sweep
    from gaitsim.gaits import cyclic

    p, state = record["params"], record.get("state") or {}
    if not state.get("x"):
        return {"active_groups": "", "worst_group": "", "worst_margin": None, "d_at_bound": None}
    problem = sweep.cyclic_problem({**p, "d_max": d_max})
    x = np.asarray(state["x"], float)
    worst = cyclic.evaluate(problem, x).worst()
    d = float(x[problem.layout.names.index("d")])
    group = min(worst, key=worst.get)
    return {
        "active_groups": ",".join(sorted(g for g, m in worst.items() if m <= ACTIVE)),
        "worst_group": group,
        "worst_margin": float(worst[group]),
        "d_at_bound": bool(d >= d_max - 1e-6),
    }


def highest_speed(
    arms: str,
    *,
    k: float = 0.0,
    low: float,
    step: float = 0.1,
    resolution: float = 0.01,
    starts: int = 8,
    d_max: float = 1.0,
    replay_steps: int = 10,
    maxiter: int = 200,
    store: str | Path,
    on_point: Any = None,
) -> dict[str, Any]:
    """The highest feasible speed of ``arms`` (spring ``k``) above ``low``, to ``resolution``.

    From ``low`` (which must come out feasible) the speed rises by ``step`` until an optimum is
    infeasible (or the Froude limit of `gaitsim.limits` is reached), then the last interval is
    bisected. Points are read from and written to ``store`` (a sweep's point folder). Returns
    the summary row: ``top_speed`` (the highest feasible speed found), ``first_infeasible``,
    what bounds it (`bound_by` at the top, the worst group just above), its cost and replay
    verdicts, and ``points`` (every speed evaluated, with its feasibility).
    """
    from gaitsim import limits
    from gaitsim.app import sweep

    limits.check("speed", low, field="low")
    vmax = limits.LIMITS["speed"].high
    folder = Path(store)
    folder.mkdir(parents=True, exist_ok=True)
    base: dict[str, Any] = {"mu": 0.7, "arm_limit_deg": 60.0, "maxiter": int(maxiter)}
    base["replay_steps"] = int(replay_steps)
    if starts > 1:
        base["starts"] = int(starts)
    if d_max != 1.0:
        base["d_max"] = float(d_max)
    t0 = time.perf_counter()
    records: dict[float, dict[str, Any]] = {}
    warm: dict[str, Any] | None = None

    def point(v: float) -> dict[str, Any]:
        nonlocal warm
        params = _params(arms, k, v, base)
        key = sweep.point_key({"generator": "cyclic", **params})
        rec = sweep.read_point(folder, key)
        if rec is None:
            rec = sweep.run_point("cyclic", params, warm, key=key)
            sweep.write_point(folder, rec)
        records[params["speed"]] = rec
        if _feasible(rec):
            warm = rec.get("state") or warm
        if on_point is not None:
            on_point()
        return rec

    lo, lo_rec = round(float(low), 4), point(low)
    hi, hi_rec = None, None
    ok = _feasible(lo_rec)
    while ok and hi is None:
        v = round(min(lo + step, vmax), 4)
        if v <= lo:
            break  # feasible up to the Froude limit
        rec = point(v)
        if _feasible(rec):
            lo, lo_rec = v, rec
        else:
            hi, hi_rec = v, rec
    while hi is not None and hi - lo > resolution + 1e-9:
        mid = round(0.5 * (lo + hi), 4)
        rec = point(mid)
        if _feasible(rec):
            lo, lo_rec = mid, rec
        else:
            hi, hi_rec = mid, rec
    top = lo_rec.get("result") or {}
    above = bound_by(hi_rec, d_max) if hi_rec is not None else {}
    return {
        "arms": arms,
        "k": float(k),
        "d_max": float(d_max),
        "starts": int(starts),
        "resolution": float(resolution),
        "low_feasible": bool(ok),
        "top_speed": lo if ok else None,
        "first_infeasible": hi,
        "C_Gamma": top.get("C_Gamma"),
        "d": top.get("d"),
        **{f"top_{name}": v for name, v in bound_by(lo_rec, d_max).items()},
        "above_worst_group": above.get("worst_group", ""),
        "above_worst_margin": above.get("worst_margin"),
        "replay_passed": top.get("replay_passed"),
        "replay_wbcs_passed": top.get("replay_wbcs_passed"),
        "points": ";".join(
            f"{v:g}:{'feasible' if _feasible(r) else 'infeasible'}"
            for v, r in sorted(records.items())
        ),
        "wall_time": time.perf_counter() - t0,
    }
