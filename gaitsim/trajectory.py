"""The trajectory contract: `GaitTrajectory`, its phase schedule, events and relabelling.

A `GaitTrajectory` is the one object gait generators and importers hand to the physics replay.
It is a frozen dataclass validated on construction against the MuJoCo model it names: every
array has the model's shape and is finite, time increases strictly, the phase schedule covers
the time span exactly, events lie inside it and every contact site exists. A violation raises
`TrajectoryError` with a one-line message naming the field, expected versus got.

This module is the public contract: `GaitTrajectory` and the parts it is made of (`Phase`,
`Event`, `Cyclic`, `Provenance`, defined in `gaitsim.trajectory_parts`), the schema constants and
the mapping between a trajectory and the header and arrays of its file. Storage is one ``.npz``
archive with a versioned JSON header (format and reader in `gaitsim.storage`); `save` writes it
atomically and `load` reproduces the saved trajectory exactly (bitwise arrays, equal metadata).
The validators live in `gaitsim.trajectory_checks`.

Modules, lowest first (no import cycles, lazy ones included): `trajectory_checks`; above it
`trajectory_parts` and `storage` (the file format, which knows no classes); `trajectory` on top.
"""

from __future__ import annotations

import bisect
import dataclasses
import functools
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from gaitsim import models, storage, user_mjcf
from gaitsim.errors import TrajectoryError
from gaitsim.storage import (
    CORE_ARRAYS,
    EVENT_PREFIX,
    FORCE_PREFIX,
    SCHEMA,
    SCHEMA_VERSION,
    header_object,
)
from gaitsim.trajectory_checks import (
    ModelInfo,
    as_array,
    check_finite,
    check_names,
    check_samples,
    check_scalar,
    check_time,
    fmt_num,
    model_info,
    same_array,
    same_arrays,
    short,
    swap_side,
)
from gaitsim.trajectory_parts import (
    CONTACT_FORCE_COMPONENTS,
    CTRL_KEYS,
    EVENT_KINDS,
    IMPULSE_PREFIX,
    PHASE_KINDS,
    QVEL_KEYS,
    Cyclic,
    Event,
    Phase,
    Provenance,
    checked_events,
    checked_forces,
    checked_phases,
    default_provenance,
)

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
    provenance: Provenance = dataclasses.field(default_factory=default_provenance)

    def __post_init__(self) -> None:
        info = model_info(self.model, self.variant)
        set_ = functools.partial(object.__setattr__, self)
        set_("variant", info.variant)
        joint_names = check_names("joint_names", self.joint_names)
        if joint_names != info.joint_names:
            raise TrajectoryError(
                f"joint_names must equal the qpos order of model {info.name!r}"
                f" {list(info.joint_names)}, got {list(joint_names)}"
            )
        set_("joint_names", joint_names)
        t = as_array("t", self.t)
        check_time(t)
        set_("t", t)
        n = t.shape[0]
        for name, ncols, what, columns in (
            ("qpos", info.nq, "nq", info.joint_names),
            ("qvel", info.nq, "nv", info.joint_names),
            ("qacc", info.nq, "nv", info.joint_names),
            ("ctrl", info.nu, "nu", info.actuator_names),
        ):
            arr = as_array(name, getattr(self, name))
            check_samples(name, arr, n, ncols, what, info.name)
            check_finite(name, arr, columns)
            set_(name, arr)
        set_("contact_forces", checked_forces(self.contact_forces, info, n))
        set_("phases", checked_phases(self.phases, t, info))
        set_("events", checked_events(self.events, t, info))
        if self.cyclic is not None and not isinstance(self.cyclic, Cyclic):
            raise TrajectoryError(f"cyclic must be a Cyclic or None, got {short(self.cyclic)}")
        if not isinstance(self.provenance, Provenance):
            raise TrajectoryError(f"provenance must be a Provenance, got {short(self.provenance)}")

    # derived quantities -------------------------------------------------------------------------
    @property
    def _info(self) -> ModelInfo:
        return model_info(self.model, self.variant)  # memoised: names and sizes of the model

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
        time = check_scalar("time", time)
        if not self.t[0] <= time <= self.t[-1]:
            raise TrajectoryError(
                f"time must lie in [t[0], t[-1]] = [{fmt_num(self.t[0])}, {fmt_num(self.t[-1])}],"
                f" got {fmt_num(time)}"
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
            and all(same_array(getattr(self, k), getattr(other, k)) for k in CORE_ARRAYS)
            and self.phases == other.phases
            and self.events == other.events
            and same_arrays(self.contact_forces, other.contact_forces)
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
            f" t=[{fmt_num(self.t[0])}, {fmt_num(self.t[-1])}], phases={len(self.phases)},"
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
            provenance=provenance or default_provenance(),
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
            raise TrajectoryError(f"step index k must be an integer >= 0, got {short(k)}")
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
            return swap_side(name) if swap else name

        shift = k * self.duration
        qpos = q_map(self.qpos)
        qpos[:, info.rootx] += k * self.cyclic.advance_x

        def event_data(data: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
            out = {}
            for key, arr in data.items():
                if key in QVEL_KEYS:
                    out[key] = q_map(arr)
                elif key in CTRL_KEYS:
                    out[key] = u_map(arr)
                elif key.startswith(IMPULSE_PREFIX):
                    out[IMPULSE_PREFIX + site(key[len(IMPULSE_PREFIX) :])] = arr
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
        out = {k: getattr(self, k) for k in CORE_ARRAYS}
        for site, force in (self.contact_forces or {}).items():
            out[FORCE_PREFIX + site] = force
        for i, event in enumerate(self.events):
            for key, arr in event.data.items():
                out[f"{EVENT_PREFIX}{i}/{key}"] = arr
        return out

    def save(self, path: str | os.PathLike[str]) -> Path:
        """Writes the trajectory to an ``.npz`` file atomically (`gaitsim.storage.write_npz`).

        The file is written to a temporary name in the same folder, flushed to disk and renamed
        over ``path``, so a crash never leaves a truncated file.

        Args:
            path: destination, conventionally ``*.npz`` (no suffix is added).

        Returns:
            The path written.

        Raises:
            TrajectoryError: the destination cannot be written.
        """
        return storage.write_npz(Path(path), self.header(), self.arrays())

    @classmethod
    def load(
        cls, path: str | os.PathLike[str], *, mjcf: str | os.PathLike[str] | None = None
    ) -> GaitTrajectory:
        """Reads and validates a trajectory written by `save`.

        Uses ``np.load(path, allow_pickle=False)`` only; object arrays and pickles are rejected.
        A gait of a user MJCF model is checked against the file it records, which must still
        have the recorded content hash.

        Args:
            path: an ``.npz`` file.
            mjcf: where the gait's user MJCF model is now (CLI ``--mjcf``), instead of the path
                it records; its content hash must still be the recorded one.

        Returns:
            The trajectory, equal to the one saved.

        Raises:
            TrajectoryError: ``"<path>: <reason>"``, one line, for any unreadable, corrupt or
                invalid file.
        """
        try:
            header, arrays = storage.split_header(storage.read_npz(Path(path)))
            if mjcf is not None:
                header = _moved_model(header, mjcf)
            return _from_header(header, arrays)
        except TrajectoryError as exc:
            raise TrajectoryError(f"{os.fspath(path)}: {exc}") from None


# --- from a header and its arrays ---------------------------------------------------------------
def _moved_model(header: Mapping[str, Any], mjcf: str | os.PathLike[str]) -> dict[str, Any]:
    """The header with its user MJCF model read from ``mjcf`` (`GaitTrajectory.load`)."""
    if header.get("model") != user_mjcf.USER_MODEL:
        raise TrajectoryError(
            f"--mjcf: the gait is of the bundled model {short(header.get('model'))}, not of a user"
            " MJCF model; leave --mjcf out"
        )
    variant = header.get("variant")
    if not isinstance(variant, Mapping):
        raise TrajectoryError(f"header variant must be a mapping, got {short(variant)}")
    return {**header, "variant": {**variant, "path": os.fspath(Path(mjcf).expanduser().resolve())}}


def _from_header(header: Mapping[str, Any], arrays: Mapping[str, np.ndarray]) -> GaitTrajectory:
    """Builds a trajectory from a parsed header and its arrays (also unpickles)."""
    joint_names = _header_names("joint_names", header["joint_names"])
    actuator_names = _header_names("actuator_names", header["actuator_names"])
    sites = _header_names("contact_force_sites", header["contact_force_sites"])
    phases_json = header["phases"]
    if not isinstance(phases_json, list):
        raise TrajectoryError(f"header phases must be a list, got {short(phases_json)}")
    phases = []
    for i, item in enumerate(phases_json):
        item = header_object(f"phases[{i}]", item, ("t0", "t1", "kind", "contacts"))
        try:
            phases.append(Phase(item["t0"], item["t1"], item["kind"], item["contacts"]))
        except TrajectoryError as exc:
            raise TrajectoryError(f"header phases[{i}]: {exc}") from None
    events_json = header["events"]
    if not isinstance(events_json, list):
        raise TrajectoryError(f"header events must be a list, got {short(events_json)}")
    expected = set(CORE_ARRAYS) | {FORCE_PREFIX + s for s in sites}
    events = []
    for i, item in enumerate(events_json):
        item = header_object(f"events[{i}]", item, ("kind", "t", "contacts", "data"))
        keys = _header_names(f"events[{i}].data", item["data"])
        names = {key: f"{EVENT_PREFIX}{i}/{key}" for key in keys}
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
    for key in [*CORE_ARRAYS, *(FORCE_PREFIX + s for s in sites)]:
        if key not in arrays:
            raise TrajectoryError(f"missing array {key!r}")
    unexpected = sorted(set(arrays) - expected)
    if unexpected:
        raise TrajectoryError(
            f"unexpected array {unexpected[0]!r}; the header declares {short(sorted(expected))}"
        )
    cyclic_json = header["cyclic"]
    cyclic = None
    if cyclic_json is not None:
        cyclic_json = header_object("cyclic", cyclic_json, ("mirror", "advance_x"))
        cyclic = Cyclic(mirror=cyclic_json["mirror"], advance_x=cyclic_json["advance_x"])
    prov = header_object(
        "provenance",
        header["provenance"],
        ("generator", "parameters", "costs", "solver", "gaitsim_version"),
        optional=("mujoco_version",),  # absent in files written before 0.4.0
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
        contact_forces={s: _stored(arrays, FORCE_PREFIX + s) for s in sites} or None,
        cyclic=cyclic,
        provenance=Provenance(**{"mujoco_version": "", **prov}),
    )
    if actuator_names != traj.actuator_names:
        raise TrajectoryError(
            f"header actuator_names must equal the ctrl order of model {traj.model!r}"
            f" {list(traj.actuator_names)}, got {list(actuator_names)}"
        )
    return traj


def _header_names(field: str, value: Any) -> tuple[str, ...]:
    """Returns a header list of distinct names as a tuple."""
    if not isinstance(value, list):
        raise TrajectoryError(f"header {field} must be a list of names, got {short(value)}")
    return check_names(f"header {field}", value)


def _stored(arrays: Mapping[str, np.ndarray], key: str) -> np.ndarray:
    """Returns a stored array, which must be float64."""
    arr = arrays[key]
    if arr.dtype != np.float64:
        raise TrajectoryError(f"array {key!r} must be float64, got {arr.dtype}")
    return arr
