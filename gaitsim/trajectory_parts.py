"""The parts of a trajectory: phases, events, step relabelling, provenance, and their checks.

`Phase`, `Event`, `Cyclic` and `Provenance` validate themselves on construction; the functions
`checked_phases`, `checked_events` and `checked_forces` check them against the model and the
time span of a `gaitsim.trajectory.GaitTrajectory` (the schedule covers the span exactly, events
lie inside it in time order, every contact site exists, standard event arrays have the model's
sizes). Import the classes from `gaitsim.trajectory`, the public contract.
"""

from __future__ import annotations

import dataclasses
import re
from collections.abc import Mapping, Sequence
from types import MappingProxyType
from typing import Any

import numpy as np

from gaitsim._version import __version__
from gaitsim.errors import TrajectoryError
from gaitsim.trajectory_checks import (
    ModelInfo,
    as_array,
    check_finite,
    check_names,
    check_scalar,
    fmt_num,
    freeze,
    json_data,
    same_arrays,
    short,
    thaw,
)

__all__ = [
    "CONTACT_FORCE_COMPONENTS",
    "CTRL_KEYS",
    "EVENT_KINDS",
    "IMPULSE_PREFIX",
    "PHASE_KINDS",
    "QVEL_KEYS",
    "Cyclic",
    "Event",
    "Phase",
    "Provenance",
    "check_site",
    "checked_events",
    "checked_forces",
    "checked_phases",
    "default_provenance",
]

PHASE_KINDS = ("single_support", "double_support")
EVENT_KINDS = ("impulsive_reset", "impact", "takeoff")
CONTACT_FORCE_COMPONENTS = ("tangential_x", "normal_z")  # columns of a contact force, N
QVEL_KEYS = ("qvel_b", "qvel_minus", "qvel_plus", "qvel_a")  # (nv,) rad/s, m/s
CTRL_KEYS = ("I_minus", "I_plus")  # (nu,) joint impulses, N*m*s
IMPULSE_PREFIX = "impulse_"  # impulse_<site>: (2,) ground impulse [tangential, normal], N*s
_KEY_RE = re.compile(r"[A-Za-z][A-Za-z0-9_]*\Z")


# --- the parts ----------------------------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class Phase:
    """One phase of the schedule: the contacts that must hold over ``[t0, t1]``.

    Attributes:
        t0: start time, s.
        t1: end time, s (``t1 > t0``); the next phase starts exactly here.
        kind: ``"single_support"`` or ``"double_support"``.
        contacts: contact site names that must hold, e.g. ``("left_heel", "left_toe")``.
    """

    t0: float
    t1: float
    kind: str
    contacts: tuple[str, ...]

    def __post_init__(self) -> None:
        t0 = check_scalar("Phase.t0", self.t0)
        t1 = check_scalar("Phase.t1", self.t1)
        if self.kind not in PHASE_KINDS:
            raise TrajectoryError(
                f"Phase.kind must be one of {list(PHASE_KINDS)}, got {short(self.kind)}"
            )
        contacts = check_names("Phase.contacts", self.contacts)
        if not contacts:
            raise TrajectoryError("Phase.contacts must name at least one contact site, got ()")
        if not t1 > t0:
            raise TrajectoryError(f"Phase.t1 must be greater than t0 = {t0}, got {t1}")
        object.__setattr__(self, "t0", t0)
        object.__setattr__(self, "t1", t1)
        object.__setattr__(self, "contacts", contacts)

    def to_json(self) -> dict[str, Any]:
        """Returns the phase as header JSON data."""
        return {"t0": self.t0, "t1": self.t1, "kind": self.kind, "contacts": list(self.contacts)}


