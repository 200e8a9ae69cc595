"""The trajectory contract: `GaitTrajectory`, its phase schedule, events and `.npz` storage.

A `GaitTrajectory` is the one object gait generators and importers hand to the physics replay.
It is a frozen dataclass validated on construction against the MuJoCo model it names: every
array has the model's shape and is finite, time increases strictly, the phase schedule covers
the time span exactly, events lie inside it and every contact site exists. A violation raises
`TrajectoryError` with a one-line message naming the field, expected versus got.

Storage is one ``.npz`` archive, read with ``np.load(..., allow_pickle=False)`` only (nothing is
ever unpickled). It holds plain float64 arrays and a versioned JSON header stored as a uint8
byte array under the key ``"header"``. Keys of the archive:

* ``header``: UTF-8 JSON ``{"schema": "gaitsim.trajectory", "schema_version": 1, "model",
  "variant", "joint_names", "actuator_names", "phases", "events", "contact_force_sites",
  "cyclic", "provenance"}``; events list the names of their arrays;
* ``t`` (N,) s; ``qpos``, ``qvel``, ``qacc`` (N, nq) in MuJoCo coordinates (m, rad and rates);
  ``ctrl`` (N, nu) reference actuator torques, N*m;
* ``contact_force/<site>`` (N, 2) reference contact force [tangential x, normal z], N;
* ``event/<i>/<key>``: the named arrays of event ``i``.

Writes are atomic (temporary file in the target folder, fsync, `os.replace`); a load reproduces
the saved trajectory exactly (bitwise arrays, equal metadata).
"""

from __future__ import annotations

import bisect
import contextlib
import dataclasses
import functools
import json
import math
import numbers
import os
import re
import reprlib
import tempfile
import zipfile
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from types import MappingProxyType
from typing import IO, Any

import numpy as np

from gaitsim import models
from gaitsim.errors import ModelError, TrajectoryError

__all__ = [
    "CONTACT_FORCE_COMPONENTS",
    "Cyclic",
    "EVENT_KINDS",
    "Event",
    "GaitTrajectory",
    "PHASE_KINDS",
    "Phase",
    "Provenance",
    "SCHEMA",
    "SCHEMA_VERSION",
]

SCHEMA = "gaitsim.trajectory"
SCHEMA_VERSION = 1
PHASE_KINDS = ("single_support", "double_support")
EVENT_KINDS = ("impulsive_reset", "impact", "takeoff")
CONTACT_FORCE_COMPONENTS = ("tangential_x", "normal_z")  # columns of a contact force, N

_QVEL_KEYS = ("qvel_b", "qvel_minus", "qvel_plus", "qvel_a")  # (nv,) rad/s, m/s
_CTRL_KEYS = ("I_minus", "I_plus")  # (nu,) joint impulses, N*m*s
_IMPULSE_PREFIX = "impulse_"  # impulse_<site>: (2,) ground impulse [tangential, normal], N*s
_KEY_RE = re.compile(r"[A-Za-z][A-Za-z0-9_]*\Z")
_CORE_ARRAYS = ("t", "qpos", "qvel", "qacc", "ctrl")
_FORCE_PREFIX = "contact_force/"
_EVENT_PREFIX = "event/"
_HEADER_KEY = "header"
_HEADER_KEYS = (
    "schema",
    "schema_version",
    "model",
    "variant",
    "joint_names",
    "actuator_names",
    "phases",
    "events",
    "contact_force_sites",
    "cyclic",
    "provenance",
)
_MAX_MEMBER_BYTES = 1 << 30  # largest uncompressed npz member accepted, bytes
_FILE_MODE = 0o644  # permissions of a saved trajectory file
_ZIP_MAGIC = b"PK\x03\x04"
_NPY_MAGIC = b"\x93NUMPY"

_REPR = reprlib.Repr()  # bounded reprs of bad values in messages (keywords need Python 3.12)
_REPR.maxstring, _REPR.maxother, _REPR.maxlevel = 60, 60, 3
_REPR.maxlist, _REPR.maxtuple, _REPR.maxdict = 8, 8, 6


# --- small helpers ------------------------------------------------------------------------------
def _short(value: Any) -> str:
    """Returns a bounded one-line repr of a value for an error message."""
    return " ".join(_REPR.repr(value).split())


def _describe_exception(exc: BaseException) -> str:
    """Returns ``"Type: message"`` on one line, bounded in length."""
    text = " ".join(str(exc).split())
    if len(text) > 160:
        text = text[:157] + "..."
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


def _num(x: float) -> str:
    """Formats a float for a message (shortest repr, no numpy wrapper)."""
    return repr(float(x))


def _gaitsim_version() -> str:
    """Returns the running gaitsim version (read lazily: gaitsim/__init__ imports this module)."""
    import gaitsim

    return str(getattr(gaitsim, "__version__", "unknown"))


def _swap_side(name: str) -> str:
    """Relabels a ``left_*`` name as ``right_*`` and vice versa; other names are unchanged."""
    for a, b in (("left_", "right_"), ("right_", "left_")):
        if name.startswith(a):
            return b + name[len(a) :]
    return name


def _check_scalar(name: str, value: Any) -> float:
    """Returns ``value`` as a finite float, rejecting bools, strings and non-finite values."""
    if isinstance(value, bool | np.bool_) or not isinstance(value, numbers.Real):
        raise TrajectoryError(f"{name} must be a finite number, got {_short(value)}")
    try:
        out = float(value)
    except (OverflowError, TypeError, ValueError):
        raise TrajectoryError(f"{name} must be a finite number, got {_short(value)}") from None
    if not math.isfinite(out):
        raise TrajectoryError(f"{name} must be a finite number, got {out}")
    return out


def _check_names(name: str, value: Any) -> tuple[str, ...]:
    """Returns a sequence of distinct strings as a tuple."""
    if isinstance(value, str | bytes):
        raise TrajectoryError(f"{name} must be a sequence of names, got the string {value!r}")
    try:
        items = tuple(value)
    except TypeError:
        raise TrajectoryError(f"{name} must be a sequence of names, got {_short(value)}") from None
    for item in items:
        if not isinstance(item, str):
            raise TrajectoryError(f"{name} must hold strings, got {_short(item)}")
    seen = set()
    for item in items:
        if item in seen:
            raise TrajectoryError(f"{name} names {item!r} twice")
        seen.add(item)
    return items


