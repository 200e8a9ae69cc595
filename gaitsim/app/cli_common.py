"""Argument helpers shared by the CLI modules: ranges, executor options, option defaults."""

from __future__ import annotations

import argparse
import dataclasses
from collections.abc import Callable
from typing import Any

from gaitsim import limits

__all__ = [
    "d_max_option",
    "gait_margin_options",
    "default_of",
    "executor_arguments",
    "limit_text",
    "limited_option",
    "mjcf_argument",
    "number",
    "parse_range",
    "span",
    "sweep_options",
]


def default_of(cls: type, name: str) -> Any:
    """The default of field ``name`` of dataclass ``cls``: CLI defaults come from one place."""
    for f in dataclasses.fields(cls):
        if f.name == name:
            if f.default is not dataclasses.MISSING:
                return f.default
            if f.default_factory is not dataclasses.MISSING:
                return f.default_factory()
    raise KeyError(f"{cls.__name__} has no default for {name!r}")


def parse_range(text: str, *, name: str, limit: str | None = None) -> list[float]:
    """Parses ``"0:60:2"`` (inclusive start:stop:step) or ``"0.45,0.5"`` (`gaitsim.limits`)."""
    return limits.parse_range(text, field=name, name=limit)


def number(limit: str, *, kind: type = float) -> Callable[[str], Any]:
    """An argparse ``type`` that parses a number and checks it against ``LIMITS[limit]``.

    A refused value is an argparse error: one line naming the option, exit 2, before any work.
    """

    def parse(text: str) -> Any:
        try:
            value = kind(text)
        except ValueError:
            what = "an integer" if kind is int else "a number"
            raise argparse.ArgumentTypeError(f"expected {what}, got {text!r}") from None
        try:
            return limits.check(limit, value, field="value")
        except limits.LimitError as exc:
            raise argparse.ArgumentTypeError(str(exc).removeprefix("value ")) from None

    parse.__name__ = kind.__name__  # argparse names the type in its messages
    return parse


def span(limit: str | None) -> Callable[[str], list[float]]:
    """An argparse ``type`` for a range option, its points checked against ``LIMITS[limit]``."""

    def parse(text: str) -> list[float]:
        try:
            return limits.parse_range(text, field="value", name=limit)
        except limits.LimitError as exc:
            raise argparse.ArgumentTypeError(str(exc).removeprefix("value ")) from None

    parse.__name__ = "range"
    return parse


def limit_text(limit: str) -> str:
    """The interval of ``LIMITS[limit]`` for a help text, e.g. ``a finite value in (0, 3] s``."""
    return limits.LIMITS[limit].describe().replace("%", "%%")


def sweep_options(args: argparse.Namespace) -> dict[str, Any]:
    """The executor keyword arguments of `gaitsim.app.sweep.run_sweep` from parsed options."""
    limits.check("workers", args.workers, field="--workers", optional=True)
    return {
        "out": args.output,
        "executor": args.executor,
        "workers": args.workers,
        "address": args.address,
        "resume": args.resume,
        "point_time_limit": getattr(args, "time_limit", None) or None,
    }


def d_max_option(p: argparse.ArgumentParser) -> None:
    """``--d-max``: the kaddar9 step-length bound of the cyclic optimiser (ours)."""
    limited_option(
        p, "--d-max", "d_max", 1.0, "upper bound of the step length d (ours, not the paper's)"
    )


def gait_margin_options(p: argparse.ArgumentParser) -> None:
    """``--takeoff-margin`` and ``--landing-decel``: the cyclic optimiser's opt-in gait margins."""
    limited_option(
        p, "--takeoff-margin", "takeoff_margin", 0.0,
        "least upward velocity of the rear foot just after the impact, m/s (the paper's: 0)",
    )  # fmt: skip
    limited_option(
        p, "--landing-decel", "landing_decel", None,
        "swing-heel approach envelope: speed <= this * (T - t) over the last tenth of the swing",
    )  # fmt: skip


def limited_option(
    p: argparse.ArgumentParser, flag: str, limit: str, default: Any, text: str, **kw: Any
) -> None:
    """Adds a number option checked against ``LIMITS[limit]``; the help shows limit and default."""
    kind = int if limits.LIMITS[limit].integer else float
    shown = "none" if default is None else "%(default)s"
    p.add_argument(
        flag,
        type=number(limit, kind=kind),
        default=default,
        help=f"{text}, {limit_text(limit)} (default: {shown})",
        **kw,
    )


def executor_arguments(p: argparse.ArgumentParser, *, default_output: str) -> None:
    """Adds the sweep executor options (``--executor``, ``--workers``, ...) to a parser."""
    p.add_argument(
        "--executor",
        default="local",
        choices=["serial", "local", "dask"],
        help="where the points run (default: %(default)s)",
    )
    p.add_argument(
        "--workers",
        type=number("workers", kind=int),
        default=None,
        help=f"local processes, {limit_text('workers')} (default: all cores)",
    )
    p.add_argument(
        "--address",
        default="inprocess",
        help="dask: scheduler address tcp://HOST:PORT, 'inprocess', or slurm:CONFIG.json"
        " (default: %(default)s)",
    )
    p.add_argument(
        "--resume",
        action="store_true",
        help="reuse the points a previous run of the same sweep stored (refused when its"
        " parameters differ)",
    )
    p.add_argument(
        "-o", "--output", default=default_output, help="CSV to write (default: %(default)s)"
    )


def mjcf_argument(p: argparse.ArgumentParser) -> None:
    """Adds ``--mjcf PATH``: where a gait's user MJCF model is now (its hash must not change)."""
    p.add_argument(
        "--mjcf",
        metavar="PATH",
        help="the gait's own MJCF model, if it moved since 'gaitsim import --mjcf' (its content"
        " must be unchanged; default: the path the gait records)",
    )
