"""Command-line interface: ``gaitsim <command>``.

Argument parsing, tables and exit codes only; the physics lives in the library. Exit codes:
0 success, 1 a check failed, 2 bad input (one line on stderr, no traceback).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from typing import Any

from gaitsim import models
from gaitsim.errors import GaitsimError, ModelError

__all__ = ["main", "main_entry"]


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
    from gaitsim import demo

    return demo.run(out=out)


def _build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="gaitsim", description="Does this optimised gait survive real physics?"
    )
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("models", help="list the biped models and their variants")
    p.add_argument("action", nargs="?", choices=["list", "show"], default="list")
    p.add_argument("name", nargs="?", help="model id for 'show'")
    p.add_argument(
        "--variant",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="variant option, repeatable",
    )
    p.set_defaults(func=_cmd_models)
    p = sub.add_parser("demo", help="run the embedded default job")
    p.set_defaults(func=_cmd_demo)
    return parser


def main(argv: Sequence[str] | None = None, *, out=None) -> int:
    """Runs the CLI and returns its exit code (0 ok, 1 a check failed, 2 bad input)."""
    out = out or sys.stdout
    parser = _build_parser()
    args = parser.parse_args(argv)
    try:
        return args.func(args, out)
    except GaitsimError as exc:
        print(f"gaitsim: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())


def main_entry() -> None:
    """Console-script entry point: ``gaitsim``."""
    sys.exit(main())
