"""The documented limits of every number gaitsim's commands and pipelines take.

One table (`LIMITS`) names each quantity with its unit, its admissible interval and why the
interval is what it is: a physical bound where one exists (a half-step no longer than the leg, an
arm amplitude of at most half a turn, a walking speed below the Froude limit of the leg), else a
bound that keeps each integration and optimisation finite in time (iterations, steps, copies,
points of a range). The CLI (`gaitsim.app.cli_common`), the sweep executor, the robustness
replay and the validation pipeline all check their numbers here, before any work starts, so a
number is refused with the same one-line message whichever way it comes in.

Range options (``START:STOP:STEP`` or a comma list) are parsed by `parse_range`, which counts the
points before it builds them and refuses more than `MAX_RANGE_POINTS`.
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
import signal
import threading
import time
from collections.abc import Iterator
from typing import Any

from gaitsim.errors import GaitsimError

__all__ = [
    "LIMITS",
    "MAX_RANGE_POINTS",
    "MAX_SWEEP_POINTS",
    "MAX_COPIES",
    "TIME_LIMIT_S",
    "Limit",
    "LimitError",
    "TimeLimitError",
    "check",
    "parse_range",
    "time_limit",
]

MAX_RANGE_POINTS = 2000  # points of one range option
MAX_SWEEP_POINTS = 20000  # points of one sweep (the product of its ranges)
MAX_COPIES = 20000  # perturbed copies of one robustness run (pushes x copies per push)
TIME_LIMIT_S = 1800.0  # default wall-time limit of a command (of each point of a sweep), s

_G = 9.81  # m/s^2
# Leg lengths of the models (mjcf/*/README.md; tests/test_hardening.py checks them against the
# compiled models): aoustin7 shin l1 + thigh l2; roussel4 thigh + shank; kaddar9 tibia + femur +
# ankle height h_p.
AOUSTIN7_LEG = 0.497 + 0.41
ROUSSEL4_LEG = 0.4288 + 0.4305
KADDAR9_LEG = 0.392 + 0.392 + 0.06425


class LimitError(GaitsimError, ValueError):
    """A number outside its documented limit (one line: the field, expected, got)."""


class TimeLimitError(LimitError):
    """A computation ran past its wall-time limit (`time_limit`)."""


@dataclasses.dataclass(frozen=True)
class Limit:
    """The admissible interval of one quantity.

    Attributes:
        low: smallest value (None: unbounded below).
        high: largest value (None: unbounded above).
        unit: the unit, as printed.
        integer: the value must be an integer.
        low_open: ``low`` itself is excluded.
        high_open: ``high`` itself is excluded.
        why: the reason of the bound, as printed in the message and the documentation.
    """

    low: float | None
    high: float | None
    unit: str = ""
    integer: bool = False
    low_open: bool = False
    high_open: bool = False
    why: str = ""

    def describe(self) -> str:
        """The interval as text, e.g. ``in (0, 0.907) m``."""
        lo = "-inf" if self.low is None else f"{self.low:g}"
        hi = "inf" if self.high is None else f"{self.high:g}"
        left = "(" if self.low_open or self.low is None else "["
        right = ")" if self.high_open or self.high is None else "]"
        kind = "an integer" if self.integer else "a finite value"
        unit = f" {self.unit}" if self.unit else ""
        return f"{kind} in {left}{lo}, {hi}{right}{unit}"

    def admits(self, value: float) -> bool:
        """True when ``value`` lies in the interval (and is finite; an integer if asked)."""
        if isinstance(value, bool) or not isinstance(value, int | float):
            try:
                value = float(value)
            except (TypeError, ValueError):
                return False
        if not math.isfinite(value):
            return False
        if self.integer and value != int(value):
            return False
        if self.low is not None and (value <= self.low if self.low_open else value < self.low):
            return False
        return not (
            self.high is not None and (value >= self.high if self.high_open else value > self.high)
        )


def _pos(high: float, unit: str = "", why: str = "", *, integer: bool = False) -> Limit:
    return Limit(0, high, unit, integer=integer, low_open=not integer, why=why)


def _nonneg(high: float, unit: str = "", why: str = "") -> Limit:
    return Limit(0, high, unit, why=why)


_STEPS = Limit(1, 1000, "steps", integer=True, why="a replay is bounded by its steps")
_ITER = Limit(0, 2000, integer=True, why="an optimisation is bounded by its iterations")

#: Every quantity, by name. See the module docstring and README "Limits".
LIMITS: dict[str, Limit] = {
    # ballistic step of aoustin7 (Aoustin & Formal'skii)
    "L": _pos(AOUSTIN7_LEG, "m", "the half-step is shorter than the leg (l1 + l2)"),
    "T": _pos(3.0, "s", "a single support of at most 3 s (the BVP integrates T)"),
    "arm_amplitude_deg": Limit(-180, 180, "deg", why="at most half a turn of the arm"),
    "mu": _nonneg(10.0, "", "a friction coefficient of at most 10"),
    "starts": Limit(1, 256, "", integer=True, why="local solves are bounded"),
    # cyclic kaddar9 step (Kaddar et al.)
    "speed": _pos(
        round(math.sqrt(_G * KADDAR9_LEG), 3),
        "m/s",
        "walking below the Froude limit sqrt(g * leg) of kaddar9",
    ),
    "k": _nonneg(1000.0, "N*m/rad", "a shoulder spring of at most 1000 N*m/rad"),
    "arm_limit_deg": Limit(0, 180, "deg", low_open=True, why="at most half a turn"),
    "maxiter": _ITER,
    "refine": Limit(1, 100, "", integer=True, why="a bounded fine grid"),
    "torque_limit": _pos(10000.0, "N*m"),
    "velocity_limit": _pos(1000.0, "rad/s"),
    "d_max": Limit(0.2, 2.0, "m", low_open=True, why="a step shorter than two legs"),
    "takeoff_margin": _nonneg(1.0, "m/s", "a take-off margin of at most 1 m/s"),
    "landing_decel": _pos(1000.0, "m/s^2", "a heel braking at most 100 g"),
    "cyclic_starts": Limit(1, 64, "", integer=True, why="local optimisations are bounded"),
    "replay_steps": Limit(0, 1000, "steps", integer=True, why="0: no replay"),
    # roussel4 (Roussel et al.)
    "S": _pos(round(2 * ROUSSEL4_LEG, 4), "m", "a step shorter than two legs of roussel4"),
    "roussel_T": _pos(5.0, "s", "a single support of at most 5 s"),
    "knee_bend": Limit(0.02, 2.4, "rad", low_open=True, why="Problem.knee_min .. knee_max"),
    "N": Limit(1, 1000, "intervals", integer=True),
    "substeps": Limit(1, 100, "", integer=True),
    "m": Limit(1, 30, "", integer=True),
    "K": Limit(1, 50, "", integer=True),
    # arm period sweep
    "arm_k": _nonneg(1000.0, "N*m/rad", "a shoulder spring of at most 1000 N*m/rad"),
    # replay and validation
    "steps": _STEPS,
    "pulse_width": _pos(0.1, "s", "a torque pulse of at most 0.1 s"),
    "friction": _nonneg(10.0, "", "a friction coefficient of at most 10"),
    "timestep": _pos(0.01, "s", "a physics step of at most 10 ms"),
    "contact_timeconst": _pos(1.0, "s", "a contact time constant of at most 1 s"),
    "slowmo": Limit(0.01, 100, "", why="from 100x faster to 100x slower"),
    # robustness
    "copies": Limit(1, MAX_COPIES, "copies", integer=True),
    "push": Limit(-1000, 1000, "N*s", why="a push of at most 1000 N*s"),
    "push_phase": Limit(0, 1, "", high_open=True, why="a fraction of the step"),
    "mass_scale": _pos(100.0),
    "inertia_scale": _pos(100.0),
    "qpos_noise": _nonneg(math.pi, "rad"),
    "qvel_noise": _nonneg(100.0, "rad/s"),
    "workers": Limit(1, 1024, "", integer=True),
    "advance_x": Limit(-10, 10, "m", why="a step advance of at most 10 m"),
    "phase_time": Limit(0, 1e6, "s"),
}


def check(name: str, value: Any, *, field: str | None = None, optional: bool = False) -> Any:
    """Returns ``value`` when it lies in ``LIMITS[name]``, else raises `LimitError`.

    Args:
        name: a key of `LIMITS`.
        value: the number (None is accepted with ``optional``).
        field: the name printed in the message (default ``name``).
        optional: None is an admissible value.

    Raises:
        LimitError: one line, ``FIELD must be <interval> (<why>), got VALUE``.
    """
    if value is None and optional:
        return None
    limit = LIMITS[name]
    if not limit.admits(value):
        why = f" ({limit.why})" if limit.why else ""
        raise LimitError(f"{field or name} must be {limit.describe()}{why}, got {value!r}")
    return value


def _count(start: float, stop: float, step: float) -> int:
    return int(math.floor((stop - start) / step + 1e-9)) + 1


def parse_range(text: str, *, field: str, name: str | None = None) -> list[float]:
    """Parses ``"0:60:2"`` (inclusive START:STOP:STEP) or ``"0.45,0.5"`` into checked floats.

    The points are counted before they are built (at most `MAX_RANGE_POINTS`), and each is
    checked against ``LIMITS[name]`` when ``name`` is given.

    Raises:
        LimitError: a malformed, non-finite, too long or out-of-limit range.
    """
    form = "START:STOP:STEP (STOP >= START, STEP > 0) or a comma list"
    try:
        if ":" in text:
            parts = [float(p) for p in text.split(":")]
            if len(parts) != 3 or not all(math.isfinite(p) for p in parts):
                raise ValueError
            start, stop, step = parts
            if step <= 0 or stop < start:
                raise ValueError
            count = _count(start, stop, step)
            if count > MAX_RANGE_POINTS:
                raise LimitError(
                    f"{field} must hold at most {MAX_RANGE_POINTS} points, got {text!r}"
                    f" ({count:.3g} points)"
                )
            values = [round(start + i * step, 12) for i in range(count)]
        else:
            values = [float(p) for p in text.split(",") if p.strip()]
            if not values:
                raise ValueError
            if len(values) > MAX_RANGE_POINTS:
                raise LimitError(f"{field} must hold at most {MAX_RANGE_POINTS} points")
    except (ValueError, OverflowError) as exc:
        if isinstance(exc, LimitError):
            raise
        raise LimitError(f"{field} must be {form} of finite numbers, got {text!r}") from None
    for v in values:
        if name is not None:
            check(name, v, field=field)
        elif not math.isfinite(v):
            raise LimitError(f"{field} must hold finite numbers, got {text!r}")
    return values


@contextlib.contextmanager
def time_limit(seconds: float | None, what: str) -> Iterator[None]:
    """Raises `TimeLimitError` in the block once it has run ``seconds`` of wall time.

    The limit is a ``SIGALRM`` timer, so it holds in the main thread of a process (the CLI, a
    local sweep worker) and is a no-op elsewhere (a thread of an in-process Dask cluster) or with
    ``seconds`` None or 0. A limit inside another keeps the outer one's deadline. Once expired it
    fires again every second, so code that catches the error per attempt still ends.
    """
    if (
        not seconds
        or not hasattr(signal, "setitimer")
        or threading.current_thread() is not threading.main_thread()
    ):
        yield
        return
    check_seconds = float(seconds)
    if not (math.isfinite(check_seconds) and check_seconds > 0):
        raise LimitError(f"time limit must be a finite value > 0 s, got {seconds!r}")

    def expire(signum: int, frame: Any) -> None:
        raise TimeLimitError(
            f"{what} ran past its time limit of {check_seconds:g} s (--time-limit; see the"
            " README's limits)"
        )

    start = time.monotonic()
    outer_left, _ = signal.getitimer(signal.ITIMER_REAL)
    previous = signal.signal(signal.SIGALRM, expire)
    left = check_seconds if not outer_left else min(check_seconds, outer_left)
    signal.setitimer(signal.ITIMER_REAL, left, 1.0)  # fires again each second until it ends
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)
        if outer_left:
            signal.setitimer(signal.ITIMER_REAL, max(outer_left - (time.monotonic() - start), 1e-3))
