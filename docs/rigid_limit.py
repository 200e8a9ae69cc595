"""The rigid-contact limit of the kaddar9 optima that fail under ``wbc-soft``.

Does a consistent optimum that fails on the model's 10 ms contact hold as the contact tends to
the paper's rigid one?

    .venv/bin/python docs/rigid_limit.py [-j 2] [--only active:0:2.2] [-o out.csv]

For every committed optimum that passes its fine-grid re-check and fails under ``wbc-soft``
(``results/kaddar9_cyclic_{speed,spring,kscan}.csv``), and for the 8 of `CONTROLS` that hold
under it (a control group), the committed step is replayed for 10 steps on stiffer feet-floor
contacts (``contact_timeconst`` 2.5, 1.25, 0.625 and 0.3125 ms, each at a physics step of a
twentieth of it, the model's ratio: 10 ms at 0.5 ms) under the rigid-contact whole-body QP
``wbc`` and under ``wbc-soft``, seated (`replay.ReplayOptions.seat`: the front heel's contact
sphere, 0.1-0.17 mm in the floor in the reference's own state, put on it; ``--no-seat``: the
reference's own state) and re-anchored at each step's start and toe impact (the default). A
row per optimum, contact and controller. The same replays from the CLI:

    gaitsim validate gait.npz --controller wbc --contact-timeconst 0.000625 \
        --timestep 0.00003125 --seat

Each replay takes 1-29 s on one core (the stiffest, 0.3125 ms at 15.6 us, the longest). The
committed rows: ``results/kaddar9_rigid_limit.csv`` by the command above without options, and
``results/kaddar9_rigid_limit_stiffest.csv`` by

    .venv/bin/python docs/rigid_limit.py --timeconst 0.00015625 --controller wbc \
        --only bound:0:1.1 --only bound:0:1.9 --only bound:0:2.2 --only active:0:2.0 \
        --only passive:4.8:1.9 --only active:0:2.1 --only active:0:2.2 \
        --only passive:4.8:2.2 -o results/kaddar9_rigid_limit_stiffest.csv
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
import time
from multiprocessing import Pool
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(REPO / "docs"))

from gait_margins import SWEEPS, _key, _point  # noqa: E402

import replay  # noqa: E402
from gaitsim import atomic  # noqa: E402
from gaitsim.app import reverdict  # noqa: E402

TIMECONSTS = (0.0025, 0.00125, 0.000625, 0.0003125)  # s; the model's is 0.01
CONTROLLERS = ("wbc", "wbc-soft")
#: optima that hold under ``wbc-soft`` on the model's contact, replayed as a control group
CONTROLS = (
    ("kaddar9_cyclic_speed.csv", "bound", "0", "1.0"),
    ("kaddar9_cyclic_speed.csv", "bound", "0", "1.6"),
    ("kaddar9_cyclic_speed.csv", "active", "0", "1.0"),
    ("kaddar9_cyclic_speed.csv", "active", "0", "1.6"),
    ("kaddar9_cyclic_speed.csv", "passive", "0", "1.0"),
    ("kaddar9_cyclic_speed.csv", "passive", "0", "1.4"),
    ("kaddar9_cyclic_spring.csv", "passive", "4.8", "1.0"),
    ("kaddar9_cyclic_kscan.csv", "passive", "5", "1.0"),
)
FIELDS = (
    "sweep", "arms", "k", "speed", "C_Gamma", "wbcs_cause_committed", "contact_timeconst_ms",
    "timestep_ms", "controller", "seat", "reanchor", "passed", "steps_completed", "worst_slip_mm",
    "failed_checks", "first_failure", "wall_time_s",
)  # fmt: skip


def _replays(job: tuple) -> list[dict]:
    """Every contact and controller of one committed optimum (sweep, row, contacts, controllers)."""
    name, row, timeconsts, controllers, seated = job
    arms, speed, k = row["arms"], float(row["speed"]), float(row["k"])
    traj = reverdict.point_trajectory(_point(name, row))  # the stored optimum
    rows = []
    for tc in timeconsts:
        for controller in controllers:
            t0 = time.perf_counter()
            res = replay.replay(
                traj, steps=10, controller=controller, contact_timeconst=tc, timestep=tc / 20,
                seat=seated,
            )  # fmt: skip
            failed = res.failed_checks()
            first = failed[0] if failed else None
            slips = [c.worst for c in res.checks if c.name == "no_slip"]
            rows.append({
                "sweep": name, "arms": arms, "k": k, "speed": speed,
                "C_Gamma": float(row["C_Gamma"]),
                "wbcs_cause_committed": row["replay_wbcs_cause"] or "holds",
                "contact_timeconst_ms": 1e3 * tc, "timestep_ms": 1e3 * tc / 20,
                "controller": controller, "seat": seated, "reanchor": res.options.reanchor,
                "passed": bool(res.passed),
                "steps_completed": res.steps_completed,
                "worst_slip_mm": round(1e3 * max(slips, default=0.0), 3),
                "failed_checks": " ".join(sorted({c.name for c in failed})),
                "first_failure": "" if first is None else
                f"{first.name} step {first.step} at {first.time:.4f} s: {first.worst:.4g}"
                f" {first.unit} ({first.detail})".replace("\n", " "),
                "wall_time_s": round(time.perf_counter() - t0, 2),
            })  # fmt: skip
    return rows


def main() -> None:
    """Runs the experiment and writes its rows (see the module)."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("-o", "--output", default=str(REPO / "results" / "kaddar9_rigid_limit.csv"))
    ap.add_argument("-j", "--jobs", type=int, default=2, help="processes (default: 2)")
    ap.add_argument(
        "--only", action="append", metavar="ARMS:K:SPEED", help="only these optima (default: all)"
    )
    ap.add_argument(
        "--timeconst", action="append", type=float, metavar="S",
        help=f"contact time constants, s (default: {' '.join(map(str, TIMECONSTS))})",
    )  # fmt: skip
    ap.add_argument("--controller", action="append", choices=CONTROLLERS, help="(default: both)")
    ap.add_argument(
        "--no-seat", dest="seat", action="store_false",
        help="start from the reference's own state, the front heel's sphere up to 0.17 mm in"
        " the floor (default: seated, `replay.ReplayOptions.seat`)",
    )  # fmt: skip
    args = ap.parse_args()
    spec = (tuple(args.timeconst or TIMECONSTS), tuple(args.controller or CONTROLLERS), args.seat)
    only = {_key(*o.split(":")) for o in args.only or ()}
    control = {(name, _key(arms, k, speed)) for name, arms, k, speed in CONTROLS}
    jobs = []
    for name in SWEEPS:
        for row in csv.DictReader((REPO / "results" / name).open()):
            key = _key(row["arms"], row["k"], row["speed"])
            if (name, key) in control and row["replay_wbcs_passed"] == "True":
                jobs.append((name, row, *spec))
                continue
            if row["fine_check_passed"] != "True" or row["replay_wbcs_passed"] == "True":
                continue
            if not only or key in only:
                jobs.append((name, row, *spec))
    rows_out = []
    with Pool(max(args.jobs, 1)) as pool:
        for rows in pool.imap(_replays, jobs):
            for r in rows:
                print(json.dumps(r), flush=True)
            rows_out.extend(rows)
    atomic.write_csv_atomic(args.output, FIELDS, rows_out)


if __name__ == "__main__":
    main()