def _as_array(name: str, value: Any) -> np.ndarray:
    """Returns a read-only float64 copy of real numeric input."""
    try:
        arr = np.asarray(value)
    except (TypeError, ValueError):
        raise TrajectoryError(f"{name} must be a numeric array, got {_short(value)}") from None
    if arr.dtype.kind not in "iuf":
        raise TrajectoryError(f"{name} must be a real numeric array, got dtype {arr.dtype}")
    out = np.array(arr, dtype=np.float64, copy=True)
    out.setflags(write=False)
    return out


def _check_finite(name: str, arr: np.ndarray, columns: Sequence[str] | None = None) -> None:
    """Raises if ``arr`` holds NaN or inf, naming the first offending sample (and column)."""
    bad = ~np.isfinite(arr)
    if not bad.any():
        return
    index = tuple(int(i) for i in np.argwhere(bad)[0])
    if columns is not None and arr.ndim == 2:
        where = f"sample {index[0]}, column {columns[index[1]]!r}"
    elif arr.ndim == 0:
        where = "its only value"
    elif arr.ndim == 1:
        where = f"index {index[0]}"
    else:
        where = f"index {index}"
    raise TrajectoryError(
        f"{name} must be finite, got {arr[index]} at {where} ({int(bad.sum())} non-finite)"
    )


def _check_time(t: np.ndarray) -> None:
    """Checks ``t``: (N,), N >= 2, finite, strictly increasing."""
    if t.ndim != 1:
        raise TrajectoryError(f"t must be a 1-D array (N,), got shape {t.shape}")
    if t.shape[0] < 2:
        raise TrajectoryError(f"t must have at least 2 samples, got {t.shape[0]}")
    _check_finite("t", t)
    with np.errstate(over="ignore"):  # a step of inf (from +-1e308) still counts as increasing
        bad = np.flatnonzero(np.diff(t) <= 0)
    if bad.size:
        i = int(bad[0]) + 1
        raise TrajectoryError(
            f"t must be strictly increasing, got t[{i}] = {_num(t[i])} <= t[{i - 1}] = "
            f"{_num(t[i - 1])}"
        )


def _check_samples(name: str, arr: np.ndarray, n: int, ncols: int, what: str, model: str) -> None:
    """Checks an (N, ncols) sample array; ``what`` names the columns (``"nq"``, ``"nu"``)."""
    if arr.ndim != 2:
        raise TrajectoryError(
            f"{name} must be a 2-D array (N, {what}) = ({n}, {ncols}), got shape {arr.shape}"
        )
    if arr.shape[1] != ncols:
        raise TrajectoryError(
            f"{name} must have {ncols} columns ({what}) for model {model!r}, got {arr.shape[1]}"
        )
    if arr.shape[0] != n:
        raise TrajectoryError(
            f"{name} must have {n} rows (one per sample of t), got {arr.shape[0]}"
        )


def _json_value(name: str, value: Any) -> Any:
    """Returns ``value`` as plain JSON data (str-keyed dicts, lists, finite numbers)."""
    if value is None or isinstance(value, bool | str):
        return value
    if isinstance(value, np.generic):
        return _json_value(name, value.item())
    if isinstance(value, int):
        return value
    if isinstance(value, float):
        if not math.isfinite(value):
            raise TrajectoryError(f"{name} must be finite to be stored as JSON, got {value}")
        return value
    if isinstance(value, np.ndarray):
        return _json_value(name, value.tolist())
    if isinstance(value, Mapping):
        out = {}
        for key, item in value.items():
            if not isinstance(key, str):
                raise TrajectoryError(f"{name} keys must be strings, got {_short(key)}")
            out[key] = _json_value(f"{name}[{key!r}]", item)
        return out
    if isinstance(value, list | tuple):
        return [_json_value(f"{name}[{i}]", item) for i, item in enumerate(value)]
    raise TrajectoryError(
        f"{name} must be JSON data (str, number, bool, None, list, str-keyed mapping),"
        f" got {type(value).__name__}"
    )


def _freeze(value: Any) -> Any:
    """Returns JSON data made immutable: dicts become read-only mappings, lists tuples."""
    if isinstance(value, dict):
        return MappingProxyType({k: _freeze(v) for k, v in value.items()})
    if isinstance(value, list):
        return tuple(_freeze(v) for v in value)
    return value


def _thaw(value: Any) -> Any:
    """Inverse of `_freeze`: plain dicts and lists for `json.dumps`."""
    if isinstance(value, Mapping):
        return {k: _thaw(v) for k, v in value.items()}
    if isinstance(value, tuple):
        return [_thaw(v) for v in value]
    return value


def _same_array(a: np.ndarray, b: np.ndarray) -> bool:
    """Returns True when two arrays are bitwise identical (shape, dtype, bytes)."""
    return a.shape == b.shape and a.dtype == b.dtype and a.tobytes() == b.tobytes()


def _same_arrays(a: Mapping[str, np.ndarray] | None, b: Mapping[str, np.ndarray] | None) -> bool:
    if a is None or b is None:
        return a is b
    return a.keys() == b.keys() and all(_same_array(a[k], b[k]) for k in a)


# --- the model a trajectory names ---------------------------------------------------------------
@dataclasses.dataclass(frozen=True, eq=False)
class _ModelInfo:
    """The names and sizes of one model variant that validation needs (immutable)."""

    name: str
    variant: Mapping[str, Any]
    joint_names: tuple[str, ...]
    actuator_names: tuple[str, ...]
    foot_of: Mapping[str, str]  # contact site -> "left" | "right"
    sites: tuple[str, ...]
    mirror_q: np.ndarray  # (nq,) qpos permutation swapping left and right
    mirror_u: np.ndarray  # (nu,) ctrl permutation swapping left and right
    rootx: int

    @property
    def nq(self) -> int:
        return len(self.joint_names)

    @property
    def nu(self) -> int:
        return len(self.actuator_names)


