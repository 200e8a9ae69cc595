"""Rerun recordings and offscreen videos of a replay, read back and checked against MuJoCo."""

import gc
import io
import json
import math
import os
import pickle
import shutil
import signal
import subprocess
import sys
from collections import defaultdict
from pathlib import Path

import mediapy
import mujoco
import numpy as np
import pyarrow as pa
import pytest
from rerun.chunk import RrdReader

import replay
from gaitsim import dynamics, models
from gaitsim.app import cli, pipelines
from gaitsim.atomic import atomic_path
from gaitsim.errors import GaitsimError, TrajectoryError
from replay import _render_pool, fxaa, rerun_log, video

F32 = 2e-5  # m or quaternion units: poses are stored as float32


# --- reading a recording back -------------------------------------------------------------------
def _batches(path: Path) -> dict[str, list[pa.RecordBatch]]:
    out = defaultdict(list)
    for chunk in RrdReader(path).stream():
        out[chunk.entity_path].append(chunk.to_record_batch())
    return out


def _static(batches: list[pa.RecordBatch], component: str) -> list:
    """The instances of a static component, e.g. ``Capsules3D:lengths``."""
    rows = [b for b in batches if "sim_time" not in b.schema.names and component in b.schema.names]
    assert rows, f"no static {component}"
    return rows[-1].column(component).to_pylist()[-1]


def _temporal(batches: list[pa.RecordBatch], component: str) -> tuple[np.ndarray, list]:
    """(sim_time in ns, per-row instance lists) of a temporal component, in time order."""
    times, values = [], []
    for b in batches:
        if "sim_time" in b.schema.names and component in b.schema.names:
            times.append(b.column("sim_time").cast(pa.int64()).to_numpy())
            values += b.column(component).to_pylist()
    assert times, f"no temporal {component}"
    t = np.concatenate(times)
    order = np.argsort(t, kind="stable")
    return t[order], [values[i] for i in order]


def _views(path: Path) -> dict[str, dict]:
    """The stored layout's views: view entity -> its blueprint components (last values)."""
    reader = RrdReader(path)
    (store,) = reader.blueprints()
    views: dict[str, dict] = defaultdict(dict)
    for chunk in reader.stream(store=store):
        if not chunk.entity_path.startswith("/view/"):
            continue
        view = "/".join(chunk.entity_path.split("/")[:3])
        batch = chunk.to_record_batch()
        for name in batch.schema.names:
            if ":" in name:
                views[view][name] = batch.column(name).to_pylist()[-1]
    return views


def _matches(expression: str, entities: set[str]) -> bool:
    """Whether a view's query expression (``/a/**`` or ``/a``) names a logged entity."""
    if expression.endswith("/**"):
        root = expression[:-3]
        return any(e == root or e.startswith(root + "/") for e in entities)
    return expression in entities


def _assert_layout_sound(path: Path, batches: dict, biped: models.Biped) -> dict[str, dict]:
    """The 3D view follows the trunk; every panel shows logged entities; units on every plot."""
    views = _views(path)
    logged = set(batches)
    spatial = [v for v in views.values() if v["ViewBlueprint:class_identifier"] == ["3D"]]
    assert len(spatial) == 1
    (view3d,) = spatial
    assert view3d["EyeControls3D:tracking_entity"] == ["/world/trunk"]
    assert "/world/trunk" in logged and biped.model.body(1).name == "trunk"
    for v in views.values():
        if "ViewBlueprint:class_identifier" not in v:
            continue
        name = v["ViewBlueprint:display_name"][0]
        origin = v["ViewBlueprint:space_origin"][0]
        queries = [q.replace("$origin", origin) for q in v.get("ViewContents:query", [origin])]
        for q in queries:
            assert _matches(q, logged), f"panel {name!r} shows {q}, which was never logged"
        if v["ViewBlueprint:class_identifier"] == ["TimeSeries"]:
            assert name.endswith(")") and "(" in name, f"panel {name!r} has no unit"
    return views


def _assert_timelines_sorted(batches: dict) -> None:
    """``sim_time`` and ``step`` never decrease along any entity (its chunks in stream order)."""
    for entity, chunks in batches.items():
        for timeline in ("sim_time", "step"):
            cols = [b.column(timeline) for b in chunks if timeline in b.schema.names]
            if cols:
                values = np.concatenate([c.cast(pa.int64()).to_numpy() for c in cols])
                assert np.all(np.diff(values) >= 0), f"{entity}: {timeline} unsorted"


def _ns(t) -> np.ndarray:
    return np.round(np.asarray(t) * 1e9).astype(np.int64)


def _rotate(q_xyzw: np.ndarray, v: np.ndarray) -> np.ndarray:
    out = np.zeros(3)
    mujoco.mju_rotVecQuat(out, np.asarray(v, float), np.asarray(q_xyzw, float)[[3, 0, 1, 2]])
    return out


