"""Subcommands of ``gaitsim`` that generate, sweep and validate gaits (argument parsing only).

The CLI is the one place that knows both layers: ``validate`` and ``demo`` import `replay`
lazily inside the command.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import numpy as np

from gaitsim.atomic import atomic_path
from gaitsim.errors import GaitsimError, ModelError, TrajectoryError

__all__ = ["add_commands", "parse_range", "write_json_atomic"]


def parse_range(text: str, *, name: str) -> list[float]:
    """Parses ``"0:60:2"`` (inclusive start:stop:step) or ``"0.45,0.5"`` into floats."""
    try:
        if ":" in text:
            parts = [float(p) for p in text.split(":")]
            if len(parts) != 3 or parts[2] <= 0 or parts[1] < parts[0]:
                raise ValueError
            start, stop, step = parts
            count = int(np.floor((stop - start) / step + 1e-9)) + 1
            return [round(start + i * step, 12) for i in range(count)]
        values = [float(p) for p in text.split(",") if p.strip()]
        if not values:
            raise ValueError
        return values
    except ValueError:
        raise ModelError(
            f"{name} must be START:STOP:STEP (STOP >= START, STEP > 0) or a comma list,"
            f" got {text!r}"
        ) from None


def write_json_atomic(path: Path, data: Any) -> Path:
    """Writes JSON through a temporary file in the same folder, then renames it into place."""
    with atomic_path(path) as tmp:
        tmp.write_text(json.dumps(data, indent=2, sort_keys=True) + "\n")
    return Path(path)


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
def _sweep_options(args: argparse.Namespace) -> dict[str, Any]:
    if args.workers is not None and args.workers < 1:
        raise ModelError(f"--workers must be >= 1, got {args.workers}")
    return {
        "out": args.output,
        "executor": args.executor,
        "workers": args.workers,
        "address": args.address,
        "resume": args.resume,
    }


def _cmd_sweep(args: argparse.Namespace, out) -> int:
    from gaitsim import params, sweep
    from gaitsim.gaits import arm_swing

    sets = [s.strip() for s in args.params.split(",") if s.strip()]
    for s in sets:
        if s not in params.AOUSTIN7_SETS:
            raise ModelError(
                f"unknown params_set {s!r} for 'aoustin7'; available: {list(params.AOUSTIN7_SETS)}"
            )
    Ls = parse_range(args.L, name="--L")
    Ts = parse_range(args.T, name="--T")
    amps = parse_range(args.arm_amplitude, name="--arm-amplitude")
    options = _sweep_options(args)
    plan = arm_swing.chains(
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
    from gaitsim import sweep

    ks = parse_range(args.k, name="--k")
    if min(ks) < 0:
        raise ModelError(f"--k must be >= 0 N*m/rad, got {min(ks)}")
    rows = sweep.run_sweep("arm_period", [[{"k": k}] for k in ks], **_sweep_options(args))
    print(f"{'k N*m/rad':>10} {'T_o sim s':>10} {'T_o eq.22 s':>12}", file=out)
    for r in rows:
        if r["status"] == "ok":
            print(f"{r['k']:>10.3f} {r['period']:>10.4f} {r['formula']:>12.4f}", file=out)
        else:
            print(f"{r['k']:>10.3f} failed: {r['error']}", file=out)
    print(f"wrote {args.output}", file=out)
    return 0


# --- validate -----------------------------------------------------------------------------------
def _check_table(result, out) -> None:
    print(
        f"{'source':<10} {'check':<22} {'step':>4} {'ok':<4} {'worst':>12} {'margin':>12}"
        f" {'tol':>8} {'at s':>7}  detail",
        file=out,
    )
    for c in result.checks:
        at = f"{c.time:.3f}" if c.time is not None else "-"
        step = "-" if c.step is None else str(c.step)
        print(
            f"{c.source:<10} {c.name:<22} {step:>4} {'yes' if c.passed else 'NO':<4}"
            f" {c.worst:>12.5g} {c.margin:>12.5g} {c.tolerance:>8.2g} {at:>7}  {c.detail}",
            file=out,
        )


def _validate(trajectory, args: argparse.Namespace, out, out_dir: Path) -> int:
    import replay

    result = replay.replay(
        trajectory,
        steps=args.steps,
        reset=args.reset,
        pulse_width=args.pulse_width,
        friction=args.friction,
        clock=args.clock,
        controller=getattr(args, "controller", "computed-torque"),
    )
    _check_table(result, out)
    report = result.report()
    report["wall_time"] = None  # kept out so identical inputs give identical files
    path = write_json_atomic(out_dir / "report.json", report)
    rms = np.degrees(report["tracking"]["rms_rad"])
    print(
        f"\n{result.steps_completed}/{args.steps} steps, tracking RMS {rms:.3f} deg, "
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
    print(f"wrote {path}", file=out)
    _write_artefacts(result, trajectory, args, out, out_dir)
    return 0 if result.passed else 1


def _artefact_paths(args: argparse.Namespace, out_dir: Path) -> tuple[Path | None, Path | None]:
    """Returns the recording and video paths of a run (None when opted out)."""
    rrd = None if args.no_rrd else Path(args.rrd) if args.rrd else out_dir / "run.rrd"
    video = None if args.no_video else Path(args.video) if args.video else out_dir / "run.mp4"
    return rrd, video


def _write_artefacts(result, trajectory, args: argparse.Namespace, out, out_dir: Path) -> None:
    """Writes the Rerun recording and the video of a replay (each atomically)."""
    import time

    from mujoco import FatalError

    from replay import rerun_log, video

    rrd, mp4 = _artefact_paths(args, out_dir)
    if rrd is not None:
        t0 = time.perf_counter()
        rerun_log.write_rrd(result, rrd, reference=trajectory)
        print(
            f"wrote {rrd} in {time.perf_counter() - t0:.2f} s (open it with: rerun {rrd})",
            file=out,
        )
    if mp4 is not None and result.t.size == 0:
        print(f"no video: the replay recorded no sample ({result.failure})", file=out)
    elif mp4 is not None:
        t0 = time.perf_counter()
        try:
            video.render_video(result, mp4, slowmo=args.slowmo)
        except (FatalError, ImportError, OSError, RuntimeError) as exc:  # no OpenGL, no ffmpeg
            where = f"; {rrd} is written" if rrd is not None else ""
            raise GaitsimError(
                f"video {mp4} not written: {exc}".replace("\n", " ")
                + f"{where}; try MUJOCO_GL=egl or --no-video"
            ) from exc
        frames = len(video.frame_samples(result, slowmo=args.slowmo))
        print(
            f"wrote {mp4}: {frames} frames at 30 fps"
            + (f", slowmo {args.slowmo:g}" if args.slowmo != 1 else "")
            + f", rendered in {time.perf_counter() - t0:.1f} s",
            file=out,
        )


def _cmd_validate(args: argparse.Namespace, out) -> int:
    from gaitsim.trajectory import GaitTrajectory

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
    trajectory = GaitTrajectory.load(args.gait)
    return _validate(trajectory, args, out, Path(args.out))


def run_demo(out) -> int:
    """``gaitsim demo``: the optimal ballistic gait of aoustin7 at the model's friction, replayed.

    Writes ``runs/demo/{gait.npz, report.json, run.rrd, run.mp4}``.
    """
    from gaitsim import dynamics, models
    from gaitsim.gaits import aoustin

    mu = dynamics.floor_friction(models.load_model("aoustin7"))
    print(
        f"gaitsim demo: the ballistic gait of aoustin7 (winter set) at L = 0.45 m, T = 0.5 s, "
        f"a = 36.8 deg, impulsive reactions within the floor's mu = {mu:g}",
        file=out,
    )
    gait = aoustin.generate_ballistic(
        L=0.45, T=0.5, arm_amplitude=float(np.radians(36.8)), mu=mu, starts=16
    )
    out_dir = Path("runs/demo")
    out_dir.mkdir(parents=True, exist_ok=True)
    gait.trajectory.save(out_dir / "gait.npz")
    print(
        f"generated in {gait.report['wall_time']:.1f} s: W = {gait.double_support.W:.3f} J,"
        f" BVP residual {gait.single_support.residual:.1e} rad; replaying 10 steps in MuJoCo",
        file=out,
    )
    args = argparse.Namespace(
        steps=10,
        reset="ideal",
        pulse_width=0.002,
        friction=None,
        clock="auto",
        rrd=None,
        video=None,
        no_rrd=False,
        no_video=False,
        slowmo=1.0,
    )
    code = _validate(gait.trajectory, args, out, out_dir)
    rrd, mp4 = _artefact_paths(args, out_dir)
    print(f"\ninspect the run:  rerun {rrd}    (or .venv/bin/rerun {rrd})", file=out)
    print(f"watch it:         {mp4}", file=out)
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


def _executor_arguments(p: argparse.ArgumentParser, *, default_output: str) -> None:
    p.add_argument("--executor", default="local", choices=["serial", "local", "dask"])
    p.add_argument("--workers", type=int, default=None, help="local processes (default: all cores)")
    p.add_argument(
        "--address",
        default="inprocess",
        help="dask: scheduler address, 'inprocess', or slurm:CONFIG.json",
    )
    p.add_argument("--resume", action="store_true", help="reuse the points a previous run stored")
    p.add_argument("-o", "--output", default=default_output)


def add_commands(sub: argparse._SubParsersAction) -> None:
    """Adds ``generate``, ``sweep`` and ``validate`` to the ``gaitsim`` parser."""
    from gaitsim import cli_cyclic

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
    _executor_arguments(p, default_output="curves.csv")
    p.set_defaults(func=_cmd_sweep)
    p = ssub.add_parser("arm-period", help="kaddar9 arm natural period versus shoulder spring k")
    p.add_argument("--k", default="0:10:1", help="START:STOP:STEP or comma list, N*m/rad")
    _executor_arguments(p, default_output="arm_period.csv")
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
    p.add_argument("--steps", type=int, default=10)
    p.add_argument("--reset", default="ideal", choices=["ideal", "pulse"])
    p.add_argument("--pulse-width", type=float, default=0.002, help="s")
    p.add_argument("--friction", type=float, default=None, help="floor friction override (mu)")
    p.add_argument("--clock", default="auto", choices=["auto", "time", "phase"])
    p.add_argument(
        "--controller",
        default="computed-torque",
        choices=["computed-torque", "feedforward"],
        help="computed torque at the simulated state, or the reference torques plus PD",
    )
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