@functools.lru_cache(maxsize=32)
def _model_info_cached(name: str, items: tuple[tuple[str, Any], ...]) -> _ModelInfo:
    biped = models.load_model(name, **dict(items))
    mirror_u = biped.mirror_ctrl(np.arange(biped.nu))
    mirror_q = biped.mirror_permutation()
    mirror_u.setflags(write=False)
    mirror_q.setflags(write=False)
    return _ModelInfo(
        name=name,
        variant=MappingProxyType(dict(biped.variant)),
        joint_names=biped.joint_names,
        actuator_names=biped.actuator_names,
        foot_of=MappingProxyType(
            {site: side for side, sites in biped.contact_sites.items() for site in sites}
        ),
        sites=biped.all_contact_sites,
        mirror_q=mirror_q,
        mirror_u=mirror_u,
        rootx=biped.joint_index("rootx"),
    )


def _variant_items(variant: Any) -> tuple[tuple[str, Any], ...]:
    if not isinstance(variant, Mapping):
        raise TrajectoryError(f"variant must be a mapping of model options, got {_short(variant)}")
    items = []
    for key, value in variant.items():
        if not isinstance(key, str):
            raise TrajectoryError(f"variant option names must be strings, got {_short(key)}")
        if not isinstance(value, str | int | float | bool):
            raise TrajectoryError(
                f"variant option {key!r} must be a string or a number, got {_short(value)}"
            )
        items.append((key, value))
    return tuple(sorted(items))


def _model_info(name: Any, variant: Any) -> _ModelInfo:
    """Returns the names and sizes of a model variant; bad names raise `TrajectoryError`."""
    if not isinstance(name, str):
        raise TrajectoryError(
            f"model must be a model id; available: {models.model_names()}, got {_short(name)}"
        )
    items = _variant_items(variant)
    try:
        return _model_info_cached(name, items)
    except ModelError as exc:
        field = "variant" if name in models.model_names() else "model"
        raise TrajectoryError(f"{field}: {exc}") from None


def _load_biped(name: Any, variant: Any) -> models.Biped:
    """Builds the model a trajectory names; bad names raise `TrajectoryError`."""
    info = _model_info(name, variant)
    return models.load_model(info.name, **dict(info.variant))


