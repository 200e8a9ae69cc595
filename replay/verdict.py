"""The verdict of a replay: is the gait consistent, did it hold in MuJoCo, and if not, why.

`verdict_of(result)` splits a `replay.ReplayResult` into what a user can act on:

- ``reference``: the gait's own consistency under rigid contact (the model-based checks of
  `replay.reference_checks`: forces, cones, take-off, clearance, limits), independent of any
  controller;
- ``simulation``: whether it held in MuJoCo under the named controller (the measured checks of
  `replay.run_checks` and how the run ended), with the smallest margin of each check;
- ``cause``: None when both hold; ``reference`` (the gait itself is inconsistent) when a
  reference check fails, naming the first one; otherwise the class of the simulation's first
  failing quantity (`CAUSES`), with a one-line explanation;
- ``push_margin_Ns``: the largest trunk push the gait survives (`replay.push_margin`), when it
  was measured.

How a class follows from the data (`classify`): the failing checks are ordered by the time of
their worst sample (a check without a time after every timed one, ties in the checks' order),
and the first one gives the class by its name (`CHECK_CLASSES`); the ``completed`` check, which
records that the run ended early, gives the class of the run's failure string
(`FAILURE_CLASSES`). A first failure of class ``tracking``, ``fall`` or ``missed_event`` becomes
``torque_limit`` when the applied torques sat on an actuator limit (were clipped) at or before
its time: the controller asked for more than the motors give. A missed take-off whose reference
leaves the floor slower than 1 mm/s (on the optimiser's bound), or a failing impact impulse
whose reference sits on its bound, says so in ``gait_margin``: the gait has no margin there,
whatever the controller.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np

from gaitsim import checks, models

__all__ = [
    "CAUSES",
    "CHECK_CLASSES",
    "FAILURE_CLASSES",
    "Cause",
    "Quantity",
    "Verdict",
    "classify",
    "first_failing",
    "verdict_of",
]

# the cause classes, and what each tells the user (the explanation's first half)
CAUSES: dict[str, str] = {
    "reference": "the gait itself is inconsistent under rigid contact (fix the gait, not the"
    " controller)",
    "friction": "a contact force left the friction cone (the foot would slide)",
    "unilateral": "a contact that should hold pulled on the floor (normal force < 0: it lifts)",
    "zmp": "the centre of pressure left the foot (the foot tips about its heel or toe)",
    "slip": "a held contact point slid along the floor beyond the tolerance",
    "missed_event": "an event of the contact schedule did not happen as planned (touchdown,"
    " impact or take-off; or a swing foot touched the floor early)",
    "tracking": "the controller did not track the reference joint angles within tolerance",
    "torque_limit": "the torques sat on the actuator limits (clipped) before the failure",
    "fall": "the biped fell (hip below the fall height)",
    "divergence": "the simulation or the controller diverged (absurd torques, a MuJoCo warning"
    " or a failed impulsive reset)",
    "other": "a check without a cause class failed",
}

# check name -> cause class (a check not listed here is "other")
CHECK_CLASSES: dict[str, str] = {
    "friction_cone": "friction",
    "impulsive_friction": "friction",
    "unilateral": "unilateral",
    "impulsive_unilateral": "unilateral",
    "zmp": "zmp",
    "no_slip": "slip",
    "takeoff": "missed_event",
    "clearance": "missed_event",
    "tracking": "tracking",
    "limits_torque": "torque_limit",
    "fall": "fall",
}

# how the run's failure string (`replay.ReplayResult.failure`) begins -> cause class
FAILURE_CLASSES: tuple[tuple[str, str], ...] = (
    ("fell", "fall"),
    ("missed impact", "missed_event"),
    ("missed touchdown", "missed_event"),
    ("controller torques diverged", "divergence"),
    ("MuJoCo raised", "divergence"),
    ("MuJoCo diverged", "divergence"),
    ("impulsive reset failed", "divergence"),
)

# the margins the verdict line names (each in its check's unit; the report has every one)
_KEY_MARGINS = ("unilateral", "friction_cone", "zmp", "no_slip", "clearance", "takeoff", "tracking")
_SATURATES = ("tracking", "fall", "missed_event")  # classes a torque saturation explains


@dataclasses.dataclass(frozen=True)
class Quantity:
    """One check's failing (or smallest-margin) quantity: which, where, how bad, against what."""

    check: str
    source: str
    step: int | None
    time: float | None
    worst: float
    margin: float
    tolerance: float
    unit: str
    detail: str

    @classmethod
    def of(cls, c: checks.CheckResult) -> Quantity:
        """The quantity of a `gaitsim.checks.CheckResult`."""
        return cls(
            c.name,
            c.source,
            c.step,
            None if c.time is None else float(c.time),
            float(c.worst),
            float(c.margin),
            float(c.tolerance),
            c.unit,
            c.detail,
        )

    def to_json(self) -> dict[str, Any]:
        """Its fields (`gaitsim.jsonio` writes a non-finite number as null)."""
        return dataclasses.asdict(self)

    def text(self) -> str:
        """``simulation:no_slip step 1 at 0.612 s: worst 0.0031 m, margin -0.0011 (tol 0) [..]``."""
        where = "" if self.step is None else f" step {self.step}"
        at = "" if self.time is None else f" at {self.time:.3f} s"
        unit = f" {self.unit}" if self.unit else ""
        detail = f" [{self.detail.splitlines()[0][:120]}]" if self.detail else ""
        return (
            f"{self.source}:{self.check}{where}{at}: worst {self.worst:.4g}{unit},"
            f" margin {self.margin:.4g} (tol {self.tolerance:.3g}){detail}"
        )