@pytest.fixture(scope="module")
def recording(replay_10, ballistic_gait, tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("rrd") / "run.rrd"
    rerun_log.write_rrd(replay_10, path, reference=ballistic_gait.trajectory)
    return path


@pytest.fixture(scope="module")
def batches(recording) -> dict[str, list[pa.RecordBatch]]:
    return _batches(recording)


# --- the recording ------------------------------------------------------------------------------
def test_recording_holds_bodies_plots_events_and_the_layout(recording, batches, replay_10):
    reader = RrdReader(recording)
    assert [r.application_id for r in reader.recordings()] == ["gaitsim"]
    assert len(reader.blueprints()) == 1  # the default layout is stored in the file
    assert len(reader.store()) > 0  # the footer/manifest is there: the file was closed
    biped = models.load_model(replay_10.model, **replay_10.variant)
    m = biped.model
    bodies = [m.body(b).name for b in range(1, m.nbody)]
    joints = [biped.joint_names[d] for d in biped.actuated_dofs]
    expected = {
        *(f"/world/{b}" for b in bodies),
        *(f"/world/reference/{b}" for b in bodies),
        *(f"/world/{m.body(m.geom_bodyid[g]).name}/{m.geom(g).name}" for g in range(m.ngeom)
          if m.geom_bodyid[g] and m.geom_group[g] < 3),
        "/world/ground", "/world/com", "/world/com_path", "/world/reference/com_path",
        "/world/grf/left", "/world/grf/right", "/world/zmp/left", "/world/zmp/right",
        *(f"/plots/joints/{j}" for j in joints),
        "/plots/tracking_error", "/plots/torque", "/plots/torque/reference",
        "/plots/force/left", "/plots/force/right", "/plots/friction/left", "/plots/friction/right",
        "/plots/zmp/left", "/plots/com",
        "/plots/checks/simulation/tracking", "/plots/checks/reference/impulsive_friction",
        "/events", "/report",
    }  # fmt: skip
    assert expected <= set(batches), sorted(expected - set(batches))
    assert "/world/support/left" not in batches  # point feet: no support interval


def test_layout_follows_the_trunk_and_every_panel_is_logged(recording, batches, replay_10):
    biped = models.load_model(replay_10.model, **replay_10.variant)
    views = _assert_layout_sound(recording, batches, biped)
    names = {v["ViewBlueprint:display_name"][0] for v in views.values() if len(v) > 1}
    assert {"torques (N*m)", "contact forces (N)", "tracking error (rad)"} <= names
    assert "simulation tracking margin (rad)" in names
    # checks with no finite margin (e.g. unloaded contacts) get neither an entity nor a panel
    plotted = {f"/plots/checks/{c.source}/{c.name}" for c in replay_10.checks}
    shown = {v["ViewBlueprint:space_origin"][0] for v in views.values() if len(v) > 1}
    for path in plotted - shown:
        assert path not in batches


def test_the_eye_frames_the_whole_walk(recording, replay_10):
    """The viewer opens at the end of the run: the eye looks at the middle of the path from far
    enough to see all of it (the web viewer does not move the eye with the tracked entity)."""
    biped = models.load_model(replay_10.model, **replay_10.variant)
    (view3d,) = [
        v for v in _views(recording).values() if v.get("ViewBlueprint:class_identifier") == ["3D"]
    ]
    x = replay_10.qpos[:, biped.joint_index("rootx")]
    (target,), (eye,) = view3d["EyeControls3D:look_target"], view3d["EyeControls3D:position"]
    assert target[0] == pytest.approx(0.5 * (x.min() + x.max()), abs=1e-5)
    assert x.max() - x.min() > 4.0  # ten steps of 0.45 m
    assert -eye[1] >= 0.9 * (x.max() - x.min()) + 2.5 - 1e-5  # the path fits the view


def test_timelines_are_sorted_for_every_entity(batches):
    _assert_timelines_sorted(batches)
    assert "/plots/torque/reference" in batches  # the reference series, cut per replayed step


def test_body_poses_match_mj_kinematics(batches, replay_10):
    m = models.load_model(replay_10.model, **replay_10.variant).model
    d = mujoco.MjData(m)
    samples = [0, 1, 777, replay_10.t.size // 2, replay_10.t.size - 1]
    for b in range(1, m.nbody):
        path = f"/world/{m.body(b).name}"
        t, pos = _temporal(batches[path], "Transform3D:translation")
        _, quat = _temporal(batches[path], "Transform3D:quaternion")
        np.testing.assert_array_equal(t, _ns(replay_10.t))
        for i in samples:
            d.qpos[:] = replay_10.qpos[i]
            mujoco.mj_kinematics(m, d)
            np.testing.assert_allclose(pos[i][0], d.xpos[b], atol=F32)
            np.testing.assert_allclose(quat[i][0], d.xquat[b][[1, 2, 3, 0]], atol=F32)  # xyzw


def test_capsules_span_the_mujoco_geoms(batches, replay_10):
    """Rerun capsules run from (0,0,0) to (0,0,L): their ends must be MuJoCo's capsule ends."""
    m = models.load_model(replay_10.model, **replay_10.variant).model
    d = mujoco.MjData(m)
    i = 1234
    d.qpos[:] = replay_10.qpos[i]
    mujoco.mj_kinematics(m, d)
    checked = 0
    for g in range(m.ngeom):
        if m.geom_type[g] != mujoco.mjtGeom.mjGEOM_CAPSULE:
            continue
        body = m.body(m.geom_bodyid[g]).name
        geom = batches[f"/world/{body}/{m.geom(g).name}"]
        length = _static(geom, "Capsules3D:lengths")[0]
        start = np.array(_static(geom, "Capsules3D:translations")[0])
        q = np.array(_static(geom, "Capsules3D:quaternions")[0])
        _, pos = _temporal(batches[f"/world/{body}"], "Transform3D:translation")
        _, quat = _temporal(batches[f"/world/{body}"], "Transform3D:quaternion")
        p, r = np.array(pos[i][0]), np.array(quat[i][0])
        ends = [p + _rotate(r, start + _rotate(q, [0, 0, s])) for s in (0.0, length)]
        axis = d.geom_xmat[g].reshape(3, 3)[:, 2] * m.geom_size[g, 1]
        np.testing.assert_allclose(ends[0], d.geom_xpos[g] - axis, atol=1e-5)
        np.testing.assert_allclose(ends[1], d.geom_xpos[g] + axis, atol=1e-5)
        assert _static(geom, "Capsules3D:radii")[0] == pytest.approx(m.geom_size[g, 0])
        checked += 1
    assert checked == 7


def test_ground_reactions_and_friction_usage(batches, replay_10):
    mu = dynamics.floor_friction(models.load_model(replay_10.model))
    f = replay_10.contact_forces["left"]
    t, vectors = _temporal(batches["/world/grf/left"], "Arrows3D:vectors")
    assert t.size == replay_10.t.size
    stance = np.flatnonzero(f[:, 1] > 100)
    off = np.flatnonzero(np.linalg.norm(f, axis=1) == 0)
    assert stance.size and off.size
    for i in stance[::500]:
        np.testing.assert_allclose(vectors[i][0], [f[i, 0] * 1e-3, 0, f[i, 1] * 1e-3], atol=1e-6)
    assert all(vectors[i] == [] for i in off[::100])  # swing foot: the arrow is cleared
    _, usage = _temporal(batches["/plots/friction/left"], "Scalars:scalars")
    for i in stance[::500]:
        assert usage[i][0] == pytest.approx(abs(f[i, 0]) / (mu * f[i, 1]))
        assert usage[i][1] == 1.0
    assert all(math.isnan(usage[i][0]) for i in off[::100])


def test_joint_plots_and_check_margins(batches, replay_10):
    biped = models.load_model(replay_10.model)
    d = biped.actuated_dofs[1]
    _, q = _temporal(batches[f"/plots/joints/{biped.joint_names[d]}"], "Scalars:scalars")
    np.testing.assert_allclose(
        np.array(q), np.stack([replay_10.qpos[:, d], replay_10.qpos_ref[:, d]], 1)
    )
    t, margins = _temporal(batches["/plots/checks/simulation/tracking"], "Scalars:scalars")
    tracking = [c for c in replay_10.checks if c.name == "tracking"]
    assert [row[0] for row in margins] == pytest.approx([c.margin for c in tracking])
    assert [row[1] for row in margins] == pytest.approx([-c.tolerance for c in tracking])
    ends = [replay_10.t[replay_10.step == c.step][-1] for c in tracking]
    np.testing.assert_array_equal(t, _ns(ends))  # at the end of each step


def test_events_log_touchdowns_resets_and_the_verdict(batches, replay_10):
    t, text = _temporal(batches["/events"], "TextLog:text")
    _, level = _temporal(batches["/events"], "TextLog:level")
    text = [r[0] for r in text]
    touchdowns = [s for s in text if "touchdown" in s]
    resets = [(ti, s) for ti, s in zip(t, text, strict=True) if "impulsive reset" in s]
    assert len(touchdowns) == len(replay_10.touchdowns) == 10
    assert len(resets) == len(replay_10.resets)
    np.testing.assert_allclose(
        [ti for ti, _ in resets], _ns([r.time for r in replay_10.resets]), atol=1
    )
    assert text[-1].startswith("PASSED: 10/10 steps") and "ERROR" not in {r[0] for r in level}
    assert any("planned single_support on left_tip" in s for s in text)  # from the reference


def test_a_footed_run_that_falls(tmp_path):
    """kaddar9 (heel + toe): box feet, the support interval and the failure are recorded."""
    from gait_examples import kaddar9_gait

    from replay.perturb import Perturbation

    gait = kaddar9_gait()
    push = Perturbation(push_impulse=100.0, push_step=0, push_phase=0.1)  # topples it
    result = replay.replay(gait, steps=1, perturbation=push)
    assert result.fell and result.t.size >= 1
    path = rerun_log.write_rrd(result, tmp_path / "k9.rrd", reference=gait)
    batches = _batches(path)
    m = models.load_model("kaddar9").model
    foot = batches["/world/left_foot/left_foot"]
    np.testing.assert_allclose(
        _static(foot, "Boxes3D:half_sizes")[0], m.geom_size[m.geom("left_foot").id], atol=1e-7
    )
    _, strips = _temporal(batches["/world/support/left"], "LineStrips3D:strips")
    on = np.flatnonzero(np.linalg.norm(result.contact_forces["left"], axis=1) > 0)
    assert on.size
    d = mujoco.MjData(m)
    d.qpos[:] = result.qpos[on[0]]
    mujoco.mj_kinematics(m, d)
    heel, toe = d.site("left_heel").xpos, d.site("left_toe").xpos
    np.testing.assert_allclose(np.array(strips[on[0]][0])[:, 0], [heel[0], toe[0]], atol=1e-5)
    _, text = _temporal(batches["/events"], "TextLog:text")
    assert any(r[0].startswith("run ended early: fell: hip below") for r in text)
    _assert_layout_sound(path, batches, models.load_model("kaddar9"))
    _assert_timelines_sorted(batches)


def test_ten_steps_are_logged_as_columns_not_per_sample(replay_10, ballistic_gait, tmp_path):
    """Every time series goes in a few column chunks (not one log call per sample): the chunk
    count stays far below the sample count. (Speed itself is measured by gaitsim bench.)"""
    path = rerun_log.write_rrd(replay_10, tmp_path / "run.rrd", reference=ballistic_gait.trajectory)
    chunks = sum(1 for _ in RrdReader(path).stream())
    assert chunks < replay_10.t.size / 5, f"{chunks} chunks for {replay_10.t.size} samples"


def test_the_reference_must_be_the_replayed_gait(replay_10, tmp_path):
    from gait_examples import minimal_gait

    with pytest.raises(TrajectoryError, match=r"reference is a gait of 'roussel4' .* 'aoustin7'"):
        rerun_log.write_rrd(replay_10, tmp_path / "x.rrd", reference=minimal_gait("roussel4"))
    with pytest.raises(TrajectoryError, match="reference must be a GaitTrajectory or None"):
        rerun_log.write_rrd(replay_10, tmp_path / "x.rrd", reference="gait.npz")
    assert list(tmp_path.iterdir()) == []


RERUN_CLI = Path(sys.executable).parent / "rerun"  # rerun-sdk installs it beside python


@pytest.mark.skipif(not RERUN_CLI.exists() and not shutil.which("rerun"), reason="no rerun CLI")
def test_rerun_verifies_the_file(recording):
    exe = str(RERUN_CLI) if RERUN_CLI.exists() else shutil.which("rerun")
    res = subprocess.run([exe, "rrd", "verify", str(recording)], capture_output=True, text=True)
    assert res.returncode == 0, res.stderr


# --- the video ----------------------------------------------------------------------------------
_RENDERER = """
import os, pickle, sys
os.environ.setdefault("MUJOCO_GL", "egl")
import mujoco, numpy as np
m = pickle.loads(open(sys.argv[1], "rb").read())
states = np.load(sys.argv[2])
d = mujoco.MjData(m)
frames = []
with mujoco.Renderer(m, height=int(sys.argv[3]), width=int(sys.argv[4])) as r:
    for state in states:
        d.qpos[:], d.qvel[:] = state[: m.nq], state[m.nq :]
        mujoco.mj_forward(m, d)
        for _ in range(2):  # the second places the floor plane around this frame's camera
            r.update_scene(d, camera="track")
        r.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = sys.argv[6] == "shadows"
        frames.append(r.render())
np.save(sys.argv[5], np.stack(frames))
"""


# the video's own renderer on MuJoCo's floor grid (`_renderer_frames`' arguments; no shadows)
_OFFSCREEN = """
import os, pickle, sys
os.environ.setdefault("MUJOCO_GL", "egl")
import mujoco, numpy as np
from replay import _video_worker as worker
m = pickle.loads(open(sys.argv[1], "rb").read())
states = np.load(sys.argv[2])
sizes = m.geom_size.copy()
d = mujoco.MjData(m)
frames = []
out = np.empty((int(sys.argv[3]), int(sys.argv[4]), 3), np.uint8)
with worker.Offscreen(m, out.shape[1], out.shape[0], "track", "msaa", plane_cells=None) as r:
    assert np.array_equal(m.geom_size, sizes)
    for state in states:
        d.qpos[:], d.qvel[:] = state[: m.nq], state[m.nq :]
        mujoco.mj_forward(m, d)
        r.render(d, False, out)
        frames.append(out.copy())
np.save(sys.argv[5], np.stack(frames))
"""


def _renderer_frames(
    result, samples, width, height, tmp_path, shadows=False, script=_RENDERER
) -> np.ndarray:
    """The obvious reference: mujoco.Renderer through the track camera (or another ``script``
    of the same arguments), run in a separate process (an EGL display opened in the test
    process would make the video's render processes start from a fresh interpreter instead of
    a fork)."""
    m = models.load_model(result.model, **result.variant).model
    (tmp_path / "m.pkl").write_bytes(pickle.dumps(m))
    np.save(tmp_path / "s.npy", np.hstack([result.qpos[samples], result.qvel[samples]]))
    args = [str(tmp_path / n) for n in ("m.pkl", "s.npy")] + [str(height), str(width)]
    args += [str(tmp_path / "f.npy"), "shadows" if shadows else "plain"]
    subprocess.run([sys.executable, "-c", script, *args], check=True)
    return np.load(tmp_path / "f.npy")


def _children() -> set[int]:
    """The child processes of this process, running or zombies (Linux)."""
    out = set()
    for task in Path("/proc/self/task").iterdir():
        out |= {int(p) for p in (task / "children").read_text().split()}
    return out


def _psnr(a: np.ndarray, b: np.ndarray) -> float:
    mse = np.mean((a.astype(float) - b.astype(float)) ** 2)
    return float(10 * np.log10(255**2 / mse))


def test_msaa_frames_are_mujoco_renderer_frames_but_for_the_floor_grid(replay_10, tmp_path):
    """With MuJoCo's own grid for the infinite floor, the frames are `mujoco.Renderer`'s, pixel
    for pixel; with the video's coarser grid (`_video_worker.plane_grids`) they differ from
    them by rounding: under 1 % of the pixels, by at most 2 levels (of 255)."""
    kw = {"width": 320, "height": 240, "fps": 2, "overlay": False}
    frames = np.stack(list(video.render_frames(replay_10, antialias="msaa", **kw)))
    samples = video.frame_samples(replay_10, fps=2)
    assert len(frames) == len(samples) > 5
    reference = _renderer_frames(replay_10, samples, 320, 240, tmp_path)
    mujoco_grid = _renderer_frames(replay_10, samples, 320, 240, tmp_path, script=_OFFSCREEN)
    np.testing.assert_array_equal(mujoco_grid, reference)
    error = np.abs(frames.astype(int) - reference).max(-1)
    assert 0 < (error > 0).mean() < 0.01
    assert error.max() <= 2
    assert _psnr(frames, reference) > 70


def test_shadowed_frames_keep_mujocos_floor_grid(replay_10, tmp_path):
    """With shadows the floor's lighting is per vertex: the video keeps MuJoCo's grid, and its
    ``msaa`` frames are `mujoco.Renderer`'s with shadows, pixel for pixel."""
    kw = {"width": 160, "height": 120, "fps": 1, "overlay": False, "shadows": True}
    frames = np.stack(list(video.render_frames(replay_10, antialias="msaa", **kw)))
    samples = video.frame_samples(replay_10, fps=1)
    reference = _renderer_frames(replay_10, samples, 160, 120, tmp_path, shadows=True)
    np.testing.assert_array_equal(frames, reference)


def _grid_quads(size: np.ndarray) -> int:
    """The quads of MuJoCo's grid for a finite plane of ``size`` (makePlane, mjMAXPLANEGRID 200)."""
    count = 1
    for k in range(2):
        step = max(size[2], size[k] / 198)
        n = int(math.floor(size[k] / step))
        count *= n - n % 2 + 2
    return count


@pytest.mark.parametrize("model", ["aoustin7", "kaddar9", "roussel4"])
def test_plane_grids_keep_the_texture_and_cover_mujocos_grid(model):
    """The infinite floor's finite grid covers MuJoCo's 200 x 200 grid (2.1 zfar + 2 texture
    periods across), has at most 52 x 52 quads, and its texture coordinate, with the scene's
    texture repeat that `plane_grids` returns, equals MuJoCo's modulo whole texture periods."""
    from replay import _video_worker as worker

    m = models.load_model(model).model
    before = m.geom_size.copy()
    floor = m.geom("floor").id
    zfar = m.vis.map.zfar * m.stat.extent
    saved, repeats = worker.plane_grids(m, worker.PLANE_CELLS)
    np.testing.assert_array_equal(saved, before)
    assert list(repeats) == [floor]  # the only plane
    np.testing.assert_array_equal(np.delete(m.geom_size, floor, 0), np.delete(before, floor, 0))
    size, texrepeat = m.geom_size[floor], m.mat_texrepeat[m.geom_matid[floor]]
    assert _grid_quads(size) <= (worker.PLANE_CELLS + 2) ** 2 < 200**2 / 10
    x = np.linspace(-1.05 * zfar, 1.05 * zfar, 2001)
    for k in range(2):
        assert size[k] >= 1.05 * zfar + 2 / texrepeat[k]  # MuJoCo's grid's half width
        mujoco_s = texrepeat[k] * 0.5 * x - 0.5  # an infinite plane's: u = x / 2
        grid_s = repeats[floor][k] * (x + size[k]) / (2 * size[k]) - 0.5  # finite: (x + R) / 2R
        turns = grid_s - mujoco_s
        np.testing.assert_allclose(turns, np.round(turns), atol=1e-9)


def test_plane_grids_leave_finite_planes_and_take_untextured_ones():
    from replay import _video_worker as worker

    spec = mujoco.MjSpec()
    spec.worldbody.add_geom(type=mujoco.mjtGeom.mjGEOM_PLANE, size=[2, 3, 0.1])
    spec.worldbody.add_geom(type=mujoco.mjtGeom.mjGEOM_PLANE, size=[0, 0, 0.1])
    spec.worldbody.add_geom(type=mujoco.mjtGeom.mjGEOM_PLANE, size=[0, 4, 0.1])
    m = spec.compile()
    _, repeats = worker.plane_grids(m, 10)
    assert list(repeats) == [1]
    np.testing.assert_array_equal(m.geom_size[[0, 2]], [[2, 3, 0.1], [0, 4, 0.1]])
    half = m.geom_size[1, 0]
    assert half % 2 == 0 and half >= 1.05 * m.vis.map.zfar * m.stat.extent  # texture period 2
    np.testing.assert_array_equal(repeats[1], [half, half])
    assert _grid_quads(m.geom_size[1]) <= 12**2


def test_video_frames_match_fresh_renders(replay_10, tmp_path):
    """The decoded video against fresh renders of the same states through the same pipeline:
    each frame is nearest its own state's render (the parallel renders come back in order)."""
    fps, w, h = 10, 320, 240
    path = video.render_video(
        replay_10, tmp_path / "run.mp4", width=w, height=h, fps=fps, overlay=False
    )
    frames = mediapy.read_video(path)
    duration = replay_10.t[-1] - replay_10.t[0]
    assert frames.shape == (math.floor(duration * fps) + 1, h, w, 3)
    assert frames.metadata.fps == fps
    fresh = np.stack(
        list(video.render_frames(replay_10, width=w, height=h, fps=fps, overlay=False))
    )
    for j in (0, len(frames) // 2, len(frames) - 2):
        err = np.abs(frames[j].astype(float) - fresh[j]).mean()
        assert err < 2, f"frame {j}: mean pixel error {err:.2f}"
        assert err < 0.5 * np.abs(frames[j].astype(float) - fresh[j + 1]).mean()  # ~ 1.4 vs 8
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run.mp4"]  # no temporary left


def _in_fresh_interpreter(script: str, result, tmp_path, timeout: float) -> str:
    """Runs ``script`` in a new Python process with ``result`` unpickled as ``result``."""
    (tmp_path / "r.pkl").write_bytes(pickle.dumps(result))
    prelude = (
        "import os, pickle, sys\n"
        "os.environ.setdefault('MUJOCO_GL', 'egl')\n"
        "result = pickle.loads(open(sys.argv[1], 'rb').read())\n"
    )
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(p for p in sys.path if p))
    run = subprocess.run(
        [sys.executable, "-c", prelude + script, str(tmp_path / "r.pkl")],
        capture_output=True, text=True, timeout=timeout, env=env, check=True,
    )  # fmt: skip
    return run.stdout


_SAME_FRAMES = """
import numpy as np
from replay import _render_pool, video
assert _render_pool.start_method() == "fork"  # a fresh process: no EGL display yet
kw = {"width": 320, "height": 240, "fps": 4}
one = np.stack(list(video.render_frames(result, workers=1, **kw)))
assert len(one) == len(video.frame_samples(result, fps=4))
for workers in (2, 3):
    np.testing.assert_array_equal(one, list(video.render_frames(result, workers=workers, **kw)))
job = video._job(result, 320, 240, 4.0, 1.0, False, True, None, "fxaa")
np.testing.assert_array_equal(one, list(_render_pool.ordered_frames(job, 2, "spawn")))
with video.start_renderers(result.model, result.variant, width=320, height=240) as warm:
    np.testing.assert_array_equal(one, list(video.render_frames(result, renderers=warm, **kw)))
assert not np.array_equal(one[0], one[1])
print(len(one))
"""


def test_frames_do_not_depend_on_the_render_processes(replay_10, tmp_path):
    """One, two or three processes, forked or fresh interpreters, started for the video or
    ahead of it: the same frames, in order.

    In a fresh interpreter, where forking is safe (an earlier test of this session may have
    opened EGL here, after which this process renders through fresh interpreters only)."""
    out = _in_fresh_interpreter(_SAME_FRAMES, replay_10, tmp_path, timeout=200)
    assert int(out) == len(video.frame_samples(replay_10, fps=4))


_OPENED_EGL = """
import mujoco
from replay import _render_pool, video
assert _render_pool.start_method() == "fork"
with mujoco.Renderer(mujoco.MjModel.from_xml_string("<mujoco/>"), 8, 8):  # opens EGL here
    pass
assert _render_pool.gl_driver_loaded() and _render_pool.start_method() == "spawn"
print(len(list(video.render_frames(result, width=64, height=48, fps=2, workers=2))))
"""


def test_a_process_that_opened_egl_renders_through_fresh_interpreters(replay_10, tmp_path):
    """A child forked after EGL was initialised deadlocks in Mesa: such a process renders
    through fresh interpreters instead (a fork here would hang past the timeout)."""
    out = _in_fresh_interpreter(_OPENED_EGL, replay_10, tmp_path, timeout=100)
    assert int(out) == len(video.frame_samples(replay_10, fps=2))


def test_fxaa_is_nearer_msaa_than_no_antialiasing(replay_10):
    """Against 4x multisampling of the same states: FXAA on the geometry edges is nearer than
    no antialiasing, changes only a few pixels, and never a pixel of a flat neighbourhood."""
    kw = {"fps": 1, "overlay": False}
    msaa, fx, plain = (
        np.stack(list(video.render_frames(replay_10, antialias=a, **kw)))
        for a in ("msaa", "fxaa", "none")
    )
    assert _psnr(fx, msaa) > _psnr(plain, msaa) + 0.8  # 48.6 against 47.2 dB
    silhouettes = (plain != msaa).any(-1)  # where multisampling changes a pixel
    assert 0.002 < silhouettes.mean() < 0.05
    error = {k: np.abs(v.astype(float) - msaa).max(-1) for k, v in (("fxaa", fx), ("none", plain))}
    assert error["fxaa"][silhouettes].mean() < 0.95 * error["none"][silhouettes].mean()  # 0.91
    changed = (fx != plain).any(-1)
    assert 0.001 < changed.mean() < 0.01  # 0.0045
    lum = plain.astype(int).sum(-1)
    pad = np.pad(lum, ((0, 0), (1, 1), (1, 1)), mode="edge")
    views = [pad[:, 1 + dy : pad.shape[1] - 1 + dy, 1 + dx : pad.shape[2] - 1 + dx]
             for dy in (-1, 0, 1) for dx in (-1, 0, 1)]  # fmt: skip
    flat = np.ptp(np.stack(views), axis=0) == 0
    assert flat.mean() > 0.1 and not changed[flat].any()


def _edge_scene() -> tuple[np.ndarray, np.ndarray]:
    """A synthetic frame (bottom row first): a dark disc in front of a striped wall."""
    h, w = 40, 60
    y, x = np.mgrid[0:h, 0:w]
    src = np.zeros((h, w, 3), np.uint8)
    src[:] = np.where((x // 4) % 2 == 0, 200, 60)[..., None]  # stripes: a texture, flat depth
    disc = (y - 20.3) ** 2 + (x - 30.7) ** 2 < 12.5**2
    src[disc] = (20, 40, 220)
    depth = np.where(disc, 0.95, 0.99).astype(np.float32)
    return src, depth


@pytest.mark.parametrize("orthographic", [False, True])
def test_fxaa_blends_silhouettes_only(orthographic):
    src, depth = _edge_scene()
    out = np.empty_like(src)
    fxaa.fxaa_flip(src, depth, out, 0.01, 100.0, orthographic)
    changed = (out[::-1] != src).any(-1)
    rim = np.zeros_like(changed)  # pixels next to the disc's outline
    disc = depth < 0.97
    for dy, dx in ((0, 1), (0, -1), (1, 0), (-1, 0)):
        rim |= disc != np.roll(disc, (dy, dx), axis=(0, 1))
    assert changed.sum() > 20 and not changed[~rim].any()  # the stripes' edges are untouched
    assert np.abs(out[::-1].astype(int) - src)[changed].max() < 200  # blends, not replacements
    flat = np.full_like(src, 90)
    fxaa.fxaa_flip(flat, np.full_like(depth, 0.9), out, 0.01, 100.0, orthographic)
    np.testing.assert_array_equal(out, flat)


def test_closing_the_frames_early_stops_the_render_processes(replay_10):
    before = _children()
    frames = video.render_frames(replay_10, width=64, height=48, workers=2)
    next(frames)
    started = _children() - before
    assert len(started) == 2
    frames.close()
    assert not _children() & started  # ended and reaped: no zombie either
    frames = video.render_frames(replay_10, width=64, height=48, workers=2)
    next(frames)
    started = _children() - before
    del frames
    gc.collect()
    assert len(started) == 2 and not _children() & started


def test_renderers_started_ahead_render_one_video_of_their_view(replay_10, tmp_path):
    """Render processes started before the replay: ready (their first frame drawn) before the
    states come, the video they render is the video of processes started for it, they refuse
    another view or a second video, and closing them unused leaves no process."""
    before = _children()
    kw = {"width": 64, "height": 48, "fps": 4}
    cold = np.stack(list(video.render_frames(replay_10, **kw)))
    warm = video.start_renderers(replay_10.model, replay_10.variant, width=64, height=48)
    started = _children() - before
    assert len(started) == warm.workers == 2
    with pytest.raises(ValueError, match=r"^width: the renderers were started with 64, got 32$"):
        video.render_frames(replay_10, renderers=warm, width=32, height=48)
    with pytest.raises(ValueError, match=r"^antialias: .* with 'fxaa', got 'msaa'$"):
        video.render_frames(replay_10, renderers=warm, antialias="msaa", width=64, height=48)
    np.testing.assert_array_equal(cold, list(video.render_frames(replay_10, renderers=warm, **kw)))
    assert not _children() & started  # stopped after their video
    with pytest.raises(ValueError, match="rendered a video already"):
        video.render_frames(replay_10, renderers=warm, **kw)
    other = video.start_renderers("kaddar9", width=64, height=48)
    with pytest.raises(ValueError, match=r"started for 'kaddar9'.*got a replay of 'aoustin7'"):
        video.render_video(replay_10, tmp_path / "x.mp4", renderers=other, **kw)
    assert list(tmp_path.iterdir()) == []
    other.close()
    assert _children() <= before
    with pytest.raises(ValueError, match="width must be even"):
        video.start_renderers("aoustin7", width=63, height=48)


def test_a_render_process_that_dies_is_an_error(replay_10):
    before = _children()
    frames = video.render_frames(replay_10, width=64, height=48, workers=1)
    next(frames)
    (pid,) = _children() - before
    os.kill(pid, signal.SIGKILL)
    with pytest.raises(RuntimeError, match=rf"render process {pid} ended before sending"):
        list(frames)
    assert pid not in _children()


def test_a_render_process_error_reaches_the_caller(replay_10, tmp_path, monkeypatch):
    """An OpenGL error in a render process is raised in the caller, with its message; no file
    is written and no process is left; the pipeline turns it into its one-line error."""
    monkeypatch.setenv("MUJOCO_EGL_DEVICE_ID", "99")  # no such device: EGL fails to start
    before = _children()
    with pytest.raises(RuntimeError, match="MUJOCO_EGL_DEVICE_ID environment variable must be"):
        video.render_video(replay_10, tmp_path / "run.mp4", width=64, height=48)
    assert list(tmp_path.iterdir()) == [] and _children() <= before
    with pytest.raises(GaitsimError, match=r"not written: The MUJOCO_EGL_DEVICE_ID .*--no-video$"):
        pipelines._render(replay_10, tmp_path / "run.mp4", 1.0, None)
    assert list(tmp_path.iterdir()) == [] and _children() <= before


def test_slow_motion_multiplies_the_frames(replay_10, tmp_path):
    fps, slowmo = 4, 2.0
    path = video.render_video(
        replay_10, tmp_path / "slow.mp4", width=64, height=48, fps=fps, slowmo=slowmo
    )
    frames = mediapy.read_video(path)
    duration = replay_10.t[-1] - replay_10.t[0]
    assert (
        len(frames)
        == math.floor(duration * fps * slowmo) + 1
        == len(video.frame_samples(replay_10, fps=fps, slowmo=slowmo))
    )
    assert frames.metadata.fps == fps


def test_the_overlay_only_touches_its_corner(replay_10):
    kw = {"width": 320, "height": 240, "fps": 1}
    plain = next(video.render_frames(replay_10, overlay=False, **kw))
    text = next(video.render_frames(replay_10, overlay=True, **kw))
    np.testing.assert_array_equal(plain[120:, 160:], text[120:, 160:])
    assert text[:20, :60].mean() < plain[:20, :60].mean()  # darkened box behind the text


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"slowmo": 0.0}, r"slowmo must be a finite value > 0"),
        ({"fps": -1.0}, r"fps must be a finite value > 0"),
        ({"width": 321}, r"width must be even"),
        (
            {"width": 2000, "height": 1000},
            r"2000x1000 exceeds the offscreen buffer .* \(1280x960\)",
        ),
        ({"camera": "nope"}, r"unknown camera 'nope' .* available: \['track', 'side'\]"),
        ({"antialias": "ssaa"}, r"antialias must be one of \['fxaa', 'msaa', 'none'\]"),
        ({"workers": 0}, r"workers must be an integer >= 1 \(render processes\), got 0"),
    ],
    ids=["slowmo", "fps", "odd", "too-big", "camera", "antialias", "workers"],
)
def test_bad_video_options_write_nothing(replay_10, tmp_path, kwargs, message):
    with pytest.raises(ValueError, match=message):
        video.render_video(replay_10, tmp_path / "run.mp4", **kwargs)
    assert list(tmp_path.iterdir()) == []


