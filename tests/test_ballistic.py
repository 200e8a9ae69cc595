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
    # the certificate: several starts (spread over the whole box) reach the best value
    assert support.report["starts_within_1e-6_of_best"] >= 3
    assert support.report["worst_W"] >= support.report["median_W"] >= support.W - 1e-9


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


# --- issue 17: the certified least-work double support -------------------------------------------
@pytest.fixture(scope="module")
def printed_step():
    """The known point: `printed` set, L = 0.45 m, T = 0.50 s, a = 0."""
    biped = models.load_model("aoustin7", params_set="printed")
    return biped, ballistic.solve_ballistic(biped, L=0.45, T=0.5, arm_amplitude=0.0)


def _solve(biped, step, solver=impulsive.solve_double_support, **kw):
    return solver(
        biped,
        step.qpos[-1],
        step.qvelT,
        biped.mirror(step.qvel0),
        hind="left_tip",
        landing="right_tip",
        **kw,
    )


def test_known_point_reaches_the_least_work_basin(printed_step):
    """printed, L 0.45, T 0.5, a 0: W = 56.65 J (the former solver stopped at 110.27 J)."""
    biped, step = printed_step
    ds = _solve(biped, step)
    assert ds.W == pytest.approx(56.65, rel=1e-3)
    for name in ("R1_minus_z >= 0", "R2_z >= 0", "R2_plus_z >= 0", "hind tip takeoff v_z >= 0"):
        assert ds.margins[name] > 1e-3, name  # every constraint holds with slack
    assert ds.impulse_R1_minus[1] > 0 and ds.impulse_R2[1] > 0 and ds.impulse_R2_plus[1] > 0
    assert ds.hind_takeoff_velocity > 0
    assert ds.residual < 1e-9
    # the certificate: several starts reach the best value, and the best is inside the box
    assert ds.report["starts_within_1e-6_of_best"] >= 3
    assert ds.report["best_p_norm_inf"] < 0.5 * ds.report["search_radius"]


def test_global_solve_is_never_worse_than_the_former_solver(biped, step, printed_step):
    import legacy_double_support

    cases = [(biped, step, {}), (*printed_step, {}), (biped, step, {"mu": 1.0})]
    for b, s, kw in cases:
        new = _solve(b, s, **kw)
        old = _solve(b, s, solver=legacy_double_support.solve_double_support, starts=16, **kw)
        assert new.W <= old.W * (1 + 1e-9) + 1e-9, (b.variant, kw, new.W, old.W)
        assert min(new.margins.values()) >= -1e-9


@pytest.mark.slow
@pytest.mark.parametrize(
    ("params_set", "T", "a_deg"),
    [
        ("winter", 0.45, 60.0),
        ("winter", 0.45, 88.0),
        ("decimal", 0.5, 84.0),
        ("printed", 0.55, 48.0),
    ],
)
def test_global_solve_against_former_solver_and_differential_evolution(params_set, T, a_deg):
    import legacy_double_support

    b = models.load_model("aoustin7", params_set=params_set)
    s = ballistic.solve_ballistic(b, L=0.45, T=T, arm_amplitude=np.radians(a_deg))
    new = _solve(b, s)
    old = _solve(b, s, solver=legacy_double_support.solve_double_support, starts=16)
    assert new.W <= old.W * (1 + 1e-9) + 1e-9
    fam = impulsive.double_support_family(
        b, s.qpos[-1], s.qvelT, b.mirror(s.qvel0), hind="left_tip", landing="right_tip"
    )
    w_de, _ = impulsive.cross_check(fam, radius=new.report["search_radius"], seed=1)
    assert new.W <= w_de * (1 + 1e-6)  # an independent global method finds nothing lower


def test_cross_check_by_differential_evolution_agrees(printed_step):
    biped, step = printed_step
    ds = _solve(biped, step)
    fam = impulsive.double_support_family(
        biped,
        step.qpos[-1],
        step.qvelT,
        biped.mirror(step.qvel0),
        hind="left_tip",
        landing="right_tip",
    )
    w_de, p_de = impulsive.cross_check(fam, radius=ds.report["search_radius"], maxiter=150)
    assert w_de == pytest.approx(ds.W, rel=1e-6)
    assert fam.work(p_de) == pytest.approx(w_de)


