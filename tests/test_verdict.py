"""The verdict of a replay (issue 16): reference vs simulation, the cause class, the push margin.

Real MuJoCo runs throughout: the classification table is exercised on real replay results whose
check lists are replaced by constructed ones.
"""

import dataclasses
import io
import json
import math

import numpy as np
import pytest

import replay
from gaitsim import checks, jsonio, models
from gaitsim.app import cli, pipelines
from replay import verdict as verdict_mod
from replay.perturb import Perturbation
from replay.push_margin import mid_single_support, push_margin


def _check(name, source="simulation", *, t=0.1, passed=False, detail=""):
    return checks.CheckResult(name, source, 0, passed, -1.0, -1.0, 0.0, t, "u", detail)


def _with(res, found, *, fell=False, failure="", clipped=0, ctrl=None):
    return dataclasses.replace(
        res,
        checks=found,
        fell=fell,
        failure=failure,
        clipped_steps=clipped,
        ctrl=res.ctrl if ctrl is None else ctrl,
    )


def test_the_demo_gait_holds_with_no_cause(replay_10):
    v = replay_10.verdict()
    assert v.reference_passed and v.simulation_passed
    assert v.cause is None and v.simulation_cause is None
    assert v.steps_completed == 10 and v.controller == "computed-torque"
    # the smallest margin per simulation check name
    sim = [c for c in replay_10.checks if c.source == "simulation"]
    for name, q in v.margins.items():
        assert q.margin == min(c.margin for c in sim if c.name == name)
    assert {"unilateral", "friction_cone", "no_slip", "tracking"} <= set(v.margins)
    line = v.line()
    assert line.startswith("verdict: the gait is consistent; the simulation held 10/10 steps")
    data = json.loads(jsonio.dumps(replay_10.report()))["verdict"]
    assert data["reference"]["passed"] and data["simulation"]["passed"]
    assert data["cause"] is None and data["push_margin_Ns"] is None and data["line"] == line


@pytest.mark.parametrize(
    ("found", "failure", "kind"),
    [
        ([_check("friction_cone")], "", "friction"),
        ([_check("impulsive_friction")], "", "friction"),
        ([_check("unilateral")], "", "unilateral"),
        ([_check("impulsive_unilateral")], "", "unilateral"),
        ([_check("zmp")], "", "zmp"),
        ([_check("no_slip")], "", "slip"),
        ([_check("takeoff")], "", "missed_event"),
        ([_check("clearance")], "", "missed_event"),
        ([_check("tracking")], "", "tracking"),
        ([_check("limits_torque")], "", "torque_limit"),
        ([_check("fall")], "", "fall"),
        ([_check("limits_position")], "", "other"),
        # how the run ended, from its failure string (the ``completed`` check)
        (
            [_check("completed")],
            "missed impact: no contact of right_toe by 0.160 s",
            "missed_event",
        ),
        (
            [_check("completed")],
            "missed touchdown: no contact of left_tip by 0.625 s",
            "missed_event",
        ),
        ([_check("completed")], "fell: hip below 0.5 m at t = 1.2700 s", "fall"),
        ([_check("completed")], "controller torques diverged at t = 0.1 s", "divergence"),
        ([_check("completed")], "MuJoCo diverged at t = 0.1 s: qacc", "divergence"),
        ([_check("completed")], "impulsive reset failed at step 2: singular", "divergence"),
        ([_check("completed")], "something new", "other"),
        # the earliest in time wins, whatever the order of the list
        ([_check("tracking", t=0.5), _check("zmp", t=0.2), _check("fall", t=0.9)], "", "zmp"),
        # a passing check is never a cause
        ([_check("friction_cone", passed=True, t=0.0), _check("no_slip", t=0.3)], "", "slip"),
    ],
)
def test_each_class_follows_from_the_first_failing_check(replay_10, found, failure, kind):
    res = _with(replay_10, found, fell=bool(failure), failure=failure)
    v = res.verdict()
    assert v.reference_passed and not v.simulation_passed
    assert v.cause.kind == kind and v.cause.kind in verdict_mod.CAUSES
    first = verdict_mod.first_failing(found)
    assert v.cause.first.check == first.name and v.cause.first.time == first.time
    assert kind in v.line() and v.cause.explanation.startswith(verdict_mod.CAUSES[kind])


def test_a_failing_reference_check_is_the_cause_reference(replay_10):
    found = [_check("tracking", t=0.05), _check("friction_cone", "reference", t=0.3)]
    v = _with(replay_10, found).verdict()
    assert not v.reference_passed and v.cause.kind == "reference"
    assert v.cause.first.source == "reference" and v.cause.first.check == "friction_cone"
    assert v.simulation_cause.kind == "tracking"  # the simulation's own class is kept
    assert v.line().startswith("verdict: the gait itself is inconsistent (reference:friction_cone")


