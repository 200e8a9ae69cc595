"""``gaitsim generate cyclic`` and ``gaitsim sweep cyclic`` (Kaddar et al. 2015 arm modes).

The fast tests run with ``--maxiter 0``: the real start point is evaluated without SLSQP (one
optimisation takes tens of seconds; tests/test_cyclic.py optimises for real). Everything else
(problem, evaluation, fine-grid check, trajectory file, MuJoCo replay, sweep store, resume) is
the shipped code path. The CLI with the real optimiser end to end is in tests/test_cyclic.py
(``test_generate_cyclic_end_to_end_with_the_real_optimiser``), where its optimum is shared.
"""

import csv
import io

import numpy as np
import pytest

from gaitsim.app import cli, sweep
from gaitsim.gaits import cyclic
from gaitsim.pendulum import resonant_springs
from gaitsim.trajectory import GaitTrajectory
from replay import verdict


@pytest.fixture
def solve_calls(monkeypatch):
    """Records every call of `sweep.solve_cyclic` (passed through to the real function)."""
    calls = []
    real = sweep.solve_cyclic

    def spy(*args, **kwargs):
        calls.append((args, kwargs))
        return real(*args, **kwargs)

    monkeypatch.setattr(sweep, "solve_cyclic", spy)
    return calls


def _main(argv):
    out = io.StringIO()
    return cli.main(argv, out=out), out.getvalue()


def test_generate_cyclic_writes_a_loadable_trajectory(tmp_path):
    path = tmp_path / "gait.npz"
    code, text = _main(
        [
            "generate",
            "cyclic",
            "--arms",
            "bound",
            "--speed",
            "1.0",
            "--maxiter",
            "0",
            "-o",
            str(path),
            "--report",
            str(tmp_path / "r.json"),
        ]  # fmt: skip
    )
    assert code == 0, text
    for word in ("C_Gamma", "Tds/T", "feasible", "fine-grid check", "worst margin", "wall time"):
        assert word in text
    traj = GaitTrajectory.load(path)
    assert traj.model == "kaddar9" and traj.provenance.generator == "cyclic"
    assert traj.provenance.parameters["arms"] == "bound"
    assert "passed" in traj.provenance.solver["fine_check"]
    assert (tmp_path / "r.json").exists()


def test_generate_cyclic_maxiter_0_evaluates_the_initial_guess(tmp_path):
    code, text = _main(
        ["generate", "cyclic", "--arms", "active", "--maxiter", "0", "--starts", "1"]
        + ["-o", str(tmp_path / "g.npz")]
    )
    assert code == 0, text
    assert "not optimised" in text and "0 iterations" in text
    traj = GaitTrajectory.load(tmp_path / "g.npz")
    problem = cyclic.problem_for("active", speed=1.0)
    x0 = problem.layout.unpack(cyclic.initial_guess(problem))
    assert traj.provenance.parameters["d"] == pytest.approx(x0["d"])


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--model", "aoustin7"], "--model kaddar9"),
        (["--arms", "bound", "--k", "4.8"], "--arms bound has no shoulder joints"),
        (["--speed", "-1"], "argument --speed: must be a finite value in (0, 2.885] m/s"),
    ],
)
def test_generate_cyclic_bad_input_is_one_line_exit_2(argv, message, tmp_path, capsys):
    code = cli.main(["generate", "cyclic", *argv, "-o", str(tmp_path / "g.npz")])
    err = capsys.readouterr().err
    assert code == 2
    assert err.count("\n") == 1 and "error:" in err.split(message)[0] and message in err
    assert "Traceback" not in err
    assert not (tmp_path / "g.npz").exists()


def test_sweep_cyclic_rows_hold_cost_and_replay_verdict_and_resume_recomputes_nothing(
    solve_calls, tmp_path
):
    out = tmp_path / "c.csv"
    argv = ["sweep", "cyclic", "--arms", "bound", "--speeds", "0.9,1.0", "--replay-steps", "1",
            "--maxiter", "0", "--executor", "serial", "-o", str(out)]  # fmt: skip
    code, text = _main(argv)
    assert code == 0, text
    assert "highest speed with a feasible optimum" in text and "physics (1 steps)" in text
    rows = list(csv.DictReader(out.open()))
    assert [float(r["speed"]) for r in rows] == [0.9, 1.0]
    for r in rows:
        assert r["status"] == "ok" and float(r["C_Gamma"]) > 0
        assert r["replay_passed"] in ("True", "False") and r["replay_steps_completed"] != ""
        assert r["replay_ff_passed"] in ("True", "False")  # the feedforward controller's verdict
        assert r["replay_wbcs_passed"] in ("True", "False")  # the soft whole-body QP's
        for pre in ("replay", "replay_ff", "replay_wbcs"):  # the verdict's cause (issue 16)
            assert (r[f"{pre}_cause"] == "") == (r[f"{pre}_passed"] == "True")
            assert r[f"{pre}_cause"] in ("", *verdict.CAUSES)
            assert f"({r['replay_cause']})" in text or r["replay_passed"] == "True"
        assert r["fine_check_passed"] in ("True", "False")
    assert len(solve_calls) == 2
    store = sorted((tmp_path / "c.csv.points").glob("*.json"))
    before = {p.name: p.read_text() for p in store}
    calls = len(solve_calls)
    code, text = _main([*argv, "--resume"])
    assert code == 0, text
    assert len(solve_calls) == calls  # nothing recomputed
    assert {p.name: p.read_text() for p in store} == before
    assert len(list(csv.DictReader(out.open()))) == 2


