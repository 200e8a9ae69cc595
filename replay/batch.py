"""Many perturbed copies of one gait's replay, stepped together with `mujoco.batch`.

`replay_batch(trajectory, perturbations, steps=...)` runs one simulation per
`replay.perturb.Perturbation` in a persistent `mujoco.batch.Batch` (one MjModel per distinct
simulated model, `Batch.set_models`): every simulation step is one ``Batch.step`` call over the
running copies, and the computed torque is `replay.controller.BatchComputedTorque` evaluated over
the stack of copies (numpy over the copy axis). The step logic of `replay.replay` is applied per
copy: pushes, the fall, touchdown, late-touchdown and divergence tests, and the ``ideal`` impulsive
reset at each actual touchdown (`replay.reset.target_velocity` written into that copy's state:
the state `replay.reset.apply_reset` produces, without its least-work impulse solve, which only
feeds the reset's record and checks). Copies whose link masses or inertias are scaled get the
controller's view (the nominal model at their state) from a second batch's position and velocity
stages, as `replay.replay` does with its second MjData.

Bit-identity with the single run: `replay.replay` takes the same code path with one simulation.
Its controller is `BatchComputedTorque` with n = 1 (for the contact sets that class covers, else
`replay.controller.ComputedTorque`, which the batch then calls per copy), whose arithmetic is
elementwise with sums in a fixed order, plus one LAPACK solve per simulation, so a row of the stack
does not depend on the others; `mujoco.batch` steps bit-identically to `mujoco.mj_step1` /
`mj_step2` on one MjData; the pushes, the state noise and the resets run the same functions on an
MjData loaded with the copy's full integration state (`mujoco.mj_setState`). An unperturbed copy
therefore has the states of `replay.replay` bit for bit (``tests/test_batch_robustness.py``).

What it does not do: the per-sample checks of `replay.replay` (friction cone, slip, clearance,
tracking, limits, impulsive feasibility) need the recorded run and MuJoCo's contact list, which
`mujoco.batch` does not expose; a copy reports how its run ended. The impulsive reset is ``ideal``
only (the ``pulse`` reset edits the model per copy), and there is no ``strict`` mode.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Sequence

import mujoco
import mujoco.batch
import numpy as np

from gaitsim import dynamics, models
from gaitsim.errors import TrajectoryError
from gaitsim.trajectory import GaitTrajectory
from replay.controller import (
    KINEMATIC_FIELDS,
    BatchComputedTorque,
    ComputedTorque,
    Gains,
    Kinematics,
    default_gains,
)
from replay.perturb import Perturbation, apply_push, perturb_model, perturb_state
from replay.reset import apply_impact, target_velocity
from replay.sim import (
    _CTRL_ABSURD,
    _FALL_HEIGHT,
    _LATE_FRACTION,
    _TOUCHDOWN_FRACTION,
    ReplayOptions,
    _set_friction,
    _Step,
    touches,
)
from replay.soft_contact import SoftContactComputedTorque

__all__ = ["BatchResult", "CopyResult", "replay_batch"]

_STATE = mujoco.mjtState.mjSTATE_INTEGRATION
_VEL = int(mujoco.mjtStage.mjSTAGE_VEL)


@dataclasses.dataclass(frozen=True)
class CopyResult:
    """How one copy's run went.

    Attributes:
        perturbation: the copy's perturbation.
        survived: it completed every step without ending early.
        steps_completed: steps finished (with a touchdown, or on time without a reset event).
        fell: the run ended early (a fall, a missed touchdown, diverging torques or MuJoCo).
        failure: why it ended early, worded as `replay.ReplayResult.failure` ("" when it did not).
        clipped_steps: controller calls whose torques were clipped to the actuator limits.
        samples: controller calls, i.e. simulation steps.
        t, qpos, qvel, qpos_ref, ctrl: the recorded samples (as `replay.ReplayResult`) of the
            copies named in ``record``, else None.
    """

    perturbation: Perturbation
    survived: bool
    steps_completed: int
    fell: bool
    failure: str
    clipped_steps: int
    samples: int
    t: np.ndarray | None = None
    qpos: np.ndarray | None = None
    qvel: np.ndarray | None = None
    qpos_ref: np.ndarray | None = None
    ctrl: np.ndarray | None = None

    def failed_checks(self) -> list[str]:
        """The checks of `replay.replay` that end a run and fail here (``completed``)."""
        return ["completed"] if self.fell else []


@dataclasses.dataclass(frozen=True)
class BatchResult:
    """The copies' results, in the order of the perturbations, and the batch's size and time."""

    copies: list[CopyResult]
    steps: int
    sim_steps: int
    wall_time: float
    nthread: int


def replay_batch(
    trajectory: GaitTrajectory,
    perturbations: Sequence[Perturbation | None],
    *,
    steps: int = 10,
    friction: float | None = None,
    gains: Gains | None = None,
    clock: str = "auto",
    record: Sequence[int] = (),
    nthread: int = 0,
    chunk: int = 512,
) -> BatchResult:
    """Replays one perturbed copy of ``trajectory`` per perturbation, all in one batch.

    Args:
        trajectory: the reference (with a ``cyclic`` relabelling to chain more than one step).
        perturbations: one per copy (None: unperturbed).
        steps: chained steps each copy must complete (>= 1).
        friction: floor friction override for every copy, or None.
        gains: computed-torque gains (default `replay.default_gains`).
        clock: ``"auto"``, ``"time"`` or ``"phase"`` (`replay.ReplayOptions`).
        record: indices of the copies whose samples are kept.
        nthread: threads of the batch (0: all cores).
        chunk: copies per `mujoco.batch.Batch`; more copies run as consecutive batches of this
            size. The results do not depend on it; the speed does: the numpy controller's cost
            per call hardly grows with the copies, while a persistent batch of thousands of
            MjData steps slower than one of a few hundred.

    Returns:
        The `BatchResult`.

    Raises:
        TrajectoryError: bad arguments, or a trajectory that cannot be chained.

    Size: the batched stepping loop with its event logic; it is merged with `replay.replay`
    into one engine for 1..N copies in the replay-engine rewrite.
    """
    wall0 = time.perf_counter()
    options = ReplayOptions(
        steps=steps, friction=friction, clock=clock, gains=gains or default_gains()
    )
    perts = [Perturbation() if p is None else p for p in perturbations]
    if not perts:
        raise TrajectoryError("replay_batch needs at least one perturbation (one per copy)")
    for p in perts:
        if not isinstance(p, Perturbation):
            raise TrajectoryError(f"perturbations must be Perturbation or None, got {p!r}")
    n = len(perts)
    record = sorted({int(i) for i in record})
    if record and not (0 <= record[0] and record[-1] < n):
        raise TrajectoryError(f"record must hold copy indices in [0, {n}), got {record}")
    if isinstance(nthread, bool) or not isinstance(nthread, int | np.integer) or nthread < 0:
        raise TrajectoryError(f"nthread must be an integer >= 0, got {nthread!r}")
    if isinstance(chunk, bool) or not isinstance(chunk, int | np.integer) or chunk < 1:
        raise TrajectoryError(f"chunk must be an integer >= 1, got {chunk!r}")
    if steps > 1 and trajectory.cyclic is None:
        raise TrajectoryError(
            "steps > 1 needs a trajectory with a cyclic relabelling, got cyclic=None"
        )
    if n > chunk:
        parts = [
            replay_batch(
                trajectory,
                perts[lo : lo + chunk],
                steps=steps,
                friction=friction,
                gains=gains,
                clock=clock,
                record=[i - lo for i in record if lo <= i < lo + chunk],
                nthread=nthread,
                chunk=chunk,
            )
            for lo in range(0, n, chunk)
        ]
        return BatchResult(
            copies=[c for part in parts for c in part.copies],
            steps=options.steps,
            sim_steps=sum(part.sim_steps for part in parts),
            wall_time=time.perf_counter() - wall0,
            nthread=parts[0].nthread,
        )

    def load() -> models.Biped:
        b = models.load_model(trajectory.model, **trajectory.variant)
        if friction is not None:
            _set_friction(b, friction)
        return b

    nominal = load()
    mu = dynamics.floor_friction(nominal)
    # (simulated biped, controller's biped) per distinct model perturbation
    variants: dict[tuple, tuple[models.Biped, models.Biped]] = {}
    keys = []
    for p in perts:
        key = (p.mass_scale, p.inertia_scale, p.torque_limit)
        if key not in variants:
            if key == (1.0, 1.0, None):
                variants[key] = (nominal, nominal)
            else:
                sim_b, ctl_b = load(), load()
                perturb_model(sim_b, p, controller=ctl_b)
                variants[key] = (sim_b, ctl_b)
        keys.append(key)
    sims = [variants[key][0] for key in keys]
    slow = {
        key: (ComputedTorque(c, options.gains, mu=mu), SoftContactComputedTorque(c, options.gains))
        for key, (_, c) in variants.items()
    }
    lo = np.array([slow[key][0].lo for key in keys])
    hi = np.array([slow[key][0].hi for key in keys])
    # the controller reads the simulation's own kinematics unless masses or inertias differ
    own = np.array([p.mass_scale == 1.0 and p.inertia_scale == 1.0 for p in perts])
    fast = BatchComputedTorque(nominal, options.gains)

    batch = mujoco.batch.Batch(nominal.model, nsim=n, nthread=int(nthread), persistent=True)
    if any(b is not nominal for b in sims):
        batch.set_models([b.model for b in sims])
    # every field is bound before the first call (a field bound later reads zero until then)
    f = {name: batch.bind(name) for name in (*KINEMATIC_FIELDS, "time", "ctrl")}
    state, warning = batch.state, batch.warning
    view = None  # the controller's model at the copies' states, for copies with other masses
    if not own.all():
        cbatch = mujoco.batch.Batch(nominal.model, nsim=n, nthread=int(nthread))
        view = {name: cbatch.bind(name) for name in (*KINEMATIC_FIELDS, "time")}
    scratch: dict[int, mujoco.MjData] = {}

    def load_copy(i: int) -> mujoco.MjData:
        m = sims[i].model
        if id(m) not in scratch:
            scratch[id(m)] = mujoco.MjData(m)
        d = scratch[id(m)]
        mujoco.mj_setState(m, d, state[i], _STATE)
        mujoco.mj_forward(m, d)
        return d

    def store_copy(i: int, d: mujoco.MjData) -> None:
        mujoco.mj_getState(sims[i].model, d, state[i], _STATE)

    for i, p in enumerate(perts):
        m = sims[i].model
        if id(m) not in scratch:
            scratch[id(m)] = mujoco.MjData(m)
        d = scratch[id(m)]
        mujoco.mj_resetData(m, d)
        d.qpos[:] = trajectory.qpos[0]
        d.qvel[:] = trajectory.qvel[0]
        mujoco.mj_forward(m, d)
        if not p.is_identity():
            perturb_state(sims[i], d, p, stance=trajectory.phases[0].contacts)
        store_copy(i, d)
    batch.forward(stage=_VEL)

    infos: dict[int, _Step] = {}

    def info(k: int) -> _Step:
        if k not in infos:
            infos[k] = _Step.make(trajectory, k, nominal, options.clock)
        return infos[k]

    m0 = nominal.model
    dt = m0.opt.timestep
    hip = m0.site("hip").id
    sid = {s: m0.site(s).id for s in nominal.all_contact_sites}
    k = np.zeros(n, int)
    start = np.zeros(n)
    pushed = np.array([p.push_impulse == 0.0 for p in perts])
    push_step = np.array([p.push_step for p in perts])
    push_phase = np.array([p.push_phase for p in perts])
    active = np.ones(n, bool)
    fell = np.zeros(n, bool)
    failure = [""] * n
    completed = np.zeros(n, int)
    impacted = np.zeros(n, bool)  # the passive impact of the current step has happened
    clipped = np.zeros(n, int)
    samples = np.zeros(n, int)
    rec = {i: {name: [] for name in ("t", "qpos", "qvel", "qref", "ctrl")} for i in record}

    def end(i: int, why: str) -> None:
        active[i], fell[i], failure[i] = False, True, why

    while active.any():
        t_now = f["time"]
        # pushes, before the step's tests (as in `replay.replay`)
        due = active & ~pushed & (k == push_step)
        if due.any():
            ids = np.flatnonzero(due)
            dur = np.array([info(int(kk)).duration for kk in k[ids]])
            ids = ids[t_now[ids] - start[ids] >= push_phase[ids] * dur]
            for i in ids:
                d = load_copy(i)
                apply_push(sims[i], d, perts[i].push_impulse)
                store_copy(i, d)
            if ids.size:
                pushed[ids] = True
                batch.forward(ids, stage=_VEL)
        if view is not None:
            ids = np.flatnonzero(active & ~own)
            if ids.size:
                for name in ("qpos", "qvel", "time"):
                    view[name][ids] = f[name][ids]
                cbatch.forward(ids, stage=_VEL)
        stepping: list[np.ndarray] = []
        # the groups are fixed before any copy moves on: a copy that ends its step here is
        # tested again in its next step at the next pass, before it is stepped
        groups = [(kk, np.flatnonzero(active & (k == kk))) for kk in np.unique(k[active])]
        for kk, g in groups:
            st = info(int(kk))
            tau = t_now[g] - start[g]
            xpos = f["site_xpos"][g]
            z = {c: xpos[:, i, 2] for c, i in sid.items()}  # contact-point heights per copy
            fall = xpos[:, hip, 2] < _FALL_HEIGHT
            go = ~fall
            for i in g[fall]:
                end(i, f"fell: hip below {_FALL_HEIGHT} m at t = {t_now[i]:.4f} s")
            imp = st.impact
            if imp is not None:  # the passive impact within the step, as `replay.replay`
                pending = go & ~impacted[g] & (tau > _TOUCHDOWN_FRACTION * imp.t)
                hit = pending & imp.touches(z)
                for i in g[hit]:
                    d = load_copy(i)
                    mujoco.mj_forward(sims[i].model, d)
                    apply_impact(
                        sims[i],
                        d,
                        step=int(kk),
                        reference_time=imp.t,
                        held=imp.held,
                        landing=imp.landing,
                        hind=imp.hind,
                    )
                    store_copy(i, d)
                    impacted[i] = True
                    start[i] = t_now[i] - imp.resume()
                if hit.any():
                    batch.forward(g[hit], stage=_VEL)
                go &= ~hit  # tested again at the next pass, before they are stepped
                missed = go & ~impacted[g] & (tau > imp.t + _LATE_FRACTION * st.duration)
                go &= ~missed
                for i in g[missed]:
                    end(
                        i,
                        f"missed impact: no contact of {imp.landing}"
                        f" by {imp.t + _LATE_FRACTION * st.duration:.3f} s into step {kk}",
                    )
            if st.landing is not None:
                stance = (st.phase or st.ref.phases[-1]).contacts
                touch = (
                    go & (tau > _TOUCHDOWN_FRACTION * st.duration) & touches(z, stance, st.landing)
                )
                go &= ~touch
                for i in g[touch]:
                    completed[i] += 1
                    if kk + 1 < options.steps:  # the reset after the last step changes nothing
                        d = load_copy(i)
                        try:
                            qvel = np.asarray(st.event.data["qvel_a"], float)
                            d.qvel[:] = target_velocity(sims[i], d, qvel, st.landing)
                        except np.linalg.LinAlgError as exc:
                            end(i, f"impulsive reset failed at step {kk}: {exc}")
                            continue
                        mujoco.mj_forward(sims[i].model, d)
                        store_copy(i, d)
                    k[i] += 1
                    start[i] = t_now[i]
                    impacted[i] = False
                resumed = g[touch & active[g]]
                if resumed.size and kk + 1 < options.steps:
                    batch.forward(resumed, stage=_VEL)
            else:
                on_time = go & (tau >= st.duration - 0.5 * dt)
                go &= ~on_time
                completed[g[on_time]] += 1
                k[g[on_time]] += 1
                start[g[on_time]] = t_now[g[on_time]]
                impacted[g[on_time]] = False
            late = go & (tau > st.duration * (1 + _LATE_FRACTION))
            go &= ~late
            for i in g[late]:
                end(
                    i,
                    f"missed touchdown: no contact of {st.landing}"
                    f" by {st.duration * (1 + _LATE_FRACTION):.3f} s",
                )
            g, tau = g[go], tau[go]
            if g.size:
                stepping.append(_control(st, g, tau, f, view, own, fast, slow, keys, lo, hi))
        done = active & (k >= options.steps)
        active &= ~done
        ready = [x for x in stepping if x[0].size]
        if not ready:
            continue
        for g, ctrl, qref, clip in ready:
            bad = ~np.all(np.isfinite(ctrl), axis=1) | (np.max(np.abs(ctrl), axis=1) > _CTRL_ABSURD)
            for j in np.flatnonzero(bad):
                end(
                    g[j],
                    f"controller torques diverged at t = {t_now[g[j]]:.4f} s"
                    f" (max |ctrl| {np.max(np.abs(ctrl[j])):.3g} N*m)",
                )
            ok = ~bad
            g, ctrl, qref = g[ok], ctrl[ok], qref[ok]
            clipped[g] += clip[ok]
            samples[g] += 1
            for i in rec:
                for j in np.flatnonzero(g == i):
                    r = rec[i]
                    r["t"].append(float(t_now[i]))
                    r["qpos"].append(np.array(f["qpos"][i]))
                    r["qvel"].append(np.array(f["qvel"][i]))
                    r["qref"].append(qref[j])
                    r["ctrl"].append(ctrl[j])
            f["ctrl"][g] = ctrl
        ids = np.concatenate([x[0] for x in ready])
        ids = ids[active[ids]]
        if not ids.size:
            continue
        ids.sort()
        try:
            batch.step(ids, stage=_VEL)
        except mujoco.batch.SimulationError as exc:
            for i in exc.ids:
                end(int(i), f"MuJoCo raised at t = {f['time'][i]:.4f} s: {batch.error(int(i))}")
        for i in ids[np.any(warning[ids, :, 0] > 0, axis=1)]:
            if active[i]:
                names = [mujoco.mjtWarning(w).name for w in np.flatnonzero(warning[i, :, 0] > 0)]
                end(i, f"MuJoCo diverged at t = {f['time'][i]:.4f} s: {names}")
        for i in ids[~np.all(np.isfinite(f["qvel"][ids]), axis=1)]:
            if active[i]:
                end(i, f"MuJoCo diverged at t = {f['time'][i]:.4f} s: ['non-finite qvel']")

    copies = []
    for i, p in enumerate(perts):
        r = rec.get(i)
        arrays = {}
        if r is not None:
            nq = nominal.nq
            arrays = {
                "t": np.array(r["t"]),
                "qpos": np.array(r["qpos"]).reshape(-1, nq),
                "qvel": np.array(r["qvel"]).reshape(-1, nominal.nv),
                "qpos_ref": np.array(r["qref"]).reshape(-1, nq),
                "ctrl": np.array(r["ctrl"]).reshape(-1, nominal.nu),
            }
        copies.append(
            CopyResult(
                perturbation=p,
                survived=bool(not fell[i] and completed[i] == options.steps),
                steps_completed=int(completed[i]),
                fell=bool(fell[i]),
                failure=failure[i],
                clipped_steps=int(clipped[i]),
                samples=int(samples[i]),
                **arrays,
            )
        )
    return BatchResult(
        copies=copies,
        steps=options.steps,
        sim_steps=int(samples.sum()),
        wall_time=time.perf_counter() - wall0,
        nthread=batch.nthread,
    )


def _control(st, g, tau, f, view, own, fast, slow, keys, lo, hi):
    """Torques of the copies ``g`` in step ``st``: ``(g, ctrl, qpos_ref, clipped)``."""
    kin = Kinematics.from_arrays(f, g)
    if view is not None and not own[g].all():
        other = ~own[g]
        kin = Kinematics(
            **{
                name: np.where(
                    other.reshape((-1,) + (1,) * (getattr(kin, name).ndim - 1)),
                    view[name][g],
                    getattr(kin, name),
                )
                for name in KINEMATIC_FIELDS
            }
        )
    tau_ref = st.reference_time(kin.qpos, tau)
    qr, vr, ar = st.interp(tau_ref)
    if st.phase is not None:
        sets = {tuple(st.phase.contacts): np.arange(g.size)}
    else:
        by: dict[tuple, list[int]] = {}
        for j, x in enumerate(tau_ref):
            by.setdefault(st.contacts(float(x)), []).append(j)
        sets = {c: np.array(js) for c, js in by.items()}
    ctrl = np.zeros((g.size, lo.shape[1]))
    clip = np.zeros(g.size, int)
    for contacts, js in sets.items():
        if fast.covers(contacts):
            sub = kin
            if js.size < g.size:
                sub = Kinematics(**{name: getattr(kin, name)[js] for name in KINEMATIC_FIELDS})
            raw = fast(sub, qr[js], vr[js], ar[js], contacts, phase_row=st.row)
            out = np.clip(raw, lo[g[js]], hi[g[js]])
            ctrl[js] = out
            clip[js] = np.any(out != raw, axis=1)
        else:
            for j in js:
                rigid, soft = slow[keys[g[j]]]
                data = _data_of(rigid.biped, kin, j)
                if len(contacts) > 1 and st.row is None:  # as `replay.replay`
                    before = soft.clipped_steps
                    ctrl[j] = soft(data, qr[j], vr[j], ar[j])
                    clip[j] = soft.clipped_steps - before
                    continue
                before = rigid.clipped_steps
                ctrl[j], _ = rigid(data, qr[j], vr[j], ar[j], contacts, phase_row=st.row)
                clip[j] = rigid.clipped_steps - before
    return g, ctrl, qr, clip


def _data_of(biped: models.Biped, kin: Kinematics, j: int) -> mujoco.MjData:
    """An MjData of the controller's model at row j's state, position and velocity stages run."""
    d = mujoco.MjData(biped.model)
    d.qpos[:] = kin.qpos[j]
    d.qvel[:] = kin.qvel[j]
    mujoco.mj_forward(biped.model, d)
    return d
