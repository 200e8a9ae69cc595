"""Robustness copies stepped together in `mujoco.batch` (replay.batch) against the single replay."""

import mujoco
import numpy as np
import pytest

import replay
from gaitsim import dynamics, models
from gaitsim.errors import TrajectoryError
from replay import robustness
from replay.batch import replay_batch
from replay.controller import BatchComputedTorque, ComputedTorque, Kinematics
from replay.perturb import Perturbation
from replay.sim import _phase_variable

# copies that differ from the nominal biped in every way the batch supports
PERTURBED = [
    Perturbation(push_impulse=20.0, push_step=1),
    Perturbation(qpos_noise=0.01, qvel_noise=0.05, seed=3),
    Perturbation(mass_scale=1.05, inertia_scale=0.95),
    Perturbation(torque_limit=25.0),
    Perturbation(push_impulse=80.0, push_step=1),  # ends early
]


def _same_states(single, copy) -> bool:
    return all(
        np.array_equal(getattr(single, name), getattr(copy, name))
        for name in ("t", "qpos", "qvel", "qpos_ref", "ctrl")
    )


def test_unperturbed_copy_among_perturbed_ones_is_the_plain_replay_bit_for_bit(
    ballistic_gait, replay_10
):
    perts = [PERTURBED[0], None, PERTURBED[1], PERTURBED[2]]
    run = replay_batch(ballistic_gait.trajectory, perts, steps=10, record=[1])
    copy = run.copies[1]
    assert copy.qpos.shape == replay_10.qpos.shape == (replay_10.t.size, 9)
    assert _same_states(replay_10, copy)
    assert copy.survived and copy.steps_completed == replay_10.steps_completed == 10
    assert copy.samples == replay_10.t.size and copy.failure == "" == replay_10.failure
    assert run.sim_steps == sum(c.samples for c in run.copies)
    assert [c.survived for c in run.copies] == [True, True, True, True]


def test_every_perturbed_copy_is_its_single_replay_bit_for_bit(ballistic_gait):
    traj = ballistic_gait.trajectory
    run = replay_batch(traj, PERTURBED, steps=2, record=range(len(PERTURBED)))
    for p, copy in zip(PERTURBED, run.copies, strict=True):
        single = replay.replay(traj, steps=2, perturbation=p)
        assert _same_states(single, copy), p
        assert (copy.steps_completed, copy.fell, copy.failure) == (
            single.steps_completed,
            single.fell,
            single.failure,
        )
        assert copy.clipped_steps == single.clipped_steps
    pushed_hard = run.copies[-1]
    assert pushed_hard.fell and not pushed_hard.survived and pushed_hard.steps_completed == 1
    assert pushed_hard.failed_checks() == ["completed"]
    assert run.copies[3].clipped_steps > 0  # the 25 N*m limit binds


def test_results_do_not_depend_on_how_the_copies_are_batched(ballistic_gait):
    traj = ballistic_gait.trajectory
    perts = [PERTURBED[0], None, PERTURBED[2]]
    together = replay_batch(traj, perts, steps=2, record=[0, 1, 2])
    apart = replay_batch(traj, perts, steps=2, record=[0, 1, 2], chunk=1, nthread=1)
    for a, b in zip(together.copies, apart.copies, strict=True):
        assert _same_states(a, b) and a.steps_completed == b.steps_completed == 2
    assert together.sim_steps == apart.sim_steps > 2 * 2 * 450


def test_vectorised_controller_is_the_computed_torque(ballistic_gait):
    traj = ballistic_gait.trajectory
    biped = models.load_model(traj.model, **traj.variant)
    rng = np.random.default_rng(0)
    data = dynamics.state(
        biped, traj.qpos[120] + rng.normal(0, 0.01, 9), traj.qvel[120] + rng.normal(0, 0.1, 9)
    )
    stance = traj.phases[0].contacts
    fast = BatchComputedTorque(biped)
    assert fast.covers(stance) and not fast.covers(("left_tip", "right_tip"))
    kin = Kinematics.from_data(data)
    jac, jdq = fast.site_terms(kin, stance[0])
    np.testing.assert_allclose(jac[0], dynamics.contact_jacobian(biped, data, stance), atol=1e-12)
    np.testing.assert_allclose(
        jdq[0], dynamics.contact_jacobian_dot_qvel(biped, data, stance), atol=1e-12
    )
    full = np.zeros((9, 9))
    mujoco.mj_fullM(biped.model, data, full)
    assert np.array_equal(fast.dense_mass(kin)[0], full)
    row, _ = _phase_variable(biped, traj, "auto")
    ref = (traj.qpos[120], traj.qvel[120], traj.qacc[120])
    for phase_row in (row, None):
        ctrl, inv = ComputedTorque(biped)(data, *ref, stance, phase_row=phase_row)
        assert inv.status == "underactuated"
        batched = fast(kin, *(x[None] for x in ref), stance, phase_row=phase_row)
        np.testing.assert_allclose(batched[0], ctrl, rtol=0, atol=1e-9)
        assert np.max(np.abs(ctrl)) > 10.0


