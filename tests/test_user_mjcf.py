"""User MJCF models (``--mjcf``, ``load_model(path=...)``) with dm_control's walker as the case.

dm_control's suite walker was written by nobody here: its planar root is ordered rootz, rootx,
rooty, its motors have gears 100/50/20 with ctrlrange +-1, its feet are capsules and every geom
collides. The gait is a squat recorded from MuJoCo itself: a PD controller drives both legs
through the same knee bend with the feet flat on the floor, and the test writes the recorded
``qpos`` as a CSV. The same motion rotated about the ankles (feet unmoved, centre of mass past
the toes) must fail the reference's unilateral check: the heels would have to pull the floor.
"""

from __future__ import annotations

import io
import json
from pathlib import Path

import dm_control
import mujoco
import numpy as np
import pytest

from gaitsim import dynamics, models, user_mjcf
from gaitsim.app import cli
from gaitsim.errors import ModelError

WALKER = Path(dm_control.__file__).resolve().parent / "suite" / "walker.xml"
FEET = ["--foot", "left=left_foot", "--foot", "right=right_foot"]
POINTS = "left_foot_heel,left_foot_toe,right_foot_heel,right_foot_toe"
_KP, _KD = 100.0, 30.0  # N*m/rad, N*m*s/rad: soft enough that the soft contacts do not ring
_SQUAT = 0.4  # rad of hip flexion at the bottom (knee -0.8, ankle 0.4: trunk upright)
_PERIOD = 2.0  # s, down and up
_SETTLE = 1.0  # s standing before the record starts (the contacts settle)
_EVERY = 4  # record every 4th step of 2.5 ms: 100 Hz
_LEAN = 0.25  # rad the leaning variant turns about the ankles: the COM 2-3 cm past the toes
_LEAN_SPAN = 0.1  # s of the leaning variant that is validated


def _gaitsim(*argv: str, capsys) -> tuple[int, str, str]:
    out = io.StringIO()
    code = cli.main(list(argv), out=out)
    return code, out.getvalue(), capsys.readouterr().err


@pytest.fixture(scope="module")
def squat() -> tuple[np.ndarray, list[str], np.ndarray]:
    """(t (N,), joint names, qpos (N, 9)): a PD squat of the walker recorded from MuJoCo."""
    m = mujoco.MjModel.from_xml_path(str(WALKER))
    d = mujoco.MjData(m)
    dofs = m.jnt_dofadr[m.actuator_trnid[:, 0]]
    gear = m.actuator_gear[:, 0]
    role = [m.actuator(a).name.split("_")[1] for a in range(m.nu)]  # hip, knee, ankle

    def target(t: float) -> np.ndarray:
        s = _SQUAT * (1.0 - np.cos(2.0 * np.pi * max(t - _SETTLE, 0.0) / _PERIOD)) / 2.0
        return np.array([{"hip": s, "knee": -2.0 * s, "ankle": s}[r] for r in role])

    start = round(_SETTLE / m.opt.timestep)
    steps = start + round(_PERIOD / m.opt.timestep)
    rows = []
    for i in range(steps + 1):
        if i >= start and (i - start) % _EVERY == 0:
            rows.append(d.qpos.copy())
        torque = _KP * (target(d.time) - d.qpos[dofs]) - _KD * d.qvel[dofs]
        d.ctrl[:] = np.clip(torque / gear, -1.0, 1.0)
        mujoco.mj_step(m, d)
    t = np.round(np.arange(len(rows)) * _EVERY * m.opt.timestep, 9)
    return t, [m.joint(j).name for j in range(m.njnt)], np.array(rows)


def _leaning(qpos: np.ndarray, names: list[str], alpha: float) -> np.ndarray:
    """The motion turned by ``alpha`` about the ankle axis (feet unmoved, body leaning forward)."""
    m = mujoco.MjModel.from_xml_path(str(WALKER))
    d = mujoco.MjData(m)
    x, z, pitch = (names.index(n) for n in ("rootx", "rootz", "rooty"))
    ankle = m.joint("left_ankle").id
    body_z = m.body("torso").pos[2]
    c, s = np.cos(alpha), np.sin(alpha)
    out = qpos.copy()
    for i, q in enumerate(qpos):
        d.qpos[:] = q
        mujoco.mj_kinematics(m, d)
        ax, az = d.xanchor[ankle][[0, 2]]
        rx, rz = q[x] - ax, q[z] + body_z - az
        out[i, x] = ax + c * rx + s * rz
        out[i, z] = az - s * rx + c * rz - body_z
        out[i, pitch] += alpha
        for side in ("left", "right"):
            out[i, names.index(f"{side}_ankle")] += alpha  # each foot keeps its orientation
    return out