def test_sweep_cyclic_k_scan_prints_arm_period_and_resonances(tmp_path):
    code, text = _main(
        [
            "sweep",
            "cyclic",
            "--arms",
            "active",
            "--k-scan",
            "0,4.8",
            "--replay-steps",
            "0",
            "--maxiter",
            "0",
            "--executor",
            "serial",
            "-o",
            str(tmp_path / "k.csv"),
        ]  # fmt: skip
    )
    assert code == 0, text
    assert "T_o s" in text and "2T/T_o" in text and "2T = n T_o(k)" in text
    rows = sweep.load_rows(tmp_path / "k.csv")
    assert sorted(r["k"] for r in rows) == [0.0, 4.8]
    assert all(r["replay_passed"] is None for r in rows)
    assert rows[0]["arm_period_s"] != rows[1]["arm_period_s"]


def test_sweep_cyclic_bad_input_exit_2(tmp_path, capsys):
    for argv in (
        ["--arms", "bound,nope"],
        ["--arms", "bound", "--k", "4.8"],
        ["--arms", "active", "--speeds=-1,1"],
        ["--arms", "active", "--k-scan", "0:5:1", "--speeds", "1,1.2"],
        ["--arms", "bound", "--k-scan", "0:5:1"],
        ["--arms", "active", "--replay-steps", "-1"],
    ):
        code = cli.main(["sweep", "cyclic", *argv, "-o", str(tmp_path / "x.csv")])
        err = capsys.readouterr().err
        assert code == 2, argv
        assert err.count("\n") == 1 and "Traceback" not in err, err


def test_resonant_springs_solve_eq_23():
    from gaitsim.pendulum import kaddar9_arm_period as arm_period

    for n, k in resonant_springs(arm_period, 0.55, 40.0):
        assert n * arm_period(k) == pytest.approx(2 * 0.55, rel=1e-9)


def test_multi_start_tries_every_start_and_keeps_the_best(monkeypatch):
    """`solve_cyclic(starts=N)`: the warm start and the N systematic starts, the best kept."""
    from gaitsim.gaits import cyclic_multistart

    tried = []
    real = cyclic.optimize

    def spy(problem, x0=None, **kwargs):
        tried.append((problem.arms, None if x0 is None else x0.copy()))
        return real(problem, x0, **kwargs)

    monkeypatch.setattr(cyclic, "optimize", spy)
    gait, label = sweep.solve_cyclic("active", 1.0, maxiter=0, starts=3)
    assert len(tried) == 3 and label in ("cold", "start-1", "start-2")
    problem = cyclic.problem_for("active", speed=1.0)
    starts = cyclic_multistart.start_points(problem, 3, seed=0)
    assert all(np.array_equal(t[1], s) for t, s in zip(tried, starts, strict=True))
    others = [real(problem, x, maxiter=0) for x in starts]
    best = others[0]
    for g in others[1:]:
        best = cyclic_multistart.better(best, g)
    assert gait.cost == best.cost
    assert gait.solver["multistart"]["starts"] == 3
    tried.clear()
    # a warm start joins the multi-start
    warm = real(problem, cyclic.start_point(problem, 1), maxiter=0)
    sweep.solve_cyclic("active", 1.0, maxiter=0, x0=warm.x, starts=2)
    assert len(tried) == 3 and np.array_equal(tried[0][1], warm.x)
    tried.clear()
    # one start: a cold start only when the warm one ends infeasible
    gait, label = sweep.solve_cyclic("active", 1.0, maxiter=0, x0=warm.x)
    assert len(tried) == (1 if warm.feasible else 2)
    assert label in (("warm",) if warm.feasible else ("warm", "cold-retry"))


def test_start_points_differ_in_step_length_and_arm_phase():
    problem = cyclic.problem_for("active", speed=1.0)
    names = problem.layout.names
    x0, x1, x2 = (problem.layout.unpack(cyclic.start_point(problem, j)) for j in range(3))
    assert x1["d"] == x0["d"] and x1["a6@Tds"] == -x0["a6@Tds"] != 0
    assert x2["d"] == pytest.approx(0.8 * x0["d"]) and x2["a6@Tds"] == x0["a6@Tds"]
    assert len(names) == 27
    with pytest.raises(ValueError, match="start must lie in"):
        cyclic.start_point(problem, len(cyclic.STARTS))
