"""Rerun recording of a replay: the biped in 3D, contact forces, ZMP, CoM, plots and events.

`write_rrd` writes one ``.rrd`` file through a file sink (no viewer is spawned) with the default
layout stored in it; ``rerun run.rrd`` opens it. `log_replay` logs into any
`rerun.RecordingStream` (a viewer, a notebook, a file). Everything time-varying is sent as
columns (`rerun.RecordingStream.send_columns`), never one ``log`` call per sample.

Timelines: ``sim_time`` (duration, s) and ``step`` (sequence: the gait step of each sample).

Entities (world frame: x forward, y left, z up, m):

==================================  ========================================================
``/world/<body>``                   body pose per sample (`mujoco.mj_kinematics` of ``qpos``)
``/world/<body>/<geom>``            the body's visible geoms (capsule, box, sphere, ...), static
``/world/reference/<body>/<geom>``  the reference pose ``qpos_ref`` as a translucent ghost
``/world/ground``                   the floor (z = 0)
``/world/grf/<side>``               ground reaction on each foot, 1 mm per N, at its CoP
``/world/zmp/<side>``               centre of pressure (ZMP on flat ground) while in contact
``/world/support/<side>``           heel-to-toe support interval (footed models)
``/world/com``, ``/world/com_path`` centre of mass and its trajectory
``/plots/joints/<joint>``           measured and reference angle of each actuated joint, rad
``/plots/tracking_error``           reference - measured, per actuated joint, rad
``/plots/torque``                   applied torques, N*m (``/reference``: the gait's own)
``/plots/force/<side>``             normal and tangential ground force, N
``/plots/friction/<side>``          friction-cone usage ``|F_t| / (mu F_n)`` and its limit 1
``/plots/zmp/<side>``               ZMP x and the support interval, m
``/plots/com``                      CoM x and z, m
``/plots/checks/<source>/<check>``  each check's margin per step and ``-tolerance``
``/events``                         touchdowns, impulsive resets, check failures (text log)
``/report``                         the check table (markdown)
==================================  ========================================================

Size: the entities logged and the blueprint that lays them out must name the same paths;
they are kept in one module so that a panel can never point at an entity never logged.
"""

from __future__ import annotations

import dataclasses
import os
import uuid
from collections.abc import Sequence
from pathlib import Path

import mujoco
import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from gaitsim import dynamics, models
from gaitsim.atomic import atomic_path
from gaitsim.errors import TrajectoryError
from gaitsim.trajectory import GaitTrajectory
from replay.sim import ReplayResult

__all__ = [
    "STEP_TIMELINE",
    "TIMELINE",
    "default_blueprint",
    "log_replay",
    "tracking_entity",
    "write_rrd",
]

APPLICATION_ID = "gaitsim"
TIMELINE = "sim_time"  # duration timeline, s
STEP_TIMELINE = "step"  # sequence timeline: gait step index

_FORCE_SCALE = 1e-3  # m/N, arrow length per newton of ground reaction
_MIN_NORMAL = 1.0  # N, below this normal force the friction usage |F_t|/(mu F_n) is NaN
_IN_CONTACT = 1e-9  # N, a foot whose net force exceeds this carries an arrow
_VISIBLE_GROUPS = 3  # geom groups 0..2 are visible by default in MuJoCo (3 = collision)
_GHOST_RGBA = (230, 230, 230, 70)
_SIDE_RGBA = {"left": (89, 140, 217, 255), "right": (217, 115, 89, 255)}
_COM_RGBA = (250, 200, 40, 255)
_GROUND_RGBA = (60, 80, 100, 255)
_GROUND_MARGIN = 1.0  # m of floor beyond the walked span
_GROUND_HALF_WIDTH = 0.6  # m
_RESERVED = ("reference", "ground", "grf", "zmp", "support", "com", "com_path")


@dataclasses.dataclass(frozen=True)
class _Kinematics:
    """World-frame kinematics of every sample.

    Attributes:
        xpos: body positions, (N, nbody, 3), m.
        xquat: body orientations, (N, nbody, 4), MuJoCo's (w, x, y, z).
        site_xpos: site positions, (N, nsite, 3), m.
        com: centre of mass of the whole model, (N, 3), m.
    """

    xpos: np.ndarray
    xquat: np.ndarray
    site_xpos: np.ndarray
    com: np.ndarray


