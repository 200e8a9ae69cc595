"""Importers (CSV, MATLAB .mat) and the ``gaitsim import`` / ``gaitsim inspect`` commands."""

import io
import subprocess
import sys

import numpy as np
import pytest
import scipy.io
from gait_examples import aoustin7_gait, kaddar9_gait

import gaitsim
from gaitsim import models
from gaitsim.app import cli
from gaitsim.errors import TrajectoryError
from gaitsim.importers import from_columns, import_csv, import_file, import_mat
from gaitsim.trajectory import Cyclic, GaitTrajectory, Phase


def _write_csv(path, columns: dict, *, head: str = "") -> None:
    names = list(columns)
    rows = np.column_stack([columns[n] for n in names])
    lines = [head + ",".join(names)] + [",".join(repr(float(v)) for v in row) for row in rows]
    path.write_text("\n".join(lines) + "\n")


def _joint_columns(traj, *, velocities=True, accelerations=True, ctrl=True):
    cols = {"t": traj.t}
    cols.update({j: traj.qpos[:, i] for i, j in enumerate(traj.joint_names)})
    if velocities:
        cols.update({f"{j}_dot": traj.qvel[:, i] for i, j in enumerate(traj.joint_names)})
    if accelerations:
        cols.update({f"{j}_ddot": traj.qacc[:, i] for i, j in enumerate(traj.joint_names)})
    if ctrl:
        cols.update({f"ctrl_{a}": traj.ctrl[:, i] for i, a in enumerate(traj.actuator_names)})
    return cols


def _paper_columns(traj, biped, *, stance, deg, velocities=False):
    x = biped.to_paper(traj.qpos, stance=stance)
    xd = biped.coordinates.velocity_to_paper(traj.qvel, stance=stance)
    angle = np.array([t not in ("hip_x", "hip_z") for t in biped.coordinates.targets])
    scale = np.where(angle, 180 / np.pi if deg else 1.0, 1.0)
    cols = {"t": traj.t}
    cols.update({n: x[:, i] * scale[i] for i, n in enumerate(biped.coordinates.names)})
    if velocities:
        cols.update(
            {f"{n}_dot": xd[:, i] * scale[i] for i, n in enumerate(biped.coordinates.names)}
        )
    return cols


@pytest.fixture(scope="module")
def aoustin():
    return aoustin7_gait(n=201)


def test_csv_with_joint_names_is_exact(aoustin, tmp_path):
    path = tmp_path / "gait.csv"
    _write_csv(path, _joint_columns(aoustin), head="# units: rad\n")
    traj = import_csv(path, model="aoustin7", phases=aoustin.phases, events=aoustin.events)
    for key in ("t", "qpos", "qvel", "qacc", "ctrl"):
        assert np.array_equal(getattr(traj, key), getattr(aoustin, key)), key
    record = traj.provenance.parameters
    assert traj.provenance.generator == "import_csv"
    assert record["source"] == "gait.csv" and record["coordinates"] == "mujoco"
    assert (
        record["qvel"] == "columns" and record["qacc"] == "columns" and record["ctrl"] == "columns"
    )
    assert record["phases"] == "declared"


def test_csv_paper_coordinates_in_degrees(aoustin, tmp_path):
    biped = models.load_model("aoustin7")
    for stance in ("left", "right"):
        path = tmp_path / f"{stance}.csv"
        cols = _paper_columns(aoustin, biped, stance=stance, deg=True, velocities=True)
        _write_csv(path, cols, head=f"# units: deg\n# stance: {stance}\n")
        traj = import_csv(path, model="aoustin7")
        assert np.allclose(traj.qpos, aoustin.qpos, atol=1e-12, rtol=0)
        assert np.allclose(traj.qvel, aoustin.qvel, atol=1e-11, rtol=0)
        assert traj.provenance.parameters["coordinates"] == "paper"
        assert traj.provenance.parameters["stance"] == stance
        # default schedule: one single-support phase on the stance foot
        assert traj.phases == (Phase(0.0, 0.5, "single_support", (f"{stance}_tip",)),)


def test_finite_differences_match_the_analytic_motion(aoustin, tmp_path):
    path = tmp_path / "q.csv"
    _write_csv(path, _joint_columns(aoustin, velocities=False, accelerations=False, ctrl=False))
    traj = import_csv(path, model="aoustin7", units="rad")
    # second order on h = 2.5 ms: error ~ h^2 |q'''| / 6 inside, larger at the one-sided ends
    assert np.abs(traj.qvel - aoustin.qvel).max() < 2e-3
    assert np.abs(traj.qacc - aoustin.qacc)[2:-2].max() < 0.1
    assert "finite differences" in traj.provenance.parameters["qvel"]
    assert "finite differences" in traj.provenance.parameters["qacc"]
    assert traj.provenance.parameters["ctrl"].startswith("zeros")
    assert not traj.ctrl.any()


