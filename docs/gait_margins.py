"""The gait margins experiment on the committed kaddar9 optima that fail under ``wbc-soft``.

Do they hold once the optimiser keeps a margin at the take-off and at the heel's landing?

    .venv/bin/python docs/gait_margins.py [--sweep kaddar9_cyclic_speed.csv] \
        [--only active:0:2.2] [-o out.csv]

For every committed optimum that passes its fine-grid re-check and fails under ``wbc-soft``
(the default controller on flat feet; ``results/kaddar9_cyclic_{speed,spring,kscan}.csv``):

* a missed take-off (first failure ``missed_event``): re-optimised from its own variables with
  ``takeoff_margin`` 0.02 m/s, then 0.04 m/s where 0.02 does not hold;
* a slip or a tracking failure: re-optimised with ``takeoff_margin`` 0.02 m/s and the heel's
  landing envelope ``landing_decel`` 150, 100, 80, then 60 m/s^2 (a continuation, each from the
  one before; SLSQP from the committed variables straight to 60 m/s^2 fails).

Each re-optimised step is re-checked on the fine grid and replayed for 10 steps under
``wbc-soft``; a row per margin tried, in that order, the rows of one optimum stopping at the
first that holds every check. One start each, warm: the costs are upper bounds of the cost of
a margin, not optima of their own multi-start.
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

import replay  # noqa: E402
from gaitsim import atomic  # noqa: E402
from gaitsim.gaits import cyclic  # noqa: E402

#: the re-anchoring of the committed rows: at each step's start only (before issue 16's
#: re-anchor at the toe impact became the default, `replay.ReplayOptions.reanchor`)
REANCHOR = "step"

SWEEPS = ("kaddar9_cyclic_speed.csv", "kaddar9_cyclic_spring.csv", "kaddar9_cyclic_kscan.csv")
FIELDS = (
    "sweep", "arms", "k", "speed", "cause_before", "takeoff_margin", "landing_decel",
    "C_Gamma_before", "C_Gamma", "cost_increase_pct", "feasible", "fine_check_passed",
    "takeoff_velocity", "wbcs_passed", "wbcs_steps_completed", "wbcs_worst_slip_mm",
    "wbcs_failed_checks", "wall_time_s",
)  # fmt: skip


def _point(name: str, row: dict) -> dict:
    """The committed optimum's stored point (its params, result and state).

    The stored point of the row's arms, speed and k whose cost is the row's.
    """
    for path in sorted((REPO / "results" / f"{name}.points").glob("*.json")):
        rec = json.loads(path.read_text())
        p, res = rec.get("params", {}), rec.get("result") or {}
        same = (
            p.get("arms") == row["arms"]
            and abs(float(p.get("speed", -1)) - float(row["speed"])) < 1e-9
            and abs(float(p.get("k", 0.0)) - float(row["k"])) < 1e-9
            and abs(float(res.get("C_Gamma", np.nan)) - float(row["C_Gamma"])) <= 1e-6
        )
        if same:
            return rec
    raise KeyError((name, row["arms"], row["speed"], row["k"]))


def _key(arms: str, k: str, speed: str) -> tuple[str, float, float]:
    return arms, round(float(k), 9), round(float(speed), 9)


def _attempt(name, row, x, takeoff_margin, landing_decel) -> tuple[dict, np.ndarray, bool]:
    arms, speed, k = row["arms"], float(row["speed"]), float(row["k"])
    problem = cyclic.problem_for(
        arms, speed=speed, k=k, takeoff_margin=takeoff_margin, landing_decel=landing_decel
    )
    t0 = time.perf_counter()
    gait = cyclic.optimize(problem, x, maxiter=300)
    out = {
        "sweep": name, "arms": arms, "k": k, "speed": speed,
        "cause_before": row["replay_wbcs_cause"], "takeoff_margin": takeoff_margin,
        "landing_decel": "" if landing_decel is None else landing_decel,
        "C_Gamma_before": float(row["C_Gamma"]), "C_Gamma": float(gait.cost),
        "cost_increase_pct": 100.0 * (float(gait.cost) / float(row["C_Gamma"]) - 1.0),
        "feasible": bool(gait.feasible),
    }  # fmt: skip
    held = False
    if gait.feasible:
        traj = gait.trajectory(refine=10)
        fine = traj.provenance.solver["fine_check"]
        out["fine_check_passed"] = bool(fine["passed"])
        out["takeoff_velocity"] = float(fine["checks"]["takeoff"]["worst"])
        if fine["passed"]:
            res = replay.replay(traj, steps=10, reanchor=REANCHOR)
            slips = [c.worst for c in res.checks if c.name == "no_slip"]
            held = bool(res.passed)
            out["wbcs_passed"] = held
            out["wbcs_steps_completed"] = res.steps_completed
            out["wbcs_worst_slip_mm"] = 1000.0 * max(slips, default=0.0)
            out["wbcs_failed_checks"] = " ".join(sorted({c.name for c in res.failed_checks()}))
    out["wall_time_s"] = time.perf_counter() - t0
    return out, (gait.x if gait.feasible else x), held


def main() -> None:
    """Runs the experiment and writes its rows (see the module)."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("-o", "--output", default=str(REPO / "results" / "kaddar9_gait_margins.csv"))
    ap.add_argument("--sweep", action="append", choices=SWEEPS, help="only these (default: all)")
    ap.add_argument(
        "--only", action="append", metavar="ARMS:K:SPEED", help="only these optima (default: all)"
    )
    args = ap.parse_args()
    only = {_key(*o.split(":")) for o in args.only or ()}
    rows_out = []
    for name in args.sweep or SWEEPS:
        for row in csv.DictReader((REPO / "results" / name).open()):
            if row["fine_check_passed"] != "True" or row["replay_wbcs_passed"] == "True":
                continue
            if only and _key(row["arms"], row["k"], row["speed"]) not in only:
                continue
            x = np.array(_point(name, row)["state"]["x"])  # the committed optimum
            if row["replay_wbcs_cause"] == "missed_event":
                plan = [(0.02, None), (0.04, None)]
            else:
                plan = [(0.02, a) for a in (150.0, 100.0, 80.0, 60.0)]
            for margin, decel in plan:  # take-off margins each from the committed optimum
                out, x_next, held = _attempt(name, row, x, margin, decel)
                rows_out.append(out)
                print(json.dumps(out), flush=True)
                if decel is not None:
                    if not out["feasible"]:
                        break
                    x = x_next  # the landing continuation
                if held:
                    break
    atomic.write_csv_atomic(args.output, FIELDS, rows_out)


if __name__ == "__main__":
    main()
