"""CLI of the Kaddar, Aoustin & Chevallereau (2015) arm-swing study: optimal cyclic kaddar9 gaits.

``gaitsim generate cyclic`` optimises one step (C_Gamma, eq. 11) for an arm mode and speed;
``gaitsim sweep cyclic`` runs chains of them along the speed (Figs. 6, 13, 18) or along the
shoulder spring k at one speed (Fig. 12), each point warm-started from its neighbour, with the
MuJoCo physics verdict beside the optimiser's cost. Wired into the existing ``generate`` and
``sweep`` groups by `add_generate` and `add_sweep` (`gaitsim.app.cli_commands`).
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Mapping
from pathlib import Path
from typing import IO, Any

import numpy as np

from gaitsim import jsonio, pendulum
from gaitsim.app import plans
from gaitsim.app.cli_common import (
    d_max_option,
    executor_arguments,
    gait_margin_options,
    limit_text,
    limited_option,
    parse_range,
    sweep_options,
)
from gaitsim.errors import ModelError
from gaitsim.limits import MAX_SWEEP_POINTS

__all__ = ["add_generate", "add_sweep"]

ARMS = ("active", "bound", "passive")
PAPER_TOP_SPEED = {"arms": 2.1, "bound": 1.65}  # m/s, the paper's highest speeds (§4)


def _check_common(args: argparse.Namespace) -> None:
    if args.model != "kaddar9":
        raise ModelError(f"cyclic gaits need --model kaddar9 (feet, arms), got {args.model!r}")


# --- generate cyclic -----------------------------------------------------------------------------
def _cmd_generate(args: argparse.Namespace, out: IO[str]) -> int:
    from gaitsim.gaits import cyclic, cyclic_multistart

    _check_common(args)
    if args.arms == "bound" and args.k:
        raise ModelError("--arms bound has no shoulder joints: --k needs --arms active or passive")
    from gaitsim.app import outputs, progress

    outputs.check_outputs({"-o/--output": args.output, "--report": args.report})
    problem = cyclic.problem_for(
        args.arms,
        speed=args.speed,
        k=args.k,
        mu=args.mu,
        arm_limit_deg=args.arm_limit,
        torque_limit=args.torque_limit,
        velocity_limit=args.velocity_limit,
        d_max=args.d_max,
        takeoff_margin=args.takeoff_margin,
        landing_decel=args.landing_decel,
    )
    what = f"{args.starts} starts of SLSQP, at most {args.maxiter} iterations each"
    with progress.working(f"optimising the cyclic step ({what})"):
        # the systematic multi-start of the sweeps: the single command gives the best optimum
        gait = cyclic_multistart.optimize_multistart(
            problem, starts=args.starts, seed=0, maxiter=args.maxiter, refine=args.refine
        )  # maxiter 0: the starts, evaluated; the consistent optimum first
        traj = gait.trajectory(refine=args.refine)
    Path(args.output).parent.mkdir(parents=True, exist_ok=True)
    path = traj.save(args.output)
    prov = traj.provenance
    fine = prov.solver["fine_check"]
    s = gait.solver
    spring = f" k={args.k:g} N*m/rad" if args.arms != "bound" else ""
    print(f"cyclic step of kaddar9[arms={args.arms}{spring}] V={args.speed:g} m/s", file=out)
    print(f"  C_Gamma (eq. 11)         {gait.cost:.6g} N^2*m*s", file=out)
    print(f"  C_Gamma on fine grid     {prov.costs['C_Gamma_fine']:.6g} N^2*m*s", file=out)
    print(f"  step length d            {prov.parameters['d']:.4f} m", file=out)
    print(f"  step duration T          {prov.parameters['T']:.4f} s", file=out)
    print(f"  Tds/T                    {prov.parameters['Tds_over_T']:.4f}", file=out)
    print(f"  max arm amplitude        {np.degrees(gait.arm_amplitude()):.2f} deg", file=out)
    print(f"  feasible (nodes)         {gait.feasible}", file=out)
    print(f"  worst margin (nodes)     {s['worst_margin']:.3g}", file=out)
    failed = [k for k, v in fine["checks"].items() if not v["passed"]]
    verdict = "passed" if fine["passed"] else "FAILED " + ",".join(failed)
    print(f"  {f'fine-grid check (x{args.refine})':<24} {verdict}", file=out)
    print(f"  solver                   {s['message']} ({s['iterations']} iterations)", file=out)
    ms = s.get("multistart", {})
    if ms:
        spread = (
            f", C_Gamma of the feasible ones {ms['cost_best']:.6g} .. {ms['cost_worst']:.6g}"
            f" (median {ms['cost_median']:.6g}); {ms['reached_best']} within 0.5 % of the best"
            if ms.get("feasible")
            else ""
        )
        print(
            f"  multi-start              {ms['feasible']}/{ms['starts']} starts feasible{spread}",
            file=out,
        )
        if ms.get("feasible"):
            print(
                f"  consistent (fine grid)   {ms['consistent']} of the {ms['feasible']} feasible"
                + ("" if ms["consistent"] else ": none, the cheapest at the nodes kept"),
                file=out,
            )
    print(f"  wall time                {s['wall_time_s']:.2f} s", file=out)
    progress.verdict(out, f"wrote {path} (physics: gaitsim validate {path} --steps 10)")
    if args.report:
        report = {
            "model": "kaddar9",
            "arms": args.arms,
            "k": args.k,
            "speed": args.speed,
            "C_Gamma": gait.cost,
            "feasible": gait.feasible,
            "fine_check_passed": fine["passed"],
            "arm_amplitude_deg": float(np.degrees(gait.arm_amplitude())),
            "variables": gait.variables,
            "parameters": prov.parameters,
            "costs": prov.costs,
            "solver": prov.solver,
        }
        jsonio.write_json(args.report, report)
        print(f"wrote {args.report}", file=out)
    return 0


# --- sweep cyclic --------------------------------------------------------------------------------
def _fmt(v: Any, spec: str, width: int) -> str:
    if v is None or v == "" or (isinstance(v, float) and math.isnan(v)):
        return f"{'-':>{width}}"
    return f"{v:>{width}{spec}}"


def _cmd_sweep(args: argparse.Namespace, out: IO[str]) -> int:
    from gaitsim.app import sweep

    _check_common(args)
    arms = [a.strip() for a in args.arms.split(",") if a.strip()]
    bad = [a for a in arms if a not in ARMS]
    if bad or not arms:
        raise ModelError(f"--arms must be a comma list of {list(ARMS)}, got {args.arms!r}")
    k_scan = args.k_scan is not None
    if k_scan and args.k is not None:
        raise ModelError("give either --k (chains along speed) or --k-scan (a chain along k)")
    ks = parse_range(
        args.k_scan if k_scan else (args.k or "0"),
        name="--k-scan" if k_scan else "--k",
        limit="k",
    )
    speeds = parse_range(
        args.speeds or ("1.0" if k_scan else "0.6:2.2:0.1"), name="--speeds", limit="speed"
    )
    if len(arms) * len(ks) * len(speeds) > MAX_SWEEP_POINTS:
        raise ModelError(
            f"a sweep must hold at most {MAX_SWEEP_POINTS} points,"
            f" got {len(arms) * len(ks) * len(speeds)}"
        )
    if k_scan and len(speeds) != 1:
        raise ModelError(f"--k-scan runs at a single speed, got --speeds {args.speeds!r}")
    if k_scan and "bound" in arms:
        raise ModelError("--k-scan needs shoulder springs: use --arms active and/or passive")
    if not k_scan and "bound" in arms and any(ks):
        if arms == ["bound"] and not any(k == 0 for k in ks):
            raise ModelError("--arms bound has no shoulder joints: use --k 0 or other arm modes")
        print("note: bound arms have no shoulder spring; bound runs at k = 0 only", file=out)
    extra = {"mu": args.mu, "arm_limit_deg": args.arm_limit, "maxiter": args.maxiter}
    extra["replay_steps"] = args.replay_steps
    if args.starts > 1:  # points of earlier sweeps (one start) keep their keys
        extra["starts"] = args.starts
    if args.d_max != 1.0:  # likewise: the default bound is not in the key
        extra["d_max"] = args.d_max
    if args.takeoff_margin:  # nor the paper's constraints (the opt-in margins' defaults)
        extra["takeoff_margin"] = args.takeoff_margin
    if args.landing_decel is not None:
        extra["landing_decel"] = args.landing_decel
    plan = plans.cyclic_chains(arms, ks, speeds, k_scan=k_scan, **extra)
    rows = sweep.run_sweep("cyclic", plan, **sweep_options(args))
    _table(rows, out, k_scan=k_scan, replay_steps=args.replay_steps)
    if k_scan:
        _resonances(rows, ks, out)
    else:
        _summary(rows, out)
    from gaitsim.app import progress

    progress.verdict(out, f"wrote {args.output} (points in {args.output}.points/)")
    return 0


def _table(rows: list[dict[str, Any]], out: IO[str], *, k_scan: bool, replay_steps: int) -> None:
    head = (
        f"{'arms':<8} {'k':>5} {'V m/s':>6} {'C_Gamma':>11} {'feas':<5} {'fine':<5}"
        f" {'margin':>9} {'d m':>6} {'T s':>6} {'Tds/T':>6} {'arm deg':>7} {'it':>4} {'opt s':>6}"
    )
    if k_scan:
        head += f" {'T_o s':>6} {'2T/T_o':>6}"
    head += f"  physics ({replay_steps} steps): computed torque | feedforward"
    print(head, file=out)
    for r in rows:
        line = f"{r['arms']:<8} {r['k']:>5.2f} {r['speed']:>6.2f}"
        if r["status"] != "ok":
            print(f"{line} failed: {r['error']}", file=out)
            continue
        line += (
            f" {r['C_Gamma']:>11.5g} {_yes(r['feasible']):<5} {_yes(r['fine_check_passed']):<5}"
            f" {r['worst_margin']:>9.3g} {r['d']:>6.3f} {r['T']:>6.3f} {r['Tds_over_T']:>6.3f}"
            f" {r['arm_amplitude_deg']:>7.2f} {r['iterations']:>4d} {r['wall_time_s']:>6.1f}"
        )
        if k_scan:
            line += f" {_fmt(r['arm_period_s'], '.3f', 6)} {_fmt(r['stride_over_To'], '.2f', 6)}"
        verdict = _verdict(r, "replay", replay_steps)
        if r.get("replay_ff_passed") is not None:
            verdict += f" | feedforward {_verdict(r, 'replay_ff', replay_steps)}"
        print(f"{line}  {verdict}", file=out)


def _verdict(r: Mapping[str, Any], prefix: str, steps: int) -> str:
    if r.get(f"{prefix}_passed") is None:
        return "not replayed"
    done = r[f"{prefix}_steps_completed"]
    if r[f"{prefix}_passed"]:
        return f"PASSED {done}/{steps}"
    cause = r.get(f"{prefix}_cause")  # rows of sweeps before the verdict have none
    return (
        f"FAILED {done}/{steps}" + (f" ({cause})" if cause else "") + f": {r[f'{prefix}_failure']}"
    )


def _yes(flag: Any) -> str:
    return "yes" if flag else "NO"


def _summary(rows: list[dict[str, Any]], out: IO[str]) -> None:
    print(
        "\nhighest speed with a feasible optimum (paper: 2.1 m/s with arms, 1.65 m/s bound):",
        file=out,
    )
    modes = dict.fromkeys((r["arms"], r["k"]) for r in rows)
    for arms, k in modes:
        curve = [r for r in rows if r["arms"] == arms and r["k"] == k and r["status"] == "ok"]
        feasible = [r["speed"] for r in curve if r["feasible"]]
        fine = [r["speed"] for r in curve if r["feasible"] and r["fine_check_passed"]]
        physics = [r["speed"] for r in curve if r["replay_passed"]]
        paper = PAPER_TOP_SPEED["bound" if arms == "bound" else "arms"]
        label = f"{arms}" + ("" if arms == "bound" else f" k={k:g}")
        print(
            f"  {label:<16} feasible {_fmt(max(feasible, default=None), '.2f', 5)} m/s,"
            f" also fine-grid {_fmt(max(fine, default=None), '.2f', 5)} m/s,"
            f" survives the replay {_fmt(max(physics, default=None), '.2f', 5)} m/s"
            f" (paper {paper} m/s; {len(feasible)}/{len(curve)} speeds feasible)",
            file=out,
        )


def _resonances(rows: list[dict[str, Any]], ks: list[float], out: IO[str]) -> None:
    ok = [r for r in rows if r["status"] == "ok"]
    if not ok:
        return
    T = float(np.median([r["T"] for r in ok]))
    marks = pendulum.resonant_springs(pendulum.kaddar9_arm_period, T, max(ks))
    where = ", ".join(f"k{n} = {k:.2f}" for n, k in marks) or "none in the scanned range"
    print(
        f"\nresonances 2T = n T_o(k) (eq. 23) at the median T = {T:.3f} s: {where} N*m/rad"
        " (paper: k1 = 4.8 N*m/rad at 1 m/s)",
        file=out,
    )
    for arms in dict.fromkeys(r["arms"] for r in ok):
        curve = [r for r in ok if r["arms"] == arms]
        peak = max(curve, key=lambda r: r["arm_amplitude_deg"])
        print(
            f"  {arms}: largest arm amplitude {peak['arm_amplitude_deg']:.1f} deg at"
            f" k = {peak['k']:g} (2T/T_o = {_fmt(peak['stride_over_To'], '.2f', 1)})",
            file=out,
        )


# --- wiring --------------------------------------------------------------------------------------


def _common(p: argparse.ArgumentParser) -> None:
    p.add_argument("--model", default="kaddar9", help="model id (default: %(default)s)")
    limited_option(p, "--mu", "mu", 0.7, "friction coefficient of the floor")
    limited_option(p, "--arm-limit", "arm_limit_deg", 60.0, "max |q6|, |q7|")
    limited_option(
        p, "--maxiter", "maxiter", 200, "SLSQP iterations (0: evaluate the initial guess only)"
    )
    d_max_option(p)
    gait_margin_options(p)


def add_generate(gsub: argparse._SubParsersAction) -> None:
    """Adds ``cyclic`` to the ``generate`` group."""
    p = gsub.add_parser(
        "cyclic", help="Kaddar et al. 2015 optimal cyclic kaddar9 step (C_Gamma, arm modes)"
    )
    _common(p)
    p.add_argument(
        "--arms", default="active", choices=list(ARMS), help="arm mode (default: %(default)s)"
    )
    limited_option(p, "--k", "k", 0.0, "shoulder spring")
    limited_option(p, "--speed", "speed", 1.0, "walking speed V")
    limited_option(
        p, "--torque-limit", "torque_limit", None, "actuator torque bound of the optimisation"
    )
    limited_option(
        p, "--velocity-limit", "velocity_limit", None, "joint-rate bound of the optimisation"
    )
    limited_option(p, "--refine", "refine", 10, "fine-grid factor of the output")
    limited_option(
        p,
        "--starts",
        "cyclic_starts",
        8,
        "starts of the multi-start (step lengths, arm phases, double-support fractions; the"
        " best kept, every local optimum reported in the solver record)",
    )
    p.add_argument("--report", default=None, help="JSON report file (default: none)")
    p.add_argument("-o", "--output", default="gait.npz", help="gait file (default: %(default)s)")
    p.set_defaults(func=_cmd_generate)


def add_sweep(ssub: argparse._SubParsersAction) -> None:
    """Adds ``cyclic`` to the ``sweep`` group."""
    p = ssub.add_parser(
        "cyclic", help="C_Gamma versus speed per arm mode, or versus k (Kaddar Figs. 6, 12, 13, 18)"
    )
    _common(p)
    p.add_argument(
        "--arms",
        default="bound,active,passive",
        help="comma list of arm modes (default: %(default)s)",
    )
    p.add_argument(
        "--k",
        default=None,
        help=f"START:STOP:STEP or comma list, each {limit_text('k')} (default: 0)",
    )
    p.add_argument(
        "--speeds",
        default=None,
        help=f"START:STOP:STEP or comma list, each {limit_text('speed')} (default: 0.6:2.2:0.1)",
    )
    p.add_argument(
        "--k-scan",
        default=None,
        help="a chain along k at the single --speeds value (default 1.0), e.g. 0:20:0.5 (Fig. 12)"
        " (default: none)",
    )
    limited_option(
        p, "--replay-steps", "replay_steps", 10, "MuJoCo replay steps per point (0: none)"
    )
    limited_option(
        p,
        "--starts",
        "cyclic_starts",
        1,
        "cold starts per point beside the chain's warm start (other step lengths and arm"
        " phases, the best kept; 1: a cold start only when the warm one ends infeasible)",
    )
    executor_arguments(p, default_output="cyclic.csv")
    p.set_defaults(func=_cmd_sweep)
