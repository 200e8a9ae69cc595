"""The physics replay: track a reference gait in MuJoCo over N chained steps and judge it.

`replay` runs the one stepping engine (`replay.engine`) with one copy, then derives the
per-sample arrays from its record (`replay.record`), solves the ideal resets' impulses
(`replay.reset.solve_reset`) and runs every check (`replay.reference_checks`,
`replay.run_checks`).
"""

from __future__ import annotations

import dataclasses
import time
from typing import Any

import mujoco
import numpy as np

import gaitsim
from gaitsim import checks, dynamics, jsonio, models
from gaitsim.errors import TrajectoryError
from gaitsim.trajectory import GaitTrajectory
from replay import reference_checks
from replay.backends import SingleBackend
from replay.control import BASE_TRACKING, ControlSet, default_controller
from replay.controller import Gains, default_gains
from replay.engine import CopyRun, Engine
from replay.perturb import Perturbation, perturb_model, perturb_state
from replay.record import derive
from replay.reset import solve_reset
from replay.run_checks import segments, simulation_checks, takeoffs
from replay.seat import seat
from replay.steps import phase_variable
from replay.wbc import WbcWeights, default_task_gains, default_weights

__all__ = ["ReplayOptions", "ReplayResult", "Simulated", "replay", "simulate"]

CONTROLLERS = ("auto", "computed-torque", "feedforward", "wbc", "wbc-soft")
#: when the whole-body controllers move the reference to the actual foothold
#: (`ReplayOptions.reanchor`)
REANCHOR = ("support", "step", "off")


