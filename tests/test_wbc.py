"""The whole-body QP controller (`replay.wbc.WholeBodyQP`) against the equations of motion."""

import dataclasses

import mujoco
import numpy as np
import pytest

from gaitsim import dynamics, models
from replay.controller import ComputedTorque, ctrl_bounds, default_gains
from replay.wbc import WholeBodyQP, default_weights

CASES = [
    ("aoustin7", {"params_set": "winter"}, ("left_tip",)),
    ("kaddar9", {"arms": "active"}, ("left_heel", "left_toe")),
    ("kaddar9", {"arms": "bound"}, ("left_heel", "left_toe", "right_toe")),
    ("kaddar9", {"arms": "passive", "k": 4.8}, ("left_heel", "right_heel", "right_toe")),
]


def _state(biped, seed):
    """The home pose, a little disturbed, at small random velocities (position + velocity
    stages computed), and a reference near it."""
    rng = np.random.default_rng(seed)
    data = biped.make_data()
    data.qpos[:] = biped.model.key("home").qpos
    data.qpos[biped.actuated_dofs] += rng.normal(0, 0.02, biped.nu)
    data.qvel[:] = rng.normal(0, 0.05, biped.nv)
    mujoco.mj_forward(biped.model, data)
    qpos_ref = np.array(data.qpos) + rng.normal(0, 0.01, biped.nq)
    return data, qpos_ref, rng.normal(0, 0.05, biped.nv), rng.normal(0, 0.5, biped.nv)


@pytest.mark.parametrize(("name", "variant", "held"), CASES, ids=lambda c: str(c))
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_qp_solution_satisfies_the_equations_of_motion_and_the_cones(name, variant, held, seed):
    biped = models.load_model(name, **variant)
    data, qr, vr, ar = _state(biped, seed)
    wbc = WholeBodyQP(biped)
    ctrl = wbc(data, qr, vr, ar, held)
    sol = wbc.last
    assert sol["status"] == "optimal"
    m = dynamics.mass_matrix(biped, data)
    h = dynamics.bias_force(biped, data)
    jac = dynamics.contact_jacobian(biped, data, held)
    f = np.concatenate([sol["forces"][s] for s in held])
    B = biped.actuation_matrix
    residual = m @ sol["qacc"] + h - B @ sol["ctrl"] - jac.T @ f
    assert np.max(np.abs(residual)) < 1e-8
    for s in held:  # cones and the least normal force, to the solver's tolerance
        fx, fz = sol["forces"][s]
        assert fz >= wbc.weights.f_min - 1e-8
        assert abs(fx) <= wbc.mu * fz + 1e-8
    # held contacts follow their stabilised acceleration (here: anchors at the current point)
    # in the range of J: two points of one rigid foot cannot follow a centripetal mismatch
    jdq = dynamics.contact_jacobian_dot_qvel(biped, data, held)
    want = -wbc.weights.contact_kd * (jac @ data.qvel)
    miss = jac @ sol["qacc"] + jdq - want
    u, sv, _ = np.linalg.svd(jac, full_matrices=False)
    span = u[:, sv > 1e-9 * sv[0]]
    assert np.max(np.abs(span.T @ miss)) < 1e-8
    assert np.max(np.abs(miss)) < 1e-2  # m/s^2: what the rigid-foot projection leaves
    lo, hi = ctrl_bounds(biped)
    assert np.all(ctrl >= lo - 1e-12) and np.all(ctrl <= hi + 1e-12)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_without_base_weights_and_active_inequalities_it_is_the_computed_torque(seed):
    """Point-foot single support: the actuated joints' law fixes q̈ and the contact force."""
    biped = models.load_model("aoustin7", params_set="winter")
    data, qr, vr, ar = _state(biped, seed)
    weights = dataclasses.replace(
        default_weights(),
        base=0.0,
        trunk=0.0,
        ctrl=0.0,
        force=0.0,
        contact_kp=0.0,
        contact_kd=0.0,
        f_min=0.0,
    )
    wbc = WholeBodyQP(biped, default_gains(), weights=weights)  # computed torque's gains
    ctrl = wbc(data, qr, vr, ar, ("left_tip",))
    reference, _ = ComputedTorque(biped)(data, qr, vr, ar, ("left_tip",))
    fz = wbc.last["forces"]["left_tip"][1]
    assert fz > 1.0  # the cone and unilateral rows are inactive
    assert np.allclose(ctrl, reference, rtol=1e-7, atol=1e-7)


