"""Issue 21's ten reproductions: each bad number or path is refused with one line, exit 2."""

import io
import json
import os
import subprocess
import sys
import time
import zipfile

import numpy as np
import pytest
from gait_examples import minimal_gait

from gaitsim import limits, models, storage
from gaitsim.app import cli, output_set, sweep
from gaitsim.atomic import atomic_path, write_text_atomic
from gaitsim.errors import GaitsimError, ModelError
from gaitsim.trajectory import GaitTrajectory


def run(argv, capsys):
    """Runs the CLI in-process: (exit code, stdout, stderr)."""
    buf = io.StringIO()
    code = cli.main([str(a) for a in argv], out=buf)
    err = capsys.readouterr().err
    return code, buf.getvalue(), err


def refused(argv, capsys, *needles):
    code, out, err = run(argv, capsys)
    assert code == 2, (argv, out, err)
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1, err
    for needle in needles:
        assert needle in err, (needle, err)
    return err


@pytest.fixture
def gait_file(tmp_path, ballistic_gait):
    return ballistic_gait.trajectory.save(tmp_path / "gait.npz")


@pytest.fixture
def small_gait(tmp_path):
    return minimal_gait().save(tmp_path / "small.npz")


# 1. a push outside the run is refused, not reported survived ---------------------------------
@pytest.mark.parametrize("step", ["100", "-1", "2"])
def test_1_push_step_outside_the_run_is_refused(gait_file, tmp_path, capsys, step):
    err = refused(
        [
            "robustness",
            gait_file,
            "--steps",
            2,
            "--push",
            200,
            "--push-step",
            step,
            "-o",
            tmp_path / "a.json",
        ],
        capsys,
        "--push-step must be a step of the run, 0 .. 1",
    )
    assert "never applied" in err
    assert not (tmp_path / "a.json").exists()


def test_1_the_api_refuses_it_too(ballistic_gait):
    from replay import robustness

    with pytest.raises(GaitsimError, match="push_step must be a step of the run"):
        robustness.robustness(ballistic_gait.trajectory, steps=2, pushes=[200.0], push_step=5)
    with pytest.raises(GaitsimError, match="push_phase must be"):
        robustness.robustness(ballistic_gait.trajectory, steps=2, push_phase=1.0)


# 2. unwritable outputs: exit 2, one line, before the work ------------------------------------
def test_2_unwritable_outputs_are_refused_before_the_work(small_gait, tmp_path, capsys):
    afile = tmp_path / "afile.txt"
    afile.write_text("x")
    adir = tmp_path / "adir.json"
    adir.mkdir()
    v = ["validate", small_gait, "--no-video"]
    refused([*v, "--out", afile], capsys, "--out", "is a file, expected a folder")
    refused([*v, "--out", "/proc/gaitsim-x"], capsys, "cannot create files")
    refused([*v, "--out", tmp_path / "o", "--rrd", adir], capsys, "--rrd", "is a directory")
    refused([*v, "--out", tmp_path / "o", "--rrd", "/proc/x.rrd"], capsys, "--rrd")
    assert not (tmp_path / "o").exists()
    refused(["robustness", small_gait, "-o", adir], capsys, "is a directory")
    refused(["sweep", "ballistic", "-o", adir], capsys, "is a directory")
    refused(["sweep", "ballistic", "-o", afile / "x.csv"], capsys, "is a file, not a folder")
    refused(["sweep", "ballistic", "-o", "/proc/x.csv"], capsys, "cannot create files")
    refused(["generate", "cyclic", "--report", adir, "-o", tmp_path / "g.npz"], capsys, "--report")
    refused(["generate", "ballistic", "-o", afile / "g.npz"], capsys, "-o/--output")