def test_robustness_report_comes_from_the_batch(ballistic_gait):
    traj = ballistic_gait.trajectory
    report = robustness.robustness(traj, steps=2, pushes=[0.0, 80.0], n=2, qpos_noise=0.005)
    assert report["engine"] == "mujoco.batch" and report["copies"] == 4
    assert [c["survival_rate"] for c in report["curve"]] == [1.0, 0.0]
    assert report["curve"][1]["failed_checks"] == {"completed": 2}
    assert report["sim_steps"] > 2 * 2 * 450 and report["sim_steps_per_s"] > 0
    single = robustness.run_copy(traj, 2, Perturbation(qpos_noise=0.005, seed=1), None)
    assert single["survived"] and single["steps_survived"] == 2


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"perturbations": []}, "needs at least one perturbation"),
        ({"perturbations": [1.0]}, "perturbations must be Perturbation or None, got 1.0"),
        ({"perturbations": [None], "steps": 0}, "steps must be an integer >= 1, got 0"),
        ({"perturbations": [None], "record": [3]}, r"record must hold copy indices in \[0, 1\)"),
        ({"perturbations": [None], "chunk": 0}, "chunk must be an integer >= 1, got 0"),
        ({"perturbations": [None], "nthread": -1}, "nthread must be an integer >= 0, got -1"),
    ],
)
def test_bad_batch_input_is_a_one_line_error(ballistic_gait, kwargs, message):
    with pytest.raises(TrajectoryError, match=message) as info:
        replay_batch(ballistic_gait.trajectory, **kwargs)
    assert "\n" not in str(info.value)


def test_contact_sets_the_vectorised_controller_does_not_cover_run_per_copy():
    """kaddar9 (heel + toe): double support and a flat foot are solved per copy, through
    `SoftContactComputedTorque` as in `replay.replay`: the copy is bit-identical."""
    from gait_examples import kaddar9_gait

    gait = kaddar9_gait()
    biped = models.load_model(gait.model, **gait.variant)
    assert not any(BatchComputedTorque(biped).covers(p.contacts) for p in gait.phases)
    single = replay.replay(gait, steps=1)
    run = replay_batch(gait, [Perturbation(qpos_noise=0.001), None], steps=1, record=[1])
    copy = run.copies[1]
    assert _same_states(single, copy) and copy.t.size == single.t.size >= 1
    assert copy.fell == single.fell and copy.failure == single.failure


@pytest.mark.parametrize("ctrl_ref", [None, 1e-3])
def test_a_footed_batch_copy_under_wbc_soft_is_its_single_replay_bit_for_bit(
    committed_optimum, ctrl_ref
):
    """The default controller on flat feet in a batch (every pass in Python, `mujoco.batch`)
    against the single replay (its quiet passes in the compiled loop of `replay.quiet`), also
    with the pull toward the reference's torques (`replay.wbc.WbcWeights.ctrl_ref`)."""
    from replay.wbc import WbcWeights

    weights = None if ctrl_ref is None else WbcWeights(ctrl_ref=ctrl_ref)
    traj = committed_optimum("active", 0.6)
    perts = [None, Perturbation(qpos_noise=0.003, qvel_noise=0.01, seed=5)]
    run = replay_batch(traj, perts, steps=1, record=[0, 1], wbc_weights=weights)
    for p, copy in zip(perts, run.copies, strict=True):
        single = replay.replay(traj, steps=1, perturbation=p, wbc_weights=weights)
        assert single.report()["options"]["controller"] == "wbc-soft"  # auto on flat feet
        assert _same_states(single, copy), p
        assert copy.steps_completed == single.steps_completed == 1
