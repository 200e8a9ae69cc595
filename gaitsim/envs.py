"""dm_control environments for the gaitsim bipeds: ``load(model, task="track", gait=...)``.

Suite style: one `Physics` subclass per model with named accessors (frames and units in each
docstring) and a `TrackTask` (`dm_control.suite.base.Task`) that tracks a reference gait.

Physics is built from the compiled model of `gaitsim.models.load_model` through
``dm_control.mujoco.wrapper.MjModel`` (no XML round trip, so no 6-digit rounding).

The tracking task:

* ``initialize_episode`` puts the biped at the gait's initial state (``qpos[0]``, ``qvel[0]``);
  physics time 0 is the gait's ``t[0]``.
* Observations (an ``OrderedDict`` of float64 arrays), following dm_control's walker: nothing
  depends on where the biped is along the floor (no absolute ``rootx``). ``position`` (nq - 1,)
  is ``qpos`` without ``rootx`` (rootz m, then the angles, rad), ``velocity`` (nv,) is ``qvel``
  (m/s, rad/s), ``orientations`` (nbody - 1, 2) the xx and xz entries of every body's world
  rotation (walker's ``orientations``); the phase: ``phase_index`` (index of the phase in the
  step's schedule), ``phase_progress`` and ``step_progress`` (fractions in [0, 1]),
  ``phase_kind`` (one-hot over `gaitsim.trajectory.PHASE_KINDS`); the reference at the current
  time, linearly interpolated between samples, steps chained with ``gait.step(k, biped)`` when
  the gait has a cyclic relabelling: ``reference_position`` (nq - 1,), ``reference_velocity``
  (nv,) and ``reference_dx`` (m, the reference's rootx minus the biped's: how far ahead the
  reference is); and ``hip_height`` (m), ``trunk_pitch`` (rad), ``contact_heights`` (nsites,) m
  and ``ground_reaction`` (2, 3) N.
* Actions are the actuator torques, N*m, in ``ctrl`` order, bounded per joint
  (`torque_bounds`): the actuator's ``ctrlrange`` where it is limited (no gaitsim model limits
  it); else, for a joint that carries a flat foot (the ankles of ``kaddar9``), the largest
  torque the foot can pass to the floor before it tips, ``m g`` times the farthest heel or toe
  (horizontally, at the ``home`` pose; 59.7 N*m for ``kaddar9``), since a larger torque only
  spins the foot (±300 N*m on the 0.68 kg foot made MuJoCo report ``mjWARN_BADQACC`` within
  0.2 s); else ``±torque_bound`` (default 300 N*m). Actions outside the bounds are clipped.
  Uniform random actions inside the bounds never break the physics of any model or variant
  (tests/test_envs.py runs them; the swing foot of ``kaddar9`` still spins up to about
  1,400 rad/s under them, with no joint damping in the paper's model).
* Reward ``exp(-||q_ref - q||^2 / sigma^2)`` over the actuated joint angles, in [0, 1]
  (default ``sigma`` = 0.5 rad).
* A fall (hip height < 0.5 m or |trunk pitch| > 1 rad) ends the episode with discount 0. A gait
  without cyclic relabelling ends at its last sample with discount 1; a cyclic one runs until
  ``time_limit``.
* Without a gait, the reference is `standing_reference`: the model's ``home`` pose held still
  (double support on every contact site), chained forever.
"""

from __future__ import annotations

import collections
import math
import os
from collections.abc import Mapping
from typing import Any

import mujoco
import numpy as np
from dm_control import mujoco as dm_mujoco
from dm_control.mujoco import wrapper
from dm_control.rl import control
from dm_control.suite import base
from dm_env import specs

from gaitsim import models
from gaitsim.errors import ModelError
from gaitsim.trajectory import PHASE_KINDS, Cyclic, GaitTrajectory, Phase, Provenance

__all__ = [
    "Aoustin7Physics",
    "DEFAULT_SIGMA",
    "DEFAULT_TORQUE_BOUND",
    "FALL_HIP_HEIGHT",
    "FALL_TRUNK_PITCH",
    "Kaddar9Physics",
    "Physics",
    "Roussel4Physics",
    "TASKS",
    "TrackTask",
    "load",
    "standing_reference",
    "torque_bounds",
]