def _kinematics(model: mujoco.MjModel, qpos: np.ndarray) -> _Kinematics:
    data = mujoco.MjData(model)
    n = qpos.shape[0]
    xpos = np.empty((n, model.nbody, 3))
    xquat = np.empty((n, model.nbody, 4))
    site = np.empty((n, model.nsite, 3))
    com = np.empty((n, 3))
    for i in range(n):
        data.qpos[:] = qpos[i]
        mujoco.mj_kinematics(model, data)
        mujoco.mj_comPos(model, data)
        xpos[i] = data.xpos
        xquat[i] = data.xquat
        site[i] = data.site_xpos
        com[i] = data.subtree_com[0]
    return _Kinematics(xpos, xquat, site, com)


def _index(
    times: Sequence[float] | np.ndarray, steps: Sequence[int] | np.ndarray
) -> list[rr.TimeColumn]:
    """Returns the ``sim_time`` (rounded to the nanosecond) and ``step`` index columns."""
    ns = np.round(np.asarray(times, dtype=float) * 1e9).astype(np.int64)
    return [
        rr.TimeColumn(TIMELINE, duration=ns.astype("timedelta64[ns]")),
        rr.TimeColumn(STEP_TIMELINE, sequence=np.asarray(steps, dtype=np.int64)),
    ]


def _xyzw(wxyz: np.ndarray) -> np.ndarray:
    """MuJoCo quaternions (w, x, y, z) -> Rerun's (x, y, z, w), (..., 4)."""
    return np.asarray(wxyz)[..., [1, 2, 3, 0]]


def _rgba(model: mujoco.MjModel, g: int) -> tuple[int, ...]:
    mat = model.geom_matid[g]
    rgba = model.mat_rgba[mat] if mat >= 0 else model.geom_rgba[g]
    return tuple(int(round(255 * float(np.clip(c, 0, 1)))) for c in rgba)


def _geom_shape(
    model: mujoco.MjModel, g: int, color: Sequence[int], fill: rr.components.FillMode
) -> rr.AsComponents | None:
    """Returns the Rerun primitive of a geom in its body's frame, or None if unsupported."""
    kind = model.geom_type[g]
    size = model.geom_size[g]
    pos = np.array(model.geom_pos[g])
    quat = np.array(model.geom_quat[g])
    common = {"colors": [color], "fill_mode": fill}
    gt = mujoco.mjtGeom
    if kind == gt.mjGEOM_CAPSULE:
        # MuJoCo: centred on the geom frame along its z; Rerun: from (0,0,0) to (0,0,L)
        axis = np.zeros(3)
        mujoco.mju_rotVecQuat(axis, np.array([0.0, 0.0, 1.0]), quat)
        start = pos - size[1] * axis
        return rr.Capsules3D(
            lengths=[2 * size[1]],
            radii=[size[0]],
            translations=[start],
            quaternions=[_xyzw(quat)],
            **common,
        )
    if kind == gt.mjGEOM_BOX:
        return rr.Boxes3D(half_sizes=[size[:3]], centers=[pos], quaternions=[_xyzw(quat)], **common)
    if kind in (gt.mjGEOM_SPHERE, gt.mjGEOM_ELLIPSOID):
        half = [size[0]] * 3 if kind == gt.mjGEOM_SPHERE else size[:3]
        return rr.Ellipsoids3D(
            half_sizes=[half], centers=[pos], quaternions=[_xyzw(quat)], **common
        )
    if kind == gt.mjGEOM_CYLINDER:
        return rr.Cylinders3D(
            lengths=[2 * size[1]],
            radii=[size[0]],
            centers=[pos],
            quaternions=[_xyzw(quat)],
            **common,
        )
    return None


def _body_path(model: mujoco.MjModel, b: int, prefix: str = "/world") -> str:
    name = model.body(b).name or f"body{b}"
    return f"{prefix}/{rr.escape_entity_path_part(name)}"


