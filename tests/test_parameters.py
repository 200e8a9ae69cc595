"""Compiled models against the model cards (mjcf/<model>/README.md, "Parameters"): the numbers
are written out here on purpose, so a change to any printed parameter in the XML or in
gaitsim.params fails this file."""

import mujoco
import numpy as np
import pytest

from gaitsim import models

G = 9.81

# mjcf/aoustin7/README.md, parameter sets: m3, m6 = m7, B2 = B4, B3, B6 = B7, total
AOUSTIN7_SETS = {
    "winter": (41.1, 3.75, 0.151, 2.64, 0.1725, 75.0),
    "printed": (16.5, 3.75, 0.7414, 11.3, 0.7414, 50.4),
    "decimal": (41.1, 3.75, 0.07414, 1.13, 0.07414, 75.0),
}


def _body(m, name):
    return m.body(name).id


def _com_offset(m, name):
    """COM of a body in its own frame, (3,) m."""
    return m.body_ipos[_body(m, name)]


def _iyy(m, name):
    return m.body_inertia[_body(m, name)][1]


@pytest.mark.parametrize("params_set", list(AOUSTIN7_SETS))
def test_aoustin7_parameters(params_set):
    m3, m6, b2, b3, b6, total = AOUSTIN7_SETS[params_set]
    b = models.load_model("aoustin7", params_set=params_set)
    m = b.model
    for side in ("left", "right"):
        assert m.body_mass[_body(m, f"{side}_shin")] == pytest.approx(4.6)
        assert m.body_mass[_body(m, f"{side}_thigh")] == pytest.approx(8.6)
        assert m.body_mass[_body(m, f"{side}_arm")] == pytest.approx(m6)
        # lengths: thigh 0.41 (knee below hip), shin 0.497 (tip below knee), shoulder 0.35 above hip
        assert np.allclose(m.body_pos[_body(m, f"{side}_shin")][[0, 2]], [0, -0.41])
        assert np.allclose(m.site(f"{side}_tip").pos[[0, 2]], [0, -0.497])
        assert np.allclose(m.body_pos[_body(m, f"{side}_arm")][[0, 2]], [0, 0.35])
        assert np.allclose(m.site(f"{side}_hand").pos[[0, 2]], [0, -0.66])
        # COM: shin 0.324 from the knee, thigh 0.18 from the hip, arm 0.33 from the shoulder
        assert np.allclose(_com_offset(m, f"{side}_shin"), [0, 0, -0.324])
        assert np.allclose(_com_offset(m, f"{side}_thigh"), [0, 0, -0.18])
        assert np.allclose(_com_offset(m, f"{side}_arm"), [0, 0, -0.33])
        assert _iyy(m, f"{side}_shin") == pytest.approx(0.0521)
        assert _iyy(m, f"{side}_thigh") == pytest.approx(b2)
        assert _iyy(m, f"{side}_arm") == pytest.approx(b6)
        # point foot: radius <= 5 mm, bottom at the printed leg length
        g = m.geom(f"{side}_tip")
        assert g.size[0] <= 0.005 and g.pos[2] - g.size[0] == pytest.approx(-0.497)
    assert m.body_mass[_body(m, "trunk")] == pytest.approx(m3)
    assert np.allclose(_com_offset(m, "trunk"), [0, 0, 0.386])
    assert _iyy(m, "trunk") == pytest.approx(b3)
    assert b.total_mass == pytest.approx(total)
    assert b.height == pytest.approx(1.532)
    assert m.geom("floor").friction[0] == pytest.approx(1.0)


def test_aoustin7_standing_sanity_values():
    b = models.load_model("aoustin7")
    data = b.make_data(key=None)  # qpos = 0: standing straight
    assert data.site("hip").xpos[2] == pytest.approx(0.907)
    assert data.site("shoulder").xpos[2] == pytest.approx(1.257)
    for side in ("left", "right"):
        assert data.site(f"{side}_tip").xpos[2] == pytest.approx(0.0, abs=1e-12)


@pytest.mark.parametrize(
    ("params_set", "period"), [("winter", 1.374), ("printed", 1.934), ("decimal", 1.253)]
)
def test_aoustin7_arm_period_formula(params_set, period):
    s = models.summary(models.load_model("aoustin7", params_set=params_set))
    assert s["arm_period"] == pytest.approx(period, abs=5e-4)