@dataclasses.dataclass(frozen=True, eq=False)
class Event:
    """An instant of the gait.

    Attributes:
        kind: ``"impulsive_reset"`` (velocity jump by impulsive torques and ground impulses),
            ``"impact"`` (passive) or ``"takeoff"``.
        t: time, s, inside the trajectory's span.
        contacts: the contact sites concerned (touching down, lifting off).
        data: named float arrays (read-only). Standard keys, checked where present:
            ``qvel_b``, ``qvel_minus``, ``qvel_plus``, ``qvel_a`` (nv,): velocities before /
            just before / just after / after the event; ``I_minus``, ``I_plus`` (nu,): joint
            impulses, N*m*s; ``impulse_<site>`` (2,): ground impulse [tangential x, normal z],
            N*s. Other names (matching ``[A-Za-z][A-Za-z0-9_]*``) may hold any finite array.
    """

    kind: str
    t: float
    contacts: tuple[str, ...] = ()
    data: Mapping[str, np.ndarray] = dataclasses.field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.kind not in EVENT_KINDS:
            raise TrajectoryError(
                f"Event.kind must be one of {list(EVENT_KINDS)}, got {short(self.kind)}"
            )
        object.__setattr__(self, "t", check_scalar("Event.t", self.t))
        object.__setattr__(self, "contacts", check_names("Event.contacts", self.contacts))
        if not isinstance(self.data, Mapping):
            raise TrajectoryError(
                f"Event.data must be a mapping of names to arrays, got {short(self.data)}"
            )
        data = {}
        for key, value in self.data.items():
            if not isinstance(key, str) or not _KEY_RE.match(key):
                raise TrajectoryError(
                    f"Event.data keys must match [A-Za-z][A-Za-z0-9_]*, got {short(key)}"
                )
            arr = as_array(f"Event.data[{key!r}]", value)
            check_finite(f"Event.data[{key!r}]", arr)
            data[key] = arr
        object.__setattr__(self, "data", MappingProxyType(data))

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Event):
            return NotImplemented
        return (
            self.kind == other.kind
            and self.t == other.t
            and self.contacts == other.contacts
            and same_arrays(self.data, other.data)
        )

    __hash__ = None  # type: ignore[assignment]

    def __reduce__(self) -> tuple[Any, ...]:
        return (Event, (self.kind, self.t, self.contacts, dict(self.data)))


@dataclasses.dataclass(frozen=True, kw_only=True)
class Cyclic:
    """How step k + 1 follows from step k when the replay chains steps.

    Attributes:
        mirror: swap left and right each step (joints, actuators, contact sites).
        advance_x: forward shift of ``rootx`` per step, m (the step length).
    """

    mirror: bool = True
    advance_x: float

    def __post_init__(self) -> None:
        if not isinstance(self.mirror, bool | np.bool_):
            raise TrajectoryError(f"Cyclic.mirror must be True or False, got {short(self.mirror)}")
        object.__setattr__(self, "mirror", bool(self.mirror))
        object.__setattr__(self, "advance_x", check_scalar("Cyclic.advance_x", self.advance_x))


def _gaitsim_version() -> str:
    """Returns the running gaitsim version."""
    return __version__


def _mujoco_version() -> str:
    """Returns the running MuJoCo version."""
    import mujoco

    return mujoco.__version__