# --- schedule, events, relabelling, provenance --------------------------------------------------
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
        t0 = _check_scalar("Phase.t0", self.t0)
        t1 = _check_scalar("Phase.t1", self.t1)
        if self.kind not in PHASE_KINDS:
            raise TrajectoryError(
                f"Phase.kind must be one of {list(PHASE_KINDS)}, got {_short(self.kind)}"
            )
        contacts = _check_names("Phase.contacts", self.contacts)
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
                f"Event.kind must be one of {list(EVENT_KINDS)}, got {_short(self.kind)}"
            )
        object.__setattr__(self, "t", _check_scalar("Event.t", self.t))
        object.__setattr__(self, "contacts", _check_names("Event.contacts", self.contacts))
        if not isinstance(self.data, Mapping):
            raise TrajectoryError(
                f"Event.data must be a mapping of names to arrays, got {_short(self.data)}"
            )
        data = {}
        for key, value in self.data.items():
            if not isinstance(key, str) or not _KEY_RE.match(key):
                raise TrajectoryError(
                    f"Event.data keys must match [A-Za-z][A-Za-z0-9_]*, got {_short(key)}"
                )
            arr = _as_array(f"Event.data[{key!r}]", value)
            _check_finite(f"Event.data[{key!r}]", arr)
            data[key] = arr
        object.__setattr__(self, "data", MappingProxyType(data))

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Event):
            return NotImplemented
        return (
            self.kind == other.kind
            and self.t == other.t
            and self.contacts == other.contacts
            and _same_arrays(self.data, other.data)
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
            raise TrajectoryError(f"Cyclic.mirror must be True or False, got {_short(self.mirror)}")
        object.__setattr__(self, "mirror", bool(self.mirror))
        object.__setattr__(self, "advance_x", _check_scalar("Cyclic.advance_x", self.advance_x))


@dataclasses.dataclass(frozen=True, kw_only=True)
class Provenance:
    """Where a trajectory comes from.

    Attributes:
        generator: name of the generator or importer, e.g. ``"ballistic"``, ``"import_csv"``.
        parameters: its parameters (JSON data, stored read-only).
        costs: cost values by name, e.g. ``{"W": ..., "J": ..., "C_Gamma": ...}``.
        solver: solver status and report (JSON data, stored read-only).
        gaitsim_version: the gaitsim version that created the trajectory.
    """

    generator: str
    parameters: Mapping[str, Any] = dataclasses.field(default_factory=dict)
    costs: Mapping[str, float] = dataclasses.field(default_factory=dict)
    solver: Mapping[str, Any] = dataclasses.field(default_factory=dict)
    gaitsim_version: str = dataclasses.field(default_factory=_gaitsim_version)

    def __post_init__(self) -> None:
        if not isinstance(self.generator, str) or not self.generator:
            raise TrajectoryError(
                f"provenance.generator must be a non-empty string, got {_short(self.generator)}"
            )
        if not isinstance(self.gaitsim_version, str):
            raise TrajectoryError(
                f"provenance.gaitsim_version must be a string, got {_short(self.gaitsim_version)}"
            )
        for name in ("parameters", "solver"):
            value = getattr(self, name)
            if not isinstance(value, Mapping):
                raise TrajectoryError(f"provenance.{name} must be a mapping, got {_short(value)}")
            object.__setattr__(self, name, _freeze(_json_value(f"provenance.{name}", value)))
        if not isinstance(self.costs, Mapping):
            raise TrajectoryError(f"provenance.costs must be a mapping, got {_short(self.costs)}")
        costs = {}
        for key, value in self.costs.items():
            if not isinstance(key, str):
                raise TrajectoryError(f"provenance.costs keys must be strings, got {_short(key)}")
            costs[key] = _check_scalar(f"provenance.costs[{key!r}]", value)
        object.__setattr__(self, "costs", MappingProxyType(costs))

    def __reduce__(self) -> tuple[Any, ...]:
        return (_provenance_from_json, (self.to_json(),))

    def to_json(self) -> dict[str, Any]:
        """Returns the provenance as header JSON data."""
        return {
            "generator": self.generator,
            "parameters": _thaw(self.parameters),
            "costs": dict(self.costs),
            "solver": _thaw(self.solver),
            "gaitsim_version": self.gaitsim_version,
        }


def _provenance_from_json(data: Mapping[str, Any]) -> Provenance:
    return Provenance(**data)


def _default_provenance() -> Provenance:
    return Provenance(generator="unspecified")


# --- the trajectory -----------------------------------------------------------------------------
@dataclasses.dataclass(frozen=True, eq=False, repr=False, kw_only=True)
class GaitTrajectory:
    """A reference gait for one model: samples, phase schedule, events, relabelling, provenance.

    All arrays are stored as read-only float64 copies. Override fields with
    `dataclasses.replace` (the result is validated again).

    Attributes:
        model: model id, e.g. ``"aoustin7"`` (see `gaitsim.models.model_names`).
        variant: `gaitsim.models.load_model` options, e.g. ``{"arms": "passive", "k": 4.8}``;
            stored as the model normalises them (read-only).
        joint_names: MuJoCo joint names; must equal the model's ``qpos`` order.
        t: sample times (N,), s, strictly increasing, N >= 2.
        qpos: positions (N, nq), MuJoCo coordinates (m, rad).
        qvel: velocities (N, nv).
        qacc: accelerations (N, nv).
        ctrl: reference actuator torques (N, nu), N*m (zeros for ballistic phases).
        phases: the schedule; consecutive phases share their boundary, the first starts at
            ``t[0]`` and the last ends at ``t[-1]``. Single support holds contacts of one
            foot, double support contacts of both.
        events: events in time order, each inside ``[t[0], t[-1]]``.
        contact_forces: optional reference contact force per contact site, (N, 2)
            [tangential x, normal z] in N, or None.
        cyclic: how steps chain (see `step`), or None for a single step.
        provenance: generator, parameters, costs, solver report, gaitsim version.

    Raises:
        TrajectoryError: on construction, when any field fails validation.
    """

    model: str
    variant: Mapping[str, Any] = dataclasses.field(default_factory=dict)
    joint_names: tuple[str, ...]
    t: np.ndarray
    qpos: np.ndarray
    qvel: np.ndarray
    qacc: np.ndarray
    ctrl: np.ndarray
    phases: tuple[Phase, ...]
    events: tuple[Event, ...] = ()
    contact_forces: Mapping[str, np.ndarray] | None = None
    cyclic: Cyclic | None = None
    provenance: Provenance = dataclasses.field(default_factory=_default_provenance)

    def __post_init__(self) -> None:
        info = _model_info(self.model, self.variant)
        set_ = functools.partial(object.__setattr__, self)
        set_("variant", info.variant)
        joint_names = _check_names("joint_names", self.joint_names)
        if joint_names != info.joint_names:
            raise TrajectoryError(
                f"joint_names must equal the qpos order of model {info.name!r}"
                f" {list(info.joint_names)}, got {list(joint_names)}"
            )
        set_("joint_names", joint_names)
        t = _as_array("t", self.t)
        _check_time(t)
        set_("t", t)
        n = t.shape[0]
        for name, ncols, what, columns in (
            ("qpos", info.nq, "nq", info.joint_names),
            ("qvel", info.nq, "nv", info.joint_names),
            ("qacc", info.nq, "nv", info.joint_names),
            ("ctrl", info.nu, "nu", info.actuator_names),
        ):
            arr = _as_array(name, getattr(self, name))
            _check_samples(name, arr, n, ncols, what, info.name)
            _check_finite(name, arr, columns)
            set_(name, arr)
        set_("contact_forces", self._checked_forces(info, n))
        set_("phases", self._checked_phases(info))
        set_("events", self._checked_events(info))
        if self.cyclic is not None and not isinstance(self.cyclic, Cyclic):
            raise TrajectoryError(f"cyclic must be a Cyclic or None, got {_short(self.cyclic)}")
        if not isinstance(self.provenance, Provenance):
            raise TrajectoryError(f"provenance must be a Provenance, got {_short(self.provenance)}")

    # validation helpers (run on construction) ---------------------------------------------------
    def _check_site(self, field: str, site: str, info: _ModelInfo) -> None:
        if site not in info.foot_of:
            raise TrajectoryError(
                f"{field} has unknown contact site {site!r} for model {info.name!r};"
                f" available: {list(info.sites)}"
            )

    def _checked_forces(self, info: _ModelInfo, n: int) -> Mapping[str, np.ndarray] | None:
        forces = self.contact_forces
        if forces is None:
            return None
        if not isinstance(forces, Mapping):
            raise TrajectoryError(
                f"contact_forces must be a mapping of site -> (N, 2) array or None,"
                f" got {_short(forces)}"
            )
        out = {}
        for site, value in forces.items():
            if not isinstance(site, str):
                raise TrajectoryError(f"contact_forces keys must be site names, got {_short(site)}")
            self._check_site("contact_forces", site, info)
            name = f"contact_forces[{site!r}]"
            arr = _as_array(name, value)
            if arr.shape != (n, 2):
                raise TrajectoryError(
                    f"{name} must have shape (N, 2) = ({n}, 2) [tangential x, normal z],"
                    f" got {arr.shape}"
                )
            _check_finite(name, arr, CONTACT_FORCE_COMPONENTS)
            out[site] = arr
        if not out:
            return None
        return MappingProxyType({s: out[s] for s in info.sites if s in out})

    def _checked_phases(self, info: _ModelInfo) -> tuple[Phase, ...]:
        if isinstance(self.phases, str | bytes) or not isinstance(self.phases, Sequence):
            raise TrajectoryError(
                f"phases must be a sequence of Phase(t0, t1, kind, contacts), got"
                f" {_short(self.phases)}"
            )
        phases = []
        for i, phase in enumerate(self.phases):
            if not isinstance(phase, Phase):
                if isinstance(phase, Sequence) and not isinstance(phase, str) and len(phase) == 4:
                    try:
                        phase = Phase(*phase)
                    except TrajectoryError as exc:
                        raise TrajectoryError(f"phases[{i}]: {exc}") from None
                else:
                    raise TrajectoryError(
                        f"phases[{i}] must be a Phase(t0, t1, kind, contacts), got {_short(phase)}"
                    )
            phases.append(phase)
        t0, t1 = float(self.t[0]), float(self.t[-1])
        if not phases:
            raise TrajectoryError(
                f"phases must not be empty; expected a schedule covering t = [{_num(t0)},"
                f" {_num(t1)}]"
            )
        if phases[0].t0 != t0:
            raise TrajectoryError(
                f"phases[0].t0 must equal t[0] = {_num(t0)}, got {_num(phases[0].t0)}"
            )
        for i in range(1, len(phases)):
            if phases[i].t0 != phases[i - 1].t1:
                gap = "gap" if phases[i].t0 > phases[i - 1].t1 else "overlap"
                raise TrajectoryError(
                    f"phases[{i}].t0 must equal phases[{i - 1}].t1 = {_num(phases[i - 1].t1)}"
                    f" (no gap or overlap), got {_num(phases[i].t0)} ({gap})"
                )
        if phases[-1].t1 != t1:
            raise TrajectoryError(
                f"phases[{len(phases) - 1}].t1 must equal t[-1] = {_num(t1)},"
                f" got {_num(phases[-1].t1)}"
            )
        for i, phase in enumerate(phases):
            for site in phase.contacts:
                self._check_site(f"phases[{i}].contacts", site, info)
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

    def _checked_events(self, info: _ModelInfo) -> tuple[Event, ...]:
        if isinstance(self.events, str | bytes) or not isinstance(self.events, Sequence):
            raise TrajectoryError(f"events must be a sequence of Event, got {_short(self.events)}")
        t0, t1 = float(self.t[0]), float(self.t[-1])
        events = tuple(self.events)
        for i, event in enumerate(events):
            if not isinstance(event, Event):
                raise TrajectoryError(f"events[{i}] must be an Event, got {_short(event)}")
            if not t0 <= event.t <= t1:
                raise TrajectoryError(
                    f"events[{i}].t must lie in [t[0], t[-1]] = [{_num(t0)}, {_num(t1)}],"
                    f" got {_num(event.t)}"
                )
            if i and event.t < events[i - 1].t:
                raise TrajectoryError(
                    f"events must be in time order, got events[{i}].t = {_num(event.t)}"
                    f" < events[{i - 1}].t = {_num(events[i - 1].t)}"
                )
            for site in event.contacts:
                self._check_site(f"events[{i}].contacts", site, info)
            for key, arr in event.data.items():
                name = f"events[{i}].data[{key!r}]"
                if key in _QVEL_KEYS:
                    expected, what = (info.nq,), "nv"
                elif key in _CTRL_KEYS:
                    expected, what = (info.nu,), "nu"
                elif key.startswith(_IMPULSE_PREFIX):
                    self._check_site(name, key[len(_IMPULSE_PREFIX) :], info)
                    expected, what = (2,), "[tangential x, normal z]"
                else:
                    continue
                if arr.shape != expected:
                    raise TrajectoryError(
                        f"{name} must have shape {expected} ({what}) for model {info.name!r},"
                        f" got {arr.shape}"
                    )
        return events

    # derived quantities -------------------------------------------------------------------------
    @property
    def _info(self) -> _ModelInfo:
        return _model_info(self.model, self.variant)  # memoised: names and sizes of the model

    @property
    def n_samples(self) -> int:
        """Number of samples N."""
        return int(self.t.shape[0])

    @property
    def duration(self) -> float:
        """Time span ``t[-1] - t[0]``, s."""
        return float(self.t[-1] - self.t[0])

    @property
    def nq(self) -> int:
        """Number of position coordinates of the model (= nv)."""
        return self.qpos.shape[1]

    @property
    def nu(self) -> int:
        """Number of actuators of the model."""
        return self.ctrl.shape[1]

    @property
    def actuator_names(self) -> tuple[str, ...]:
        """The model's actuator names in ``ctrl`` order."""
        return self._info.actuator_names

    def phase_at(self, time: float) -> Phase:
        """Returns the phase holding at ``time`` (a boundary belongs to the phase it starts).

        Raises:
            TrajectoryError: ``time`` lies outside ``[t[0], t[-1]]``.
        """
        time = _check_scalar("time", time)
        if not self.t[0] <= time <= self.t[-1]:
            raise TrajectoryError(
                f"time must lie in [t[0], t[-1]] = [{_num(self.t[0])}, {_num(self.t[-1])}],"
                f" got {_num(time)}"
            )
        i = bisect.bisect_right([p.t0 for p in self.phases], time) - 1
        return self.phases[i]

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, GaitTrajectory):
            return NotImplemented
        return (
            self.model == other.model
            and dict(self.variant) == dict(other.variant)
            and self.joint_names == other.joint_names
            and all(_same_array(getattr(self, k), getattr(other, k)) for k in _CORE_ARRAYS)
            and self.phases == other.phases
            and self.events == other.events
            and _same_arrays(self.contact_forces, other.contact_forces)
            and self.cyclic == other.cyclic
            and self.provenance == other.provenance
        )

    __hash__ = None  # type: ignore[assignment]

    def __reduce__(self) -> tuple[Any, ...]:
        # pickled as the header and arrays the .npz file stores, validated again on unpickling
        return (_from_header, (self.header(), self.arrays()))

    def __repr__(self) -> str:
        variant = ",".join(f"{k}={v}" for k, v in self.variant.items())
        return (
            f"GaitTrajectory(model={self.model!r}, variant={{{variant}}}, N={self.n_samples},"
            f" t=[{_num(self.t[0])}, {_num(self.t[-1])}], phases={len(self.phases)},"
            f" events={len(self.events)}, generator={self.provenance.generator!r})"
        )

    # constructors -------------------------------------------------------------------------------
    @classmethod
    def from_biped(
        cls,
        biped: models.Biped,
        *,
        t: np.ndarray,
        qpos: np.ndarray,
        qvel: np.ndarray,
        qacc: np.ndarray,
        phases: Sequence[Phase],
        ctrl: np.ndarray | None = None,
        events: Sequence[Event] = (),
        contact_forces: Mapping[str, np.ndarray] | None = None,
        cyclic: Cyclic | None = None,
        provenance: Provenance | None = None,
    ) -> GaitTrajectory:
        """Builds a trajectory for a loaded model, taking model, variant and joints from it.

        Args:
            biped: the model (from `gaitsim.models.load_model`).
            t: sample times (N,), s.
            qpos: positions (N, nq).
            qvel: velocities (N, nv).
            qacc: accelerations (N, nv).
            phases: the phase schedule.
            ctrl: reference torques (N, nu); None means zeros.
            events: events in time order.
            contact_forces: optional site -> (N, 2) reference forces, N.
            cyclic: step relabelling, or None.
            provenance: where it comes from; None records generator ``"unspecified"``.

        Returns:
            The validated trajectory.

        Raises:
            TrajectoryError: any field fails validation.
        """
        n = int(np.shape(t)[0]) if np.ndim(t) else 0
        return cls(
            model=biped.name,
            variant=dict(biped.variant),
            joint_names=biped.joint_names,
            t=t,
            qpos=qpos,
            qvel=qvel,
            qacc=qacc,
            ctrl=np.zeros((n, biped.nu)) if ctrl is None else ctrl,
            phases=tuple(phases),
            events=tuple(events),
            contact_forces=contact_forces,
            cyclic=cyclic,
            provenance=provenance or _default_provenance(),
        )

    # cyclic chaining ----------------------------------------------------------------------------
    def step(self, k: int, biped: models.Biped | None = None) -> GaitTrajectory:
        """Returns step ``k`` of the cyclic gait (step 0 is this trajectory).

        Step k + 1 is step k with left and right swapped (`Biped.mirror` on ``qpos``, ``qvel``,
        ``qacc`` and the ``qvel_*`` event arrays, `Biped.mirror_ctrl` on ``ctrl`` and ``I_*``,
        contact sites ``left_*`` <-> ``right_*`` in phases, events, contact forces and
        ``impulse_<site>`` keys) when ``cyclic.mirror``, ``rootx`` advanced by
        ``cyclic.advance_x`` and times shifted by `duration`. Other event arrays are copied
        unchanged.

        Args:
            k: step index, >= 0.
            biped: the loaded model, used for the relabelling; None builds the maps from the
                model the trajectory names.

        Returns:
            The k-th step, with times shifted by ``k * duration``.

        Raises:
            TrajectoryError: no ``cyclic`` relabelling, a bad ``k``, or a ``biped`` of another
                model.
        """
        if isinstance(k, bool) or not isinstance(k, int | np.integer) or k < 0:
            raise TrajectoryError(f"step index k must be an integer >= 0, got {_short(k)}")
        if self.cyclic is None:
            raise TrajectoryError("step(k) needs a cyclic relabelling; this trajectory has None")
        if k == 0:
            return self
        info = self._info
        swap = self.cyclic.mirror and k % 2 == 1
        perm_q, perm_u = info.mirror_q, info.mirror_u  # from Biped.mirror / Biped.mirror_ctrl
        if biped is not None:
            if (
                biped.name != self.model
                or biped.joint_names != self.joint_names
                or biped.actuator_names != info.actuator_names
            ):
                raise TrajectoryError(
                    f"biped must be the trajectory's model {self.model!r} with joints"
                    f" {list(self.joint_names)}, got {biped.name!r} with {list(biped.joint_names)}"
                )
            perm_q, perm_u = biped.mirror_permutation(), biped.mirror_ctrl(np.arange(biped.nu))
        if not swap:
            perm_q, perm_u = np.arange(info.nq), np.arange(info.nu)

        def q_map(a: np.ndarray) -> np.ndarray:
            return a[..., perm_q]

        def u_map(a: np.ndarray) -> np.ndarray:
            return a[..., perm_u]

        def site(name: str) -> str:
            return _swap_side(name) if swap else name

        shift = k * self.duration
        qpos = q_map(self.qpos)
        qpos[:, info.rootx] += k * self.cyclic.advance_x

        def event_data(data: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
            out = {}
            for key, arr in data.items():
                if key in _QVEL_KEYS:
                    out[key] = q_map(arr)
                elif key in _CTRL_KEYS:
                    out[key] = u_map(arr)
                elif key.startswith(_IMPULSE_PREFIX):
                    out[_IMPULSE_PREFIX + site(key[len(_IMPULSE_PREFIX) :])] = arr
                else:
                    out[key] = arr
            return out

        return dataclasses.replace(
            self,
            t=self.t + shift,
            qpos=qpos,
            qvel=q_map(self.qvel),
            qacc=q_map(self.qacc),
            ctrl=u_map(self.ctrl),
            phases=tuple(
                Phase(p.t0 + shift, p.t1 + shift, p.kind, tuple(site(s) for s in p.contacts))
                for p in self.phases
            ),
            events=tuple(
                Event(
                    kind=e.kind,
                    t=e.t + shift,
                    contacts=tuple(site(s) for s in e.contacts),
                    data=event_data(e.data),
                )
                for e in self.events
            ),
            contact_forces=None
            if self.contact_forces is None
            else {site(s): f for s, f in self.contact_forces.items()},
        )

    # storage ------------------------------------------------------------------------------------
    def header(self) -> dict[str, Any]:
        """Returns the JSON header stored in the ``.npz`` file (schema version 1)."""
        return {
            "schema": SCHEMA,
            "schema_version": SCHEMA_VERSION,
            "model": self.model,
            "variant": dict(self.variant),
            "joint_names": list(self.joint_names),
            "actuator_names": list(self._info.actuator_names),
            "phases": [p.to_json() for p in self.phases],
            "events": [
                {"kind": e.kind, "t": e.t, "contacts": list(e.contacts), "data": list(e.data)}
                for e in self.events
            ],
            "contact_force_sites": list(self.contact_forces or {}),
            "cyclic": None
            if self.cyclic is None
            else {"mirror": self.cyclic.mirror, "advance_x": self.cyclic.advance_x},
            "provenance": self.provenance.to_json(),
        }

    def arrays(self) -> dict[str, np.ndarray]:
        """Returns every array stored in the ``.npz`` file except the header, by key."""
        out = {k: getattr(self, k) for k in _CORE_ARRAYS}
        for site, force in (self.contact_forces or {}).items():
            out[_FORCE_PREFIX + site] = force
        for i, event in enumerate(self.events):
            for key, arr in event.data.items():
                out[f"{_EVENT_PREFIX}{i}/{key}"] = arr
        return out

    def save(self, path: str | os.PathLike[str]) -> Path:
        """Writes the trajectory to an ``.npz`` file atomically.

        The file is written to a temporary name in the same folder, flushed to disk and renamed
        over ``path``, so a crash never leaves a truncated file.

        Args:
            path: destination, conventionally ``*.npz`` (no suffix is added).

        Returns:
            The path written.

        Raises:
            TrajectoryError: the destination cannot be written.
        """
        path = Path(path)
        text = json.dumps(self.header(), allow_nan=False, separators=(",", ":"))
        payload = {_HEADER_KEY: np.frombuffer(text.encode("utf-8"), dtype=np.uint8)}
        payload.update(self.arrays())
        try:
            _atomic_write(path, lambda f: np.savez_compressed(f, allow_pickle=False, **payload))
        except OSError as exc:
            raise TrajectoryError(
                f"cannot write trajectory to {str(path)!r}: {exc.strerror or exc}"
            ) from None
        return path

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> GaitTrajectory:
        """Reads and validates a trajectory written by `save`.

        Uses ``np.load(path, allow_pickle=False)`` only; object arrays and pickles are rejected.

        Args:
            path: an ``.npz`` file.

        Returns:
            The trajectory, equal to the one saved.

        Raises:
            TrajectoryError: ``"<path>: <reason>"``, one line, for any unreadable, corrupt or
                invalid file.
        """
        try:
            arrays = _read_npz(Path(path))
            return _from_stored(arrays)
        except TrajectoryError as exc:
            raise TrajectoryError(f"{os.fspath(path)}: {exc}") from None


def _atomic_write(path: Path, write: Callable[[IO[bytes]], None]) -> None:
    """Writes a file via a temporary file in the same folder, fsync and `os.replace`."""
    folder = path.parent
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=folder)
    try:
        with os.fdopen(fd, "wb") as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())
        os.chmod(tmp, _FILE_MODE)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise
    with contextlib.suppress(OSError):  # persist the rename; not every platform allows it
        dir_fd = os.open(folder, os.O_RDONLY)
        try:
            os.fsync(dir_fd)
        finally:
            os.close(dir_fd)