def test_a_saturated_torque_before_the_failure_is_the_cause_torque_limit(replay_10):
    # the bundled models have no torque limits: a run with a torque limit (`Perturbation`)
    limited = dataclasses.replace(
        replay_10,
        options=dataclasses.replace(replay_10.options, perturbation=Perturbation(torque_limit=50)),
    )
    m = models.load_model(replay_10.model, **replay_10.variant).model
    ctrl = np.clip(np.array(replay_10.ctrl), -40.0, 40.0)
    i = int(np.searchsorted(replay_10.t, 0.2))
    ctrl[i, 0] = -50.0
    found = [_check("tracking", t=float(replay_10.t[i + 5]))]
    v = _with(limited, found, clipped=1, ctrl=ctrl).verdict()
    assert v.cause.kind == "torque_limit" and m.actuator(0).name in v.cause.note
    assert "torque_limit (torque of" in v.line()
    # the same saturation after the failing sample explains nothing, nor one never clipped
    late = [_check("tracking", t=float(replay_10.t[i - 5]))]
    assert _with(limited, late, clipped=1, ctrl=ctrl).verdict().cause.kind == "tracking"
    assert _with(limited, found, clipped=0, ctrl=ctrl).verdict().cause.kind == "tracking"
    # a fall and a missed event are explained by it too
    ended = [_check("completed", t=float(replay_10.t[i + 5]))]
    v = _with(limited, ended, fell=True, failure="fell: hip below", clipped=1, ctrl=ctrl).verdict()
    assert v.cause.kind == "torque_limit" and v.cause.ended_kind == "fall"
    # every class is reachable
    assert set(verdict_mod.CAUSES) == {
        *verdict_mod.CHECK_CLASSES.values(),
        *(k for _, k in verdict_mod.FAILURE_CLASSES),
        "reference",
        "other",
    }


@pytest.fixture(scope="module")
def kaddar9_start():
    """The cold start point of the kaddar9 cyclic problem, not optimised (maxiter 0)."""
    from gaitsim.gaits import cyclic

    problem = cyclic.problem_for("active", speed=1.0)
    return cyclic.optimize(problem, cyclic.start_point(problem, 0), maxiter=0).trajectory()


def test_a_kaddar9_start_point_fails_the_reference(kaddar9_start):
    res = replay.replay(kaddar9_start, steps=2)
    v = res.verdict()
    ref = [c for c in res.checks if c.source == "reference" and not c.passed]
    assert ref and v.cause.kind == "reference" and not v.reference_passed
    first = min(ref, key=lambda c: c.time)
    assert (v.cause.first.check, v.cause.first.time) == (first.name, first.time)
    # the simulation's class is the class of its own earliest failing check
    sim = [c for c in res.checks if c.source == "simulation"]
    first_sim = verdict_mod.first_failing(sim)
    assert not v.simulation_passed
    assert v.simulation_cause.kind in (verdict_mod.classify(first_sim, res.failure), "torque_limit")
    assert v.simulation_cause.first.check == first_sim.name
    line = v.line()
    assert line.startswith(f"verdict: the gait itself is inconsistent (reference:{first.name}")
    assert res.options.controller == "wbc-soft"  # "auto" on flat feet
    assert "the simulation failed under wbc-soft" in line
    # the sweep-row fields
    row = pipelines.replay_verdict(kaddar9_start, 2, prefix="replay_ct")
    assert row["replay_ct_cause"] == "reference" and row["replay_ct_passed"] is False
    assert row["replay_ct_first_failing"].startswith(f"reference:{first.name}")
    assert pipelines.replay_verdict(kaddar9_start, 0)["replay_cause"] == ""


def test_an_optimised_kaddar9_gait_failing_in_simulation_names_its_first_failing_check(
    committed_optimum,
):
    """kaddar9, active arms, 0.6 m/s (committed): consistent, yet it fails in MuJoCo under
    computed torque (measured: the flat stance foot slides 2.6 mm in step 2)."""
    traj = committed_optimum("active", 0.6)
    res = replay.replay(traj, steps=4, controller="computed-torque")
    v = res.verdict()
    sim = [c for c in res.checks if c.source == "simulation"]
    first = verdict_mod.first_failing(sim)
    assert not v.simulation_passed and first is not None
    assert v.simulation_cause.kind in (verdict_mod.classify(first, res.failure), "torque_limit")
    assert (
        v.simulation_cause.first.check == first.name and v.simulation_cause.first.step == first.step
    )
    assert v.simulation_cause.ended == res.failure
    if v.reference_passed:  # the optimiser's gait holds under rigid contact
        assert v.cause is v.simulation_cause
        assert v.line().startswith("verdict: the gait is consistent; the simulation failed under")
        note = f" ({v.cause.note})" if v.cause.note else ""  # a slip's: where its path went
        assert f": {v.cause.kind}{note} (first failing: simulation:{first.name}" in v.line()
    else:
        assert v.cause.kind == "reference"
    if res.fell:  # no push margin for a gait that does not survive unpushed
        opts = replay.ReplayOptions(steps=4, controller="computed-torque")
        pm = push_margin(traj, opts, unpushed=False)
        assert pm.forward is None and pm.backward is None and pm.copies == 0
        assert "none (the unpushed replay does not survive)" in res.verdict(pm).line()


