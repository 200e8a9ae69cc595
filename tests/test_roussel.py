"""Roussel, Canudas-de-Wit & Goswami (1998): three energy-optimal step methods on roussel4."""

import argparse

import numpy as np
import pytest
import scipy.integrate

from gaitsim import dynamics, models
from gaitsim.errors import GaitsimError, ModelError
from gaitsim.gaits import roussel
from gaitsim.gaits.roussel_model import E_JOINT, E_MOTOR, PinnedRoussel
from gaitsim.trajectory import GaitTrajectory


@pytest.fixture(scope="module")
def pinned():
    return PinnedRoussel(models.load_model("roussel4"), tip_x=0.3)


@pytest.fixture(scope="module")
def solved():
    """The three optima under the simplified dynamics (paper's settings, no replay)."""
    return {m: roussel.generate(m) for m in roussel.METHODS}


def _random_state(pinned, seed):
    rng = np.random.default_rng(seed)
    th0, _ = pinned.boundary_pose(step=0.6, knee_bend=0.25)
    return th0 + 0.2 * rng.standard_normal(4), rng.standard_normal(4), rng.standard_normal(4)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_full_dynamics_matches_contact_inverse_dynamics(pinned, seed):
    th, om, al = _random_state(pinned, seed)
    biped = pinned.biped
    qpos, qvel, qacc = pinned.mujoco_state(th, om, al)
    data = dynamics.state(biped, qpos, qvel)
    assert np.allclose(dynamics.contact_velocity(biped, data, ("left_tip",)), 0, atol=1e-12)
    assert np.allclose(data.site("left_tip").xpos[[0, 2]], [0.3, 0.0], atol=1e-12)
    assert np.allclose(data.site("right_tip").xpos[[0, 2]], pinned.swing_foot(th), atol=1e-12)
    inv = dynamics.inverse_dynamics(biped, data, qacc, ("left_tip",))
    u = pinned.inverse(th, om, al, model="full")[0]
    assert inv.status == "determined"
    assert np.allclose(pinned.motor_torques(u), inv.ctrl, atol=1e-9)
    assert np.allclose(pinned.paper_torques(inv.ctrl), u, atol=1e-9)
    fd = dynamics.forward_dynamics(biped, data, inv.ctrl, ("left_tip",))
    assert np.allclose(fd.qacc, qacc, atol=1e-9)
    assert np.allclose(pinned.forward(th, om, u, model="full"), al, atol=1e-9)


def test_torque_map_preserves_generalised_forces(pinned):
    tau = np.random.default_rng(3).standard_normal((5, 4))
    u = pinned.paper_torques(tau)
    assert np.allclose(u @ E_JOINT, tau @ E_MOTOR)  # E^T u = E_m^T tau (virtual work)


def test_simplified_gravity_is_the_models_gravity(pinned):
    th, _, _ = _random_state(pinned, 4)
    g_full = pinned.inverse(th, np.zeros(4), np.zeros(4), model="full")[0]
    assert np.allclose(pinned.gravity_torque(th), g_full, atol=1e-9)
    h_full = pinned.mass_matrix_full(np.zeros(4))
    assert np.allclose(pinned.h_diag, np.diag(h_full))
    assert np.all(pinned.h_diag > 0)


def test_boundary_pose_is_symmetric_with_both_tips_on_the_ground(pinned):
    th0, tht = pinned.boundary_pose(step=0.6, knee_bend=0.25)
    for th in (th0, tht):
        assert pinned.swing_foot(th)[1] == pytest.approx(0.0, abs=1e-12)
        assert abs(pinned.swing_foot(th)[0] - 0.3) == pytest.approx(0.6)
        assert th[1] == pytest.approx(0.25) and th[3] == pytest.approx(0.25)
    a0, at = pinned.abs_from_theta(th0), pinned.abs_from_theta(tht)
    assert np.allclose(at, [a0[3], a0[2], a0[1], a0[0]])


def test_pctc_satisfies_boundary_conditions(solved):
    traj, rep = solved["pctc"]
    nodes = rep["node_theta"]
    assert np.max(np.abs(nodes[0] - rep["theta0"])) < 1e-8
    assert np.max(np.abs(nodes[-1] - rep["thetaT"])) < 1e-8
    assert rep["n_params"] == 40 and rep["n_free"] == 44
    pinned = PinnedRoussel(models.load_model("roussel4"), tip_x=0.3)
    q0, _, _ = pinned.mujoco_state(np.array(rep["theta0"]), np.zeros(4), np.zeros(4))
    qt, _, _ = pinned.mujoco_state(np.array(rep["thetaT"]), np.zeros(4), np.zeros(4))
    assert np.allclose(traj.qpos[0], q0, atol=1e-8) and np.allclose(traj.qpos[-1], qt, atol=1e-8)


@pytest.mark.parametrize("method", ["polynomial", "fourier"])
def test_shape_methods_hit_boundary_angles_by_construction(method, solved):
    s = roussel._setup(None, "simplified")
    rng = np.random.default_rng(5)
    t = np.array([0.0, s.problem.period])
    for _ in range(3):
        if method == "polynomial":
            free = 0.05 * rng.standard_normal(16)
            th = roussel._poly_motion(s, free, 5, t)[0]
        else:
            free = 0.2 * rng.standard_normal(32)
            th = roussel._fourier_motion(s, free, 4, t)[0]
        assert np.allclose(th[0], s.theta0, atol=1e-12)
        assert np.allclose(th[1], s.theta_t, atol=1e-12)
    _, rep = solved[method]
    assert rep["margins"]["boundary_residual"] < 1e-12
    assert rep["n_params"] == {"polynomial": 20, "fourier": 40}[method]


