"""Kaddar cyclic gaits: cubics, closures, impact, Appendix A split, passive arms, optima."""

from __future__ import annotations

import json
import subprocess
import sys

import mujoco
import numpy as np
import pytest

from gaitsim import dynamics
from gaitsim.gaits import cyclic, cyclic_eval, cyclic_grad
from gaitsim.gaits import kaddar_step as ks
from gaitsim.trajectory import GaitTrajectory


@pytest.fixture(scope="module")
def active_gait():
    return cyclic.optimize(cyclic.problem_for("active", speed=1.0))


@pytest.fixture(scope="module")
def bound_cli(tmp_path_factory):
    """``gaitsim generate cyclic --arms bound --speed 1.0`` in a fresh process: the CLI end to end
    with the real optimiser (its problem is ``cyclic.problem_for("bound", speed=1.0)``), run once;
    its report is the bound optimum the other tests compare with."""
    out = tmp_path_factory.mktemp("bound")
    # two starts of the multi-start keep the suite's time (the default is 8)
    argv = ["generate", "cyclic", "--arms", "bound", "--speed", "1.0", "--starts", "2"]
    argv += ["--report", str(out / "report.json"), "-o", str(out / "g.npz")]
    res = subprocess.run(
        [sys.executable, "-m", "gaitsim", *argv], capture_output=True, text=True, timeout=900
    )
    return res, out


def test_generate_cyclic_end_to_end_with_the_real_optimiser(bound_cli):
    res, out = bound_cli
    assert res.returncode == 0, res.stderr
    report = json.loads((out / "report.json").read_text())
    gait = GaitTrajectory.load(out / "g.npz")
    assert gait.provenance.costs["C_Gamma"] > 0
    assert gait.provenance.costs["C_Gamma"] == pytest.approx(report["C_Gamma"], rel=1e-12)
    assert report["solver"]["iterations"] > 0 and report["solver"]["method"] != "none"
    assert "feasible (nodes)         True" in res.stdout
    # the multi-start re-checks each feasible optimum on the fine grid and says how many hold
    ms = report["solver"]["multistart"]
    line = f"consistent (fine grid)   {ms['consistent']} of the {ms['feasible']} feasible"
    assert ms["consistent"] >= 1 and line in res.stdout
    assert report["fine_check_passed"]  # the consistent one was kept


def test_hermite_boundary_conditions():
    p0, v0, p1, v1 = (
        np.array([0.1, -2.0]),
        np.array([1.5, 0.0]),
        np.array([-0.3, 1.0]),
        np.array([0.2, -4.0]),
    )
    t = np.linspace(0, 0.7, 71)
    q, qd, qdd = ks.hermite(t, 0.7, p0, v0, p1, v1)
    np.testing.assert_allclose(q[0], p0, atol=1e-15)
    np.testing.assert_allclose(q[-1], p1, atol=1e-14)
    np.testing.assert_allclose(qd[0], v0, atol=1e-14)
    np.testing.assert_allclose(qd[-1], v1, atol=1e-13)
    # derivatives are those of the cubic (7): central differences agree
    h = 1e-6
    qp, qdp, _ = ks.hermite(t + h, 0.7, p0, v0, p1, v1)
    qm, qdm, _ = ks.hermite(t - h, 0.7, p0, v0, p1, v1)
    np.testing.assert_allclose((qp - qm) / (2 * h), qd, atol=1e-7)
    np.testing.assert_allclose((qdp - qdm) / (2 * h), qdd, atol=1e-6)
    np.testing.assert_allclose(np.diff(qdd, 2, axis=0), 0.0, atol=1e-10)  # qdd is linear


def _contact_state(biped, q, v, a, sites):
    data = mujoco.MjData(biped.model)
    data.qpos[:], data.qvel[:] = q, v
    mujoco.mj_forward(biped.model, data)
    pos = np.array([data.site(s).xpos[[0, 2]] for s in sites])
    vel = dynamics.contact_velocity(biped, data, sites)
    acc = dynamics.contact_jacobian(biped, data, sites) @ a
    acc += dynamics.contact_jacobian_dot_qvel(biped, data, sites)
    return pos, vel, acc


