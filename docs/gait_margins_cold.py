"""The gait margins of active arms at 2.0 and 2.1 m/s, from cold starts through the product.

Are the warm continuations of ``docs/gait_margins.py`` (one start each) our local minima?

    .venv/bin/python docs/gait_margins_cold.py [-j 2] [-o out.csv]

Each configuration runs the commands a user would run,

    gaitsim generate cyclic --arms active --speed V --takeoff-margin M
        --landing-decel A --starts N --report report.json -o gait.npz   (one line)
    gaitsim validate gait.npz --no-video --no-rrd --json

(``--starts 8``: the six grid starts and one Latin hypercube, seed 0, as for every committed
optimum; 32 at A = 150 m/s^2), and writes a row: how many starts are feasible and how many
reached the best, its C_Gamma beside the warm continuation's
(``results/kaddar9_gait_margins.csv``, empty where that has no row), the fine-grid re-check,
and the verdict under ``wbc-soft`` (the default on flat feet). Minutes per configuration on one
core; ``-j`` runs that many at once.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import subprocess
import sys
import tempfile
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from gaitsim import atomic  # noqa: E402

#: (speed m/s, take-off margin m/s, landing envelope m/s^2, starts)
CONFIGS = tuple(
    [(v, 0.02, a, 8) for v in (2.0, 2.1) for a in (150.0, 100.0, 80.0, 60.0)]
    + [(v, 0.04, 100.0, 8) for v in (2.0, 2.1)]
    + [(v, 0.02, 150.0, 32) for v in (2.0, 2.1)]
)
FIELDS = (
    "arms", "speed", "takeoff_margin", "landing_decel", "starts", "seed", "starts_feasible",
    "starts_reached_best", "C_Gamma", "C_Gamma_continuation", "fine_check_passed",
    "reference_passed", "wbcs_passed", "wbcs_steps_completed", "first_failing",
    "first_failing_step", "first_failing_worst", "first_failing_detail", "wbcs_worst_slip_mm",
    "ended", "wall_time_s",
)  # fmt: skip


def _continuation() -> dict[tuple[float, float, float], float]:
    out = {}
    for r in csv.DictReader((REPO / "results" / "kaddar9_gait_margins.csv").open()):
        if (
            r["arms"] == "active"
            and r["sweep"] == "kaddar9_cyclic_speed.csv"
            and r["landing_decel"]
        ):
            key = (float(r["speed"]), float(r["takeoff_margin"]), float(r["landing_decel"]))
            out[key] = float(r["C_Gamma"])
    return out


def _gaitsim(*args: str) -> subprocess.CompletedProcess:
    env = dict(os.environ, MUJOCO_GL=os.environ.get("MUJOCO_GL", "egl"))
    cmd = [sys.executable, "-m", "gaitsim", *args]
    return subprocess.run(cmd, capture_output=True, text=True, cwd=REPO, env=env, check=False)


def run_one(config: tuple[float, float, float, int], warm: dict) -> dict:
    """One configuration: generate from cold starts, then validate (see the module)."""
    speed, margin, decel, starts = config
    with tempfile.TemporaryDirectory() as tmp:
        gait, rep = Path(tmp) / "gait.npz", Path(tmp) / "report.json"
        gen = _gaitsim(
            "generate", "cyclic", "--arms", "active", "--speed", str(speed), "--takeoff-margin",
            str(margin), "--landing-decel", str(decel), "--starts", str(starts), "--report",
            str(rep), "-o", str(gait),
        )  # fmt: skip
        if gen.returncode != 0:
            raise RuntimeError(f"generate {config} failed: {gen.stderr.strip()}")
        r = json.loads(rep.read_text())
        val = _gaitsim("validate", str(gait), "--out", str(Path(tmp) / "val"), "--no-video",
                       "--no-rrd", "--json", "--reanchor", "step")  # fmt: skip
        # (--reanchor step: the committed rows' controller, before the toe-impact re-anchor)
        if val.returncode not in (0, 1):
            raise RuntimeError(f"validate {config} failed: {val.stderr.strip()}")
    v = json.loads(val.stdout)
    ms = r["solver"]["multistart"]
    sim = v["verdict"]["simulation"]["cause"] or {}
    first = sim.get("first_failing") or {}
    slips = [
        c["worst"] for c in v["checks"] if c["name"] == "no_slip" and c["source"] == "simulation"
    ]
    return {
        "arms": "active", "speed": speed, "takeoff_margin": margin, "landing_decel": decel,
        "starts": ms["starts"], "seed": ms["seed"], "starts_feasible": ms["feasible"],
        "starts_reached_best": ms["reached_best"], "C_Gamma": r["C_Gamma"],
        "C_Gamma_continuation": warm.get((speed, margin, decel), ""),
        "fine_check_passed": r["fine_check_passed"],
        "reference_passed": v["verdict"]["reference"]["passed"], "wbcs_passed": v["passed"],
        "wbcs_steps_completed": v["steps_completed"], "first_failing": first.get("check", ""),
        "first_failing_step": first.get("step", ""), "first_failing_worst": first.get("worst", ""),
        "first_failing_detail": first.get("detail", "").split(":")[0],
        "wbcs_worst_slip_mm": 1000.0 * max(slips, default=0.0), "ended": sim.get("ended", ""),
        "wall_time_s": r["solver"]["wall_time_s"],
    }  # fmt: skip


def main() -> None:
    """Runs the configurations and writes their rows (see the module)."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument(
        "-o", "--output", default=str(REPO / "results" / "kaddar9_gait_margins_cold.csv")
    )
    ap.add_argument("-j", "--jobs", type=int, default=1, help="configurations at once")
    args = ap.parse_args()
    warm = _continuation()
    with ThreadPoolExecutor(max_workers=max(args.jobs, 1)) as pool:
        rows = list(pool.map(lambda c: run_one(c, warm), CONFIGS))
    for row in rows:
        print(json.dumps(row), flush=True)
    rows.sort(key=lambda r: (r["speed"], r["starts"], r["takeoff_margin"], -r["landing_decel"]))
    atomic.write_csv_atomic(args.output, FIELDS, rows)


if __name__ == "__main__":
    main()