def test_analytic_gradient_equals_central_differences(biped, support):
    fam = impulsive.double_support_family(
        biped, support.qpos, support.qvel_b, support.qvel_a, hind="left_tip", landing="right_tip"
    )
    rng = np.random.default_rng(3)
    checked = 0
    for p in rng.normal(scale=5.0, size=(40, 5)):
        w, grad = impulsive.work_and_gradient(fam, p)
        s_imp, o_imp, s_rate, o_rate, fixed = fam.terms
        if np.min(np.abs(s_imp @ p + o_imp)) < 1e-3:  # too near a kink |I_i| = 0
            continue
        h = 1e-6
        fd = np.array([(fam.work(p + h * e) - fam.work(p - h * e)) / (2 * h) for e in np.eye(5)])
        assert np.allclose(grad, fd, rtol=1e-6, atol=1e-6), (grad, fd)
        checked += 1
    assert checked >= 30
    # the batch form equals the single-point form
    pts = rng.normal(size=(7, 5))
    wb, gb = impulsive.work_and_gradient(fam, pts)
    for i, p in enumerate(pts):
        w1, g1 = impulsive.work_and_gradient(fam, p)
        assert wb[i] == pytest.approx(w1) and np.allclose(gb[i], g1)


def test_family_basis_is_orthonormal_in_the_pre_impact_velocity(biped, support):
    fam = impulsive.double_support_family(
        biped, support.qpos, support.qvel_b, support.qvel_a, hind="left_tip", landing="right_tip"
    )
    nv = fam.basis[fam.system.blocks["qvel_minus"]]
    assert np.allclose(nv.T @ nv, np.eye(5), atol=1e-10)
    for p in np.random.default_rng(0).normal(size=(5, 5)):
        z = fam.z(p)
        assert np.max(np.abs(fam.system.a @ z - fam.system.c)) < 1e-9  # eqs (4)-(7) hold


def test_sped_up_bvp_gives_the_former_solutions():
    """qvel0 of the former solver (dense solves, fresh FD Jacobians; tests/testdata) to 1e-9."""
    import json
    from pathlib import Path

    ref = json.loads((Path(__file__).parent / "testdata/ballistic_bvp_reference.json").read_text())
    for case in ref["cases"]:
        b = models.load_model("aoustin7", params_set=case["params_set"])
        s = ballistic.solve_ballistic(
            b, L=0.45, T=0.5, arm_amplitude=np.radians(case["arm_amplitude_deg"])
        )
        assert np.max(np.abs(s.qvel0 - np.asarray(case["qvel0"]))) < 1e-9
        assert s.residual < 1e-8


def test_warm_start_reuses_the_jacobian_and_gives_the_cold_solution(biped, step):
    a2 = A + np.radians(4.0)
    warm = ballistic.solve_ballistic(biped, L=L, T=T, arm_amplitude=a2, warm_start=step)
    cold = ballistic.solve_ballistic(biped, L=L, T=T, arm_amplitude=a2)
    assert warm.report["warm_start"] and warm.report["fresh_jacobians"] == 0
    assert np.max(np.abs(warm.qvel0 - cold.qvel0)) < 1e-9


def test_stance_dynamics_factorised_solve_matches_mujoco(biped):
    dyn = ballistic.StanceDynamics(biped, "left_tip")
    rng = np.random.default_rng(5)
    for _ in range(10):
        th, thd = rng.normal(scale=0.3, size=7), rng.normal(scale=2.0, size=7)
        qacc, lam = dyn.accel(th, thd)
        q, v = dyn.full_state(th, thd)
        fwd = dynamics.forward_dynamics(
            biped, dynamics.state(biped, q, v), np.zeros(biped.nu), ("left_tip",)
        )
        assert np.allclose(fwd.qacc, qacc, atol=1e-9) and np.allclose(fwd.forces[0], lam, atol=1e-8)


