"""The ``cyclic_optimum_s`` bench figure: one kaddar9 cyclic optimum, timed (goal 20 s).

`cyclic_optimum` times `cyclic.optimize` for active arms at V = 1 m/s from the default start,
in wall-clock and in process CPU seconds (the CPU time is the figure to compare on a shared
machine), with the optimiser's counts: SLSQP iterations, evaluations (MuJoCo) and exact
Jacobians (`gaitsim.gaits.cyclic_grad`). Nothing here asserts a time.
"""

from __future__ import annotations

import time
from typing import Any

__all__ = ["cyclic_optimum"]


def cyclic_optimum(*, arms: str = "active", speed: float = 1.0, repeats: int = 1) -> dict[str, Any]:
    """The ``cyclic_optimum_s`` figure: the median over ``repeats`` optimisations.

    Returns JSON data: ``cyclic_optimum_s`` (wall, s), ``cyclic_optimum_cpu_s`` (process CPU,
    s), the goal (20 s), the cost and feasibility reached, and the solver's counts.
    """
    from gaitsim.gaits import cyclic

    walls, cpus, gait = [], [], None
    for _ in range(max(1, repeats)):
        problem = cyclic.problem_for(arms, speed=speed)
        w0, c0 = time.perf_counter(), time.process_time()
        gait = cyclic.optimize(problem)
        walls.append(time.perf_counter() - w0)
        cpus.append(time.process_time() - c0)
    walls.sort()
    cpus.sort()
    s = gait.solver
    stage1 = s["stages"][0] if s["stages"] else {}
    return {
        "cyclic_optimum_s": walls[len(walls) // 2],
        "cyclic_optimum_cpu_s": cpus[len(cpus) // 2],
        "goal_s": 20.0,
        "arms": arms,
        "speed": speed,
        "C_Gamma": float(gait.cost),
        "feasible": bool(gait.feasible),
        "gradients": s["gradients"],
        "iterations": int(s["iterations"]) + int(stage1.get("iterations", 0)),
        "evaluations": int(s["evaluations"]) + int(stage1.get("evaluations", 0)),
        "jacobians": int(s["jacobians"]) + int(stage1.get("jacobians", 0)),
        "repeats": len(walls),
    }
