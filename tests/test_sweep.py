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
from gaitsim.errors import ModelError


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


def test_a_failing_point_is_recorded_and_the_sweep_goes_on(tmp_path):
    rows = sweep.run_sweep(
        "arm_period",
        [[{"k": 1.0}, {"k": -1.0}, {"k": 3.0}]],
        out=tmp_path / "f.csv",
        progress=False,
    )
    assert [r["status"] for r in rows] == ["ok", "failed", "ok"]
    assert "shoulder spring k must be a finite value >= 0" in rows[1]["error"]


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
    while time.time() < deadline and len(list(store.glob("*.json"))) < 3:
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    points = [p for p in store.glob("*.json") if not p.name.startswith(".")]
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
    after = {
        p.name: json.loads(p.read_text())
        for p in store.glob("*.json")
        if not p.name.startswith(".")
    }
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
