"""Hybrid events of imported gaits (`gaitsim.hybrid`): impulsive resets, impacts, take-offs."""

import io

import numpy as np
import pytest
import scipy.io

from gaitsim import dynamics, hybrid, models
from gaitsim.app import cli
from gaitsim.errors import TrajectoryError
from gaitsim.importers import from_columns, import_mat
from gaitsim.trajectory import Cyclic, GaitTrajectory, Phase


def _positions_csv(traj: GaitTrajectory, path) -> None:
    """Writes a gait's positions only (MuJoCo joint names), as another tool would export it."""
    with open(path, "w") as fh:
        fh.write("t," + ",".join(traj.joint_names) + "\n")
        for i in range(traj.n_samples):
            fh.write(",".join(repr(float(v)) for v in [traj.t[i], *traj.qpos[i]]) + "\n")


def _import_args(traj, csv, out, *extra):
    return [
        "import",
        str(csv),
        "--model",
        "aoustin7",
        "--units",
        "rad",
        "--stance",
        "left",
        "--advance-x",
        repr(traj.cyclic.advance_x),
        *extra,
        "-o",
        str(out),
    ]


def test_csv_round_trip_of_the_demo_gait_with_its_reset_validates_10_steps(
    ballistic_gait, tmp_path
):
    traj = ballistic_gait.trajectory
    csv = tmp_path / "g.csv"
    _positions_csv(traj, csv)
    end = float(traj.t[-1])
    out = tmp_path / "g.npz"
    code = cli.main(
        _import_args(traj, csv, out, "--event", f"impulsive_reset:{end!r}"), out=io.StringIO()
    )
    assert code == 0
    imported = GaitTrajectory.load(out)
    (event,) = imported.events
    assert event.kind == "impulsive_reset" and event.contacts == ("right_tip", "left_tip")
    # the reset goes to the relabelled start of the next step, as the generator's does
    assert np.allclose(event.data["qvel_a"], imported.step(1).qvel[0])
    report = io.StringIO()
    argv = ["validate", str(out), "--steps", "10", "--no-rrd", "--no-video"]
    assert cli.main([*argv, "--out", str(tmp_path / "run")], out=report) == 0, report.getvalue()
    assert "10/10 steps" in report.getvalue() and "PASSED" in report.getvalue()


def test_a_cyclic_import_with_a_hidden_velocity_jump_is_refused(ballistic_gait, tmp_path, capsys):
    traj = ballistic_gait.trajectory
    csv = tmp_path / "g.csv"
    _positions_csv(traj, csv)
    code = cli.main(_import_args(traj, csv, tmp_path / "g.npz"), out=io.StringIO())
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1
    assert "jumps by" in err[0] and "--event impulsive_reset:0.5" in err[0]
    assert not (tmp_path / "g.npz").exists()


def _kaddar9_columns():
    from gait_examples import kaddar9_gait

    traj = kaddar9_gait()
    cols = {"t": traj.t, **{n: traj.qpos[:, j] for j, n in enumerate(traj.joint_names)}}
    return traj, cols


def test_an_impact_is_the_rigid_impact_map_at_the_declared_time():
    """Held points of the post-impact velocity do not move (the impact map's defining property)."""
    traj, cols = _kaddar9_columns()
    t_imp = float(traj.t[15])
    phases = (
        Phase(0.0, t_imp, "double_support", ("left_heel", "right_toe")),
        Phase(t_imp, float(traj.t[-1]), "single_support", ("left_heel", "left_toe")),
    )
    out = from_columns(
        cols, model="kaddar9", units="rad", phases=phases, events=[f"impact:{t_imp!r}"]
    )
    (ev,) = out.events
    assert ev.kind == "impact" and ev.contacts == ("left_heel", "left_toe")
    biped = models.load_model("kaddar9")
    after = dynamics.state(biped, out.qpos[15], ev.data["qvel_plus"])
    assert np.max(np.abs(dynamics.contact_velocity(biped, after, ev.contacts))) < 1e-9
    assert not np.allclose(ev.data["qvel_plus"], ev.data["qvel_minus"])


def test_mat_files_declare_events_in_an_events_variable(ballistic_gait, tmp_path):
    traj = ballistic_gait.trajectory
    mat = {"t": traj.t, **{n: traj.qpos[:, j] for j, n in enumerate(traj.joint_names)}}
    mat["units"] = "rad"
    mat["events"] = "impulsive_reset:0.5; takeoff:0.5:left_tip"
    path = tmp_path / "g.mat"
    scipy.io.savemat(path, mat)
    out = import_mat(path, model="aoustin7", cyclic=Cyclic(advance_x=traj.cyclic.advance_x))
    assert [e.kind for e in out.events] == ["impulsive_reset", "takeoff"]
    assert np.allclose(out.events[0].data["qvel_a"], out.step(1).qvel[0])
    assert out.provenance.parameters["events"] == ("impulsive_reset:0.5", "takeoff:0.5:left_tip")


@pytest.mark.parametrize(
    ("spec", "message"),
    [
        ("reset:0.5", "event kind must be one of"),
        ("impact", "event must be KIND:T"),
        ("impact:abc", "event time must be a number in s, got 'abc'"),
        ("impact:nan", "event time must be finite"),
        ("takeoff:0.1:", r"event sites must be SITE\[,SITE\.\.\.\], got ''"),
    ],
)
def test_bad_event_specs_name_what_is_wrong(spec, message):
    with pytest.raises(TrajectoryError, match=message):
        hybrid.parse_event(spec)


def test_events_outside_the_gait_or_off_its_samples_are_refused():
    _, cols = _kaddar9_columns()
    with pytest.raises(TrajectoryError, match="lies outside the gait"):
        from_columns(cols, model="kaddar9", units="rad", events=["impact:9"])
    with pytest.raises(TrajectoryError, match="must fall on a sample of the gait"):
        from_columns(cols, model="kaddar9", units="rad", events=["impact:0.0123"])
    with pytest.raises(TrajectoryError, match="needs a cyclic gait"):
        from_columns(cols, model="kaddar9", units="rad", events=["impulsive_reset:0.6"])


def test_the_readme_example_csv_imports_with_its_event(tmp_path, capsys):
    """The shipped example and the README's command (its validation is the round-trip test)."""
    from conftest import REPO

    csv = REPO / "examples" / "aoustin7_ballistic.csv"
    base = ["import", str(csv), "--model", "aoustin7", "--advance-x", "0.45"]
    assert cli.main([*base, "-o", str(tmp_path / "x.npz")], out=io.StringIO()) == 2
    assert "right_knee jumps by" in capsys.readouterr().err
    out = tmp_path / "g.npz"
    argv = [*base, "--event", "impulsive_reset:0.5", "-o", str(out)]
    assert cli.main(argv, out=io.StringIO()) == 0
    traj = GaitTrajectory.load(out)
    assert traj.n_samples == 501 and [e.kind for e in traj.events] == ["impulsive_reset"]