@dataclasses.dataclass(frozen=True)
class ReplayOptions:
    """Options of a replay.

    Attributes:
        steps: chained steps to replay (>= 1).
        reset: ``"ideal"`` (Dirac impulses written into qvel) or ``"pulse"``.
        pulse_width: width of each torque pulse in ``pulse`` mode, s.
        gains: the controller's PD gains; None (the default): the controller's own,
            `replay.controller.default_gains` (K_p 400, K_d 40) for computed torque and
            feedforward, `replay.wbc.default_task_gains` (1600, 80) for the whole-body
            controllers' tracking task (the result's options give the gains used).
        friction: floor friction override (also used by the impulsive solve and the checks);
            None keeps the model's.
        strict: raise `PhysicsDivergenceError` on a MuJoCo warning instead of ending the run
            as a failure.
        perturbation: what differs between the simulated biped and the controller's model
            (`replay.perturb.Perturbation`); None (or an identity perturbation) replays the
            nominal model through exactly the same code path.
        clock: what indexes the reference: ``"time"`` (time since the step began),
            ``"phase"`` (the stance angle, which must be monotone over the step: the actuated
            joints become functions of the unactuated angle, Aoustin & Formal'skii's "driven
            angles as functions of the undriven angle"), or ``"auto"``: phase in underactuated
            point-foot single support, time otherwise.
        controller: ``"auto"`` (the default: the controller that holds the most committed
            gaits of the model's kind, `replay.control.default_controller`: ``"wbc-soft"`` on
            flat feet, ``"computed-torque"`` on point feet; the result's options name the one
            used), ``"computed-torque"`` (contact-consistent inverse dynamics at the simulated
            state: `replay.controller.ComputedTorque` on one contact point,
            `replay.soft_contact.SoftContactComputedTorque`, MuJoCo's own soft contacts, on
            more than one) or ``"feedforward"`` (the reference's
            torques plus inertia-scaled PD, `replay.feedforward.FeedforwardPD`; needs a
            reference whose ``ctrl`` holds its torques), or a whole-body controller
            (`replay.wbc`): ``"wbc"``, the QP over accelerations, held-contact forces and
            torques with friction cones and contact stabilisation, or ``"wbc-soft"``, joint and
            floating-base tracking through MuJoCo's soft contacts.
        control_every: control decimation: the controller runs every N-th physics step of a
            copy and its torques are held in between (default 1: every step; 1 is the replay
            without decimation, bit for bit). The events (touchdowns, falls, resets) are still
            tested at every physics step.
        timestep: the simulation's physics step, s; None keeps the model's.
        contact_timeconst: the time constant of the feet's contacts with the floor (MuJoCo's
            ``solref[0]`` of the floor and of every contact geom), s; None keeps the model's.
            A stiffer contact (smaller) sinks less; MuJoCo needs it >= 2 timesteps. A verdict
            that changes with it is the soft contact's, not the gait's (kaddar9's card: the
            double-support slips vanish as the contact stiffens).
        reanchor: for the controllers that track the floating base (``"wbc"``,
            ``"wbc-soft"``): each step's reference is moved horizontally to where its stance
            point actually stands, so the hip is tracked over the actual foothold and not over
            the reference's. ``"support"`` (the default; also True): at the step's start (the
            front heel that landed, a point foot) and again after the step's passive impact
            (kaddar9's toe impact, where the single support begins: the front heel may have
            slid in the double support); ``"step"``: at the step's start only; ``"off"`` (also
            False): never, for comparison. Without it, a foot placed a few millimetres short
            makes the base task pull the hip towards a point the legs cannot reach, and the
            error grows with every step; a heel that slid in the double support leaves the
            single support's hip, and the swing heel's landing, that far off (measured on
            kaddar9: see its card). The joint-space controllers do not read the reference's hip
            position; for them it changes nothing.
        wbc_weights: the whole-body controllers' weights and contact gains
            (`replay.wbc.WbcWeights`); None (the default): `replay.wbc.default_weights`. The
            result's options give the weights used.
        seat: start with the first phase's held contact geoms on the floor, not in it
            (`replay.seat`: a pitched foot's contact sphere lies up to r (1 − cos θ) below its
            site, 0.17 mm on kaddar9's front heel at 2.1 m/s). For stiff contacts
            (``contact_timeconst`` well below the model's), where that penetration is a large
            initial force; default False: on the models' own soft contacts it held fewer
            committed gaits (kaddar9's card).
    """

    steps: int = 10
    reset: str = "ideal"
    pulse_width: float = 0.002
    gains: Gains | None = None
    friction: float | None = None
    clock: str = "auto"
    strict: bool = False
    perturbation: Perturbation | None = None
    controller: str = "auto"
    control_every: int = 1
    reanchor: str | bool = "support"
    timestep: float | None = None
    contact_timeconst: float | None = None
    wbc_weights: WbcWeights | None = None
    seat: bool = False

    def __post_init__(self) -> None:
        if self.clock not in ("auto", "time", "phase"):
            raise TrajectoryError(f"clock must be 'auto', 'time' or 'phase', got {self.clock!r}")
        if isinstance(self.reanchor, bool):  # True: the default, False: none
            object.__setattr__(self, "reanchor", "support" if self.reanchor else "off")
        if self.reanchor not in REANCHOR:
            raise TrajectoryError(
                f"reanchor must be one of {list(REANCHOR)} (or True, False), got {self.reanchor!r}"
            )
        if not isinstance(self.seat, bool):
            raise TrajectoryError(f"seat must be True or False, got {self.seat!r}")
        if self.controller not in CONTROLLERS:
            raise TrajectoryError(
                f"controller must be one of {list(CONTROLLERS)}, got {self.controller!r}"
            )
        if (
            isinstance(self.steps, bool)
            or not isinstance(self.steps, int | np.integer)
            or self.steps < 1
        ):
            raise TrajectoryError(f"steps must be an integer >= 1, got {self.steps!r}")
        if (
            isinstance(self.control_every, bool)
            or not isinstance(self.control_every, int | np.integer)
            or self.control_every < 1
        ):
            raise TrajectoryError(
                f"control_every must be an integer >= 1, got {self.control_every!r}"
            )
        if self.wbc_weights is not None and not isinstance(self.wbc_weights, WbcWeights):
            raise TrajectoryError(
                "wbc_weights must be a replay.wbc.WbcWeights or None,"
                f" got {type(self.wbc_weights).__name__}"
            )
        if self.reset not in ("ideal", "pulse"):
            raise TrajectoryError(f"reset must be 'ideal' or 'pulse', got {self.reset!r}")
        if not (np.isfinite(self.pulse_width) and self.pulse_width > 0):
            raise TrajectoryError(
                f"pulse_width must be a finite value > 0 s, got {self.pulse_width!r}"
            )
        if self.friction is not None and not (np.isfinite(self.friction) and self.friction >= 0):
            raise TrajectoryError(f"friction must be a finite value >= 0, got {self.friction!r}")
        for name in ("timestep", "contact_timeconst"):
            value = getattr(self, name)
            if value is not None and not (
                isinstance(value, int | float | np.floating)
                and not isinstance(value, bool)
                and np.isfinite(value)
                and value > 0
            ):
                raise TrajectoryError(f"{name} must be a finite value > 0 s, got {value!r}")