@pytest.mark.parametrize("arms", ["active", "bound", "passive"])
def test_closed_chains_phase_continuity_and_cyclicity(arms):
    problem = cyclic.problem_for(arms, speed=1.0)
    biped = problem.biped
    ds, ss, impact, info = cyclic_eval.motion(problem, cyclic.initial_guess(problem))
    d = info["d"]
    # double support: front heel and rear toe pinned (positions, velocities, accelerations)
    for q, v, a in zip(ds.qpos, ds.qvel, ds.qacc, strict=True):
        pos, vel, acc = _contact_state(biped, q, v, a, ("left_heel", "right_toe"))
        np.testing.assert_allclose(pos, [[-0.072, 0.0], [0.135 - d, 0.0]], atol=1e-12)
        assert np.abs(vel).max() < 1e-12 and np.abs(acc).max() < 1e-9
    # single support: foot 1 flat on the same heel point
    for q, v, a in zip(ss.qpos, ss.qvel, ss.qacc, strict=True):
        pos, vel, acc = _contact_state(biped, q, v, a, ("left_heel", "left_toe"))
        np.testing.assert_allclose(pos, [[-0.072, 0.0], [0.135, 0.0]], atol=1e-12)
        assert np.abs(vel).max() < 1e-12 and np.abs(acc).max() < 1e-9
    # phases join: same configuration at T_ds, post-impact velocity starts the single support
    np.testing.assert_allclose(ss.qpos[0], ds.qpos[-1], atol=1e-12)
    np.testing.assert_allclose(ss.qvel[0], impact.qvel_after, atol=1e-12)
    # impactless heel landing at T, d ahead of the previous heel, zero velocity
    pos, vel, _ = _contact_state(biped, ss.qpos[-1], ss.qvel[-1], ss.qacc[-1], ("right_heel",))
    np.testing.assert_allclose(pos[0], [d - 0.072, 0.0], atol=1e-12)
    assert np.abs(vel).max() < 1e-12
    # cyclicity: the relabelled end state is the start state, one step ahead
    q_next = biped.mirror(ss.qpos[-1])
    q_next[0] -= d
    if arms != "passive":  # passive arms: (10) is an equality constraint of the optimiser
        np.testing.assert_allclose(q_next, ds.qpos[0], atol=1e-12)
        np.testing.assert_allclose(biped.mirror(ss.qvel[-1]), ds.qvel[0], atol=1e-12)
    else:
        np.testing.assert_allclose(q_next[:9], ds.qpos[0, :9], atol=1e-12)


def test_toe_impact_model_residual_and_flat_foot():
    problem = cyclic.problem_for("active", speed=1.0)
    biped = problem.biped
    ds, ss, impact, _ = cyclic_eval.motion(problem, cyclic.initial_guess(problem))
    data = mujoco.MjData(biped.model)
    data.qpos[:] = ds.qpos[-1]
    mujoco.mj_forward(biped.model, data)
    m = dynamics.mass_matrix(biped, data)
    jac = dynamics.contact_jacobian(biped, data, ("left_heel", "left_toe"))
    lam = impact.impulses.ravel()  # (I_x, I_z) heel, toe
    # (3): D (x+ - x-) = J1^T I1 ; (4): J1 x+ = 0
    np.testing.assert_allclose(m @ (impact.qvel_after - ds.qvel[-1]), jac.T @ lam, atol=1e-10)
    assert np.abs(jac @ impact.qvel_after).max() < 1e-12
    # the rear foot leaves: its points move (the optimiser requires upward, (15))
    assert np.abs(dynamics.contact_jacobian(biped, data, ("right_toe",)) @ impact.qvel_after).max()


