"""Systematic multi-start of the kaddar9 cyclic-step optimiser (`cyclic.optimize`).

SLSQP finds local optima: at V = 1 m/s with active arms, the default start and its mirror arm
phase end at C_Gamma 601 and 610. `optimize_multistart` runs ``starts`` starts that cover the
step length, the arm phase and the double-support fraction (Latin hypercubes drawn from
``seed``: the same seed gives the same starts and the same result, and more starts keep the
starts of fewer), plus any warm starts (the optima of neighbouring sweep points), and keeps the
best: every optimum feasible at the nodes is re-checked on the fine grid (`cyclic.fine_check`,
~15 ms), and the consistent ones come first, then the lower C_Gamma; among infeasible ones the
larger worst margin. Choosing by the nodes alone hid consistent gaits behind cheaper ones that
fail between the nodes (kaddar9 card, "The fine-grid failures"). The spread of the local
optima is reported with it.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import scipy.stats

from gaitsim.errors import GaitsimError
from gaitsim.gaits import cyclic
from gaitsim.gaits.cyclic_eval import StepProblem, evaluate

__all__ = ["better", "consistent", "hypercube_points", "optimize_multistart", "start_points"]

#: Ranges of the systematic starts: step-length factor on `cyclic._default_d` and the
#: double-support fraction Tds/T (the default start uses 1.0 and 0.2).
FACTOR = (0.75, 1.3)
TDS = (0.08, 0.4)
#: the grid and the first hypercube together: the default ``starts`` (8)
FIRST_BLOCK = 8


def start_points(problem: StepProblem, starts: int = 8, *, seed: int = 0) -> list[np.ndarray]:
    """``starts`` distinct start vectors: a fixed grid, then Latin hypercubes from ``seed``.

    The grid is `cyclic.start_point` 0..5 (`cyclic.STARTS`: step-length factors 1, 0.8, 1.2 on
    the default d, each with both arm phases; start 0 is `cyclic.initial_guess`), without the
    duplicates (bound arms have no arm phase). Further starts take their step-length factor
    (`FACTOR`) and T_ds/T (`TDS`) from the hypercube points (`hypercube_points`) and alternate
    the arm phase. Deterministic for a seed; the seed matters only past the grid. The starts are
    nested: ``starts=n`` gives the first n of ``starts=m`` for every m > n, so more starts never
    drop one (and never give a worse best).
    """
    if starts < 1:
        raise GaitsimError(f"starts must be >= 1, got {starts}")
    out: list[np.ndarray] = []
    for j in range(len(cyclic.STARTS)):
        x = cyclic.start_point(problem, j)
        if len(out) < starts and not any(np.array_equal(x, y) for y in out):
            out.append(x)
    need = starts - len(out)
    if need <= 0:
        return out
    cube = hypercube_points(need, first=FIRST_BLOCK - len(out), seed=seed)
    tds_at = problem.layout.names.index("Tds/T")
    for j, (u, w) in enumerate(cube):
        factor = FACTOR[0] + u * (FACTOR[1] - FACTOR[0])
        sign = cyclic.ARM_SIGN[problem.arms] * (-1.0 if j % 2 else 1.0)
        x = cyclic.initial_guess(
            problem, d=factor * cyclic._default_d(problem.speed), arm_sign=sign
        )
        x[tds_at] = TDS[0] + w * (TDS[1] - TDS[0])
        out.append(x)
    return out


def hypercube_points(n: int, *, first: int, seed: int = 0) -> np.ndarray:
    """The first ``n`` points in [0, 1)^2 of a sequence of Latin hypercubes, (n, 2).

    Block 0 is a hypercube of ``first`` points drawn from ``numpy.random.default_rng(seed)``
    (with the grid, `FIRST_BLOCK` starts: the default ``starts=8`` of every committed optimum);
    block k >= 1 holds ``first * 2**k`` points from ``default_rng([seed, k])``. Fewer points
    than a block take its first ones, so the points of ``n`` are the first ``n`` of any more.
    """
    first = max(int(first), 1)
    blocks, k, have = [], 0, 0
    while have < n:
        rng = np.random.default_rng(seed if k == 0 else [seed, k])
        blocks.append(scipy.stats.qmc.LatinHypercube(d=2, seed=rng).random(first * 2**k))
        have, k = have + len(blocks[-1]), k + 1
    return np.concatenate(blocks)[:n]


def better(a: cyclic.CyclicGait | None, b: cyclic.CyclicGait) -> cyclic.CyclicGait:
    """The better of two optima by the nodes alone (`_rank` without the fine grid).

    Feasible first, then the lower C_Gamma, else the larger worst margin; ``a`` on a tie.
    """
    if a is None:
        return b
    return a if _rank(a, None) <= _rank(b, None) else b


def consistent(gait: cyclic.CyclicGait, refine: int = 10) -> bool | None:
    """Whether a node-feasible optimum also passes `cyclic.fine_check` ``refine`` times finer.

    None for an optimum infeasible at the nodes (not checked) or ``refine`` <= 1 (no finer grid).
    """
    if not gait.feasible or refine <= 1:
        return None
    return bool(cyclic.fine_check(gait, evaluate(gait.problem, gait.x, refine=refine))["passed"])


def _rank(gait: cyclic.CyclicGait, fine: bool | None) -> tuple:
    """Sort key of the selection, smallest best: consistent, then feasible, then cost/margin."""
    if gait.feasible:
        return (0 if fine else 1, float(gait.cost))
    return (2, -float(gait.solver["worst_margin"]))


def optimize_multistart(
    problem: StepProblem,
    *,
    starts: int = 8,
    seed: int = 0,
    warm: Sequence[np.ndarray] = (),
    maxiter: int = 200,
    refine: int = 10,
) -> cyclic.CyclicGait:
    """The best optimum over `start_points` and the ``warm`` starts (neighbours' optima).

    Best: consistent on the grid ``refine`` times finer (`consistent`) and feasible first, then
    feasible at the nodes only, each by the lower C_Gamma (the first run of equal ones); among
    infeasible runs the larger worst margin. ``refine`` <= 1: by the nodes alone (`better`).
    The returned gait's ``solver["multistart"]`` reports every start: its label (``start-j`` or
    ``warm-i``), cost, feasibility, fine-grid verdict and iterations, how many feasible optima
    are consistent, and the spread of the feasible local optima (best, median, worst C_Gamma,
    how many reached the best within 0.5 %). Its ``solver["wall_time_s"]`` is the whole
    multi-start's.
    """
    runs: list[tuple[str, cyclic.CyclicGait]] = []
    for i, x in enumerate(warm):
        x = np.asarray(x, float)
        if x.shape == (len(problem.layout.names),):
            runs.append((f"warm-{i}", cyclic.optimize(problem, x, maxiter=maxiter)))
    for j, x in enumerate(start_points(problem, starts, seed=seed)):
        runs.append((f"start-{j}", cyclic.optimize(problem, x, maxiter=maxiter)))
    fine = [consistent(g, refine) for _, g in runs]
    at = min(range(len(runs)), key=lambda i: (_rank(runs[i][1], fine[i]), i))
    label, best = runs[at]
    costs = np.array([g.cost for _, g in runs if g.feasible])
    report: dict[str, Any] = {
        "starts": int(starts),
        "seed": int(seed),
        "warm_starts": sum(1 for n, _ in runs if n.startswith("warm")),
        "best": label,
        "runs": [
            {
                "start": n,
                "C_Gamma": float(g.cost),
                "feasible": bool(g.feasible),
                "fine_check_passed": f,
                "iterations": int(g.solver["iterations"]),
                "wall_time_s": float(g.solver["wall_time_s"]),
            }
            for (n, g), f in zip(runs, fine, strict=True)
        ],  # fmt: skip
        "feasible": int(costs.size),
        "refine": int(refine),
        "consistent": sum(1 for f in fine if f),
    }
    if costs.size:
        report.update(
            {
                "cost_best": float(costs.min()),
                "cost_median": float(np.median(costs)),
                "cost_worst": float(costs.max()),
                "reached_best": int(np.sum(costs <= costs.min() * 1.005)),
            }
        )
    solver = dict(best.solver)
    solver["multistart"] = report
    solver["wall_time_s"] = float(sum(g.solver["wall_time_s"] for _, g in runs))
    return cyclic.CyclicGait(
        best.problem, best.x, best.evaluation, best.cost, best.feasible, solver
    )