# --- reading ------------------------------------------------------------------------------------
def _peek_member(zf: zipfile.ZipFile, info: zipfile.ZipInfo) -> None:
    """Reads the .npy header of one archive member and rejects objects and impossible sizes."""
    key = info.filename[: -len(".npy")]
    try:
        with zf.open(info) as f:
            version = np.lib.format.read_magic(f)
            if version == (1, 0):
                shape, _, dtype = np.lib.format.read_array_header_1_0(f)
            elif version == (2, 0):
                shape, _, dtype = np.lib.format.read_array_header_2_0(f)
            else:
                raise TrajectoryError(
                    f"array {key!r} uses .npy format version {version}; expected 1.0 or 2.0"
                )
    except TrajectoryError:
        raise
    except Exception as exc:  # zipfile, zlib and numpy raise many types on corrupt input
        raise TrajectoryError(f"array {key!r} is unreadable ({_describe_exception(exc)})") from None
    if dtype.hasobject:
        raise TrajectoryError(
            f"array {key!r} holds Python objects (dtype {dtype}); trajectory files hold only"
            " numeric arrays and are never unpickled"
        )
    nbytes = math.prod(shape) * dtype.itemsize
    if nbytes > info.file_size:
        raise TrajectoryError(
            f"array {key!r} declares shape {shape} of {dtype} ({nbytes} bytes) but its archive"
            f" member holds {info.file_size} bytes"
        )


