"""Subcommands of ``gaitsim`` that generate, sweep and validate gaits (argument parsing only).

The CLI is the one place that knows both layers: ``validate`` and ``demo`` import `replay`
lazily inside the command.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from gaitsim.app import cli_cyclic, pipelines, plans
from gaitsim.app.cli_common import default_of, executor_arguments, parse_range, sweep_options
from gaitsim.errors import ModelError, TrajectoryError

__all__ = ["add_commands", "run_demo"]


# --- generate -----------------------------------------------------------------------------------
def _cmd_generate(args: argparse.Namespace, out) -> int:
    from gaitsim.gaits import aoustin

    if args.model != "aoustin7":
        raise ModelError(
            f"generate ballistic needs --model aoustin7 (point feet), got {args.model!r}"
        )
    if args.mu is not None and not (np.isfinite(args.mu) and args.mu >= 0):
        raise ModelError(f"--mu must be a finite value >= 0, got {args.mu}")
    if not (args.T > 0):
        raise ModelError(f"--T must be > 0 s, got {args.T}")
    gait = aoustin.generate_ballistic(
        params_set=args.params,
        L=args.L,
        T=args.T,
        arm_amplitude=float(np.radians(args.arm_amplitude)),
        branch=args.branch,
        mu=args.mu,
        approach=args.approach,
        starts=args.starts,
    )
    path = gait.trajectory.save(args.output)
    ss, ds = gait.single_support, gait.double_support
    print(
        f"ballistic step of aoustin7[{args.params}] L={args.L} m T={args.T} s"
        f" a={args.arm_amplitude} deg"
        f" ({ss.branch})",
        file=out,
    )
    print(f"  W (eq. 10)               {ds.W:.4f} J", file=out)
    print(f"  BVP endpoint residual    {ss.residual:.2e} rad", file=out)
    print(f"  eqs (4)-(7) residual     {ds.residual:.2e}", file=out)
    print(f"  min vertical reaction    {ss.min_normal_force:.2f} N", file=out)
    print(f"  min swing clearance      {ss.min_clearance * 1e3:.3f} mm", file=out)
    print(f"  CoM vertical excursion   {ss.com_excursion * 100:.2f} cm", file=out)
    print(f"  admissible               {ss.admissible}", file=out)
    print(
        f"  local minima at best     {ds.report['starts_within_1e-6_of_best']}"
        f"/{ds.report['starts']}",
        file=out,
    )
    print(f"  wall time                {gait.report['wall_time']:.2f} s", file=out)
    print(f"wrote {path}", file=out)
    return 0


# --- sweep --------------------------------------------------------------------------------------
def _cmd_sweep(args: argparse.Namespace, out) -> int:
    from gaitsim import params
    from gaitsim.app import arm_swing, sweep

    sets = [s.strip() for s in args.params.split(",") if s.strip()]
    for s in sets:
        if s not in params.AOUSTIN7_SETS:
            raise ModelError(
                f"unknown params_set {s!r} for 'aoustin7'; available: {list(params.AOUSTIN7_SETS)}"
            )
    Ls = parse_range(args.L, name="--L")
    Ts = parse_range(args.T, name="--T")
    amps = parse_range(args.arm_amplitude, name="--arm-amplitude")
    options = sweep_options(args)
    plan = plans.ballistic_chains(
        sets, Ls, Ts, amps, mu=args.mu, approach=args.approach, starts=args.starts
    )
    rows = sweep.run_sweep("ballistic", plan, **options)
    print(
        f"{'set':<8} {'L m':>5} {'T s':>5} {'a_opt deg':>9} {'W_min J':>9} {'where':<9}"
        f" {'failed':>6}",
        file=out,
    )
    for s in sets:
        for L in Ls:
            for T in Ts:
                curve = [r for r in rows if r["params_set"] == s and r["L"] == L and r["T"] == T]
                a_opt, w_min, where = arm_swing.optimal_amplitude(curve)
                failed = sum(r["status"] != "ok" for r in curve)
                print(
                    f"{s:<8} {L:>5.2f} {T:>5.2f} {a_opt:>9.2f} {w_min:>9.3f} {where:<9}"
                    f" {failed:>6d}",
                    file=out,
                )
    print(f"wrote {args.output} (points in {args.output}.points/)", file=out)
    return 0


def _cmd_sweep_arm_period(args: argparse.Namespace, out) -> int:
    from gaitsim.app import sweep

    ks = parse_range(args.k, name="--k")
    if min(ks) < 0:
        raise ModelError(f"--k must be >= 0 N*m/rad, got {min(ks)}")
    rows = sweep.run_sweep("arm_period", [[{"k": k}] for k in ks], **sweep_options(args))
    print(f"{'k N*m/rad':>10} {'T_o sim s':>10} {'T_o eq.22 s':>12}", file=out)
    for r in rows:
        if r["status"] == "ok":
            print(f"{r['k']:>10.3f} {r['period']:>10.4f} {r['formula']:>12.4f}", file=out)
        else:
            print(f"{r['k']:>10.3f} failed: {r['error']}", file=out)
    print(f"wrote {args.output}", file=out)
    return 0


# --- validate -----------------------------------------------------------------------------------
def _print_run(run, steps: int, out, *, slowmo: float = 1.0) -> int:
    """Prints the check table and the verdict of a `pipelines.ValidationRun`; its exit code."""
    result, report = run.result, run.report
    print(pipelines.check_table(result), file=out)
    rms = np.degrees(report["tracking"]["rms_rad"])
    print(
        f"\n{result.steps_completed}/{steps} steps, tracking RMS {rms:.3f} deg, "
        f"{'PASSED' if result.passed else 'FAILED'}",
        file=out,
    )
    if not result.passed:
        print(
            "failed: "
            + ", ".join(report["failed"])
            + (f"; {result.failure}" if result.failure else ""),
            file=out,
        )
    print(f"wrote {run.report_path}", file=out)
    if run.rrd is not None:
        print(
            f"wrote {run.rrd} in {run.seconds['rrd']:.2f} s (open it with: rerun {run.rrd})",
            file=out,
        )
    if run.video is not None:
        print(
            f"wrote {run.video}: {run.frames} frames at 30 fps"
            + (f", slowmo {slowmo:g}" if slowmo != 1 else "")
            + f", rendered in {run.seconds['video']:.1f} s",
            file=out,
        )
    return run.exit_code


def _replay_options(args: argparse.Namespace):
    import replay

    if args.steps < 1:
        raise TrajectoryError(f"--steps must be >= 1, got {args.steps}")
    if not (np.isfinite(args.pulse_width) and args.pulse_width > 0):
        raise TrajectoryError(f"--pulse-width must be a finite value > 0 s, got {args.pulse_width}")
    if args.friction is not None and not (np.isfinite(args.friction) and args.friction >= 0):
        raise TrajectoryError(f"--friction must be a finite value >= 0, got {args.friction}")
    if not (np.isfinite(args.slowmo) and args.slowmo > 0):
        raise TrajectoryError(
            f"--slowmo must be a finite value > 0 (2 = half speed), got {args.slowmo}"
        )
    return replay.ReplayOptions(
        steps=args.steps,
        reset=args.reset,
        pulse_width=args.pulse_width,
        friction=args.friction,
        clock=args.clock,
        controller=args.controller,
    )


def _cmd_validate(args: argparse.Namespace, out) -> int:
    from gaitsim.trajectory import GaitTrajectory

    options = _replay_options(args)
    trajectory = GaitTrajectory.load(args.gait)
    run = pipelines.validate(
        trajectory,
        args.out,
        options=options,
        rrd=None if args.no_rrd else (Path(args.rrd).absolute() if args.rrd else "run.rrd"),
        video=None if args.no_video else (Path(args.video).absolute() if args.video else "run.mp4"),
        slowmo=args.slowmo,
        log=out,
    )
    return _print_run(run, args.steps, out, slowmo=args.slowmo)


def run_demo(out) -> int:
    """``gaitsim demo``: `pipelines.demo` into ``runs/demo``, printed."""
    run = pipelines.demo("runs/demo", log=out)
    code = _print_run(run, pipelines.DEMO["steps"], out)
    print(f"\ninspect the run:  rerun {run.rrd}    (or .venv/bin/rerun {run.rrd})", file=out)
    print(f"watch it:         {run.video}", file=out)
    return code


def _cmd_robustness(args: argparse.Namespace, out) -> int:
    from gaitsim.trajectory import GaitTrajectory
    from replay import robustness

    if args.steps < 1:
        raise TrajectoryError(f"--steps must be >= 1, got {args.steps}")
    if args.n < 1:
        raise TrajectoryError(f"--n must be >= 1, got {args.n}")
    if args.workers is not None and args.workers < 1:
        raise TrajectoryError(f"--workers must be >= 1, got {args.workers}")
    pushes = parse_range(args.push, name="--push")
    trajectory = GaitTrajectory.load(args.gait)
    report = robustness.robustness(
        trajectory,
        steps=args.steps,
        pushes=pushes,
        n=args.n,
        push_step=args.push_step,
        push_phase=args.push_phase,
        mass_scale=args.mass_scale,
        inertia_scale=args.inertia_scale,
        friction=args.friction,
        torque_limit=args.torque_limit,
        qpos_noise=args.qpos_noise,
        qvel_noise=args.qvel_noise,
        workers=args.workers,
    )
    print(f"{'push N*s':>9} {'survival':>9} {'mean steps':>11}  failing checks", file=out)
    for c in report["curve"]:
        checks = ", ".join(f"{k} x{v}" for k, v in sorted(c["failed_checks"].items())) or "-"
        print(
            f"{c['push_impulse']:>9.2f} {c['survival_rate']:>9.2f}"
            f" {c['mean_steps_survived']:>11.2f}  {checks}",
            file=out,
        )
    print(
        f"largest push survived by every copy: {report['largest_push_survived']} N*s "
        f"({report['copies']} copies in one mujoco.batch run, {report['wall_time']:.1f} s,"
        f" {report['sim_steps_per_s']:.0f} sim steps/s)",
        file=out,
    )
    json_path, png = robustness.write_report(report, Path(args.output))
    print(f"wrote {json_path} and {png}", file=out)
    return 0


def replay_arguments(p: argparse.ArgumentParser) -> None:
    """Adds the `replay.ReplayOptions` options, their defaults taken from that dataclass."""
    from replay import ReplayOptions
    from replay.sim import CONTROLLERS

    def d(name: str):
        return default_of(ReplayOptions, name)

    p.add_argument(
        "--steps",
        type=int,
        default=d("steps"),
        help="chained steps to replay (default: %(default)s)",
    )
    p.add_argument(
        "--reset",
        default=d("reset"),
        choices=["ideal", "pulse"],
        help="impulsive reset: ideal (Dirac, written into qvel) or pulse (torque pulses through"
        " MuJoCo's contacts) (default: %(default)s)",
    )
    p.add_argument(
        "--pulse-width",
        type=float,
        default=d("pulse_width"),
        metavar="S",
        help="width of each torque pulse of --reset pulse, s (default: %(default)s)",
    )
    p.add_argument(
        "--friction",
        type=float,
        default=d("friction"),
        metavar="MU",
        help="floor friction override (default: the model's)",
    )
    p.add_argument(
        "--clock",
        default=d("clock"),
        choices=["auto", "time", "phase"],
        help="what indexes the reference: time, the stance angle (phase), or auto: phase in"
        " point-foot single support (default: %(default)s)",
    )
    p.add_argument(
        "--controller",
        default=d("controller"),
        choices=list(CONTROLLERS),
        help="computed torque at the simulated state, or the reference torques plus PD"
        " (default: %(default)s)",
    )


def add_commands(sub: argparse._SubParsersAction) -> None:
    """Adds ``generate``, ``sweep``, ``robustness`` and ``validate`` to the ``gaitsim`` parser."""
    gen = sub.add_parser("generate", help="generate an optimal gait")
    gsub = gen.add_subparsers(dest="generator", required=True)
    p = gsub.add_parser(
        "ballistic", help="Aoustin & Formal'skii ballistic step with impulsive double support"
    )
    p.add_argument("--model", default="aoustin7")
    p.add_argument("--params", default="winter", help="parameter set: winter, printed, decimal")
    p.add_argument("--L", type=float, default=0.45, help="half-step length, m")
    p.add_argument("--T", type=float, default=0.5, help="single-support duration, s")
    p.add_argument("--arm-amplitude", type=float, default=36.8, help="arm amplitude a, deg")
    p.add_argument(
        "--branch", default="knee-forward", choices=["knee-forward", "knee-backward", "symmetric"]
    )
    p.add_argument(
        "--mu", type=float, default=None, help="friction cone on the impulsive reactions"
    )
    p.add_argument("--approach", action="store_true", help="landing tip must approach the floor")
    p.add_argument("--starts", type=int, default=32, help="local solves of the W minimisation")
    p.add_argument("-o", "--output", default="gait.npz")
    p.set_defaults(func=_cmd_generate)
    cli_cyclic.add_generate(gsub)

    sw = sub.add_parser("sweep", help="sweep a generator over parameters")
    ssub = sw.add_subparsers(dest="generator", required=True)
    p = ssub.add_parser("ballistic", help="W versus arm amplitude (Aoustin Figs. 4-5)")
    p.add_argument("--params", default="winter", help="comma list of parameter sets")
    p.add_argument("--L", default="0.45", help="START:STOP:STEP or comma list, m")
    p.add_argument("--T", default="0.5", help="START:STOP:STEP or comma list, s")
    p.add_argument("--arm-amplitude", default="0:60:2", help="START:STOP:STEP or comma list, deg")
    p.add_argument("--mu", type=float, default=None)
    p.add_argument("--approach", action="store_true")
    p.add_argument("--starts", type=int, default=16)
    executor_arguments(p, default_output="curves.csv")
    p.set_defaults(func=_cmd_sweep)
    p = ssub.add_parser("arm-period", help="kaddar9 arm natural period versus shoulder spring k")
    p.add_argument("--k", default="0:10:1", help="START:STOP:STEP or comma list, N*m/rad")
    executor_arguments(p, default_output="arm_period.csv")
    p.set_defaults(func=_cmd_sweep_arm_period)
    cli_cyclic.add_sweep(ssub)

    p = sub.add_parser(
        "robustness",
        help="replay perturbed copies of a gait in one mujoco.batch run: survival versus push",
    )
    p.add_argument("gait", help="gait file (.npz)")
    p.add_argument("--steps", type=int, default=5)
    p.add_argument("--n", type=int, default=1, help="copies per push size (noise seeds 0..n-1)")
    p.add_argument("--push", default="0:60:20", help="push impulses, START:STOP:STEP or list, N*s")
    p.add_argument("--push-step", type=int, default=1)
    p.add_argument("--push-phase", type=float, default=0.5)
    p.add_argument("--mass-scale", type=float, default=1.0)
    p.add_argument("--inertia-scale", type=float, default=1.0)
    p.add_argument("--friction", type=float, default=None)
    p.add_argument("--torque-limit", type=float, default=None, help="N*m")
    p.add_argument("--qpos-noise", type=float, default=0.0, help="rad")
    p.add_argument("--qvel-noise", type=float, default=0.0, help="rad/s")
    p.add_argument(
        "--workers", type=int, default=None, help="threads of the batch (default: all cores)"
    )
    p.add_argument("-o", "--output", default="robustness.json")
    p.set_defaults(func=_cmd_robustness)

    p = sub.add_parser(
        "validate", help="replay a gait in MuJoCo and check it (exit 0 ok, 1 a check failed)"
    )
    p.add_argument("gait", help="gait file (.npz)")
    replay_arguments(p)
    p.add_argument(
        "--out",
        default="runs/validate",
        help="output folder for report.json, run.rrd and run.mp4",
    )
    g = p.add_mutually_exclusive_group()
    g.add_argument("--rrd", metavar="PATH", help="Rerun recording to write (default: OUT/run.rrd)")
    g.add_argument("--no-rrd", action="store_true", help="write no Rerun recording")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--video", metavar="PATH", help="video to write (default: OUT/run.mp4)")
    g.add_argument("--no-video", action="store_true", help="render no video")
    p.add_argument(
        "--slowmo",
        type=float,
        default=1.0,
        metavar="FACTOR",
        help="the video plays FACTOR times slower than real time (default 1)",
    )
    p.set_defaults(func=_cmd_validate)