@dataclasses.dataclass(frozen=True, kw_only=True)
class Provenance:
    """Where a trajectory comes from.

    Attributes:
        generator: name of the generator or importer, e.g. ``"ballistic"``, ``"import_csv"``.
        parameters: its parameters (JSON data, stored read-only).
        costs: cost values by name, e.g. ``{"W": ..., "J": ..., "C_Gamma": ...}``.
        solver: solver status and report (JSON data, stored read-only).
        gaitsim_version: the gaitsim version that created the trajectory.
        mujoco_version: the MuJoCo version it was made with ("" in files older than 0.4.0).
    """

    generator: str
    parameters: Mapping[str, Any] = dataclasses.field(default_factory=dict)
    costs: Mapping[str, float] = dataclasses.field(default_factory=dict)
    solver: Mapping[str, Any] = dataclasses.field(default_factory=dict)
    gaitsim_version: str = dataclasses.field(default_factory=_gaitsim_version)
    mujoco_version: str = dataclasses.field(default_factory=_mujoco_version)

    def __post_init__(self) -> None:
        if not isinstance(self.generator, str) or not self.generator:
            raise TrajectoryError(
                f"provenance.generator must be a non-empty string, got {short(self.generator)}"
            )
        for name in ("gaitsim_version", "mujoco_version"):
            if not isinstance(getattr(self, name), str):
                raise TrajectoryError(
                    f"provenance.{name} must be a string, got {short(getattr(self, name))}"
                )
        for name in ("parameters", "solver"):
            value = getattr(self, name)
            if not isinstance(value, Mapping):
                raise TrajectoryError(f"provenance.{name} must be a mapping, got {short(value)}")
            object.__setattr__(self, name, freeze(json_data(f"provenance.{name}", value)))
        if not isinstance(self.costs, Mapping):
            raise TrajectoryError(f"provenance.costs must be a mapping, got {short(self.costs)}")
        costs = {}
        for key, value in self.costs.items():
            if not isinstance(key, str):
                raise TrajectoryError(f"provenance.costs keys must be strings, got {short(key)}")
            costs[key] = check_scalar(f"provenance.costs[{key!r}]", value)
        object.__setattr__(self, "costs", MappingProxyType(costs))

    def __reduce__(self) -> tuple[Any, ...]:
        return (_provenance_from_json, (self.to_json(),))

    def to_json(self) -> dict[str, Any]:
        """Returns the provenance as header JSON data."""
        return {
            "generator": self.generator,
            "parameters": thaw(self.parameters),
            "costs": dict(self.costs),
            "solver": thaw(self.solver),
            "gaitsim_version": self.gaitsim_version,
            "mujoco_version": self.mujoco_version,
        }


def _provenance_from_json(data: Mapping[str, Any]) -> Provenance:
    return Provenance(**{"mujoco_version": "", **data})


def default_provenance() -> Provenance:
    """Returns the provenance of a trajectory that names none (generator ``"unspecified"``)."""
    return Provenance(generator="unspecified")


# --- checks against the model and the time span -------------------------------------------------
def check_site(field: str, site: str, info: ModelInfo) -> None:
    """Raises unless ``site`` is a contact site of the model."""
    if site not in info.foot_of:
        raise TrajectoryError(
            f"{field} has unknown contact site {site!r} for model {info.name!r};"
            f" available: {list(info.sites)}"
        )


def checked_forces(forces: Any, info: ModelInfo, n: int) -> Mapping[str, np.ndarray] | None:
    """Returns validated contact forces: site -> read-only (n, 2) arrays in model order."""
    if forces is None:
        return None
    if not isinstance(forces, Mapping):
        raise TrajectoryError(
            f"contact_forces must be a mapping of site -> (N, 2) array or None, got {short(forces)}"
        )
    out = {}
    for site, value in forces.items():
        if not isinstance(site, str):
            raise TrajectoryError(f"contact_forces keys must be site names, got {short(site)}")
        check_site("contact_forces", site, info)
        name = f"contact_forces[{site!r}]"
        arr = as_array(name, value)
        if arr.shape != (n, 2):
            raise TrajectoryError(
                f"{name} must have shape (N, 2) = ({n}, 2) [tangential x, normal z],"
                f" got {arr.shape}"
            )
        check_finite(name, arr, CONTACT_FORCE_COMPONENTS)
        out[site] = arr
    if not out:
        return None
    return MappingProxyType({s: out[s] for s in info.sites if s in out})


