"""The highest feasible kaddar9 speed by bisection (`gaitsim.app.top_speed`, `sweep top-speed`)."""

from __future__ import annotations

import csv
import json

import pytest

from gaitsim.app import cli, sweep, top_speed


def test_an_infeasible_low_speed_is_reported_stored_under_the_sweeps_key(tmp_path):
    # maxiter 0: the default start evaluated, not optimised: infeasible, so no bracket
    out = tmp_path / "t.csv"
    code = cli.main(["sweep", "top-speed", "--arms", "bound", "--low", "1.0", "--starts", "1",
                     "--replay-steps", "0", "--maxiter", "0", "-o", str(out)])  # fmt: skip
    assert code == 0
    (row,) = list(csv.DictReader(out.open()))
    assert row["arms"] == "bound" and row["low_feasible"] == "False" and row["top_speed"] == ""
    assert row["points"] == "1:infeasible"
    # what bounds it, read off the stored start: its worst group is violated, d is free
    assert float(row["top_worst_margin"]) < 0
    assert row["top_worst_group"] in row["top_active_groups"].split(",")
    assert row["top_d_at_bound"] == "False"
    # the point is stored under the key of `gaitsim sweep cyclic --arms bound --speeds 1.0
    # --maxiter 0 --starts 1 --replay-steps 0`: a speed sweep's points are reused
    (stored,) = (tmp_path / "t.csv.points").glob("*.json")
    params = {"arms": "bound", "k": 0.0, "speed": 1.0, "mu": 0.7, "arm_limit_deg": 60.0,
              "maxiter": 0, "replay_steps": 0}  # fmt: skip
    assert stored.stem == sweep.point_key({"generator": "cyclic", **params})


@pytest.mark.slow
def test_bisection_brackets_the_highest_feasible_speed(tmp_path):
    row = top_speed.highest_speed(
        "bound", low=2.2, step=0.3, resolution=0.1, starts=1, replay_steps=0,
        store=tmp_path / "s",
    )  # fmt: skip
    assert row["low_feasible"]
    if row["first_infeasible"] is not None:
        assert 0 < row["first_infeasible"] - row["top_speed"] <= 0.1 + 1e-9
    feasible = [p for p in row["points"].split(";") if p.endswith(":feasible")]
    assert f"{row['top_speed']:g}:feasible" in feasible


@pytest.mark.parametrize(
    "argv",
    [
        ["--arms", "bound,nope"],
        ["--arms", "bound", "--k", "4.8"],
        ["--low", "-1"],
        ["--resolution", "0"],
        ["--d-max", "3"],
        ["--starts", "0"],
    ],
)
def test_sweep_top_speed_bad_input_exit_2(argv, tmp_path, capsys):
    code = cli.main(["sweep", "top-speed", *argv, "-o", str(tmp_path / "t.csv")])
    err = capsys.readouterr().err
    assert code == 2, argv
    assert err.count("\n") == 1 and "Traceback" not in err, err
    assert not (tmp_path / "t.csv").exists()


def test_reverdict_redoes_the_verdicts_and_keeps_the_optima(tmp_path):
    out = tmp_path / "c.csv"
    argv = ["sweep", "cyclic", "--arms", "bound", "--speeds", "1.0", "--replay-steps", "1",
            "--maxiter", "0", "--executor", "serial", "-o", str(out)]  # fmt: skip
    assert cli.main(argv) == 0
    (path,) = (tmp_path / "c.csv.points").glob("[0-9a-f]*.json")
    before = json.loads(path.read_text())
    # an older record: no cause fields, a stale verdict
    stale = dict(before, result={k: v for k, v in before["result"].items() if "cause" not in k})
    stale["result"]["replay_failure"] = "stale"
    path.write_text(json.dumps(stale))
    assert cli.main(["sweep", "reverdict", str(out)]) == 0
    after = json.loads(path.read_text())
    assert after["state"] == before["state"] and after["params"] == before["params"]
    assert after["result"]["C_Gamma"] == before["result"]["C_Gamma"]  # the optimum is kept
    for pre in ("replay", "replay_ff", "replay_wbcs"):  # and the verdicts are redone
        assert after["result"][f"{pre}_failure"] == before["result"][f"{pre}_failure"]
        assert after["result"][f"{pre}_cause"] == before["result"][f"{pre}_cause"]
    (row,) = list(csv.DictReader(out.open()))
    assert row["replay_failure"] != "stale"
    # one controller's verdicts only: the others' fields are left as stored
    stale = json.loads(path.read_text())
    stale["result"]["replay_failure"] = "stale"
    stale["result"]["replay_wbcs_failure"] = "stale"
    path.write_text(json.dumps(stale))
    assert cli.main(["sweep", "reverdict", str(out), "--controller", "wbc-soft"]) == 0
    again = json.loads(path.read_text())["result"]
    assert again["replay_failure"] == "stale"
    assert again["replay_wbcs_failure"] == before["result"]["replay_wbcs_failure"]