def test_atomic_path_keeps_the_old_file_on_failure(tmp_path):
    target = tmp_path / "run.mp4"
    target.write_text("old")
    with pytest.raises(RuntimeError), atomic_path(target) as tmp:
        assert tmp.parent == tmp_path and tmp.suffix == ".mp4" and tmp.name.startswith(".run.")
        tmp.write_text("half")
        raise RuntimeError("crash")
    assert target.read_text() == "old" and [p.name for p in tmp_path.iterdir()] == ["run.mp4"]


# --- the CLI ------------------------------------------------------------------------------------
def test_validate_writes_the_recording_and_the_video(ballistic_gait, tmp_path):
    gait = ballistic_gait.trajectory.save(tmp_path / "gait.npz")
    out = io.StringIO()
    code = cli.main(["validate", str(gait), "--steps", "1", "--out", str(tmp_path / "a")], out=out)
    assert code == 0, out.getvalue()
    assert sorted(p.name for p in (tmp_path / "a").iterdir()) == [
        "manifest.json",
        "report.json",
        "run.mp4",
        "run.rrd",
    ]
    assert f"rerun {tmp_path / 'a' / 'run.rrd'}" in out.getvalue()
    frames = mediapy.read_video(tmp_path / "a" / "run.mp4")
    assert frames.shape[1:] == (480, 640, 3) and frames.metadata.fps == 30

    rrd, mp4 = tmp_path / "x" / "rec.rrd", tmp_path / "y" / "clip.mp4"
    args = ["validate", str(gait), "--steps", "1", "--out", str(tmp_path / "b"), "--rrd", str(rrd)]
    out = io.StringIO()
    assert cli.main([*args, "--video", str(mp4), "--slowmo", "0.5"], out=out) == 0
    assert [p.name for p in rrd.parent.iterdir()] == ["rec.rrd"]  # no temporary left
    assert [p.name for p in mp4.parent.iterdir()] == ["clip.mp4"]
    assert sorted(p.name for p in (tmp_path / "b").iterdir()) == ["manifest.json", "report.json"]
    assert RrdReader(rrd).blueprints() and "slowmo 0.5" in out.getvalue()
    sim_time = json.loads((tmp_path / "b" / "report.json").read_text())["sim_time"]
    assert len(mediapy.read_video(mp4)) == math.floor(sim_time * 30 * 0.5) + 1


