"""Hybrid events of imported gaits: impacts, impulsive resets and take-offs computed by gaitsim.

A gait exported to CSV or MATLAB holds positions (and perhaps rates); it cannot hold what happens
between two steps of a cyclic gait or at an impact inside a step. The user declares the events
(`parse_event`: ``KIND:T[:SITE[,SITE...]]``) and `with_events` computes their data from the
model, as the generators do:

* ``impulsive_reset`` (Aoustin & Formal'skii's instantaneous double support) at the end of a
  cyclic step: the velocity before is the gait's at T, the velocity after is the relabelled
  start of the next step (`GaitTrajectory.step`), and the impulsive torques and ground impulses
  of least work between them come from `gaitsim.impulsive.solve_double_support` at the gait's
  configuration at T. Sites: ``LANDING,HIND`` (default for point feet: the other foot's tip,
  then the stance tip).
* ``impact`` (passive, rigid: Kaddar et al. eqs 3-5): the post-impact velocity and impulses of
  `gaitsim.dynamics.impact_map` with the contacts held after it (the phase schedule's, or the
  declared sites).
* ``takeoff``: the named sites leave the floor (no data).

`check_continuity` refuses a cyclic gait whose relabelled end velocity jumps against its start
with no event declared there: such a gait cannot be chained without one.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from gaitsim import dynamics, impulsive, models
from gaitsim.errors import GaitsimError, TrajectoryError
from gaitsim.trajectory import EVENT_KINDS, Event, GaitTrajectory

__all__ = ["EventSpec", "check_continuity", "parse_event", "with_events"]

SPEC = "KIND:T[:SITE[,SITE...]]"
_JUMP_ABS = 0.05  # rad/s or m/s: a velocity jump below this is differentiation noise
_JUMP_REL = 0.05  # ... or below this fraction of the gait's largest speed of that coordinate


@dataclasses.dataclass(frozen=True)
class EventSpec:
    """A declared event: its kind, time (s) and sites (None: gaitsim's default)."""

    kind: str
    t: float
    contacts: tuple[str, ...] | None = None


def parse_event(text: str) -> EventSpec:
    """Parses ``KIND:T[:SITE[,SITE...]]`` (e.g. ``impulsive_reset:0.5``)."""
    parts = str(text).strip().split(":")
    if len(parts) not in (2, 3) or not parts[0] or not parts[1]:
        raise TrajectoryError(f"event must be {SPEC}, got {text!r}")
    kind = parts[0].strip()
    if kind not in EVENT_KINDS:
        raise TrajectoryError(f"event kind must be one of {list(EVENT_KINDS)}, got {kind!r}")
    try:
        t = float(parts[1])
    except ValueError:
        raise TrajectoryError(f"event time must be a number in s, got {parts[1]!r}") from None
    if not math.isfinite(t):
        raise TrajectoryError(f"event time must be finite, got {parts[1]!r}")
    sites = None
    if len(parts) == 3:
        sites = tuple(s.strip() for s in parts[2].split(",") if s.strip())
        if not sites:
            raise TrajectoryError(f"event sites must be SITE[,SITE...], got {parts[2]!r}")
    return EventSpec(kind, t, sites)


def _sample(traj: GaitTrajectory, t: float, field: str) -> int:
    i = int(np.argmin(np.abs(traj.t - t)))
    tol = 1e-9 * max(1.0, traj.duration)
    if abs(traj.t[i] - t) > tol:
        raise TrajectoryError(
            f"{field} at t = {t:g} s must fall on a sample of the gait; nearest {traj.t[i]:g} s"
        )
    return i


def _reset(traj: GaitTrajectory, biped: models.Biped, spec: EventSpec, mu: float | None) -> Event:
    field = f"impulsive_reset:{spec.t:g}"
    if traj.cyclic is None:
        raise TrajectoryError(
            f"{field} needs a cyclic gait (--advance-x): its post-reset velocity is the"
            " relabelled start of the next step"
        )
    i = _sample(traj, spec.t, field)
    if i != traj.n_samples - 1:
        raise TrajectoryError(
            f"{field} must be at the end of the step, t = {traj.t[-1]:g} s, got {spec.t:g} s"
        )
    stance = traj.phase_at(traj.t[-1]).contacts
    if spec.contacts is not None:
        if len(spec.contacts) != 2:
            raise TrajectoryError(f"{field} takes the sites LANDING,HIND, got {spec.contacts}")
        landing, hind = spec.contacts
    elif len(stance) == 1 and all(len(v) == 1 for v in biped.contact_sites.values()):
        hind = stance[0]
        landing = next(s for s in biped.all_contact_sites if s != hind)
    else:
        raise TrajectoryError(
            f"{field}: give the sites LANDING,HIND (e.g. impulsive_reset:{spec.t:g}:right_tip,"
            f"left_tip); available: {list(biped.all_contact_sites)}"
        )
    target = traj.step(1, biped).qvel[0]
    try:
        ds = impulsive.solve_double_support(
            biped, traj.qpos[i], traj.qvel[i], target, hind=hind, landing=landing, mu=mu
        )
    except GaitsimError as exc:
        raise TrajectoryError(f"{field}: no admissible impulsive double support: {exc}") from None
    return Event(
        kind="impulsive_reset", t=float(traj.t[i]), contacts=(landing, hind), data=ds.event_data()
    )


def _impact(traj: GaitTrajectory, biped: models.Biped, spec: EventSpec) -> Event:
    field = f"impact:{spec.t:g}"
    i = _sample(traj, spec.t, field)
    held = spec.contacts or tuple(traj.phase_at(traj.t[i]).contacts)
    state = dynamics.state(biped, traj.qpos[i], traj.qvel[i])
    result = dynamics.impact_map(biped, state, held)
    data = {"qvel_minus": traj.qvel[i], "qvel_plus": result.qvel_after}
    for j, site in enumerate(held):
        data[f"impulse_{site}"] = np.asarray(result.impulses[j])
    return Event(kind="impact", t=float(traj.t[i]), contacts=held, data=data)


def with_events(
    traj: GaitTrajectory, specs: list[EventSpec] | tuple[EventSpec, ...], *, mu: float | None = None
) -> GaitTrajectory:
    """Returns ``traj`` with the declared events added, their data computed (module docstring).

    Args:
        traj: the imported gait.
        specs: the declared events.
        mu: friction cone of the impulsive reset's ground impulses (None: the model's floor).

    Raises:
        TrajectoryError: an event that cannot be placed or computed (one line naming it).
    """
    if not specs:
        return traj
    biped = models.load_model(traj.model, **traj.variant)
    if mu is None:
        mu = dynamics.floor_friction(biped)
    added = []
    for spec in specs:
        if not traj.t[0] <= spec.t <= traj.t[-1]:
            raise TrajectoryError(
                f"event {spec.kind}:{spec.t:g} lies outside the gait's [{traj.t[0]:g},"
                f" {traj.t[-1]:g}] s"
            )
        if spec.kind == "impulsive_reset":
            added.append(_reset(traj, biped, spec, mu))
        elif spec.kind == "impact":
            added.append(_impact(traj, biped, spec))
        else:
            if not spec.contacts:
                raise TrajectoryError(f"takeoff:{spec.t:g} needs the sites that leave the floor")
            added.append(Event(kind="takeoff", t=spec.t, contacts=spec.contacts))
    events = sorted([*traj.events, *added], key=lambda e: e.t)
    return dataclasses.replace(traj, events=tuple(events))


def check_continuity(traj: GaitTrajectory) -> None:
    """Refuses a cyclic gait whose velocity jumps into the next step with no event declared.

    Raises:
        TrajectoryError: one line naming the jump, the coordinate and the flag to add.
    """
    if traj.cyclic is None or traj.n_samples < 2:
        return
    end = traj.t[-1]
    tol_t = 1e-9 * max(1.0, traj.duration)
    if any(
        e.kind in ("impulsive_reset", "impact") and abs(e.t - end) <= tol_t for e in traj.events
    ):
        return
    biped = models.load_model(traj.model, **traj.variant)
    jump = np.abs(traj.step(1, biped).qvel[0] - traj.qvel[-1])
    scale = np.max(np.abs(traj.qvel), axis=0)
    worst = int(np.argmax(jump - np.maximum(_JUMP_ABS, _JUMP_REL * scale)))
    if jump[worst] > max(_JUMP_ABS, _JUMP_REL * scale[worst]):
        raise TrajectoryError(
            f"the velocity of {traj.joint_names[worst]} jumps by {jump[worst]:.3g} from the end"
            f" of the step (t = {end:g} s) to the relabelled start of the next, and no event is"
            f" declared there: add --event impulsive_reset:{end:g} (impulses of least work"
            f" chosen by gaitsim) or --event impact:{end:g}:SITES"
        )
