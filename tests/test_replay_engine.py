"""The one replay engine: resets solved after the run, batch copies checked as the single run,
the compiled controller against a dense solve, control decimation."""

import mujoco
import numpy as np
import pytest

import replay
from gaitsim import dynamics, models
from gaitsim.errors import TrajectoryError
from replay.batch import replay_batch
from replay.controller import BatchComputedTorque, Kinematics
from replay.perturb import Perturbation
from replay.reset import apply_reset
from replay.steps import StepInfo


def test_reset_impulses_solved_after_the_run_equal_an_in_loop_solve(ballistic_gait):
    traj = ballistic_gait.trajectory
    res = replay.replay(traj, steps=2)
    biped = models.load_model(traj.model, **traj.variant)
    mu = dynamics.floor_friction(biped)
    assert [r.mode for r in res.resets] == ["ideal", "ideal"]
    for r in res.resets:
        # the state at the touchdown, before the reset: the configuration and measured velocity
        d = mujoco.MjData(biped.model)
        d.qpos[:], d.qvel[:] = r.qpos_after, r.qvel_before
        mujoco.mj_forward(biped.model, d)
        ev = StepInfo.make(traj, r.step, biped, "auto").event  # the step's relabelled event
        loop = apply_reset(
            biped,
            d,
            step=r.step,
            reference_time=r.reference_time,
            event_data=dict(ev.data),
            hind=r.hind,
            landing=r.landing,
            mode="ideal",
            pulse_width=0.002,
            mu=mu,
        )
        assert np.array_equal(loop.qvel_after, r.qvel_after)  # the target, written in the loop
        assert np.array_equal(loop.I_minus, r.I_minus) and np.array_equal(loop.I_plus, r.I_plus)
        assert loop.W == r.W and np.isfinite(r.W) and r.W > 0
        assert loop.feasible == r.feasible is True
        for name, v in loop.ground_impulses.items():
            assert np.array_equal(v, r.ground_impulses[name]), name
    report = res.report()
    assert [x["W"] for x in report["resets"]] == [r.W for r in res.resets]


def _check_rows(checks):
    return [c.to_json() for c in checks]


def test_a_batch_copy_gets_every_check_of_the_single_replay(ballistic_gait):
    traj = ballistic_gait.trajectory
    noisy = Perturbation(qpos_noise=0.01, qvel_noise=0.05, seed=3)
    run = replay_batch(traj, [noisy, None], steps=2, record=[0, 1])
    for p, copy in zip([noisy, None], run.copies, strict=True):
        single = replay.replay(traj, steps=2, perturbation=p)
        full = copy.replay_result()
        assert _check_rows(full.checks) == _check_rows(single.checks)
        names = {c.name for c in full.checks if c.source == "simulation"}
        assert {"friction_cone", "no_slip", "clearance", "tracking", "takeoff"} <= names
        for side in ("left", "right"):
            assert np.array_equal(full.contact_forces[side], single.contact_forces[side])
            assert np.array_equal(full.zmp[side], single.zmp[side], equal_nan=True)
        for site in single.point_forces:
            assert np.array_equal(full.point_forces[site], single.point_forces[site])
        assert full.report()["failed"] == single.report()["failed"]
    unrecorded = replay_batch(traj, [None], steps=1).copies[0]
    with pytest.raises(TrajectoryError, match="needs a recorded copy"):
        unrecorded.replay_result()


