"""The replay starts with the held feet's geoms on the floor, not in it (`replay.seat`)."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

import replay
from gaitsim import models
from gaitsim.errors import TrajectoryError
from replay import seat

STIFF = 0.000625  # s: a contact time constant 16 times shorter than kaddar9's


@pytest.fixture(scope="module")
def active_21(committed_optimum):
    return committed_optimum("active", 2.1)


def _state(traj):
    biped = models.load_model(traj.model, **traj.variant)
    d = mujoco.MjData(biped.model)
    d.qpos[:], d.qvel[:] = traj.qpos[0], traj.qvel[0]
    return biped, d


def _distances(biped, d):
    m, ft = biped.model, np.zeros(6)
    floor = m.geom(biped.floor_geom).id
    return {
        g: mujoco.mj_geomDistance(m, d, floor, m.geom(g).id, 0.01, ft)
        for g in biped.all_contact_geoms
    }


def test_the_pitched_front_heel_sphere_starts_in_the_floor_and_is_seated_on_it(active_21):
    """Front foot 49 deg toe-up at the heel's landing: the 0.5 mm sphere's lowest point is
    r (1 - cos 49 deg) = 0.17 mm below the heel site; after the seat every held geom touches
    (distance 0), the held sites keep their x and the velocities are the reference's."""
    biped, d = _state(active_21)
    held = active_21.phases[0].contacts  # front heel, rear toe
    mujoco.mj_kinematics(biped.model, d)
    x0 = {s: d.site_xpos[biped.model.site(s).id][0] for s in held}
    before = _distances(biped, d)
    off = seat.seat(biped, d, held)
    assert off == pytest.approx(before["left_heel"]) and -1.8e-4 < off < -1.6e-4
    after = _distances(biped, d)
    for s in held:
        assert abs(after[s]) < 1e-9
        assert d.site_xpos[biped.model.site(s).id][0] == pytest.approx(x0[s], abs=1e-12)
    assert np.array_equal(d.qvel, active_21.qvel[0])
    assert np.max(np.abs(d.qpos - active_21.qpos[0])) < 5e-3  # rad, m: a small change
    q = d.qpos.copy()  # seated already: left bit for bit
    assert abs(seat.seat(biped, d, held)) < seat.TOLERANCE
    assert np.array_equal(d.qpos, q)


def test_the_unseated_start_loads_the_heel_with_body_weights_on_a_stiff_contact(active_21):
    """With the reference's own torques, MuJoCo's forces at the initial state: unseated, the
    heel sphere's 0.17 mm in a 0.625 ms contact carries several body weights (the reference
    asks 0.65 W); seated, the heel touches and carries no force before it is loaded."""
    heel = {}
    for seated in (False, True):
        biped, d = _state(active_21)
        m = biped.model
        m.geom_solref[:, 0] = STIFF
        m.opt.timestep = STIFF / 20
        weight = biped.total_mass * -m.opt.gravity[2]
        if seated:
            seat.seat(biped, d, active_21.phases[0].contacts)
        d.ctrl[:] = active_21.ctrl[0]
        mujoco.mj_forward(m, d)
        f6, fz = np.zeros(6), 0.0
        for i in range(d.ncon):
            if m.geom(d.contact[i].geom[1]).name == "left_heel":
                mujoco.mj_contactForce(m, d, i, f6)
                fz += f6[0]
        heel[seated] = fz / weight
    assert heel[False] > 4.0  # body weights
    assert heel[True] < 0.05


def test_seated_the_long_step_at_2_1_m_s_holds_on_a_near_rigid_contact(active_21):
    """Active 2.1 m/s failed on every contact before: its first double support bounced off
    the unseated start, and the single support's hip was tracked over the heel's place before
    it slid. Seated, and re-anchored at the toe impact (the default), it holds every check for
    10 steps under `wbc` at 0.625 ms; unseated, the front heel fails `no_slip` in step 0."""
    stiff = {"controller": "wbc", "contact_timeconst": STIFF, "timestep": STIFF / 20}
    res = replay.replay(active_21, steps=10, seat=True, **stiff)
    assert res.passed, [(c.name, c.step, c.worst) for c in res.failed_checks()]
    assert res.options.seat and res.report()["options"]["seat"] is True
    slips = [c.worst for c in res.checks if c.name == "no_slip"]
    assert max(slips) < 2e-3
    first = replay.replay(active_21, steps=1, **stiff)  # unseated: the heel bounces off
    bounce = [c for c in first.failed_checks() if c.name == "no_slip"]
    assert bounce and bounce[0].step == 0 and bounce[0].detail.startswith("left_heel")


def test_the_default_start_is_the_references_own_state(active_21):
    """Unseated by default (on the model's soft contact seating held fewer optima): the first
    recorded configuration is the reference's, bit for bit."""
    res = replay.replay(active_21, steps=1)
    assert res.options.seat is False
    assert np.array_equal(res.qpos[0], active_21.qpos[0])
    seated = replay.replay(active_21, steps=1, seat=True)
    assert not np.array_equal(seated.qpos[0], active_21.qpos[0])
    with pytest.raises(TrajectoryError, match="seat must be True or False"):
        replay.ReplayOptions(seat=1)


def test_the_cli_seats_and_reanchors_as_asked_and_refuses_an_unknown_reanchor(
    active_21, tmp_path, capsys
):
    """``validate --seat --reanchor step``: the report's options say so; ``--reanchor impact``
    is refused by the parser, exit code 2, one line, nothing written."""
    import io
    import json

    from gaitsim.app import cli

    path = active_21.save(tmp_path / "gait.npz")
    args = ["validate", str(path), "--steps", "1", "--no-video", "--no-rrd"]
    out = str(tmp_path / "a")
    code = cli.main([*args, "--seat", "--reanchor", "step", "--out", out], out=io.StringIO())
    assert code in (0, 1)
    opts = json.loads((tmp_path / "a" / "report.json").read_text())["options"]
    assert (opts["seat"], opts["reanchor"]) == (True, "step")
    code = cli.main([*args, "--no-reanchor", "--out", str(tmp_path / "b")], out=io.StringIO())
    assert code in (0, 1)
    opts = json.loads((tmp_path / "b" / "report.json").read_text())["options"]
    assert (opts["seat"], opts["reanchor"]) == (False, "off")
    capsys.readouterr()
    code = cli.main(
        [*args, "--reanchor", "impact", "--out", str(tmp_path / "c")], out=io.StringIO()
    )
    assert code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--reanchor" in err[0] and "'impact'" in err[0]
    assert not (tmp_path / "c").exists()
