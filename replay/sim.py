"""The physics replay: track a reference gait in MuJoCo over N chained steps and judge it.

Size: the stepping loop, its options and result and the per-phase checks of one replay;
the loop is shared with `replay.batch` in the replay-engine rewrite (one engine for 1..N copies).
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Sequence
from typing import Any

import mujoco
import numpy as np

import gaitsim
from gaitsim import checks, dynamics, jsonio, models
from gaitsim.errors import GaitsimError, PhysicsDivergenceError, TrajectoryError
from gaitsim.trajectory import GaitTrajectory
from replay import reference_checks
from replay.controller import (
    BatchComputedTorque,
    ComputedTorque,
    Gains,
    Kinematics,
    _dot_sparse,
    default_gains,
)
from replay.feedforward import FeedforwardPD
from replay.perturb import Perturbation, apply_push, perturb_model, perturb_state
from replay.reset import ResetRecord, apply_impact, apply_reset
from replay.soft_contact import SoftContactComputedTorque

__all__ = ["ReplayOptions", "ReplayResult", "replay"]

_TOUCHDOWN_FRACTION = 0.5  # a touchdown counts only after this fraction of the step
_LATE_FRACTION = 0.25  # a step whose touchdown is later than T (1 + this) has failed
_SETTLE = 0.02  # s after a reset during which soft-contact transients are not judged
_FALL_HEIGHT = 0.5  # m, hip height below which the biped has fallen
_SLIP_TOL = 2e-3  # m, stance-tip drift allowed per step
_GRAZE_TOL = (
    1e-3  # m, how far below z = 0 a swing point may dip (soft-contact sinkage of the stance point)
)
_FORCE_TOL = 1e-3  # N, friction and unilateral slack for soft contacts
CONTROLLERS = ("computed-torque", "feedforward")
_CTRL_ABSURD = 1e5  # N*m, torques beyond this mean the controller has diverged
_RMS_TOL = np.radians(1.0)
_MAX_TOL = np.radians(5.0)


@dataclasses.dataclass(frozen=True)
class ReplayOptions:
    """Options of a replay.

    Attributes:
        steps: chained steps to replay (>= 1).
        reset: ``"ideal"`` (Dirac impulses written into qvel) or ``"pulse"``.
        pulse_width: width of each torque pulse in ``pulse`` mode, s.
        gains: computed-torque gains (`replay.controller.default_gains`).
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
        controller: ``"computed-torque"`` (contact-consistent inverse dynamics at the simulated
            state: `replay.controller.ComputedTorque` on one contact point,
            `replay.soft_contact.SoftContactComputedTorque`, MuJoCo's own soft contacts, on
            more than one) or ``"feedforward"`` (the reference's
            torques plus inertia-scaled PD, `replay.feedforward.FeedforwardPD`; needs a
            reference whose ``ctrl`` holds its torques).
    """

    steps: int = 10
    reset: str = "ideal"
    pulse_width: float = 0.002
    gains: Gains = dataclasses.field(default_factory=default_gains)
    friction: float | None = None
    clock: str = "auto"
    strict: bool = False
    perturbation: Perturbation | None = None
    controller: str = "computed-torque"

    def __post_init__(self) -> None:
        if self.clock not in ("auto", "time", "phase"):
            raise TrajectoryError(f"clock must be 'auto', 'time' or 'phase', got {self.clock!r}")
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
        if self.reset not in ("ideal", "pulse"):
            raise TrajectoryError(f"reset must be 'ideal' or 'pulse', got {self.reset!r}")
        if not (np.isfinite(self.pulse_width) and self.pulse_width > 0):
            raise TrajectoryError(
                f"pulse_width must be a finite value > 0 s, got {self.pulse_width!r}"
            )
        if self.friction is not None and not (np.isfinite(self.friction) and self.friction >= 0):
            raise TrajectoryError(f"friction must be a finite value >= 0, got {self.friction!r}")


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
        angles = [i for i, n in enumerate(biped.joint_names) if n not in ("rootx", "rootz")]
        z = biped.joint_index("rootz")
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

    def report(self) -> dict[str, Any]:
        """Returns the machine-readable report (JSON data, deterministic for identical inputs)."""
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
            }
        )


@dataclasses.dataclass(frozen=True)
class _Step:
    """What the replay needs of step k's reference (shared with `replay.batch`).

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

    @classmethod
    def make(cls, trajectory: GaitTrajectory, k: int, biped: models.Biped, clock: str) -> _Step:
        ref = trajectory.step(k, biped) if k else trajectory
        resets_ev = [e for e in ref.events if e.kind == "impulsive_reset"]
        event = resets_ev[0] if resets_ev else None
        landing = event.contacts[0] if event is not None else None
        hind = [c for c in event.contacts if c != landing][0] if event is not None else None
        row, s_ref = _phase_variable(biped, ref, clock)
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
        )

    def reference_time(self, qpos: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """The reference time (n,) of states ``qpos`` (n, nq) reached ``tau`` (n,) into the step."""
        if self.row is None:
            return np.asarray(tau, float)
        return np.interp(_dot_sparse(qpos, self.row_terms), self.s_ref, self.t_rel)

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


def _phase_variable(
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


def _warnings(data: mujoco.MjData) -> list[str]:
    n = int(mujoco.mjtWarning.mjNWARNING)
    return [mujoco.mjtWarning(i).name for i in range(n) if data.warning[i].number > 0]


def _set_friction(biped: models.Biped, mu: float) -> None:
    m = biped.model
    for g in [m.geom("floor").id, *(m.geom(s).id for s in biped.all_contact_sites)]:
        m.geom_friction[g, 0] = mu


def replay(
    trajectory: GaitTrajectory, *, options: ReplayOptions | None = None, **kwargs: Any
) -> ReplayResult:
    """Replays a reference gait in MuJoCo under computed torque over chained steps.

    Args:
        trajectory: the reference (with a ``cyclic`` relabelling to chain more than one step).
        options: `ReplayOptions`; keyword arguments override its fields.
        **kwargs: fields of `ReplayOptions` that override ``options`` (``steps=10``, ...).

    Returns:
        The `ReplayResult`, with every reference and simulation check.

    Raises:
        TrajectoryError: bad options, or a trajectory that cannot be chained.
        PhysicsDivergenceError: MuJoCo reported a warning (diverging simulation).

    Size: the stepping loop with its event logic (touchdowns, impacts, resets, pushes, falls,
    divergence); merged with `replay.batch` into one engine in the replay-engine rewrite.
    """
    options = dataclasses.replace(options or ReplayOptions(), **kwargs)
    if options.steps > 1 and trajectory.cyclic is None:
        raise TrajectoryError(
            "steps > 1 needs a trajectory with a cyclic relabelling, got cyclic=None"
        )
    wall0 = time.perf_counter()
    biped = models.load_model(trajectory.model, **trajectory.variant)
    if options.friction is not None:
        _set_friction(biped, options.friction)
    pert = options.perturbation
    if pert is not None and pert.is_identity():
        pert = None
    nominal = biped  # the controller's model
    if pert is not None:
        nominal = models.load_model(trajectory.model, **trajectory.variant)
        if options.friction is not None:
            _set_friction(nominal, options.friction)
        perturb_model(biped, pert, controller=nominal)
    mu = dynamics.floor_friction(nominal)
    m = biped.model
    data = mujoco.MjData(m)
    data.qpos[:] = trajectory.qpos[0]
    data.qvel[:] = trajectory.qvel[0]
    mujoco.mj_forward(m, data)
    if pert is not None:
        perturb_state(biped, data, pert, stance=trajectory.phases[0].contacts)
    cdata = data if pert is None else mujoco.MjData(nominal.model)  # controller's view
    pushed = pert is None or pert.push_impulse == 0.0
    ctl = ComputedTorque(nominal, options.gains, mu=mu)
    fast = BatchComputedTorque(nominal, options.gains)
    soft = SoftContactComputedTorque(nominal, options.gains)
    feedforward = (
        FeedforwardPD(nominal, options.gains) if options.controller == "feedforward" else None
    )
    fast_clipped = 0
    sites = biped.all_contact_sites
    sensor_adr = {
        side: m.sensor_adr[m.sensor(f"{side}_foot_contact").id] for side in ("left", "right")
    }
    site_ids = {s: m.site(s).id for s in sites}
    floor_id = m.geom("floor").id
    geom_site = {m.geom(s).id: s for s in sites}  # each contact geom shares its site's name
    wrench = np.zeros(6)
    point_forces: dict[str, list] = {s: [] for s in sites}
    dt = m.opt.timestep

    def heights() -> dict[str, float]:
        return {s: data.site_xpos[sid][2] for s, sid in site_ids.items()}

    rec: dict[str, list] = {k: [] for k in ("t", "qpos", "qvel", "qref", "ctrl", "step", "com")}
    forces = {side: [] for side in ("left", "right")}
    zmp = {side: [] for side in ("left", "right")}
    points = {s: [] for s in sites}
    touchdowns: list[tuple[int, float, float]] = []
    resets: list[ResetRecord] = []
    results: list[checks.CheckResult] = list(
        reference_checks.check_reference(trajectory, biped, mu=mu)
    )
    step_bounds: list[tuple[int, int, int, list]] = []  # (step, first, last sample, phases)
    held_sets: list[tuple[str, ...]] = []  # the contact set the controller holds, per sample
    fell = False
    failure = ""
    completed = 0
    step_start = 0.0
    for k in range(options.steps):
        st = _Step.make(trajectory, k, biped, options.clock)
        ref, duration, phase, event, landing = st.ref, st.duration, st.phase, st.event, st.landing
        first = len(rec["t"])
        touched = False
        impacted = False
        row = st.row
        while True:
            if (
                not pushed
                and k == pert.push_step
                and data.time - step_start >= pert.push_phase * duration
            ):
                apply_push(biped, data, pert.push_impulse)
                pushed = True
            mujoco.mj_step1(m, data)  # position and velocity stages at the current state
            if cdata is not data:
                cdata.qpos[:], cdata.qvel[:], cdata.time = data.qpos, data.qvel, data.time
                mujoco.mj_forward(nominal.model, cdata)
            tau = data.time - step_start
            if data.site("hip").xpos[2] < _FALL_HEIGHT:
                failure = f"fell: hip below {_FALL_HEIGHT} m at t = {data.time:.4f} s"
                fell = True
                break
            imp = st.impact if not impacted else None
            if imp is not None and tau > _TOUCHDOWN_FRACTION * imp.t:
                # the passive impact within the step
                if imp.touches(heights()):
                    mujoco.mj_forward(m, data)
                    resets.append(
                        apply_impact(
                            biped,
                            data,
                            step=k,
                            reference_time=imp.t,
                            held=imp.held,
                            landing=imp.landing,
                            hind=imp.hind,
                        )
                    )
                    impacted = True
                    step_start = data.time - imp.resume()  # the reference resumes after it
                    continue
                if tau > imp.t + _LATE_FRACTION * duration:
                    fell = True
                    failure = (
                        f"missed impact: no contact of {imp.landing}"
                        f" by {imp.t + _LATE_FRACTION * duration:.3f} s into step {k}"
                    )
                    break
            if landing is not None and tau > _TOUCHDOWN_FRACTION * duration:
                stance = (phase or ref.phases[-1]).contacts
                if touches(heights(), stance, landing):
                    touched = True
                    break
            if landing is None and tau >= duration - 0.5 * dt:
                break  # no impulsive reset: the step ends on time (passive impacts are MuJoCo's)
            if tau > duration * (1 + _LATE_FRACTION):
                if landing is not None:  # a missed touchdown ends the run
                    fell = True
                    failure = (
                        f"missed touchdown: no contact of {landing}"
                        f" by {duration * (1 + _LATE_FRACTION):.3f} s"
                    )
                break
            # the reference at the current stance angle (phase clock) or time
            tau_ref = st.reference_time(np.array(data.qpos)[None], np.array([tau]))
            qr, vr, ar = st.interp(tau_ref)
            contacts = st.contacts(float(tau_ref[0]))
            if feedforward is not None:
                ctrl = feedforward(cdata, qr[0], vr[0], st.ctrl(tau_ref)[0])
            elif fast.covers(contacts):  # the code path of `replay.batch`, with n = 1
                raw = fast(Kinematics.from_data(cdata), qr, vr, ar, contacts, phase_row=row)[0]
                ctrl = np.clip(raw, ctl.lo, ctl.hi)
                fast_clipped += bool(np.any(ctrl != raw))
            elif len(contacts) > 1 and row is None:  # MuJoCo's soft contacts plan the reactions
                ctrl = soft(cdata, qr[0], vr[0], ar[0])
            else:
                ctrl, _ = ctl(cdata, qr[0], vr[0], ar[0], contacts, phase_row=row)
            qr = qr[0]
            if not np.all(np.isfinite(ctrl)) or np.max(np.abs(ctrl)) > _CTRL_ABSURD:
                failure = (
                    f"controller torques diverged at t = {data.time:.4f} s"
                    f" (max |ctrl| {np.max(np.abs(ctrl)):.3g} N*m)"
                )
                fell = True
                break
            rec["t"].append(data.time)
            rec["qpos"].append(np.array(data.qpos))
            rec["qvel"].append(np.array(data.qvel))
            rec["qref"].append(qr)
            rec["ctrl"].append(ctrl)
            rec["step"].append(k)
            held_sets.append(contacts)
            rec["com"].append(np.array(data.subtree_com[1][[0, 2]]))
            for s, sid in site_ids.items():
                points[s].append(np.array(data.site_xpos[sid][[0, 2]]))
            data.ctrl[:] = ctrl
            mujoco.mj_step2(
                m, data
            )  # constraint forces and sensors of the recorded state; integrate
            site_f = {site: np.zeros(2) for site in sites}
            for i in range(data.ncon):
                con = data.contact[i]
                geom = con.geom2 if con.geom1 == floor_id else con.geom1
                if geom in geom_site:
                    mujoco.mj_contactForce(m, data, i, wrench)
                    f_world = con.frame.reshape(3, 3).T @ wrench[:3]  # force on geom2 by geom1
                    sign = 1.0 if con.geom2 == geom else -1.0  # ground reaction on the foot
                    site_f[geom_site[geom]] += sign * f_world[[0, 2]]
            for site in sites:
                point_forces[site].append(site_f[site])
            for side, adr in sensor_adr.items():
                found = data.sensordata[adr] > 0
                f = -data.sensordata[adr + 1 : adr + 4]  # ground reaction on the foot
                forces[side].append([f[0], f[2]])
                # the centre of pressure of a foot whose contacts carry no load is undefined
                # (MuJoCo writes 0)
                loaded = found and f[2] > _FORCE_TOL
                zmp[side].append(data.sensordata[adr + 7] if loaded else np.nan)
            warn = _warnings(data)
            if warn or not np.all(np.isfinite(data.qvel)):
                failure = f"MuJoCo diverged at t = {data.time:.4f} s: {warn or ['non-finite qvel']}"
                if options.strict:
                    raise PhysicsDivergenceError(failure)
                fell = True
                break
        last = len(rec["t"])
        step_bounds.append((k, first, last, _segments(held_sets, first, last)))
        if fell:
            break
        if not touched:  # a step without reset event ended on time
            completed += 1
            step_start = data.time
            continue
        touchdowns.append((k, float(data.time - step_start), float(event.t - ref.t[0])))
        hind = st.hind
        mujoco.mj_forward(m, data)
        try:
            record = apply_reset(
                biped,
                data,
                step=k,
                reference_time=float(event.t - ref.t[0]),
                event_data=dict(event.data),
                hind=hind,
                landing=landing,
                mode=options.reset,
                pulse_width=options.pulse_width,
                mu=mu,
            )
        except GaitsimError as exc:  # the run ends here: a failed run, with its cause
            failure = f"impulsive reset failed at step {k}: {exc}"
            if options.strict:
                raise PhysicsDivergenceError(failure) from exc
            fell = True
            break
        resets.append(record)
        completed += 1
        step_start = data.time
    arr = {k: np.array(v) for k, v in rec.items()}
    # a run that ended before its first sample still has (0, n) arrays
    widths = {"qpos": biped.nq, "qvel": biped.nv, "qref": biped.nq, "ctrl": biped.nu}
    for key, width in widths.items():
        arr[key] = arr[key].reshape(-1, width)
    result_forces = {side: np.array(v).reshape(-1, 2) for side, v in forces.items()}
    result = ReplayResult(
        t=arr["t"],
        qpos=arr["qpos"],
        qvel=arr["qvel"],
        qpos_ref=arr["qref"],
        ctrl=arr["ctrl"],
        step=arr["step"].astype(int),
        contact_forces=result_forces,
        contact_points={s: np.array(v).reshape(-1, 2) for s, v in points.items()},
        point_forces={s: np.array(v).reshape(-1, 2) for s, v in point_forces.items()},
        takeoffs=_takeoffs(arr["t"], arr["step"].astype(int), result_forces, resets),
        com=arr["com"].reshape(-1, 2),
        zmp={s: np.array(v) for s, v in zmp.items()},
        touchdowns=touchdowns,
        resets=resets,
        checks=[],
        steps_completed=completed,
        fell=fell,
        failure=failure,
        clipped_steps=ctl.clipped_steps
        + soft.clipped_steps
        + fast_clipped
        + (feedforward.clipped_steps if feedforward is not None else 0),
        wall_time=0.0,
        options=options,
        model=biped.name,
        variant=dict(biped.variant),
    )
    results += _simulation_checks(biped, result, step_bounds, mu=mu)
    return dataclasses.replace(result, checks=results, wall_time=time.perf_counter() - wall0)


def _segments(held: list, first: int, last: int) -> list[tuple[int, int, tuple[str, ...]]]:
    """The runs of one contact set among samples ``first:last``: (first, last, contacts) each."""
    out: list[tuple[int, int, tuple[str, ...]]] = []
    for i in range(first, last):
        if out and held[i] == out[-1][2]:
            out[-1] = (out[-1][0], i + 1, out[-1][2])
        else:
            out.append((i, i + 1, held[i]))
    return out


def _simulation_checks(
    biped: models.Biped, res: ReplayResult, bounds: list, *, mu: float
) -> list[checks.CheckResult]:
    """Checks of the measured run.

    Size: one block per check of the table in `gaitsim.checks`, per phase segment.

    ``bounds`` holds (step, first sample, last sample, phases), the phases as the runs of one
    held contact set, (first, last, contacts) each: the feet holding contacts are judged for
    unilateral force, friction, slip and (flat) the ZMP; a foot holding none for clearance.
    """
    out: list[checks.CheckResult] = []
    src = "simulation"
    dofs = biped.actuated_dofs
    names = [biped.joint_names[d] for d in dofs]
    p = {row.symbol: row.value for row in biped.parameters}
    for k, first, last, phases in bounds:
        if last <= first:
            continue
        sl = slice(first, last)
        t = res.t[sl]
        for j, (a, b, stance) in enumerate(phases):
            ts = res.t[a:b]
            # transients after a reset (a later step) or an impact (a later phase) are not judged
            settle = ts >= ts[0] + _SETTLE if (k or j) else np.ones(ts.size, bool)
            sides = list(dict.fromkeys(c.split("_", 1)[0] for c in stance))
            for side in sides:
                f = res.contact_forces[side][a:b]
                on = {"source": src, "step": k, "tol": _FORCE_TOL, "contact": f"{side} foot"}
                out.append(checks.unilateral(ts[settle], f[settle, 1], **on))
                out.append(checks.friction_cone(ts[settle], f[settle], mu=mu, **on))
            for site in stance:
                x = res.contact_points[site][a:b, 0]
                out.append(
                    checks.no_slip(ts[settle], x[settle], tol=_SLIP_TOL, step=k, contact=site)
                )
            for side in sides:
                foot = biped.contact_sites[side]
                if len(foot) == 2 and set(foot) <= set(stance):  # flat foot: Kaddar (14)
                    ankle = _ankle_x(biped, res.qpos[a:b], side)
                    z = res.zmp[side][a:b]
                    ok = settle & np.isfinite(z)
                    out.append(
                        checks.zmp(
                            ts[ok],
                            z[ok],
                            ankle[ok],
                            heel=p["l_p"],
                            toe=p["l_d"],
                            source=src,
                            step=k,
                            tol=1e-4,
                        )
                    )
            for side in ("left", "right"):
                if side in sides or side not in biped.contact_sites:
                    continue
                swing_sites = biped.contact_sites[side]
                heights = np.min(
                    np.stack([res.contact_points[s][a:b, 1] for s in swing_sites]), axis=0
                )
                interior = (ts > ts[0] + _SETTLE) & (np.arange(a, b) < last - 1)
                out.append(
                    checks.clearance(
                        ts[interior],
                        heights[interior],
                        source=src,
                        step=k,
                        tol=_GRAZE_TOL,
                        contact=f"{side} foot",
                    )
                )
        err = res.qpos_ref[sl][:, dofs] - res.qpos[sl][:, dofs]
        out.append(checks.tracking(t, err, rms_tol=_RMS_TOL, max_tol=_MAX_TOL, step=k, names=names))
        hip = res.qpos[sl][:, biped.joint_index("rootz")] + biped.model.body("trunk").pos[2]
        out.append(checks.fall(t, hip, min_height=_FALL_HEIGHT, step=k))
        out += checks.model_limits(biped, t, res.qpos[sl], res.ctrl[sl], source=src, step=k)
    if res.fell:
        last = bounds[-1][0] if bounds else 0
        out.append(
            checks.CheckResult(
                "completed",
                src,
                last,
                False,
                float(res.steps_completed),
                -1.0,
                0.0,
                float(res.t[-1]) if res.t.size else 0.0,
                "steps",
                res.failure,
            )
        )
    for r in res.resets:
        imp = {name: np.asarray(v) for name, v in r.ground_impulses.items()}
        if not r.feasible:
            out.append(
                checks.CheckResult(
                    "impulsive_unilateral",
                    src,
                    r.step,
                    False,
                    float("nan"),
                    float("-inf"),
                    0.0,
                    r.time,
                    "N*s",
                    r.detail.splitlines()[0][:200],
                )
            )
            continue
        out.append(checks.impulsive_unilateral(r.time, imp, source=src, step=r.step, tol=1e-9))
        out.append(checks.impulsive_friction(r.time, imp, mu=mu, source=src, step=r.step, tol=1e-9))
        # take-off: the hind contact leaves upward and carries no force in the next step
        d = dynamics.state(biped, r.qpos_after, r.qvel_after)
        hind = biped.contact_sites[r.hind.split("_", 1)[0]]  # every point of the leaving foot
        vz = min(float(dynamics.contact_velocity(biped, d, (s,))[0, 1]) for s in hind)
        # the leaving foot's swing: the next step after a reset that ends a step, the rest of
        # the step after a passive impact within it
        nxt = res.step == (r.step if r.mode == "impact" else r.step + 1)
        side = r.hind.split("_", 1)[0]
        window = nxt & (res.t >= r.time + _SETTLE)
        if window.any():  # up to 80 % of the swing: its own touchdown is not a take-off failure
            t_next = res.t[window]
            window &= res.t <= t_next[0] + 0.8 * (t_next[-1] - t_next[0])
        later = float(np.max(res.contact_forces[side][window, 1])) if window.any() else 0.0
        out.append(
            checks.takeoff(
                r.time,
                vz,
                source=src,
                step=r.step,
                tol=1e-9,
                contact=",".join(hind),
                later_force=later,
                force_tol=_FORCE_TOL,
            )
        )
    return out


def _ankle_x(biped: models.Biped, qpos: np.ndarray, side: str) -> np.ndarray:
    """World x of the ankle of one foot along ``qpos`` (N, nq), m."""
    data = mujoco.MjData(biped.model)
    out = np.empty(len(qpos))
    sid = biped.model.site(f"{side}_ankle").id
    for i, q in enumerate(qpos):
        data.qpos[:] = q
        mujoco.mj_kinematics(biped.model, data)
        out[i] = data.site_xpos[sid][0]
    return out


def _takeoffs(
    t: np.ndarray, step: np.ndarray, forces: dict, resets: list
) -> list[tuple[int, float]]:
    """First sample after each reset at which the leaving foot carries no normal force."""
    out = []
    for r in resets:
        side = r.hind.split("_", 1)[0]
        swing = (step == r.step) & (t >= r.time) if r.mode == "impact" else step == r.step + 1
        after = np.flatnonzero(swing & (forces[side][:, 1] <= 0.0)) if forces[side].size else []
        if len(after):
            out.append((r.step, float(t[after[0]])))
    return out