_CONTROL_TIMESTEP = 0.01  # s: 10 physics steps of aoustin7 and roussel4 (1 ms), 20 of kaddar9
_DEFAULT_TIME_LIMIT = 10.0  # s
_STANDING_DURATION = 1.0  # s, one "step" of the standing reference (chained forever)
DEFAULT_SIGMA = 0.5  # rad, width of the tracking reward
DEFAULT_TORQUE_BOUND = 300.0  # N*m, action bound of an actuator without ctrlrange
FALL_HIP_HEIGHT = 0.5  # m, a hip below this is a fall
FALL_TRUNK_PITCH = 1.0  # rad, a trunk pitched further than this is a fall
_FORCE = slice(1, 4)  # force components in a contact sensor with data="found force torque pos"
_STEP_CACHE_SIZE = 4  # chained steps kept in memory
_TIME_EPS = 1e-9  # s, tolerance of "the gait has ended"


class Physics(dm_mujoco.Physics):
    """Physics of a gaitsim biped with named accessors.

    Every model has a ``trunk`` body carrying the root joints, a ``hip`` site, the contact
    sensors ``left_foot_contact`` and ``right_foot_contact`` (``data="found force torque pos"``,
    ``reduce="netforce"``) and one motor per actuated joint. Subclasses name the contact sites.
    """

    _CONTACT_SITES: tuple[str, ...] = ()
    _FOOT_SENSORS = ("left_foot_contact", "right_foot_contact")

    def actuated_joint_names(self) -> tuple[str, ...]:
        """Returns the joint driven by each actuator, in ``ctrl`` order."""
        ids = self.model.actuator_trnid[:, 0]
        return tuple(self.model.id2name(int(j), "joint") for j in ids)

    def joint_angles(self) -> np.ndarray:
        """Returns the actuated joint angles (nu,), rad (relative angles, as in ``qpos``)."""
        return self.named.data.qpos[list(self.actuated_joint_names())].copy()

    def joint_velocities(self) -> np.ndarray:
        """Returns the actuated joint velocities (nu,), rad/s."""
        return self.named.data.qvel[list(self.actuated_joint_names())].copy()

    def root_x_index(self) -> int:
        """Returns the ``qpos`` index of the ``rootx`` slide (the position along the floor)."""
        return int(self.model.jnt_qposadr[self.model.name2id("rootx", "joint")])

    def orientations(self) -> np.ndarray:
        """Returns the xx and xz entries of every moving body's world rotation (nbody - 1, 2).

        As dm_control's walker: in the x-z plane they are (cos, sin) of the body's pitch.
        """
        return self.data.xmat[1:, [0, 2]].copy()

    def hip_position(self) -> np.ndarray:
        """Returns the ``hip`` site in the world frame, (x, z) in m."""
        return self.named.data.site_xpos["hip"][[0, 2]].copy()

    def hip_height(self) -> float:
        """Returns the height of the ``hip`` site above the floor (world z), m."""
        return float(self.named.data.site_xpos["hip", "z"])

    def trunk_pitch(self) -> float:
        """Returns the trunk's rotation about the world +y axis, rad (positive leans forward).

        Zero for a model whose trunk has no rotational freedom (``roussel4``).
        """
        xmat = self.named.data.xmat["trunk"].reshape(3, 3)
        return float(math.atan2(xmat[0, 2], xmat[2, 2]))

    def contact_site_names(self) -> tuple[str, ...]:
        """Returns the contact site names, left foot first."""
        return self._CONTACT_SITES

    def contact_site_heights(self) -> np.ndarray:
        """Returns the world z of every contact site (nsites,), m, left foot first."""
        return self.named.data.site_xpos[list(self._CONTACT_SITES), "z"].copy()

    def foot_contact_forces(self) -> np.ndarray:
        """Returns the net force each foot exerts on the floor (2, 3), world frame, N.

        Rows: left, right foot; columns x, y, z. Read from the ``*_foot_contact`` sensors; a
        foot pressing on the floor has a negative z component.
        """
        data = self.named.data.sensordata
        return np.stack([data[name][_FORCE] for name in self._FOOT_SENSORS])

    def ground_reaction_forces(self) -> np.ndarray:
        """Returns the force the floor exerts on each foot (2, 3), world frame, N.

        Minus `foot_contact_forces`: rows left, right; the normal (z) component is >= 0.
        """
        return -self.foot_contact_forces()

    def feet_in_contact(self) -> np.ndarray:
        """Returns whether each foot (left, right) touches the floor, (2,) bool."""
        data = self.named.data.sensordata
        return np.array([data[name][0] > 0 for name in self._FOOT_SENSORS])