def test_csv_format_details(tmp_path):
    """BOM, blank lines, comments, spaces and quoted names are accepted."""
    traj = aoustin7_gait(n=5)
    cols = _joint_columns(traj, accelerations=False, ctrl=False)
    names = list(cols)
    rows = np.column_stack([cols[n] for n in names])
    text = "\ufeff# exported by a solver\n# UNITS : rad\n\n" + ", ".join(f'"{n}"' for n in names)
    text += "\n" + "\n".join(" , ".join(repr(float(v)) for v in r) + "\n# note" for r in rows)
    path = tmp_path / "g.csv"
    path.write_text(text, encoding="utf-8")
    out = import_csv(path, model="aoustin7")
    assert np.array_equal(out.qpos, traj.qpos) and np.array_equal(out.qvel, traj.qvel)


def test_declarations_must_agree(tmp_path):
    traj = aoustin7_gait(n=5)
    path = tmp_path / "g.csv"
    _write_csv(path, _joint_columns(traj), head="# units: deg\n")
    with pytest.raises(
        TrajectoryError,
        match=r"g\.csv: units: the argument says 'rad' but the file declares 'deg' "
        r"\('# units:' line\)$",
    ):
        import_csv(path, model="aoustin7", units="rad")
    assert import_csv(path, model="aoustin7", units="deg").provenance.parameters["units"] == "deg"


def test_mat_variables(tmp_path):
    kaddar = kaddar9_gait()
    biped = models.load_model("kaddar9", arms="passive", k=4.8)
    cols = _paper_columns(kaddar, biped, stance="left", deg=False, velocities=True)
    path = tmp_path / "gait.mat"
    scipy.io.savemat(path, {**cols, "units": "rad", "stance": "left"})  # row vectors (1, N)
    traj = import_mat(
        path,
        model="kaddar9",
        variant={"arms": "passive", "k": "4.8"},
        phases=kaddar.phases,
        # the synthetic motion's velocity jumps into the next step: an impact must be declared
        events=["impact:0.6:left_heel,left_toe,right_heel"],
        cyclic=Cyclic(advance_x=0.5),
    )
    assert dict(traj.variant) == {"arms": "passive", "k": 4.8}
    assert np.allclose(traj.qpos, kaddar.qpos, atol=1e-12, rtol=0)
    assert np.allclose(traj.qvel, kaddar.qvel, atol=1e-12, rtol=0)
    assert traj.provenance.generator == "import_mat"
    assert traj.provenance.parameters["format"] == "mat"
    # column vectors (N, 1) and v4 files read the same
    scipy.io.savemat(path, {**{k: v[:, None] for k, v in cols.items()}}, format="4")
    again = import_mat(
        path,
        model="kaddar9",
        variant={"arms": "passive", "k": 4.8},
        units="rad",
        stance="left",
        phases=kaddar.phases,
    )
    assert np.array_equal(again.qpos, traj.qpos)


def test_from_columns(aoustin):
    traj = from_columns(_joint_columns(aoustin), model="aoustin7", units="rad")
    assert np.array_equal(traj.qpos, aoustin.qpos)
    with pytest.raises(TrajectoryError, match=r"column 'rootx' must be a 1-D real numeric array"):
        from_columns({"t": aoustin.t, "rootx": ["a"] * 201}, model="aoustin7", units="rad")


def test_import_file_dispatch(tmp_path):
    with pytest.raises(TrajectoryError, match=r"unsupported file type '\.xlsx'; gaitsim imports"):
        import_file(tmp_path / "gait.xlsx", model="aoustin7")
    with pytest.raises(TrajectoryError, match=r"nope\.csv: file not found$"):
        import_file(tmp_path / "nope.csv", model="aoustin7")
    with pytest.raises(TrajectoryError, match=r"nope\.mat: file not found$"):
        import_file(tmp_path / "nope.mat", model="aoustin7")


def test_import_unknown_model_and_variant(tmp_path):
    path = tmp_path / "g.csv"
    _write_csv(path, _joint_columns(aoustin7_gait(n=5)), head="# units: rad\n")
    with pytest.raises(TrajectoryError, match=r"g\.csv: model: unknown model 'hydroid'"):
        import_csv(path, model="hydroid")
    with pytest.raises(TrajectoryError, match=r"g\.csv: variant: unknown params_set 'x'"):
        import_csv(path, model="aoustin7", variant={"params_set": "x"})


