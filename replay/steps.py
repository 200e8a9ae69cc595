"""What the replay engine needs of each chained step of a reference gait.

`StepInfo` holds one step's reference (its table, phase variable, reset event and passive impact)
with elementwise arithmetic on stacks of states, so each copy of `replay.engine` gets the same
values whatever the number of copies.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import Any

import numpy as np

from gaitsim import models
from gaitsim.errors import TrajectoryError
from gaitsim.trajectory import GaitTrajectory
from replay import kernels
from replay.controller import _dot_sparse

__all__ = ["Impact", "StepInfo", "phase_variable", "touches"]


@dataclasses.dataclass(frozen=True)
class StepInfo:
    """What the replay needs of step k's reference .

    Its arithmetic on states is elementwise (the sums in a fixed order), so each row of a stack
    of states gets the same values whatever the stack's size.
    """

    ref: GaitTrajectory
    duration: float
    phase: Any  # the single phase of the step, or None
    landing: str | None  # the contact that lands at the impulsive reset, or None
    hind: str | None  # the contact that takes off there
    event: Any
    row: np.ndarray | None  # phase variable s = row . qpos, or None for the time clock
    s_ref: np.ndarray
    t_rel: np.ndarray  # reference sample times from the step's start
    table: np.ndarray  # reference (qpos | qvel | qacc) per sample
    row_terms: list  # the nonzero (index, coefficient) of row
    impact: Impact | None = None  # a passive impact within the step
    foothold: tuple = ()  # (site id of the stance point held over the step, its reference x)
    x_index: int = -1  # the qpos index of the root's horizontal position
    _ctrl: np.ndarray | None = None  # the reference torques, contiguous

    @classmethod
    def make(cls, trajectory: GaitTrajectory, k: int, biped: models.Biped, clock: str) -> StepInfo:
        """Step ``k`` of ``trajectory`` (relabelled by its cyclic map for k > 0) under ``clock``."""
        ref = trajectory.step(k, biped) if k else trajectory
        resets_ev = [e for e in ref.events if e.kind == "impulsive_reset"]
        event = resets_ev[0] if resets_ev else None
        landing = event.contacts[0] if event is not None else None
        hind = [c for c in event.contacts if c != landing][0] if event is not None else None
        row, s_ref = phase_variable(biped, ref, clock)
        phase = ref.phases[0] if len(ref.phases) == 1 else None
        terms = [] if row is None else [(int(j), float(row[j])) for j in np.flatnonzero(row)]
        table = np.concatenate([ref.qpos, ref.qvel, ref.qacc], axis=1)
        return cls(
            ref,
            ref.duration,
            phase,
            landing,
            hind,
            event,
            row,
            s_ref,
            ref.t - ref.t[0],
            table,
            terms,
            Impact.find(ref),
            _ctrl=np.ascontiguousarray(ref.ctrl, float),
            foothold=_foothold(biped, ref),
            x_index=biped.root_index("x"),
        )

    def reference_time(self, qpos: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """The reference time (n,) of states ``qpos`` (n, nq) reached ``tau`` (n,) into the step."""
        if self.row is None:
            return np.asarray(tau, float)
        return np.interp(_dot_sparse(qpos, self.row_terms), self.s_ref, self.t_rel)

    def lookup(self, qpos: np.ndarray, tau: np.ndarray) -> tuple[np.ndarray, ...]:
        """The reference at the clock of states ``qpos`` (n, nq) reached ``tau`` (n,) into the step.

        Returns (qpos, qvel, qacc) (n, nq) each and the torques (n, nu): `reference_time`,
        `interp` and `ctrl` in one compiled pass (`replay.kernels.reference_rows`).
        """
        n, nq = qpos.shape[0], self.ref.qpos.shape[1]
        x = np.empty((n, self.table.shape[1]))
        u = np.empty((n, self.ref.ctrl.shape[1]))
        kernels.reference_rows(
            *self.kernel_reference(), np.arange(n), qpos, np.asarray(tau, float), x, u
        )
        return x[:, :nq], x[:, nq : 2 * nq], x[:, 2 * nq :], u

    def kernel_reference(self) -> tuple:
        """The reference's arguments of the compiled kernels (`replay.kernels.reference_rows`).

        ``(table, ctrl, t_rel, s_ref, row, phase)``; under the time clock ``s_ref`` is ``t_rel``
        and ``row`` an empty array (the kernels do not read it then).
        """
        phase = self.row is not None
        return (
            self.table, self._ctrl, self.t_rel, self.s_ref if phase else self.t_rel,
            self.row if phase else self.t_rel[:0], phase,
        )  # fmt: skip

    def interp(self, tau: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The reference (qpos, qvel, qacc), (n, nq) each, at reference times ``tau`` (n,)."""
        i, w = self._bracket(tau)
        x = (1 - w) * self.table[i] + w * self.table[i + 1]
        nq = self.ref.qpos.shape[1]
        return x[:, :nq], x[:, nq : 2 * nq], x[:, 2 * nq :]

    def ctrl(self, tau: np.ndarray) -> np.ndarray:
        """The reference torques (n, nu) at reference times ``tau`` (n,), linear in time."""
        i, w = self._bracket(tau)
        return (1 - w) * self.ref.ctrl[i] + w * self.ref.ctrl[i + 1]

    def _bracket(self, tau: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Sample index below each reference time (clamped to the step) and its weight (n, 1)."""
        t = self.t_rel
        tau = np.minimum(np.maximum(np.asarray(tau, float), 0.0), t[-1])
        i = np.clip(np.searchsorted(t, tau) - 1, 0, t.size - 2)
        return i, ((tau - t[i]) / (t[i + 1] - t[i]))[:, None]

    def contacts(self, tau_ref: float) -> tuple[str, ...]:
        """The contact set the reference holds at ``tau_ref``."""
        ph = self.phase or self.ref.phase_at(self.ref.t[0] + min(tau_ref, self.duration))
        return tuple(ph.contacts)


def _foothold(biped: models.Biped, ref: GaitTrajectory) -> tuple[int, float]:
    """The contact point a step stands on throughout (its site id) and its reference x, m.

    The first contact of the step's first phase that the last phase still holds (kaddar9: the
    front heel that landed at the step's start; a point foot: its stance point).
    """
    import mujoco

    first, last = ref.phases[0].contacts, ref.phases[-1].contacts
    site = next((c for c in first if c in last), last[0])
    m = biped.model
    d = mujoco.MjData(m)
    d.qpos[:] = ref.qpos[0]
    mujoco.mj_kinematics(m, d)
    sid = m.site(site).id
    return sid, float(d.site_xpos[sid][0])


@dataclasses.dataclass(frozen=True)
class Impact:
    """A passive impact inside a step: where the contact set changes at an ``impact`` event."""

    t: float  # from the step's start, s
    before: tuple[str, ...]  # the contacts before it
    held: tuple[str, ...]  # the contacts after it
    landing: str  # the contact point that lands
    hind: str  # a contact point that leaves

    @classmethod
    def find(cls, ref: GaitTrajectory) -> Impact | None:
        """The first ``impact`` event strictly inside ``ref`` that changes the contact set."""
        for ev in ref.events:
            if ev.kind != "impact" or not ref.t[0] < ev.t < ref.t[-1]:
                continue
            before = ref.phase_at(np.nextafter(ev.t, -np.inf)).contacts
            after = ref.phase_at(ev.t).contacts
            new = [c for c in after if c not in before]
            gone = [c for c in before if c not in after]
            if new and gone:
                return cls(float(ev.t - ref.t[0]), tuple(before), tuple(after), new[0], gone[0])
        return None

    def resume(self) -> float:
        """The reference time the step resumes at after the impact (its post-impact side)."""
        return float(np.nextafter(self.t, np.inf))

    def touches(self, z: Any) -> Any:
        """`touches` of the landing point against the points held before the impact."""
        return touches(z, self.before, self.landing)


def touches(z: Any, held: Sequence[str], point: str) -> Any:
    """Whether ``point`` reaches the level of the (soft-contact sunk) ``held`` points, or 0.

    ``z`` maps site names to heights (scalars, or arrays over copies).
    """
    level = np.min(np.stack([np.asarray(z[c]) for c in held]), axis=0)
    return np.asarray(z[point]) <= np.minimum(level, 0.0)


def phase_variable(
    biped: models.Biped, ref: GaitTrajectory, clock: str
) -> tuple[np.ndarray | None, np.ndarray]:
    """Returns ``(row, s_ref)``: the stance angle s = row . qpos and its reference samples.

    Returns ``(None, [])`` for the time clock.
    """
    if clock == "time" or len(ref.phases) != 1:
        return None, np.zeros(0)
    contacts = ref.phases[0].contacts
    if clock == "auto" and not (len(contacts) == 1 and biped.unactuated_dofs.size > 2):
        return None, np.zeros(0)
    m = biped.model
    body = m.body(m.site_bodyid[m.site(contacts[0]).id]).name
    row = np.zeros(biped.nq)
    row[list(biped.coordinates.abs_angle[body])] = 1.0
    s_ref = ref.qpos @ row
    if not np.all(np.diff(s_ref) > 0):
        if clock == "phase":
            raise TrajectoryError(
                f"clock='phase' needs a stance angle increasing over the step, {body} is not"
            )
        return None, np.zeros(0)
    return row, s_ref