class Aoustin7Physics(Physics):
    """Physics of ``aoustin7`` (point feet ``left_tip``, ``right_tip``)."""

    _CONTACT_SITES = (
        models.MODELS["aoustin7"].contact_sites["left"]
        + models.MODELS["aoustin7"].contact_sites["right"]
    )


class Kaddar9Physics(Physics):
    """Physics of ``kaddar9`` (feet with ``*_heel`` and ``*_toe`` contact points)."""

    _CONTACT_SITES = (
        models.MODELS["kaddar9"].contact_sites["left"]
        + models.MODELS["kaddar9"].contact_sites["right"]
    )


class Roussel4Physics(Physics):
    """Physics of ``roussel4`` (point feet, trunk without rotation)."""

    _CONTACT_SITES = (
        models.MODELS["roussel4"].contact_sites["left"]
        + models.MODELS["roussel4"].contact_sites["right"]
    )


_PHYSICS: Mapping[str, type[Physics]] = {
    "aoustin7": Aoustin7Physics,
    "kaddar9": Kaddar9Physics,
    "roussel4": Roussel4Physics,
}


def standing_reference(
    biped: models.Biped, *, duration: float = _STANDING_DURATION
) -> GaitTrajectory:
    """Returns the model's ``home`` pose held still, as a cyclic reference.

    Args:
        biped: the loaded model.
        duration: time span of one step, s; the step chains forever (no mirroring, no
            advance), so the value only sets the ``step_progress`` observation's period.

    Returns:
        A two-sample trajectory in double support on every contact site.
    """
    q0 = biped.model.key("home").qpos.copy()
    zeros = np.zeros((2, biped.nv))
    return GaitTrajectory.from_biped(
        biped,
        t=np.array([0.0, duration]),
        qpos=np.stack([q0, q0]),
        qvel=zeros,
        qacc=zeros,
        phases=(Phase(0.0, duration, "double_support", biped.all_contact_sites),),
        cyclic=Cyclic(mirror=False, advance_x=0.0),
        provenance=Provenance(generator="gaitsim.envs.standing_reference"),
    )


