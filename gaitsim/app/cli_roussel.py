"""CLI of the Roussel et al. (1998) comparison: ``compare-methods`` and ``generate-roussel``.

``generate`` is an existing subparser group (gaitsim/app/cli_commands.py), so the single-method
generators live under their own top-level command ``generate-roussel pctc|polynomial|fourier``.
Wire with ``cli_roussel.add_commands(sub)`` in gaitsim/app/cli.py.
"""

from __future__ import annotations

import argparse
import sys
from typing import IO

from gaitsim import jsonio
from gaitsim.app import outputs, pipelines, progress
from gaitsim.app.cli_common import limited_option
from gaitsim.errors import ModelError
from gaitsim.gaits import roussel

__all__ = ["add_commands"]


def _problem(args: argparse.Namespace) -> roussel.Problem:
    return roussel.Problem(step=args.S, period=args.T, knee_bend=args.knee_bend)


def _cmd_compare(args: argparse.Namespace, out: IO[str] | None = None) -> int:
    if args.model != "roussel4":
        raise ModelError(f"--model must be 'roussel4' for compare-methods, got {args.model!r}")
    outputs.check_outputs({"-o/--output": args.output})
    rows = roussel.compare_methods(
        dynamics=args.dynamics,
        quick=args.quick,
        verdict=None if args.no_replay else pipelines.roussel_verdict,
        problem=_problem(args),
        integrator=args.integrator,
        log=None if progress.is_quiet() else sys.stderr,
    )
    print(
        f"Table I, roussel4, {args.dynamics} dynamics (J in N^2 m^2 s, H0 in J, CPU in s)", file=out
    )
    progress.verdict(out, roussel.format_table(rows))
    if args.output:
        roussel.write_csv(rows, args.output)
        print(f"wrote {args.output}", file=out)
    return 0


def _cmd_generate(args: argparse.Namespace, out: IO[str] | None = None) -> int:
    outputs.check_outputs({"-o/--output": args.output, "--report": args.report})
    traj, rep = roussel.generate(
        args.method,
        dynamics=args.dynamics,
        problem=_problem(args),
        intervals=args.N,
        integrator=args.integrator,
        substeps=args.substeps,
        order=args.m,
        harmonics=args.K,
        maxiter=args.maxiter,
        verdict=pipelines.roussel_verdict if args.replay else None,
        log=out,
    )
    path = traj.save(args.output)
    if args.report:
        jsonio.write_json(args.report, rep)
    progress.verdict(
        out,
        f"J = {rep['J']:.6g} N^2 m^2 s, H0 = {rep['H0']:.4g} J, {rep['n_params']} parameters,"
        f" CPU {rep['cpu_time']:.2f} s; wrote {path}",
    )
    if args.replay:
        v = rep["replay"]
        print("physics: survives" if v["passed"] else f"physics: fails {v['failed']}", file=out)
    return 0


def _common(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--dynamics",
        default="simplified",
        choices=["simplified", "full"],
        help="the paper's simplified dynamics or the full model's (default: %(default)s)",
    )
    limited_option(p, "--S", "S", 0.6, "step length")
    limited_option(p, "--T", "roussel_T", 1.0, "single-support duration")
    limited_option(p, "--knee-bend", "knee_bend", 0.25, "boundary knee flexion")


def add_commands(sub: argparse._SubParsersAction) -> None:
    """Adds ``compare-methods`` and ``generate-roussel`` to the ``gaitsim`` parser."""
    p = sub.add_parser(
        "compare-methods", help="Roussel et al. Table I: PCTC vs polynomial vs Fourier"
    )
    p.add_argument("--model", default="roussel4", help="model id (default: %(default)s)")
    _common(p)
    p.add_argument(
        "--quick", action="store_true", help="small iteration limits (not converged; default: off)"
    )
    p.add_argument(
        "--no-replay", action="store_true", help="skip the MuJoCo physics verdict (default: off)"
    )
    p.add_argument(
        "--integrator",
        default=None,
        choices=list(roussel.INTEGRATORS),
        help="PCTC integrator (default: euler for simplified, rk4 for full dynamics)",
    )
    p.add_argument("-o", "--output", default=None, help="CSV table (default: none)")
    p.set_defaults(func=_cmd_compare)

    gen = sub.add_parser("generate-roussel", help="one energy-optimal roussel4 step")
    gsub = gen.add_subparsers(dest="method", required=True)
    for method, text in (
        ("pctc", "piecewise-constant torques (Problem 2)"),
        ("polynomial", "Cartesian hip/foot polynomials through IK (Problem 3)"),
        ("fourier", "joint Fourier series plus a linear term (Problem 4)"),
    ):
        q = gsub.add_parser(method, help=text)
        _common(q)
        limited_option(q, "--N", "N", 10, "PCTC intervals")
        q.add_argument(
            "--integrator",
            default="euler",
            choices=list(roussel.INTEGRATORS),
            help="PCTC integrator (default: %(default)s)",
        )
        limited_option(q, "--substeps", "substeps", 4, "RK4 substeps per interval")
        limited_option(q, "--m", "m", 5, "polynomial order")
        limited_option(q, "--K", "K", 4, "Fourier harmonics")
        limited_option(q, "--maxiter", "maxiter", 300, "optimiser iterations")
        q.add_argument("--replay", action="store_true", help="replay in MuJoCo (default: off)")
        q.add_argument("--report", default=None, help="JSON report file (default: none)")
        q.add_argument(
            "-o", "--output", default=f"{method}.npz", help="gait file (default: %(default)s)"
        )
        q.set_defaults(func=_cmd_generate)