def checked_phases(schedule: Any, t: np.ndarray, info: ModelInfo) -> tuple[Phase, ...]:
    """Returns the phase schedule checked to cover ``t`` exactly with the model's sites."""
    if isinstance(schedule, str | bytes) or not isinstance(schedule, Sequence):
        raise TrajectoryError(
            f"phases must be a sequence of Phase(t0, t1, kind, contacts), got {short(schedule)}"
        )
    phases = []
    for i, phase in enumerate(schedule):
        if not isinstance(phase, Phase):
            if isinstance(phase, Sequence) and not isinstance(phase, str) and len(phase) == 4:
                try:
                    phase = Phase(*phase)
                except TrajectoryError as exc:
                    raise TrajectoryError(f"phases[{i}]: {exc}") from None
            else:
                raise TrajectoryError(
                    f"phases[{i}] must be a Phase(t0, t1, kind, contacts), got {short(phase)}"
                )
        phases.append(phase)
    t0, t1 = float(t[0]), float(t[-1])
    if not phases:
        raise TrajectoryError(
            f"phases must not be empty; expected a schedule covering t = [{fmt_num(t0)},"
            f" {fmt_num(t1)}]"
        )
    if phases[0].t0 != t0:
        raise TrajectoryError(
            f"phases[0].t0 must equal t[0] = {fmt_num(t0)}, got {fmt_num(phases[0].t0)}"
        )
    for i in range(1, len(phases)):
        if phases[i].t0 != phases[i - 1].t1:
            gap = "gap" if phases[i].t0 > phases[i - 1].t1 else "overlap"
            raise TrajectoryError(
                f"phases[{i}].t0 must equal phases[{i - 1}].t1 = {fmt_num(phases[i - 1].t1)}"
                f" (no gap or overlap), got {fmt_num(phases[i].t0)} ({gap})"
            )
    if phases[-1].t1 != t1:
        raise TrajectoryError(
            f"phases[{len(phases) - 1}].t1 must equal t[-1] = {fmt_num(t1)},"
            f" got {fmt_num(phases[-1].t1)}"
        )
    for i, phase in enumerate(phases):
        for site in phase.contacts:
            check_site(f"phases[{i}].contacts", site, info)
        feet = sorted({info.foot_of[s] for s in phase.contacts})
        if phase.kind == "single_support" and len(feet) != 1:
            raise TrajectoryError(
                f"phases[{i}] is single_support, so its contacts must be on one foot,"
                f" got {list(phase.contacts)} on both"
            )
        if phase.kind == "double_support" and len(feet) != 2:
            raise TrajectoryError(
                f"phases[{i}] is double_support, so its contacts must be on both feet,"
                f" got {list(phase.contacts)} on the {feet[0]} foot only"
            )
    return tuple(phases)


def checked_events(events: Any, t: np.ndarray, info: ModelInfo) -> tuple[Event, ...]:
    """Returns the events checked to lie in ``t``'s span, in order, with the model's sizes."""
    if isinstance(events, str | bytes) or not isinstance(events, Sequence):
        raise TrajectoryError(f"events must be a sequence of Event, got {short(events)}")
    t0, t1 = float(t[0]), float(t[-1])
    events = tuple(events)
    for i, event in enumerate(events):
        if not isinstance(event, Event):
            raise TrajectoryError(f"events[{i}] must be an Event, got {short(event)}")
        if not t0 <= event.t <= t1:
            raise TrajectoryError(
                f"events[{i}].t must lie in [t[0], t[-1]] = [{fmt_num(t0)}, {fmt_num(t1)}],"
                f" got {fmt_num(event.t)}"
            )
        if i and event.t < events[i - 1].t:
            raise TrajectoryError(
                f"events must be in time order, got events[{i}].t = {fmt_num(event.t)}"
                f" < events[{i - 1}].t = {fmt_num(events[i - 1].t)}"
            )
        for site in event.contacts:
            check_site(f"events[{i}].contacts", site, info)
        for key, arr in event.data.items():
            name = f"events[{i}].data[{key!r}]"
            if key in QVEL_KEYS:
                expected, what = (info.nq,), "nv"
            elif key in CTRL_KEYS:
                expected, what = (info.nu,), "nu"
            elif key.startswith(IMPULSE_PREFIX):
                check_site(name, key[len(IMPULSE_PREFIX) :], info)
                expected, what = (2,), "[tangential x, normal z]"
            else:
                continue
            if arr.shape != expected:
                raise TrajectoryError(
                    f"{name} must have shape {expected} ({what}) for model {info.name!r},"
                    f" got {arr.shape}"
                )
    return events