def _read_npz(path: Path) -> dict[str, np.ndarray]:
    """Returns the arrays of an ``.npz`` file, read without unpickling."""
    try:
        with open(path, "rb") as f:
            magic = f.read(len(_NPY_MAGIC))
    except FileNotFoundError:
        raise TrajectoryError("file not found") from None
    except IsADirectoryError:
        raise TrajectoryError("is a directory, expected an .npz trajectory file") from None
    except OSError as exc:
        raise TrajectoryError(f"cannot read file: {exc.strerror or exc}") from None
    if not magic:
        raise TrajectoryError("file is empty, expected an .npz trajectory archive")
    if magic.startswith(_NPY_MAGIC):
        raise TrajectoryError("is a single .npy array, expected an .npz trajectory archive")
    if not magic.startswith(_ZIP_MAGIC):
        hint = ""
        if path.suffix.lower() in (".csv", ".mat"):
            hint = "; import CSV and .mat gaits with gaitsim.importers ('gaitsim import')"
        raise TrajectoryError(
            f"is not an .npz (zip) archive: starts with {magic[:4]!r}, expected {_ZIP_MAGIC!r}"
            + hint
        )
    try:
        with zipfile.ZipFile(path) as zf:
            infos = zf.infolist()
            names = [i.filename for i in infos]
            for name in names:
                if names.count(name) > 1:
                    raise TrajectoryError(f"archive member {name!r} appears more than once")
                if not name.endswith(".npy"):
                    raise TrajectoryError(f"archive member {name!r} is not an .npy array")
            for info in infos:
                if info.file_size > _MAX_MEMBER_BYTES:
                    raise TrajectoryError(
                        f"array {info.filename[:-4]!r} is {info.file_size} bytes uncompressed;"
                        f" the limit is {_MAX_MEMBER_BYTES}"
                    )
                _peek_member(zf, info)
    except TrajectoryError:
        raise
    except Exception as exc:  # BadZipFile, OSError, EOFError, ValueError, zlib.error, ...
        raise TrajectoryError(
            f"is not a readable .npz archive ({_describe_exception(exc)})"
        ) from None
    out: dict[str, np.ndarray] = {}
    try:
        npz = np.load(path, allow_pickle=False)
    except Exception as exc:
        raise TrajectoryError(
            f"is not a readable .npz archive ({_describe_exception(exc)})"
        ) from None
    with npz:
        for key in npz.files:
            try:
                out[key] = npz[key]
            except Exception as exc:  # CRC, zlib, truncated data, bad .npy header, ...
                raise TrajectoryError(
                    f"array {key!r} is unreadable ({_describe_exception(exc)})"
                ) from None
    return out