@dataclasses.dataclass(frozen=True)
class Cause:
    """Why the verdict is not a pass.

    Attributes:
        kind: a class of `CAUSES`.
        first: the first failing quantity (its check's worst sample).
        explanation: one line for a human.
        ended: how the run ended early ("" when it completed its steps).
        ended_kind: the class of ``ended`` (`FAILURE_CLASSES`), "" when it did not.
        note: what turned the class into ``torque_limit`` (the first saturated torque); for a
            ``slip``, where most of the point's path went (inside the friction cone, at it, or
            unloaded) and what that means; or "".
        gait_margin: where a failing quantity has no margin in the reference itself (a missed
            take-off whose reference leaves at 0 m/s, an impact impulse on its bound), or "":
            what to change in the gait.
    """

    kind: str
    first: Quantity
    explanation: str
    ended: str = ""
    ended_kind: str = ""
    note: str = ""
    gait_margin: str = ""

    def to_json(self) -> dict[str, Any]:
        """JSON data."""
        return {
            "class": self.kind,
            "first_failing": self.first.to_json(),
            "explanation": self.explanation,
            "ended": self.ended,
            "ended_class": self.ended_kind,
            "note": self.note,
            "gait_margin": self.gait_margin,
        }


def failure_class(failure: str) -> str:
    """The cause class of a run's failure string (`FAILURE_CLASSES`; "other" if unknown)."""
    for start, kind in FAILURE_CLASSES:
        if failure.startswith(start):
            return kind
    return "other"


def classify(c: checks.CheckResult, failure: str = "") -> str:
    """The cause class of one failing check (``completed``: of the run's ``failure``)."""
    if c.name == "completed":
        return failure_class(failure or c.detail)
    return CHECK_CLASSES.get(c.name, "other")


def first_failing(found: list[checks.CheckResult]) -> checks.CheckResult | None:
    """The failing check whose worst sample comes first in time (untimed ones last)."""
    failed = [c for c in found if not c.passed]
    if not failed:
        return None
    return min(failed, key=lambda c: math.inf if c.time is None else float(c.time))


def _saturation(result: Any, until: float | None) -> str:
    """Where the applied torques first sat on an actuator limit at or before ``until``; ""."""
    if not getattr(result, "clipped_steps", 0) or result.ctrl.size == 0:
        return ""
    m = models.load_model(result.model, **result.variant).model
    lo = np.where(m.actuator_ctrllimited, m.actuator_ctrlrange[:, 0], -np.inf)
    hi = np.where(m.actuator_ctrllimited, m.actuator_ctrlrange[:, 1], np.inf)
    pert = getattr(result.options, "perturbation", None)
    if pert is not None and pert.torque_limit is not None:
        lo, hi = np.full_like(lo, -pert.torque_limit), np.full_like(hi, pert.torque_limit)
    span = np.where(np.isfinite(hi - lo), hi - lo, 1.0)
    sat = (result.ctrl <= lo + 1e-9 * span) | (result.ctrl >= hi - 1e-9 * span)
    if until is not None:
        sat &= (result.t <= until)[:, None]
    rows = np.flatnonzero(sat.any(axis=1))
    if not rows.size:
        return ""
    i = int(rows[0])
    j = int(np.flatnonzero(sat[i])[0])
    name = m.actuator(j).name
    return f"torque of {name} at its limit {result.ctrl[i, j]:.4g} N*m at t = {result.t[i]:.3f} s"