# 3. zero recorded samples: a verdict, not a crash ---------------------------------------------
def test_3_a_replay_without_samples_reports(tmp_path, capsys):
    import replay

    gait = tmp_path / "s.npz"
    argv = ["generate", "cyclic", "--maxiter", 0, "--starts", 1, "--speed", 2.8, "-o", gait]
    code, out, err = run(argv, capsys)
    assert code == 0, err
    recorded = replay.replay(GaitTrajectory.load(gait), steps=2).t.size
    assert recorded == 0  # the case of the issue: a start point that diverges at once
    code, out, err = run(
        ["validate", gait, "--steps", 2, "--no-video", "--no-rrd", "--out", tmp_path / "v"],
        capsys,
    )
    assert code == 1 and "Traceback" not in err
    assert "0/2 steps, no sample recorded (no tracking error), FAILED" in out
    assert "tracking RMS" not in out


# 4. non-finite and huge numbers are refused before any work ----------------------------------
@pytest.mark.parametrize(
    "argv",
    [
        ["generate", "ballistic", "--arm-amplitude", "nan"],
        ["generate", "ballistic", "--arm-amplitude", "1e6"],
        ["generate", "cyclic", "--speed", "1e300"],
        ["sweep", "ballistic", "--arm-amplitude", "nan"],
        ["sweep", "ballistic", "--arm-amplitude", "0:inf:1"],
        ["sweep", "ballistic", "--arm-amplitude", "0:1e12:1e-3"],
        ["sweep", "cyclic", "--speeds", "0:1e9:1"],
        ["robustness", "GAIT", "--push", "0:inf:1"],
    ],
    ids=lambda a: " ".join(a),
)
def test_4_non_finite_and_huge_numbers(argv, small_gait, tmp_path, capsys):
    argv = [small_gait if a == "GAIT" else a for a in argv]
    refused([*argv, "-o", tmp_path / "x.out"], capsys)
    assert not list(tmp_path.glob("*.points"))


def test_4_the_arm_amplitude_has_a_physical_bound():
    assert limits.LIMITS["arm_amplitude_deg"].admits(180) and not limits.LIMITS[
        "arm_amplitude_deg"
    ].admits(180.01)
    # the leg lengths behind the bounds are the compiled models'
    a7 = {p.symbol: p.value for p in models.load_model("aoustin7").parameters}
    assert limits.AOUSTIN7_LEG == pytest.approx(a7["l1"] + a7["l2"])
    r4 = {p.symbol: p.value for p in models.load_model("roussel4").parameters}
    assert limits.ROUSSEL4_LEG == pytest.approx(r4["l_thigh"] + r4["l_shank"])
    k9 = {p.symbol: p.value for p in models.load_model("kaddar9").parameters}
    assert limits.KADDAR9_LEG == pytest.approx(k9["l_tibia"] + k9["l_femur"] + k9["h_p"])


# 5. zip bombs: unknown members refused unread, the total capped ------------------------------
def test_5_unknown_members_are_refused_before_they_are_read(small_gait, tmp_path, capsys):
    bomb = tmp_path / "bomb.npz"
    with zipfile.ZipFile(small_gait) as src, zipfile.ZipFile(bomb, "w") as dst:
        for info in src.infolist():
            dst.writestr(info, src.read(info))
        junk = zipfile.ZipInfo("junk.npy")
        junk.compress_type = zipfile.ZIP_DEFLATED
        with dst.open(junk, "w", force_zip64=True) as f:
            chunk = bytes(1 << 24)
            for _ in range(16):  # 256 MiB of zeros, ~250 kB compressed
                f.write(chunk)
    assert bomb.stat().st_size < 2_000_000
    refused(["inspect", bomb], capsys, "'junk.npy' is not part of a gaitsim trajectory")


def test_5_the_total_uncompressed_size_is_capped(small_gait, monkeypatch):
    GaitTrajectory.load(small_gait)
    monkeypatch.setattr(storage, "MAX_TOTAL_BYTES", 100)
    with pytest.raises(GaitsimError, match="bytes uncompressed; the limit is 100"):
        GaitTrajectory.load(small_gait)


