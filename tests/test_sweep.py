"""The sweep executor: resume after kill -9, failures recorded, Dask equals serial."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from gaitsim.app import sweep
from gaitsim.errors import GaitsimError, ModelError


def _strip(rows):
    return [{k: v for k, v in r.items() if k != "wall_time"} for r in rows]


CHAINS = [[{"k": 0.0}, {"k": 2.0}], [{"k": 4.8}], [{"k": 6.0}, {"k": 8.0}]]


def test_dask_in_process_gives_the_rows_of_serial(tmp_path):
    serial = sweep.run_sweep("arm_period", CHAINS, out=tmp_path / "s.csv", progress=False)
    dask = sweep.run_sweep(
        "arm_period",
        CHAINS,
        out=tmp_path / "d.csv",
        executor="dask",
        address="inprocess",
        progress=False,
    )
    assert _strip(serial) == _strip(dask)
    assert [r["k"] for r in serial] == [0.0, 2.0, 4.8, 6.0, 8.0]
    for r in serial:  # the measured period is the physics, eq. (22) the check
        assert r["period"] == pytest.approx(r["formula"], rel=5e-3)
    assert (tmp_path / "s.csv").read_text().splitlines()[0].startswith("k,status,period")


def test_a_point_outside_its_limit_is_refused_before_any_work(tmp_path):
    with pytest.raises(GaitsimError, match=r"k must be a finite value in \[0, 1000\] N\*m/rad"):
        sweep.run_sweep(
            "arm_period",
            [[{"k": 1.0}, {"k": -1.0}, {"k": 3.0}]],
            out=tmp_path / "f.csv",
            progress=False,
        )
    assert not (tmp_path / "f.csv.points").exists()


def test_a_failing_point_is_recorded_and_the_sweep_goes_on(tmp_path):
    # a pendulum amplitude the measurement cannot take (not a limit of the CLI's numbers)
    rows = sweep.run_sweep(
        "arm_period",
        [[{"k": 1.0}, {"k": 2.0, "amplitude": "wide"}, {"k": 3.0}]],
        out=tmp_path / "f.csv",
        progress=False,
    )
    assert [r["status"] for r in rows] == ["ok", "failed", "ok"]
    assert rows[1]["error"].startswith("internal: ValueError")


def test_existing_store_needs_resume(tmp_path):
    sweep.run_sweep("arm_period", [[{"k": 1.0}]], out=tmp_path / "r.csv", progress=False)
    with pytest.raises(ModelError, match="pass --resume"):
        sweep.run_sweep("arm_period", [[{"k": 1.0}]], out=tmp_path / "r.csv", progress=False)
    with pytest.raises(ModelError, match="unknown sweep generator 'nope'"):
        sweep.run_sweep("nope", [], out=tmp_path / "x.csv")


def test_resume_after_kill_9_recomputes_nothing_and_loses_nothing(tmp_path):
    ks = "0:9:1"
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    cmd = [
        sys.executable,
        "-m",
        "gaitsim",
        "sweep",
        "arm-period",
        "--k",
        ks,
        "--executor",
        "serial",
    ]
    store = tmp_path / "k.csv.points"
    proc = subprocess.Popen(
        [*cmd, "-o", str(tmp_path / "k.csv")],
        cwd=tmp_path,
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    deadline = time.time() + 120
    while time.time() < deadline and len(sweep._point_files(store)) < 3:
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    points = sweep._point_files(store)
    before = {p.name: json.loads(p.read_text()) for p in points}  # every stored point is whole
    assert 3 <= len(before) < 10  # killed mid-sweep
    res = subprocess.run(
        [*cmd, "--resume", "-o", str(tmp_path / "k.csv")],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert res.returncode == 0, res.stderr
    after = {p.name: json.loads(p.read_text()) for p in sweep._point_files(store)}
    assert len(after) == 10
    for name, rec in before.items():  # finished points were reused, not recomputed
        assert after[name] == rec
    whole = sweep.run_sweep(
        "arm_period", [[{"k": float(k)}] for k in range(10)], out=tmp_path / "w.csv", progress=False
    )
    resumed = {r["k"]: r for r in _strip(sweep.load_rows(tmp_path / "k.csv"))}
    fresh = {r["k"]: r for r in _strip(whole)}
    assert resumed == fresh
    lines = (tmp_path / "k.csv").read_text().splitlines()
    assert len(lines) == 11  # header + ten rows, none duplicated
    assert Path(tmp_path / "k.csv").exists()


def _processes_naming(text: str) -> list[int]:
    """Pids of the processes whose command line holds ``text`` (Linux /proc)."""
    found = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                cmdline = (entry / "cmdline").read_bytes().replace(b"\0", b" ").decode()
            except OSError:
                continue
            if text in cmdline:
                found.append(int(entry.name))
    return found


@pytest.mark.skipif(not Path("/proc/self/cmdline").exists(), reason="needs Linux /proc")
def test_ctrl_c_ends_a_local_sweep_keeps_its_points_and_resume_recomputes_none(tmp_path):
    out = tmp_path / "ctrlc.csv"
    store = tmp_path / "ctrlc.csv.points"
    cmd = [sys.executable, "-m", "gaitsim", "sweep", "arm-period", "--k", "0:24:1"]
    cmd += ["--executor", "local", "--workers", "2", "-o", str(out)]
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    proc = subprocess.Popen(
        cmd, cwd=tmp_path, env=env, stderr=subprocess.PIPE, text=True,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),  # a terminal's Ctrl-C
    )  # fmt: skip
    deadline = time.time() + 180
    while time.time() < deadline and len(sweep._point_files(store)) < 2:
        time.sleep(0.05)
    proc.send_signal(signal.SIGINT)
    t0 = time.monotonic()
    try:
        proc.wait(timeout=10)  # the bound of issue 20: within 10 s
    finally:
        if proc.poll() is None:
            proc.kill()
    waited = time.monotonic() - t0
    err = proc.stderr.read()
    assert proc.returncode == 130, err
    assert "Traceback" not in err and "interrupted" in err
    assert waited < 10
    time.sleep(0.5)
    assert _processes_naming(str(out)) == []  # no worker left behind
    kept = {p.name: (p.read_bytes(), p.stat().st_mtime_ns) for p in sweep._point_files(store)}
    assert 2 <= len(kept) < 25
    res = subprocess.run(
        [*cmd, "--resume"], cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300
    )
    assert res.returncode == 0, res.stderr
    after = {p.name: (p.read_bytes(), p.stat().st_mtime_ns) for p in sweep._point_files(store)}
    assert len(after) == 25
    for name, before in kept.items():  # every finished point reused as it was: none recomputed
        assert after[name] == before
    assert len(out.read_text().splitlines()) == 26
