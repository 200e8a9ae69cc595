"""What a held point's drift is made of (`gaitsim.checks.slip_path`, issue 16): MuJoCo's soft
friction lets a point move inside its friction cone, at a rate its ``solref`` sets and mu does not.

The physics test is a block on the kaddar9 feet's contact (a 0.5 mm sphere, the model's solref,
solimp, time step, integrator and cone), pressed on the floor and given a horizontal velocity well
inside what friction can stop: it still travels ``v0 * solref[0] / 2``, the same at mu = 0.7 and
2.0 and with MuJoCo's noslip solver, and five times less with a 2 ms friction time constant.
"""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

import replay
from gaitsim import checks, models

_V0 = 0.5  # m/s, the block's horizontal velocity when released on the floor
_PRESS = 400.0  # N, pressing a 1 kg block: friction can stop it 100 times faster than b * v0


def _block(mu: float, *, noslip: int = 0, solreffriction: float | None = None) -> tuple:
    """A 1 kg block on x and z slides with the kaddar9 foot's contact sphere under it."""
    foot = models.load_model("kaddar9").model
    g = foot.geom("left_heel").id
    solref, solimp, r = foot.geom_solref[g], foot.geom_solimp[g], foot.geom_size[g][0]
    opt = foot.opt
    integrator = mujoco.mjtIntegrator(opt.integrator).name.removeprefix("mjINT_").lower()
    cone = mujoco.mjtCone(opt.cone).name.removeprefix("mjCONE_").lower()
    soft = (
        f'condim="3" solref="{solref[0]:g} {solref[1]:g}"'
        f' solimp="{" ".join(f"{v:g}" for v in solimp)}"'
    )
    geoms, pair = f'{soft} friction="{mu} 0.005 0.0001"', ""
    if solreffriction is not None:  # MuJoCo sets the friction rows apart only on a <pair>
        geoms = 'contype="0" conaffinity="0"'
        pair = (
            f'<contact><pair geom1="floor" geom2="point" {soft}'
            f' friction="{mu} {mu} 0.005 0.0001 0.0001"'
            f' solreffriction="{solreffriction:g} {solref[1]:g}"/></contact>'
        )
    xml = f"""<mujoco><option timestep="{opt.timestep:g}" integrator="{integrator}"
      cone="{cone}" noslip_iterations="{noslip}"/>
      <worldbody><geom name="floor" type="plane" size="1 1 0.1" {geoms}/>
      <body name="block" pos="0 0 {r:g}"><joint type="slide" axis="1 0 0"/>
        <joint type="slide" axis="0 0 1"/>
        <geom name="point" type="sphere" size="{r:g}" mass="1" {geoms}/></body></worldbody>
      {pair}</mujoco>"""
    m = mujoco.MjModel.from_xml_string(xml)
    return m, mujoco.MjData(m), solref


def _release(m, d) -> tuple[np.ndarray, np.ndarray]:
    """Settles the pressed block, releases it at _V0; its x and (F_t, F_n) each step for 0.1 s."""
    d.xfrc_applied[m.body("block").id, 2] = -_PRESS
    for _ in range(400):
        mujoco.mj_step(m, d)
    d.qvel[0] = _V0
    x, f, wrench = [], [], np.zeros(6)
    for _ in range(int(0.1 / m.opt.timestep)):
        mujoco.mj_forward(m, d)
        x.append(d.qpos[0])
        fn = ft = 0.0
        for c in range(d.ncon):
            mujoco.mj_contactForce(m, d, c, wrench)
            fw = d.contact[c].frame.reshape(3, 3).T @ wrench[:3]
            ft, fn = ft + fw[0], fn + fw[2]
        f.append((ft, fn))
        mujoco.mj_step(m, d)
    return np.array(x), np.array(f)