# where a slipping point's path went (`gaitsim.checks.slip_path`), and what that means
_SLIP_PARTS = (
    ("inside the friction cone", "MuJoCo's soft-friction creep, which mu does not change"),
    ("at the friction cone", "sliding: the run asks more friction than mu"),
    ("while unloaded", "the point bounced off the floor"),
)


def _slip_note(detail: str) -> str:
    """``most of its path inside the friction cone (9.91 of 11.70 mm): ...``, or ""."""
    split = checks.slip_split(detail)
    if split is None or sum(split) <= 0.0:
        return ""
    total = sum(split)
    j = max(range(3), key=lambda k: split[k])
    share = "most" if split[j] > 0.5 * total else "the largest part"
    where, meaning = _SLIP_PARTS[j]
    return f"{share} of its path {where} ({split[j]:.2f} of {total:.2f} mm): {meaning}"


# a reference quantity this close to its bound has no margin (m/s; N*s)
_NO_MARGIN = {"takeoff": 1e-3, "impulsive_unilateral": 1e-3, "impulsive_friction": 1e-3}


def simulation_cause(result: Any) -> Cause | None:
    """The cause of the simulation's failure (None when it holds); see the module."""
    sim = [c for c in result.checks if c.source == "simulation"]
    first = first_failing(sim)
    if first is None:
        if not result.fell:
            return None
        first = checks.CheckResult(
            "completed", "simulation", None, False, float(result.steps_completed), -1.0, 0.0,
            None, "steps", result.failure,
        )  # fmt: skip
    kind = classify(first, result.failure)
    note = ""
    if kind in _SATURATES:
        note = _saturation(result, None if first.time is None else float(first.time))
        kind = "torque_limit" if note else kind
    elif kind == "slip":
        note = _slip_note(first.detail)
    quantity = Quantity.of(first)
    ended = result.failure if result.fell else ""
    why = f"{CAUSES[kind]}" + (f" ({note})" if note else "") + f"; first failing: {quantity.text()}"
    if ended:
        why += f"; the run ended: {ended}"
    margin = _gait_margin(result)
    if margin:
        why += f"; {margin}"
    return Cause(kind, quantity, why, ended, failure_class(ended) if ended else "", note, margin)


def _gait_margin(result: Any) -> str:
    """What the reference leaves of margin where the simulation failed, when it leaves none.

    A failing simulated take-off or impact impulse whose reference counterpart sits on its bound
    (a take-off slower than 1 mm/s, an impulse within 1 mN*s of its bound): the gait has no
    margin for a touchdown that differs from the reference's.
    """
    failed = {c.name for c in result.checks if c.source == "simulation" and not c.passed}
    ref: dict[str, list] = {}
    for c in result.checks:
        if c.source == "reference" and c.name in _NO_MARGIN and c.name in failed:
            ref.setdefault(c.name, []).append(c)
    notes = []
    tko = ref.get("takeoff", [])
    if tko and min(c.margin for c in tko) < _NO_MARGIN["takeoff"]:
        worst = min(c.worst for c in tko)
        notes.append(
            f"the reference itself leaves the floor at {round(1000 * worst, 1) + 0.0:.1f} mm/s, on"
            " its bound: a gait with no take-off margin (re-optimise it with one, e.g. gaitsim"
            " generate cyclic --takeoff-margin 0.02)"
        )
    names = ("impulsive_unilateral", "impulsive_friction")
    bound = [n for n in names if n in ref and min(c.margin for c in ref[n]) < _NO_MARGIN[n]]
    if bound:
        least = min(c.margin for n in bound for c in ref[n])
        notes.append(
            f"the reference's own impact impulses sit on their bound ({', '.join(bound)}, margin"
            f" {least + 0.0:.2g} N*s): a gait with no margin at its impact"
        )
    return "; ".join(notes)