def _log_geometry(
    rec: rr.RecordingStream, model: mujoco.MjModel, *, prefix: str, ghost: bool
) -> list[str]:
    """Logs every visible geom of every moving body as static; returns the skipped geoms."""
    skipped = []
    fill = (
        rr.components.FillMode.TransparentFillMajorWireframe
        if ghost
        else rr.components.FillMode.Solid
    )
    for g in range(model.ngeom):
        b = model.geom_bodyid[g]
        if b == 0 or model.geom_group[g] >= _VISIBLE_GROUPS or model.geom_rgba[g][3] == 0:
            continue
        color = _GHOST_RGBA if ghost else _rgba(model, g)
        shape = _geom_shape(model, g, color, fill)
        name = model.geom(g).name or f"geom{g}"
        if shape is None:
            skipped.append(name)
            continue
        path = f"{_body_path(model, b, prefix)}/{rr.escape_entity_path_part(name)}"
        rec.log(path, shape, static=True)
    return skipped


def _send_poses(
    rec: rr.RecordingStream,
    model: mujoco.MjModel,
    kin: _Kinematics,
    index: list[rr.TimeColumn],
    prefix: str,
) -> None:
    for b in range(1, model.nbody):
        rec.send_columns(
            _body_path(model, b, prefix),
            indexes=index,
            columns=rr.Transform3D.columns(
                translation=kin.xpos[:, b], quaternion=_xyzw(kin.xquat[:, b])
            ),
        )


def _series(
    rec: rr.RecordingStream,
    path: str,
    index: list[rr.TimeColumn],
    values: np.ndarray,
    names: Sequence[str],
    colors: Sequence[Sequence[int]] | None = None,
) -> None:
    """Sends a (N, k) array as k named scalar series."""
    values = np.asarray(values, dtype=float).reshape(len(values), -1)
    rec.log(path, rr.SeriesLines(names=list(names), colors=colors), static=True)
    rec.send_columns(path, indexes=index, columns=rr.Scalars.columns(scalars=values))


def _step_bounds(result: ReplayResult) -> dict[int, tuple[float, float]]:
    """Returns the first and last sample time of each replayed step, s."""
    out = {}
    for k in np.unique(result.step):
        t = result.t[result.step == k]
        out[int(k)] = (float(t[0]), float(t[-1]))
    return out


def _foot_quantities(
    result: ReplayResult, biped: models.Biped, kin: _Kinematics, side: str
) -> dict[str, np.ndarray]:
    """Per-sample contact quantities of one foot (N rows)."""
    m = biped.model
    sids = [m.site(s).id for s in biped.contact_sites[side]]
    sites = kin.site_xpos[:, sids]  # (N, k, 3)
    force = np.asarray(result.contact_forces[side], dtype=float)  # (N, 2) F_x, F_z
    zmp = np.asarray(result.zmp[side], dtype=float)
    has_zmp = np.isfinite(zmp)
    origin = np.stack(
        [
            np.where(has_zmp, zmp, sites[:, :, 0].mean(axis=1)),
            sites[:, :, 1].mean(axis=1),
            np.where(has_zmp, 0.0, sites[:, :, 2].mean(axis=1)),
        ],
        axis=1,
    )
    return {
        "force": force,
        "on": np.linalg.norm(force, axis=1) > _IN_CONTACT,
        "zmp": zmp,
        "has_zmp": has_zmp,
        "origin": origin,
        "xmin": sites[:, :, 0].min(axis=1),
        "xmax": sites[:, :, 0].max(axis=1),
        "y": sites[:, :, 1].mean(axis=1),
    }


def _friction_usage(force: np.ndarray, mu: float) -> np.ndarray:
    """Returns |F_t| / (mu F_n), (N,), NaN where F_n < _MIN_NORMAL."""
    fn = force[:, 1]
    with np.errstate(divide="ignore", invalid="ignore"):
        usage = np.abs(force[:, 0]) / (mu * fn)
    return np.where(fn >= _MIN_NORMAL, usage, np.nan)