def test_an_impossible_plan_relaxes_the_torque_bounds_and_is_counted():
    """A least normal force only strong actuators could press: solved without the bounds."""
    biped = models.load_model("kaddar9", arms="active")
    biped.model.actuator_ctrllimited[:] = 1
    biped.model.actuator_ctrlrange[:] = [-0.01, 0.01]  # N*m
    data, qr, vr, ar = _state(biped, 0)
    wbc = WholeBodyQP(biped, weights=dataclasses.replace(default_weights(), f_min=1e4))
    ctrl = wbc(data, qr, vr, ar, ("left_heel", "left_toe"))
    assert wbc.infeasible_steps == 1 and wbc.last["status"] == "torque-limits-relaxed"
    assert np.max(np.abs(wbc.last["ctrl"])) > 0.01
    assert np.all(np.abs(ctrl) <= 0.01) and wbc.clipped_steps == 1


@pytest.mark.parametrize(("name", "variant", "held"), CASES[1:], ids=lambda c: str(c))
def test_soft_whole_body_without_base_weights_is_the_soft_contact_computed_torque(
    name, variant, held
):
    """No floating-base weight: the plan keeps the joints' law, realised through mj_inverse."""
    from replay.soft_contact import SoftContactComputedTorque
    from replay.wbc import SoftWholeBody

    biped = models.load_model(name, **variant)
    data, qr, vr, ar = _state(biped, 3)
    data.qpos[biped.joint_index("rootz")] -= 0.002  # 2 mm into the soft floor: loaded contacts
    mujoco.mj_forward(biped.model, data)
    weights = dataclasses.replace(default_weights(), base=0.0, trunk=0.0)
    ctrl = SoftWholeBody(biped, default_gains(), weights=weights)(data, qr, vr, ar, held)
    reference = SoftContactComputedTorque(biped)(data, qr, vr, ar)
    assert np.allclose(ctrl, reference, rtol=1e-6, atol=1e-6)


def test_soft_whole_body_trades_joint_tracking_for_the_floating_base():
    """With base weights the planned hip acceleration moves toward its PD target."""
    from replay.wbc import SoftWholeBody

    biped = models.load_model("kaddar9", arms="bound")
    data, qr, vr, ar = _state(biped, 4)
    data.qpos[biped.joint_index("rootz")] -= 0.002
    mujoco.mj_forward(biped.model, data)
    qr = np.array(qr)
    qr[biped.joint_index("rootz")] = data.qpos[biped.joint_index("rootz")] + 0.01  # hip 1 cm low
    z = biped.joint_index("rootz")

    def hip_acc(weights):
        d = mujoco.MjData(biped.model)
        d.qpos[:], d.qvel[:] = data.qpos, data.qvel
        mujoco.mj_forward(biped.model, d)
        d.ctrl[:] = SoftWholeBody(biped, weights=weights)(d, qr, vr, ar, ("left_heel", "left_toe"))
        mujoco.mj_forward(biped.model, d)
        return d.qacc[z]

    plain = hip_acc(dataclasses.replace(default_weights(), base=0.0, trunk=0.0))
    tracked = hip_acc(dataclasses.replace(default_weights(), base=10.0, trunk=10.0))
    assert tracked > plain  # the hip is pushed up toward its reference


@pytest.mark.parametrize("controller", ["wbc", "wbc-soft"])
def test_the_whole_body_controllers_run_in_the_replay_engine(controller):
    """Chosen by name, they drive every phase of a footed gait and their verdict is reported."""
    from gait_examples import kaddar9_gait

    import replay

    gait = kaddar9_gait()
    res = replay.replay(gait, steps=1, controller=controller)
    assert res.report()["options"]["controller"] == controller
    assert res.t.size > 10 and np.all(np.isfinite(res.ctrl))
    lo, hi = ctrl_bounds(models.load_model(gait.model, **gait.variant))
    assert np.all(res.ctrl >= lo) and np.all(res.ctrl <= hi)


