"""The simulation's contact as a replay option (`ReplayOptions.timestep`, ``contact_timeconst``):
a verdict that changes with the contact's stiffness is the soft contact's, not the gait's."""

from __future__ import annotations

import io

import numpy as np
import pytest

import replay
from gaitsim import models
from gaitsim.app import cli
from gaitsim.errors import TrajectoryError


def _sinkage(result) -> float:
    """The median depth of the lowest contact point below the floor over the run, m."""
    z = np.min([p[:, 1] for p in result.contact_points.values()], axis=0)
    return float(-np.median(z))


def test_a_stiffer_contact_sinks_less_and_the_step_does_not_set_the_sinkage(committed_optimum):
    """One step of the active optimum at 0.6 m/s: halving MuJoCo's contact time constant
    (0.02 -> 0.01 s) cuts the stance feet's sinkage by more than 2.5 (2.07 -> 0.65 mm); at a
    given time constant, halving the physics step changes it by less than 10 %."""
    gait = committed_optimum("active", 0.6)

    def run(tc, dt):
        res = replay.replay(gait, options=replay.ReplayOptions(
            steps=1, contact_timeconst=tc, timestep=dt))  # fmt: skip
        assert (res.options.contact_timeconst, res.options.timestep) == (tc, dt)
        return _sinkage(res)

    soft, stiff, stiff_coarse = run(0.02, 0.001), run(0.01, 0.0005), run(0.01, 0.001)
    assert soft > 2.5 * stiff > 0
    assert abs(stiff_coarse - stiff) < 0.1 * stiff


def test_the_model_contact_is_the_replay_default(committed_optimum):
    """Without options the replay runs the model's contact, and its report says which."""
    gait = committed_optimum("active", 0.6)
    m = models.load_model("kaddar9").model
    res = replay.replay(gait, options=replay.ReplayOptions(steps=1))
    opts = res.report()["options"]
    assert (opts["timestep"], opts["contact_timeconst"]) == (0.0005, 0.01)
    assert opts["timestep"] == m.opt.timestep and opts["contact_timeconst"] == m.geom_solref[0, 0]


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"timestep": 0.0}, r"^timestep must be a finite value > 0 s, got 0.0$"),
        ({"contact_timeconst": float("nan")}, r"^contact_timeconst must be a finite value > 0"),
        ({"timestep": True}, r"^timestep must be a finite value > 0 s, got True$"),
    ],
)
def test_bad_contact_options_are_refused(kwargs, message):
    with pytest.raises(TrajectoryError, match=message):
        replay.ReplayOptions(**kwargs)


def test_a_contact_stiffer_than_two_steps_is_refused_before_the_replay(
    committed_optimum, tmp_path, capsys
):
    """MuJoCo silently clamps a time constant below two physics steps: refused, named, and from
    the CLI one line with exit code 2, nothing written."""
    gait = committed_optimum("active", 0.6)
    with pytest.raises(TrajectoryError, match=r"^contact_timeconst must be >= 2 x timestep = "):
        replay.replay(gait, options=replay.ReplayOptions(steps=1, contact_timeconst=0.0009))
    path = gait.save(tmp_path / "gait.npz")
    out = io.StringIO()
    args = ["validate", str(path), "--steps", "1", "--timestep", "0.001",
            "--contact-timeconst", "0.0015", "--out", str(tmp_path / "o")]  # fmt: skip
    assert cli.main(args, out=out) == 2
    text = (out.getvalue() + capsys.readouterr().err).strip()
    assert "contact_timeconst must be >= 2 x timestep = 0.002 s" in text
    assert len(text.splitlines()) == 1 and "Traceback" not in text
    assert not (tmp_path / "o").exists() or not any((tmp_path / "o").iterdir())
