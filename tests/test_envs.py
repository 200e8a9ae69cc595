"""dm_control environments: dm_env conformance, reward, reference, fall, ground reaction."""

from __future__ import annotations

import gait_examples
import mujoco
import numpy as np
import pytest
from absl.testing import absltest
from conftest import VARIANTS, variant_id
from dm_control.rl.control import PhysicsError
from dm_env import test_utils

from gaitsim import envs, models
from gaitsim.errors import ModelError
from gaitsim.trajectory import GaitTrajectory

_GAITS = {
    "aoustin7": gait_examples.aoustin7_gait,
    "kaddar9": gait_examples.kaddar9_gait,
    "roussel4": lambda: gait_examples.minimal_gait("roussel4"),
}


class _Conformance(test_utils.EnvironmentTestMixin):
    model = ""
    variant: dict = {}

    def make_object_under_test(self):
        # 0.1 s episodes so the 20-action sequence crosses LAST -> FIRST
        return envs.load(self.model, gait=_GAITS[self.model](), time_limit=0.1)

    def make_action_sequence(self):
        # uniform random torques over the whole action spec
        spec = self.environment.action_spec()
        rng = np.random.default_rng(0)
        for _ in range(20):
            yield rng.uniform(spec.minimum, spec.maximum)


class Aoustin7ConformanceTest(_Conformance, absltest.TestCase):
    model = "aoustin7"


class Kaddar9ConformanceTest(_Conformance, absltest.TestCase):
    model = "kaddar9"


class Roussel4ConformanceTest(_Conformance, absltest.TestCase):
    model = "roussel4"


class _VariantConformance(_Conformance):
    """Every registered model variant, standing reference, uniform random in-spec torques."""

    def make_object_under_test(self):
        return envs.load(self.model, variant=self.variant, time_limit=0.1)


for _case in VARIANTS:
    _cls = type(
        "Conformance_" + variant_id(_case).replace("-", "_").replace("=", "_").replace(".", "_"),
        (_VariantConformance, absltest.TestCase),
        {"model": _case[0], "variant": dict(_case[1])},
    )
    globals()[_cls.__name__] = _cls
del _case, _cls


@pytest.mark.parametrize("case", VARIANTS, ids=[variant_id(c) for c in VARIANTS])
def test_random_in_spec_torques_never_break_the_physics(case):
    """Uniform random actions over the spec, 3 s episodes (most end in a fall) x 4 seeds.

    ±300 N*m on kaddar9's 0.68 kg ankle raised PhysicsError (mjWARN_BADQACC) within 0.2 s.
    """
    name, variant = case
    env = envs.load(name, variant=variant, time_limit=3.0)
    spec = env.action_spec()
    for seed in range(4):
        rng = np.random.default_rng(seed)
        step = env.reset()
        while not step.last():
            try:
                step = env.step(rng.uniform(spec.minimum, spec.maximum))
            except PhysicsError as e:  # pragma: no cover - the failure this test guards
                pytest.fail(f"{variant_id(case)} seed {seed} t = {env.physics.time():.3f}: {e}")
        assert np.isfinite(env.physics.data.qvel).all()


def test_torque_bounds_are_physical_per_joint():
    biped = models.load_model("kaddar9", arms="active")
    lo, hi = envs.torque_bounds(biped.model)
    names = [biped.model.actuator(a).name for a in range(biped.model.nu)]
    weight = biped.model.body_subtreemass[1] * 9.81
    for name, low, high in zip(names, lo, hi, strict=True):
        assert low == -high
        if name.endswith("ankle"):
            assert high == pytest.approx(weight * 0.135, rel=1e-9)  # toe 0.135 m ahead
            assert high == pytest.approx(59.66, abs=0.01)
        else:
            assert high == envs.DEFAULT_TORQUE_BOUND
    env = envs.load("kaddar9", variant={"arms": "active"})
    np.testing.assert_array_equal(env.action_spec().maximum, hi)
    # point feet carry no ankle: every aoustin7 joint gets the default bound
    lo7, hi7 = envs.torque_bounds(models.load_model("aoustin7").model, torque_bound=80.0)
    np.testing.assert_array_equal(hi7, 80.0)


