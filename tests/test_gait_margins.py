"""The cyclic optimiser's opt-in gait margins: a take-off margin and the heel's landing envelope.

Both are ours, not the paper's (`gaitsim.gaits.cyclic_eval.StepProblem`): an optimum whose
rear foot leaves the floor at exactly 0 m/s after the impact, or whose swing heel comes to rest
within its last 10 ms, has no margin for a simulated touchdown that differs from the
reference's (the kaddar9 card, "Physics verdicts by controller").
"""

from __future__ import annotations

import numpy as np
import pytest

from gaitsim.gaits import cyclic, cyclic_eval, cyclic_grad
from gaitsim.limits import LimitError


@pytest.mark.parametrize("arms", ["active", "passive"])
def test_margins_agree_in_both_evaluations_and_their_gradients_are_exact(arms):
    problem = cyclic.problem_for(arms, speed=1.0, takeoff_margin=0.02, landing_decel=40.0)
    x = cyclic.initial_guess(problem)
    ev = cyclic_eval.evaluate(problem, x)
    cost, ineq, _ = cyclic_grad.values(problem, x)
    assert abs(cost - ev.cost) <= 1e-11 * abs(ev.cost)
    np.testing.assert_allclose(ineq, ev.ineq, rtol=0, atol=1e-10)
    rel = cyclic.check_gradient(problem, x)
    assert rel["cost"] < 1e-7 and rel["ineq"] < 1e-7
    # the take-off rows move by the margin (scaled by 0.1 m/s); 24 envelope rows are added
    plain = cyclic_eval.evaluate(cyclic.problem_for(arms, speed=1.0), x)
    np.testing.assert_allclose(
        ev.ineq[ev.groups["takeoff"]], plain.ineq[plain.groups["takeoff"]] - 0.2, atol=1e-12
    )
    envelope = ev.ineq[ev.groups["landing_decel"]]
    assert envelope.size == 24 and "landing_decel" not in plain.groups


def test_landing_envelope_rows_are_the_heel_speed_against_the_braking_line(committed_x):
    # the committed bound optimum at 1.8 m/s brings its heel from 2.5 m/s to rest over the last
    # tenth of the swing: the envelope of 150 m/s^2 holds, 60 m/s^2 does not
    x = committed_x("bound", 1.8)
    worst = {}
    for a in (150.0, 60.0):
        ev = cyclic_eval.evaluate(cyclic.problem_for("bound", speed=1.8, landing_decel=a), x)
        worst[a] = float(np.min(ev.ineq[ev.groups["landing_decel"]]))
    assert worst[150.0] > 0 > worst[60.0]


def test_margins_are_refused_outside_their_limits():
    with pytest.raises(LimitError, match="takeoff_margin"):
        cyclic.problem_for("active", takeoff_margin=-0.01)
    with pytest.raises(LimitError, match="landing_decel"):
        cyclic.problem_for("active", landing_decel=0.0)


def test_a_take_off_margin_turns_a_missed_take_off_into_a_passing_replay(committed_x):
    """The bound optimum at 1.2 m/s leaves the floor at 0 m/s (its bound) and misses its
    take-off under wbc-soft; re-optimised with a 0.02 m/s margin it costs ~1 % more and holds
    every check for 10 steps."""
    import replay

    x = committed_x("bound", 1.2)
    plain = cyclic.optimize(cyclic.problem_for("bound", speed=1.2), x, maxiter=0)
    margin = cyclic.optimize(
        cyclic.problem_for("bound", speed=1.2, takeoff_margin=0.02), x, maxiter=200
    )
    assert margin.feasible and 1.0 < margin.cost / plain.cost < 1.05
    traj = margin.trajectory(refine=10)
    fine = traj.provenance.solver["fine_check"]
    assert fine["passed"] and fine["checks"]["takeoff"]["worst"] >= 0.02 - 1e-6
    before = replay.replay(plain.trajectory(refine=10), steps=10)
    after = replay.replay(traj, steps=10)
    assert "takeoff" in {c.name for c in before.failed_checks()}
    assert after.passed, [c.name for c in after.failed_checks()]
    # the replay's own reference checks judge the passive impact and its take-off too
    ref = {c.name: c for c in before.checks if c.source == "reference"}
    assert {"takeoff", "impulsive_unilateral", "impulsive_friction"} <= set(ref)
    assert ref["takeoff"].passed and abs(ref["takeoff"].worst) < 1e-6  # on its bound
    assert [c.worst for c in after.checks if c.name == "takeoff" and c.source == "reference"][
        0
    ] >= 0.02 - 1e-6
    # and the verdict tells the user that the gait, not the controller, has no margin
    from replay.verdict import verdict_of

    cause = verdict_of(before).simulation_cause
    assert cause.kind == "missed_event" and "no take-off margin" in cause.gait_margin
    assert "--takeoff-margin" in verdict_of(before).line()


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["generate", "cyclic", "--takeoff-margin", "2"], "--takeoff-margin"),
        (["sweep", "cyclic", "--speeds", "1.0", "--landing-decel", "0"], "--landing-decel"),
    ],
)
def test_the_cli_refuses_a_margin_outside_its_limit(tmp_path, capsys, argv, needle):
    from test_hardening import refused

    refused([*argv, "-o", str(tmp_path / "out")], capsys, needle)


def test_a_sweep_point_carries_its_margins_into_the_problem():
    """A sweep point's margins reach the optimiser (here its start, evaluated: maxiter 0)."""
    from gaitsim.app import sweep

    gait, _ = sweep.solve_cyclic("bound", 1.2, maxiter=0, takeoff_margin=0.02, landing_decel=80.0)
    assert gait.problem.takeoff_margin == 0.02 and gait.problem.landing_decel == 80.0
    assert "landing_decel" in gait.solver["worst_by_group"]
    plain, _ = sweep.solve_cyclic("bound", 1.2, maxiter=0)
    assert "landing_decel" not in plain.solver["worst_by_group"]
