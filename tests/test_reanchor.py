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


def test_the_single_support_is_reanchored_where_the_heel_stands_after_the_toe_impact(active_09):
    """``reanchor="support"`` (the default) moves the reference again at the toe impact, to the
    front heel's actual x (it may slide in the double support); ``"step"`` keeps the step's
    start shift (0 in step 0). Before the impact both runs are the same run."""
    biped = models.load_model(active_09.model, **active_09.variant)
    x = biped.root_index("x")
    sid, heel_ref = StepInfo.make(active_09, 0, biped, "auto").foothold
    heel = biped.model.site(sid).name
    runs = {
        mode: replay.replay(active_09, steps=1, controller="wbc-soft", reanchor=mode)
        for mode in ("support", "step")
    }
    assert runs["support"].options.reanchor == "support"
    imp = next(r for r in runs["support"].resets if r.mode == "impact" and r.step == 0)
    assert next(r for r in runs["step"].resets if r.mode == "impact").time == imp.time
    i = int(np.searchsorted(runs["support"].t, imp.time, side="right"))  # first sample after
    assert np.array_equal(runs["support"].qpos[:i], runs["step"].qpos[:i])
    slid = runs["support"].contact_points[heel][i - 1, 0] - heel_ref
    assert abs(slid) > 1e-6  # the heel moved in the double support
    moved = runs["support"].qpos_ref[i, x] - runs["step"].qpos_ref[i, x]
    assert moved == pytest.approx(slid, abs=1e-12)


def test_reanchor_is_support_step_or_off():
    assert replay.ReplayOptions(reanchor=True).reanchor == "support"
    assert replay.ReplayOptions(reanchor=False).reanchor == "off"
    with pytest.raises(TrajectoryError, match="reanchor must be one of"):
        replay.ReplayOptions(reanchor=1)
    with pytest.raises(TrajectoryError, match="reanchor must be one of"):
        replay.ReplayOptions(reanchor="impact")


def test_reanchored_at_the_toe_impact_a_gait_holds_that_slips_without(committed_optimum):
    """Passive arms at 1.5 m/s under `wbc-soft`: re-anchored at each step's start only, a held
    point slips more than 2 mm; re-anchored again at the toe impact (the default) it holds
    every check for 10 steps (the card's "Re-anchored at the toe impact")."""
    gait = committed_optimum("passive", 1.5)
    held = replay.replay(gait, steps=10, controller="wbc-soft")
    assert held.options.reanchor == "support" and held.passed, held.failed_checks()
    slipped = replay.replay(gait, steps=10, controller="wbc-soft", reanchor="step")
    assert not slipped.passed
    assert "no_slip" in {c.name for c in slipped.failed_checks()}
