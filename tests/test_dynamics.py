"""gaitsim.dynamics against an independent planar Lagrangian, against mj_inverse, and by physics."""

import mujoco
import numpy as np
import pytest
import scipy.optimize

from gaitsim import dynamics, models
from gaitsim.errors import ModelError

G = 9.81

# aoustin7 `winter` set, written out from mjcf/aoustin7/README.md (not read from the code)
A7 = dict(
    m1=4.6,
    m2=8.6,
    m3=41.1,
    m6=3.75,
    l1=0.497,
    l2=0.41,
    s1=0.324,
    s2=0.18,
    s3=0.386,
    s6=0.33,
    sb=0.35,
    B1=0.0521,
    B2=0.151,
    B3=2.64,
    B6=0.1725,
)


def _planar_lagrangian(q, qd, p=A7):
    """Hand-derived M(q) (9, 9) and h(q, qd) (9,) of aoustin7 in MuJoCo's coordinates.

    q = (x, z, phi, hip_l, knee_l, hip_r, knee_r, shoulder_l, shoulder_r). Each link's absolute
    angle is a fixed sum of q's; a point at distance d along a link pointing down (legs, arms) sits
    at -d (sin a, cos a) from its joint, along a link pointing up (trunk) at +d (sin a, cos a).
    Kane's form: M = sum m J^T J + B a^T a, h = sum m J^T (Jdot qd + (0, g)).
    """
    n = 9

    # absolute angle selectors (rows a_i: angle_i = a_i . q)
    def sel(*idx):
        a = np.zeros(n)
        a[list(idx)] = 1.0
        return a

    trunk, thigh_l, shin_l = sel(2), sel(2, 3), sel(2, 3, 4)
    thigh_r, shin_r, arm_l, arm_r = sel(2, 5), sel(2, 5, 6), sel(2, 7), sel(2, 8)
    # each COM as a list of (signed length, angle selector) terms added to the hip
    coms = [
        (p["m3"], p["B3"], trunk, [(+p["s3"], trunk)]),
        (p["m2"], p["B2"], thigh_l, [(-p["s2"], thigh_l)]),
        (p["m1"], p["B1"], shin_l, [(-p["l2"], thigh_l), (-p["s1"], shin_l)]),
        (p["m2"], p["B2"], thigh_r, [(-p["s2"], thigh_r)]),
        (p["m1"], p["B1"], shin_r, [(-p["l2"], thigh_r), (-p["s1"], shin_r)]),
        (p["m6"], p["B6"], arm_l, [(+p["sb"], trunk), (-p["s6"], arm_l)]),
        (p["m6"], p["B6"], arm_r, [(+p["sb"], trunk), (-p["s6"], arm_r)]),
    ]
    mass = np.zeros((n, n))
    h = np.zeros(n)
    for m, inertia, a_rot, terms in coms:
        jac = np.zeros((2, n))
        jac[0, 0] = jac[1, 1] = 1.0
        bias = np.zeros(2)
        for d, a in terms:
            ang, rate = a @ q, a @ qd
            jac += d * np.outer([np.cos(ang), -np.sin(ang)], a)  # d/dq of d (sin, cos)
            bias += -d * np.array([np.sin(ang), np.cos(ang)]) * rate**2
        mass += m * jac.T @ jac + inertia * np.outer(a_rot, a_rot)
        h += m * jac.T @ (bias + np.array([0.0, G]))
    return mass, h


@pytest.fixture(scope="module")
def a7():
    return models.load_model("aoustin7", params_set="winter")


@pytest.fixture(scope="module")
def k9():
    return models.load_model("kaddar9")


def _random_state(biped, rng, scale=1.0):
    q = np.array(biped.model.key("home").qpos) + rng.uniform(-0.6, 0.6, biped.nq) * scale
    return q, rng.normal(0, 2.0, biped.nv)


def _at_rest(biped, q, qd, sites):
    """Projects qd so the contact points are at rest (a held rigid foot cannot rotate)."""
    jac = dynamics.contact_jacobian(biped, dynamics.state(biped, q), sites)
    return qd - np.linalg.pinv(jac) @ (jac @ qd)


