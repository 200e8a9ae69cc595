"""Committed kaddar9 optima that fail their fine-grid re-check: does another start hold it?

    .venv/bin/python docs/fine_check_alternatives.py [-o out.csv]

The multi-start (`cyclic_multistart.optimize_multistart`) kept the cheapest optimum that was
feasible at the optimiser's nodes; the fine-grid re-check (`cyclic.fine_check`, 10 times finer)
ran on that one only (it now re-checks every feasible one and prefers the consistent: this
script's finding). Its committed CSV is of the 10 optima failing then; after the re-run of
those points with the new selection 6 still fail, and a run now re-examines those. For every
committed point of ``results/kaddar9_cyclic_{speed,spring}.csv``
whose optimum fails the re-check, this re-optimises from the committed variables and from each
of the point's cold starts (`cyclic_multistart.start_points`, its ``starts``, seed 0) with the
code of this release, and re-checks every feasible local optimum on the fine grid: one row per
start. Two processes; about 8 minutes on the 2-core machine.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from multiprocessing import Pool
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from gaitsim import atomic  # noqa: E402
from gaitsim.app import sweep  # noqa: E402
from gaitsim.gaits import cyclic  # noqa: E402
from gaitsim.gaits import cyclic_multistart as ms  # noqa: E402

SWEEPS = ("kaddar9_cyclic_speed.csv", "kaddar9_cyclic_spring.csv")
FIELDS = ("sweep", "arms", "k", "speed", "start", "feasible", "C_Gamma", "C_Gamma_committed",
          "fine_check_passed", "wall_time_s")  # fmt: skip


def failing_points() -> list[tuple[str, dict, list[float], float]]:
    """(sweep, params, committed variables, committed C_Gamma) of each failing committed point."""
    out = []
    for name in SWEEPS:
        for f in sorted((REPO / "results" / f"{name}.points").glob("*.json")):
            d = json.loads(f.read_text())
            result = d.get("result")
            if (
                isinstance(result, dict)
                and d.get("state")
                and result.get("fine_check_passed") is False
            ):
                out.append((name, d["params"], d["state"]["x"], float(result["C_Gamma"])))
    return out


def run_start(task: tuple) -> dict:
    """One start: optimise, then re-check a feasible optimum on the fine grid."""
    name, params, label, x, committed = task
    t0 = time.perf_counter()
    problem = sweep.cyclic_problem(params)
    gait = cyclic.optimize(problem, np.asarray(x, float), maxiter=int(params.get("maxiter", 200)))
    fine = ms.consistent(gait)  # None when infeasible at the nodes
    return {
        "sweep": name, "arms": params["arms"], "k": float(params.get("k", 0.0)),
        "speed": float(params["speed"]), "start": label, "feasible": bool(gait.feasible),
        "C_Gamma": float(gait.cost) if gait.feasible else "", "C_Gamma_committed": committed,
        "fine_check_passed": "" if fine is None else fine,
        "wall_time_s": time.perf_counter() - t0,
    }  # fmt: skip


def main() -> None:
    """Runs every start of every failing point and writes the rows (see the module)."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    default = REPO / "results" / "kaddar9_fine_check_alternatives.csv"
    ap.add_argument("-o", "--output", default=str(default))
    args = ap.parse_args()
    tasks = []
    for name, params, x, cost in failing_points():
        tasks.append((name, params, "committed", x, cost))
        problem = sweep.cyclic_problem(params)
        starts = ms.start_points(problem, int(params.get("starts", 8)), seed=0)
        tasks += [(name, params, f"start-{j}", list(s), cost) for j, s in enumerate(starts)]
    with Pool(2) as pool:
        rows = pool.map(run_start, tasks)

    def key(r: dict) -> tuple:
        start = -1 if r["start"] == "committed" else int(r["start"].split("-")[1])
        return r["sweep"], r["arms"], r["k"], r["speed"], start

    rows.sort(key=key)
    atomic.write_csv_atomic(args.output, FIELDS, rows)


if __name__ == "__main__":
    main()
