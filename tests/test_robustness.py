"""Robustness in physics: perturbed replays of the ballistic gait."""

import json

import numpy as np
import pytest

import replay
from gaitsim.app import cli
from gaitsim.errors import TrajectoryError
from replay import robustness
from replay.perturb import Perturbation


def test_zero_perturbation_is_the_plain_replay_bit_for_bit(ballistic_gait):
    traj = ballistic_gait.trajectory
    plain = replay.replay(traj, steps=2)
    same = replay.replay(traj, steps=2, perturbation=Perturbation())
    assert np.array_equal(plain.qpos, same.qpos) and np.array_equal(plain.ctrl, same.ctrl)
    assert np.array_equal(plain.contact_forces["left"], same.contact_forces["left"])


def test_a_larger_push_never_increases_survival(ballistic_gait):
    report = robustness.robustness(
        ballistic_gait.trajectory, steps=3, pushes=[0.0, 20.0, 80.0], n=1, workers=1
    )
    rates = [c["survival_rate"] for c in report["curve"]]
    assert rates[0] == 1.0 and rates[-1] == 0.0
    assert all(b <= a for a, b in zip(rates, rates[1:], strict=False))
    assert report["largest_push_survived"] == 20.0
    steps = [c["mean_steps_survived"] for c in report["curve"]]
    assert steps[-1] < 3


def test_model_perturbations_reach_the_simulation_not_the_controller(ballistic_gait):
    heavy = replay.replay(
        ballistic_gait.trajectory, steps=1, perturbation=Perturbation(mass_scale=1.1)
    )
    plain = replay.replay(ballistic_gait.trajectory, steps=1)
    # 10 % heavier links: the stance foot carries about 10 % more
    ratio = (
        heavy.contact_forces["left"][100:300, 1].mean()
        / plain.contact_forces["left"][100:300, 1].mean()
    )
    assert ratio == pytest.approx(1.1, abs=0.03)
    with pytest.raises(TrajectoryError, match="mass_scale must be a finite value > 0, got -1"):
        Perturbation(mass_scale=-1)


def test_cli_writes_the_report_and_the_plot(ballistic_gait, tmp_path):
    gait = ballistic_gait.trajectory.save(tmp_path / "gait.npz")
    out = tmp_path / "rob.json"
    code = cli.main(
        [
            "robustness",
            str(gait),
            "--steps",
            "2",
            "--push",
            "0,30",
            "--workers",
            "1",
            "-o",
            str(out),
        ]
    )
    assert code == 0
    data = json.loads(out.read_text())
    assert [c["push_impulse"] for c in data["curve"]] == [0.0, 30.0]
    assert (tmp_path / "rob.png").stat().st_size > 1000