def test_kaddar9_parameters():
    b = models.load_model("kaddar9")
    m = b.model
    for side in ("left", "right"):
        foot, shin, thigh, arm = (f"{side}_{x}" for x in ("foot", "shin", "thigh", "arm"))
        assert m.body_mass[_body(m, foot)] == pytest.approx(0.678)
        assert m.body_mass[_body(m, shin)] == pytest.approx(2.188)
        assert m.body_mass[_body(m, thigh)] == pytest.approx(5.025)
        assert m.body_mass[_body(m, arm)] == pytest.approx(2.15)
        assert np.allclose(_com_offset(m, foot), [0.0135, 0, -0.03212])
        assert np.allclose(_com_offset(m, shin), [0, 0, -0.1685])
        assert np.allclose(_com_offset(m, thigh), [0, 0, -0.1685])
        assert np.allclose(_com_offset(m, arm), [0, 0, -0.2418])
        assert _iyy(m, foot) == pytest.approx(0.00175)
        assert _iyy(m, shin) == pytest.approx(0.0276)
        assert _iyy(m, thigh) == pytest.approx(0.0664)
        assert _iyy(m, arm) == pytest.approx(0.0578)
        assert np.allclose(m.body_pos[_body(m, shin)][[0, 2]], [0, -0.392])
        assert np.allclose(m.body_pos[_body(m, foot)][[0, 2]], [0, -0.392])
        assert np.allclose(m.body_pos[_body(m, arm)][[0, 2]], [0, 0.29])
        assert np.allclose(m.site(f"{side}_hand").pos[[0, 2]], [0, -0.586])
        # heel and toe points relative to the ankle (mjcf/kaddar9/README.md, "MJCF values")
        assert np.allclose(m.site(f"{side}_heel").pos[[0, 2]], [-0.072, -0.06425])
        assert np.allclose(m.site(f"{side}_toe").pos[[0, 2]], [0.135, -0.06425])
        for point in ("heel", "toe"):
            g = m.geom(f"{side}_{point}")
            assert g.pos[2] - g.size[0] == pytest.approx(-0.06425)
    assert m.body_mass[_body(m, "trunk")] == pytest.approx(24.97)
    assert np.allclose(_com_offset(m, "trunk"), [0, 0, 0.2013])
    assert _iyy(m, "trunk") == pytest.approx(0.6848)
    assert b.total_mass == pytest.approx(45.05, abs=0.005)
    assert b.height == pytest.approx(1.391, abs=5e-4)
    assert m.geom("floor").friction[0] == pytest.approx(0.7)
    data = b.make_data(key=None)
    assert data.site("left_toe").xpos[0] - data.site("left_heel").xpos[0] == pytest.approx(0.207)
    assert data.site("hip").xpos[2] == pytest.approx(0.06425 + 0.784)


def test_kaddar9_variants_structure():
    active = models.load_model("kaddar9", arms="active")
    bound = models.load_model("kaddar9", arms="bound")
    passive = models.load_model("kaddar9", arms="passive", k=4.8)
    assert (active.nv, active.nu) == (11, 8)
    assert (bound.nv, bound.nu) == (9, 6)
    assert (passive.nv, passive.nu) == (11, 6)
    assert "left_shoulder" not in passive.actuator_names
    assert passive.model.joint("left_shoulder").stiffness[0] == pytest.approx(4.8)
    adr = passive.model.joint("left_shoulder").qposadr[0]
    assert passive.model.qpos_spring[adr] == 0.0  # springref: arm along the trunk axis
    # bound arms fused into the trunk: 29.27 kg, COM 0.1788 m above the hip
    trunk = bound.model.body("trunk").id
    assert bound.model.body_mass[trunk] == pytest.approx(29.27)
    assert bound.model.body_ipos[trunk][2] == pytest.approx(0.1788, abs=5e-5)
    for b in (active, bound, passive):
        assert b.total_mass == pytest.approx(45.052)


@pytest.mark.parametrize(("k", "period"), [(0.0, 1.192), (4.8, 0.855)])
def test_kaddar9_arm_period_formula(k, period):
    i_s = 0.0578 + 2.15 * 0.2418**2
    assert i_s == pytest.approx(0.1835, abs=1e-4)
    assert 2 * np.pi * np.sqrt(i_s / (2.15 * G * 0.2418 + k)) == pytest.approx(period, abs=5e-4)
    s = models.summary(models.load_model("kaddar9", arms="passive", k=k))
    assert s["arm_period"] == pytest.approx(period, abs=5e-4)


def test_roussel4_parameters():
    b = models.load_model("roussel4")
    m = b.model
    for side in ("left", "right"):
        thigh, shin = f"{side}_thigh", f"{side}_shin"
        assert m.body_mass[_body(m, thigh)] == pytest.approx(7.5)
        assert m.body_mass[_body(m, shin)] == pytest.approx(3.4875)
        assert np.allclose(_com_offset(m, thigh), [0, 0, -0.1856])
        assert np.allclose(_com_offset(m, shin), [0, 0, -0.1864])
        assert _iyy(m, thigh) == pytest.approx(0.1438)
        assert _iyy(m, shin) == pytest.approx(0.0589)
        assert np.allclose(m.body_pos[_body(m, shin)][[0, 2]], [0, -0.4288])
        assert np.allclose(m.site(f"{side}_tip").pos[[0, 2]], [0, -0.4305])
    trunk = _body(m, "trunk")
    assert m.body_mass[trunk] == pytest.approx(50.85)
    assert np.allclose(m.body_ipos[trunk], 0.0)
    assert b.nv == 6 and b.nu == 4  # 4 DOF once the stance tip is held
    assert "rooty" not in b.joint_names  # trunk held upright
    assert b.total_mass == pytest.approx(50.85 + 2 * (7.5 + 3.4875))


def test_no_limits_damping_or_armature_in_base_models():
    for name in models.model_names():
        m = models.load_model(name).model
        assert not m.jnt_limited.any() and not m.dof_damping.any() and not m.dof_armature.any()
        assert not m.actuator_ctrllimited.any()
        assert m.opt.gravity[2] == pytest.approx(-G)
        assert mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "floor") >= 0