def test_observations_do_not_depend_on_the_position_along_the_floor():
    env = envs.load("kaddar9")
    env.reset()
    physics = env.physics
    before = env.task.get_observation(physics)
    physics.named.data.qpos["rootx"] += 3.0
    physics.forward()
    after = env.task.get_observation(physics)
    for key in before:
        if key == "reference_dx":
            assert after[key] == pytest.approx(before[key] - 3.0)
        else:
            np.testing.assert_allclose(after[key], before[key], atol=1e-9, err_msg=key)
    assert before["position"].shape == (physics.model.nq - 1,)
    assert before["orientations"].shape == (physics.model.nbody - 1, 2)


@pytest.mark.parametrize("name", sorted(_GAITS))
def test_reward_is_one_at_reset(name):
    gait = _GAITS[name]()
    env = envs.load(name, gait=gait)
    step = env.reset()
    rootx = env.physics.root_x_index()
    np.testing.assert_array_equal(step.observation["position"], np.delete(gait.qpos[0], rootx))
    np.testing.assert_array_equal(
        step.observation["reference_position"], np.delete(gait.qpos[0], rootx)
    )
    assert step.observation["reference_dx"] == 0.0
    assert env.task.get_reward(env.physics) == 1.0


def test_reward_follows_the_formula():
    env = envs.load("aoustin7", gait=_GAITS["aoustin7"](), sigma=0.3)
    env.reset()
    physics = env.physics
    dq = np.linspace(0.05, 0.3, physics.model.nu)
    physics.named.data.qpos[list(physics.actuated_joint_names())] += dq
    physics.named.data.qpos["rooty"] += 0.2  # unactuated: outside the reward
    assert env.task.get_reward(physics) == pytest.approx(np.exp(-(dq @ dq) / 0.3**2), rel=1e-12)


def test_reference_is_the_gait_sample_at_the_current_time():
    gait = _GAITS["aoustin7"]()  # samples every 0.01 s, cyclic with mirroring
    biped = models.load_model("aoustin7", **gait.variant)
    env = envs.load("aoustin7", gait=gait, control_timestep=0.01)
    step = env.reset()
    for _ in range(3):
        step = env.step(np.zeros(env.action_spec().shape))
    rootx = env.physics.root_x_index()
    obs = step.observation
    np.testing.assert_allclose(
        obs["reference_position"], np.delete(gait.qpos[3], rootx), atol=1e-12
    )
    np.testing.assert_allclose(obs["reference_velocity"], gait.qvel[3], atol=1e-12)
    x = env.physics.data.qpos[rootx]
    assert obs["reference_dx"] == pytest.approx(gait.qpos[3, rootx] - x, abs=1e-12)
    assert step.observation["phase_progress"] == pytest.approx(0.03 / 0.5)
    # the second step is the mirrored, advanced copy: gait.step(1, biped)
    env.physics.data.time = 0.5 + 0.07
    obs = env.task.get_observation(env.physics)
    second = gait.step(1, biped)
    np.testing.assert_allclose(
        obs["reference_position"], np.delete(second.qpos[7], rootx), atol=1e-12
    )
    np.testing.assert_allclose(obs["reference_velocity"], second.qvel[7], atol=1e-12)
    x = env.physics.data.qpos[rootx]
    assert obs["reference_dx"] == pytest.approx(second.qpos[7, rootx] - x, abs=1e-12)
    np.testing.assert_array_equal(obs["phase_kind"], [1.0, 0.0])  # single support


def test_phase_observation_of_a_two_phase_gait():
    gait = _GAITS["kaddar9"]()  # double support [0, 0.15], single support [0.15, 0.6]
    env = envs.load("kaddar9", gait=gait)
    env.reset()
    env.physics.data.time = 0.3
    obs = env.task.get_observation(env.physics)
    assert obs["phase_index"] == 1.0
    assert obs["phase_progress"] == pytest.approx(0.15 / 0.45)
    assert obs["step_progress"] == pytest.approx(0.5)
    np.testing.assert_array_equal(obs["phase_kind"], [1.0, 0.0])


def test_zero_torque_from_standing_falls_with_discount_zero():
    env = envs.load("aoustin7", time_limit=3.0)  # no gait: hold the home pose
    step = env.reset()
    assert env.physics.hip_height() > 0.8
    while not step.last():
        step = env.step(np.zeros(env.action_spec().shape))
    assert step.discount == 0.0
    assert env.physics.time() < 2.0
    assert env.physics.hip_height() < envs.FALL_HIP_HEIGHT