@pytest.mark.parametrize(("name", "variant", "held"), CASES[1:], ids=lambda c: str(c))
@pytest.mark.parametrize("seed", [0, 5])
def test_the_closed_form_is_the_programme_solved_by_daqp(name, variant, held, seed):
    """Without actuator bounds the soft whole-body programme is an equality-constrained least
    squares: its closed form (compiled, the Jacobian's unactuated rows from its columns by
    symmetry) gives DAQP's solution over MuJoCo's full forward-difference Jacobian."""
    from replay.wbc import SoftWholeBody

    biped = models.load_model(name, **variant)
    data, qr, vr, ar = _state(biped, seed)
    data.qpos[biped.joint_index("rootz")] -= 0.002  # loaded soft contacts
    mujoco.mj_forward(biped.model, data)
    fast = SoftWholeBody(biped)
    slow = SoftWholeBody(biped)
    assert fast.closed_form
    slow.closed_form = False  # the general path: mjd_inverseFD and DAQP
    a, b = fast(data, qr, vr, ar, held), slow(data, qr, vr, ar, held)
    assert np.allclose(a, b, rtol=1e-7, atol=1e-6)
    assert fast.exact.worst_residual < 1e-9 and slow.exact.worst_residual < 1e-9
    # the realised controls leave the unactuated rows of MuJoCo's inverse dynamics at zero
    d = mujoco.MjData(biped.model)
    d.qpos[:], d.qvel[:], d.ctrl[:] = data.qpos, data.qvel, a
    mujoco.mj_forward(biped.model, d)
    mujoco.mj_inverse(biped.model, d)
    assert np.max(np.abs(d.qfrc_inverse[fast.unact])) < 1e-6


def test_the_inverse_dynamics_jacobian_is_symmetric():
    """MuJoCo's soft-contact inverse dynamics is the gradient of a convex cost: its Jacobian in
    the accelerations (forward differences) is symmetric, so its unactuated rows are its
    columns in the unactuated directions, as the closed form reads them."""
    biped = models.load_model("kaddar9", arms="bound")
    data, *_ = _state(biped, 2)
    data.qpos[biped.joint_index("rootz")] -= 0.002
    mujoco.mj_forward(biped.model, data)
    assert data.ncon >= 2
    jac_t = np.zeros((biped.nv, biped.nv))
    mujoco.mjd_inverseFD(biped.model, data, 1e-3, 0, None, None, jac_t, None, None, None, None)
    scale = np.max(np.abs(jac_t))
    assert np.max(np.abs(jac_t - jac_t.T)) < 1e-9 * scale


@pytest.mark.parametrize(("name", "variant", "held"), CASES, ids=lambda c: str(c))
@pytest.mark.parametrize("seed", [0, 3])
def test_the_compiled_qp_is_daqps_solution(name, variant, held, seed):
    """The rigid QP's compiled build and active-set solve (`replay.wbc_kernels`) give the
    controls of the numpy build solved by DAQP."""
    biped = models.load_model(name, **variant)
    data, qr, vr, ar = _state(biped, seed)
    data.qpos[biped.joint_index("rootz")] -= 0.001  # loaded, some cones active
    mujoco.mj_forward(biped.model, data)
    fast, slow = WholeBodyQP(biped), WholeBodyQP(biped)
    slow.compiled = False
    a, b = fast(data, qr, vr, ar, held), slow(data, qr, vr, ar, held)
    assert fast.daqp_steps == 0 and slow.daqp_steps == 1
    assert np.allclose(a, b, rtol=1e-7, atol=1e-6)
    for s in held:
        assert np.allclose(fast.last["forces"][s], slow.last["forces"][s], rtol=1e-7, atol=1e-5)