def test_mass_matrix_and_bias_match_hand_derived_lagrangian(a7):
    rng = np.random.default_rng(10)
    for _ in range(20):
        q, qd = _random_state(a7, rng)
        d = dynamics.state(a7, q, qd)
        m_ref, h_ref = _planar_lagrangian(q, qd)
        m_mj, h_mj = dynamics.mass_matrix(a7, d), dynamics.bias_force(a7, d)
        assert np.abs(m_mj - m_ref).max() <= 1e-9 * np.abs(m_ref).max()
        assert np.abs(h_mj - h_ref).max() <= 1e-9 * np.abs(h_ref).max()


def test_contact_jacobian_and_jdot_by_finite_differences(k9):
    rng = np.random.default_rng(11)
    sites = ("left_heel", "right_toe")
    q, qd = _random_state(k9, rng)
    d = dynamics.state(k9, q, qd)
    jac = dynamics.contact_jacobian(k9, d, sites)
    eps = 1e-6
    for j in range(k9.nv):
        dq = np.zeros(k9.nv)
        dq[j] = eps
        xp = np.array([dynamics.state(k9, q + dq).site(s).xpos[[0, 2]] for s in sites]).ravel()
        xm = np.array([dynamics.state(k9, q - dq).site(s).xpos[[0, 2]] for s in sites]).ravel()
        assert np.allclose(jac[:, j], (xp - xm) / (2 * eps), atol=1e-8)
    # Jdot qdot = d/dt (J qdot) at fixed qdot, along q(t) = q + t qdot
    dt = 1e-6
    jp = dynamics.contact_jacobian(k9, dynamics.state(k9, q + dt * qd, qd), sites) @ qd
    jm = dynamics.contact_jacobian(k9, dynamics.state(k9, q - dt * qd, qd), sites) @ qd
    assert np.allclose(
        dynamics.contact_jacobian_dot_qvel(k9, d, sites), (jp - jm) / (2 * dt), atol=1e-5
    )


def test_forward_dynamics_holds_contacts_and_agrees_with_mujoco_free_flight(a7):
    rng = np.random.default_rng(12)
    q, qd = _random_state(a7, rng)
    ctrl = rng.normal(0, 30, a7.nu)
    d = dynamics.state(a7, q, qd)
    free = dynamics.forward_dynamics(a7, d, ctrl, ())
    d.ctrl[:] = ctrl
    q_air = q.copy()
    q_air[1] += 5.0  # lifted: MuJoCo has no contact to add
    d_air = dynamics.state(a7, q_air, qd)
    d_air.ctrl[:] = ctrl
    mujoco.mj_forward(a7.model, d_air)
    assert np.allclose(free.qacc, d_air.qacc, rtol=1e-9, atol=1e-9)
    held = dynamics.forward_dynamics(a7, d, ctrl, ("left_tip",))
    jac = dynamics.contact_jacobian(a7, d, ("left_tip",))
    jdq = dynamics.contact_jacobian_dot_qvel(a7, d, ("left_tip",))
    assert np.allclose(jac @ held.qacc + jdq, 0.0, atol=1e-9)
    m, h = dynamics.mass_matrix(a7, d), dynamics.bias_force(a7, d)
    assert np.allclose(
        m @ held.qacc + h, a7.actuation_matrix @ ctrl + jac.T @ held.forces.ravel(), atol=1e-8
    )


def test_inverse_dynamics_against_mj_inverse(k9):
    """Fully actuated flat-foot single support: torques plus contact forces equal qfrc_inverse."""
    rng = np.random.default_rng(13)
    q, qd = _random_state(k9, rng)
    q[1] += 3.0  # lift so MuJoCo adds no contact constraint force of its own
    sites = ("left_heel", "left_toe")
    qd = _at_rest(k9, q, qd, sites)
    d = dynamics.state(k9, q, qd)
    # a contact-consistent acceleration: forward dynamics under random torques
    qacc = dynamics.forward_dynamics(k9, d, rng.normal(0, 20, k9.nu), sites).qacc
    inv = dynamics.inverse_dynamics(k9, d, qacc, sites)
    assert inv.status == "determined" and inv.redundancy == 0
    d.qacc[:] = qacc
    mujoco.mj_inverse(k9.model, d)
    jac = dynamics.contact_jacobian(k9, d, sites)
    lhs = k9.actuation_matrix @ inv.ctrl + jac.T @ inv.forces.ravel()
    assert np.allclose(lhs, d.qfrc_inverse, rtol=1e-9, atol=1e-8)
    assert inv.constraint_residual < 1e-9