def test_appendix_a_split_minimises_torques_brute_force():
    problem = cyclic.problem_for("active", speed=1.0)
    biped = problem.biped
    ds, *_ = cyclic_eval.motion(problem, cyclic.initial_guess(problem))
    terms = cyclic_eval._terms(biped)
    mm, h, jac = terms.at(ds.qpos, ds.qvel, ("left_heel", "right_toe"))
    ctrl, forces, margins = cyclic_eval._ds_torques(problem, mm, h, jac, ds.qacc)
    b = biped.actuation_matrix
    checked = 0
    for i in range(len(ds.t)):
        # every r2x gives a solution of (1); scan it and keep the feasible minimum of Gamma^T Gamma
        f = mm[i] @ ds.qacc[i] + h[i]
        best = np.inf
        for r2x in np.linspace(forces[i, 2] - 200, forces[i, 2] + 200, 4001):
            g = np.hstack([b, jac[i].T[:, [0, 1, 3]]])
            sol = np.linalg.solve(g, f - jac[i].T[:, 2] * r2x)
            tau, (r1x, r1z, r2z) = sol[:8], sol[8:]
            mu = problem.mu
            if mu * r1z >= abs(r1x) and mu * r2z >= abs(r2x):
                best = min(best, tau @ tau)
        # the residual of (1) with the chosen split is zero
        lhs = b @ ctrl[i] + jac[i].T @ forces[i]
        np.testing.assert_allclose(lhs, f, atol=1e-8)
        if np.isfinite(best):
            checked += 1
            assert ctrl[i] @ ctrl[i] <= best * (1 + 1e-6) + 1e-9
            assert margins[i].min() >= -1e-9
    assert checked > 0


def test_optimum_active_below_bound_at_1ms(active_gait, bound_cli):
    res, out = bound_cli
    assert res.returncode == 0, res.stderr
    bound = json.loads((out / "report.json").read_text())
    assert active_gait.feasible and bound["feasible"]
    assert len(active_gait.x) == 27 and len(bound["variables"]) == 19
    assert active_gait.cost < bound["C_Gamma"]
    assert 0.2 < active_gait.variables["d"] < 1.0


def test_optimum_passes_fine_grid_recheck(active_gait):
    traj = active_gait.trajectory(refine=10)
    fine = traj.provenance.solver["fine_check"]
    failed = [k for k, v in fine["checks"].items() if not v["passed"]]
    assert fine["passed"], failed
    assert fine["refine"] == 10
    # the cost on the fine grid agrees with the nodes' Simpson rule
    assert abs(fine["cost_fine"] - active_gait.cost) < 0.01 * active_gait.cost
    # the trajectory carries torques, reactions, the impact event and the cyclic relabelling
    assert traj.cyclic.advance_x == pytest.approx(active_gait.variables["d"])
    assert [e.kind for e in traj.events] == ["impact", "takeoff"]
    assert traj.provenance.costs["C_Gamma"] == pytest.approx(active_gait.cost)


def test_passive_arms_zero_shoulder_torque_and_cyclic_conditions():
    import scipy.optimize

    problem = cyclic.problem_for("passive", speed=1.0, k=4.8)
    biped = problem.biped
    assert biped.nu == 6  # no shoulder actuators: Gamma has only the locomotor torques
    x = cyclic.initial_guess(problem)
    names = problem.layout.names
    arm = [names.index(n) for n in ("a6@0", "a7@0", "a6d@0", "a7d@0")]

    def residual(z):
        xx = x.copy()
        xx[arm] = z
        return cyclic_eval.evaluate(problem, xx).eq

    # the periodic passive arm motion (10) for this locomotor motion: 4 equations, 4 unknowns
    sol = scipy.optimize.root(residual, x[arm], tol=1e-12)
    assert sol.success
    x[arm] = sol.x
    ev = cyclic_eval.evaluate(problem, x)
    assert np.abs(ev.eq).max() < 1e-9
    np.testing.assert_allclose(ev.ds.qpos[0, 9:], ev.ss.qpos[-1, [10, 9]], atol=1e-9)
    # eq. (9): the shoulder rows of (1) hold with zero torque along both phases
    terms = cyclic_eval._terms(biped)
    for ph in (ev.ds, ev.ss):
        mm, h, _ = terms.at(ph.qpos, ph.qvel, ())
        arm_rows = np.einsum("nij,nj->ni", mm, ph.qacc)[:, 9:] + h[:, 9:]
        assert np.abs(arm_rows).max() < 1e-8
    # the arms swing: eq. (9) is integrated (RK4), not held still
    assert np.ptp(np.r_[ev.ds.qpos[:, 9], ev.ss.qpos[:, 9]]) > 0.01