def test_committed_study_matches_the_model_card():
    """results/aoustin7_arm_swing*.csv: format, the known point, and the card's optima."""
    from pathlib import Path

    from gaitsim.app import arm_swing

    root = Path(__file__).parent.parent
    card = (root / "mjcf/aoustin7/README.md").read_text()
    for name in ("aoustin7_arm_swing.csv", "aoustin7_arm_swing_physical.csv"):
        path = root / "results" / name
        header = path.read_text().splitlines()[0].split(",")
        assert tuple(header[: len(arm_swing.STUDY_COLUMNS)]) == arm_swing.STUDY_COLUMNS
        rows = arm_swing.load_study(path)
        assert len(rows) == 3 * 5 * 31
        for r in rows:
            if r["status"] == "ok":
                assert r["residual_eqs_4_7"] < 1e-9 and 1 <= r["starts_at_best"] <= r["starts"]
    rows = arm_swing.load_study(root / "results/aoustin7_arm_swing.csv")
    known = [
        r
        for r in rows
        if (r["params_set"], r["L"], r["T"], r["arm_amplitude_deg"]) == ("printed", 0.45, 0.5, 0)
    ]
    assert known[0]["W"] == pytest.approx(56.65, rel=1e-3)
    for s in ("winter", "printed", "decimal"):
        curve = [r for r in rows if r["params_set"] == s and r["L"] == 0.45 and r["T"] == 0.5]
        a_opt, _, where = arm_swing.optimal_amplitude(curve)
        assert where == "interior"
        assert f"{a_opt:.1f}°" in card, (s, a_opt)


def test_compiled_right_hand_side_matches_the_python_one(biped):
    """stance_kernel.accel makes StanceDynamics.accel's MuJoCo calls: equal to rounding."""
    from gaitsim.gaits import stance_kernel

    dyn = ballistic.StanceDynamics(biped, "left_tip")
    ctx = stance_kernel.Context(dyn.model, dyn.data, dyn.site, dyn.generalized_ctrl)
    qacc, lam = np.empty(biped.nv), np.empty(2)
    rng = np.random.default_rng(7)
    for _ in range(10):
        y = np.r_[rng.normal(scale=0.3, size=7), rng.normal(scale=2.0, size=7)]
        ref_qacc, ref_lam = (v.copy() for v in dyn.accel(y[:7], y[7:]))
        stance_kernel.accel(*ctx.args, y, qacc, lam)
        assert np.allclose(qacc, ref_qacc, rtol=1e-12, atol=1e-10)
        assert np.allclose(lam, ref_lam, rtol=1e-12, atol=1e-10)


def test_compiled_dop853_is_scipys_step_for_step(biped, step):
    """The BVP's integrator: scipy's DOP853 steps and dense output, equal to rounding."""
    import scipy.integrate

    from gaitsim.gaits import stance_kernel

    dyn = ballistic.StanceDynamics(biped, "left_tip")
    y0 = np.r_[step.qpos[0, 2:], step.qvel0[2:]]
    for rtol, t1 in ((1e-9, T / 8), (1e-12, T / 8), (1e-12, T)):
        ref = scipy.integrate.solve_ivp(
            lambda t, y: np.r_[y[7:], dyn.accel(y[:7], y[7:])[0][2:]],
            (0.0, t1),
            y0,
            method="DOP853",
            rtol=rtol,
            atol=1e-12,
            dense_output=True,
        )
        ctx = stance_kernel.Context(dyn.model, dyn.data, dyn.site, dyn.generalized_ctrl)
        samples = np.linspace(0.0, t1, 41)
        out = np.empty((samples.size, 14))
        end, nfev, ok = stance_kernel.dop853(*ctx.args, y0, 0.0, t1, rtol, 1e-12, samples, out)
        steps = ref.t.size - 1
        plain = stance_kernel.dop853(*ctx.args, y0, 0.0, t1, rtol, 1e-12, samples[:0], out[:0])
        assert ok and plain[1] == ref.nfev - 3 * steps  # scipy's steps (its dense stages: 3 each)
        assert np.array_equal(plain[0], end)  # the samples do not change the steps
        # over the whole step rounding grows ~1e6-fold (a 1e-15 change of y0 moves the end ~4e-9)
        tol = 1e-12 if t1 < T else 1e-7
        assert np.max(np.abs(end - ref.y[:, -1])) < tol
        assert np.max(np.abs(out - ref.sol(samples).T)) < tol
        assert np.array_equal(out[0], y0)


def test_compiled_phi_gives_the_same_bits(support):
    """The double support's local solves: `_phi_compiled` is `_phi` bit for bit (same W)."""
    rng = np.random.default_rng(3)
    c = np.r_[support.qvel_b, support.qvel_a][:12]
    phi, dphi = np.empty(c.size), np.empty(c.size)
    for k in range(2000):
        u = rng.normal(scale=10.0 ** rng.uniform(-8, 2), size=c.size)
        u[:: 3 + k % 4] = 0.0
        ref_phi, ref_dphi = impulsive._phi(u, c)
        impulsive._phi_compiled(u, c, phi, dphi)
        assert np.array_equal(phi, ref_phi) and np.array_equal(dphi, ref_dphi)
