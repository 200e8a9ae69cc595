"""Impulsive velocity resets at the actual touchdown.

The resets that end a step are ``ideal`` Dirac impulses or a finite ``pulse`` of impulsive
torques; a passive impact within a step (the kaddar9 toe impact) is the rigid impact map
(`apply_impact`).
"""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np

from gaitsim import dynamics, impulsive, jsonio
from gaitsim.errors import GaitsimError
from gaitsim.models import Biped

__all__ = [
    "ResetRecord",
    "apply_impact",
    "apply_reset",
    "ideal_reset",
    "solve_reset",
    "target_velocity",
]

_SUBSTEPS = 20  # MuJoCo steps per torque pulse


@dataclasses.dataclass(frozen=True)
class ResetRecord:
    """One impulsive reset as it happened in the replay.

    Attributes:
        step: the step that ended.
        time: simulation time of the actual touchdown, s.
        reference_time: the reference event time, s (from the step's start).
        mode: ``"ideal"`` or ``"pulse"`` (an impulsive double support that ends the step), or
            ``"impact"`` (a passive impact within the step, `apply_impact`).
        qvel_before: measured velocity at touchdown, (nv,).
        qvel_target: reference post-impulse velocity made consistent with the actual landing
            contact (least change in the kinetic-energy metric), (nv,).
        qvel_after: velocity after the reset, (nv,) (equal to the target for ``ideal``).
        qpos_after: configuration after the reset, (nq,) (unchanged by an ``ideal`` reset).
        I_minus, I_plus: joint impulses used, (nu,), N*m*s.
        I_minus_ref, I_plus_ref: the reference impulses, (nu,).
        ground_impulses: impulsive ground reactions used, by name, (2,) N*s.
        W: work of the impulses used, J.
        velocity_error: max |qvel_after - qvel_target| over the actuated joints, rad/s.
        peak_torque: largest |torque| applied during a pulse, N*m (0 for ``ideal``).
        feasible: an impulsive control satisfying the unilateral and take-off constraints exists.
        detail: why not, when infeasible.
        hind: the contact site that takes off.
        landing: the contact site that lands.
        reference: the reference event's data (its optimum: the warm start of the least-work
            solve, `gaitsim.impulsive.solve_double_support`); not in the report.
    """

    step: int
    time: float
    reference_time: float
    mode: str
    qvel_before: np.ndarray
    qvel_target: np.ndarray
    qvel_after: np.ndarray
    qpos_after: np.ndarray
    I_minus: np.ndarray
    I_plus: np.ndarray
    I_minus_ref: np.ndarray
    I_plus_ref: np.ndarray
    ground_impulses: dict
    W: float
    velocity_error: float
    peak_torque: float
    feasible: bool
    detail: str = ""
    hind: str = ""
    landing: str = ""
    reference: dict = dataclasses.field(default_factory=dict, repr=False, compare=False)

    def to_json(self) -> dict:
        """Returns the record as JSON data (`gaitsim.jsonio`: arrays as lists, NaN as None)."""
        fields = [f.name for f in dataclasses.fields(self) if f.name != "reference"]
        return jsonio.to_jsonable({name: getattr(self, name) for name in fields})


def target_velocity(
    biped: Biped, data: mujoco.MjData, qvel_ref: np.ndarray, landing: str
) -> np.ndarray:
    """Projects the reference post-impulse velocity onto ``J_landing qvel = 0``.

    The projection is at the actual configuration, with the least change in the metric of the
    mass matrix; ``data`` must hold the position stage (MuJoCo's factor of M, ``qLD``).
    """
    jac = dynamics.contact_jacobian(biped, data, (landing,))
    minv_jt = np.empty_like(jac)  # rows: M^-1 J^T, by MuJoCo's own factor of M (data.qLD)
    mujoco.mj_solveM(biped.model, data, minv_jt, jac)
    a, b = jac @ minv_jt.T, jac @ qvel_ref  # one contact point: 2 x 2, solved in closed form
    det = a[0, 0] * a[1, 1] - a[0, 1] * a[1, 0]
    lam = np.array([a[1, 1] * b[0] - a[0, 1] * b[1], a[0, 0] * b[1] - a[1, 0] * b[0]]) / det
    return qvel_ref - minv_jt.T @ lam