@pytest.fixture(scope="module")
def margin(ballistic_gait):
    opts = replay.ReplayOptions(steps=4)
    return push_margin(ballistic_gait.trajectory, opts, rel_tol=0.1, abs_tol=2.0)


def test_the_push_margin_is_a_push_survived_and_the_next_one_fails(ballistic_gait, margin):
    pm = margin
    assert pm.push_step == 1 and pm.steps_after_push == 2
    assert pm.push_phase == pytest.approx(mid_single_support(ballistic_gait.trajectory))
    for survived, failed in ((pm.forward, pm.forward_failed), (pm.backward, pm.backward_failed)):
        assert math.isfinite(survived) and survived > 0 and failed is not None
        assert 0 < failed - survived <= max(2.0, 0.1 * survived) + 1e-9
    assert pm.resolution == max(pm.forward_failed - pm.forward, pm.backward_failed - pm.backward)

    def survives(push):  # the single replay, every check, not the batch
        p = Perturbation(push_impulse=push, push_step=pm.push_step, push_phase=pm.push_phase)
        res = replay.replay(ballistic_gait.trajectory, steps=pm.steps, perturbation=p)
        return not res.fell and res.steps_completed == pm.steps

    assert survives(pm.forward) and survives(0.5 * pm.forward)
    assert not survives(pm.forward_failed)
    assert not survives(-pm.backward_failed)
    data = pm.to_json()
    assert data["unit"] == "N*s" and data["bounded"] and "wall_time" not in data


def test_validate_push_margin_in_the_report_the_line_and_json(ballistic_gait, tmp_path):
    gait = ballistic_gait.trajectory.save(tmp_path / "gait.npz")
    argv = ["validate", str(gait), "--steps", "2", "--no-rrd", "--no-video"]
    out = io.StringIO()
    assert cli.main([*argv, "--out", str(tmp_path / "a")], out=out) == 0
    text = out.getvalue()
    assert "verdict: the gait is consistent; the simulation held 2/2 steps" in text
    report = json.loads((tmp_path / "a" / "report.json").read_text())
    assert report["verdict"]["push_margin_Ns"] is None  # opt-in
    out = io.StringIO()
    more = ["--push-margin", "--json", "--out", str(tmp_path / "b")]
    assert cli.main(["--quiet", *argv, *more], out=out) == 0
    pm = json.loads(out.getvalue())["verdict"]["push_margin_Ns"]
    assert pm["forward"] > 0 and pm["backward"] > 0 and pm["steps_after_push"] == 0
    assert pm["push_step"] == 1 and pm["controller"] == "computed-torque"
    with pytest.raises(cli.GaitsimError, match="reset 'ideal' only"):
        pipelines.validate(
            ballistic_gait.trajectory,
            tmp_path / "c",
            options=replay.ReplayOptions(steps=1, reset="pulse"),
            push_margin=True,
        )


@pytest.mark.parametrize(
    ("split", "note"),
    [
        ((9.91, 0.0, 1.79), "most of its path inside the friction cone (9.91 of 11.70 mm)"),
        ((0.0, 1.31, 1.0), "most of its path at the friction cone (1.31 of 2.31 mm)"),
        ((0.97, 0.0, 1.62), "most of its path while unloaded (1.62 of 2.59 mm)"),
        ((0.77, 0.89, 0.38), "the largest part of its path at the friction cone (0.89 of 2.04"),
    ],
)
def test_a_slip_says_where_its_point_moved(replay_10, split, note):
    """The `no_slip` detail's split (`gaitsim.checks.slip_path`) becomes the cause's note and
    the verdict line's: creep inside the cone, sliding at it, or a point that bounced off."""
    detail = (  # a failing no_slip's detail (`gaitsim.checks.no_slip`)
        f"left_heel: its path to the worst drift {split[0]:.2f} mm inside the friction cone,"
        f" {split[1]:.2f} at the cone, {split[2]:.2f} unloaded"
    )
    assert checks.slip_split(detail) == split
    v = _with(replay_10, [_check("no_slip", detail=detail)]).verdict()
    assert v.cause.kind == "slip" and v.cause.note.startswith(note)
    assert f"slip ({v.cause.note})" in v.line() and note in v.cause.explanation
    assert checks.slip_split("left_heel") is None
    assert _with(replay_10, [_check("no_slip", detail="left_heel")]).verdict().cause.note == ""