def _object(field: str, value: Any, keys: Sequence[str]) -> Mapping[str, Any]:
    """Checks a header JSON object has exactly ``keys``."""
    where = f"header {field}" if field else "header"
    if not isinstance(value, dict):
        raise TrajectoryError(f"{where} must be a JSON object, got {_short(value)}")
    missing = [k for k in keys if k not in value]
    if missing:
        raise TrajectoryError(f"{where} is missing key {missing[0]!r}; expected {list(keys)}")
    unknown = sorted(k for k in value if k not in keys)
    if unknown:
        raise TrajectoryError(f"{where} has unknown key {unknown[0]!r}; expected {list(keys)}")
    return value


def _parse_header(raw: np.ndarray) -> Mapping[str, Any]:
    if raw.dtype != np.uint8 or raw.ndim != 1:
        raise TrajectoryError(
            f"header must be a 1-D uint8 array of UTF-8 JSON, got dtype {raw.dtype}"
            f" shape {raw.shape}"
        )
    try:
        text = raw.tobytes().decode("utf-8")
    except UnicodeDecodeError as exc:
        raise TrajectoryError(
            f"header is not UTF-8 text ({exc.reason} at byte {exc.start})"
        ) from None

    def reject(constant: str) -> Any:
        raise TrajectoryError(f"header is not valid JSON: {constant} is not allowed")

    try:
        header = json.loads(text, parse_constant=reject)
    except TrajectoryError:
        raise
    except json.JSONDecodeError as exc:
        raise TrajectoryError(
            f"header is not valid JSON ({exc.msg}: line {exc.lineno} column {exc.colno})"
        ) from None
    except (ValueError, RecursionError) as exc:
        raise TrajectoryError(f"header is not valid JSON ({_describe_exception(exc)})") from None
    if not isinstance(header, dict):
        raise TrajectoryError(f"header must be a JSON object, got {type(header).__name__}")
    if header.get("schema") != SCHEMA:
        got = _short(header["schema"]) if "schema" in header else "no schema key"
        raise TrajectoryError(f"header schema must be {SCHEMA!r}, got {got}")
    version = header.get("schema_version")
    if type(version) is not int or version != SCHEMA_VERSION:
        got = _short(version) if "schema_version" in header else "no schema_version key"
        hint = "; upgrade gaitsim to read it" if isinstance(version, int) and version > 1 else ""
        raise TrajectoryError(f"header schema_version must be {SCHEMA_VERSION}, got {got}{hint}")
    return _object("", header, _HEADER_KEYS)


