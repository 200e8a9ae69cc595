"""Physics replay: computed torque, impulsive resets, checks on the measured run."""

import dataclasses
import json

import mujoco
import numpy as np
import pytest

import replay
from gaitsim import dynamics, models
from gaitsim.trajectory import GaitTrajectory
from replay import reference_checks
from replay.controller import ComputedTorque
from replay.reset import apply_reset


def test_ten_steps_under_ideal_reset_hold_every_check(replay_10):
    res = replay_10
    assert not res.fell and res.steps_completed == 10
    assert [c for c in res.checks if not c.passed] == []
    report = res.report()
    assert report["passed"] and report["tracking"]["rms_rad"] < np.radians(1.0)
    assert len(res.resets) == 10 and all(r.feasible for r in res.resets)
    assert all(r.velocity_error == 0.0 for r in res.resets)
    # touchdowns land within a few milliseconds of the reference event time
    assert all(abs(r - t) < 0.02 for _, t, r in res.touchdowns)
    names = {c.name for c in res.checks}
    assert {
        "unilateral",
        "friction_cone",
        "impulsive_unilateral",
        "impulsive_friction",
        "takeoff",
        "clearance",
        "no_slip",
        "tracking",
        "fall",
    } <= names
    sources = {c.source for c in res.checks}
    assert sources == {"reference", "simulation"}


def test_without_feedback_the_gait_drifts_and_falls(ballistic_gait):
    res = replay.replay(ballistic_gait.trajectory, steps=10, gains=replay.Gains(kp=0.0, kd=0.0))
    assert res.fell and res.steps_completed < 10 and res.failure
    assert not res.passed
    assert any(c.name == "completed" and not c.passed for c in res.checks)


def test_low_friction_fails_the_friction_cone(ballistic_gait):
    res = replay.replay(ballistic_gait.trajectory, steps=1, friction=0.05)
    failed = {(c.source, c.name) for c in res.checks if not c.passed}
    assert ("reference", "friction_cone") in failed or ("simulation", "friction_cone") in failed
    worst = [c for c in res.checks if c.name == "friction_cone" and not c.passed][0]
    assert worst.step == 0 and worst.time is not None and "requires mu >=" in worst.detail


def test_reference_checks_catch_a_dipping_swing_tip_and_a_pulling_ground(ballistic_gait):
    traj = ballistic_gait.trajectory
    biped = models.load_model(traj.model, **traj.variant)
    base = {
        (c.name, c.detail.split(" ")[0]): c
        for c in reference_checks.check_reference(traj, biped, mu=1.0)
    }
    assert all(c.passed for c in base.values())
    # push the whole biped 50 cm down in mid-step: the swing tip goes below the floor
    qpos = np.array(traj.qpos)
    mid = slice(200, 300)
    qpos[mid, biped.joint_index("rootz")] -= 0.5
    dipped = dataclasses.replace(traj, qpos=qpos)
    res = [
        c for c in reference_checks.check_reference(dipped, biped, mu=1.0) if c.name == "clearance"
    ][0]
    assert not res.passed and res.worst < -0.005 and 0.1 <= res.time <= 0.3 and res.step == 0
    forces = {k: np.array(v) for k, v in traj.contact_forces.items()}
    forces["left_tip"][100, 1] = -5.0
    pulling = dataclasses.replace(traj, contact_forces=forces)
    res = [
        c
        for c in reference_checks.check_reference(pulling, biped, mu=1.0)
        if c.name == "unilateral"
    ][0]
    assert (
        not res.passed
        and res.worst == pytest.approx(-5.0)
        and res.time == pytest.approx(traj.t[100])
    )