def apply_reset(
    biped: Biped,
    data: mujoco.MjData,
    *,
    step: int,
    reference_time: float,
    event_data: dict,
    hind: str,
    landing: str,
    mode: str,
    pulse_width: float,
    mu: float | None,
    starts: int = 2,
) -> ResetRecord:
    """Performs the reset on ``data`` (in place) and returns what happened.

    ``ideal``: the impulses of least work (eqs 4-10) that take the measured velocity to the
    target are computed at the actual configuration and the target is written into ``qvel``.
    ``pulse``: the same impulses are applied as torques I^-/width then I^+/width over two
    pulses of ``width`` each (MuJoCo's contacts supply the ground impulses, at a timestep of
    width/20 and a contact time constant of two such steps, so the soft contact can deliver its
    impulse within the pulse), and the velocity error against the ideal target is reported.
    """
    m = biped.model
    qvel_before = np.array(data.qvel)
    qvel_ref = np.asarray(event_data["qvel_a"], float)
    target = target_velocity(biped, data, qvel_ref, landing)
    feasible, detail = True, ""
    try:
        ds = impulsive.solve_double_support(
            biped,
            np.array(data.qpos),
            qvel_before,
            target,
            hind=hind,
            landing=landing,
            mu=mu,
            starts=starts,
            polish=1,
            warm=event_data,
        )
        i_minus, i_plus, w = ds.I_minus, ds.I_plus, ds.W
        ground = {
            "R1_minus": ds.impulse_R1_minus,
            "R2": ds.impulse_R2,
            "R2_plus": ds.impulse_R2_plus,
        }
    except GaitsimError as exc:
        feasible, detail = False, str(exc)
        # no admissible impulsive control: the least-norm impulses of eqs (4)-(7) for the record
        ds = None
        i_minus = i_plus = np.zeros(biped.nu)
        w, ground = float("nan"), {}
    peak = 0.0
    if mode == "ideal" or ds is None:
        data.qvel[:] = target
        mujoco.mj_forward(m, data)
    else:
        dt = m.opt.timestep
        geoms = [m.geom(biped.floor_geom).id, *(m.geom(g).id for g in biped.all_contact_geoms)]
        solref = np.array(m.geom_solref[geoms])
        m.opt.timestep = pulse_width / _SUBSTEPS
        # the soft contact must act within the pulse: time constant 2 substeps (MuJoCo's minimum)
        m.geom_solref[geoms] = [2.0 * m.opt.timestep, 1.0]
        try:
            for impulse in (i_minus, i_plus):
                torque = impulse / pulse_width
                peak = max(peak, float(np.max(np.abs(torque))))
                data.ctrl[:] = torque
                for _ in range(_SUBSTEPS):
                    mujoco.mj_step(m, data)
        finally:
            m.opt.timestep = dt
            m.geom_solref[geoms] = solref
            data.ctrl[:] = 0.0
        mujoco.mj_forward(m, data)
    dofs = biped.actuated_dofs
    return ResetRecord(
        step=step,
        time=float(data.time),
        reference_time=float(reference_time),
        mode=mode,
        qvel_before=qvel_before,
        qvel_target=target,
        qvel_after=np.array(data.qvel),
        qpos_after=np.array(data.qpos),
        I_minus=np.asarray(i_minus),
        I_plus=np.asarray(i_plus),
        I_minus_ref=np.asarray(event_data.get("I_minus", np.zeros(biped.nu))),
        I_plus_ref=np.asarray(event_data.get("I_plus", np.zeros(biped.nu))),
        ground_impulses=ground,
        W=float(w),
        velocity_error=float(np.max(np.abs(np.array(data.qvel)[dofs] - target[dofs]))),
        peak_torque=peak,
        feasible=feasible,
        detail=detail,
        hind=hind,
        landing=landing,
        reference=dict(event_data),
    )


