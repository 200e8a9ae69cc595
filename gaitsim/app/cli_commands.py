"""Subcommands of ``gaitsim`` that generate, sweep and validate gaits (argument parsing only).

The CLI is the one place that knows both layers: ``validate`` and ``demo`` import `replay`
lazily inside the command.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from gaitsim.app import cli_cyclic, cli_top_speed, outputs, pipelines, plans, progress
from gaitsim.app.cli_common import (
    default_of,
    executor_arguments,
    limit_text,
    limited_option,
    mjcf_argument,
    number,
    span,
    sweep_options,
)
from gaitsim.errors import ModelError, TrajectoryError
from gaitsim.limits import MAX_COPIES, MAX_SWEEP_POINTS

__all__ = ["add_commands", "run_demo"]


# --- generate -----------------------------------------------------------------------------------
def _cmd_generate(args: argparse.Namespace, out) -> int:
    from gaitsim.gaits import aoustin

    if args.model != "aoustin7":
        raise ModelError(
            f"generate ballistic needs --model aoustin7 (point feet), got {args.model!r}"
        )
    outputs.check_outputs({"-o/--output": args.output})
    progress.say(out, "generating the ballistic step (BVP, then the W minimisation)")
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
    Path(args.output).parent.mkdir(parents=True, exist_ok=True)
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
    progress.verdict(out, f"wrote {path}")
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
    Ls, Ts, amps = args.L, args.T, args.arm_amplitude
    _check_size(len(sets) * len(Ls) * len(Ts) * len(amps))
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
    progress.verdict(out, f"wrote {args.output} (points in {args.output}.points/)")
    return 0


def _check_size(points: int) -> None:
    if points > MAX_SWEEP_POINTS:
        raise ModelError(
            f"a sweep must hold at most {MAX_SWEEP_POINTS} points, got {points}"
            " (the product of its ranges)"
        )


def _cmd_sweep_arm_period(args: argparse.Namespace, out) -> int:
    from gaitsim.app import sweep

    ks = args.k
    rows = sweep.run_sweep("arm_period", [[{"k": k}] for k in ks], **sweep_options(args))
    print(f"{'k N*m/rad':>10} {'T_o sim s':>10} {'T_o eq.22 s':>12}", file=out)
    for r in rows:
        if r["status"] == "ok":
            print(f"{r['k']:>10.3f} {r['period']:>10.4f} {r['formula']:>12.4f}", file=out)
        else:
            print(f"{r['k']:>10.3f} failed: {r['error']}", file=out)
    progress.verdict(out, f"wrote {args.output}")
    return 0


# --- validate -----------------------------------------------------------------------------------
def _print_run(run, steps: int, out, *, slowmo: float = 1.0, trajectory=None) -> int:
    """Prints the check table and the verdict of a `pipelines.ValidationRun`; its exit code."""
    result, report = run.result, run.report
    print(pipelines.check_table(result), file=out)
    note = pipelines.reset_note(result, trajectory)
    if note:
        print(note, file=out)
    if result.t.size:
        tracking = f"tracking RMS {np.degrees(report['tracking']['rms_rad']):.3f} deg"
    else:
        tracking = "no sample recorded (no tracking error)"
    progress.verdict(
        out,
        f"\n{result.steps_completed}/{steps} steps, {tracking}, "
        f"{'PASSED' if result.passed else 'FAILED'}",
    )
    if not result.passed:
        progress.verdict(
            out,
            "failed: "
            + ", ".join(dict.fromkeys(report["failed"]))
            + (f"; {result.failure}" if result.failure else ""),
        )
    progress.verdict(out, report["verdict"]["line"])
    if run.push_margin is not None and run.push_margin.copies:
        pm = run.push_margin
        print(
            f"push margin: {pm.copies} pushed replays in {pm.rounds} batches,"
            f" {run.seconds['push_margin']:.1f} s",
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

    return replay.ReplayOptions(
        steps=args.steps,
        reset=args.reset,
        pulse_width=args.pulse_width,
        friction=args.friction,
        clock=args.clock,
        controller=args.controller,
        reanchor=args.reanchor,
        timestep=args.timestep,
        contact_timeconst=args.contact_timeconst,
        seat=args.seat,
    )


def _cmd_validate(args: argparse.Namespace, out) -> int:
    from gaitsim.trajectory import GaitTrajectory

    options = _replay_options(args)
    rrd = None if args.no_rrd else (Path(args.rrd).absolute() if args.rrd else "run.rrd")
    video = None if args.no_video else (Path(args.video).absolute() if args.video else "run.mp4")
    pipelines.check_validate_outputs(args.out, rrd=rrd, video=video)
    trajectory = GaitTrajectory.load(args.gait, mjcf=args.mjcf)
    run = pipelines.validate(
        trajectory,
        args.out,
        options=options,
        rrd=rrd,
        video=video,
        slowmo=args.slowmo,
        log=out,
        push_margin=args.push_margin,
    )
    if args.json:
        from gaitsim import jsonio

        progress.verdict(out, jsonio.dumps(run.report))
        return run.exit_code
    return _print_run(run, args.steps, out, slowmo=args.slowmo, trajectory=trajectory)


def run_demo(out) -> int:
    """``gaitsim demo``: `pipelines.demo` into ``runs/demo``, printed."""
    from gaitsim.trajectory import GaitTrajectory

    run = pipelines.demo("runs/demo", log=out)
    gait = GaitTrajectory.load(run.report_path.parent / "gait.npz")
    code = _print_run(run, pipelines.DEMO["steps"], out, trajectory=gait)
    print(f"\ninspect the run:  rerun {run.rrd}    (or .venv/bin/rerun {run.rrd})", file=out)
    print(f"watch it:         {run.video}", file=out)
    return code


def _cmd_robustness(args: argparse.Namespace, out) -> int:
    from gaitsim.trajectory import GaitTrajectory
    from replay import robustness

    pushes = args.push
    if args.n * len(pushes) > MAX_COPIES:
        raise TrajectoryError(
            f"--n x the --push sizes must be at most {MAX_COPIES} copies,"
            f" got {args.n} x {len(pushes)}"
        )
    if any(pushes) and not 0 <= args.push_step < args.steps:
        raise TrajectoryError(
            f"--push-step must be a step of the run, 0 .. {args.steps - 1} (--steps"
            f" {args.steps}), got {args.push_step}: a push outside the run is never applied"
        )
    json_path = Path(args.output)
    outputs.check_outputs(
        {"-o/--output": json_path, "-o/--output (plot)": robustness.plot_path(json_path)}
    )
    trajectory = GaitTrajectory.load(args.gait, mjcf=args.mjcf)
    with progress.working(f"replaying {args.n * len(pushes)} perturbed copies (mujoco.batch)"):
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
    progress.verdict(
        out,
        f"largest push survived by every copy: {report['largest_push_survived']} N*s "
        f"({report['copies']} copies in one mujoco.batch run, {report['wall_time']:.1f} s,"
        f" {report['sim_steps_per_s']:.0f} sim steps/s)",
    )
    json_path, png = robustness.write_report(report, json_path)
    print(f"wrote {json_path} and {png}", file=out)
    return 0


def replay_arguments(p: argparse.ArgumentParser) -> None:
    """Adds the `replay.ReplayOptions` options, their defaults taken from that dataclass."""
    from replay import ReplayOptions
    from replay.sim import CONTROLLERS, REANCHOR

    def d(name: str):
        return default_of(ReplayOptions, name)

    limited_option(p, "--steps", "steps", d("steps"), "chained steps to replay")
    p.add_argument(
        "--reset",
        default=d("reset"),
        choices=["ideal", "pulse"],
        help="impulsive reset: ideal (Dirac, written into qvel) or pulse (torque pulses through"
        " MuJoCo's contacts) (default: %(default)s)",
    )
    p.add_argument(
        "--pulse-width",
        type=number("pulse_width"),
        default=d("pulse_width"),
        metavar="S",
        help=f"width of each torque pulse of --reset pulse, {limit_text('pulse_width')}"
        " (default: %(default)s)",
    )
    p.add_argument(
        "--friction",
        type=number("friction"),
        default=d("friction"),
        metavar="MU",
        help=f"floor friction override, {limit_text('friction')} (default: the model's)",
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
        help="auto: the controller that holds the most committed gaits of the model's kind"
        " (wbc-soft on flat feet, computed-torque on point feet); computed torque at the"
        " simulated state; the reference torques plus PD; or a whole-body controller"
        " (default: %(default)s)",
    )
    p.add_argument(
        "--timestep",
        type=number("timestep"),
        default=d("timestep"),
        metavar="S",
        help=f"the simulation's physics step, {limit_text('timestep')} (default: the model's)",
    )
    p.add_argument(
        "--contact-timeconst",
        type=number("contact_timeconst"),
        default=d("contact_timeconst"),
        metavar="S",
        help="time constant of the feet-floor contacts (MuJoCo's solref[0]),"
        f" {limit_text('contact_timeconst')}, at least 2 timesteps; stiffer = smaller: a"
        " verdict that changes with it is the soft contact's (default: the model's)",
    )
    p.add_argument(
        "--reanchor",
        choices=list(REANCHOR),
        default=d("reanchor"),
        help="whole-body controllers: track the hip over the actual foothold from each step's"
        " start and again after its toe impact (support, the default), from the step's start"
        " only (step), or over the reference's footholds (off), for comparison",
    )
    p.add_argument(
        "--seat",
        action="store_true",
        help="start with the held feet's contact geoms on the floor, not in it (a pitched"
        " foot's sphere lies below its site): for stiff --contact-timeconst (default: the"
        " reference's own state)",
    )
    p.add_argument(
        "--no-reanchor",
        dest="reanchor",
        action="store_const",
        const="off",
        help="the same as --reanchor off",
    )


def _generate_parser(gsub: argparse._SubParsersAction) -> None:
    p = gsub.add_parser(
        "ballistic", help="Aoustin & Formal'skii ballistic step with impulsive double support"
    )
    p.add_argument("--model", default="aoustin7", help="model id (default: %(default)s)")
    p.add_argument(
        "--params",
        default="winter",
        choices=["winter", "printed", "decimal"],
        help="parameter set of aoustin7 (default: %(default)s)",
    )
    limited_option(p, "--L", "L", 0.45, "half-step length")
    limited_option(p, "--T", "T", 0.5, "single-support duration")
    limited_option(p, "--arm-amplitude", "arm_amplitude_deg", 36.8, "arm amplitude a")
    p.add_argument(
        "--branch",
        default="knee-forward",
        choices=["knee-forward", "knee-backward", "symmetric"],
        help="ballistic solution branch (default: %(default)s)",
    )
    p.add_argument(
        "--mu",
        type=number("mu"),
        default=None,
        help=f"friction cone on the impulsive reactions, {limit_text('mu')}"
        " (default: none, as the paper)",
    )
    p.add_argument(
        "--approach", action="store_true", help="the landing tip must approach the floor"
    )
    limited_option(p, "--starts", "starts", 32, "local solves of the W minimisation")
    p.add_argument("-o", "--output", default="gait.npz", help="gait file (default: %(default)s)")
    p.set_defaults(func=_cmd_generate)


def _sweep_parsers(ssub: argparse._SubParsersAction) -> None:
    p = ssub.add_parser("ballistic", help="W versus arm amplitude (Aoustin Figs. 4-5)")
    p.add_argument(
        "--params", default="winter", help="comma list of parameter sets (default: %(default)s)"
    )
    rng = "START:STOP:STEP or comma list"
    p.add_argument(
        "--L",
        type=span("L"),
        default="0.45",
        help=f"{rng} of half-step lengths, each {limit_text('L')} (default: %(default)s)",
    )
    p.add_argument(
        "--T",
        type=span("T"),
        default="0.5",
        help=f"{rng} of single-support durations, each {limit_text('T')} (default: %(default)s)",
    )
    p.add_argument(
        "--arm-amplitude",
        type=span("arm_amplitude_deg"),
        default="0:60:2",
        help=f"{rng} of arm amplitudes, each {limit_text('arm_amplitude_deg')}"
        " (default: %(default)s)",
    )
    p.add_argument(
        "--mu",
        type=number("mu"),
        default=None,
        help=f"friction cone on the impulsive reactions, {limit_text('mu')} (default: none)",
    )
    p.add_argument("--approach", action="store_true", help="the landing tip approaches the floor")
    limited_option(p, "--starts", "starts", 16, "local solves per point")
    executor_arguments(p, default_output="curves.csv")
    p.set_defaults(func=_cmd_sweep)
    p = ssub.add_parser("arm-period", help="kaddar9 arm natural period versus shoulder spring k")
    p.add_argument(
        "--k",
        type=span("arm_k"),
        default="0:10:1",
        help=f"{rng} of shoulder springs, each {limit_text('arm_k')} (default: %(default)s)",
    )
    executor_arguments(p, default_output="arm_period.csv")
    p.set_defaults(func=_cmd_sweep_arm_period)


def _robustness_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "robustness",
        help="replay perturbed copies of a gait in one mujoco.batch run: survival versus push",
    )
    p.add_argument("gait", help="gait file (.npz)")
    mjcf_argument(p)
    limited_option(p, "--steps", "steps", 5, "steps each copy must complete to survive")
    limited_option(p, "--n", "copies", 1, "copies per push size (noise seeds 0..n-1)")
    p.add_argument(
        "--push",
        type=span("push"),
        default="0:60:20",
        help=f"push impulses, START:STOP:STEP or comma list, each {limit_text('push')}"
        " (default: %(default)s)",
    )
    p.add_argument(
        "--push-step",
        type=int,
        default=1,
        help="step of the push, 0 .. STEPS-1 (0: the first step; default: %(default)s)",
    )
    limited_option(
        p, "--push-phase", "push_phase", 0.5, "fraction of that step at which the push acts"
    )
    limited_option(p, "--mass-scale", "mass_scale", 1.0, "factor on the simulated link masses")
    limited_option(
        p, "--inertia-scale", "inertia_scale", 1.0, "factor on the simulated link inertias"
    )
    p.add_argument(
        "--friction",
        type=number("friction"),
        default=None,
        help=f"floor friction override, {limit_text('friction')} (default: the model's)",
    )
    p.add_argument(
        "--torque-limit",
        type=number("torque_limit"),
        default=None,
        help=f"actuator torque limit, {limit_text('torque_limit')} (default: the model's)",
    )
    limited_option(p, "--qpos-noise", "qpos_noise", 0.0, "initial joint-angle noise (std)")
    limited_option(p, "--qvel-noise", "qvel_noise", 0.0, "initial joint-rate noise (std)")
    p.add_argument(
        "--workers",
        type=number("workers", kind=int),
        default=None,
        help=f"threads of the batch, {limit_text('workers')} (default: all cores)",
    )
    p.add_argument(
        "-o",
        "--output",
        default="robustness.json",
        help="JSON report; the plot goes beside it as .png (default: %(default)s)",
    )
    p.set_defaults(func=_cmd_robustness)


def _validate_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "validate", help="replay a gait in MuJoCo and check it (exit 0 ok, 1 a check failed)"
    )
    p.add_argument("gait", help="gait file (.npz)")
    mjcf_argument(p)
    replay_arguments(p)
    p.add_argument(
        "--out",
        default="runs/validate",
        help="output folder for report.json, run.rrd and run.mp4 (default: %(default)s)",
    )
    g = p.add_mutually_exclusive_group()
    g.add_argument("--rrd", metavar="PATH", help="Rerun recording to write (default: OUT/run.rrd)")
    g.add_argument("--no-rrd", action="store_true", help="write no Rerun recording")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--video", metavar="PATH", help="video to write (default: OUT/run.mp4)")
    g.add_argument("--no-video", action="store_true", help="render no video")
    p.add_argument(
        "--slowmo",
        type=number("slowmo"),
        default=1.0,
        metavar="FACTOR",
        help=f"the video plays FACTOR times slower than real time, {limit_text('slowmo')}"
        " (default: %(default)s)",
    )
    p.add_argument(
        "--json",
        action="store_true",
        help="print the report JSON to stdout instead of the check table",
    )
    p.add_argument(
        "--push-margin",
        action="store_true",
        help="also measure the largest horizontal trunk push (N*s, forward and backward, at mid"
        " single support of step 1) the gait survives, by batched pushed replays"
        " (verdict.push_margin_Ns of report.json; --reset ideal only)",
    )
    p.set_defaults(func=_cmd_validate)


def add_commands(sub: argparse._SubParsersAction) -> None:
    """Adds ``generate``, ``sweep``, ``robustness`` and ``validate`` to the ``gaitsim`` parser."""
    gen = sub.add_parser("generate", help="generate an optimal gait")
    gsub = gen.add_subparsers(dest="generator", required=True)
    _generate_parser(gsub)
    cli_cyclic.add_generate(gsub)
    sw = sub.add_parser("sweep", help="sweep a generator over parameters")
    ssub = sw.add_subparsers(dest="generator", required=True)
    _sweep_parsers(ssub)
    cli_cyclic.add_sweep(ssub)
    cli_top_speed.add_sweep(ssub)
    _robustness_parser(sub)
    _validate_parser(sub)