class TrackTask(base.Task):
    """Tracks a reference gait with joint torques; see the module docstring for the MDP."""

    def __init__(
        self,
        gait: GaitTrajectory,
        biped: models.Biped,
        *,
        sigma: float = DEFAULT_SIGMA,
        torque_bound: float = DEFAULT_TORQUE_BOUND,
        random: np.random.RandomState | int | None = None,
    ) -> None:
        """Initialises the task.

        Args:
            gait: the reference, for ``biped``'s model and variant.
            biped: the loaded model (used to chain steps of a cyclic gait).
            sigma: reward width, rad (> 0).
            torque_bound: action bound of an actuator without ``ctrlrange``, N*m (> 0).
            random: seed or generator for `base.Task` (the task itself draws nothing).

        Raises:
            ModelError: a non-positive ``sigma`` or ``torque_bound``.
        """
        _check_positive("sigma", sigma)
        _check_positive("torque_bound", torque_bound)
        super().__init__(random=random)
        self._gait = gait
        self._biped = biped
        self._sigma = float(sigma)
        self._torque_bound = float(torque_bound)
        self._bounds: tuple[np.ndarray, np.ndarray] | None = None
        self._steps: collections.OrderedDict[int, GaitTrajectory] = collections.OrderedDict()

    @property
    def gait(self) -> GaitTrajectory:
        """The reference gait (step 0)."""
        return self._gait

    @property
    def sigma(self) -> float:
        """Reward width, rad."""
        return self._sigma

    # reference ----------------------------------------------------------------------------------
    def gait_time(self, physics: Physics) -> float:
        """Returns the gait time of the physics state, s (``t[0]`` + physics time)."""
        return float(self._gait.t[0]) + float(physics.time())

    def step_at(self, time: float) -> tuple[int, GaitTrajectory]:
        """Returns the step index k and the step (``gait.step(k, biped)``) holding at ``time``.

        A non-cyclic gait has one step; times past its end belong to it.
        """
        gait = self._gait
        if gait.cyclic is None:
            return 0, gait
        k = max(0, int(math.floor((time - float(gait.t[0])) / gait.duration)))
        step = self._steps.get(k)
        if step is None:
            step = gait.step(k, self._biped)
            self._steps[k] = step
            while len(self._steps) > _STEP_CACHE_SIZE:
                self._steps.popitem(last=False)
        return k, step

    def reference_at(self, time: float) -> tuple[np.ndarray, np.ndarray]:
        """Returns the reference ``qpos`` (nq,) and ``qvel`` (nv,) at a gait time, s.

        Linear interpolation between samples; clamped to the last sample of a non-cyclic gait.
        """
        _, step = self.step_at(time)
        t = min(max(time, float(step.t[0])), float(step.t[-1]))
        i = int(np.clip(np.searchsorted(step.t, t, side="right") - 1, 0, step.n_samples - 2))
        t0, t1 = float(step.t[i]), float(step.t[i + 1])
        w = (t - t0) / (t1 - t0)
        qpos = (1.0 - w) * step.qpos[i] + w * step.qpos[i + 1]
        qvel = (1.0 - w) * step.qvel[i] + w * step.qvel[i + 1]
        return qpos, qvel

    # base.Task ----------------------------------------------------------------------------------
    def initialize_episode(self, physics: Physics) -> None:
        """Sets the state to the gait's first sample (``qpos[0]``, ``qvel[0]``), zero control."""
        physics.data.qpos[:] = self._gait.qpos[0]
        physics.data.qvel[:] = self._gait.qvel[0]
        physics.data.ctrl[:] = 0.0
        super().initialize_episode(physics)

    def action_spec(self, physics: Physics) -> specs.BoundedArray:
        """Returns the per-joint torque bounds (nu,), N*m (`torque_bounds`)."""
        if self._bounds is None:
            self._bounds = torque_bounds(physics.model, torque_bound=self._torque_bound)
        lo, hi = self._bounds
        names = [physics.model.id2name(i, "actuator") for i in range(physics.model.nu)]
        return specs.BoundedArray(
            shape=(physics.model.nu,),
            dtype=np.float64,
            minimum=lo,
            maximum=hi,
            name="\t".join(names),
        )

    def before_step(self, action: np.ndarray, physics: Physics) -> None:
        """Applies the torques, clipped to the action bounds."""
        spec = self.action_spec(physics)
        physics.set_control(np.clip(np.asarray(action, dtype=float), spec.minimum, spec.maximum))

    def get_observation(self, physics: Physics) -> collections.OrderedDict[str, np.ndarray]:
        """Returns state, phase and reference (see the module docstring for the keys)."""
        time = self.gait_time(physics)
        _, step = self.step_at(time)
        t_in = min(max(time, float(step.t[0])), float(step.t[-1]))
        phase = step.phase_at(t_in)
        index = step.phases.index(phase)
        kind = np.zeros(len(PHASE_KINDS))
        kind[PHASE_KINDS.index(phase.kind)] = 1.0
        ref_qpos, ref_qvel = self.reference_at(time)
        rootx = physics.root_x_index()
        obs: collections.OrderedDict[str, np.ndarray] = collections.OrderedDict()
        obs["position"] = np.delete(physics.data.qpos, rootx)
        obs["velocity"] = physics.data.qvel.copy()
        obs["orientations"] = physics.orientations()
        obs["phase_index"] = np.array(float(index))
        obs["phase_progress"] = np.array((t_in - phase.t0) / (phase.t1 - phase.t0))
        obs["step_progress"] = np.array((t_in - float(step.t[0])) / step.duration)
        obs["phase_kind"] = kind
        obs["reference_position"] = np.delete(ref_qpos, rootx)
        obs["reference_velocity"] = ref_qvel
        obs["reference_dx"] = np.array(ref_qpos[rootx] - physics.data.qpos[rootx])
        obs["hip_height"] = np.array(physics.hip_height())
        obs["trunk_pitch"] = np.array(physics.trunk_pitch())
        obs["contact_heights"] = physics.contact_site_heights()
        obs["ground_reaction"] = physics.ground_reaction_forces()
        return obs

    def get_reward(self, physics: Physics) -> float:
        """Returns ``exp(-||q_ref - q||^2 / sigma^2)`` over the actuated joints, in [0, 1]."""
        ref_qpos, _ = self.reference_at(self.gait_time(physics))
        joints = list(physics.actuated_joint_names())
        adr = [physics.model.jnt_qposadr[physics.model.name2id(j, "joint")] for j in joints]
        err = ref_qpos[adr] - physics.data.qpos[adr]
        return float(np.exp(-float(err @ err) / self._sigma**2))

    def has_fallen(self, physics: Physics) -> bool:
        """Returns whether the hip is below 0.5 m or the trunk pitched beyond 1 rad."""
        return (
            physics.hip_height() < FALL_HIP_HEIGHT or abs(physics.trunk_pitch()) > FALL_TRUNK_PITCH
        )

    def get_termination(self, physics: Physics) -> float | None:
        """Returns 0.0 on a fall, 1.0 past the end of a non-cyclic gait, else None."""
        if self.has_fallen(physics):
            return 0.0
        if (
            self._gait.cyclic is None
            and self.gait_time(physics) >= float(self._gait.t[-1]) - _TIME_EPS
        ):
            return 1.0
        return None


