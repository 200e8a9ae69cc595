"""Ballistic half step (Aoustin III-A) and impulsive double support (III-B, IV)."""

import numpy as np
import pytest

from gaitsim import dynamics, impulsive, models
from gaitsim.errors import ModelError
from gaitsim.gaits import ballistic

L, T, A = 0.45, 0.5, np.radians(36.8)


@pytest.fixture(scope="module")
def biped():
    return models.load_model("aoustin7")


@pytest.fixture(scope="module")
def step(biped):
    return ballistic.solve_ballistic(biped, L=L, T=T, arm_amplitude=A)


@pytest.fixture(scope="module")
def support(biped, step):
    return impulsive.solve_double_support(
        biped,
        step.qpos[-1],
        step.qvelT,
        biped.mirror(step.qvel0),
        hind="left_tip",
        landing="right_tip",
        starts=16,
    )


def test_boundary_configurations(biped):
    q0, q_t = ballistic.boundary_configurations(biped, L=L, arm_amplitude=A)
    for q, front, back in ((q0, "left_tip", "right_tip"), (q_t, "right_tip", "left_tip")):
        d = dynamics.state(biped, q)
        assert d.site(front).xpos[0] - d.site(back).xpos[0] == pytest.approx(L)
        assert d.site(front).xpos[2] == pytest.approx(0.0, abs=1e-12)
        assert d.site(back).xpos[2] == pytest.approx(0.0, abs=1e-12)
        assert d.site("hip").xpos[2] == pytest.approx(0.8786, abs=5e-5)
    x0 = dict(zip(biped.coordinates.names, biped.to_paper(q0), strict=True))
    assert x0["q3"] == 0.0 and x0["q6"] == pytest.approx(A) and x0["q7"] == pytest.approx(-A)
    # the end configuration is the start configuration with the legs and arms relabelled
    x_t = biped.to_paper(q_t, stance="left")
    assert np.allclose(x_t[2:], biped.to_paper(q0, stance="left")[2:] * -1)


def test_ballistic_solution_meets_the_boundary_conditions(biped, step):
    assert step.residual <= 1e-8
    q0, q_t = ballistic.boundary_configurations(biped, L=L, arm_amplitude=A)
    assert np.allclose(step.qpos[0], q0, atol=1e-12)
    assert np.allclose(step.qpos[-1][2:], q_t[2:], atol=1e-8)
    d = dynamics.state(biped, step.qpos[0], step.qvel0)
    assert np.allclose(dynamics.contact_velocity(biped, d, ("left_tip",)), 0.0, atol=1e-12)
    assert step.branch == "knee-forward"


def test_ballistic_motion_conserves_energy_and_is_admissible(step):
    assert step.energy_drift < 1e-8  # J, zero torque and a fixed tip do no work
    assert step.min_normal_force > 0
    assert step.min_clearance > 0
    assert step.admissible
    # Aoustin sec. V: the stance tibia angle evolves monotonically
    q1 = step.qpos[:, 2] + step.qpos[:, 3] + step.qpos[:, 4]
    assert np.all(np.diff(q1) > 0)


def test_ballistic_motion_matches_mujoco_forward_dynamics(biped, step):
    """Every sample's acceleration equals MuJoCo's constrained forward dynamics at zero torque."""
    for i in range(0, step.t.size, 50):
        d = dynamics.state(biped, step.qpos[i], step.qvel[i])
        fwd = dynamics.forward_dynamics(biped, d, np.zeros(biped.nu), ("left_tip",))
        assert np.allclose(fwd.qacc, step.qacc[i], atol=1e-8)
        assert np.allclose(fwd.forces[0], step.ground_force[i], atol=1e-7)


def test_branches_are_related_by_reflection_and_time_reversal(biped, step):
    back = ballistic.solve_ballistic(biped, L=L, T=T, arm_amplitude=A, branch="knee-backward")
    sym = ballistic.solve_ballistic(biped, L=L, T=T, arm_amplitude=A, branch="symmetric")
    angles_f = biped.to_paper(step.qpos)[:, 2:]
    angles_b = biped.to_paper(back.qpos)[:, 2:]
    assert np.allclose(angles_b, -angles_f[::-1], atol=1e-6)
    # the symmetric solution passes the all-vertical pose at T/2: the swing tip grazes the floor
    mid = sym.t.size // 2
    assert np.allclose(biped.to_paper(sym.qpos[mid])[2:], 0.0, atol=1e-6)
    assert sym.min_clearance == pytest.approx(0.0, abs=1e-6) and not sym.admissible
    assert np.allclose(sym.qvelT[2:], sym.qvel0[2:], atol=1e-6)


def test_impulsive_double_support_satisfies_equations_4_to_7(biped, support):
    assert support.report["equations"] == 31 and support.report["unknowns"] == 36
    assert support.report["family_dimension"] == 5
    assert support.residual < 1e-9
    for name, slack in support.margins.items():
        assert slack >= -1e-9, name
    assert (
        support.impulse_R1_minus[1] >= 0
        and support.impulse_R2[1] >= 0
        and support.impulse_R2_plus[1] >= 0
    )
    assert support.hind_takeoff_velocity >= 0


def test_double_support_agrees_with_the_dynamics_core(biped, support):
    """The three sub-phases recomputed with gaitsim.dynamics land on the same velocities."""
    d = dynamics.state(biped, support.qpos)
    minus = dynamics.impulsive_jump(biped, d, support.I_minus, ("left_tip",), qvel=support.qvel_b)
    assert np.allclose(minus.qvel_after, support.qvel_minus, atol=1e-9)
    assert np.allclose(minus.impulses[0], support.impulse_R1_minus, atol=1e-9)
    impact = dynamics.impact_map(biped, d, ("right_tip",), qvel=support.qvel_minus)
    assert np.allclose(impact.qvel_after, support.qvel_plus, atol=1e-9)
    assert np.allclose(impact.impulses[0], support.impulse_R2, atol=1e-9)
    plus = dynamics.impulsive_jump(biped, d, support.I_plus, ("right_tip",), qvel=support.qvel_plus)
    assert np.allclose(plus.qvel_after, support.qvel_a, atol=1e-9)


