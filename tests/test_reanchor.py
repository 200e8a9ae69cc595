"""The whole-body controllers track the hip over the actual foothold (`ReplayOptions.reanchor`),
and ``controller="auto"`` picks the controller that holds the most committed gaits."""

from __future__ import annotations

import numpy as np
import pytest

import replay
from gaitsim import models
from gaitsim.errors import TrajectoryError
from replay.sim import resolved
from replay.steps import StepInfo
from replay.wbc import default_task_gains


@pytest.fixture(scope="module")
def active_09(committed_optimum):
    return committed_optimum("active", 0.9)


def test_auto_is_the_soft_whole_body_controller_on_flat_feet_and_computed_torque_on_points(
    active_09, ballistic_gait
):
    flat = resolved(replay.ReplayOptions(), active_09)
    assert flat.controller == "wbc-soft" and flat.gains == default_task_gains()
    point = resolved(replay.ReplayOptions(), ballistic_gait.trajectory)
    assert point.controller == "computed-torque" and point.gains == replay.default_gains()
    # a named controller and given gains are kept; the contact becomes the model's
    named = replay.ReplayOptions(controller="computed-torque", gains=replay.Gains(kp=1.0, kd=2.0))
    kept = resolved(named, active_09)
    assert (kept.controller, kept.gains) == (named.controller, named.gains)
    m = models.load_model(active_09.model, **active_09.variant).model
    assert kept.timestep == m.opt.timestep and kept.contact_timeconst == m.geom_solref[0, 0]
    assert resolved(kept, active_09) is kept
    wbc = resolved(replay.ReplayOptions(controller="wbc"), ballistic_gait.trajectory)
    assert wbc.gains == default_task_gains()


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


def test_reanchored_whole_body_control_holds_a_gait_the_reference_footholds_lose(
    committed_optimum,
):
    """Bound arms at 0.9 m/s: computed torque misses a toe impact, the base task over the
    reference's footholds fails a check; over the actual footholds it holds every check."""
    bound_09 = committed_optimum("bound", 0.9)
    held = replay.replay(bound_09, steps=10)  # "auto": wbc-soft, reanchored
    assert held.options.controller == "wbc-soft" and held.passed, held.failed_checks()
    lost = replay.replay(bound_09, steps=10, controller="wbc-soft", reanchor=False)
    assert not lost.passed
    ct = replay.replay(bound_09, steps=10, controller="computed-torque")
    assert not ct.passed and "missed impact" in ct.failure


def test_reanchor_must_be_a_bool():
    with pytest.raises(TrajectoryError, match="reanchor must be True or False"):
        replay.ReplayOptions(reanchor=1)
