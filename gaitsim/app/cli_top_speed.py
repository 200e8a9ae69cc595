"""CLI ``gaitsim sweep top-speed`` and ``gaitsim sweep reverdict``.

``top-speed``: the highest feasible kaddar9 speed, by bisection; ``reverdict``: a cyclic sweep's
checks and verdicts redone with the current code, its optima kept.

One bisection (`gaitsim.app.top_speed.highest_speed`) per arm mode and spring, in parallel
processes; the summary rows go to a CSV (written atomically), every point to its store
(``OUT.points/``, the same keys as ``gaitsim sweep cyclic``: copying a speed sweep's points
there reuses them).
"""

from __future__ import annotations

import argparse
import concurrent.futures
from pathlib import Path
from typing import IO, Any

from gaitsim.app.cli_common import d_max_option, limited_option
from gaitsim.atomic import write_csv_atomic
from gaitsim.errors import ModelError

__all__ = ["add_sweep"]

ARMS = ("active", "bound", "passive")


def _one(kw: dict[str, Any]) -> dict[str, Any]:
    from gaitsim.app import top_speed

    return top_speed.highest_speed(**kw)


def _cmd(args: argparse.Namespace, out: IO[str]) -> int:
    from gaitsim.app import progress

    arms = [a.strip() for a in args.arms.split(",") if a.strip()]
    bad = [a for a in arms if a not in ARMS]
    if bad or not arms:
        raise ModelError(f"--arms must be a comma list of {list(ARMS)}, got {args.arms!r}")
    if "bound" in arms and args.k:
        raise ModelError("--arms bound has no shoulder joints: --k needs --arms active or passive")
    output = Path(args.output)
    store = output.with_name(output.name + ".points")
    from gaitsim.app import outputs

    # an unusable output is refused before any point is solved
    outputs.check_outputs({"-o/--output": output}, folders={"-o/--output (its points)": store})
    jobs = [
        {
            "arms": a,
            "k": args.k,
            "low": args.low,
            "step": args.step,
            "resolution": args.resolution,
            "starts": args.starts,
            "d_max": args.d_max,
            "replay_steps": args.replay_steps,
            "maxiter": args.maxiter,
            "store": str(store),
        }
        for a in arms
    ]
    with progress.working(f"bisecting the highest feasible speed of {', '.join(arms)}"):
        if len(jobs) == 1 or args.workers == 1:
            rows = [_one(j) for j in jobs]
        else:
            with concurrent.futures.ProcessPoolExecutor(args.workers or len(jobs)) as pool:
                rows = list(pool.map(_one, jobs))
    from gaitsim.app.sweep import format_row

    write_csv_atomic(output, list(rows[0]), map(format_row, rows))
    for r in rows:
        if not r["low_feasible"]:
            print(f"{r['arms']} k={r['k']:g}: --low {args.low} m/s is not feasible", file=out)
            continue
        where = (
            f"first infeasible {r['first_infeasible']} m/s (worst there: {r['above_worst_group']})"
            if r["first_infeasible"] is not None
            else "feasible up to the Froude limit"
        )
        bound = r["top_active_groups"] or "none"
        d_note = f", d = {r['d']:.3f} m at the d bound" if r["top_d_at_bound"] else ""
        print(
            f"{r['arms']} k={r['k']:g} (d <= {r['d_max']:g} m): highest feasible speed"
            f" {r['top_speed']} m/s, {where}; at the top, constraints at their bound: {bound}"
            f"{d_note}",
            file=out,
        )
    progress.verdict(out, f"wrote {output} (points in {store}/)")
    return 0


def _cmd_reverdict(args: argparse.Namespace, out: IO[str]) -> int:
    from gaitsim.app import progress, reverdict

    with progress.working(f"redoing the checks and verdicts of {args.sweep}"):
        rows = reverdict.reverdict_sweep(
            args.sweep, workers=args.workers or 1, controllers=args.controller
        )
    held = sum(1 for r in rows if r.get("replay_passed"))
    progress.verdict(
        out, f"rewrote {args.sweep}: {len(rows)} points, {held} hold every check (computed torque)"
    )
    return 0


def add_sweep(ssub: argparse._SubParsersAction) -> None:
    """Adds ``top-speed`` and ``reverdict`` to the ``sweep`` group."""
    r = ssub.add_parser(
        "reverdict",
        help="redo a cyclic sweep's fine-grid checks and replay verdicts, keeping its optima",
    )
    r.add_argument("sweep", help="the sweep's CSV (its points in CSV.points/)")
    limited_option(r, "--workers", "workers", None, "parallel processes (default: 1)")
    from replay.sim import CONTROLLERS

    r.add_argument(
        "--controller",
        action="append",
        choices=[c for c in CONTROLLERS if c != "auto"],
        help="redo only this controller's verdicts, repeatable (default: all four)",
    )
    r.set_defaults(func=_cmd_reverdict)
    p = ssub.add_parser(
        "top-speed",
        help="the highest feasible kaddar9 speed per arm mode, by bisection (Kaddar et al. §4)",
    )
    p.add_argument(
        "--arms", default="bound,active", help="comma list of arm modes (default: %(default)s)"
    )
    limited_option(p, "--k", "k", 0.0, "shoulder spring")
    limited_option(p, "--low", "speed", 1.8, "a feasible speed to start from")
    limited_option(p, "--step", "speed", 0.1, "rise from --low by this until infeasible")
    limited_option(p, "--resolution", "speed", 0.01, "bisection resolution")
    limited_option(p, "--starts", "cyclic_starts", 8, "starts of the multi-start per speed")
    d_max_option(p)
    limited_option(
        p, "--replay-steps", "replay_steps", 10, "MuJoCo replay steps per point (0: none)"
    )
    limited_option(p, "--maxiter", "maxiter", 200, "SLSQP iterations per start (0: evaluate)")
    limited_option(p, "--workers", "workers", None, "parallel bisections (default: one per mode)")
    p.add_argument(
        "-o", "--output", default="top_speed.csv", help="CSV to write (default: %(default)s)"
    )
    p.set_defaults(func=_cmd)