@pytest.mark.parametrize("seed", range(8))
def test_the_active_set_solve_is_daqps_on_random_programmes(seed):
    """Goldfarb-Idnani's method (`replay.wbc_kernels.active_set_qp`) against DAQP on strictly
    convex programmes with equalities and inequalities, several of them active."""
    import daqp

    from replay.wbc_kernels import active_set_qp

    rng = np.random.default_rng(seed)
    n, me, mi = 10, 3, 12
    r = rng.normal(size=(n, n))
    h = r @ r.T + 0.1 * np.eye(n)
    lin = rng.normal(size=n) * 10
    x0 = rng.normal(size=n)  # a feasible point, so that the programme is feasible
    a, g = rng.normal(size=(me, n)), rng.normal(size=(mi, n))
    b, gb = a @ x0, g @ x0 + rng.uniform(0.0, 1.0, mi)
    x = np.empty(n)
    assert active_set_qp(h, lin, a, b, g, gb, x, 200)
    rows = np.vstack([a, g])
    upper = np.concatenate([b, gb])
    lower = np.concatenate([b, np.full(mi, -1e30)])
    sense = np.concatenate([np.full(me, 5), np.zeros(mi)]).astype(np.intc)
    ref, _, flag, _ = daqp.solve(h, lin, rows, upper, lower, sense)
    assert flag == 1
    assert np.sum(g @ ref > gb - 1e-7) >= 1  # some inequality holds at its bound
    np.testing.assert_allclose(x, ref, rtol=1e-6, atol=1e-6)
    assert np.max(np.abs(a @ x - b)) < 1e-10 and np.all(g @ x <= gb + 1e-9)


@pytest.mark.parametrize(("name", "variant", "held"), CASES[1:], ids=lambda c: str(c))
def test_the_reference_torques_term_in_closed_form_is_the_programme_solved_by_daqp(
    name, variant, held
):
    """`WbcWeights.ctrl_ref`'s term ``w |u(d) − u_ref|²`` makes the programme dense: its
    compiled solve (every column of G by forward differences) gives DAQP's solution; reference
    torques that are all zero (a gait without torques) leave the controls as without them."""
    from replay.wbc import SoftWholeBody

    biped = models.load_model(name, **variant)
    data, qr, vr, ar = _state(biped, 5)
    data.qpos[biped.joint_index("rootz")] -= 0.002  # loaded soft contacts
    mujoco.mj_forward(biped.model, data)
    plain = SoftWholeBody(biped)(data, qr, vr, ar, held)
    u_ref = plain + np.linspace(-5.0, 5.0, biped.nu)
    for w in (1e-3, 1e-1):
        weights = dataclasses.replace(default_weights(), ctrl_ref=w)
        fast, slow = SoftWholeBody(biped, weights=weights), SoftWholeBody(biped, weights=weights)
        assert fast.closed_form
        slow.closed_form = False
        a = fast(data, qr, vr, ar, held, ctrl_ref=u_ref)
        b = slow(data, qr, vr, ar, held, ctrl_ref=u_ref)
        assert np.allclose(a, b, rtol=1e-7, atol=1e-6)
        assert not np.allclose(a, plain, atol=1e-3)  # the term acts
        assert fast.exact.worst_residual < 1e-9
    none = SoftWholeBody(biped)(data, qr, vr, ar, held, ctrl_ref=np.zeros(biped.nu))
    assert np.array_equal(none, plain)


def test_the_reference_torques_term_brings_a_replays_torques_to_the_gaits(committed_optimum):
    """Over a replayed step of a committed optimum, ``wbc-soft``'s controls are nearer the
    gait's own torques with `WbcWeights.ctrl_ref` (an option, `ReplayOptions.wbc_weights`)
    than without it; the result's options give the weights used."""
    import replay
    from replay.wbc import WbcWeights

    gait = committed_optimum("active", 0.6)

    def distance(weights) -> tuple[float, dict]:
        opts = replay.ReplayOptions(steps=1, controller="wbc-soft", wbc_weights=weights)
        res = replay.replay(gait, options=opts)
        u_ref = np.stack([np.interp(res.t, gait.t, u) for u in gait.ctrl.T], axis=1)
        return float(np.mean(np.abs(res.ctrl - u_ref))), res.report()["options"]["wbc_weights"]

    (off, used_off), (on, used_on) = distance(None), distance(WbcWeights(ctrl_ref=1e-3))
    assert used_off == dataclasses.asdict(default_weights()) and used_off["ctrl_ref"] == 0.0
    assert used_on["ctrl_ref"] == 1e-3
    assert on < 0.95 * off, (on, off)  # 4.30 against 4.66 N*m when written


def test_bad_whole_body_weights_are_refused():
    import replay
    from gaitsim.errors import TrajectoryError

    with pytest.raises(TrajectoryError, match=r"^wbc_weights must be a replay.wbc.WbcWeights"):
        replay.ReplayOptions(wbc_weights={"ctrl_ref": 1e-3})