@dataclasses.dataclass(frozen=True)
class ReplayResult:
    """What the simulation did.

    Attributes:
        t: simulation times, (N,), s.
        qpos, qvel: measured state, (N, nq).
        qpos_ref: reference position at each sample, (N, nq).
        ctrl: applied torques, (N, nu), N*m.
        step: step index of each sample, (N,).
        contact_forces: ground force on each foot from the contact sensors, (N, 2) (F_x, F_z).
        contact_points: world (x, z) of each contact site, (N, 2).
        point_forces: ground force on each contact site from `mujoco.mj_contactForce`, (N, 2)
            (F_x, F_z), N.
        takeoffs: (step, time) at which the leaving foot's contact sensor first reads no
            contact after each reset.
        com: centre of mass (x, z), (N, 2).
        zmp: centre of pressure (x) of each foot's contacts from the sensors, (N,) (NaN off).
        touchdowns: (step, time, reference time) of each detected touchdown.
        resets: the impulsive resets.
        checks: every check result (reference and simulation).
        steps_completed: steps finished with a touchdown.
        fell: the run ended early: a fall, a missed touchdown or a diverging simulation.
        failure: why it ended early ("" when it did not).
        clipped_steps: controller calls whose torques were clipped to ctrlrange.
        wall_time: s.
        options: the options used.
    """

    t: np.ndarray
    qpos: np.ndarray
    qvel: np.ndarray
    qpos_ref: np.ndarray
    ctrl: np.ndarray
    step: np.ndarray
    contact_forces: dict
    contact_points: dict
    point_forces: dict
    takeoffs: list
    com: np.ndarray
    zmp: dict
    touchdowns: list
    resets: list
    checks: list
    steps_completed: int
    fell: bool
    failure: str
    clipped_steps: int
    wall_time: float
    options: ReplayOptions
    model: str = ""
    variant: dict = dataclasses.field(default_factory=dict)

    @property
    def passed(self) -> bool:
        """Every check holds and the run did not fall."""
        return not self.fell and all(c.passed for c in self.checks)

    def failed_checks(self) -> list[checks.CheckResult]:
        """The checks that do not hold."""
        return [c for c in self.checks if not c.passed]

    def tracking_error(self) -> np.ndarray:
        """Actuated-joint tracking error qpos_ref - qpos, (N, nu), rad."""
        dofs = models.load_model(self.model, **self.variant).actuated_dofs
        return self.qpos_ref[:, dofs] - self.qpos[:, dofs]

    def step_drift(self) -> list[dict[str, float]]:
        """Per step, the state error at its last sample.

        The error is max |qpos_ref - qpos| over the angles (actuated joints and the trunk
        pitch) in rad, and the hip height error in m.
        """
        biped = models.load_model(self.model, **self.variant)
        slides = (biped.root_index("x"), biped.root_index("z"))
        angles = [i for i in range(biped.nq) if i not in slides]
        z = biped.root_index("z")
        out = []
        for k in np.unique(self.step):
            last = int(np.flatnonzero(self.step == k)[-1])
            err = self.qpos_ref[last] - self.qpos[last]
            out.append(
                {
                    "step": int(k),
                    "angle_rad": float(np.max(np.abs(err[angles]))),
                    "hip_height_m": float(abs(err[z])),
                }
            )
        return out

    def verdict(self, push_margin: Any = None) -> Any:
        """The `replay.verdict.Verdict` of the run (with a `replay.push_margin.PushMargin`)."""
        from replay.verdict import verdict_of

        return verdict_of(self, push_margin)

    def report(self, push_margin: Any = None) -> dict[str, Any]:
        """Returns the machine-readable report (JSON data, deterministic for identical inputs).

        Its ``verdict`` is `verdict` (with ``push_margin`` when one was measured).
        """
        err = self.tracking_error()
        return jsonio.to_jsonable(
            {
                "passed": self.passed,
                "versions": gaitsim.versions(),
                "model": self.model,
                "variant": dict(self.variant),
                "options": {
                    "steps": self.options.steps,
                    "reset": self.options.reset,
                    "pulse_width": self.options.pulse_width,
                    "gains": dataclasses.asdict(self.options.gains),
                    "friction": self.options.friction,
                    "clock": self.options.clock,
                    "controller": self.options.controller,
                    "control_every": self.options.control_every,
                    "reanchor": self.options.reanchor,
                    "seat": self.options.seat,
                    "timestep": self.options.timestep,
                    "contact_timeconst": self.options.contact_timeconst,
                    "wbc_weights": dataclasses.asdict(self.options.wbc_weights),
                },
                "steps_completed": self.steps_completed,
                "fell": self.fell,
                "failure": self.failure,
                "checks": [c.to_json() for c in self.checks],
                "failed": [
                    f"{c.source}:{c.name}" + (f" (step {c.step})" if c.step is not None else "")
                    for c in self.failed_checks()
                ],
                "tracking": {
                    "rms_rad": float(np.sqrt(np.mean(err**2))) if err.size else 0.0,
                    "max_rad": float(np.max(np.abs(err))) if err.size else 0.0,
                },
                "step_drift": self.step_drift(),
                "touchdowns": [
                    {"step": s, "time": t, "reference_time": r, "early_s": r - t}
                    for s, t, r in self.touchdowns
                ],
                "resets": [r.to_json() for r in self.resets],
                "clipped_steps": self.clipped_steps,
                "sim_time": float(self.t[-1]) if self.t.size else 0.0,
                "samples": int(self.t.size),
                "verdict": self.verdict(push_margin).to_json(),
            }
        )