def test_reference_contact_points_sit_on_the_floor_in_mujoco(active_gait):
    """Every held heel and toe is on the floor and still, in MuJoCo's own kinematics.

    The closed chains are exact wherever the optimiser lets the knee bend (knee_min): a closure
    clamp once active there left the rear toe 0.5 mm above the floor in double support, which no
    soft-contact replay can load.
    """
    traj = active_gait.trajectory(refine=10)
    biped = active_gait.problem.biped
    d = mujoco.MjData(biped.model)
    where: dict[str, np.ndarray] = {}
    for i, t in enumerate(traj.t):
        d.qpos[:] = traj.qpos[i]
        mujoco.mj_kinematics(biped.model, d)
        phase = traj.phase_at(t)
        for site in phase.contacts:
            p = d.site(site).xpos[[0, 2]]
            assert abs(p[1]) < 1e-9, (t, site, p)
            key = f"{phase.t0}:{site}"
            assert np.abs(p[0] - where.setdefault(key, p[0])) < 1e-9, (t, site)
    assert len(where) == 4


def test_replay_impact_map_is_the_optimisers(active_gait):
    """The replay's passive impact (`replay.reset.apply_impact`) is eqs (3)-(5) of the optimum."""
    from replay.reset import apply_impact

    traj = active_gait.trajectory(refine=10)
    biped = active_gait.problem.biped
    ev = next(e for e in traj.events if e.kind == "impact")
    i = int(np.flatnonzero(traj.t <= ev.t)[-1])
    data = dynamics.state(biped, traj.qpos[i], np.asarray(ev.data["qvel_minus"]))
    held = ("left_heel", "left_toe")
    rec = apply_impact(
        biped, data, step=0, reference_time=ev.t, held=held, landing="left_toe", hind="right_toe"
    )
    np.testing.assert_allclose(rec.qvel_after, ev.data["qvel_plus"], atol=1e-9)
    assert np.abs(dynamics.contact_jacobian(biped, data, held) @ rec.qvel_after).max() < 1e-10
    net = rec.ground_impulses["left_heel"] + rec.ground_impulses["left_toe"]
    ref = np.asarray(ev.data["impulse_left_heel"]) + np.asarray(ev.data["impulse_left_toe"])
    np.testing.assert_allclose(net, ref, rtol=1e-6, atol=1e-9)
    assert min(r[1] for r in rec.ground_impulses.values()) > 0  # unilateral
    rear = dynamics.contact_velocity(biped, data, ("right_heel", "right_toe"))
    # the rear foot leaves the floor (take-off, 17), to the optimiser's tolerance: the take-off
    # constraint is active at the optimum (-1.2e-9 m/s with single-threaded BLAS)
    assert rear[:, 1].min() >= -1e-8


@pytest.fixture(scope="module")
def active_06():
    """The active optimum at 0.6 m/s (optimised once for the module)."""
    return cyclic.optimize(cyclic.problem_for("active", speed=0.6))


@pytest.mark.parametrize("controller", ["auto"])
def test_replay_of_active_optimum_holds_every_check(controller, active_06):
    """The active optimum at 0.6 m/s in MuJoCo for N = 10 steps: every check holds under the
    default controller (``"auto"``: the soft-contact whole-body controller on flat feet); each
    toe impact is the rigid impact map at the actual touchdown.

    (Computed torque, which plans with MuJoCo's soft contacts in double support and on the flat
    foot but does not track the floating base, held it on the model's former, softer contact
    (solref 0.02 s, 1 ms) and slides the whole stance foot 2.3-3.3 mm in single support on the
    present one (0.01 s, 0.5 ms): see the kaddar9 card's contact study.)
    """
    from replay.sim import replay

    gait = active_06
    assert gait.cost == pytest.approx(251.94, rel=1e-3)  # the best of the committed multi-start
    traj = gait.trajectory(refine=10)
    res = replay(traj, steps=10, controller=controller)
    failed = [(c.name, c.step, c.detail) for c in res.checks if not c.passed]
    assert res.passed and not failed, failed
    assert res.steps_completed == 10 and not res.fell
    used = "wbc-soft" if controller == "auto" else controller
    assert res.report()["options"]["controller"] == used
    # one toe impact per step, within a few milliseconds of the reference's
    impacts = [r for r in res.resets if r.mode == "impact"]
    assert [r.step for r in impacts] == list(range(10))
    starts = {k: res.t[res.step == k][0] for k in range(10)}
    lags = [r.time - starts[r.step] - r.reference_time for r in impacts]
    assert max(abs(x) for x in lags) < 0.02
    # every simulation check was evaluated on both phases of every step
    names = {(c.name, c.step) for c in res.checks if c.source == "simulation"}
    for k in range(10):
        assert {("no_slip", k), ("zmp", k), ("clearance", k), ("takeoff", k)} <= names