TASKS: Mapping[str, type[TrackTask]] = {"track": TrackTask}


def torque_bounds(
    model: Any, *, torque_bound: float = DEFAULT_TORQUE_BOUND
) -> tuple[np.ndarray, np.ndarray]:
    """Returns the per-actuator torque bounds (lower, upper), each (nu,), N*m.

    Rules, in order: the actuator's ``ctrlrange`` if it is limited; for a joint whose body holds
    two or more contact sites (a flat foot: the ankle), ``m g r``, the torque that tips the
    foot about its heel or toe with the whole weight ``m g`` on it, ``r`` the largest horizontal
    distance from the joint to the foot's sites at the ``home`` pose; else ``±torque_bound``.

    Args:
        model: the compiled model (a `mujoco.MjModel`, or dm_control's wrapper of one) with a
            ``home`` keyframe and its contact sites named ``*_heel``, ``*_toe`` or ``*_tip``.
        torque_bound: the bound of every other joint, N*m (> 0).

    Returns:
        ``(lower, upper)`` with ``lower = -upper`` where no ctrlrange says otherwise.
    """
    m = getattr(model, "ptr", model)
    data = mujoco.MjData(m)
    data.qpos[:] = m.key("home").qpos
    mujoco.mj_kinematics(m, data)
    weight = float(m.body_subtreemass[1]) * float(np.linalg.norm(m.opt.gravity))
    sites = [i for i in range(m.nsite) if m.site(i).name.endswith(("_heel", "_toe", "_tip"))]
    hi = np.full(m.nu, float(torque_bound))
    for a in range(m.nu):
        joint = int(m.actuator_trnid[a, 0])
        body = int(m.jnt_bodyid[joint])
        on_body = [i for i in sites if int(m.site_bodyid[i]) == body]
        if len(on_body) >= 2:
            reach = max(abs(data.site_xpos[i][0] - data.xanchor[joint][0]) for i in on_body)
            hi[a] = min(hi[a], weight * reach)
    lo = -hi
    limited = m.actuator_ctrllimited.astype(bool)
    lo = np.where(limited, m.actuator_ctrlrange[:, 0], lo)
    hi = np.where(limited, m.actuator_ctrlrange[:, 1], hi)
    return lo, hi


