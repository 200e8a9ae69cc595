"""Paper coordinates: round trips, left/right relabelling, agreement with forward kinematics."""

import mujoco
import numpy as np
import pytest

from gaitsim import models


def _random_qpos(biped, rng, n=8):
    return rng.uniform(-1.0, 1.0, size=(n, biped.nq))


def test_round_trip(biped):
    rng = np.random.default_rng(1)
    q = _random_qpos(biped, rng)
    for stance in ("left", "right"):
        x = biped.to_paper(q, stance=stance)
        assert np.allclose(biped.from_paper(x, stance=stance), q, atol=1e-12)
        v = rng.normal(size=q.shape)
        xd = biped.coordinates.velocity_to_paper(v, stance=stance)
        assert np.allclose(biped.coordinates.velocity_from_paper(xd, stance=stance), v, atol=1e-12)


def test_mirror_swaps_stance_labels(biped):
    rng = np.random.default_rng(2)
    q = _random_qpos(biped, rng)
    assert np.allclose(
        biped.to_paper(q, stance="left"), biped.to_paper(biped.mirror(q), stance="right")
    )
    assert np.array_equal(biped.mirror(biped.mirror(q)), q)
    ctrl = rng.normal(size=(3, biped.nu))
    assert np.array_equal(biped.mirror_ctrl(biped.mirror_ctrl(ctrl)), ctrl)


def test_absolute_angles_match_body_orientation(biped):
    """Each absolute-angle coordinate equals the pitch of its body computed by MuJoCo."""
    rng = np.random.default_rng(3)
    m = biped.model
    data = mujoco.MjData(m)
    for q in _random_qpos(biped, rng, n=4):
        data.qpos[:] = q
        mujoco.mj_kinematics(m, data)
        x = biped.to_paper(q, stance="left")
        for value, target in zip(x, biped.coordinates.targets, strict=True):
            target = target.format(stance="left", swing="right")
            if target == "hip_x":
                assert value == pytest.approx(data.site("hip").xpos[0])
            elif target == "hip_z":
                assert value == pytest.approx(data.site("hip").xpos[2])
            else:
                r = data.xmat[m.body(target).id].reshape(3, 3)
                pitch = np.arctan2(r[0, 2], r[0, 0])  # rotation about +y turning +z toward +x
                assert np.angle(np.exp(1j * (value - pitch))) == pytest.approx(0.0, abs=1e-12)


def test_straight_legs_half_step_puts_hip_at_sanity_height():
    """aoustin7, L = 0.45 m, straight legs: hip at 0.8786 m, legs 14.36 deg from vertical."""
    b = models.load_model("aoustin7")
    alpha = np.arcsin(0.225 / 0.907)
    assert np.degrees(alpha) == pytest.approx(14.36, abs=5e-3)
    x = np.zeros(b.nq)
    x[1] = 0.907 * np.cos(alpha)
    x[2] = x[3] = -alpha  # stance (front) shin and thigh: foot ahead of the hip
    x[5] = x[6] = alpha  # swing (hind) thigh and shin
    data = mujoco.MjData(b.model)
    data.qpos[:] = b.from_paper(x, stance="left")
    mujoco.mj_kinematics(b.model, data)
    assert data.site("hip").xpos[2] == pytest.approx(0.8786, abs=5e-5)
    assert data.site("left_tip").xpos[[0, 2]] == pytest.approx([0.225, 0.0], abs=1e-12)
    assert data.site("right_tip").xpos[[0, 2]] == pytest.approx([-0.225, 0.0], abs=1e-12)
    # the home keyframe is this boundary pose
    assert np.allclose(b.model.key("home").qpos, data.qpos, atol=1e-12)


def test_kaddar_foot_angles_are_shin_plus_ankle():
    b = models.load_model("kaddar9")
    q = np.zeros(b.nq)
    q[b.joint_index("rooty")] = 0.1
    q[b.joint_index("left_hip")] = -0.3
    q[b.joint_index("left_knee")] = 0.2
    q[b.joint_index("left_ankle")] = 0.05
    q[b.joint_index("right_ankle")] = -0.4
    x = dict(zip(b.coordinates.names, b.to_paper(q, stance="left"), strict=True))
    assert x["q_p1"] == pytest.approx(0.1 - 0.3 + 0.2 + 0.05)
    assert x["q_p2"] == pytest.approx(0.1 - 0.4)
    assert x["q3"] == pytest.approx(0.1)  # trunk
    xr = dict(zip(b.coordinates.names, b.to_paper(q, stance="right"), strict=True))
    assert xr["q_p2"] == pytest.approx(x["q_p1"]) and xr["q_p1"] == pytest.approx(x["q_p2"])


def test_home_poses_touch_the_floor(biped):
    data = biped.make_data()
    for site in biped.all_contact_sites:
        assert data.site(site).xpos[2] == pytest.approx(0.0, abs=1e-9)


def test_stance_swing_names():
    b = models.load_model("aoustin7")
    names = b.stance_swing_names(stance="right")
    assert names["stance_knee"] == "right_knee" and names["swing_shoulder"] == "left_shoulder"
    with pytest.raises(
        models.ModelError, match=r"stance must be one of \['left', 'right'\], got 'front'"
    ):
        b.to_paper(np.zeros(b.nq), stance="front")
