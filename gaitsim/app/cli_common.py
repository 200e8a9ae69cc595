"""Argument helpers shared by the CLI modules: ranges, executor options, option defaults."""

from __future__ import annotations

import argparse
import dataclasses
import math
from typing import Any

import numpy as np

from gaitsim.errors import ModelError

__all__ = ["default_of", "executor_arguments", "parse_range", "sweep_options"]


def default_of(cls: type, name: str) -> Any:
    """The default of field ``name`` of dataclass ``cls``: CLI defaults come from one place."""
    for f in dataclasses.fields(cls):
        if f.name == name:
            if f.default is not dataclasses.MISSING:
                return f.default
            if f.default_factory is not dataclasses.MISSING:
                return f.default_factory()
    raise KeyError(f"{cls.__name__} has no default for {name!r}")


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


def sweep_options(args: argparse.Namespace) -> dict[str, Any]:
    """The executor keyword arguments of `gaitsim.app.sweep.run_sweep` from parsed options."""
    if args.workers is not None and args.workers < 1:
        raise ModelError(f"--workers must be >= 1, got {args.workers}")
    return {
        "out": args.output,
        "executor": args.executor,
        "workers": args.workers,
        "address": args.address,
        "resume": args.resume,
    }


def executor_arguments(p: argparse.ArgumentParser, *, default_output: str) -> None:
    """Adds the sweep executor options (``--executor``, ``--workers``, ...) to a parser."""
    p.add_argument(
        "--executor",
        default="local",
        choices=["serial", "local", "dask"],
        help="where the points run (default: %(default)s)",
    )
    p.add_argument("--workers", type=int, default=None, help="local processes (default: all cores)")
    p.add_argument(
        "--address",
        default="inprocess",
        help="dask: scheduler address, 'inprocess', or slurm:CONFIG.json (default: %(default)s)",
    )
    p.add_argument("--resume", action="store_true", help="reuse the points a previous run stored")
    p.add_argument(
        "-o", "--output", default=default_output, help="CSV to write (default: %(default)s)"
    )


def finite(
    value: float | None, name: str, unit: str = "", *, low: float = -math.inf, strict: bool = False
) -> None:
    """Raises `ModelError` unless ``value`` is None or finite and >= ``low`` (> with strict)."""
    if value is None:
        return
    ok = math.isfinite(value) and (value > low if strict else value >= low)
    if not ok:
        op = ">" if strict else ">="
        bound = "" if low == -math.inf else f" {op} {low:g}"
        raise ModelError(f"{name} must be a finite value{bound} {unit}".rstrip() + f", got {value}")