# 6. --resume with other parameters is refused, naming the difference -------------------------
def test_6_resume_with_other_parameters_is_refused(tmp_path):
    out = tmp_path / "k.csv"
    sweep.run_sweep("arm_period", [[{"k": 1.0}]], out=out, progress=False)
    with pytest.raises(ModelError, match=r"other parameters \(k: stored \[1.0\]"):
        sweep.run_sweep("arm_period", [[{"k": 2.0}]], out=out, resume=True, progress=False)
    rows = sweep.load_rows(out)
    assert [r["k"] for r in rows] == [1.0]
    again = sweep.run_sweep("arm_period", [[{"k": 1.0}]], out=out, resume=True, progress=False)
    assert [r["k"] for r in again] == [1.0]


# 7. a bad Dask address: exit 2, one line, no store left --------------------------------------
@pytest.mark.parametrize("address", ["garbage", "slurm:nosuch.json", "tcp://127.0.0.1:1"])
def test_7_bad_dask_address(address, tmp_path, capsys, monkeypatch):
    from gaitsim.app import sweep

    monkeypatch.setattr(sweep, "CONNECT_TIMEOUT_S", 2)  # the refusal, not the 10 s wait
    refused(
        [
            "sweep",
            "arm-period",
            "--k",
            "1",
            "--executor",
            "dask",
            "--address",
            address,
            "-o",
            tmp_path / "d.csv",
        ],
        capsys,
        "--address",
    )
    assert not (tmp_path / "d.csv.points").exists()


# 8. bad input exits 2, not 0 ------------------------------------------------------------------
@pytest.mark.parametrize(
    "argv",
    [
        ["sweep", "ballistic", "--T", "0"],
        ["sweep", "ballistic", "--L", "0"],
        ["sweep", "ballistic", "--L", "nan"],
        ["sweep", "ballistic", "--mu", "-1"],
        ["sweep", "ballistic", "--mu", "nan"],
        ["sweep", "ballistic", "--starts", "0"],
        ["sweep", "ballistic", "--starts", "-3"],
        ["generate", "ballistic", "--starts", "0"],
        ["compare-methods", "--S", "100"],
    ],
    ids=lambda a: " ".join(a),
)
def test_8_bad_input_exits_2(argv, tmp_path, capsys):
    refused([*argv, "-o", tmp_path / "x.csv"], capsys, argv[-2])


def test_8_argparse_errors_are_one_line(capsys):
    err = refused(["sweep", "ballistic", "--nope"], capsys, "unrecognized arguments")
    assert "usage:" not in err


# 9. two outputs of one command on one path are refused ----------------------------------------
def test_9_outputs_never_overwrite_each_other(small_gait, tmp_path, capsys):
    refused(["robustness", small_gait, "-o", tmp_path / "same.png"], capsys, "same path")
    v = tmp_path / "v"
    refused(
        ["validate", small_gait, "--out", v, "--rrd", v / "report.json", "--no-video"],
        capsys,
        "same path",
    )
    refused(
        ["validate", small_gait, "--out", v, "--rrd", v / "x.mp4", "--video", v / "x.mp4"],
        capsys,
        "same path",
    )


# 10. output sets and stale temporaries ---------------------------------------------------------
def _dead_pid():
    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()
    return proc.pid


def test_10_a_new_set_never_sits_beside_an_old_one(tmp_path):
    folder = tmp_path / "run"
    with output_set.OutputSet(folder) as s:
        for name in ("report.json", "run.rrd", "run.mp4"):
            write_text_atomic(s.path(folder / name), f"old {name}")
    assert json.loads((folder / "manifest.json").read_text())["files"] == [
        "report.json",
        "run.rrd",
        "run.mp4",
    ]
    with pytest.raises(RuntimeError), output_set.OutputSet(folder) as s:  # killed half-way
        write_text_atomic(s.path(folder / "report.json"), "new")
        raise RuntimeError("killed")
    assert (folder / "report.json").read_text() == "old report.json"  # the old set, untouched
    with output_set.OutputSet(folder) as s:  # a new run without a video
        write_text_atomic(s.path(folder / "report.json"), "new")
        write_text_atomic(s.path(folder / "run.rrd"), "new")
    assert sorted(p.name for p in folder.iterdir()) == ["manifest.json", "report.json", "run.rrd"]
    assert (folder / "run.rrd").read_text() == "new"
    # a killed run's staging folder is removed by the next run
    stale = folder / f".staging-p{_dead_pid()}-0123abcd"
    stale.mkdir()
    (stale / "report.json").write_text("half")
    with output_set.OutputSet(folder) as s:
        write_text_atomic(s.path(folder / "report.json"), "third")
    assert not stale.exists()


