"""W versus arm amplitude (Aoustin & Formal'skii, sec. V, Figs. 4-5) on the sweep executor.

Each curve (parameter set, L, T) is one chain of `gaitsim.sweep`: its amplitudes are solved in
increasing order with continuation (the ballistic solution at one amplitude warm-starts the
next), a failed point records its error and the curve goes on cold.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from gaitsim.app import plans
from gaitsim.app import sweep as executor

__all__ = ["optimal_amplitude", "run_curve", "sweep"]


def sweep(
    *,
    params_sets: Sequence[str],
    Ls: Sequence[float],
    Ts: Sequence[float],
    amplitudes_deg: Sequence[float],
    out: str | os.PathLike[str] | None = None,
    executor_name: str = "local",
    workers: int | None = None,
    branch: str = "knee-forward",
    mu: float | None = None,
    approach: bool = False,
    starts: int = 16,
    progress: bool = True,
) -> list[dict[str, Any]]:
    """Runs every (set, L, T) curve over the amplitudes with `gaitsim.sweep.run_sweep`.

    Args:
        params_sets: aoustin7 parameter sets.
        Ls: half-step lengths, m.
        Ts: single-support durations, s.
        amplitudes_deg: arm amplitudes a = q6(0), deg.
        out: the CSV (its points go to ``OUT.points/``); None uses a temporary folder.
        executor_name: ``serial``, ``local`` or ``dask`` (in-process cluster).
        workers: processes for ``local``; 1 means ``serial``.
        branch: ballistic branch.
        mu: friction cone on the impulsive reactions, or None.
        approach: require the landing tip to approach the floor.
        starts: local solves of the W minimisation per point.
        progress: print progress.

    Returns:
        One row per point (parameters, status, W, admissibility, margins, timing).
    """
    plan = plans.ballistic_chains(
        params_sets, Ls, Ts, amplitudes_deg, branch=branch, mu=mu, approach=approach, starts=starts
    )
    name = "serial" if workers == 1 else executor_name
    if out is not None:
        return executor.run_sweep(
            "ballistic", plan, out=out, executor=name, workers=workers, progress=progress
        )
    with tempfile.TemporaryDirectory() as tmp:
        return executor.run_sweep(
            "ballistic",
            plan,
            out=Path(tmp) / "curves.csv",
            executor=name,
            workers=workers,
            progress=progress,
        )


def run_curve(
    params_set: str,
    L: float,
    T: float,
    amplitudes_deg: Sequence[float],
    *,
    branch: str = "knee-forward",
    mu: float | None = None,
    approach: bool = False,
    starts: int = 16,
) -> list[dict[str, Any]]:
    """Solves one W(a) curve in this process, with continuation; one row per amplitude."""
    return sweep(
        params_sets=[params_set],
        Ls=[L],
        Ts=[T],
        amplitudes_deg=amplitudes_deg,
        workers=1,
        branch=branch,
        mu=mu,
        approach=approach,
        starts=starts,
        progress=False,
    )


def optimal_amplitude(rows: Sequence[dict[str, Any]]) -> tuple[float, float, str]:
    """Returns ``(a_opt_deg, W_min, where)`` of one curve.

    The grid minimum is refined by a parabola through it and its neighbours; ``where`` is
    ``"interior"`` or ``"boundary"``.
    """
    ok = sorted(
        (r for r in rows if r.get("status") == "ok"), key=lambda r: float(r["arm_amplitude_deg"])
    )
    if not ok:
        return float("nan"), float("nan"), "none"
    a = np.array([float(r["arm_amplitude_deg"]) for r in ok])
    w = np.array([float(r["W"]) for r in ok])
    i = int(np.argmin(w))
    if i == 0 or i == a.size - 1:
        return float(a[i]), float(w[i]), "boundary"
    coef = np.polyfit(a[i - 1 : i + 2], w[i - 1 : i + 2], 2)
    if coef[0] <= 0:
        return float(a[i]), float(w[i]), "interior"
    a_opt = -coef[1] / (2 * coef[0])
    return float(a_opt), float(np.polyval(coef, a_opt)), "interior"