def test_inverse_then_forward_round_trip(k9):
    rng = np.random.default_rng(14)
    q, qd = _random_state(k9, rng)
    sites = ("left_heel", "left_toe")
    qd = _at_rest(k9, q, qd, sites)
    d = dynamics.state(k9, q, qd)
    ctrl = rng.normal(0, 20, k9.nu)
    fwd = dynamics.forward_dynamics(k9, d, ctrl, sites)
    inv = dynamics.inverse_dynamics(k9, d, fwd.qacc, sites)
    assert np.allclose(inv.ctrl, ctrl, atol=1e-8)
    # flat foot: the net wrench is exact (the heel/toe split is statically indeterminate)
    assert np.allclose(inv.forces.sum(axis=0), fwd.forces.sum(axis=0), atol=1e-7)
    assert fwd.rank == 3


def test_point_foot_single_support_is_underactuated_with_the_stance_angle_free(a7):
    rng = np.random.default_rng(15)
    q, qd = _random_state(a7, rng, scale=0.3)
    d = dynamics.state(a7, q, qd)
    ctrl = rng.normal(0, 20, a7.nu)
    fwd = dynamics.forward_dynamics(a7, d, ctrl, ("left_tip",))
    request = fwd.qacc.copy()
    request[a7.unactuated_dofs] += 3.0  # nonsense for the free coordinates: must be overridden
    inv = dynamics.inverse_dynamics(a7, d, request, ("left_tip",))
    assert inv.status == "underactuated"
    assert inv.free_coordinates == ("q1",)  # the stance angle, absolute angle of left_shin
    assert np.allclose(inv.ctrl, ctrl, atol=1e-7)
    assert np.allclose(inv.qacc, fwd.qacc, atol=1e-8)
    assert np.allclose(inv.forces, fwd.forces, atol=1e-7)
    right = dynamics.inverse_dynamics(a7, d, request, ("right_tip",))
    assert right.free_coordinates == ("q1",)  # q1 is the stance shin whichever leg stands


def _double_support_state(k9):
    """Kaddar double support at rest: front (left) heel and rear (right) toe on the floor, the
    front foot toe-up, the rear foot heel-up; the rear knee is solved so both points touch."""
    q = np.zeros(k9.nq)
    q[k9.joint_index("left_hip")], q[k9.joint_index("left_knee")] = -0.35, 0.1
    q[k9.joint_index("left_ankle")] = -0.15 - (-0.35 + 0.1)  # front foot pitched -0.15 rad
    q[k9.joint_index("right_hip")] = 0.35

    def gap(knee):
        q[k9.joint_index("right_knee")] = knee
        q[k9.joint_index("right_ankle")] = 0.3 - (0.35 + knee)  # rear foot pitched +0.3 rad
        d = dynamics.state(k9, q)
        return d.site("right_toe").xpos[2] - d.site("left_heel").xpos[2]

    scipy.optimize.brentq(gap, 0.0, 1.2, xtol=1e-14)
    q[k9.joint_index("rootz")] -= dynamics.state(k9, q).site("left_heel").xpos[2]
    return q