def test_controller_torques_match_a_dense_kkt_solve(ballistic_gait):
    """M qacc* + h = B tau + J^T lambda with J qacc* + Jdot qvel = 0, solved densely here."""
    traj = ballistic_gait.trajectory
    biped = models.load_model(traj.model, **traj.variant)
    ctl = ComputedTorque(biped)
    rng = np.random.default_rng(3)
    for i in (50, 250, 450):
        q = traj.qpos[i] + rng.normal(0, 0.01, biped.nq)
        v = traj.qvel[i] + rng.normal(0, 0.05, biped.nv)
        d = dynamics.state(biped, q, v)
        ctrl, inv = ctl(d, traj.qpos[i], traj.qvel[i], traj.qacc[i], ("left_tip",))
        # slow reference: unknowns (qacc, tau, lambda), equations dynamics, contact, actuated rows
        m, h = dynamics.mass_matrix(biped, d), dynamics.bias_force(biped, d)
        jac = dynamics.contact_jacobian(biped, d, ("left_tip",))
        jdq = dynamics.contact_jacobian_dot_qvel(biped, d, ("left_tip",))
        dofs = biped.actuated_dofs
        a_star = (
            traj.qacc[i][dofs]
            + 40.0 * (traj.qvel[i][dofs] - v[dofs])
            + 400.0 * (traj.qpos[i][dofs] - q[dofs])
        )
        nv, nu = biped.nv, biped.nu
        kkt = np.zeros((nv + 2 + nu, nv + nu + 2))
        kkt[:nv, :nv], kkt[:nv, nv : nv + nu], kkt[:nv, nv + nu :] = (
            m,
            -biped.actuation_matrix,
            -jac.T,
        )
        kkt[nv : nv + 2, :nv] = jac
        kkt[nv + 2 :, dofs] = np.eye(nu)
        sol = np.linalg.solve(kkt, np.r_[-h, -jdq, a_star])
        assert np.allclose(ctrl, sol[nv : nv + nu], rtol=1e-8, atol=1e-6)
        assert inv.status == "underactuated"


def test_pulse_reset_error_shrinks_with_the_pulse_width(ballistic_gait):
    """Finite pulses approach the Dirac reset on a no-slip floor (the papers' assumption: mu = 5,
    pyramidal cone). On the model's own floor (mu = 1, elliptic) MuJoCo's soft contacts slip
    during short pulses and the error does not shrink: measured and reported, not asserted."""
    traj = ballistic_gait.trajectory
    event = traj.events[0]
    errors = []
    for width in (0.016, 0.008, 0.004, 0.002, 0.001, 0.0005):
        biped = models.load_model(traj.model, **traj.variant)
        m = biped.model
        for g in ("floor", "left_tip", "right_tip"):
            m.geom_friction[m.geom(g).id, 0] = 5.0
        m.opt.cone = mujoco.mjtCone.mjCONE_PYRAMIDAL
        d = mujoco.MjData(m)
        d.qpos[:] = traj.qpos[-1]
        d.qvel[:] = traj.qvel[-1]
        mujoco.mj_forward(m, d)
        rec = apply_reset(
            biped,
            d,
            step=0,
            reference_time=0.5,
            event_data=dict(event.data),
            hind="left_tip",
            landing="right_tip",
            mode="pulse",
            pulse_width=width,
            mu=1.0,
        )
        errors.append(rec.velocity_error)
        assert rec.peak_torque == pytest.approx(
            np.max(np.abs(np.r_[rec.I_minus, rec.I_plus])) / width
        )
    assert all(b < a for a, b in zip(errors, errors[1:], strict=False)), errors
    assert errors[-1] < 0.6 * errors[0]


def test_replay_is_deterministic(ballistic_gait):
    a = replay.replay(ballistic_gait.trajectory, steps=2).report()
    b = replay.replay(ballistic_gait.trajectory, steps=2).report()
    assert json.dumps(a, sort_keys=True) == json.dumps(b, sort_keys=True)


def test_bad_options_raise(ballistic_gait):
    from gaitsim.errors import TrajectoryError

    with pytest.raises(TrajectoryError, match="steps must be an integer >= 1, got 0"):
        replay.replay(ballistic_gait.trajectory, steps=0)
    with pytest.raises(
        TrajectoryError, match="pulse_width must be a finite value > 0 s, got -0.001"
    ):
        replay.replay(ballistic_gait.trajectory, steps=1, reset="pulse", pulse_width=-0.001)
    single = dataclasses.replace(ballistic_gait.trajectory, cyclic=None)
    with pytest.raises(TrajectoryError, match="needs a trajectory with a cyclic relabelling"):
        replay.replay(single, steps=2)
    assert isinstance(single, GaitTrajectory)
