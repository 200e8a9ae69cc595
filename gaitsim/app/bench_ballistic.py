"""Benchmarks of the ballistic gait against the goals of its solver.

Goals: a BVP <= 1 s, a sweep point <= 1.5 s, the Fig. 4 sweep of 3 curves x 31 amplitudes
<= 60 s on 2 cores, warm-started along each curve. `run` returns the timings (JSON data) and
`format_lines` the rows of the ``gaitsim bench`` table. Every figure is a wall time on this
machine, measured now (medians over repeats); nothing asserts a time. On a shared machine the
numbers include the other users' load (the report records the load average).
"""

from __future__ import annotations

import concurrent.futures
import os
import statistics
import time
from typing import Any

import numpy as np

__all__ = ["format_lines", "run"]

GOALS = {"bvp_s": 1.0, "sweep_point_s": 1.5, "fig4_sweep_s": 60.0}


def _fig4_curve(T: float, amplitudes: list[float]) -> list[dict[str, Any]]:
    from gaitsim.app import arm_swing

    return arm_swing.study_curve("winter", 0.45, T, amplitudes, starts=16, option_names=("paper",))[
        "paper"
    ]


def run(*, quick: bool = False, repeats: int = 3, workers: int = 2) -> dict[str, Any]:
    """Times a BVP, a sweep point and the Fig. 4 sweep.

    One BVP cold and warm-started, one sweep point (warm BVP + global double support) and the
    Fig. 4 sweep (``quick``: 3 curves x 4 amplitudes) on ``workers`` processes.
    """
    from gaitsim import impulsive, models
    from gaitsim.gaits import ballistic

    biped = models.load_model("aoustin7")
    a0 = float(np.radians(36.8))
    cold, warm, point, ds_time = [], [], [], []
    step = None
    for _ in range(1 if quick else repeats):
        t0 = time.perf_counter()
        step = ballistic.solve_ballistic(biped, L=0.45, T=0.5, arm_amplitude=a0)
        cold.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        nxt = ballistic.solve_ballistic(
            biped, L=0.45, T=0.5, arm_amplitude=a0 + np.radians(4.0), warm_start=step
        )
        warm.append(time.perf_counter() - t0)
        t1 = time.perf_counter()
        impulsive.solve_double_support(
            biped,
            nxt.qpos[-1],
            nxt.qvelT,
            biped.mirror(nxt.qvel0),
            hind="left_tip",
            landing="right_tip",
            starts=16,
        )
        ds_time.append(time.perf_counter() - t1)
        point.append(time.perf_counter() - t0)
    amplitudes = [0.0, 4.0, 8.0, 12.0] if quick else [float(a) for a in range(0, 121, 4)]
    t0 = time.perf_counter()
    with concurrent.futures.ProcessPoolExecutor(workers) as pool:
        curves = list(pool.map(_fig4_curve, (0.45, 0.5, 0.55), [amplitudes] * 3))
    sweep_s = time.perf_counter() - t0
    rows = [r for c in curves for r in c]
    return {
        "bvp_cold_s": statistics.median(cold),
        "bvp_warm_s": statistics.median(warm),
        "double_support_s": statistics.median(ds_time),
        "sweep_point_s": statistics.median(point),
        "fig4_sweep_s": sweep_s,
        "fig4_points": len(rows),
        "fig4_failed": sum(r["status"] != "ok" for r in rows),
        "fig4_workers": workers,
        "quick": quick,
        "cpu_count": os.cpu_count(),
        "load_average_1min": os.getloadavg()[0] if hasattr(os, "getloadavg") else None,
        "goals": GOALS,
    }


def format_lines(report: dict[str, Any]) -> list[str]:
    """Rows ``name  value  goal`` of the bench table."""
    fig4 = f"Fig. 4 sweep, {report['fig4_points']} points on {report['fig4_workers']} workers (s)"
    rows = [
        ("ballistic BVP, cold (s)", report["bvp_cold_s"], GOALS["bvp_s"]),
        ("ballistic BVP, warm-started (s)", report["bvp_warm_s"], GOALS["bvp_s"]),
        ("global double support (s)", report["double_support_s"], None),
        ("sweep point: warm BVP + double support (s)", report["sweep_point_s"], 1.5),
        (fig4, report["fig4_sweep_s"], None if report["quick"] else GOALS["fig4_sweep_s"]),
    ]
    lines = [
        f"{name:<48} {value:>12.3f} {'' if goal is None else f'goal {goal:g}':>10}"
        for name, value, goal in rows
    ]
    lines.append(
        f"{'load average (1 min) during the bench':<48} {report['load_average_1min']:>12.2f}"
    )
    return lines