def test_double_support_minimises_torques_within_friction_cones(k9):
    q = _double_support_state(k9)
    d = dynamics.state(k9, q)
    sites = ("left_heel", "right_toe")
    assert np.allclose([d.site(s).xpos[2] for s in sites], 0.0, atol=1e-9)
    # a contact-consistent acceleration (static: qacc = 0 at rest satisfies J qacc = 0)
    qacc = np.zeros(k9.nv)
    inv = dynamics.inverse_dynamics(k9, d, qacc, sites, mu=0.7)
    assert inv.redundancy == 1 and inv.status in ("optimal", "clipped")
    assert inv.friction_margin >= -1e-8
    # dynamics hold
    m, h = dynamics.mass_matrix(k9, d), dynamics.bias_force(k9, d)
    jac = dynamics.contact_jacobian(k9, d, sites)
    assert np.allclose(
        k9.actuation_matrix @ inv.ctrl + jac.T @ inv.forces.ravel(), m @ qacc + h, atol=1e-8
    )
    # the weight is carried: total vertical force = m g
    assert inv.forces[:, 1].sum() == pytest.approx(k9.total_mass * G, rel=1e-9)
    # no feasible split along the one-dimensional family has a lower torque cost (scan r2x)
    cost = inv.ctrl @ inv.ctrl
    g = np.hstack([k9.actuation_matrix, jac.T])
    null = np.linalg.svd(g)[2][-1]
    for s in np.linspace(-200, 200, 4001):
        z = np.r_[inv.ctrl, inv.forces.ravel()] + s * null
        f = z[k9.nu :].reshape(-1, 2)
        if np.all(0.7 * f[:, 1] - np.abs(f[:, 0]) >= 0):
            assert z[: k9.nu] @ z[: k9.nu] >= cost - 1e-6
    # a slippery floor cannot hold the same motion: reported, and the least violation returned
    slippery = dynamics.inverse_dynamics(k9, d, qacc, sites, mu=0.0)
    assert slippery.status in ("clipped", "infeasible")
    assert slippery.friction_margin <= 1e-9
    # accelerating the COM forward needs a net horizontal force: impossible on ice
    ctrl = np.random.default_rng(18).normal(0, 20, k9.nu)
    moving = dynamics.forward_dynamics(k9, d, ctrl, sites)
    assert abs(moving.forces[:, 0].sum()) > 1.0
    ice = dynamics.inverse_dynamics(k9, d, moving.qacc, sites, mu=0.0)
    assert ice.status == "infeasible" and ice.friction_margin < -0.5
    assert np.allclose(
        k9.actuation_matrix @ ice.ctrl + jac.T @ ice.forces.ravel(), m @ moving.qacc + h, atol=1e-6
    )


def test_passive_point_foot_impact(a7):
    """Swing tip lands, stance tip leaves: landing velocity zero, angular momentum about the
    landing point conserved, the ground impulse points upward."""
    q = np.array(a7.model.key("home").qpos)  # both tips on the floor, right tip behind
    # pre-impact: rotating forward about the rear (right) stance tip, arms swinging
    d = dynamics.state(a7, q)
    jac = dynamics.contact_jacobian(a7, d, ("right_tip",))
    rng = np.random.default_rng(16)
    qd = rng.normal(0, 0.5, a7.nv)
    qd -= np.linalg.pinv(jac) @ (jac @ qd)  # stance tip at rest
    d = dynamics.state(a7, q, qd)
    res = dynamics.impact_map(a7, d, ("left_tip",))
    d_after = dynamics.state(a7, q, res.qvel_after)
    assert np.allclose(dynamics.contact_velocity(a7, d_after, ("left_tip",)), 0.0, atol=1e-12)
    p = d.site("left_tip").xpos
    assert _angular_momentum_y(a7, d, p) == pytest.approx(
        _angular_momentum_y(a7, d_after, p), abs=1e-9
    )
    # linear momentum jump equals the ground impulse
    assert np.allclose(
        _linear_momentum(a7, d_after) - _linear_momentum(a7, d), res.impulses.sum(axis=0), atol=1e-9
    )


