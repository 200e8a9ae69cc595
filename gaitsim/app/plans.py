"""Sweep plans: the chains of points a sweep runs, each point warm-started from the one before.

A plan is a list of chains; a chain is a list of point parameter dicts in continuation order
(`gaitsim.app.sweep.run_sweep` runs the chains in parallel and the points of a chain in order).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

__all__ = ["ballistic_chains", "committed_cyclic", "cyclic_chains"]


def ballistic_chains(
    params_sets: Sequence[str],
    Ls: Sequence[float],
    Ts: Sequence[float],
    amplitudes_deg: Sequence[float],
    *,
    branch: str = "knee-forward",
    mu: float | None = None,
    approach: bool = False,
    starts: int = 16,
) -> list[list[dict[str, Any]]]:
    """Returns one chain of point parameters per (set, L, T) curve, amplitudes in order."""
    return [
        [
            {
                "params_set": s,
                "L": float(L),
                "T": float(T),
                "arm_amplitude_deg": float(a),
                "branch": branch,
                "mu": mu,
                "approach": bool(approach),
                "starts": int(starts),
            }
            for a in amplitudes_deg
        ]
        for s in params_sets
        for L in Ls
        for T in Ts
    ]


def cyclic_chains(
    arms: list[str],
    ks: list[float],
    speeds: list[float],
    *,
    k_scan: bool = False,
    **extra: Any,
) -> list[list[dict[str, Any]]]:
    """The chains of a cyclic sweep, each point warm-started from the one before.

    One chain per (arms, k) along increasing speed (bound only at k = 0), or with ``k_scan`` one
    per arms along increasing k at the single speed. ``extra`` goes into every point.
    """
    plan = []
    if k_scan:
        for a in arms:
            plan.append([{"arms": a, "k": k, "speed": speeds[0], **extra} for k in sorted(ks)])
        return plan
    for a in arms:
        for k in ks:
            if a == "bound" and k:
                continue
            plan.append([{"arms": a, "k": k, "speed": v, **extra} for v in sorted(speeds)])
    return plan


#: The committed kaddar9 sweeps in ``results/`` and the parameters of their points (the
#: README's ``gaitsim sweep cyclic`` commands): notebook 02 reads them in full mode with
#: exactly these keys, and a test checks that every point is committed. Bound, active and
#: passive arms every 0.1 m/s from 0.4 to 2.2 m/s, passive arms on the k = 4.8 N*m/rad spring
#: likewise (active arms on it at 1.0 and 1.4 m/s); the k-scan every 0.25 N*m/rad from 0 to 10
#: (the first resonance of eq. (23) is at k = 8.1-8.3 N*m/rad for the non-resonant optimum's
#: T = 0.37 s).
COMMITTED_SPEEDS = tuple(round(0.4 + 0.1 * i, 1) for i in range(19))  # 0.4, 0.5, ..., 2.2
COMMITTED_PASSIVE_SPEEDS = COMMITTED_SPEEDS
COMMITTED_KSCAN = tuple(0.25 * i for i in range(41))  # 0, 0.25, ..., 10 N*m/rad


def committed_cyclic() -> dict[str, list[list[dict[str, Any]]]]:
    """The chains of each committed kaddar9 sweep, by its CSV name in ``results/``."""
    base = {"mu": 0.7, "arm_limit_deg": 60.0, "maxiter": 200, "replay_steps": 10, "starts": 8}
    return {
        "kaddar9_cyclic_speed.csv": cyclic_chains(
            ["bound", "active"], [0.0], list(COMMITTED_SPEEDS), **base
        )
        + cyclic_chains(["passive"], [0.0], list(COMMITTED_PASSIVE_SPEEDS), **base),
        "kaddar9_cyclic_spring.csv": cyclic_chains(["active"], [4.8], [1.0, 1.4], **base)
        + cyclic_chains(["passive"], [4.8], list(COMMITTED_SPEEDS), **base),
        "kaddar9_cyclic_kscan.csv": cyclic_chains(
            ["passive"], list(COMMITTED_KSCAN), [1.0], k_scan=True, **base
        ),
    }
