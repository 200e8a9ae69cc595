"""The one stepping engine of the replay, for n >= 1 copies of a gait.

`Engine.run` steps every copy of a backend (`replay.backends.SingleBackend` for `replay.replay`,
`replay.backends.BatchBackend` for `replay.batch.replay_batch`) under its controller, and applies
the event logic once for all: pushes, the fall, passive impacts within a step, touchdowns with
their impulsive reset, steps that end on time, late touchdowns, diverging torques and MuJoCo
warnings. Each test is elementwise over the copies, and per-copy events run the same functions on
an MjData holding the copy's state, so a copy's run does not depend on the others (bit for bit).

The ``ideal`` reset writes the target velocity (`replay.reset.ideal_reset`); its impulses and
work are solved after the run (`replay.reset.solve_reset`), off the stepping loop.

A single replay under the compiled point-foot controller or a compiled whole-body controller
(`replay.wbc`) hands the passes no event test can act on (`Engine.quiet_window`) to one
compiled loop (`replay.quiet.QuietStepping`): the same arithmetic in the same order, so the run
is the same bit for bit (`COMPILED_PASSES` = False takes every pass in Python, for the tests
that compare).
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from gaitsim import models
from gaitsim.errors import GaitsimError, PhysicsDivergenceError
from gaitsim.trajectory import GaitTrajectory
from replay.control import BASE_TRACKING, ControlSet, control_group
from replay.perturb import Perturbation, apply_push
from replay.record import Recorder
from replay.reset import ResetRecord, apply_impact, apply_reset, ideal_reset
from replay.steps import StepInfo, touches

__all__ = ["COMPILED_PASSES", "CopyRun", "Engine"]

#: hand a single replay's quiet passes to `replay.quiet.QuietStepping` (False: all in Python)
COMPILED_PASSES = True

_TOUCHDOWN_FRACTION = 0.5  # a touchdown counts only after this fraction of the step
_LATE_FRACTION = 0.25  # a step whose touchdown is later than T (1 + this) has failed
_CTRL_ABSURD = 1e5  # N*m, torques beyond this mean the controller has diverged


@dataclasses.dataclass
class CopyRun:
    """How one copy's run went, with its record when it is recorded.

    ``bounds`` holds (step, first sample, last sample) of each step the record covers;
    ``touchdowns`` (step, time from the step's start, reference time); ``resets`` the resets
    and impacts in order (ideal ones still without their impulses, see `replay.reset`).
    """

    steps_completed: int = 0
    fell: bool = False
    failure: str = ""
    clipped_steps: int = 0
    samples: int = 0
    record: Recorder | None = None
    bounds: list = dataclasses.field(default_factory=list)
    touchdowns: list = dataclasses.field(default_factory=list)
    resets: list = dataclasses.field(default_factory=list)


class Engine:
    """Steps n copies of one gait; see the module.

    Args:
        trajectory: the reference.
        options: the `replay.ReplayOptions` (steps, reset, pulse_width, clock, strict,
            control_every).
        nominal: the controller's nominal biped (the reference's steps are made on it).
        sims: each copy's simulated biped.
        controls: each copy's `replay.control.ControlSet` (its controller's model).
        perturbations: each copy's perturbation (pushes), None for none.
        backend: where the copies live.
        view: for copies whose controller sees another model than the simulation (scaled
            masses): a `BatchBackend`-like object with ``fields`` and ``forward`` for the
            controller's model at their states, else None; ``own`` says which copies read
            their own simulation.
        record: the copies whose samples are kept.
        mu: the floor friction of the resets.
    """

    def __init__(
        self,
        trajectory: GaitTrajectory,
        options: Any,
        nominal: models.Biped,
        sims: list[models.Biped],
        controls: list[ControlSet],
        perturbations: list[Perturbation | None],
        backend: Any,
        *,
        view: Any = None,
        own: np.ndarray | None = None,
        record: set[int] = frozenset(),
        mu: float | None = None,
    ):
        self.traj, self.options, self.nominal = trajectory, options, nominal
        self.sims, self.controls, self.backend = sims, controls, backend
        self.view = view
        n = backend.n
        self.own = np.ones(n, bool) if own is None else own
        self.mu = mu
        self.perts = perturbations
        self.infos: dict[int, StepInfo] = {}
        m = nominal.model
        self.dt = m.opt.timestep
        self.hip = m.site(nominal.hip_site).id
        self.fall_height = nominal.fall_height
        self.sid = {s: m.site(s).id for s in nominal.all_contact_sites}
        self.runs = [CopyRun() for _ in range(n)]
        self.recorded = np.zeros(n, bool)
        for i in record:
            self.runs[i].record = Recorder(sims[i].model, nominal.nq, nominal.nu)
            self.recorded[i] = True
        self.every_step = np.ones(n, bool)  # `fresh` without control decimation
        self.clipped = np.zeros(n, int)  # controller calls whose torques were clipped
        self.samples = np.zeros(n, int)
        self.k = np.zeros(n, int)
        self.start = np.zeros(n)
        self.first = np.zeros(n, int)  # the record's first sample of the copy's current step
        self.active = np.ones(n, bool)
        self.impacted = np.zeros(n, bool)  # the passive impact of the current step happened
        # the base-tracking controllers' reference hip x, moved to the actual foothold per step
        self.reanchor = options.reanchor != "off" and options.controller in BASE_TRACKING
        self.reanchor_impact = self.reanchor and options.reanchor == "support"
        self.shift = np.zeros(n)
        self.pushed = np.array([p is None or p.push_impulse == 0.0 for p in perturbations])
        self.push_step = np.array([0 if p is None else p.push_step for p in perturbations])
        self.push_phase = np.array([0.0 if p is None else p.push_phase for p in perturbations])
        self.bounds = (np.array([c.lo for c in controls]), np.array([c.hi for c in controls]))
        self.pushed_all = bool(self.pushed.all())
        self._groups: list | None = None
        self.ctrl = np.zeros((n, nominal.nu))  # the torques held between controller calls
        self.since = np.zeros(n, int)  # physics steps since the copy's controller last ran
        self.input_log: list | None = None  # what the copies were given, when kept (`_step`)
        self.quiet = None
        if COMPILED_PASSES:
            from replay.quiet import QuietStepping

            self.quiet = QuietStepping.make(self)

    def info(self, k: int) -> StepInfo:
        """Step k's reference (made once)."""
        if k not in self.infos:
            self.infos[k] = StepInfo.make(self.traj, k, self.nominal, self.options.clock)
        return self.infos[k]

    def end(self, i: int, why: str, *, divergence: bool = False) -> None:
        """Ends copy ``i``'s run early (``strict`` raises on a divergence instead)."""
        if divergence and self.options.strict:
            raise PhysicsDivergenceError(why)
        self._groups = None
        self.active[i] = False
        r = self.runs[i]
        r.fell, r.failure = True, why
        self._close_step(i)

    def _close_step(self, i: int) -> None:
        r = self.runs[i]
        if r.record is not None:
            r.bounds.append((int(self.k[i]), int(self.first[i]), r.record.size))
            self.first[i] = r.record.size

    def _next_step(self, i: int, t: float) -> None:
        self._close_step(i)
        self._groups = None
        self.runs[i].steps_completed += 1
        self.k[i] += 1
        self.start[i] = t
        self.impacted[i] = False
        if self.reanchor and self.k[i] < self.options.steps:  # `ReplayOptions.reanchor`
            self._anchor(np.array([i]), self.info(int(self.k[i])))

    def _anchor(self, ids: np.ndarray, st: StepInfo) -> None:
        """Moves copies ``ids``' reference hip x over their step's actual foothold."""
        sid, x_ref = st.foothold
        self.shift[ids] = self.backend.fields["site_xpos"][ids, sid, 0] - x_ref

    def run(self) -> list[CopyRun]:
        """Steps every copy until it completes its steps or ends early."""
        be = self.backend
        while self._groups is not None or self.active.any():
            if self.quiet is not None and self.active[0]:
                self.quiet.run(self)
                if not self.active[0]:
                    break
            t_now = be.time()
            if not self.pushed_all:
                self._pushes(t_now)
            if self.view is not None:
                ids = np.flatnonzero(self.active & ~self.own)
                if ids.size:
                    for name in ("qpos", "qvel"):
                        self.view.fields[name][ids] = be.fields[name][ids]
                    self.view.forward(ids)
            # the groups are fixed before any copy moves on: a copy that ends its step here is
            # tested again in its next step at the next pass, before it is stepped
            ready = []
            for kk, g in self._current_groups():
                g, tau = self._events(kk, g, t_now)
                if g.size:
                    ready.append((self.info(kk), g, tau))
            if self._groups is None:  # an event moved a copy on or ended it
                self.active &= self.k < self.options.steps
                if not self.active.any():
                    break
            stepping = [self._control(st, g, tau, t_now) for st, g, tau in ready]
            stepping = [g for g in stepping if g.size]
            if len(stepping) == 1:
                self._step(stepping[0])  # one group: already in order
            elif stepping:
                self._step(np.sort(np.concatenate(stepping)))
        for i, run in enumerate(self.runs):
            run.clipped_steps, run.samples = int(self.clipped[i]), int(self.samples[i])
        return self.runs

    def _current_groups(self) -> list[tuple[int, np.ndarray]]:
        """The active copies by step, (step, copies); kept until an event changes them."""
        if self._groups is None:
            ks = self.k[self.active]
            self._groups = [
                (int(kk), np.flatnonzero(self.active & (self.k == kk))) for kk in np.unique(ks)
            ]
        return self._groups

    def _pushes(self, t_now: np.ndarray) -> None:
        due = self.active & ~self.pushed & (self.k == self.push_step)
        if not due.any():
            return
        ids = np.flatnonzero(due)
        dur = np.array([self.info(int(kk)).duration for kk in self.k[ids]])
        ids = ids[t_now[ids] - self.start[ids] >= self.push_phase[ids] * dur]
        for i in ids:
            d = self.backend.load(i)
            apply_push(self.sims[i], d, self.perts[i].push_impulse)
            self._store(i, d)
        if ids.size:
            self.pushed[ids] = True
            self.pushed_all = bool(self.pushed.all())
            self.backend.forward(ids)

    def quiet_window(self, i: int, kk: int, st: StepInfo) -> tuple[np.ndarray, ...]:
        """Where copy ``i``'s passes in step ``kk`` are quiet (`replay.quiet`).

        A quiet pass is one no test of `_pushes` or `_events` can act on. Returns ``window``
        (the step's start time, the time into the step from which a test may fire, the fall
        height, the torque bound of `_control`), and the contact sites whose touchdown or
        passive-impact test may fire once at or below the floor (a necessary condition of
        `replay.steps.touches`) with the time into the step after which it is made.
        """
        stop = st.duration * (1 + _LATE_FRACTION)  # the late test
        if st.landing is None:
            stop = min(stop, st.duration - 0.5 * self.dt)  # the step ends on time
        if not self.pushed[i] and self.k[i] == self.push_step[i]:
            stop = min(stop, self.push_phase[i] * st.duration)
        watch, after = [], []
        imp = st.impact
        if imp is not None and not self.impacted[i]:  # the impact test and the missed one
            stop = min(stop, imp.t + _LATE_FRACTION * st.duration)
            watch.append(self.sid[imp.landing])
            after.append(_TOUCHDOWN_FRACTION * imp.t)
        if st.landing is not None:
            watch.append(self.sid[st.landing])
            after.append(_TOUCHDOWN_FRACTION * st.duration)
        window = np.array([self.start[i], stop, self.fall_height, _CTRL_ABSURD])
        return window, np.array(watch, np.intp), np.array(after, float)

    def diverged_at(self, i: int, names: list[str]) -> None:
        """Ends copy ``i``'s run after a step that raised MuJoCo warnings ``names``."""
        t = self.backend.time()[i]
        self.end(i, f"MuJoCo diverged at t = {t:.4f} s: {names}", divergence=True)

    def _events(self, kk: int, g: np.ndarray, t_now: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The fall, impact, touchdown, on-time and late tests of step ``kk``'s copies ``g``.

        Returns the copies that go on stepping in this step, and their times into it.
        """
        st, be = self.info(kk), self.backend
        tau = t_now[g] - self.start[g]
        height = be.fields["site_xpos"][g, :, 2]
        z = {c: height[:, i] for c, i in self.sid.items()}  # contact-point heights per copy
        fall = height[:, self.hip] < self.fall_height
        go = ~fall
        if fall.any():
            for i in g[fall]:
                self.end(i, f"fell: hip below {self.fall_height:g} m at t = {t_now[i]:.4f} s")
        imp = st.impact
        if imp is not None:  # the passive impact within the step
            pending = go & ~self.impacted[g] & (tau > _TOUCHDOWN_FRACTION * imp.t)
            hit = pending & imp.touches(z)
            for i in g[hit]:
                d = be.load(i)
                rec = apply_impact(
                    self.sims[i],
                    d,
                    step=kk,
                    reference_time=imp.t,
                    held=imp.held,
                    landing=imp.landing,
                    hind=imp.hind,
                )
                self._store(i, d)
                self.runs[i].resets.append(rec)
                self.impacted[i] = True
                self.start[i] = t_now[i] - imp.resume()  # the reference resumes after it
            if hit.any():
                be.forward(g[hit])
                if self.reanchor_impact:  # the single support's hip over the actual heel
                    self._anchor(g[hit], st)
            go &= ~hit  # tested again at the next pass, before they are stepped
            missed = go & ~self.impacted[g] & (tau > imp.t + _LATE_FRACTION * st.duration)
            go &= ~missed
            for i in g[missed]:
                self.end(
                    i,
                    f"missed impact: no contact of {imp.landing}"
                    f" by {imp.t + _LATE_FRACTION * st.duration:.3f} s into step {kk}",
                )
        if st.landing is not None:
            stance = (st.phase or st.ref.phases[-1]).contacts
            touch = go & (tau > _TOUCHDOWN_FRACTION * st.duration)
            if touch.any():  # the contact test only in the step's second half
                touch &= touches(z, stance, st.landing)
            go &= ~touch
            reset = []
            for i in g[touch]:
                if self._reset(i, kk, st, float(t_now[i])):
                    reset.append(i)
            if reset:
                be.forward(np.array(reset))
        else:  # no impulsive reset: the step ends on time (passive impacts are MuJoCo's)
            on_time = go & (tau >= st.duration - 0.5 * self.dt)
            go &= ~on_time
            for i in g[on_time]:
                self._next_step(i, float(t_now[i]))
        late = go & (tau > st.duration * (1 + _LATE_FRACTION))
        if not late.any():
            return g[go], tau[go]
        go &= ~late
        for i in g[late]:
            self.end(
                i,
                f"missed touchdown: no contact of {st.landing}"
                f" by {st.duration * (1 + _LATE_FRACTION):.3f} s",
            )
        return g[go], tau[go]

    def _reset(self, i: int, kk: int, st: StepInfo, t: float) -> bool:
        """The impulsive reset of copy ``i`` at its touchdown; False when it failed."""
        run, opts = self.runs[i], self.options
        ref_t = float(st.event.t - st.ref.t[0])
        run.touchdowns.append((kk, t - float(self.start[i]), ref_t))
        d = self.backend.load(i)
        kwargs = {"step": kk, "reference_time": ref_t, "event_data": dict(st.event.data)}
        kwargs.update(hind=st.hind, landing=st.landing)
        try:
            if opts.reset == "ideal":
                rec: ResetRecord = ideal_reset(self.sims[i], d, **kwargs)
            else:
                rec = apply_reset(
                    self.sims[i], d, **kwargs, mode=opts.reset, pulse_width=opts.pulse_width,
                    mu=self.mu,
                )  # fmt: skip
        except (GaitsimError, np.linalg.LinAlgError) as exc:
            self.end(i, f"impulsive reset failed at step {kk}: {exc}", divergence=True)
            return False
        self._store(i, d)
        run.resets.append(rec)
        self._next_step(i, t if opts.reset == "ideal" else float(d.time))
        return True

    def _control(self, st: StepInfo, g: np.ndarray, tau: np.ndarray, t_now) -> np.ndarray:
        """Torques of the copies ``g`` written into the backend; returns those that step."""
        be = self.backend
        every = self.options.control_every
        fresh = self.since[g] % every == 0 if every > 1 else self.every_step[: g.size]
        qref, ctrl, clip, held = control_group(
            st, g, tau, be.fields, self.view, self.own, self.controls, fresh, self.ctrl,
            self.bounds, shift=self.shift[g] if self.reanchor else None,
        )  # fmt: skip
        bad = ~(np.max(np.abs(ctrl), axis=1) <= _CTRL_ABSURD)  # NaN or beyond the bound
        if bad.any():
            for j in np.flatnonzero(bad):
                self.end(
                    g[j],
                    f"controller torques diverged at t = {t_now[g[j]]:.4f} s"
                    f" (max |ctrl| {np.max(np.abs(ctrl[j])):.3g} N*m)",
                )
            ok = np.flatnonzero(~bad)
            held = [held[j] for j in ok]
            g, ctrl, qref, clip = g[ok], ctrl[ok], qref[ok], clip[ok]
        self.ctrl[g] = ctrl
        self.since[g] += 1
        be.fields["ctrl"][g] = ctrl
        self.clipped[g] += clip
        self.samples[g] += 1
        js = range(g.size) if self.recorded.all() else np.flatnonzero(self.recorded[g])
        for j in js:
            i = g[j]
            rec = self.runs[i].record
            if rec is not None:
                row = rec.next_row()
                be.record(i, rec.state[row])
                rec.qref[row] = qref[j]
                rec.ctrl[row] = ctrl[j]
                rec.step[row] = self.k[i]
                rec.held.append(held[j])
        return g

    def _store(self, i: int, d) -> None:
        """Writes copy ``i``'s edited state back (a push, an impact, a reset), and logs it."""
        self.backend.store(i, d)
        if self.input_log is not None:
            self.input_log.append(("state", np.array([i]), self.backend.state_of(i)))

    def _step(self, ids: np.ndarray) -> None:
        be = self.backend
        if self.input_log is not None:  # the copies stepped and their torques
            self.input_log.append(("ctrl", ids.copy(), be.fields["ctrl"][ids].copy()))
        for i, msg in be.step(ids):
            self.end(i, f"MuJoCo raised at t = {be.time()[i]:.4f} s: {msg}", divergence=True)
        ids = ids[self.active[ids]]
        for i, names in be.diverged(ids):
            self.diverged_at(i, names)
