"""Computed torque through MuJoCo's soft-contact inverse dynamics (`replay.soft_contact`)."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from gaitsim import models
from replay.soft_contact import SoftContactComputedTorque


@pytest.mark.parametrize("variant", [{"arms": "active"}, {"arms": "passive", "k": 4.8}])
def test_mujoco_realises_the_planned_accelerations_on_soft_contacts(variant):
    """Both flat feet pressed 0.5 mm into the floor, joints off their targets and moving:
    MuJoCo's forward dynamics under the torques gives exactly the computed-torque law on the
    actuated joints, with the base (and passive shoulders) as its contacts make them."""
    biped = models.load_model("kaddar9", **variant)
    m = biped.model
    d = mujoco.MjData(m)
    d.qpos[biped.joint_index("rootz")] = -0.0005
    rng = np.random.default_rng(3)
    act = np.asarray(biped.actuated_dofs)
    d.qvel[act] = rng.normal(0, 0.2, act.size)
    mujoco.mj_forward(m, d)
    assert d.ncon == 4
    ctl = SoftContactComputedTorque(biped)
    qpos_ref = d.qpos.copy()
    qpos_ref[act] += rng.normal(0, 0.02, act.size)
    qvel_ref = np.zeros(m.nv)
    qacc_ref = rng.normal(0, 1.0, m.nv)
    ctrl = ctl(d, qpos_ref, qvel_ref, qacc_ref)
    g = ctl.gains
    err, rate = qpos_ref[act] - d.qpos[act], qvel_ref[act] - d.qvel[act]
    law = qacc_ref[act] + g.kd * rate + g.kp * err
    d.ctrl[:] = ctrl
    mujoco.mj_forward(m, d)
    np.testing.assert_allclose(d.qacc[act], law, atol=1e-6)
    assert ctl.worst_residual < 1e-9
    # the feet carry the weight through MuJoCo's contacts, pushing only
    normal = np.zeros(6)
    total = 0.0
    for i in range(d.ncon):
        mujoco.mj_contactForce(m, d, i, normal)
        assert normal[0] > 0
        total += normal[0]
    assert total > 0.5 * float(np.sum(m.body_mass)) * 9.81