def test_batch_replay_of_the_optimum_is_bit_identical(active_gait):
    """`replay.batch` takes the toe impacts and the soft-contact computed torque as
    `replay.replay` does: an unperturbed copy beside a perturbed one is bit-identical."""
    from replay.batch import replay_batch
    from replay.perturb import Perturbation
    from replay.sim import replay

    traj = active_gait.trajectory(refine=10)
    single = replay(traj, steps=2)
    run = replay_batch(traj, [Perturbation(qpos_noise=0.001), None], steps=2, record=[1])
    copy = run.copies[1]
    assert copy.t.size == single.t.size and not copy.fell and single.steps_completed == 2
    for name in ("t", "qpos", "qvel", "qpos_ref", "ctrl"):
        assert np.array_equal(getattr(copy, name), getattr(single, name)), name


@pytest.mark.parametrize("arms", ["active", "bound", "passive"])
def test_differentiated_twin_gives_the_evaluation_numbers(arms):
    """`cyclic_grad` (planar numpy dynamics) and `evaluate` (MuJoCo) agree on the cost and on
    every constraint, at the default start and at a perturbed point."""
    problem = cyclic.problem_for(arms, speed=1.0, k=2.0 if arms == "passive" else 0.0)
    x0 = cyclic.initial_guess(problem)
    rng = np.random.default_rng(7)
    for x in (x0, x0 + 0.02 * rng.standard_normal(x0.shape)):
        ev = cyclic_eval.evaluate(problem, x)
        cost, ineq, eq = cyclic_grad.values(problem, x)
        assert abs(cost - ev.cost) <= 1e-11 * abs(ev.cost)
        np.testing.assert_allclose(ineq, ev.ineq, rtol=0, atol=1e-10)
        np.testing.assert_allclose(eq, ev.eq, rtol=0, atol=1e-12)


@pytest.mark.parametrize("arms", ["active", "bound", "passive"])
def test_exact_gradients_match_central_differences(arms):
    """The exact Jacobians of the cost, the inequalities and the equalities (passive arms)
    agree with central differences of the MuJoCo evaluation to the differences' own error."""
    problem = cyclic.problem_for(arms, speed=1.0, k=2.0 if arms == "passive" else 0.0)
    rel = cyclic.check_gradient(problem, cyclic.initial_guess(problem))
    assert rel["cost"] < 1e-7 and rel["ineq"] < 1e-7
    if arms == "passive":
        assert 0 < rel["eq"] < 1e-7 or rel["eq"] == 0.0


def test_exact_gradients_at_the_optimum(active_gait):
    # at the optimum many constraints are active and the cost is strongly curved in d: central
    # differences need a smaller step there (measured: 7e-5, 7e-7, 2e-7 at steps 1e-5, 1e-6,
    # 1e-7, shrinking as their truncation error does, not a gradient error)
    rel = cyclic.check_gradient(active_gait.problem, active_gait.x, step=1e-7)
    assert rel["cost"] < 1e-5 and rel["ineq"] < 1e-5, rel
    assert active_gait.solver["gradients"].startswith("exact")
    assert active_gait.solver["jacobians"] < active_gait.solver["evaluations"]


