"""Command-line interface: ``gaitsim <command>``.

Argument parsing, tables and exit codes only; each command calls one library function (the
pipelines of `gaitsim.app.pipelines`, a generator, the sweep executor). Exit codes:

* 0: success, every check holds;
* 1: a check failed (a diverging simulation is a failed check, with its cause);
* 2: bad input (one line on stderr naming the field, expected versus got; no traceback);
* 3: internal error (one line naming the exception; the traceback only with ``--debug``);
* 130: interrupted (Ctrl-C).
"""

from __future__ import annotations

import argparse
import functools
import sys
from collections.abc import Sequence
from typing import Any

import gaitsim
from gaitsim import jsonio, limits, models
from gaitsim.errors import GaitsimError, ModelError, TrajectoryError

__all__ = ["EXIT_BAD_INPUT", "EXIT_FAILED", "EXIT_INTERNAL", "EXIT_OK", "main", "main_entry"]

EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT, EXIT_INTERNAL, EXIT_INTERRUPTED = 0, 1, 2, 3, 130


class _Parser(argparse.ArgumentParser):
    """An argument parser whose errors are one line (``gaitsim CMD: error: ...``), exit 2."""

    def error(self, message: str):  # noqa: D102 - argparse's hook
        self.exit(EXIT_BAD_INPUT, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def _parse_variant(items: Sequence[str]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise ModelError(f"--variant must be KEY=VALUE, got {item!r}")
        out[key] = value
    return out


def _variants(name: str) -> list[dict[str, Any]]:
    options = models.variant_options(name)
    if not options:
        return [{}]
    out = []
    for key, allowed in options.items():
        if allowed:
            out.extend({key: value} for value in allowed)
    if "k" in options:
        out.append({"arms": "active", "k": 4.8})
    return out


def _variant_label(variant: dict[str, Any]) -> str:
    return ",".join(f"{k}={v}" for k, v in variant.items()) or "-"


def _cmd_models(args: argparse.Namespace, out) -> int:
    if args.action == "show":
        return _cmd_models_show(args, out)
    header = (
        f"{'model':<10} {'variant':<22} {'mass kg':>8} {'height m':>9} {'DoF':>4}"
        f" {'actuators':>9} {'arm T_o s':>10}"
    )
    print(header, file=out)
    print("-" * len(header), file=out)
    for name in models.model_names():
        for variant in _variants(name):
            biped = models.load_model(name, **variant)
            s = models.summary(biped)
            period = f"{s['arm_period']:.3f}" if "arm_period" in s else "-"
            print(
                f"{name:<10} {_variant_label(variant):<22} {s['total_mass']:>8.2f}"
                f" {s['height']:>9.3f}"
                f" {biped.nv:>4d} {biped.nu:>9d} {period:>10}",
                file=out,
            )
    print(
        "\nVariant options: aoustin7 params_set=winter|printed|decimal;"
        " kaddar9 arms=active|bound|passive, k=N*m/rad",
        file=out,
    )
    print("Details: gaitsim models show NAME [--variant KEY=VALUE ...]", file=out)
    return 0


def _cmd_models_show(args: argparse.Namespace, out) -> int:
    if not args.name:
        raise ModelError(f"models show needs a model name; available: {models.model_names()}")
    variant = _parse_variant(args.variant)
    biped = models.load_model(args.name, **variant)
    print(
        f"{biped.name} ({_variant_label(dict(biped.variant))}): {models.paper_of(biped.name)}",
        file=out,
    )
    print(f"{'symbol':<12} {'value':>10} {'unit':<8} {'source':<12} meaning", file=out)
    for p in biped.parameters:
        print(f"{p.symbol:<12} {p.value:>10.6g} {p.unit:<8} {p.source:<12} {p.meaning}", file=out)
    s = models.summary(biped)
    print("\nderived from the compiled MjModel:", file=out)
    print(f"  total mass           {s['total_mass']:.4f} kg", file=out)
    print(f"  chain height         {s['height']:.4f} m", file=out)
    print(f"  standing COM height  {s['com_height_standing']:.4f} m", file=out)
    if "arm_period" in s:
        print(
            f"  arm pendulum T_o     {s['arm_period']:.4f} s (trunk fixed, small oscillations)",
            file=out,
        )
    print(f"  joints (qpos order)  {', '.join(biped.joint_names)}", file=out)
    print(f"  actuators            {', '.join(biped.actuator_names) or 'none'}", file=out)
    print(f"  contact sites        {', '.join(biped.all_contact_sites)}", file=out)
    print(f"  paper coordinates    {', '.join(biped.coordinates.names)}", file=out)
    return 0


def _cmd_demo(args: argparse.Namespace, out) -> int:
    from gaitsim.app import cli_commands

    return cli_commands.run_demo(out)


def _cmd_bench(args: argparse.Namespace, out) -> int:

    from gaitsim.app import bench, bench_replay

    if args.only is not None:
        only = bench_replay.parse_only(args.only)
        report = bench_replay.run(only, quick=args.quick)
    else:
        report = bench.run(quick=args.quick)
    if args.only is not None and not args.json:
        print("\n".join(f"{k}: {v}" for k, v in report.items()), file=out)
    elif args.json:
        print(jsonio.dumps(report), file=out)
    else:
        print(bench.format_table(report), file=out)
    return 0


def _parse_phase(item: str) -> Any:
    from gaitsim.trajectory import Phase

    parts = item.split(":")
    if len(parts) != 4 or not all(parts):
        raise TrajectoryError(f"--phase must be KIND:T0:T1:SITE[,SITE...], got {item!r}")
    kind, t0, t1, sites = parts
    try:
        start, end = float(t0), float(t1)
    except ValueError:
        raise TrajectoryError(f"--phase times must be numbers in s, got {item!r}") from None
    from gaitsim import limits

    limits.check("phase_time", start, field="--phase T0")
    limits.check("phase_time", end, field="--phase T1")
    return Phase(start, end, kind, tuple(s.strip() for s in sites.split(",")))


def _import_model(args: argparse.Namespace) -> tuple[str, dict[str, Any]]:
    """The model id and variant of ``import``: a bundled model, or ``--mjcf`` with ``--foot``."""
    from gaitsim import user_mjcf

    if args.mjcf is None:
        if args.foot:
            raise ModelError("--foot names the feet of a --mjcf model; give --mjcf PATH")
        return args.model, _parse_variant(args.variant)
    if args.variant:
        raise ModelError("--variant is for the bundled models; a --mjcf model has none")
    feet = user_mjcf.parse_feet(args.foot)
    biped = models.load_model(path=args.mjcf, feet=feet)  # the model's errors before the file's
    return biped.name, {k: v for k, v in biped.variant.items() if k != "sha256"}


def _cmd_import(args: argparse.Namespace, out) -> int:
    from gaitsim import hybrid, importers
    from gaitsim.app import outputs
    from gaitsim.trajectory import Cyclic

    model, variant = _import_model(args)
    phases = [_parse_phase(p) for p in args.phase] or None
    outputs.check_outputs({"-o/--output": args.output})
    traj = importers.import_file(
        args.file,
        model=model,
        variant=variant,
        units=args.units,
        stance=args.stance,
        phases=phases,
        events=[hybrid.parse_event(e) for e in args.event],
        cyclic=None if args.advance_x is None else Cyclic(advance_x=args.advance_x),
    )
    path = traj.save(args.output)
    record = traj.provenance.parameters
    print(
        f"wrote {path}: {traj.model}, {traj.n_samples} samples over {traj.duration:.6g} s;"
        f" qvel from {record['qvel']}, qacc from {record['qacc']}, ctrl {record['ctrl']}",
        file=out,
    )
    return 0


def _cmd_inspect(args: argparse.Namespace, out) -> int:
    from gaitsim.trajectory import SCHEMA, SCHEMA_VERSION, GaitTrajectory

    traj = GaitTrajectory.load(args.file, mjcf=args.mjcf)
    n, t = traj.n_samples, traj.t
    print(f"{args.file} ({SCHEMA} v{SCHEMA_VERSION})", file=out)
    print(f"  model       {traj.model} ({_variant_label(dict(traj.variant))})", file=out)
    print(
        f"  samples     {n} over t = [{t[0]:.6g}, {t[-1]:.6g}] s, duration {traj.duration:.6g} s",
        file=out,
    )
    print(f"  arrays      qpos/qvel/qacc ({n}, {traj.nq}), ctrl ({n}, {traj.nu})", file=out)
    forces = ", ".join(traj.contact_forces or {}) or "none"
    print(f"  forces      {forces}", file=out)
    print(f"  phases      {len(traj.phases)}", file=out)
    for i, p in enumerate(traj.phases):
        print(
            f"    {i:>2d}  {p.kind:<15} [{p.t0:.6g}, {p.t1:.6g}] s  {', '.join(p.contacts)}",
            file=out,
        )
    print(f"  events      {len(traj.events)}", file=out)
    for i, e in enumerate(traj.events):
        data = ", ".join(f"{k} {v.shape}" for k, v in e.data.items()) or "no data"
        sites = ", ".join(e.contacts) or "-"
        print(f"    {i:>2d}  {e.kind:<15} t = {e.t:.6g} s  {sites}  [{data}]", file=out)
    if traj.cyclic is None:
        print("  cyclic      none (a single step)", file=out)
    else:
        swap = "mirror left/right" if traj.cyclic.mirror else "no mirror"
        print(f"  cyclic      {swap}, advance_x {traj.cyclic.advance_x:.6g} m per step", file=out)
    prov = traj.provenance
    costs = ", ".join(f"{k}={v:.6g}" for k, v in prov.costs.items()) or "none"
    made = f"gaitsim {prov.gaitsim_version}" + (
        f", MuJoCo {prov.mujoco_version}" if prov.mujoco_version else ""
    )
    print(f"  generator   {prov.generator} ({made})", file=out)
    print(f"  parameters  {jsonio.dumps(prov.parameters, indent=None)}", file=out)
    print(f"  costs       {costs}", file=out)
    print(f"  solver      {jsonio.dumps(prov.solver, indent=None)}", file=out)
    return 0


@functools.lru_cache(maxsize=1)
def _add_import(sub: argparse._SubParsersAction) -> None:
    """Adds ``import`` to the ``gaitsim`` parser."""
    from gaitsim.app.cli_common import limit_text, number

    p = sub.add_parser("import", help="import a CSV or MATLAB .mat gait as a trajectory .npz")
    p.add_argument("file", help="a .csv or .mat file")
    g = p.add_mutually_exclusive_group(required=True)
    g.add_argument("--model", help="a bundled model id, e.g. aoustin7 (or --mjcf)")
    g.add_argument(
        "--mjcf",
        metavar="PATH",
        help="your own planar biped's MJCF file (read, never written; or --model)",
    )
    p.add_argument(
        "--foot",
        action="append",
        default=[],
        metavar="SIDE=NAME[,NAME...]",
        help="with --mjcf, both feet: left=... and right=..., each its sites (a point foot, or"
        " heel and toe points) or one sphere, capsule or box geom (its contact patch)",
    )
    _variant_option(p)
    p.add_argument(
        "--units",
        choices=["rad", "deg"],
        help="angle units (default: the file's declaration)",
    )
    p.add_argument(
        "--stance",
        choices=["left", "right"],
        help="stance leg of paper coordinates (default: the file's or the model's)",
    )
    p.add_argument(
        "--phase",
        action="append",
        default=[],
        metavar="KIND:T0:T1:SITE[,SITE]",
        help="phase of the schedule, repeatable (default: one single_support phase)",
    )
    p.add_argument(
        "--advance-x",
        type=number("advance_x"),
        metavar="M",
        help=f"chain steps: mirror and advance rootx by M, {limit_text('advance_x')}"
        " (default: a single step)",
    )
    p.add_argument(
        "-o", "--output", required=True, help="trajectory file to write (.npz, required)"
    )
    p.add_argument(
        "--event",
        action="append",
        default=[],
        metavar="KIND:T[:SITE,...]",
        help="a hybrid event gaitsim computes, repeatable: impulsive_reset (to the relabelled"
        " next-step start; sites LANDING,HIND), impact (passive, rigid; the sites held after it)"
        " or takeoff (the sites that leave)",
    )
    p.set_defaults(func=_cmd_import)


def _variant_option(p: argparse.ArgumentParser) -> None:
    """``--variant KEY=VALUE`` (repeatable): a model variant option."""
    p.add_argument(
        "--variant", action="append", default=[], metavar="KEY=VALUE",
        help="variant option, repeatable",
    )  # fmt: skip


def _build_parser() -> argparse.ArgumentParser:
    """The ``gaitsim`` parser, built once per process (argparse parsers are reusable)."""
    parser = _Parser(
        prog="gaitsim",
        description="Does this optimised gait survive real physics? Exit codes: 0 every check"
        " holds, 1 a check failed, 2 bad input, 3 internal error.",
    )
    parser.add_argument("--version", action="version", version=f"gaitsim {gaitsim.__version__}")
    parser.add_argument(
        "--debug", action="store_true", help="print the full traceback of an internal error"
    )
    parser.add_argument(
        "--time-limit",
        type=float,
        default=limits.TIME_LIMIT_S,
        metavar="S",
        help="wall-time limit of the command, or of each point of a sweep; past it the command"
        " exits 2 and a sweep point is recorded as failed; 0: none (default: %(default)s)",
    )
    parser.add_argument(
        "--quiet",
        "-q",
        action="store_true",
        help="no progress display and no informational lines; the verdict line and errors stay",
    )
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    p = sub.add_parser("models", help="list the biped models and their variants")
    p.add_argument(
        "action",
        nargs="?",
        choices=["list", "show"],
        default="list",
        help="list every model, or show one (default: %(default)s)",
    )
    p.add_argument("name", nargs="?", help="model id for 'show', e.g. aoustin7")
    _variant_option(p)
    p.set_defaults(func=_cmd_models)
    p = sub.add_parser(
        "demo",
        help="run the embedded default job (generate, replay 10 steps, check)",
        description="Generates the optimal ballistic gait of aoustin7 (winter set, L = 0.45 m,"
        " T = 0.5 s, arm amplitude 36.8 deg, impulsive reactions within the floor's friction),"
        " replays 10 steps in MuJoCo and checks them; writes runs/demo/ (gait.npz, report.json,"
        " run.rrd, run.mp4, manifest.json). Takes no options. Exit 0 when every check holds,"
        " 1 when one fails.",
    )
    p.set_defaults(func=_cmd_demo)
    p = sub.add_parser("bench", help="benchmarks as ratios measured in one run")
    p.add_argument(
        "--json", action="store_true", help="print the report as JSON (default: a table)"
    )
    p.add_argument(
        "--quick", action="store_true", help="fewer repeats and a smaller sweep (default: off)"
    )
    p.add_argument(
        "--only",
        metavar="SECTIONS",
        help="only these comma-separated sections (replay, batch, wbc, validate): a flat report"
        " with replay_ratio, batch_ratio, wbc_soft_ratio, wbc_ratio, validate_seconds,"
        " validate_cli_seconds and render_fps",
    )
    p.set_defaults(func=_cmd_bench)
    from gaitsim.app import cli_roussel
    from gaitsim.app.cli_commands import add_commands

    add_commands(sub)
    cli_roussel.add_commands(sub)
    _add_import(sub)
    p = sub.add_parser("inspect", help="summarise a trajectory .npz file")
    p.add_argument("file", help="a trajectory .npz file")
    from gaitsim.app.cli_common import mjcf_argument

    mjcf_argument(p)
    p.set_defaults(func=_cmd_inspect)
    return parser


def main(argv: Sequence[str] | None = None, *, out=None) -> int:
    """Runs the CLI and returns its exit code (0 ok, 1 a check failed, 2 bad input, 3 internal).

    Argument errors return 2 (argparse's one-line message on stderr), ``--help`` and
    ``--version`` return 0: `main` never raises `SystemExit`, so it runs in-process.
    """
    from gaitsim.app import progress

    out = out or sys.stdout
    parser = _build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # argparse: an error (2), --help or --version (0)
        return exc.code if isinstance(exc.code, int) else EXIT_BAD_INPUT
    progress.set_quiet(args.quiet)
    stream = progress.Quiet(out) if args.quiet else out
    limit = args.time_limit
    if not (limit >= 0 and limit < float("inf")):
        print(
            f"gaitsim: error: --time-limit must be a finite value >= 0 s, got {limit}",
            file=sys.stderr,
        )
        return EXIT_BAD_INPUT
    try:
        if args.command == "sweep":  # each point has the limit (gaitsim.app.sweep)
            return args.func(args, stream)
        with limits.time_limit(limit, f"gaitsim {args.command}"):
            return args.func(args, stream)
    except GaitsimError as exc:
        print(f"gaitsim: error: {_one_line(exc)}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("gaitsim: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except Exception as exc:
        if args.debug:
            raise
        print(
            f"gaitsim: internal error: {type(exc).__name__}: {_one_line(exc)}"
            " (run with --debug for the traceback)",
            file=sys.stderr,
        )
        return EXIT_INTERNAL
    finally:
        progress.set_quiet(False)


def _one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    return text[:500] if text else type(exc).__name__


def main_entry() -> None:
    """Console-script entry point: ``gaitsim``.

    After Ctrl-C (exit 130) the process ends at once (`os._exit` once the streams are flushed):
    no worker thread of a library (a Dask in-process cluster) can keep it alive.
    """
    import os

    try:
        code = main()
    except KeyboardInterrupt:  # a second Ctrl-C while the first one is handled
        print("gaitsim: interrupted", file=sys.stderr)
        code = EXIT_INTERRUPTED
    if code == EXIT_INTERRUPTED:
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)
    sys.exit(code)


if __name__ == "__main__":  # pragma: no cover
    main_entry()