def _write_csv(path: Path, t: np.ndarray, names: list[str], qpos: np.ndarray) -> Path:
    lines = ["# units: rad", ",".join(["t", *names])]
    lines += [",".join(repr(float(v)) for v in (tt, *q)) for tt, q in zip(t, qpos, strict=True)]
    path.write_text("\n".join(lines) + "\n")
    return path


def _import(csv: Path, out: Path, capsys, *, mjcf: Path = WALKER, t1: float = _PERIOD) -> None:
    code, _, err = _gaitsim(
        "import",
        str(csv),
        "--mjcf",
        str(mjcf),
        *FEET,
        "--phase",
        f"double_support:0:{t1:g}:{POINTS}",
        "-o",
        str(out),
        capsys=capsys,
    )
    assert code == 0, err


def _validate(gait: Path, out: Path, capsys, *extra: str) -> tuple[int, str, dict]:
    code, text, err = _gaitsim(
        "validate", str(gait), "--steps", "1", "--out", str(out), "--no-video", "--no-rrd",
        *extra, capsys=capsys,
    )  # fmt: skip
    report = json.loads((out / "report.json").read_text()) if code in (0, 1) else {}
    return code, text + err, report


# --- the Python API ----------------------------------------------------------------------------
def test_load_model_reads_the_walker_by_role_and_leaves_the_file_alone():
    before = WALKER.read_bytes()
    biped = models.load_model(path=WALKER, feet={"left": "left_foot", "right": ["right_foot"]})
    assert WALKER.read_bytes() == before
    assert biped.name == user_mjcf.USER_MODEL
    assert biped.joint_names[:3] == ("rootz", "rootx", "rooty")
    assert [biped.root_index(r) for r in ("x", "z", "pitch")] == [1, 0, 2]
    assert biped.contact_sites["left"] == ("left_foot_heel", "left_foot_toe")
    assert biped.variant["sha256"] == user_mjcf.model_sha256(WALKER)
    assert biped.variant["path"] == str(WALKER)
    # the gears are the walker's: B maps a unit ctrl to 100, 50, 20 N*m
    assert sorted(np.unique(biped.actuation_matrix.sum(axis=0))) == [20.0, 50.0, 100.0]
    assert dynamics.floor_friction(biped) == pytest.approx(0.7)  # the walker's geoms
    # the capsule's contact patch: heel and toe on the floor, 0.2 m apart, around the ankle
    d = biped.make_data()
    heel, toe = (d.site(s).xpos for s in biped.contact_sites["left"])
    assert heel[2] == pytest.approx(0.0, abs=1e-12) and toe[2] == pytest.approx(0.0, abs=1e-12)
    assert toe[0] - heel[0] == pytest.approx(0.2)
    ankle, back, ahead = biped.zmp_feet["left"]
    assert (back, ahead) == pytest.approx((0.04, 0.16))
    # standing under PD, the walker's weight is on the feet: the added sensors see it
    dofs, gear = biped.actuated_dofs, biped.model.actuator_gear[:, 0]
    for _ in range(400):
        d.ctrl[:] = np.clip((-_KP * d.qpos[dofs] - _KD * d.qvel[dofs]) / gear, -1.0, 1.0)
        mujoco.mj_step(biped.model, d)
    weight = biped.total_mass * 9.81
    fz = [-d.sensor(biped.contact_sensors[s]).data[3] for s in ("left", "right")]
    assert sum(fz) == pytest.approx(weight, rel=0.02)
    again = models.load_model(biped.name, **biped.variant)
    assert again.all_contact_sites == biped.all_contact_sites


def test_load_model_refuses_a_changed_file(tmp_path):
    path = tmp_path / "walker.xml"
    path.write_text(mujoco.MjSpec.from_file(str(WALKER)).to_xml())
    biped = models.load_model(path=path, left="left_foot", right="right_foot")
    path.write_text(path.read_text().replace('friction="0.7', 'friction="0.9', 1))
    with pytest.raises(ModelError, match="changed since the gait was imported"):
        models.load_model(biped.name, **biped.variant)