def _events(
    result: ReplayResult, bounds: dict[int, tuple[float, float]], reference: GaitTrajectory | None
) -> list[tuple[float, int, str, str]]:
    """Returns (time, step, level, text) of every event, in time order."""
    # the last reset comes after the last recorded sample
    end_t = max([float(result.t[-1]) if result.t.size else 0.0, *(r.time for r in result.resets)])
    last = int(result.step[-1]) if result.step.size else 0
    opts = result.options
    ev: list[tuple[float, int, str, str]] = [
        (
            0.0 if not result.t.size else float(result.t[0]),
            0,
            "INFO",
            f"replay of {result.model} {dict(result.variant) or ''}: {opts.steps} steps, "
            f"reset {opts.reset!r}, clock {opts.clock!r}, friction "
            f"{'model' if opts.friction is None else opts.friction}",
        )
    ]
    landing = {r.step: r.landing for r in result.resets}
    for k, tau, ref_t in result.touchdowns:
        start = bounds.get(k, (0.0, 0.0))[0]
        site = landing.get(k, "the swing foot")
        ev.append(
            (
                start + tau,
                k,
                "INFO",
                f"step {k}: touchdown of {site} {tau:.4f} s into the step "
                f"(reference {ref_t:.4f} s, {1e3 * (tau - ref_t):+.1f} ms)",
            )
        )
    for r in result.resets:
        text = (
            f"step {r.step}: impulsive reset ({r.mode}) {r.hind} -> {r.landing}, "
            f"W = {r.W:.4g} J, velocity error {r.velocity_error:.3g}, "
            f"I- = {np.array2string(np.asarray(r.I_minus), precision=3)} N*m*s, "
            f"I+ = {np.array2string(np.asarray(r.I_plus), precision=3)} N*m*s"
        )
        ev.append((float(r.time), r.step, "INFO" if r.feasible else "WARN", text))
        if not r.feasible:
            ev.append((float(r.time), r.step, "WARN", f"step {r.step}: {r.detail}"))
    if reference is not None:
        for k, (start, _) in bounds.items():
            for p in reference.phases:
                ev.append(
                    (
                        start + p.t0 - reference.t[0],
                        k,
                        "DEBUG",
                        f"step {k}: planned {p.kind} on {', '.join(p.contacts)} "
                        f"for {p.t1 - p.t0:.4f} s"
                        + (" (left/right swapped)" if k % 2 and reference.cyclic else ""),
                    )
                )
    for c in result.failed_checks():
        k = last if c.step is None else int(c.step)
        t = c.time if c.time is not None else bounds.get(k, (end_t, end_t))[1]
        step = "" if c.step is None else f" step {c.step}"
        ev.append(
            (
                float(t),
                k,
                "ERROR",
                f"FAILED {c.source}:{c.name}{step}: worst {c.worst:.5g} {c.unit}, margin "
                f"{c.margin:.5g} (tolerance {c.tolerance:.2g}) {c.detail}".rstrip(),
            )
        )
    if result.fell:
        ev.append((end_t, last, "ERROR", f"run ended early: {result.failure}"))
    verdict = "PASSED" if result.passed else "FAILED"
    ev.append(
        (end_t, last, "INFO", f"{verdict}: {result.steps_completed}/{opts.steps} steps completed")
    )
    return sorted(ev, key=lambda e: e[0])