def test_feasible_impact_impulse_points_upward(a7):
    """A walking-like pre-impact velocity (hip moving forward and down onto the front tip)."""
    q = np.array(a7.model.key("home").qpos)
    d = dynamics.state(a7, q)
    # rigid rotation of the whole biped about the rear tip (-0.225, 0): forward, front tip falling
    omega = 1.5  # rad/s about +y, which turns +z toward +x: the body tips forward
    qd = np.zeros(a7.nv)
    qd[a7.joint_index("rooty")] = omega
    hip = d.site("hip").xpos
    rear = d.site("right_tip").xpos
    r = hip - rear
    # velocity of the hip for rotation omega about y: v = omega * (r_z, -r_x)
    qd[a7.joint_index("rootx")] = omega * r[2]
    qd[a7.joint_index("rootz")] = -omega * r[0]
    d = dynamics.state(a7, q, qd)
    assert np.allclose(dynamics.contact_velocity(a7, d, ("right_tip",)), 0.0, atol=1e-12)
    v_front = dynamics.contact_velocity(a7, d, ("left_tip",))[0]
    assert v_front[1] < 0  # approaching the floor
    res = dynamics.impact_map(a7, d, ("left_tip",))
    assert res.impulses[0, 1] > 0
    # the rear tip leaves upward (take-off condition of Aoustin III-B)
    d_after = dynamics.state(a7, q, res.qvel_after)
    assert dynamics.contact_velocity(a7, d_after, ("right_tip",))[0, 1] > 0


def test_impulsive_jump_with_a_held_tip(a7):
    """Joint impulses with the stance tip held: tip stays at rest, angular momentum about it is
    conserved (joint impulses are internal), and the jump is linear in I."""
    q = np.array(a7.model.key("home").qpos)
    rng = np.random.default_rng(17)
    d = dynamics.state(a7, q)
    held = ("left_tip",)
    jac = dynamics.contact_jacobian(a7, d, held)
    qd = rng.normal(0, 0.5, a7.nv)
    qd -= np.linalg.pinv(jac) @ (jac @ qd)
    d = dynamics.state(a7, q, qd)
    imp = rng.normal(0, 5, a7.nu)
    res = dynamics.impulsive_jump(a7, d, imp, held)
    d_after = dynamics.state(a7, q, res.qvel_after)
    assert np.allclose(dynamics.contact_velocity(a7, d_after, held), 0.0, atol=1e-12)
    p = d.site("left_tip").xpos
    assert _angular_momentum_y(a7, d, p) == pytest.approx(
        _angular_momentum_y(a7, d_after, p), abs=1e-9
    )
    zero = dynamics.impulsive_jump(a7, d, np.zeros(a7.nu), held)
    twice = dynamics.impulsive_jump(a7, d, 2 * imp, held)
    assert np.allclose(zero.qvel_after, qd, atol=1e-12)
    assert np.allclose(twice.qvel_after - qd, 2 * (res.qvel_after - qd), atol=1e-10)


def _linear_momentum(biped, d):
    """(p_x, p_z) from the bodies' COM velocities (independent of the joint-space formulation)."""
    m = biped.model
    total = np.zeros(2)
    for b in range(1, m.nbody):
        jacp = np.zeros((3, m.nv))
        mujoco.mj_jacBodyCom(m, d, jacp, None, b)
        total += m.body_mass[b] * (jacp @ d.qvel)[[0, 2]]
    return total


def _angular_momentum_y(biped, d, point):
    """Angular momentum about +y of the whole biped about a world point, kg*m^2/s."""
    m = biped.model
    total = 0.0
    for b in range(1, m.nbody):
        jacp = np.zeros((3, m.nv))
        jacr = np.zeros((3, m.nv))
        mujoco.mj_jacBodyCom(m, d, jacp, jacr, b)
        v = jacp @ d.qvel
        w = jacr @ d.qvel
        r = d.xipos[b] - point
        total += m.body_mass[b] * (r[2] * v[0] - r[0] * v[2]) + m.body_inertia[b][1] * w[1]
    return total


def test_bad_contact_sets_raise(a7):
    d = dynamics.state(a7, np.zeros(a7.nq))
    with pytest.raises(
        ModelError,
        match=(
            r"unknown contact site 'left_heel' for 'aoustin7';"
            r" available: \['left_tip', 'right_tip'\]"
        ),
    ):
        dynamics.contact_jacobian(a7, d, ("left_heel",))
    with pytest.raises(ModelError, match="repeated sites"):
        dynamics.contact_jacobian(a7, d, ("left_tip", "left_tip"))
    with pytest.raises(ModelError, match=r"qpos must have shape \(9,\) for 'aoustin7', got \(3,\)"):
        dynamics.state(a7, np.zeros(3))