@pytest.mark.parametrize(("mu", "noslip"), [(0.7, 0), (2.0, 0), (0.7, 10)])
def test_a_point_inside_its_cone_travels_v0_times_half_the_contact_time_constant(mu, noslip):
    """Travel v0 (solref[0] / 2 - timestep) (2.25 mm at 0.5 m/s, 10 ms and 0.5 ms) to 1 %, inside
    the cone throughout (`slip_path` puts it all there), whatever mu, with the noslip solver."""
    m, d, solref = _block(mu, noslip=noslip)
    x, f = _release(m, d)
    travel = x[-1] - x[0]
    assert travel == pytest.approx(_V0 * (solref[0] / 2 - m.opt.timestep), rel=0.01)
    inside, at_cone, unloaded = checks.slip_path(x, f, mu=mu)
    assert at_cone == 0.0 and unloaded == 0.0
    assert inside == pytest.approx(travel, rel=1e-9)


def test_a_shorter_friction_time_constant_shortens_the_travel():
    """The friction rows' time constant sets the travel: a <pair>'s solreffriction of 2 ms
    travels 0.34 mm, 6.7 times less than the model's 10 ms (2.25 mm; the discrete formula's
    0.25 mm holds less well at 4 steps a time constant)."""
    solref = _block(0.7)[2]
    m10, d10, _ = _block(0.7, solreffriction=float(solref[0]))  # the model's, on a <pair>
    m2, d2, _ = _block(0.7, solreffriction=0.002)
    t10 = np.ptp(_release(m10, d10)[0])
    t2 = np.ptp(_release(m2, d2)[0])
    dt = m2.opt.timestep
    assert t10 == pytest.approx(_V0 * (solref[0] / 2 - dt), rel=0.01)
    assert t10 / t2 > 6.0


def test_slip_path_splits_the_path_to_the_worst_drift():
    """Increments classed by the force at their start; the return after the worst not counted."""
    x = np.array([0.0, 1.0, 3.0, 6.0, 10.0, 9.0]) * 1e-3
    f = np.array([[10.0, 100.0], [70.0, 100.0], [0.0, 0.0], [30.0, 50.0], [0.0, 1.0], [0, 1]])
    inside, at_cone, unloaded = checks.slip_path(x, f, mu=0.7)
    assert (inside, at_cone, unloaded) == pytest.approx((5e-3, 2e-3, 3e-3))
    assert checks.slip_path(x[:1], f[:1], mu=0.7) == (0.0, 0.0, 0.0)


def test_a_failing_no_slip_names_its_split_and_a_passing_one_does_not():
    t = np.arange(6) * 1e-3
    x = np.array([0.0, 1.0, 3.0, 6.0, 10.0, 9.0]) * 1e-3
    f = np.array([[10.0, 100.0], [70.0, 100.0], [0.0, 0.0], [30.0, 50.0], [0.0, 1.0], [0, 1]])
    bad = checks.no_slip(t, x, tol=2e-3, contact="left_heel", force=f, mu=0.7)
    assert not bad.passed and bad.worst == pytest.approx(0.01)
    assert bad.detail == (
        "left_heel: its path to the worst drift 5.00 mm inside the friction cone,"
        " 2.00 at the cone, 3.00 unloaded"
    )
    good = checks.no_slip(t, x, tol=0.02, contact="left_heel", force=f, mu=0.7)
    assert good.passed and good.detail == "left_heel"
    assert checks.no_slip(t, x, tol=2e-3, contact="left_heel").detail == "left_heel"


def test_active_2_1_double_support_drift_under_feedforward_is_creep_inside_the_cone(
    committed_optimum,
):
    """The kaddar9 card's experiment: the active optimum at 2.1 m/s under the reference's own
    torques; its first double support's front heel and rear toe drift 11.7 and 11.8 mm, 85 and
    92 % of their paths inside the friction cone (9.91 and 10.87 mm), none at it."""
    gait = committed_optimum("active", 2.1)
    res = replay.replay(
        gait,
        options=replay.ReplayOptions(steps=1, controller="feedforward"),
    )
    t1 = gait.phases[0].t1
    ds = {
        c.detail.split(":")[0]: c
        for c in res.failed_checks()
        if c.name == "no_slip" and c.time <= t1
    }
    for site in ("left_heel", "right_toe"):
        c = ds[site]
        assert c.worst > 0.01
        inside, at_cone, unloaded = checks.slip_split(c.detail)
        assert inside > 0.8 * (inside + at_cone + unloaded) and at_cone == 0.0
    note = res.verdict().cause.note  # the verdict names it: the contact's creep, not friction
    assert note.startswith("most of its path inside the friction cone") and "creep" in note