# --- the acceptance case: a squat recorded from MuJoCo --------------------------------------
def test_walker_squat_recorded_from_mujoco_passes(squat, tmp_path, capsys):
    t, names, qpos = squat
    gait = tmp_path / "squat.npz"
    _import(_write_csv(tmp_path / "squat.csv", t, names, qpos), gait, capsys)
    code, text, report = _validate(gait, tmp_path / "run", capsys)
    assert code == 0, text
    assert report["passed"] and report["failed"] == []
    checked = {(c["source"], c["name"]) for c in report["checks"]}
    for source in ("reference", "simulation"):
        assert {(source, "unilateral"), (source, "friction_cone")} <= checked
    assert {("simulation", "zmp"), ("simulation", "no_slip")} <= checked
    assert report["variant"]["sha256"] == user_mjcf.model_sha256(WALKER)
    assert "1/1 steps" in text and "PASSED" in text


def test_walker_leaning_past_the_toes_fails_unilateral(squat, tmp_path, capsys):
    t, names, qpos = squat
    keep = t <= _LEAN_SPAN  # the reference's least-violating splits are slow: a short clip
    t, lean = t[keep], _leaning(qpos[keep], names, _LEAN)
    biped = models.load_model(path=WALKER, left="left_foot", right="right_foot")
    d = biped.make_data()
    toe = biped.contact_sites["left"][1]
    d.qpos[:] = lean[-1]
    mujoco.mj_forward(biped.model, d)
    assert d.subtree_com[1][0] > d.site(toe).xpos[0] + 0.02  # the COM is past the toes
    gait = tmp_path / "lean.npz"
    _import(_write_csv(tmp_path / "lean.csv", t, names, lean), gait, capsys, t1=_LEAN_SPAN)
    code, text, report = _validate(gait, tmp_path / "run", capsys)
    assert code == 1, text
    assert "reference:unilateral (step 0)" in report["failed"]
    heel = [
        c
        for c in report["checks"]
        if c["source"] == "reference" and c["name"] == "unilateral" and "heel" in c["detail"]
    ]
    assert heel and all(c["worst"] < -1.0 for c in heel)  # the heels would pull, N
    assert "failed: reference:unilateral" in text


def test_validate_refuses_a_changed_model_and_follows_a_moved_one(squat, tmp_path, capsys):
    t, names, qpos = squat
    model = tmp_path / "walker.xml"
    model.write_text(mujoco.MjSpec.from_file(str(WALKER)).to_xml())
    gait = tmp_path / "squat.npz"
    _import(_write_csv(tmp_path / "squat.csv", t, names, qpos), gait, capsys, mjcf=model)
    moved = tmp_path / "moved.xml"
    moved.write_bytes(model.read_bytes())
    model.unlink()
    code, _, err = _gaitsim("inspect", str(gait), capsys=capsys)
    assert code == 2 and "no such file" in err and len(err.splitlines()) == 1
    code, text, err = _gaitsim("inspect", str(gait), "--mjcf", str(moved), capsys=capsys)
    assert code == 0, err
    assert "sha256=" in text
    moved.write_text(moved.read_text().replace("0.7", "0.9"))
    code, _, err = _gaitsim(
        "validate", str(gait), "--mjcf", str(moved), "--no-video", "--no-rrd", capsys=capsys
    )
    assert code == 2
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert "changed since the gait was imported" in err


# --- bad input: exit 2, one line naming the problem --------------------------------------------
_NO_ROOT = """<mujoco><worldbody><geom name="floor" type="plane" size="1 1 .1"/>
  <body name="b" pos="0 0 1"><freejoint name="free"/><geom name="g" size=".1"/></body>
</worldbody></mujoco>"""
_NO_FLOOR = """<mujoco><worldbody>
  <body name="b" pos="0 0 1"><joint name="x" type="slide" axis="1 0 0"/>
    <joint name="z" type="slide" axis="0 0 1"/><joint name="p" axis="0 1 0"/>
    <geom name="g" size=".1"/>
    <body name="leg"><joint name="hip" axis="0 1 0"/><geom name="leg" size=".05"/></body></body>
</worldbody><actuator><motor name="hip" joint="hip"/></actuator></mujoco>"""