def _from_stored(arrays: dict[str, np.ndarray]) -> GaitTrajectory:
    """Builds a trajectory from the arrays of an ``.npz`` file (header included)."""
    if _HEADER_KEY not in arrays:
        raise TrajectoryError(
            f"has no {_HEADER_KEY!r} array, so it is not a gaitsim trajectory file"
            f" (expected a JSON header with schema {SCHEMA!r})"
        )
    header = _parse_header(arrays.pop(_HEADER_KEY))
    return _from_header(header, arrays)


def _from_header(header: Mapping[str, Any], arrays: Mapping[str, np.ndarray]) -> GaitTrajectory:
    """Builds a trajectory from a parsed header and its arrays (also unpickles)."""
    joint_names = _header_names("joint_names", header["joint_names"])
    actuator_names = _header_names("actuator_names", header["actuator_names"])
    sites = _header_names("contact_force_sites", header["contact_force_sites"])
    phases_json = header["phases"]
    if not isinstance(phases_json, list):
        raise TrajectoryError(f"header phases must be a list, got {_short(phases_json)}")
    phases = []
    for i, item in enumerate(phases_json):
        item = _object(f"phases[{i}]", item, ("t0", "t1", "kind", "contacts"))
        try:
            phases.append(Phase(item["t0"], item["t1"], item["kind"], item["contacts"]))
        except TrajectoryError as exc:
            raise TrajectoryError(f"header phases[{i}]: {exc}") from None
    events_json = header["events"]
    if not isinstance(events_json, list):
        raise TrajectoryError(f"header events must be a list, got {_short(events_json)}")
    expected = set(_CORE_ARRAYS) | {_FORCE_PREFIX + s for s in sites}
    events = []
    for i, item in enumerate(events_json):
        item = _object(f"events[{i}]", item, ("kind", "t", "contacts", "data"))
        keys = _header_names(f"events[{i}].data", item["data"])
        names = {key: f"{_EVENT_PREFIX}{i}/{key}" for key in keys}
        expected |= set(names.values())
        missing = [n for n in names.values() if n not in arrays]
        if missing:
            raise TrajectoryError(f"missing array {missing[0]!r} (declared by the header)")
        try:
            events.append(
                Event(
                    kind=item["kind"],
                    t=item["t"],
                    contacts=item["contacts"],
                    data={key: _stored(arrays, name) for key, name in names.items()},
                )
            )
        except TrajectoryError as exc:
            raise TrajectoryError(f"header events[{i}]: {exc}") from None
    for key in [*_CORE_ARRAYS, *(_FORCE_PREFIX + s for s in sites)]:
        if key not in arrays:
            raise TrajectoryError(f"missing array {key!r}")
    unexpected = sorted(set(arrays) - expected)
    if unexpected:
        raise TrajectoryError(
            f"unexpected array {unexpected[0]!r}; the header declares {_short(sorted(expected))}"
        )
    cyclic_json = header["cyclic"]
    cyclic = None
    if cyclic_json is not None:
        cyclic_json = _object("cyclic", cyclic_json, ("mirror", "advance_x"))
        cyclic = Cyclic(mirror=cyclic_json["mirror"], advance_x=cyclic_json["advance_x"])
    prov = _object(
        "provenance",
        header["provenance"],
        ("generator", "parameters", "costs", "solver", "gaitsim_version"),
    )
    traj = GaitTrajectory(
        model=header["model"],
        variant=header["variant"],
        joint_names=joint_names,
        t=_stored(arrays, "t"),
        qpos=_stored(arrays, "qpos"),
        qvel=_stored(arrays, "qvel"),
        qacc=_stored(arrays, "qacc"),
        ctrl=_stored(arrays, "ctrl"),
        phases=tuple(phases),
        events=tuple(events),
        contact_forces={s: _stored(arrays, _FORCE_PREFIX + s) for s in sites} or None,
        cyclic=cyclic,
        provenance=Provenance(**prov),
    )
    if actuator_names != traj.actuator_names:
        raise TrajectoryError(
            f"header actuator_names must equal the ctrl order of model {traj.model!r}"
            f" {list(traj.actuator_names)}, got {list(actuator_names)}"
        )
    return traj


def _header_names(field: str, value: Any) -> tuple[str, ...]:
    if not isinstance(value, list):
        raise TrajectoryError(f"header {field} must be a list of names, got {_short(value)}")
    return _check_names(f"header {field}", value)


def _stored(arrays: Mapping[str, np.ndarray], key: str) -> np.ndarray:
    """Returns a stored array, which must be float64."""
    arr = arrays[key]
    if arr.dtype != np.float64:
        raise TrajectoryError(f"array {key!r} must be float64, got {arr.dtype}")
    return arr