def test_10_a_killed_writes_temporary_is_removed_by_the_next_write(tmp_path):
    target = tmp_path / "big.npz"
    orphan = tmp_path / f".big.p{_dead_pid()}.abcd1234.npz"
    orphan.write_bytes(bytes(1000))
    young = tmp_path / f".big.p{os.getpid()}.abcd1234.npz"  # a live writer's: kept
    young.write_bytes(b"")
    with atomic_path(target) as tmp:
        tmp.write_bytes(b"x")
    assert not orphan.exists() and young.exists()


def test_10_point_files_are_standard_json(tmp_path):
    store = tmp_path / "p"
    store.mkdir()
    sweep.write_point(store, {"key": "abc", "result": {"W": float("nan"), "x": float("inf")}})

    def strict(constant):
        raise ValueError(constant)

    rec = json.loads((store / "abc.json").read_text(), parse_constant=strict)
    assert rec["result"] == {"W": None, "x": None}


def test_validate_json_prints_the_report(small_gait, tmp_path, capsys):
    code, out, err = run(
        [
            "--quiet",
            "validate",
            small_gait,
            "--steps",
            1,
            "--no-video",
            "--no-rrd",
            "--out",
            tmp_path / "v",
            "--json",
        ],
        capsys,
    )
    assert code in (0, 1) and "Traceback" not in err
    report = json.loads(out)
    assert report == json.loads((tmp_path / "v/report.json").read_text())
    assert err == ""  # quiet: no progress on stderr


def test_quiet_keeps_only_the_verdict(small_gait, tmp_path, capsys):
    argv = ["validate", small_gait, "--steps", 1, "--no-video", "--no-rrd"]
    code, loud, _ = run([*argv, "--out", tmp_path / "a"], capsys)
    qcode, quiet, err = run(["--quiet", *argv, "--out", tmp_path / "b"], capsys)
    assert code == qcode
    assert "worst:" in loud and "source" in loud  # the table and its legend
    lines = [line for line in quiet.splitlines() if line.strip()]
    assert lines and ("PASSED" in lines[0] or "FAILED" in lines[0])
    assert all(line.startswith(("failed:", "verdict:")) for line in lines[1:])
    assert lines[-1].startswith("verdict:")


def test_every_option_has_help_and_demo_help_is_not_empty(capsys):
    parser = cli._build_parser()

    def walk(p, path):
        for action in p._actions:
            if action.dest in ("help", "version") or action.help == "==SUPPRESS==":
                continue
            if hasattr(action, "choices") and isinstance(action.choices, dict):
                for name, subp in action.choices.items():
                    yield from walk(subp, f"{path} {name}")
                continue
            yield path, action

    missing = []
    for path, action in walk(parser, "gaitsim"):
        text = action.help or ""
        has_default = action.default not in (None, False, [], "==SUPPRESS==")
        if not text or (has_default and "default" not in text):
            missing.append(f"{path} {'/'.join(action.option_strings) or action.dest}")
    assert not missing, missing
    assert cli.main(["demo", "--help"], out=io.StringIO()) == 0
    assert "Generates the optimal ballistic gait" in capsys.readouterr().out


def test_limits_are_checked_in_the_sweep_api(tmp_path):
    with pytest.raises(GaitsimError, match="arm_amplitude_deg must be a finite value in"):
        sweep.run_sweep(
            "ballistic",
            [[{"params_set": "winter", "L": 0.45, "T": 0.5, "arm_amplitude_deg": np.nan}]],
            out=tmp_path / "b.csv",
            progress=False,
        )
    assert not (tmp_path / "b.csv.points").exists()