# --- CLI ----------------------------------------------------------------------------------------
def test_cli_import_then_inspect(tmp_path, capsys):
    kaddar = kaddar9_gait()
    biped = models.load_model("kaddar9", arms="passive", k=4.8)
    src = tmp_path / "gait.csv"
    _write_csv(src, _paper_columns(kaddar, biped, stance="left", deg=True), head="# units: deg\n")
    out_path = tmp_path / "gait.npz"
    out = io.StringIO()
    code = cli.main(
        [
            "import",
            str(src),
            "--model",
            "kaddar9",
            "--variant",
            "arms=passive",
            "--variant",
            "k=4.8",
            "--stance",
            "left",
            "--phase",
            "double_support:0:0.15:left_heel,right_toe",
            "--phase",
            "single_support:0.15:0.6:left_heel,left_toe",
            "--advance-x",
            "0.5",
            "--event",
            "impact:0.6:left_heel,left_toe,right_heel",
            "-o",
            str(out_path),
        ],
        out=out,
    )
    assert code == 0, capsys.readouterr().err
    assert out.getvalue().startswith(f"wrote {out_path}: kaddar9, 61 samples over 0.6 s")
    traj = GaitTrajectory.load(out_path)
    assert traj.phases == kaddar.phases and traj.cyclic == Cyclic(advance_x=0.5)
    assert np.allclose(traj.qpos, kaddar.qpos, atol=1e-12)

    out = io.StringIO()
    assert cli.main(["inspect", str(out_path)], out=out) == 0
    text = out.getvalue()
    for token in [
        "kaddar9 (arms=passive,k=4.8)",
        "61 over t = [0, 0.6] s, duration 0.6 s",
        "qpos/qvel/qacc (61, 11), ctrl (61, 6)",
        "double_support  [0, 0.15] s  left_heel, right_toe",
        "single_support  [0.15, 0.6] s  left_heel, left_toe",
        "mirror left/right, advance_x 0.5 m per step",
        f"import_csv (gaitsim {gaitsim.__version__}, MuJoCo",
        '"units": "deg"',
        "finite differences",
    ]:
        assert token in text, token


def test_cli_inspect_shows_events_and_costs(tmp_path):
    path = aoustin7_gait().save(tmp_path / "a.npz")
    out = io.StringIO()
    assert cli.main(["inspect", str(path)], out=out) == 0
    text = out.getvalue()
    assert "impulsive_reset t = 0.5 s  right_tip, left_tip  [qvel_minus (9,)" in text
    assert "costs       W=152.25, C_Gamma=0" in text
    assert '"status": "converged"' in text and "forces      left_tip" in text


def test_cli_bad_phase_option(tmp_path, capsys):
    src = tmp_path / "g.csv"
    _write_csv(src, _joint_columns(aoustin7_gait(n=5)), head="# units: rad\n")
    code = cli.main(
        ["import", str(src), "--model", "aoustin7", "--phase", "single:0:1", "-o", "x.npz"]
    )
    assert code == 2
    assert capsys.readouterr().err == (
        "gaitsim: error: --phase must be KIND:T0:T1:SITE[,SITE...], got 'single:0:1'\n"
    )


def test_cli_subprocess_import_error_has_no_traceback(tmp_path):
    src = tmp_path / "g.csv"
    src.write_text("t,q1\n0,1\n")
    res = subprocess.run(
        [
            sys.executable,
            "-m",
            "gaitsim",
            "import",
            str(src),
            "--model",
            "aoustin7",
            "-o",
            str(tmp_path / "o.npz"),
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert res.returncode == 2 and "Traceback" not in res.stderr
    assert res.stderr.splitlines() == [
        f"gaitsim: error: {src}: units are not declared: pass units='rad' or 'deg' (CLI: --units),"
        " or declare them in the file ('# units: deg' before the CSV header, a 'units' char"
        " variable in .mat)"
    ]
    assert not (tmp_path / "o.npz").exists()


@pytest.mark.filterwarnings("error")
def test_overflowing_finite_differences_are_reported_without_warnings():
    biped = models.load_model("aoustin7")
    cols = {"t": np.array([0.0, 1e-300, 2e-300, 1.0])}
    cols.update({j: np.array([0.0, 1e300, -1e300, 0.0]) for j in biped.joint_names})
    with pytest.raises(
        TrajectoryError,
        match=r"qvel from finite differences \(numpy\.gradient, second order\) of qpos is not "
        r"finite: the columns hold values or time steps outside floating-point range",
    ):
        from_columns(cols, model="aoustin7", units="rad")
