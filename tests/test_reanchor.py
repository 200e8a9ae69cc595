"""The whole-body controllers track the hip over the actual foothold (`ReplayOptions.reanchor`),
and ``controller="auto"`` picks the controller that holds the most committed gaits."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

import replay
from gaitsim import models
from gaitsim.app import sweep
from gaitsim.errors import TrajectoryError
from gaitsim.gaits import cyclic
from replay.sim import resolved
from replay.steps import StepInfo
from replay.wbc import default_task_gains

RESULTS = Path(__file__).resolve().parents[1] / "results"


def committed_optimum(arms: str, speed: float):
    """A committed kaddar9 speed-sweep optimum (8 starts) as a trajectory."""
    params = {
        "generator": "cyclic",
        "arm_limit_deg": 60.0,
        "arms": arms,
        "k": 0.0,
        "maxiter": 200,
        "mu": 0.7,
        "replay_steps": 10,
        "speed": speed,
        "starts": 8,
    }
    store = RESULTS / "kaddar9_cyclic_speed.csv.points"
    rec = json.loads((store / f"{sweep.point_key(params)}.json").read_text())
    problem = cyclic.problem_for(arms, speed=speed, k=0.0)
    gait = cyclic.optimize(problem, np.array(rec["state"]["x"]), maxiter=0)
    return gait.trajectory(refine=10)


@pytest.fixture(scope="module")
def active_09():
    return committed_optimum("active", 0.9)


def test_auto_is_the_soft_whole_body_controller_on_flat_feet_and_computed_torque_on_points(
    active_09, ballistic_gait
):
    flat = resolved(replay.ReplayOptions(), active_09)
    assert flat.controller == "wbc-soft" and flat.gains == default_task_gains()
    point = resolved(replay.ReplayOptions(), ballistic_gait.trajectory)
    assert point.controller == "computed-torque" and point.gains == replay.default_gains()
    # a named controller and given gains are kept
    named = replay.ReplayOptions(controller="computed-torque", gains=replay.Gains(kp=1.0, kd=2.0))
    assert resolved(named, active_09) is named
    assert resolved(replay.ReplayOptions(controller="wbc"), point).gains == default_task_gains()


def test_each_step_reference_is_moved_to_where_its_heel_actually_landed(active_09):
    biped = models.load_model(active_09.model, **active_09.variant)
    x = biped.root_index("x")
    step1 = StepInfo.make(active_09, 1, biped, "auto")
    sid, heel_ref = step1.foothold
    heel = biped.model.site(sid).name
    assert heel == active_09.step(1, biped).phases[0].contacts[0]  # the front heel
    shifts = {}
    for reanchor in (True, False):
        res = replay.replay(active_09, steps=2, controller="wbc-soft", reanchor=reanchor)
        i = int(np.flatnonzero(res.step == 1)[0])  # the first sample after the touchdown
        ref_x = step1.interp(np.array([0.0]))[0][0, x]  # the step's clock starts there
        shifts[reanchor] = (res.qpos_ref[i, x] - ref_x, res.contact_points[heel][i, 0] - heel_ref)
    moved, placed = shifts[True]
    assert abs(placed) > 1e-4  # the heel landed off the reference's foothold by > 0.1 mm
    assert moved == pytest.approx(placed, abs=1e-12)
    assert shifts[False][0] == 0.0


def test_reanchored_whole_body_control_holds_a_gait_the_reference_footholds_lose(active_09):
    """Active arms at 0.9 m/s: computed torque misses a toe impact, the base task over the
    reference's footholds fails (measured: the rear foot moving down after its take-off at
    step 8); over the actual footholds it holds."""
    held = replay.replay(active_09, steps=10)  # "auto": wbc-soft, reanchored
    assert held.options.controller == "wbc-soft" and held.passed, held.failed_checks()
    lost = replay.replay(active_09, steps=10, controller="wbc-soft", reanchor=False)
    assert not lost.passed
    ct = replay.replay(active_09, steps=10, controller="computed-torque")
    assert not ct.passed and "missed impact" in ct.failure


def test_reanchor_must_be_a_bool():
    with pytest.raises(TrajectoryError, match="reanchor must be True or False"):
        replay.ReplayOptions(reanchor=1)