def test_compiled_controller_equals_a_dense_kkt_solve(ballistic_gait):
    """The kernel's torques against the dense (qacc, tau, lambda) solve, to 1e-9 N*m."""
    traj = ballistic_gait.trajectory
    biped = models.load_model(traj.model, **traj.variant)
    fast = BatchComputedTorque(biped)
    rng = np.random.default_rng(7)
    nv, nu, dofs = biped.nv, biped.nu, biped.actuated_dofs
    for i in (20, 120, 240, 400):
        q = traj.qpos[i] + rng.normal(0, 0.01, nv)
        v = traj.qvel[i] + rng.normal(0, 0.05, nv)
        d = dynamics.state(biped, q, v)
        kin = Kinematics.from_data(d)
        ref = (traj.qpos[i], traj.qvel[i], traj.qacc[i])
        ctrl = fast(kin, *(x[None] for x in ref), ("left_tip",))[0]
        m, h = dynamics.mass_matrix(biped, d), dynamics.bias_force(biped, d)
        jac = dynamics.contact_jacobian(biped, d, ("left_tip",))
        jdq = dynamics.contact_jacobian_dot_qvel(biped, d, ("left_tip",))
        a_star = ref[2][dofs] + 40.0 * (ref[1][dofs] - v[dofs]) + 400.0 * (ref[0][dofs] - q[dofs])
        kkt = np.zeros((nv + 2 + nu, nv + nu + 2))
        kkt[:nv, :nv], kkt[:nv, nv : nv + nu], kkt[:nv, nv + nu :] = (
            m,
            -biped.actuation_matrix,
            -jac.T,
        )
        kkt[nv : nv + 2, :nv] = jac
        kkt[nv + 2 :, dofs] = np.eye(nu)
        sol = np.linalg.solve(kkt, np.r_[-h, -jdq, a_star])
        np.testing.assert_allclose(ctrl, sol[nv : nv + nu], rtol=0, atol=1e-9)
        assert np.max(np.abs(ctrl)) > 1.0
        # a stack of copies gives each copy the same bits as alone
        stack = Kinematics(**{f: np.repeat(getattr(kin, f), 3, axis=0) for f in vars(kin)})
        many = fast(stack, *(np.repeat(x[None], 3, axis=0) for x in ref), ("left_tip",))
        assert all(np.array_equal(row, ctrl) for row in many)


@pytest.mark.parametrize("clock", ["auto", "time"])
def test_the_in_place_pass_is_the_kernel_then_np_clip_bit_for_bit(ballistic_gait, clock):
    """`BatchComputedTorque.pass_torques` reads the copies in place and gives each the bits of
    the reference lookup, the kernel and ``np.clip`` on the gathered copies (the path it
    replaces), clipped copies, a singular one (NaN) and every other copy included."""
    traj = ballistic_gait.trajectory
    biped = models.load_model(traj.model, **traj.variant)
    fast = BatchComputedTorque(biped)
    st = StepInfo.make(traj, 0, biped, clock)
    assert (st.row is not None) == (clock == "auto")
    rng = np.random.default_rng(11)
    n = 7
    rows = [dynamics.state(biped, traj.qpos[i] + rng.normal(0, 0.02, biped.nv), traj.qvel[i])
            for i in rng.integers(10, 400, n)]  # fmt: skip
    kin = [Kinematics.from_data(d) for d in rows]
    fields = {f: np.concatenate([getattr(k, f) for k in kin]) for f in vars(kin[0])}
    fields["M"][5] = 0.0  # a singular system: NaN torques, counted as clipped as np.clip's
    lo = np.full((n, biped.nu), -30.0)
    hi = np.full((n, biped.nu), 30.0)
    lo[1], hi[1] = -1e4, 1e4  # copy 1's bounds are every copy's own (n_all rows)
    ids = np.array([1, 2, 4, 5, 6])
    tau = np.linspace(0.01, 0.9 * st.duration, ids.size)
    x, ctrl, clipped = fast.pass_torques(
        fields, ids, tau, st.kernel_reference(), "left_tip", lo, hi
    )
    gathered = Kinematics.from_arrays(fields, ids)
    qr, vr, ar, _ = st.lookup(gathered.qpos, tau)
    raw = fast(gathered, qr, vr, ar, ("left_tip",), phase_row=st.row)
    want = np.clip(raw, lo[ids], hi[ids])
    assert np.array_equal(x[:, : biped.nq], qr)
    assert np.array_equal(ctrl, want, equal_nan=True)
    assert np.array_equal(clipped, np.any(want != raw, axis=1))
    assert np.isnan(ctrl[3]).all() and clipped[3]  # copy 5
    assert not clipped[0] and clipped.sum() > 1
    assert np.isfinite(ctrl[[0, 1, 2, 4]]).all()