def _floor_contact_geoms(biped: models.Biped) -> list[int]:
    """The floor and every foot contact geom: what the friction and contact options set."""
    m = biped.model
    return [m.geom(biped.floor_geom).id, *(m.geom(n).id for n in biped.all_contact_geoms)]


def _set_friction(biped: models.Biped, mu: float) -> None:
    biped.model.geom_friction[_floor_contact_geoms(biped), 0] = mu


def contact_of(biped: models.Biped) -> tuple[float, float]:
    """The biped's (physics step, feet-floor contact time constant), s."""
    m = biped.model
    return float(m.opt.timestep), float(np.min(m.geom_solref[_floor_contact_geoms(biped), 0]))


def _set_contact(b: models.Biped, timestep: float | None, timeconst: float | None) -> None:
    """Sets the physics step and the feet-floor contacts' time constant; checks the pair."""
    if timestep is not None:
        b.model.opt.timestep = timestep
    if timeconst is not None:
        b.model.geom_solref[_floor_contact_geoms(b), 0] = timeconst
    if timestep is not None or timeconst is not None:
        dt, tc = contact_of(b)
        if tc < 2 * dt:  # MuJoCo would silently clamp it to 2 timesteps
            raise TrajectoryError(
                f"contact_timeconst must be >= 2 x timestep = {2 * dt:g} s (MuJoCo clamps a"
                f" stiffer contact to that), got {tc:g} s"
            )


