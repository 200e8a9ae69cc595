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


def _python_newton(biped, d, qacc, un, tol=1e-9, max_newton=30, fd=1e-6):
    """The Newton loop of `SoftContactComputedTorque` as it was written in Python (numpy's
    least squares), the reference the compiled kernel is held to."""

    def qfrc(a):
        d.qacc[:] = a
        mujoco.mj_inverseSkip(biped.model, d, mujoco.mjtStage.mjSTAGE_VEL, 1)
        return np.array(d.qfrc_inverse)

    frc = qfrc(qacc)
    res = frc[un]
    size = float(np.max(np.abs(res)))
    for _ in range(max_newton):
        if size < tol:
            break
        jac = np.empty((un.size, un.size))
        for j, dof in enumerate(un):
            probe = qacc.copy()
            probe[dof] += fd
            jac[:, j] = (qfrc(probe)[un] - res) / fd
        step = np.linalg.lstsq(jac, res, rcond=None)[0]
        alpha = 1.0
        while True:
            trial = qacc.copy()
            trial[un] -= alpha * step
            frc_t = qfrc(trial)
            size_t = float(np.max(np.abs(frc_t[un])))
            if size_t < size or alpha < 1e-4:
                break
            alpha *= 0.5
        if size_t >= size:
            break
        qacc, frc, res, size = trial, frc_t, frc_t[un], size_t
    return qacc, frc


def _double_support_states(biped, count):
    """States of the kaddar9 biped pressed into the floor on both feet, moving."""
    m = biped.model
    d = mujoco.MjData(m)
    rng = np.random.default_rng(11)
    act = np.asarray(biped.actuated_dofs)
    for _ in range(count):
        mujoco.mj_resetData(m, d)
        d.qpos[biped.joint_index("rootz")] = -rng.uniform(0.0002, 0.001)
        d.qpos[act] += rng.normal(0, 0.01, act.size)
        d.qvel[:] = rng.normal(0, 0.1, m.nv)
        mujoco.mj_forward(m, d)
        yield d, rng


def test_the_compiled_newton_solve_is_the_python_one():
    """`replay.soft_kernels.newton_unactuated` (MuJoCo's C API from numba) against the Newton
    loop written with numpy: the same accelerations and forces to 1e-9, residual below 1e-9."""
    from replay import soft_kernels

    biped = models.load_model("kaddar9", arms="active")
    un = np.setdiff1d(np.arange(biped.nv), biped.actuated_dofs)
    for d, rng in _double_support_states(biped, 12):
        assert d.ncon >= 2
        start = np.zeros(biped.nv)
        start[biped.actuated_dofs] = rng.normal(0, 2.0, len(biped.actuated_dofs))
        want_qacc, want_frc = _python_newton(biped, d, start.copy(), un)
        qacc, frc = start.copy(), np.empty(biped.nv)
        ptrs = np.array([biped.model._address, d._address], np.intp)
        worst = soft_kernels.newton_unactuated(
            ptrs, d.qacc, d.qfrc_inverse, qacc, un, 1e-9, 30, 1e-6, frc
        )
        np.testing.assert_allclose(qacc, want_qacc, rtol=0, atol=1e-9)
        np.testing.assert_allclose(frc, want_frc, rtol=0, atol=1e-9)
        assert worst < 1e-9 and np.all(qacc[biped.actuated_dofs] == start[biped.actuated_dofs])


def test_the_inverse_dynamics_jacobian_is_mujocos_forward_differences():
    """`replay.soft_kernels.inverse_jacobian` (mjd_inverseFD) against the column-by-column
    forward differences of mj_inverse at the same step, and r0 against mj_inverse itself."""
    from replay import soft_kernels

    biped = models.load_model("kaddar9", arms="active")
    m, nv = biped.model, biped.nv
    for d, rng in _double_support_states(biped, 6):
        qacc = rng.normal(0, 3.0, nv)
        r0, jac_t = np.empty(nv), np.empty((nv, nv))
        ptrs = np.array([m._address, d._address], np.intp)
        soft_kernels.inverse_jacobian(ptrs, d.qacc, d.qfrc_inverse, qacc, 1e-3, r0, jac_t)

        def qfrc(a, d=d):
            d.qacc[:] = a
            mujoco.mj_inverseSkip(m, d, mujoco.mjtStage.mjSTAGE_VEL, 1)
            return np.array(d.qfrc_inverse)

        want_r0 = qfrc(qacc)
        want = np.empty((nv, nv))
        for j in range(nv):
            probe = qacc.copy()
            probe[j] += 1e-3
            want[:, j] = (qfrc(probe) - want_r0) / 1e-3
        np.testing.assert_array_equal(r0, want_r0)
        np.testing.assert_allclose(jac_t.T, want, rtol=1e-12, atol=1e-9 * np.abs(want).max())
