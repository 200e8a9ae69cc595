"""Physics measured in MuJoCo: pendulum periods, energy conservation of passive motion."""

import mujoco
import numpy as np
import pytest

from gaitsim import models, pendulum

G = 9.81


@pytest.mark.parametrize(
    ("name", "variant", "expected"),
    [
        ("kaddar9", {"arms": "active"}, 1.192),
        ("kaddar9", {"arms": "passive", "k": 4.8}, 0.855),
        ("kaddar9", {"arms": "active", "k": 4.8}, 0.855),
        ("aoustin7", {"params_set": "winter"}, 1.374),
        ("aoustin7", {"params_set": "printed"}, 1.934),
        ("aoustin7", {"params_set": "decimal"}, 1.253),
    ],
    ids=[
        "kaddar9",
        "kaddar9-passive-k4.8",
        "kaddar9-active-k4.8",
        "aoustin7-winter",
        "aoustin7-printed",
        "aoustin7-decimal",
    ],
)
def test_arm_small_oscillation_period_from_simulation(name, variant, expected):
    """The model cards' sanity values (T_o); the simulation must land within 0.5 %."""
    measured = pendulum.measure_arm_period(models.load_model(name, **variant))
    assert measured == pytest.approx(expected, rel=5e-3)


def test_arm_period_grows_with_amplitude_like_a_pendulum():
    """Finite amplitude lengthens the period by theta0^2/16 to leading order."""
    b = models.load_model("kaddar9")
    t_small = pendulum.measure_arm_period(b, amplitude=0.01)
    t_large = pendulum.measure_arm_period(b, amplitude=0.4)
    assert t_large / t_small - 1.0 == pytest.approx(0.4**2 / 16, rel=0.05)


def test_bound_arms_have_no_period():
    with pytest.raises(ValueError, match="no shoulder joint"):
        pendulum.measure_arm_period(models.load_model("kaddar9", arms="bound"))


def _independent_energy(m, d) -> float:
    """Kinetic 1/2 v^T M v + gravity m g z_com + joint springs, from first principles."""
    mass = np.zeros((m.nv, m.nv))
    mujoco.mj_fullM(m, mass, d.qM) if hasattr(d, "qM") else mujoco.mj_fullM(m, d, mass)
    kinetic = 0.5 * d.qvel @ mass @ d.qvel
    total = m.body_subtreemass[1]
    potential = total * G * d.subtree_com[1][2]
    springs = 0.5 * np.sum(m.jnt_stiffness * (d.qpos - m.qpos_spring) ** 2)
    return kinetic + potential + springs


@pytest.mark.parametrize(
    ("name", "variant"),
    [("aoustin7", {}), ("kaddar9", {"arms": "passive", "k": 4.8}), ("roussel4", {})],
    ids=["aoustin7", "kaddar9-passive-k4.8", "roussel4"],
)
def test_passive_flight_conserves_energy(name, variant):
    """Zero torque, no contact (the biped tumbles in the air): total energy is conserved."""
    b = models.load_model(name, **variant)
    m = b.model
    m.opt.integrator = mujoco.mjtIntegrator.mjINT_RK4
    m.opt.timestep = 2e-4
    d = mujoco.MjData(m)
    rng = np.random.default_rng(7)
    d.qpos[b.joint_index("rootz")] = 5.0  # far above the floor for the whole run
    d.qpos[2:] = rng.uniform(-0.5, 0.5, size=m.nq - 2)
    d.qvel[:] = rng.uniform(-2.0, 2.0, size=m.nv)
    mujoco.mj_forward(m, d)
    e0 = _independent_energy(m, d)
    worst = 0.0
    for _ in range(2500):  # 0.5 s
        mujoco.mj_step(m, d)
        mujoco.mj_forward(m, d)
        worst = max(worst, abs(_independent_energy(m, d) - e0))
    assert d.ncon == 0
    kinetic_scale = 0.5 * np.abs(d.qvel).max() ** 2 * b.total_mass
    assert worst < 1e-6 * max(e0, kinetic_scale)