def _check_positive(name: str, value: Any) -> float:
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ModelError(f"{name} must be a number > 0, got {value!r}") from None
    if not math.isfinite(x) or x <= 0:
        raise ModelError(f"{name} must be a finite number > 0, got {value!r}")
    return x


def _check_gait(model: str, gait: GaitTrajectory | str | os.PathLike[str]) -> GaitTrajectory:
    if isinstance(gait, str | os.PathLike):
        gait = GaitTrajectory.load(gait)
    if not isinstance(gait, GaitTrajectory):
        raise ModelError(
            f"gait must be a GaitTrajectory or a path to an .npz file, got {type(gait).__name__}"
        )
    if gait.model != model:
        raise ModelError(
            f"gait is for model {gait.model!r}, not {model!r}; load({gait.model!r}, gait=...)"
        )
    return gait


def load(
    model: str,
    task: str = "track",
    *,
    gait: GaitTrajectory | str | os.PathLike[str] | None = None,
    time_limit: float = _DEFAULT_TIME_LIMIT,
    control_timestep: float = _CONTROL_TIMESTEP,
    sigma: float = DEFAULT_SIGMA,
    torque_bound: float = DEFAULT_TORQUE_BOUND,
    variant: Mapping[str, Any] | None = None,
    random: np.random.RandomState | int | None = None,
) -> control.Environment:
    """Builds a dm_control environment of a biped tracking a gait.

    Args:
        model: one of `gaitsim.models.model_names`.
        task: one of `TASKS` (``"track"``).
        gait: the reference: a `GaitTrajectory` or the path of a saved one, for ``model``; its
            variant selects the model variant. None tracks `standing_reference`.
        time_limit: episode length, s (> 0; ``float("inf")`` for none).
        control_timestep: time between actions, s; a multiple of the model's timestep.
        sigma: reward width, rad.
        torque_bound: action bound of an actuator without ``ctrlrange``, N*m.
        variant: `gaitsim.models.load_model` options; only without a gait (a gait brings its
            own variant; a differing one is an error).
        random: seed or generator passed to the task.

    Returns:
        A `dm_control.rl.control.Environment`.

    Raises:
        ModelError: unknown model or task, a gait of another model or variant, bad timing.
        TrajectoryError: an unreadable or invalid gait file.
    """
    if model not in _PHYSICS:
        raise ModelError(f"unknown model {model!r}; available: {sorted(_PHYSICS)}")
    if task not in TASKS:
        raise ModelError(f"unknown task {task!r}; available: {sorted(TASKS)}")
    if not (isinstance(time_limit, int | float) and time_limit > 0):
        raise ModelError(f"time_limit must be a number > 0 s, got {time_limit!r}")
    control_timestep = _check_positive("control_timestep", control_timestep)
    if gait is None:
        biped = models.load_model(model, **dict(variant or {}))
        reference = standing_reference(biped)
    else:
        reference = _check_gait(model, gait)
        biped = models.load_model(model, **dict(reference.variant))
        if variant is not None and dict(models.load_model(model, **variant).variant) != dict(
            biped.variant
        ):
            raise ModelError(
                f"variant {dict(variant)} differs from the gait's {dict(reference.variant)};"
                " leave variant out when passing a gait"
            )
    physics = _PHYSICS[model].from_model(wrapper.MjModel(biped.model))
    dt = float(physics.model.opt.timestep)
    n_sub = control_timestep / dt
    if abs(n_sub - round(n_sub)) > 1e-6 or round(n_sub) < 1:
        raise ModelError(
            f"control_timestep must be a multiple of the model timestep {dt} s,"
            f" got {control_timestep}"
        )
    env_task = TASKS[task](reference, biped, sigma=sigma, torque_bound=torque_bound, random=random)
    return control.Environment(
        physics, env_task, time_limit=time_limit, control_timestep=control_timestep
    )
