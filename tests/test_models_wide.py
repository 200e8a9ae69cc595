"""Model-wide checks, parametrised over every scene file and every registered variant."""

import mujoco
import numpy as np
import pytest
from conftest import REPO

from gaitsim import models

SCENES = sorted((REPO / "mjcf").glob("*/scene*.xml"))
_UNLIMITED_NOISE = 20.0  # N*m, noise amplitude for actuators without ctrlrange (no torque limit)
_OBJ = [
    ("body", mujoco.mjtObj.mjOBJ_BODY, "nbody"),
    ("joint", mujoco.mjtObj.mjOBJ_JOINT, "njnt"),
    ("geom", mujoco.mjtObj.mjOBJ_GEOM, "ngeom"),
    ("site", mujoco.mjtObj.mjOBJ_SITE, "nsite"),
    ("actuator", mujoco.mjtObj.mjOBJ_ACTUATOR, "nu"),
    ("sensor", mujoco.mjtObj.mjOBJ_SENSOR, "nsensor"),
    ("camera", mujoco.mjtObj.mjOBJ_CAMERA, "ncam"),
    ("light", mujoco.mjtObj.mjOBJ_LIGHT, "nlight"),
    ("key", mujoco.mjtObj.mjOBJ_KEY, "nkey"),
]


def _warnings(data) -> list[str]:
    n = int(mujoco.mjtWarning.mjNWARNING)
    return [mujoco.mjtWarning(i).name for i in range(n) if data.warning[i].number > 0]


def _step_with_noise(model, seconds: float = 0.1, seed: int = 0) -> mujoco.MjData:
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("home").id)
    rng = np.random.default_rng(seed)
    lo = np.where(model.actuator_ctrllimited, model.actuator_ctrlrange[:, 0], -_UNLIMITED_NOISE)
    hi = np.where(model.actuator_ctrllimited, model.actuator_ctrlrange[:, 1], _UNLIMITED_NOISE)
    for _ in range(round(seconds / model.opt.timestep)):
        data.ctrl[:] = rng.uniform(lo, hi)
        mujoco.mj_step(model, data)
    return data


@pytest.mark.parametrize("scene", SCENES, ids=lambda p: f"{p.parent.name}/{p.name}")
def test_scene_compiles_and_steps(scene):
    model = mujoco.MjModel.from_xml_path(str(scene))
    data = _step_with_noise(model)
    assert not _warnings(data), f"MuJoCo warnings: {_warnings(data)}"
    assert np.all(np.isfinite(data.qpos)) and np.all(np.isfinite(data.qvel))


def test_variant_steps_without_warning(biped):
    data = _step_with_noise(biped.model)
    assert not _warnings(data), f"MuJoCo warnings: {_warnings(data)}"


def test_every_element_named(biped):
    m = biped.model
    for label, obj, count in _OBJ:
        for i in range(1 if label == "body" else 0, getattr(m, count)):
            assert mujoco.mj_id2name(m, obj, i), f"unnamed {label} #{i} in {biped.name}"


def test_home_key_and_cameras(biped):
    m = biped.model
    assert m.key("home").id == 0
    assert m.ncam >= 2
    track = m.camera("track")
    assert track.mode[0] == mujoco.mjtCamLight.mjCAMLIGHT_TRACKCOM


def test_planar_root_and_naming(biped):
    m = biped.model
    assert biped.joint_names[:2] == ("rootx", "rootz")
    assert m.joint("rootx").type[0] == mujoco.mjtJoint.mjJNT_SLIDE
    assert np.allclose(m.joint("rootx").axis, [1, 0, 0]) and np.allclose(
        m.joint("rootz").axis, [0, 0, 1]
    )
    if biped.name != "roussel4":  # roussel4's point-mass trunk is held upright: no rooty
        assert biped.joint_names[2] == "rooty"
    for j in range(m.njnt):
        if m.jnt_type[j] == mujoco.mjtJoint.mjJNT_HINGE:
            assert np.allclose(m.jnt_axis[j], [0, 1, 0]), f"joint {m.joint(j).name} not about +y"
    assert m.nq == m.nv
    for a in range(m.nu):  # motors named after their joints
        assert m.actuator(a).name == m.joint(m.actuator_trnid[a, 0]).name
        assert m.actuator_gaintype[a] == mujoco.mjtGain.mjGAIN_FIXED and m.actuator_biastype[a] == 0


def test_contact_only_between_feet_and_floor(biped):
    m = biped.model
    floor = m.geom("floor").id
    feet = {m.geom(s).id for s in biped.all_contact_sites}
    colliding = {g for g in range(m.ngeom) if m.geom_contype[g] or m.geom_conaffinity[g]}
    assert colliding == feet | {floor}
    for a in colliding:
        for b in colliding:
            if a < b:
                can = (m.geom_contype[a] & m.geom_conaffinity[b]) or (
                    m.geom_contype[b] & m.geom_conaffinity[a]
                )
                assert bool(can) == (floor in (a, b)), f"{m.geom(a).name}-{m.geom(b).name}"


def test_contact_sites_and_sensors(biped):
    m = biped.model
    for side, sites in biped.contact_sites.items():
        for s in sites:
            assert m.site(s).id >= 0 and m.geom(s).id >= 0
        sensor = m.sensor(f"{side}_foot_contact")
        assert sensor.type[0] == mujoco.mjtSensor.mjSENS_CONTACT
        assert sensor.dim[0] == 10  # found, force(3), torque(3), pos(3)


def test_ground_reaction_is_weight_in_standing_equilibrium():
    """Straight legs, trunk and arms vertical, zero torque: the feet carry the weight."""
    biped = models.load_model("aoustin7")
    data = biped.make_data(key=None)
    for _ in range(300):
        mujoco.mj_step(biped.model, data)
    m = biped.model
    fz = 0.0
    for side in ("left", "right"):
        adr = m.sensor_adr[m.sensor(f"{side}_foot_contact").id]
        fz += -data.sensordata[adr + 3]  # the sensor reports the force the foot exerts on the floor
    assert fz == pytest.approx(biped.total_mass * 9.81, rel=1e-4)