def test_control_every_one_is_the_plain_replay_and_n_holds_the_torques(ballistic_gait):
    traj = ballistic_gait.trajectory
    plain = replay.replay(traj, steps=1)
    one = replay.replay(traj, steps=1, control_every=1)
    for name in ("t", "qpos", "qvel", "qpos_ref", "ctrl"):
        assert np.array_equal(getattr(plain, name), getattr(one, name)), name
    two = replay.replay(traj, steps=1, control_every=2)
    n = two.t.size - two.t.size % 2
    assert np.array_equal(two.ctrl[0:n:2], two.ctrl[1:n:2])  # each torque held for two steps
    assert two.report()["options"]["control_every"] == 2
    assert two.steps_completed == 1
    with pytest.raises(TrajectoryError, match="control_every must be an integer >= 1, got 0"):
        replay.replay(traj, steps=1, control_every=0)


_RUNS = {
    "nominal": {},
    "noisy": {"perturbation": Perturbation(qpos_noise=0.01, qvel_noise=0.05, seed=3)},
    "pushed": {"perturbation": Perturbation(push_impulse=8.0, push_step=1, push_phase=0.4)},
    "late": {"perturbation": Perturbation(push_impulse=-30.0, push_step=0, push_phase=0.3)},
    "diverges": {"perturbation": Perturbation(push_impulse=-60.0, push_step=0, push_phase=0.3)},
    "clipped": {"perturbation": Perturbation(torque_limit=20.0)},
    "decimated": {"control_every": 3},
    "time clock": {"clock": "time"},
}


@pytest.mark.parametrize("name", list(_RUNS))
def test_compiled_passes_are_the_python_passes_bit_for_bit(ballistic_gait, monkeypatch, name):
    """The single replay's quiet passes in the compiled loop (`replay.quiet`) give the run that
    the engine's Python passes give: every recorded array, event and check."""
    from replay import engine

    traj = ballistic_gait.trajectory
    runs = []
    for compiled in (True, False):
        monkeypatch.setattr(engine, "COMPILED_PASSES", compiled)
        runs.append(replay.replay(traj, steps=3, **_RUNS[name]))
    fast, slow = runs
    for field in ("t", "qpos", "qvel", "qpos_ref", "ctrl", "step", "com", "zmp"):
        a, b = getattr(fast, field), getattr(slow, field)
        if isinstance(a, dict):
            assert a.keys() == b.keys(), field
            assert all(np.array_equal(a[k], b[k], equal_nan=True) for k in a), field
        else:
            assert np.array_equal(a, b), field
    assert fast.t.size > 100
    assert (fast.steps_completed, fast.fell, fast.failure, fast.clipped_steps) == (
        slow.steps_completed, slow.fell, slow.failure, slow.clipped_steps,
    )  # fmt: skip
    assert _check_rows(fast.checks) == _check_rows(slow.checks)
    assert [r.qvel_after.tolist() for r in fast.resets] == [
        r.qvel_after.tolist() for r in slow.resets
    ]
    if name == "late":
        assert fast.fell and fast.failure.startswith("missed touchdown")
    if name == "diverges":
        assert fast.fell and fast.failure.startswith("controller torques diverged")
    if name == "clipped":
        assert fast.clipped_steps > 0


def test_the_reference_optimum_is_the_warm_start_of_the_reset_solve(ballistic_gait):
    """At the reference's own touchdown its optimum is a member of the family (to rounding),
    and the replay's after-run solves, warm-started from it, reach the W of the cold solve."""
    from gaitsim import impulsive

    traj = ballistic_gait.trajectory
    biped = models.load_model(traj.model, **traj.variant)
    mu = dynamics.floor_friction(biped)
    (ev,) = [e for e in traj.events if e.kind == "impulsive_reset"]
    data = ev.data
    hind, landing = [c for c in ev.contacts if c != ev.contacts[0]][0], ev.contacts[0]
    q_ev = traj.qpos[np.searchsorted(traj.t, ev.t)]
    fam = impulsive.double_support_family(
        biped, q_ev, data["qvel_b"], data["qvel_a"], hind=hind, landing=landing, mu=mu
    )
    z = fam.z(impulsive.warm_point(fam, data))
    blk = fam.system.blocks
    for block, key in (("I_minus", "I_minus"), ("I_plus", "I_plus"), ("R2", "ground_R2")):
        np.testing.assert_allclose(z[blk[block]], data[key], rtol=0, atol=1e-8)
    res = replay.replay(traj, steps=2)
    for r in res.resets:
        kw = {"hind": r.hind, "landing": r.landing, "mu": mu, "starts": 2, "polish": 1}
        args = (biped, r.qpos_after, r.qvel_before, r.qvel_target)
        warm = impulsive.solve_double_support(*args, **kw, warm=r.reference)
        cold = impulsive.solve_double_support(*args, **kw)
        assert warm.report["warm"] and not cold.report["warm"]
        assert warm.W == r.W and warm.W <= cold.W * (1 + 1e-9)