def test_multistart_is_deterministic_for_a_seed():
    from gaitsim.gaits import cyclic_multistart as ms

    problem = cyclic.problem_for("active", speed=1.0)
    a, b = ms.start_points(problem, 8, seed=3), ms.start_points(problem, 8, seed=3)
    assert len(a) == 8 and all(np.array_equal(x, y) for x, y in zip(a, b, strict=True))
    c = ms.start_points(problem, 8, seed=4)
    assert all(np.array_equal(x, y) for x, y in zip(a[:6], c[:6], strict=True))  # the grid
    assert not np.array_equal(a[6], c[6])  # the hypercube
    # the starts cover step length, arm phase and double-support fraction, none twice
    vals = [problem.layout.unpack(x) for x in a]
    assert len({round(v["d"], 6) for v in vals}) >= 5
    assert len({round(v["Tds/T"], 6) for v in vals}) == 3
    assert {np.sign(v["a6@Tds"]) for v in vals} == {-1.0, 1.0}
    assert len({x.tobytes() for x in a}) == 8
    # bound arms: no arm phase, so the grid has 3 distinct starts and the hypercube fills in
    bound = ms.start_points(cyclic.problem_for("bound", speed=1.0), 8, seed=3)
    assert len({x.tobytes() for x in bound}) == 8
    # the same seed gives the same best and the same report (starts evaluated, not optimised:
    # SLSQP itself is deterministic)
    r1 = ms.optimize_multistart(problem, starts=4, seed=3, maxiter=0)
    r2 = ms.optimize_multistart(problem, starts=4, seed=3, maxiter=0)
    assert np.array_equal(r1.x, r2.x) and r1.cost == r2.cost
    strip = [
        {k: v for k, v in r.items() if k != "wall_time_s"} for r in r1.solver["multistart"]["runs"]
    ]
    assert strip == [
        {k: v for k, v in r.items() if k != "wall_time_s"} for r in r2.solver["multistart"]["runs"]
    ]
    assert r1.solver["multistart"]["best"] in {f"start-{j}" for j in range(4)}
    assert len(r1.solver["multistart"]["runs"]) == 4


def test_more_starts_keep_the_starts_of_fewer():
    """The starts are nested (more never drop one), and the default 8 are those of every
    committed optimum: the grid, then one Latin hypercube of the rest from ``default_rng(seed)``.
    """
    import scipy.stats

    from gaitsim.gaits import cyclic_multistart as ms

    for arms in ("active", "bound"):
        problem = cyclic.problem_for(arms, speed=2.0)
        many = ms.start_points(problem, 40, seed=0)
        assert len({x.tobytes() for x in many}) == 40
        for n in (1, 5, 7, 8, 9, 23):
            few = ms.start_points(problem, n, seed=0)
            assert all(np.array_equal(x, y) for x, y in zip(few, many[:n], strict=False))
            assert len(few) == n
        grid = 6 if arms == "active" else 3
        rng = np.random.default_rng(0)
        cube = scipy.stats.qmc.LatinHypercube(d=2, seed=rng).random(8 - grid)
        tds = [problem.layout.unpack(x)["Tds/T"] for x in many[grid:8]]
        assert np.array_equal(tds, ms.TDS[0] + cube[:, 1] * (ms.TDS[1] - ms.TDS[0]))
    # the later blocks are hypercubes of their own: each column stratified in the block
    pts = ms.hypercube_points(2 + 4 + 8, first=2, seed=5)[2:6]
    assert sorted(np.floor(pts[:, 0] * 4).astype(int).tolist()) == [0, 1, 2, 3]


def test_multistart_prefers_the_optimum_consistent_on_the_fine_grid(committed_x):
    """Bound arms at 2.2 m/s: the optimum committed before (C_Gamma 4954.1, feasible at the
    nodes, fails the fine grid) and the one committed now (5063.8, consistent). By the nodes
    alone (``refine=1``) the cheaper one wins; with the fine-grid re-check (the default) the
    consistent one, and the report says which runs are consistent."""
    from conftest import REPO

    from gaitsim.gaits import cyclic_multistart as ms
    from replay.reference_checks import check_reference

    old = json.loads((REPO / "tests/testdata/kaddar9_bound_2.2_fine_fail.json").read_text())
    problem = cyclic.problem_for("bound", speed=2.2)
    warm = [np.array(old["x"]), committed_x("bound", 2.2)]
    by_nodes = ms.optimize_multistart(problem, starts=1, warm=warm, maxiter=0, refine=1)
    assert by_nodes.solver["multistart"]["best"] == "warm-0"
    assert by_nodes.cost == pytest.approx(old["C_Gamma"], rel=1e-9)
    gait = ms.optimize_multistart(problem, starts=1, warm=warm, maxiter=0)
    report = gait.solver["multistart"]
    assert report["best"] == "warm-1" and report["consistent"] == 1 and report["refine"] == 10
    assert [r["fine_check_passed"] for r in report["runs"][:2]] == [False, True]
    assert gait.feasible and gait.cost > by_nodes.cost
    traj = gait.trajectory(refine=10)
    assert traj.provenance.solver["fine_check"]["passed"]
    # the replay's check of the reference agrees: consistent, and the old one is not
    assert all(r.passed for r in check_reference(traj, problem.biped, mu=problem.mu))
    old_traj = by_nodes.trajectory(refine=10)
    old_checks = check_reference(old_traj, problem.biped, mu=problem.mu)
    failed = {r.name for r in old_checks if not r.passed}
    assert "unilateral" in failed