def load_bipeds(
    trajectory: GaitTrajectory,
    friction: float | None,
    pert: Perturbation | None,
    *,
    timestep: float | None = None,
    timeconst: float | None = None,
) -> tuple[models.Biped, models.Biped]:
    """The (simulated, controller's) bipeds of a replay: one object when ``pert`` is None.

    ``timestep`` and ``timeconst`` (`ReplayOptions.timestep`, ``contact_timeconst``) are set
    on both: the soft-contact controllers plan with the simulation's contacts.
    """

    def load() -> models.Biped:
        b = models.load_model(trajectory.model, **trajectory.variant)
        if friction is not None:
            _set_friction(b, friction)
        _set_contact(b, timestep, timeconst)
        return b

    sim = load()
    if pert is None:
        return sim, sim
    ctl = load()
    perturb_model(sim, pert, controller=ctl)
    return sim, ctl


def initial_state(
    trajectory: GaitTrajectory,
    biped: models.Biped,
    data: mujoco.MjData,
    pert,
    *,
    seated: bool = False,
) -> None:
    """Writes the reference's initial state into ``data``, with the perturbation's noise.

    With ``seated`` (`ReplayOptions.seat`) the configuration is seated on the floor first
    (`replay.seat`), before the noise. Only the state is written (what `mujoco.mj_getState`
    reads); the backends compute its stages themselves.
    """
    mujoco.mj_resetData(biped.model, data)
    data.qpos[:] = trajectory.qpos[0]
    data.qvel[:] = trajectory.qvel[0]
    if seated:
        seat(biped, data, trajectory.phases[0].contacts)
    if pert is not None and not pert.is_identity():
        perturb_state(biped, data, pert, stance=trajectory.phases[0].contacts)


def result_of(
    run: CopyRun,
    biped: models.Biped,
    options: ReplayOptions,
    reference: list[checks.CheckResult],
    *,
    mu: float,
    wall0: float,
) -> ReplayResult:
    """The `ReplayResult` of one recorded copy: derived samples, solved resets, every check."""
    rec = run.record
    d = derive(biped, rec)
    resets = [
        solve_reset(biped, r, mu=mu) if r.mode == "ideal" and not np.isfinite(r.W) else r
        for r in run.resets
    ]
    step = rec.trimmed("step").astype(int)
    result = ReplayResult(
        t=d.t,
        qpos=d.qpos,
        qvel=d.qvel,
        qpos_ref=np.array(rec.trimmed("qref")),
        ctrl=np.array(rec.trimmed("ctrl")),
        step=step,
        contact_forces=d.contact_forces,
        contact_points=d.contact_points,
        point_forces=d.point_forces,
        takeoffs=takeoffs(biped, d.t, step, d.contact_forces, resets),
        com=d.com,
        zmp=d.zmp,
        touchdowns=run.touchdowns,
        resets=resets,
        checks=[],
        steps_completed=run.steps_completed,
        fell=run.fell,
        failure=run.failure,
        clipped_steps=run.clipped_steps,
        wall_time=0.0,
        options=options,
        model=biped.name,
        variant=dict(biped.variant),
    )
    bounds = [(k, a, b, segments(rec.held, a, b)) for k, a, b in run.bounds]
    found = list(reference) + simulation_checks(biped, result, bounds, mu=mu)
    return dataclasses.replace(result, checks=found, wall_time=time.perf_counter() - wall0)


def replay(
    trajectory: GaitTrajectory, *, options: ReplayOptions | None = None, **kwargs: Any
) -> ReplayResult:
    """Replays a reference gait in MuJoCo under computed torque over chained steps.

    The run is `replay.engine.Engine` with one copy (`replay.batch.replay_batch` runs the same
    engine with many); the impulses of the ``ideal`` resets and every check are computed after
    it.

    Args:
        trajectory: the reference (with a ``cyclic`` relabelling to chain more than one step).
        options: `ReplayOptions`; keyword arguments override its fields.
        **kwargs: fields of `ReplayOptions` that override ``options`` (``steps=10``, ...).

    Returns:
        The `ReplayResult`, with every reference and simulation check.

    Raises:
        TrajectoryError: bad options, or a trajectory that cannot be chained.
        PhysicsDivergenceError: MuJoCo reported a warning (diverging simulation).
    """
    options = dataclasses.replace(options or ReplayOptions(), **kwargs)
    wall0 = time.perf_counter()
    sim = simulate(trajectory, options)
    reference = reference_checks.check_reference(trajectory, sim.biped, mu=sim.mu)
    return result_of(sim.run, sim.biped, sim.options, reference, mu=sim.mu, wall0=wall0)


