"""``gaitsim generate``, ``sweep`` and ``validate``: exit codes, one-line errors, report.json."""

import io
import json
import subprocess
import sys

import pytest

from gaitsim.app import cli
from gaitsim.app.cli_common import parse_range


def _run(*args, cwd=None):
    return subprocess.run(
        [sys.executable, "-m", "gaitsim", *args],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=cwd,
    )


def test_parse_range():
    assert parse_range("0:60:20", name="a") == [0.0, 20.0, 40.0, 60.0]
    assert parse_range("0.45,0.5", name="T") == [0.45, 0.5]
    with pytest.raises(cli.GaitsimError, match=r"--T must be START:STOP:STEP .* got '0.5:0.4:0.1'"):
        parse_range("0.5:0.4:0.1", name="--T")


def test_validate_passes_and_writes_a_deterministic_report(ballistic_gait, tmp_path):
    gait = ballistic_gait.trajectory.save(tmp_path / "gait.npz")
    reports = []
    for run in ("a", "b"):
        out = io.StringIO()
        code = cli.main(
            ["validate", str(gait), "--steps", "2", "--out", str(tmp_path / run)], out=out
        )
        assert code == 0, out.getvalue()
        assert "PASSED" in out.getvalue() and "impulsive_friction" in out.getvalue()
        reports.append((tmp_path / run / "report.json").read_text())
    assert reports[0] == reports[1]
    data = json.loads(reports[0])
    assert data["passed"] is True and data["steps_completed"] == 2
    assert {"name", "source", "step", "passed", "worst", "margin", "tolerance", "time"} <= set(
        data["checks"][0]
    )


def test_validate_exits_1_and_names_the_failed_check(ballistic_gait, tmp_path):
    gait = ballistic_gait.trajectory.save(tmp_path / "gait.npz")
    out = io.StringIO()
    code = cli.main(
        ["validate", str(gait), "--steps", "1", "--friction", "0.05", "--out", str(tmp_path)],
        out=out,
    )
    assert code == 1
    assert "FAILED" in out.getvalue() and "friction_cone" in out.getvalue().split("failed:")[1]


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["validate", "missing.npz"], "missing.npz"),
        (
            ["validate", "GAIT", "--steps", "0"],
            "argument --steps: must be an integer in [1, 1000] steps",
        ),
        (
            ["validate", "GAIT", "--reset", "pulse", "--pulse-width", "-0.001"],
            "argument --pulse-width: must be a finite value in (0, 0.1] s",
        ),
        (
            ["generate", "ballistic", "--model", "kaddar9"],
            "generate ballistic needs --model aoustin7",
        ),
        (["generate", "ballistic", "--params", "metric"], "invalid choice: 'metric'"),
        (["sweep", "ballistic", "--T", "abc"], "argument --T: must be START:STOP:STEP"),
    ],
    ids=["unreadable", "steps0", "negative-pulse", "wrong-model", "bad-set", "bad-range"],
)
def test_bad_input_exits_2_with_one_line(args, message, ballistic_gait, tmp_path):
    gait = ballistic_gait.trajectory.save(tmp_path / "gait.npz")
    args = [str(gait) if a == "GAIT" else a for a in args]
    res = _run(*args, cwd=tmp_path)
    assert res.returncode == 2, res.stderr
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and message in lines[0] and "Traceback" not in res.stderr


def test_validate_rejects_a_gait_that_cannot_be_chained(tmp_path):
    import dataclasses

    from gait_examples import kaddar9_gait

    path = dataclasses.replace(kaddar9_gait(), cyclic=None).save(tmp_path / "k9.npz")
    res = _run("validate", str(path), "--steps", "2", cwd=tmp_path)
    assert res.returncode == 2
    assert res.stderr.strip().splitlines() == [
        "gaitsim: error: steps > 1 needs a trajectory with a cyclic relabelling, got cyclic=None"
    ]