def test_validate_starts_the_render_processes_before_its_replay(
    ballistic_gait, tmp_path, monkeypatch
):
    """The video's render processes set up while the replay runs; none outlives the run, and
    without a video none is started."""
    before, seen = _children(), []
    real = replay.replay

    def replay_seeing_the_renderers(*args, **kwargs):
        seen.append(len(_children() - before))
        return real(*args, **kwargs)

    monkeypatch.setattr(replay, "replay", replay_seeing_the_renderers)
    options = replay.ReplayOptions(steps=1)
    run = pipelines.validate(ballistic_gait.trajectory, tmp_path / "a", options=options, rrd=None)
    assert run.video is not None and run.frames == len(mediapy.read_video(run.video))
    pipelines.validate(ballistic_gait.trajectory, tmp_path / "b", options=options, video=None)
    assert seen == [_render_pool.default_workers(), 0]
    assert _children() <= before


def test_validate_opt_outs_and_bad_slowmo(ballistic_gait, tmp_path, capsys):
    gait = ballistic_gait.trajectory.save(tmp_path / "gait.npz")
    args = ["validate", str(gait), "--steps", "1", "--out", str(tmp_path / "c")]
    assert cli.main([*args, "--no-rrd", "--no-video"], out=io.StringIO()) == 0
    assert sorted(p.name for p in (tmp_path / "c").iterdir()) == ["manifest.json", "report.json"]
    assert cli.main([*args, "--slowmo", "0"], out=io.StringIO()) == 2
    assert capsys.readouterr().err.strip() == (
        "gaitsim validate: error: argument --slowmo: must be a finite value in [0.01, 100]"
        " (from 100x faster to 100x slower), got 0.0 (see gaitsim validate --help)"
    )


def test_demo_writes_and_names_the_recording_and_the_video(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    out = io.StringIO()
    assert cli.main(["demo"], out=out) == 0, out.getvalue()
    demo = Path("runs/demo")
    names = {p.name for p in demo.iterdir()}
    assert {"gait.npz", "manifest.json", "report.json", "run.rrd", "run.mp4"} == names
    assert "rerun runs/demo/run.rrd" in out.getvalue()
    sim_time = json.loads((demo / "report.json").read_text())["sim_time"]
    assert len(mediapy.read_video(demo / "run.mp4")) == math.floor(sim_time * 30) + 1