def test_the_logged_inputs_replayed_open_loop_give_every_sample_bit_for_bit(ballistic_gait):
    """`replay_batch(log_inputs=True)` logs all the copies were given: raw ``mujoco.batch``
    stepping of those torques and state writes from the same initial states passes through
    every recorded sample exactly (the work `gaitsim bench` times as the raw baseline)."""
    import mujoco.batch

    from replay import sim

    traj = ballistic_gait.trajectory
    perts = [Perturbation(qpos_noise=0.005, qvel_noise=0.02, seed=i) for i in range(3)]
    perts.append(Perturbation(push_impulse=-30.0, push_step=0, push_phase=0.3))  # it fails
    out = replay_batch(traj, perts, steps=2, record=range(4), nthread=2, log_inputs=True)
    biped, _ = sim.load_bipeds(traj, None, None)
    m = biped.model
    spec = mujoco.mjtState.mjSTATE_INTEGRATION
    raw = mujoco.batch.Batch(m, nsim=4, nthread=2, persistent=True)
    d = mujoco.MjData(m)
    for i, p in enumerate(perts):
        sim.initial_state(traj, biped, d, p)
        mujoco.mj_getState(m, d, raw.state[i], spec)
    ctrl, qpos = raw.bind("ctrl"), raw.bind("qpos")
    seen: list[list] = [[] for _ in perts]
    (log,) = out.inputs
    kinds = {kind for kind, _, _ in log}
    for kind, ids, value in log:
        if kind == "ctrl":
            for i in ids:
                seen[i].append(qpos[i].copy())
            ctrl[ids] = value
            raw.step(ids)
        else:
            raw.state[ids] = value
    assert kinds == {"ctrl", "state"}
    for rows, copy in zip(seen, out.copies, strict=True):
        assert np.array_equal(np.array(rows), copy.qpos)
    assert not out.copies[3].survived and out.copies[0].survived


_WBC_RUNS = {  # (steps, options): a second step where the re-anchored reference matters
    "nominal": (2, {}),
    "pushed": (1, {"perturbation": Perturbation(push_impulse=4.0, push_step=0, push_phase=0.5)}),
    "decimated": (1, {"control_every": 2}),
    "fixed reference": (2, {"reanchor": False}),
}


@pytest.mark.parametrize(
    ("controller", "name"),
    [("wbc-soft", name) for name in _WBC_RUNS] + [("wbc", "nominal"), ("wbc", "pushed")],
)
def test_compiled_whole_body_passes_are_the_python_passes_bit_for_bit(
    committed_optimum, monkeypatch, name, controller
):
    """Under either whole-body controller on a footed gait (double support, passive toe impact,
    single support, touchdown) the compiled quiet passes give the run of the Python passes."""
    from replay import engine

    traj = committed_optimum("active", 0.6)
    runs = []
    for compiled in (True, False):
        monkeypatch.setattr(engine, "COMPILED_PASSES", compiled)
        steps, options = _WBC_RUNS[name]
        runs.append(replay.replay(traj, steps=steps, controller=controller, **options))
    fast, slow = runs
    for field in ("t", "qpos", "qvel", "qpos_ref", "ctrl", "step", "com"):
        assert np.array_equal(getattr(fast, field), getattr(slow, field)), field
    assert fast.t.size > 1000 and fast.steps_completed == slow.steps_completed
    assert (fast.fell, fast.failure) == (slow.fell, slow.failure)
    assert _check_rows(fast.checks) == _check_rows(slow.checks)
    assert [r.mode for r in fast.resets] == [r.mode for r in slow.resets]
    after = [[r.qvel_after.tolist() for r in run.resets] for run in runs]
    assert after[0] == after[1] and len(after[0]) >= 1  # a toe impact in every step
