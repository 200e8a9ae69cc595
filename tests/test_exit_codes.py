"""Exit codes of every CLI command: 0 ok, 1 a check failed, 2 bad input, 3 internal error.

Case 3 is provoked for real: the library function a command calls is replaced by one that
raises an unexpected exception (what a bug in gaitsim would do); the CLI must print one line
naming it, no traceback, and exit 3 — and with ``--debug`` let the exception through.
"""

import io
import subprocess
import sys

import pytest

import gaitsim
from gaitsim.app import cli

# one cheap bad-input invocation per command (exit 2: one line on stderr, no traceback)
BAD_INPUT = {
    "models": ["models", "show", "nosuch"],
    "demo": ["demo", "--nosuch-option"],
    "bench": ["bench", "--only", "nosuch"],
    "generate ballistic": ["generate", "ballistic", "--T", "-1"],
    "generate cyclic": ["generate", "cyclic", "--speed", "-1"],
    "generate-roussel": ["generate-roussel", "nosuch"],
    "compare-methods": ["compare-methods", "--model", "aoustin7"],
    "sweep ballistic": ["sweep", "ballistic", "--T", "abc"],
    "sweep arm-period": ["sweep", "arm-period", "--k", "-1"],
    "sweep cyclic": ["sweep", "cyclic", "--arms", "nosuch"],
    "robustness": ["robustness", "missing.npz"],
    "validate": ["validate", "missing.npz"],
    "import": ["import", "missing.csv", "--model", "aoustin7", "-o", "x.npz"],
    "inspect": ["inspect", "missing.npz"],
}

# a command, and the library function it calls first (replaced by a failing one for case 3)
INTERNAL = {
    "models": (["models"], "gaitsim.models", "model_names"),
    "demo": (["demo"], "gaitsim.app.pipelines", "demo"),
    "generate ballistic": (
        ["generate", "ballistic"],
        "gaitsim.gaits.aoustin",
        "generate_ballistic",
    ),
    "generate cyclic": (["generate", "cyclic"], "gaitsim.gaits.cyclic", "problem_for"),
    "compare-methods": (["compare-methods", "--quick"], "gaitsim.gaits.roussel", "compare_methods"),
    "sweep ballistic": (["sweep", "ballistic"], "gaitsim.app.sweep", "run_sweep"),
    "validate": (["validate", "GAIT"], "gaitsim.app.pipelines", "validate"),
    "inspect": (["inspect", "GAIT"], "gaitsim.trajectory.GaitTrajectory", "load"),
}


def _run(*args, cwd=None):
    return subprocess.run(
        [sys.executable, "-m", "gaitsim", *args],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=cwd,
    )


def test_version_is_the_installed_metadata_version():
    from importlib import metadata

    res = _run("--version")
    assert res.returncode == 0
    assert res.stdout.strip() == f"gaitsim {metadata.version('gaitsim')}"
    assert gaitsim.__version__ == metadata.version("gaitsim")


@pytest.mark.parametrize("command", sorted(BAD_INPUT))
def test_bad_input_exits_2_with_one_line(command, tmp_path):
    res = _run(*BAD_INPUT[command], cwd=tmp_path)
    assert res.returncode == 2, (res.stdout, res.stderr)
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and "error" in lines[0], res.stderr
    assert "Traceback" not in res.stderr


def _target(path: str):
    import importlib

    parts = path.split(".")
    for n in range(len(parts), 0, -1):
        try:
            obj = importlib.import_module(".".join(parts[:n]))
        except ImportError:
            continue
        for attr in parts[n:]:
            obj = getattr(obj, attr)
        return obj
    raise ImportError(path)


@pytest.mark.parametrize("command", sorted(INTERNAL))
def test_an_internal_error_exits_3_with_one_line(command, monkeypatch, capsys, tmp_path, request):
    argv, where, name = INTERNAL[command]
    if "GAIT" in argv:
        from gait_examples import kaddar9_gait

        gait = str(kaddar9_gait().save(tmp_path / "g.npz"))
        argv = [gait if a == "GAIT" else a for a in argv]

    def broken(*args, **kwargs):
        raise ZeroDivisionError("a bug in gaitsim")

    monkeypatch.setattr(_target(where), name, broken)
    monkeypatch.chdir(tmp_path)
    code = cli.main(argv, out=io.StringIO())
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 3
    assert err == [
        "gaitsim: internal error: ZeroDivisionError: a bug in gaitsim"
        " (run with --debug for the traceback)"
    ]
    with pytest.raises(ZeroDivisionError):
        cli.main(["--debug", *argv], out=io.StringIO())


def test_validate_exit_0_and_1(ballistic_gait, tmp_path):
    gait = str(ballistic_gait.trajectory.save(tmp_path / "gait.npz"))
    common = ["--steps", "1", "--no-rrd", "--no-video"]
    assert (
        cli.main(["validate", gait, *common, "--out", str(tmp_path / "a")], out=io.StringIO()) == 0
    )
    failed = ["--friction", "0.05", "--out", str(tmp_path / "b")]
    assert cli.main(["validate", gait, *common, *failed], out=io.StringIO()) == 1


def test_a_diverging_replay_is_a_failed_check_not_bad_input(tmp_path):
    """A run whose simulation breaks down ends as FAILED (exit 1) with its cause, not exit 2."""
    import dataclasses

    import numpy as np
    from gait_examples import kaddar9_gait

    gait = kaddar9_gait()
    ctrl = np.full_like(gait.ctrl, 1e9)  # feedforward torques no physics can follow
    path = dataclasses.replace(gait, ctrl=ctrl).save(tmp_path / "wild.npz")
    out = io.StringIO()
    argv = ["validate", str(path), "--steps", "1", "--controller", "feedforward", "--no-rrd"]
    code = cli.main([*argv, "--no-video", "--out", str(tmp_path / "run")], out=out)
    assert code == 1, out.getvalue()
    assert "FAILED" in out.getvalue()