@dataclasses.dataclass(frozen=True)
class Verdict:
    """The verdict of one replay (see the module); `to_json` is the report's ``verdict``."""

    reference_passed: bool
    reference_failed: tuple[Quantity, ...]
    simulation_passed: bool
    controller: str
    steps: int
    steps_completed: int
    margins: dict[str, Quantity]
    simulation_cause: Cause | None
    cause: Cause | None
    push_margin: Any = None  # `replay.push_margin.PushMargin` or None

    def to_json(self) -> dict[str, Any]:
        """JSON data: ``reference``, ``simulation``, ``cause``, ``push_margin_Ns``, ``line``."""
        sim_cause = self.simulation_cause
        return {
            "reference": {
                "passed": self.reference_passed,
                "failed": [q.to_json() for q in self.reference_failed],
            },
            "simulation": {
                "passed": self.simulation_passed,
                "controller": self.controller,
                "steps": self.steps,
                "steps_completed": self.steps_completed,
                "margins": {name: q.to_json() for name, q in self.margins.items()},
                "cause": None if sim_cause is None else sim_cause.to_json(),
            },
            "cause": None if self.cause is None else self.cause.to_json(),
            "push_margin_Ns": None if self.push_margin is None else self.push_margin.to_json(),
            "line": self.line(),
        }

    def line(self) -> str:
        """The one line a user acts on: ``verdict: the gait is consistent; ...``."""
        if self.reference_passed:
            head = "verdict: the gait is consistent"
        else:
            head = f"verdict: the gait itself is inconsistent ({self.cause.first.text()})"
        sc = self.simulation_cause
        if sc is None:
            key = [self.margins[n] for n in _KEY_MARGINS if n in self.margins]
            tail = ", ".join(
                f"{q.check} {q.margin + 0.0:.3g}" + (f" {q.unit}" if q.unit else "")
                + (f" (tol {q.tolerance:.2g})" if q.margin < 0 else "")
                for q in key
            )  # fmt: skip
            sim = (
                f"the simulation held {self.steps_completed}/{self.steps} steps under"
                f" {self.controller}" + (f" (margins: {tail})" if tail else "")
            )
        else:
            note = f" ({sc.note})" if sc.note else ""
            ended = (
                f"; the run ended: {sc.ended}" if sc.ended and sc.first.check != "completed" else ""
            )
            sim = (
                f"the simulation failed under {self.controller} after"
                f" {self.steps_completed}/{self.steps} steps: {sc.kind}{note}"
                f" (first failing: {sc.first.text()}){ended}"
            )
            if sc.gait_margin:
                sim += f"; {sc.gait_margin}"
        out = f"{head}; {sim}"
        if self.push_margin is not None:
            out += f"; {self.push_margin.text()}"
        return out


def verdict_of(result: Any, push_margin: Any = None) -> Verdict:
    """The `Verdict` of a `replay.ReplayResult` (and a measured push margin, or None)."""
    ref = [c for c in result.checks if c.source == "reference"]
    ref_failed = sorted(
        (c for c in ref if not c.passed),
        key=lambda c: math.inf if c.time is None else float(c.time),
    )
    margins: dict[str, Quantity] = {}
    for c in result.checks:
        if c.source != "simulation" or not (math.isfinite(c.margin) or not c.passed):
            continue  # an unjudged check ("no samples", no limits) has no margin
        now = margins.get(c.name)
        if now is None or c.margin < now.margin:
            margins[c.name] = Quantity.of(c)
    sim_cause = simulation_cause(result)
    cause = sim_cause
    if ref_failed:
        q = Quantity.of(ref_failed[0])
        cause = Cause(
            "reference",
            q,
            f"{CAUSES['reference']}; first failing: {q.text()}",
            result.failure if result.fell else "",
            failure_class(result.failure) if result.fell else "",
        )
    return Verdict(
        reference_passed=not ref_failed,
        reference_failed=tuple(Quantity.of(c) for c in ref_failed),
        simulation_passed=sim_cause is None,
        controller=result.options.controller,
        steps=int(result.options.steps),
        steps_completed=int(result.steps_completed),
        margins=dict(sorted(margins.items())),
        simulation_cause=sim_cause,
        cause=cause,
        push_margin=push_margin,
    )