def ideal_reset(
    biped: Biped,
    data: mujoco.MjData,
    *,
    step: int,
    reference_time: float,
    event_data: dict,
    hind: str,
    landing: str,
) -> ResetRecord:
    """The ``ideal`` reset without its impulse solve: writes the target velocity into ``data``.

    The velocity after an ideal reset is the target (`target_velocity`), whatever impulses
    realise it, so the stepping loop needs no solve; the returned record holds no impulses yet
    (W is NaN) until `solve_reset` computes them, after the run. `apply_reset` with
    ``mode="ideal"`` gives the same state and, with `solve_reset`, the same record.
    """
    qvel_before = np.array(data.qvel)
    target = target_velocity(biped, data, np.asarray(event_data["qvel_a"], float), landing)
    data.qvel[:] = target  # the state only: the engine computes the stages of every reset copy
    dofs = biped.actuated_dofs
    zeros = np.zeros(biped.nu)
    return ResetRecord(
        step=step,
        time=float(data.time),
        reference_time=float(reference_time),
        mode="ideal",
        qvel_before=qvel_before,
        qvel_target=target,
        qvel_after=np.array(data.qvel),
        qpos_after=np.array(data.qpos),
        I_minus=zeros,
        I_plus=zeros,
        I_minus_ref=np.asarray(event_data.get("I_minus", zeros)),
        I_plus_ref=np.asarray(event_data.get("I_plus", zeros)),
        ground_impulses={},
        W=float("nan"),
        velocity_error=float(np.max(np.abs(np.array(data.qvel)[dofs] - target[dofs]))),
        peak_torque=0.0,
        feasible=True,
        hind=hind,
        landing=landing,
        reference=dict(event_data),
    )


def solve_reset(biped: Biped, record: ResetRecord, *, mu: float | None, starts: int = 2):
    """The record of an `ideal_reset` with the impulses of least work solved (after the run).

    The solve is `gaitsim.impulsive.solve_double_support` at the record's configuration, from its
    measured velocity to its target, warm-started from the reference event's optimum
    (``record.reference``), as `apply_reset` runs it in the loop: the same impulses, W and
    feasibility.
    """
    try:
        ds = impulsive.solve_double_support(
            biped,
            np.array(record.qpos_after),
            np.array(record.qvel_before),
            np.array(record.qvel_target),
            hind=record.hind,
            landing=record.landing,
            mu=mu,
            starts=starts,
            polish=1,
            warm=record.reference,
        )
    except GaitsimError as exc:
        zeros = np.zeros(biped.nu)
        return dataclasses.replace(
            record, I_minus=zeros, I_plus=zeros, ground_impulses={}, W=float("nan"),
            feasible=False, detail=str(exc),
        )  # fmt: skip
    ground = {"R1_minus": ds.impulse_R1_minus, "R2": ds.impulse_R2, "R2_plus": ds.impulse_R2_plus}
    return dataclasses.replace(
        record, I_minus=np.asarray(ds.I_minus), I_plus=np.asarray(ds.I_plus),
        ground_impulses=ground, W=float(ds.W), feasible=True, detail="",
    )  # fmt: skip


def apply_impact(
    biped: Biped,
    data: mujoco.MjData,
    *,
    step: int,
    reference_time: float,
    held: tuple[str, ...],
    landing: str,
    hind: str,
) -> ResetRecord:
    """A passive rigid impact at the actual touchdown, on ``data`` in place.

    `gaitsim.dynamics.impact_map`, Kaddar et al. (2015) eqs (3)-(5), at the actual state: finite
    torques, so no joint impulses; ground impulses on the contact points ``held`` after the
    impact (the landing foot) with ``J_held qvel+ = 0``, the leaving foot (``hind``) free:
    ``M (qvel+ - qvel-) = J_held^T I``. The impulses of a flat foot's two points are split as
    its net impulsive wrench fixes them: the normal parts by the moment, the tangential part in
    proportion to the normal ones (the split the friction check judges most favourably). The
    checks of the replay judge the record: unilateral and friction-cone impulses, and the take-off
    of ``hind`` (its points' vertical velocity after the impact).
    """
    impact = dynamics.impact_map(biped, data, held)
    qvel_before = impact.qvel_before
    points = np.array(impact.impulses)
    normal = points[:, 1]
    if points.shape[0] > 1 and np.all(normal > 0):
        points[:, 0] = points[:, 0].sum() * normal / normal.sum()
    data.qvel[:] = impact.qvel_after
    mujoco.mj_forward(biped.model, data)
    zeros = np.zeros(biped.nu)
    return ResetRecord(
        step=step,
        time=float(data.time),
        reference_time=float(reference_time),
        mode="impact",
        qvel_before=qvel_before,
        qvel_target=impact.qvel_after,
        qvel_after=np.array(data.qvel),
        qpos_after=np.array(data.qpos),
        I_minus=zeros,
        I_plus=zeros,
        I_minus_ref=zeros,
        I_plus_ref=zeros,
        ground_impulses={s: points[i] for i, s in enumerate(held)},
        W=0.0,
        velocity_error=0.0,
        peak_torque=0.0,
        feasible=True,
        hind=hind,
        landing=landing,
    )