def test_a_python_m_gaitsim_run_exits_2_without_traceback(tmp_path):
    t0 = time.monotonic()
    res = subprocess.run(
        [sys.executable, "-m", "gaitsim", "generate", "ballistic", "--arm-amplitude", "1e6"],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert res.returncode == 2 and "Traceback" not in res.stderr
    assert "--arm-amplitude" in res.stderr and "half a turn" in res.stderr
    assert time.monotonic() - t0 < 120


def test_ctrl_c_ends_a_generator_within_seconds_with_exit_130(tmp_path):
    import signal

    # the cyclic multi-start (8 optimisations of about 10 s each) is still running after 4 s;
    # the ballistic generator, now about 2 s, could finish before the signal
    argv = ["generate", "cyclic", "--speed", "1.0", "-o", str(tmp_path / "g.npz")]
    # a terminal's Ctrl-C: the child starts with SIGINT at its default even where this process
    # ignores it (a suite started in the background by a non-interactive shell: `cmd &`)
    proc = subprocess.Popen(
        [sys.executable, "-m", "gaitsim", *argv],
        cwd=tmp_path,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    time.sleep(4.0)  # imports done, the optimisation running
    assert proc.poll() is None
    proc.send_signal(signal.SIGINT)
    try:
        proc.wait(timeout=10)
    finally:
        if proc.poll() is None:
            proc.kill()
    err = proc.stderr.read()
    assert proc.returncode == 130, err
    assert "Traceback" not in err and err.strip().endswith("gaitsim: interrupted")
    assert not (tmp_path / "g.npz").exists()


def test_time_limit_ends_a_generator_with_exit_2(tmp_path, capsys):
    t0 = time.monotonic()
    err = refused(
        ["--time-limit", 1, "generate", "cyclic", "--arms", "bound", "-o", tmp_path / "g.npz"],
        capsys,
        "gaitsim generate ran past its time limit of 1 s",
    )
    assert "--time-limit" in err
    # the default job (8 starts of SLSQP) takes ~40 s: it was cut, not finished (the ballistic
    # generator of this test before now finishes in 0.3 s)
    assert time.monotonic() - t0 < 20
    assert not (tmp_path / "g.npz").exists()


def test_time_limit_fails_a_sweep_point_and_the_sweep_goes_on(tmp_path):
    rows = sweep.run_sweep(
        "arm_period",
        [[{"k": 1.0}, {"k": 2.0}]],
        out=tmp_path / "t.csv",
        progress=False,
        point_time_limit=0.05,
    )
    assert [r["status"] for r in rows] == ["failed", "failed"]
    assert "ran past its time limit of 0.05 s" in rows[0]["error"]
    ok = sweep.run_sweep("arm_period", [[{"k": 1.0}]], out=tmp_path / "u.csv", progress=False)
    assert ok[0]["status"] == "ok"


def test_10_a_validate_rerun_without_video_removes_the_old_video(small_gait, tmp_path, capsys):
    out = tmp_path / "v"
    first = ["validate", small_gait, "--steps", 1, "--out", out]
    code, text, err = run(first, capsys)
    assert code in (0, 1) and "Traceback" not in err, err
    names = sorted(p.name for p in out.iterdir())
    assert "report.json" in names and "manifest.json" in names
    had_video = (out / "run.mp4").exists()
    code, text, err = run([*first, "--no-video", "--no-rrd"], capsys)
    assert code in (0, 1), err
    assert sorted(p.name for p in out.iterdir()) == ["manifest.json", "report.json"]
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["files"] == ["report.json"]
    assert had_video or "no video" in text


def test_1_without_a_push_the_push_step_does_not_matter(gait_file, tmp_path, capsys):
    code, out, err = run(
        ["robustness", gait_file, "--steps", 1, "--push", 0, "-o", tmp_path / "r.json"], capsys
    )
    assert code == 0, err
    report = json.loads((tmp_path / "r.json").read_text())
    assert report["curve"][0]["push_impulse"] == 0.0 and report["steps"] == 1
