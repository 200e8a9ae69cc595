"""Many perturbed copies of one gait's replay, stepped together with `mujoco.batch`.

`replay_batch(trajectory, perturbations, steps=...)` runs one simulation per
`replay.perturb.Perturbation` through the one stepping engine of `replay.replay`
(`replay.engine.Engine`) on a persistent `mujoco.batch.Batch` (one MjModel per distinct
simulated model, `Batch.set_models`): every simulation step is one ``Batch.step`` call over the
running copies, the computed torque of point-foot single support is one compiled kernel call over
the stack (`replay.kernels`), and the event logic (pushes, falls, impacts, touchdowns and their
``ideal`` resets, late touchdowns, divergence) is the engine's, the same for one copy or many.
Copies whose link masses or inertias are scaled get the controller's view (the nominal model at
their state) from a second batch's position and velocity stages.

Bit-identity with the single run: a copy's arithmetic does not depend on the others (elementwise
tests, a kernel that loops over copies, per-copy events on an MjData loaded with the copy's
state), and `mujoco.batch` steps bit-identically to ``mj_step2`` / ``mj_step1`` on one MjData, so
a copy has the states of `replay.replay` with its perturbation bit for bit
(``tests/test_batch_robustness.py``).

Checks: a recorded copy (``record``) keeps its samples, and `CopyResult.replay_result` gives its
full `replay.ReplayResult` with every reference and per-sample check, computed exactly as for
`replay.replay` (`replay.record.derive`, `replay.reset.solve_reset`, `replay.run_checks`). A copy
that is not recorded reports how its run ended (``completed``) only: its samples are not kept.
The impulsive reset is ``ideal`` only (the ``pulse`` reset edits the model per copy), and there
is no ``strict`` mode.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable, Sequence

import mujoco
import numpy as np

from gaitsim import dynamics
from gaitsim.errors import TrajectoryError
from gaitsim.trajectory import GaitTrajectory
from replay import reference_checks
from replay.backends import BatchBackend, BatchView
from replay.control import ControlSet
from replay.controller import Gains
from replay.engine import Engine
from replay.perturb import Perturbation
from replay.sim import (
    ReplayOptions,
    ReplayResult,
    initial_state,
    load_bipeds,
    resolved,
    result_of,
)
from replay.wbc import WbcWeights

__all__ = ["BatchResult", "CopyResult", "replay_batch"]

_STATE = mujoco.mjtState.mjSTATE_INTEGRATION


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
            copies named in ``record``, else None; `replay_result` gives the rest, with every
            check.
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
    _make: Callable[[], ReplayResult] | None = dataclasses.field(
        default=None, repr=False, compare=False
    )

    def failed_checks(self) -> list[str]:
        """The checks of `replay.replay` that end a run and fail here (``completed``)."""
        return ["completed"] if self.fell else []

    def replay_result(self) -> ReplayResult:
        """The copy's full `replay.ReplayResult` with every check (a recorded copy only).

        The ideal resets' impulses and the checks are computed on the first call.

        Raises:
            TrajectoryError: the copy was not recorded (``record`` of `replay_batch`).
        """
        if self._make is None:
            raise TrajectoryError("replay_result needs a recorded copy (record=[...])")
        return self._make()


@dataclasses.dataclass(frozen=True)
class BatchResult:
    """The copies' results, in the order of the perturbations, and the batch's size and time.

    ``inputs`` (with ``log_inputs``): for each `mujoco.batch.Batch` of ``chunk`` copies, what
    its copies were given, in order: ``("ctrl", copies (k,), torques (k, nu))`` for each
    batched step (the copies stepped and their torques) and ``("state", (i,), state (1,
    nstate))`` for each state the engine wrote (a push, an impact, a reset; MuJoCo's
    ``mjSTATE_INTEGRATION``). Replayed open loop on the same initial states, they are the same
    work without the controller and the event logic (`gaitsim bench` times it so).
    """

    copies: list[CopyResult]
    steps: int
    sim_steps: int
    wall_time: float
    nthread: int
    inputs: tuple | None = None


def _check_args(perts, n, record, nthread, chunk, steps, trajectory) -> None:
    if not perts:
        raise TrajectoryError("replay_batch needs at least one perturbation (one per copy)")
    for p in perts:
        if not isinstance(p, Perturbation):
            raise TrajectoryError(f"perturbations must be Perturbation or None, got {p!r}")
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
    control_every: int = 1,
    controller: str = "auto",
    reanchor: str | bool = "support",
    log_inputs: bool = False,
    timestep: float | None = None,
    contact_timeconst: float | None = None,
    wbc_weights: WbcWeights | None = None,
    seat: bool = False,
) -> BatchResult:
    """Replays one perturbed copy of ``trajectory`` per perturbation, all in one batch.

    Args:
        trajectory: the reference (with a ``cyclic`` relabelling to chain more than one step).
        perturbations: one per copy (None: unperturbed).
        steps: chained steps each copy must complete (>= 1).
        friction: floor friction override for every copy, or None.
        gains: the controller's gains (None: its own, `replay.ReplayOptions.gains`).
        clock: ``"auto"``, ``"time"`` or ``"phase"`` (`replay.ReplayOptions`).
        record: indices of the copies whose samples are kept (and checked, `CopyResult.
            replay_result`).
        nthread: threads of the batch (0: all cores).
        chunk: copies per `mujoco.batch.Batch`; more copies run as consecutive batches of this
            size. The results do not depend on it; the speed does.
        control_every: control decimation (`replay.ReplayOptions.control_every`).
        controller: the controller of every copy (`replay.ReplayOptions.controller`).
        reanchor: `replay.ReplayOptions.reanchor`.
        log_inputs: keep what the copies were given (`BatchResult.inputs`).
        timestep: `replay.ReplayOptions.timestep`.
        contact_timeconst: `replay.ReplayOptions.contact_timeconst`.
        wbc_weights: `replay.ReplayOptions.wbc_weights`.
        seat: `replay.ReplayOptions.seat`.

    Returns:
        The `BatchResult`.

    Raises:
        TrajectoryError: bad arguments, or a trajectory that cannot be chained.
    """
    wall0 = time.perf_counter()
    options = ReplayOptions(
        steps=steps,
        friction=friction,
        clock=clock,
        gains=gains,
        control_every=control_every,
        controller=controller,
        reanchor=reanchor,
        timestep=timestep,
        contact_timeconst=contact_timeconst,
        wbc_weights=wbc_weights,
        seat=seat,
    )
    perts = [Perturbation() if p is None else p for p in perturbations]
    n = len(perts)
    record = sorted({int(i) for i in record})
    _check_args(perts, n, record, nthread, chunk, steps, trajectory)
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
                control_every=control_every,
                controller=controller,
                reanchor=reanchor,
                log_inputs=log_inputs,
                timestep=timestep,
                contact_timeconst=contact_timeconst,
                wbc_weights=wbc_weights,
                seat=seat,
            )
            for lo in range(0, n, chunk)
        ]
        inputs = None
        if log_inputs:  # one log per batch, with the copies numbered as in `perturbations`
            inputs = tuple(
                tuple((kind, ids + lo, v) for kind, ids, v in part.inputs[0])
                for lo, part in zip(range(0, n, chunk), parts, strict=True)
            )
        return BatchResult(
            copies=[c for part in parts for c in part.copies],
            steps=options.steps,
            sim_steps=sum(part.sim_steps for part in parts),
            wall_time=time.perf_counter() - wall0,
            nthread=parts[0].nthread,
            inputs=inputs,
        )
    return _run(trajectory, perts, options, record, int(nthread), wall0, log_inputs)


def _run(trajectory, perts, options, record, nthread, wall0, log_inputs) -> BatchResult:
    """One batch of copies through the engine."""
    contact = {"timestep": options.timestep, "timeconst": options.contact_timeconst}
    nominal, _ = load_bipeds(trajectory, options.friction, None, **contact)
    options = resolved(options, trajectory, nominal)
    mu = dynamics.floor_friction(nominal)
    # (simulated biped, controller's ControlSet) per distinct model perturbation
    variants: dict[tuple, tuple] = {}
    keys = []
    for p in perts:
        key = (p.mass_scale, p.inertia_scale, p.torque_limit)
        if key not in variants:
            sim, ctl = (nominal, nominal) if key == (1.0, 1.0, None) else load_bipeds(
                trajectory, options.friction, p, **contact
            )  # fmt: skip
            cs = ControlSet(
                ctl, options.gains, mu=mu, controller=options.controller,
                wbc_weights=options.wbc_weights,
            )  # fmt: skip
            variants[key] = (sim, cs)
        keys.append(key)
    sims = [variants[key][0] for key in keys]
    own = np.array([p.mass_scale == 1.0 and p.inertia_scale == 1.0 for p in perts])
    states = np.empty((len(perts), mujoco.mj_stateSize(nominal.model, _STATE)))
    scratch: dict[int, mujoco.MjData] = {}
    for i, p in enumerate(perts):
        m = sims[i].model
        if id(m) not in scratch:  # one MjData per distinct model (not one per copy)
            scratch[id(m)] = mujoco.MjData(m)
        d = scratch[id(m)]
        initial_state(trajectory, sims[i], d, p, seated=options.seat)
        mujoco.mj_getState(m, d, states[i], _STATE)
    backend = BatchBackend([b.model for b in sims], states, nthread)
    view = None if own.all() else BatchView(nominal.model, len(perts), nthread)
    engine = Engine(
        trajectory,
        options,
        nominal,
        sims,
        [variants[key][1] for key in keys],
        [None if p.is_identity() else p for p in perts],
        backend,
        view=view,
        own=own,
        record=set(record),
        mu=mu,
    )
    if log_inputs:
        engine.input_log = []
    runs = engine.run()
    refs: dict[tuple, list] = {}

    def maker(i: int) -> Callable[[], ReplayResult]:
        done: list[ReplayResult] = []

        def make() -> ReplayResult:
            if not done:
                if keys[i] not in refs:
                    refs[keys[i]] = reference_checks.check_reference(trajectory, sims[i], mu=mu)
                t0 = time.perf_counter()
                done.append(result_of(runs[i], sims[i], options, refs[keys[i]], mu=mu, wall0=t0))
            return done[0]

        return make

    copies = []
    for i, p in enumerate(perts):
        r = runs[i]
        arrays: dict = {}
        if r.record is not None:
            res = result_of_samples(r, sims[i])
            arrays = {**res, "_make": maker(i)}
        copies.append(
            CopyResult(
                perturbation=p,
                survived=bool(not r.fell and r.steps_completed == options.steps),
                steps_completed=r.steps_completed,
                fell=r.fell,
                failure=r.failure,
                clipped_steps=r.clipped_steps,
                samples=r.samples,
                **arrays,
            )
        )
    return BatchResult(
        copies=copies,
        steps=options.steps,
        sim_steps=int(sum(r.samples for r in runs)),
        wall_time=time.perf_counter() - wall0,
        nthread=backend.batch.nthread,
        inputs=None if engine.input_log is None else (tuple(engine.input_log),),
    )


def result_of_samples(run, biped) -> dict[str, np.ndarray]:
    """The recorded (t, qpos, qvel, qpos_ref, ctrl) of a copy (from its recorded states)."""
    rec = run.record
    nstate = rec.trimmed("state")
    nq, nv = biped.nq, biped.nv
    # RECORD_STATE is time | qpos | qvel | act | warmstart, in that order (mj_getState)
    return {
        "t": np.array(nstate[:, 0]),
        "qpos": np.array(nstate[:, 1 : 1 + nq]),
        "qvel": np.array(nstate[:, 1 + nq : 1 + nq + nv]),
        "qpos_ref": np.array(rec.trimmed("qref")),
        "ctrl": np.array(rec.trimmed("ctrl")),
    }