def test_work_formula_and_its_global_minimum(biped, support):
    dofs = biped.actuated_dofs
    w_minus = impulsive.impulse_work(
        support.I_minus, support.qvel_b[dofs], support.qvel_minus[dofs]
    )
    w_plus = impulsive.impulse_work(support.I_plus, support.qvel_plus[dofs], support.qvel_a[dofs])
    assert support.W == pytest.approx(w_minus.sum() + w_plus.sum())
    # sign-change case of eq. (10) by hand: rate from -1 to +3 under I = 2
    assert impulsive.impulse_work(2.0, -1.0, 3.0) == pytest.approx(2.0 * (1 + 9) / (2 * 4))
    assert impulsive.impulse_work(2.0, 1.0, 3.0) == pytest.approx(4.0)
    # the spread: most starts reach the best value
    assert support.report["starts_within_1e-6_of_best"] >= support.report["starts"] // 2


def test_finite_pulse_work_converges_to_the_impulsive_formula(biped, support):
    widths = [1.25e-3, 6.25e-4, 3.125e-4, 1.5625e-4]
    errors = []
    for width in widths:
        work, qvel = ballistic.pulse_work(biped, support, width=width, steps=200)
        errors.append(abs(work - support.W))
    assert all(e2 < e1 for e1, e2 in zip(errors, errors[1:], strict=False))
    assert errors[-1] < 1e-3 * support.W


def test_friction_and_approach_options(biped, step):
    qa = biped.mirror(step.qvel0)
    free = impulsive.solve_double_support(
        biped, step.qpos[-1], step.qvelT, qa, hind="left_tip", landing="right_tip", starts=8
    )
    need = max(
        abs(free.impulse_R1_minus[0]) / free.impulse_R1_minus[1],
        abs(free.impulse_R2[0]) / free.impulse_R2[1],
        abs(free.impulse_R2_plus[0]) / free.impulse_R2_plus[1],
    )
    mu = 0.5 * need
    held = impulsive.solve_double_support(
        biped, step.qpos[-1], step.qvelT, qa, hind="left_tip", landing="right_tip", mu=mu, starts=8
    )
    for imp in (held.impulse_R1_minus, held.impulse_R2, held.impulse_R2_plus):
        assert abs(imp[0]) <= mu * imp[1] + 1e-9
    assert held.W >= free.W - 1e-9  # a constraint can only cost
    with pytest.raises(ModelError, match="no impulsive double support satisfies"):
        impulsive.solve_double_support(
            biped,
            step.qpos[-1],
            step.qvelT,
            qa,
            hind="left_tip",
            landing="right_tip",
            mu=0.0,
            starts=4,
        )
    app = impulsive.solve_double_support(
        biped,
        step.qpos[-1],
        step.qvelT,
        qa,
        hind="left_tip",
        landing="right_tip",
        approach=True,
        starts=8,
    )
    assert app.landing_velocity <= 1e-12 and app.options["approach"]


def test_bad_problem_parameters(biped):
    with pytest.raises(ModelError, match=r"L must be in \(0, 1.814\) m"):
        ballistic.boundary_configurations(biped, L=2.0, arm_amplitude=0.0)
    with pytest.raises(ModelError, match="branch must be one of"):
        ballistic.solve_ballistic(biped, L=L, T=T, arm_amplitude=A, branch="sideways")
    with pytest.raises(ModelError, match="needs a point-foot biped"):
        ballistic.solve_ballistic(models.load_model("kaddar9"), L=L, T=T, arm_amplitude=A)


def test_interior_optimum_and_shorter_T_gives_smaller_optimal_amplitude():
    """Aoustin sec. V with the `winter` set (results/aoustin7_arm_swing.csv has the full curves)."""
    from gaitsim.app import arm_swing

    vertices = {}
    for t_step in (0.45, 0.5):
        rows = arm_swing.run_curve("winter", 0.45, t_step, [60.0, 72.0, 84.0], starts=8)
        assert all(r["status"] == "ok" and r["admissible"] for r in rows)
        w = [r["W"] for r in rows]
        assert w[1] < w[0] and w[1] < w[2]  # interior minimum
        a_opt, _, where = arm_swing.optimal_amplitude(rows)
        assert where == "interior"
        vertices[t_step] = a_opt
    assert vertices[0.45] < vertices[0.5]


def test_the_written_trajectory_validates_and_round_trips(ballistic_gait, tmp_path):
    from gaitsim.trajectory import GaitTrajectory

    traj = ballistic_gait.trajectory
    path = traj.save(tmp_path / "gait.npz")
    again = GaitTrajectory.load(path)
    assert again == traj
    assert again.provenance.costs["W"] == pytest.approx(ballistic_gait.double_support.W)
    event = again.events[0]
    assert event.kind == "impulsive_reset" and event.t == pytest.approx(T)
    for key in ("qvel_b", "qvel_minus", "qvel_plus", "qvel_a", "I_minus", "I_plus"):
        assert key in event.data
    # the cyclic relabelling chains: step 1 starts where step 0 ends, legs swapped
    biped = models.load_model("aoustin7")
    step1 = again.step(1, biped)
    assert np.allclose(step1.qpos[0], again.qpos[-1], atol=1e-8)
    assert np.allclose(step1.qvel[0], event.data["qvel_a"], atol=1e-12)
    assert step1.phases[0].contacts == ("right_tip",)