def _report_markdown(result: ReplayResult, reference: GaitTrajectory | None) -> str:
    verdict = "PASSED" if result.passed else "FAILED"
    lines = [
        f"# {result.model}: {verdict}",
        "",
        f"{result.steps_completed}/{result.options.steps} steps; "
        + (f"ended early: {result.failure}" if result.fell else "completed"),
        "",
    ]
    if reference is not None:
        prov = reference.provenance
        costs = ", ".join(f"{k} = {v:.6g}" for k, v in prov.costs.items()) or "none"
        lines += [f"Reference: {prov.generator}; costs: {costs}", ""]
    lines += [
        "| source | check | step | ok | worst | margin | tolerance | at s | detail |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for c in result.checks:
        at = "-" if c.time is None else f"{c.time:.3f}"
        step = "-" if c.step is None else str(c.step)
        ok = "yes" if c.passed else "**NO**"
        lines.append(
            f"| {c.source} | {c.name} | {step} | {ok} | {c.worst:.5g} {c.unit} | "
            f"{c.margin:.5g} | {c.tolerance:.2g} | {at} | {c.detail.replace('|', '/')} |"
        )
    return "\n".join(lines) + "\n"


@dataclasses.dataclass(frozen=True)
class _CheckSeries:
    """One check's worst margin and largest tolerance per step (the rows of its plot)."""

    source: str
    name: str
    unit: str
    steps: list[int]
    margin: np.ndarray
    tolerance: np.ndarray


def _check_series(result: ReplayResult) -> list[_CheckSeries]:
    """Returns the checks that have a finite margin to plot, in first-seen order.

    A check without one (e.g. the joint limits of a model without limits, a contact never
    loaded) is left out of the recording *and* of the layout, so no panel is ever empty.
    """
    if not result.t.size:
        return []
    last = int(result.step[-1])
    groups: dict[tuple[str, str], dict[int, list]] = {}
    for c in result.checks:
        k = last if c.step is None else int(c.step)
        groups.setdefault((c.source, c.name), {}).setdefault(k, []).append(c)
    out = []
    for (source, name), rows in groups.items():
        steps = sorted(rows)
        margin = np.array([min(float(c.margin) for c in rows[k]) for k in steps])
        if not np.isfinite(margin).any():
            continue
        tol = np.array([max(float(c.tolerance) for c in rows[k]) for k in steps])
        unit = next((c.unit for k in steps for c in rows[k] if c.unit), "")
        out.append(_CheckSeries(source, name, unit, steps, margin, tol))
    return out


def _unit(unit: str) -> str:
    """`` (unit)`` for a panel or series name, ``""`` for a dimensionless quantity."""
    return f" ({unit})" if unit else " (1)"


def _log_checks(
    rec: rr.RecordingStream, result: ReplayResult, bounds: dict[int, tuple[float, float]]
) -> None:
    """Logs each check's worst margin per step, and -tolerance, at the end time of the step."""
    end_t = float(result.t[-1]) if result.t.size else 0.0
    for series in _check_series(result):
        source, name, steps = series.source, series.name, series.steps
        margin, tol = series.margin, series.tolerance
        times = [bounds.get(k, (end_t, end_t))[1] for k in steps]
        index = _index(times, steps)
        values = np.stack([np.where(np.isfinite(margin), margin, np.nan), -tol], axis=1)
        unit = f", {series.unit}" if series.unit else ""
        _series(
            rec,
            f"/plots/checks/{source}/{name}",
            index,
            values,
            [f"margin{unit}", f"-tolerance{unit}"],
        )


def _reference_steps(
    reference: GaitTrajectory, biped: models.Biped, bounds: dict[int, tuple[float, float]]
) -> list[tuple[float, GaitTrajectory]]:
    """Returns (start time, step k of the reference) for every replayed step."""
    out = []
    for k, (start, _) in sorted(bounds.items()):
        if k and reference.cyclic is None:
            break
        out.append((start, reference.step(k, biped) if k else reference))
    return out


def _log_reference_series(
    rec: rr.RecordingStream,
    biped: models.Biped,
    reference: GaitTrajectory,
    bounds: dict[int, tuple[float, float]],
) -> None:
    """Logs the reference's own torques and contact forces on the replay's time axis."""
    steps = _reference_steps(reference, biped, bounds)
    if not steps:
        return
    # each step of the reference is shown while that step is replayed: cut where the next
    # replayed step starts, so that sim_time and step both increase along the rows
    starts = [start for start, _ in steps]
    keep = []
    for i, (start, ref) in enumerate(steps):
        t = start + ref.t - ref.t[0]
        keep.append(t < starts[i + 1] if i + 1 < len(steps) else np.ones(t.size, bool))
    times = np.concatenate(
        [start + ref.t[m] - ref.t[0] for (start, ref), m in zip(steps, keep, strict=True)]
    )
    step_ids = np.concatenate(
        [np.full(int(m.sum()), k) for k, m in zip(sorted(bounds), keep, strict=False)]
    )
    index = _index(times, step_ids)
    ctrl = np.concatenate([ref.ctrl[m] for (_, ref), m in zip(steps, keep, strict=True)])
    names = [f"{a} (reference), N*m" for a in biped.actuator_names]
    _series(rec, "/plots/torque/reference", index, ctrl, names)
    if reference.contact_forces:
        for site in biped.all_contact_sites:
            rows = []
            for (_, ref), m in zip(steps, keep, strict=True):
                f = (ref.contact_forces or {}).get(site)
                rows.append(np.full((int(m.sum()), 2), np.nan) if f is None else f[m])
            force = np.concatenate(rows)
            if np.isfinite(force).any():
                _series(
                    rec,
                    f"/plots/force/reference/{site}",
                    index,
                    force[:, ::-1],
                    ["normal F_z (reference), N", "tangential F_x (reference), N"],
                )


def default_blueprint(result: ReplayResult) -> rrb.Blueprint:
    """Returns the layout stored in a recording: the 3D view beside the plots, events below.

    Args:
        result: the replay whose joints and checks name the plots.

    Returns:
        A `rerun.blueprint.Blueprint` on the ``sim_time`` timeline.
    """
    return _blueprint(result, _check_inputs(result, None))


def _blueprint(result: ReplayResult, biped: models.Biped) -> rrb.Blueprint:
    joints = [biped.joint_names[d] for d in biped.actuated_dofs]
    checks = [
        rrb.TimeSeriesView(
            name=f"{c.source} {c.name} margin{_unit(c.unit)}",
            origin=f"/plots/checks/{c.source}/{c.name}",
        )
        for c in _check_series(result)
    ]
    x = result.qpos[:, biped.root_index("x")] if result.t.size else np.zeros(1)
    # the eye frames the whole walk: the web viewer (0.41) does not move the eye with the tracked
    # entity, and a viewer opens at the end of the run, where an eye left at the start sees nothing
    x_mid, span = 0.5 * float(x.min() + x.max()), float(x.max() - x.min())
    distance = max(3.5, 0.9 * span + 2.5)  # m: a 1.6 m tall biped and its whole path in view
    plots = rrb.Tabs(
        rrb.Grid(
            *[rrb.TimeSeriesView(name=f"{j} (rad)", origin=f"/plots/joints/{j}") for j in joints],
            name="joints",
        ),
        rrb.TimeSeriesView(name="tracking error (rad)", origin="/plots/tracking_error"),
        rrb.TimeSeriesView(name="torques (N*m)", origin="/plots/torque"),
        rrb.TimeSeriesView(name="contact forces (N)", origin="/plots/force"),
        rrb.TimeSeriesView(name="friction cone usage (1)", origin="/plots/friction"),
        rrb.TimeSeriesView(
            name="ZMP and CoM (m)", origin="/plots", contents=["/plots/zmp/**", "/plots/com"]
        ),
        rrb.Grid(*checks, name="check margins")
        if checks
        else rrb.TextDocumentView(name="check margins", origin="/report"),
        rrb.TextDocumentView(name="report", origin="/report"),
        name="plots",
    )
    view3d = rrb.Spatial3DView(
        name="biped",
        origin="/world",
        # the eye frames the whole walk and names the trunk to follow (viewers that track it)
        eye_controls=rrb.EyeControls3D(
            kind=rrb.Eye3DKind.Orbital,
            position=(x_mid, -distance, 1.0),
            look_target=(x_mid, 0.0, 0.8),
            eye_up=(0.0, 0.0, 1.0),
            tracking_entity=tracking_entity(biped),
        ),
    )
    return rrb.Blueprint(
        rrb.Vertical(
            rrb.Horizontal(view3d, plots, column_shares=[3, 2]),
            rrb.TextLogView(name="events", origin="/events"),
            row_shares=[3, 1],
        ),
        rrb.TimePanel(timeline=TIMELINE),
        collapse_panels=False,
    )


def tracking_entity(biped: models.Biped) -> str:
    """The entity the 3D view follows: the root body of the biped (its trunk), ``/world/trunk``."""
    return _body_path(biped.model, biped.model.body(biped.root_body).id)


def _check_inputs(result: ReplayResult, reference: GaitTrajectory | None) -> models.Biped:
    if not isinstance(result, ReplayResult):
        raise TypeError(f"result must be a replay.ReplayResult, got {type(result).__name__}")
    if reference is not None:
        if not isinstance(reference, GaitTrajectory):
            raise TrajectoryError(
                f"reference must be a GaitTrajectory or None, got {type(reference).__name__}"
            )
        if reference.model != result.model or dict(reference.variant) != dict(result.variant):
            raise TrajectoryError(
                f"reference is a gait of {reference.model!r} {dict(reference.variant)}, the "
                f"result replays {result.model!r} {dict(result.variant)}; pass the trajectory "
                "that was replayed"
            )
    biped = models.load_model(result.model, **result.variant)
    for b in range(1, biped.model.nbody):
        if biped.model.body(b).name in _RESERVED:
            raise TrajectoryError(
                f"body name {biped.model.body(b).name!r} collides with a recording entity; "
                f"reserved: {list(_RESERVED)}"
            )
    return biped


def log_replay(
    rec: rr.RecordingStream, result: ReplayResult, *, reference: GaitTrajectory | None = None
) -> None:
    """Logs a replay into a recording stream (see the module docstring for the entities).

    Args:
        rec: the stream to log into (a file sink, a viewer, memory).
        result: the replay.
        reference: the trajectory that was replayed; adds its own torques and contact forces
            to the plots, its phase schedule to the events and its provenance to the report.

    Raises:
        TrajectoryError: ``reference`` is not the gait of ``result``'s model.
    """
    _log(rec, result, _check_inputs(result, reference), reference)


def _log_contacts(
    rec: rr.RecordingStream,
    result: ReplayResult,
    biped: models.Biped,
    kin: _Kinematics,
    index: list[rr.TimeColumn],
) -> None:
    """Ground reactions, ZMP, support intervals, forces, friction usage of both feet."""
    n = result.t.size
    mu = (
        result.options.friction
        if result.options.friction is not None
        else dynamics.floor_friction(biped)
    )
    footed = any(len(s) > 1 for s in biped.contact_sites.values())
    for side in ("left", "right"):
        foot = _foot_quantities(result, biped, kin, side)
        color = _SIDE_RGBA[side]
        on = foot["on"]
        f = foot["force"]
        rec.log(
            f"/world/grf/{side}",
            rr.Arrows3D.from_fields(colors=[color], radii=[0.008]),
            static=True,
        )
        vectors = np.stack([f[:, 0], np.zeros(n), f[:, 1]], axis=1) * _FORCE_SCALE
        rec.send_columns(
            f"/world/grf/{side}",
            indexes=index,
            columns=rr.Arrows3D.columns(vectors=vectors[on], origins=foot["origin"][on]).partition(
                on.astype(int)
            ),
        )
        has = foot["has_zmp"]
        rec.log(
            f"/world/zmp/{side}",
            rr.Points3D.from_fields(radii=[0.015], colors=[color]),
            static=True,
        )
        zmp_points = np.stack([foot["zmp"], foot["y"], np.zeros(n)], axis=1)
        rec.send_columns(
            f"/world/zmp/{side}",
            indexes=index,
            columns=rr.Points3D.columns(positions=zmp_points[has]).partition(has.astype(int)),
        )
        if footed:
            strips = np.stack(
                [
                    np.stack([foot["xmin"], foot["y"], np.zeros(n)], axis=1),
                    np.stack([foot["xmax"], foot["y"], np.zeros(n)], axis=1),
                ],
                axis=1,
            )  # (N, 2, 3)
            rec.log(
                f"/world/support/{side}",
                rr.LineStrips3D.from_fields(colors=[color], radii=[0.006]),
                static=True,
            )
            rec.send_columns(
                f"/world/support/{side}",
                indexes=index,
                columns=rr.LineStrips3D.columns(strips=list(strips[on])).partition(on.astype(int)),
            )
        _series(
            rec, f"/plots/force/{side}", index, f[:, ::-1], ["normal F_z, N", "tangential F_x, N"]
        )
        usage = _friction_usage(f, mu)
        _series(
            rec,
            f"/plots/friction/{side}",
            index,
            np.stack([usage, np.ones(n)], axis=1),
            [f"|F_t|/(mu F_n), mu = {mu:g} (1)", "limit (1)"],
        )
        _series(
            rec,
            f"/plots/zmp/{side}",
            index,
            np.stack([foot["zmp"], foot["xmin"], foot["xmax"]], axis=1),
            ["ZMP x, m", "support min x, m", "support max x, m"],
        )


def _log_joints(
    rec: rr.RecordingStream, result: ReplayResult, biped: models.Biped, index: list[rr.TimeColumn]
) -> None:
    """Measured vs reference joint angles, tracking error and torques."""
    dofs = biped.actuated_dofs
    for d in dofs:
        joint = biped.joint_names[d]
        _series(
            rec,
            f"/plots/joints/{joint}",
            index,
            np.stack([result.qpos[:, d], result.qpos_ref[:, d]], axis=1),
            ["measured, rad", "reference, rad"],
            colors=[(60, 130, 230, 255), (160, 160, 160, 255)],
        )
    names = [biped.joint_names[d] for d in dofs]
    _series(
        rec,
        "/plots/tracking_error",
        index,
        result.qpos_ref[:, dofs] - result.qpos[:, dofs],
        [f"{n}, rad" for n in names],
    )
    _series(rec, "/plots/torque", index, result.ctrl, [f"{a}, N*m" for a in biped.actuator_names])


def _log(
    rec: rr.RecordingStream,
    result: ReplayResult,
    biped: models.Biped,
    reference: GaitTrajectory | None,
) -> None:
    m = biped.model
    n = result.t.size
    rec.log("/world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    skipped = _log_geometry(rec, m, prefix="/world", ghost=False)
    _log_geometry(rec, m, prefix="/world/reference", ghost=True)
    bounds = _step_bounds(result) if n else {}
    rec.log(
        "/report",
        rr.TextDocument(_report_markdown(result, reference), media_type=rr.MediaType.MARKDOWN),
        static=True,
    )
    events = _events(result, bounds, reference)
    if skipped:
        events.insert(
            0, (events[0][0], 0, "WARN", f"geoms not drawn (unsupported type): {skipped}")
        )
    rec.send_columns(
        "/events",
        indexes=_index([e[0] for e in events], [e[1] for e in events]),
        columns=rr.TextLog.columns(text=[e[3] for e in events], level=[e[2] for e in events]),
    )
    if not n:
        return
    _log_checks(rec, result, bounds)
    index = _index(result.t, result.step)
    kin = _kinematics(m, result.qpos)
    ref_kin = _kinematics(m, result.qpos_ref)
    _send_poses(rec, m, kin, index, "/world")
    _send_poses(rec, m, ref_kin, index, "/world/reference")

    # ground under the walked span
    x = np.concatenate([kin.xpos[:, 1:, 0].ravel(), [0.0]])
    lo, hi = float(x.min()) - _GROUND_MARGIN, float(x.max()) + _GROUND_MARGIN
    rec.log(
        "/world/ground",
        rr.Boxes3D(
            centers=[[(lo + hi) / 2, 0.0, -0.0025]],
            half_sizes=[[(hi - lo) / 2, _GROUND_HALF_WIDTH, 0.0025]],
            colors=[_GROUND_RGBA],
            fill_mode=rr.components.FillMode.Solid,
        ),
        static=True,
    )

    # centre of mass
    rec.log("/world/com", rr.Points3D.from_fields(radii=[0.03], colors=[_COM_RGBA]), static=True)
    rec.send_columns("/world/com", indexes=index, columns=rr.Points3D.columns(positions=kin.com))
    rec.log(
        "/world/com_path",
        rr.LineStrips3D([kin.com], colors=[_COM_RGBA], radii=[0.004]),
        static=True,
    )
    rec.log(
        "/world/reference/com_path",
        rr.LineStrips3D([ref_kin.com], colors=[_GHOST_RGBA], radii=[0.004]),
        static=True,
    )
    _series(rec, "/plots/com", index, kin.com[:, [0, 2]], ["CoM x, m", "CoM z, m"])

    _log_contacts(rec, result, biped, kin, index)
    _log_joints(rec, result, biped, index)
    if reference is not None:
        _log_reference_series(rec, biped, reference, bounds)


def write_rrd(
    result: ReplayResult,
    path: str | os.PathLike[str],
    *,
    reference: GaitTrajectory | None = None,
    recording_id: str | None = None,
) -> Path:
    """Writes a replay as a Rerun recording (``.rrd``) with its default layout; spawns no viewer.

    The file is written under a temporary name in the same folder and renamed when complete.
    Open it with ``rerun PATH``.

    Args:
        result: the replay.
        path: the ``.rrd`` file to write.
        reference: the trajectory that was replayed (optional, see `log_replay`).
        recording_id: Rerun recording id (default: a fresh UUID, so that two runs opened
            together stay apart).

    Returns:
        The path written.

    Raises:
        TrajectoryError: ``reference`` is not the gait of ``result``'s model.
    """
    path = Path(path)
    biped = _check_inputs(result, reference)
    blueprint = _blueprint(result, biped)
    rec = rr.RecordingStream(APPLICATION_ID, recording_id=recording_id or str(uuid.uuid4()))
    with atomic_path(path) as tmp:
        rec.save(tmp, default_blueprint=blueprint)
        try:
            rec.send_recording_name(f"{result.model} {result.steps_completed} steps")
            _log(rec, result, biped, reference)
            rec.flush()
        finally:
            rec.disconnect()  # closes the file sink: footer written before the rename
    return path