def test_non_cyclic_gait_ends_with_discount_one():
    gait = _GAITS["roussel4"]()  # 0.4 s, no cyclic relabelling
    env = envs.load("roussel4", gait=gait)
    step = env.reset()
    n = 0
    while not step.last():
        step = env.step(np.zeros(env.action_spec().shape))
        n += 1
    assert step.discount == 1.0
    assert n == 40


def test_ground_reaction_balances_the_momentum():
    """The momentum change over 0.2 s equals the sum of dt * (ground reaction + m g).

    The root slides move every body, so rows rootx, rootz of ``M(q) qvel`` are the linear
    momentum. The sums agree to 0.1 % (measured 0.09 % in z over 200 steps of a collapsing
    biped, left as a tolerance rather than explained); a sign error would miss by 200 %.
    """
    env = envs.load("roussel4")
    env.reset()
    physics = env.physics
    m, d = physics.model.ptr, physics.data.ptr
    mass = float(m.body_subtreemass[m.body("trunk").id])
    roots = [m.jnt_dofadr[m.joint(j).id] for j in ("rootx", "rootz")]
    gravity = m.opt.gravity[[0, 2]]

    def momentum() -> np.ndarray:
        mujoco.mj_forward(m, d)
        p = np.zeros(m.nv)
        mujoco.mj_mulM(m, d, p, d.qvel)
        return p[roots]

    p0 = momentum()
    impulse = np.zeros(2)
    n = 200
    for _ in range(n):
        mujoco.mj_step(m, d)  # the sensors hold the forces of the step just taken
        impulse += m.opt.timestep * physics.ground_reaction_forces().sum(axis=0)[[0, 2]]
    assert impulse[1] > 0.5 * mass * 9.81 * n * m.opt.timestep  # the floor pushes up
    np.testing.assert_allclose(
        momentum() - p0, impulse + mass * gravity * n * m.opt.timestep, rtol=1e-3, atol=1e-9
    )
    assert physics.feet_in_contact().all()


def test_accessors_name_their_quantities():
    env = envs.load("kaddar9")
    env.reset()
    physics = env.physics
    assert physics.contact_site_names() == ("left_heel", "left_toe", "right_heel", "right_toe")
    np.testing.assert_allclose(physics.contact_site_heights(), 0.0, atol=1e-6)
    assert physics.hip_height() == pytest.approx(0.84825)
    physics.named.data.qpos["rooty"] = 0.3
    physics.forward()
    assert physics.trunk_pitch() == pytest.approx(0.3)
    assert len(physics.joint_angles()) == physics.model.nu == 8


def test_action_spec_is_the_documented_bound_and_clips():
    env = envs.load("aoustin7", gait=_GAITS["aoustin7"](), torque_bound=50.0)
    spec = env.action_spec()
    np.testing.assert_array_equal(spec.minimum, -50.0)
    np.testing.assert_array_equal(spec.maximum, 50.0)
    env.reset()
    env.step(np.full(spec.shape, 1e4))
    np.testing.assert_array_equal(env.physics.data.ctrl, 50.0)


def test_gait_from_a_file(tmp_path):
    gait = _GAITS["kaddar9"]()
    path = gait.save(tmp_path / "g.npz")
    env = envs.load("kaddar9", task="track", gait=str(path))
    assert env.task.gait == GaitTrajectory.load(path)
    assert env.action_spec().shape == (6,)  # the gait's variant: passive arms


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"model": "atlas"}, r"unknown model 'atlas'; available: \['aoustin7', 'kaddar9'"),
        ({"model": "kaddar9", "task": "run"}, r"unknown task 'run'; available: \['track'\]"),
        ({"model": "kaddar9", "gait": "aoustin7"}, r"gait is for model 'aoustin7', not 'kaddar9'"),
        ({"model": "kaddar9", "control_timestep": 0.00125}, r"multiple of the model timestep"),
        ({"model": "kaddar9", "gait": "kaddar9", "variant": {"arms": "bound"}}, r"differs"),
    ],
    ids=["model", "task", "gait-model", "timestep", "variant"],
)
def test_bad_arguments_raise_model_error(kwargs, match):
    if "gait" in kwargs:
        kwargs["gait"] = _GAITS[kwargs["gait"]]()
    with pytest.raises(ModelError, match=match):
        envs.load(**kwargs)