@dataclasses.dataclass(frozen=True)
class Simulated:
    """The engine's run of one copy, before anything is derived or checked (`simulate`)."""

    run: CopyRun
    biped: models.Biped
    nominal: models.Biped
    mu: float
    options: ReplayOptions  # with the controller and gains made concrete (`resolved`)


def resolved(
    options: ReplayOptions, trajectory: GaitTrajectory, biped: models.Biped | None = None
) -> ReplayOptions:
    """``options`` with its controller, gains, weights and contact made concrete.

    ``"auto"`` becomes the controller it stands for on the trajectory's biped (``biped`` where
    the caller has it loaded; `replay.control.default_controller`), None the gains of that
    controller (`ReplayOptions.gains`), None weights `replay.wbc.default_weights`, and a None
    ``timestep`` or ``contact_timeconst`` the model's (``biped``'s where given: it carries the
    options' contact already).
    """
    controller, gains = options.controller, options.gains
    weights = default_weights() if options.wbc_weights is None else options.wbc_weights
    if biped is None and (
        controller == "auto" or options.timestep is None or options.contact_timeconst is None
    ):
        biped = models.load_model(trajectory.model, **trajectory.variant)
    if controller == "auto":
        controller = default_controller(biped)
    if gains is None:
        gains = default_task_gains() if controller in BASE_TRACKING else default_gains()
    timestep, timeconst = options.timestep, options.contact_timeconst
    if timestep is None or timeconst is None:
        model_dt, model_tc = contact_of(biped)
        timestep = model_dt if timestep is None else timestep
        timeconst = model_tc if timeconst is None else timeconst
    same = (controller, timestep, timeconst) == (
        options.controller,
        options.timestep,
        options.contact_timeconst,
    )
    if same and gains is options.gains and weights is options.wbc_weights:
        return options
    return dataclasses.replace(
        options, controller=controller, gains=gains, timestep=timestep,
        contact_timeconst=timeconst, wbc_weights=weights,
    )  # fmt: skip


def simulate(trajectory: GaitTrajectory, options: ReplayOptions) -> Simulated:
    """The stepping part of `replay`: the engine's run of one copy, with its record.

    Raises:
        TrajectoryError: a trajectory that cannot be chained.
        PhysicsDivergenceError: MuJoCo reported a warning in ``strict`` mode.
    """
    if options.steps > 1 and trajectory.cyclic is None:
        raise TrajectoryError(
            "steps > 1 needs a trajectory with a cyclic relabelling, got cyclic=None"
        )
    pert = options.perturbation
    if pert is not None and pert.is_identity():
        pert = None
    biped, nominal = load_bipeds(
        trajectory, options.friction, pert, timestep=options.timestep,
        timeconst=options.contact_timeconst,
    )  # fmt: skip
    options = resolved(options, trajectory, nominal)
    mu = dynamics.floor_friction(nominal)
    data = mujoco.MjData(biped.model)
    initial_state(trajectory, biped, data, pert, seated=options.seat)
    own = pert is None or (pert.mass_scale == 1.0 and pert.inertia_scale == 1.0)
    view = None if own else SingleBackend(nominal.model, mujoco.MjData(nominal.model))
    control = ControlSet(
        nominal, options.gains, mu=mu, controller=options.controller,
        wbc_weights=options.wbc_weights,
    )  # fmt: skip
    engine = Engine(
        trajectory,
        options,
        nominal,
        [biped],
        [control],
        [pert],
        SingleBackend(biped.model, data),
        view=view,
        own=np.array([own]),
        record={0},
        mu=mu,
    )
    (run,) = engine.run()
    return Simulated(run, biped, nominal, mu, options)


# the name the tests and older callers use
_phase_variable = phase_variable