def _ambiguous(tmp_path: Path) -> Path:
    spec = mujoco.MjSpec.from_file(str(WALKER))
    spec.body("left_foot").add_site(name="left_foot")
    path = tmp_path / "ambiguous.xml"
    path.write_text(spec.to_xml())
    return path


_W = str(WALKER)
BAD = {
    "missing file": (["--mjcf", "{tmp}/nosuch.xml", *FEET], "no such file"),
    "not MJCF": (["--mjcf", "{tmp}/gait.csv", *FEET], "not a MuJoCo MJCF model"),
    "no planar root": (["--mjcf", "{tmp}/noroot.xml", *FEET], "no planar root"),
    "no floor": (["--mjcf", "{tmp}/nofloor.xml", *FEET], "no floor"),
    "unknown foot": (["--mjcf", _W, "--foot", "left=nosuch", *FEET[2:]], "named 'nosuch'"),
    "ambiguous foot": (["--mjcf", "{tmp}/ambiguous.xml", *FEET], "ambiguous"),
    "one foot only": (["--mjcf", _W, *FEET[:2]], "the right foot is missing"),
    "no feet": (["--mjcf", _W], "feet are missing"),
    "malformed foot": (["--mjcf", _W, "--foot", "left_foot"], "--foot must be"),
    "side twice": (["--mjcf", _W, *FEET, *FEET[:2]], "given twice"),
    "shared point": (["--mjcf", _W, *FEET[:2], "--foot", "right=left_foot"], "also a foot"),
    "plane foot": (["--mjcf", _W, *FEET[:2], "--foot", "right=floor"], "is a plane"),
    "foot without mjcf": (["--model", "aoustin7", *FEET], "give --mjcf"),
    "model and mjcf": (["--model", "aoustin7", "--mjcf", _W, *FEET], "not allowed with"),
}


@pytest.mark.parametrize(("argv", "message"), BAD.values(), ids=BAD.keys())
def test_bad_mjcf_and_foot_input_exits_2_with_one_line(argv, message, tmp_path, capsys):
    (tmp_path / "gait.csv").write_text("t,x\n0,0\n")
    (tmp_path / "noroot.xml").write_text(_NO_ROOT)
    (tmp_path / "nofloor.xml").write_text(_NO_FLOOR)
    _ambiguous(tmp_path)
    argv = [a.replace("{tmp}", str(tmp_path)) for a in argv]
    code, _, err = _gaitsim(
        "import", str(tmp_path / "gait.csv"), *argv, "-o", str(tmp_path / "x.npz"), capsys=capsys
    )
    assert code == 2, err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert message in err


def test_messages_list_what_the_model_has():
    with pytest.raises(ModelError, match=r"its sites: .*its collision geoms: .*'left_foot'"):
        models.load_model(path=WALKER, left="nosuch", right="right_foot")
    with pytest.raises(
        ModelError, match=r"'b' must carry exactly three .* joints: \['free \(free\)'\]"
    ):
        user_mjcf._planar_root(mujoco.MjModel.from_xml_string(_NO_ROOT))


def test_mjcf_on_a_bundled_gait_is_refused(tmp_path, capsys):
    example = Path(__file__).resolve().parent.parent / "examples" / "aoustin7_ballistic.csv"
    gait = tmp_path / "gait.npz"
    code, _, err = _gaitsim(
        "import", str(example), "--model", "aoustin7", "-o", str(gait), capsys=capsys
    )
    assert code == 0, err
    code, _, err = _gaitsim("inspect", str(gait), "--mjcf", str(WALKER), capsys=capsys)
    assert code == 2 and len(err.strip().splitlines()) == 1
    assert "bundled model 'aoustin7'" in err


def test_the_readme_example_imports_the_shipped_walker_squat(tmp_path, capsys):
    example = Path(__file__).resolve().parent.parent / "examples" / "walker_squat.csv"
    gait = tmp_path / "squat.npz"
    _import(example, gait, capsys)
    code, text, err = _gaitsim("inspect", str(gait), capsys=capsys)
    assert code == 0, err
    assert "201 over t = [0, 2] s" in text
    assert f"path={WALKER}" in text and "left=left_foot" in text