@pytest.mark.parametrize("method", roussel.METHODS)
def test_cost_agrees_with_independent_quadrature(method, solved):
    _, rep = solved[method]
    if method == "pctc":  # zero-order hold of the interval torques on a fine grid
        u_k = rep["controls"]
        t = np.linspace(0.0, 1.0, 100_001)
        u = u_k[np.minimum((t * u_k.shape[0]).astype(int), u_k.shape[0] - 1)]
        j = scipy.integrate.trapezoid(np.sum(u**2, axis=1), t)
        assert j == pytest.approx(rep["J"], rel=1e-3, abs=1e-9)
    else:  # the resampled torques of the returned motion
        j = scipy.integrate.simpson(np.sum(rep["u"] ** 2, axis=1), x=rep["t"])
        assert j == pytest.approx(rep["J"], rel=1e-3)


def test_pctc_is_near_ballistic_under_simplified_dynamics(solved):
    j = {m: solved[m][1]["J"] for m in roussel.METHODS}
    assert j["pctc"] < 1e-2 * min(j["polynomial"], j["fourier"]), j


def test_trajectories_are_valid_single_support_steps(solved):
    for method, (traj, rep) in solved.items():
        assert isinstance(traj, GaitTrajectory)
        assert traj.phases[0].contacts == ("left_tip",)
        assert traj.provenance.generator == f"roussel_{method}"
        assert np.all(np.isfinite(traj.ctrl))
        assert rep["J_along_full"] > 0


def test_replay_verdict_reports_the_physics(solved):
    traj, _ = solved["fourier"]
    from gaitsim.app.pipelines import roussel_verdict

    v = roussel_verdict(traj)
    assert set(v) == {"passed", "failed", "failure", "tracking_max_rad", "J_replay", "controllers"}
    assert set(v["controllers"]) == {"replay", "replay_ff", "replay_wbc", "replay_wbcs"}
    assert v["controllers"]["replay"]["replay_passed"] == v["passed"]
    assert isinstance(v["passed"], bool) and np.isfinite(v["J_replay"])


def test_full_dynamics_generator_runs():
    _, rep = roussel.generate("fourier", dynamics="full", maxiter=2)
    assert rep["dynamics"] == "full" and rep["J"] == pytest.approx(rep["J_along_full"], rel=1e-2)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"method": "spline"}, r"method must be one of .*got 'spline'"),
        ({"method": "pctc", "dynamics": "exact"}, r"dynamics must be one of .*got 'exact'"),
        ({"method": "pctc", "integrator": "rk2"}, r"integrator must be one of .*got 'rk2'"),
        ({"method": "pctc", "intervals": 0}, r"intervals must be an integer >= 1, got 0"),
        ({"method": "fourier", "harmonics": 0}, r"harmonics must be an integer >= 1, got 0"),
    ],
)
def test_bad_input_names_the_field(kwargs, match):
    with pytest.raises(ModelError, match=match):
        roussel.generate(kwargs.pop("method"), **kwargs)


def test_bad_problem_names_the_field():
    with pytest.raises(ModelError, match=r"Problem.step must be a finite value > 0, got -1"):
        roussel.Problem(step=-1)
    # beyond two legs: refused by the documented limit (gaitsim.limits) before any solve
    with pytest.raises(
        GaitsimError, match=r"Problem.step must be a finite value in \(0, 1.7186\] m"
    ):
        roussel.Problem(step=3.0)


def test_cli_generate_and_table(tmp_path, capsys):
    from gaitsim.app import cli_roussel

    parser = argparse.ArgumentParser()
    cli_roussel.add_commands(parser.add_subparsers())
    out = tmp_path / "f.npz"
    args = parser.parse_args(["generate-roussel", "fourier", "--maxiter", "3", "-o", str(out)])
    assert args.func(args) == 0
    assert GaitTrajectory.load(out).provenance.generator == "roussel_fourier"
    rows = [
        {
            **dict.fromkeys(roussel.COLUMNS, 0.0),
            "method": m,
            "dynamics": "simplified",
            "n_params": 1,
            "n_params_paper": 1,
            "n_free": 1,
            "replay_passed": True,
            "replay_failed": "",
        }
        for m in roussel.METHODS
    ]
    text = roussel.format_table(rows)
    assert text.count("survives") == 3
    roussel.write_csv(rows, str(tmp_path / "t.csv"))
    assert (tmp_path / "t.csv").read_text().splitlines()[0] == ",".join(roussel.COLUMNS)
    with pytest.raises(ModelError, match=r"--model must be 'roussel4'.*got 'aoustin7'"):
        a = parser.parse_args(["compare-methods", "--model", "aoustin7"])
        a.func(a)


@pytest.mark.parametrize("controller", ["wbc", "wbc-soft"])
def test_whole_body_controllers_replay_a_root_without_trunk_pitch(solved, controller):
    """roussel4's root has no pitch joint (its hips carry no trunk): the whole-body controllers
    track hip x, z and the joints, and the step completes with the computed torque's verdict."""
    import replay

    traj, _ = solved["fourier"]
    ct = replay.replay(traj, steps=1, clock="time")
    res = replay.replay(traj, steps=1, clock="time", controller=controller)
    assert res.steps_completed == ct.steps_completed == 1
    assert res.verdict().cause.kind == ct.verdict().cause.kind == "reference"
    assert res.report()["tracking"]["max_rad"] < 0.1  # wbc 0.062 rad, wbc-soft less