@pytest.mark.slow
def test_multistart_reaches_the_best_known_optimum_at_1ms():
    """8 starts at V = 1 m/s, active arms, reach the best committed C_Gamma (601) within 0.5 %
    (slow: eight optimisations, minutes on the 2-core machine)."""
    from gaitsim.gaits import cyclic_multistart as ms

    gait = ms.optimize_multistart(cyclic.problem_for("active", speed=1.0), starts=8, seed=0)
    assert gait.feasible and gait.cost <= 601.0 * 1.005
    report = gait.solver["multistart"]
    assert report["feasible"] >= 1 and report["cost_best"] == pytest.approx(gait.cost)


@pytest.mark.slow
def test_notebook_02_quick_mode_shows_figures_and_leaves_no_files(tmp_path, monkeypatch):
    """Notebook 02 in quick mode emits inline images (no backend forced) and removes its
    scratch folder (slow: the notebook's sweeps and replays, about a minute)."""
    import os

    import nbformat
    from conftest import REPO
    from nbclient import NotebookClient

    nb = nbformat.read(REPO / "notebooks" / "02_arm_modes_kaddar.ipynb", as_version=4)
    scratch = tmp_path / "tmp"
    scratch.mkdir()
    monkeypatch.setenv("GAITSIM_QUICK", "1")
    monkeypatch.setenv("TMPDIR", str(scratch))
    monkeypatch.delenv("MPLBACKEND", raising=False)
    monkeypatch.setenv("MUJOCO_GL", os.environ.get("MUJOCO_GL", "egl"))
    before = sorted(p.name for p in (REPO / "results").rglob("*"))
    NotebookClient(
        nb, timeout=600, kernel_name="python3", resources={"metadata": {"path": str(REPO)}}
    ).execute()
    outputs = [o for c in nb.cells if c.cell_type == "code" for o in c.outputs]
    assert not [o for o in outputs if o.output_type == "error"]
    images = [o for o in outputs if "image/png" in o.get("data", {})]
    assert len(images) >= 5  # cost vs speed, sticks, torques, angles, k-scan
    assert not any(scratch.iterdir())
    assert sorted(p.name for p in (REPO / "results").rglob("*")) == before


def test_flat_foot_tangential_force_follows_the_normal_split(active_gait):
    """The flat foot's friction force is split between heel and toe in proportion to their
    normal forces, so each point's cone holds exactly when the foot's cone (13) holds."""
    traj = active_gait.trajectory(refine=2)
    ss = next(p for p in traj.phases if p.kind == "single_support")
    mask = (traj.t > ss.t0) & (traj.t <= ss.t1)
    heel, toe = (np.asarray(traj.contact_forces[s])[mask] for s in ("left_heel", "left_toe"))
    total = heel + toe
    assert np.all(heel[:, 1] >= -1e-6) and np.all(toe[:, 1] >= -1e-6)
    np.testing.assert_allclose(heel[:, 0] * total[:, 1], total[:, 0] * heel[:, 1], atol=1e-6)
    np.testing.assert_allclose(toe[:, 0] * total[:, 1], total[:, 0] * toe[:, 1], atol=1e-6)
    mu = active_gait.problem.mu
    for f in (heel, toe):
        loaded = f[:, 1] > 1e-3
        assert np.all(np.abs(f[loaded, 0]) <= mu * f[loaded, 1] + 1e-6)
