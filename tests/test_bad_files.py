"""Malformed files: each is rejected with one pinned line, by the library and by the CLI.

Warnings count as failures here: the CLI promises exactly one line on stderr.

The corpus lives in ``tests/testdata/bad/`` (written by ``tests/testdata/make_bad_files.py``).
Property-based tests corrupt a valid file at random (byte flips, truncations, array
replacements, header edits) and check that loading either succeeds with a valid trajectory or
raises `TrajectoryError` with a one-line message, never anything else.
"""

import copy
import importlib.util
import io
import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from gait_examples import aoustin7_gait
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from gaitsim.app import cli
from gaitsim.errors import TrajectoryError
from gaitsim.importers import import_file
from gaitsim.trajectory import GaitTrajectory

pytestmark = pytest.mark.filterwarnings("error")

DATA = Path(__file__).resolve().parent / "testdata"
BAD = DATA / "bad"
MODEL = "aoustin7"  # CSV and .mat files of the corpus are imported for this model

# file name -> the message after "<path>: " (a string: exact; a pattern: full match)
EXPECTED = {
    "actuator_names.npz": (
        "header actuator_names must equal the ctrl order of model 'aoustin7' "
        "['left_hip', 'left_knee', 'right_hip', 'right_knee', 'left_shoulder', "
        "'right_shoulder'], got ['right_shoulder', 'left_shoulder', 'right_knee', "
        "'right_hip', 'left_knee', 'left_hip']"
    ),
    "bad_variant.npz": (
        "variant: unknown params_set 'metric' for 'aoustin7'; available: ['winter', "
        "'printed', 'decimal']"
    ),
    "crc_error.npz": re.compile(
        "array 'qpos' is unreadable \\(BadZipFile: Bad CRC-32 for file 'qpos\\.npy'\\)"
    ),
    "csv_bad_stance.csv": "stance must be one of ['left', 'right'], got 'middle'",
    "csv_bad_units.csv": "units must be one of ['rad', 'deg'], got 'grad'",
    "csv_column_count.csv": "line 5 has 11 fields, the header has 10",
    "csv_duplicate_column.csv": "header line 2 names column 'rootx' twice",
    "csv_empty.csv": "has no header line; expected a line of column names such as t,q1,...",
    "csv_header_only.csv": "has no data lines after the header",
    "csv_latin1.csv": re.compile("is not UTF-8 text \\(.+ at byte 5\\); save the CSV as UTF-8"),
    "csv_missing_coordinate.csv": (
        "missing columns for model 'aoustin7': ['right_shoulder'] (positions of every "
        "coordinate ['rootx', 'rootz', 'rooty', 'left_hip', 'left_knee', 'right_hip', "
        "'right_knee', 'left_shoulder', 'right_shoulder'] are required)"
    ),
    "csv_mixed_names.csv": (
        "columns mix MuJoCo joint names ['left_hip', 'left_knee', 'left_shoulder', "
        "'right_hip', 'right_knee', 'rootx', 'rooty', 'rootz'] and paper coordinates "
        "['q7']; use one naming for every coordinate"
    ),
    "csv_nan.csv": "column 'left_hip' must be finite, got nan at line 5",
    "csv_no_t.csv": "missing column 't' (sample times, s)",
    "csv_no_units.csv": (
        "units are not declared: pass units='rad' or 'deg' (CLI: --units), or declare "
        "them in the file ('# units: deg' before the CSV header, a 'units' char variable "
        "in .mat)"
    ),
    "csv_non_numeric.csv": "line 4, column 'rootz': cannot read 'abc' as a number",
    "csv_one_sample.csv": "column 't' must have at least 2 samples, got 1",
    "csv_paper_no_stance.csv": (
        "paper coordinates need a stance leg: pass stance='left' or 'right' (CLI: "
        "--stance), or declare it in the file ('# stance: left', a 'stance' char "
        "variable in .mat)"
    ),
    "csv_partial_velocity.csv": (
        "velocity columns must be given for every coordinate or none; missing "
        "['left_hip_dot', 'left_knee_dot', 'right_hip_dot', 'right_knee_dot', "
        "'left_shoulder_dot', 'right_shoulder_dot']"
    ),
    "csv_t_not_increasing.csv": (
        "column 't' must be strictly increasing, got 0.2 at line 7 after "
        "0.30000000000000004 at line 6"
    ),
    "csv_two_samples.csv": (
        "finite differences need at least 3 samples, got 2; give velocity and "
        "acceleration columns ('<name>_dot', '<name>_ddot')"
    ),
    "csv_unknown_coordinate.csv": (
        "unknown column 'q8' for model 'aoustin7'; expected 't', the MuJoCo joints "
        "['rootx', 'rootz', 'rooty', 'left_hip', 'left_knee', 'right_hip', 'right_knee', "
        "'left_shoulder', 'right_shoulder'] or the paper coordinates ['x', 'y', 'q1', "
        "'q2', 'q3', 'q4', 'q5', 'q6', 'q7'] (velocities '<name>_dot', accelerations "
        "'<name>_ddot', torques 'ctrl_<actuator>')"
    ),
    "ctrl_inf.npz": "ctrl must be finite, got inf at sample 2, column 'left_knee' (1 non-finite)",
    "ctrl_nu.npz": "ctrl must have 6 columns (nu) for model 'aoustin7', got 8",
    "cyclic_bad.npz": "Cyclic.mirror must be True or False, got 'yes'",
    "empty.npz": "file is empty, expected an .npz trajectory archive",
    "event_data_missing.npz": "missing array 'event/0/I_plus' (declared by the header)",
    "event_data_shape.npz": (
        "events[0].data['qvel_plus'] must have shape (9,) (nv) for model 'aoustin7', got (8,)"
    ),
    "event_impulse_site.npz": (
        "events[0].data['impulse_left_heel'] has unknown contact site 'left_heel' for "
        "model 'aoustin7'; available: ['left_tip', 'right_tip']"
    ),
    "event_kind.npz": (
        "header events[0]: Event.kind must be one of ['impulsive_reset', 'impact', "
        "'takeoff'], got 'landing'"
    ),
    "event_outside.npz": "events[0].t must lie in [t[0], t[-1]] = [0.0, 0.5], got 0.6",
    "event_unknown_site.npz": (
        "events[0].contacts has unknown contact site 'left_toe' for model 'aoustin7'; "
        "available: ['left_tip', 'right_tip']"
    ),
    "extra_array.npz": (  # refused from the zip directory, before the member is decompressed
        "archive member 'notes.npy' is not part of a gaitsim trajectory (expected header, t,"
        " qpos, qvel, qacc, ctrl, contact_force/SITE, event/I/KEY)"
    ),
    "force_shape.npz": (
        "contact_forces['left_tip'] must have shape (N, 2) = (6, 2) [tangential x, "
        "normal z], got (6, 3)"
    ),
    "force_unknown_site.npz": (
        "contact_forces has unknown contact site 'left_heel' for model 'aoustin7'; "
        "available: ['left_tip', 'right_tip']"
    ),
    "header_bad_json.npz": (
        "header is not valid JSON (Unterminated string starting at: line 1 column 34)"
    ),
    "header_float.npz": (
        "header must be a 1-D uint8 array of UTF-8 JSON, got dtype float64 shape (4,)"
    ),
    "header_list.npz": "header must be a JSON object, got list",
    "header_missing_key.npz": (
        "header is missing key 'phases'; expected ['schema', 'schema_version', 'model', "
        "'variant', 'joint_names', 'actuator_names', 'phases', 'events', "
        "'contact_force_sites', 'cyclic', 'provenance']"
    ),
    "header_nan.npz": "header is not valid JSON: NaN is not allowed",
    "header_not_utf8.npz": "header is not UTF-8 text (invalid start byte at byte 12)",
    "header_unknown_key.npz": (
        "header has unknown key 'comment'; expected ['schema', 'schema_version', "
        "'model', 'variant', 'joint_names', 'actuator_names', 'phases', 'events', "
        "'contact_force_sites', 'cyclic', 'provenance']"
    ),
    "huge_shape.npz": (
        "array 't' declares shape (1000000000, 9) of float64 (72000000000 bytes) but its "
        "archive member holds 144 bytes"
    ),
    "joint_order.npz": (
        "joint_names must equal the qpos order of model 'aoustin7' ['rootx', 'rootz', "
        "'rooty', 'left_hip', 'left_knee', 'right_hip', 'right_knee', 'left_shoulder', "
        "'right_shoulder'], got ['rootx', 'rootz', 'rooty', 'right_hip', 'left_knee', "
        "'left_hip', 'right_knee', 'left_shoulder', 'right_shoulder']"
    ),
    "mat_bad_tag.mat": (
        "is a corrupt MATLAB .mat file: bad small data element at byte 1336"
    ),  # scipy 1.17's loadmat segfaults on it
    "mat_cell.mat": (
        "variable 'notes' is a cell array; "
        "only real numeric vectors are read: save each coordinate as its own numeric variable"
    ),
    "mat_complex.mat": "variable 'left_hip' is complex; expected real values",
    "mat_complex_flag.mat": "variable 'rootz' is complex; expected real values",  # segfaults too
    "mat_inf.mat": "variable 'rootz' must be finite, got inf at sample 3",
    "mat_length.mat": "variable 'right_hip' has 5 samples, 't' has 6",
    "mat_matrix.mat": "variable 'left_knee' must be a vector of N samples, got shape (6, 2)",
    "mat_no_units.mat": (
        "units are not declared: pass units='rad' or 'deg' (CLI: --units), or declare "
        "them in the file ('# units: deg' before the CSV header, a 'units' char variable "
        "in .mat)"
    ),
    "mat_sparse.mat": (
        "variable 'rooty' is a sparse matrix; "
        "only real numeric vectors are read: save each coordinate as its own numeric variable"
    ),
    "mat_struct.mat": (
        "variable 'gait' is a struct; "
        "only real numeric vectors are read: save each coordinate as its own numeric variable"
    ),
    "mat_text.mat": re.compile("is not a MATLAB \\.mat file \\(\\w+: .+\\)"),
    "mat_text_variable.mat": (
        "variable 'author' is text; only 'units', 'stance' and 'events' may be text"
    ),
    "mat_truncated.mat": (
        "is a corrupt MATLAB .mat file: the element at byte 568 declares 104 bytes, 96 remain"
    ),
    "mat_unknown_variable.mat": (
        "unknown variable 'q_extra' for model 'aoustin7'; expected 't', the MuJoCo "
        "joints ['rootx', 'rootz', 'rooty', 'left_hip', 'left_knee', 'right_hip', "
        "'right_knee', 'left_shoulder', 'right_shoulder'] or the paper coordinates ['x', "
        "'y', 'q1', 'q2', 'q3', 'q4', 'q5', 'q6', 'q7'] (velocities '<name>_dot', "
        "accelerations '<name>_ddot', torques 'ctrl_<actuator>')"
    ),
    "mat_v73.mat": (
        "is a MATLAB v7.3 (HDF5) file, which scipy.io.loadmat cannot read; save it as v7 "
        "in MATLAB: save(FILE, ..., '-v7')"
    ),
    "missing_array.npz": "missing array 'qacc'",
    "missing_header.npz": (
        "has no 'header' array, so it is not a gaitsim trajectory file (expected a JSON "
        "header with schema 'gaitsim.trajectory')"
    ),
    "no_phases.npz": "phases must not be empty; expected a schedule covering t = [0.0, 0.5]",
    "not_npy_member.npz": "archive member 'notes.txt' is not an .npy array",
    "object_array.npz": (
        "array 'qpos' holds Python objects (dtype object); trajectory files hold only "
        "numeric arrays and are never unpickled"
    ),
    "phase_both_feet.npz": (
        "phases[0] is single_support, so its contacts must be on one foot, got "
        "['left_tip', 'right_tip'] on both"
    ),
    "phase_gap.npz": (
        "phases[1].t0 must equal phases[0].t1 = 0.2 (no gap or overlap), got 0.3 (gap)"
    ),
    "phase_kind.npz": (
        "header phases[0]: Phase.kind must be one of ['single_support', "
        "'double_support'], got 'flight'"
    ),
    "phase_late_start.npz": "phases[0].t0 must equal t[0] = 0.0, got 0.1",
    "phase_overlap.npz": (
        "phases[1].t0 must equal phases[0].t1 = 0.3 (no gap or overlap), got 0.2 (overlap)"
    ),
    "phase_reversed.npz": "header phases[0]: Phase.t1 must be greater than t0 = 0.5, got 0.0",
    "phase_short.npz": "phases[0].t1 must equal t[-1] = 0.5, got 0.4",
    "phase_unknown_site.npz": (
        "phases[0].contacts has unknown contact site 'left_heel' for model 'aoustin7'; "
        "available: ['left_tip', 'right_tip']"
    ),
    "pickle.npz": (
        "is not an .npz (zip) archive: starts with b'\\x80\\x04\\x95c', expected b'PK\\x03\\x04'"
    ),
    "pickle_payload.npz": (
        "array 'ctrl' holds Python objects (dtype object); trajectory files hold only "
        "numeric arrays and are never unpickled"
    ),
    "provenance_cost.npz": "provenance.costs['W'] must be a finite number, got 'cheap'",
    "qacc_nan.npz": "qacc must be finite, got nan at sample 3, column 'left_knee' (1 non-finite)",
    "qpos_columns.npz": "qpos must have 9 columns (nq) for model 'aoustin7', got 8",
    "qpos_int.npz": "array 'qpos' must be float64, got int64",
    "qvel_rows.npz": "qvel must have 6 rows (one per sample of t), got 5",
    "schema_version_2.npz": "header schema_version must be 1, got 2; upgrade gaitsim to read it",
    "single_npy.npz": "is a single .npy array, expected an .npz trajectory archive",
    "t_2d.npz": "t must be a 1-D array (N,), got shape (2, 3)",
    "t_repeated.npz": "t must be strictly increasing, got t[3] = 0.2 <= t[2] = 0.2",
    "text.npz": "is not an .npz (zip) archive: starts with b'this', expected b'PK\\x03\\x04'",
    "truncated.npz": re.compile("is not a readable \\.npz archive \\(BadZipFile: .+\\)"),
    "truncated_tail.npz": re.compile("is not a readable \\.npz archive \\(BadZipFile: .+\\)"),
    "unknown_model.npz": (
        "model: unknown model 'hydroid'; available: ['aoustin7', 'kaddar9', 'roussel4']"
    ),
    "wrong_schema.npz": "header schema must be 'gaitsim.trajectory', got 'other.format'",
}


def _load(path: Path):
    if path.suffix == ".npz":
        return GaitTrajectory.load(path)
    return import_file(path, model=MODEL)


def _matches(expected, message: str) -> bool:
    if isinstance(expected, re.Pattern):
        return expected.fullmatch(message) is not None
    return expected == message


def _corpus() -> list[Path]:
    return sorted(BAD.iterdir())


def test_corpus_is_complete():
    names = {p.name for p in _corpus()}
    assert names == set(EXPECTED), (
        f"files without a pinned message: {sorted(names - set(EXPECTED))};"
        f" pinned messages without a file: {sorted(set(EXPECTED) - names)}"
    )
    suffixes = [p.suffix for p in _corpus()]
    assert len(names) >= 25
    assert suffixes.count(".npz") >= 25 and suffixes.count(".csv") >= 10
    assert suffixes.count(".mat") >= 10
    assert all(p.stat().st_size < 8192 for p in _corpus())


@pytest.mark.parametrize("path", _corpus(), ids=lambda p: p.name)
def test_library_rejects_with_the_pinned_message(path):
    with pytest.raises(TrajectoryError) as info:
        _load(path)
    message = str(info.value)
    assert "\n" not in message
    prefix = f"{path}: "
    assert message.startswith(prefix), message
    assert _matches(EXPECTED[path.name], message[len(prefix) :]), message[len(prefix) :]


@pytest.mark.parametrize("path", _corpus(), ids=lambda p: p.name)
def test_cli_exits_2_with_one_line(path, tmp_path, capsys):
    output = tmp_path / "out.npz"
    if path.suffix == ".npz":
        argv = ["inspect", str(path)]
    else:
        argv = ["import", str(path), "--model", MODEL, "-o", str(output)]
    out = io.StringIO()
    assert cli.main(argv, out=out) == 2
    captured = capsys.readouterr()
    assert out.getvalue() == "" and captured.out == ""
    lines = captured.err.splitlines()
    assert len(lines) == 1 and captured.err.endswith("\n"), captured.err
    prefix = f"gaitsim: error: {path}: "
    assert lines[0].startswith(prefix)
    assert _matches(EXPECTED[path.name], lines[0][len(prefix) :])
    assert not output.exists()


@pytest.mark.parametrize(
    "name", ["pickle_payload.npz", "mat_struct.mat", "mat_bad_tag.mat", "mat_complex_flag.mat"]
)
def test_cli_process_has_no_traceback(name, tmp_path):
    path = BAD / name
    cmd = ["inspect", str(path)]
    if path.suffix != ".npz":
        cmd = ["import", str(path), "--model", MODEL, "-o", str(tmp_path / "o.npz")]
    res = subprocess.run(
        [sys.executable, "-m", "gaitsim", *cmd], capture_output=True, text=True, timeout=120
    )
    assert res.returncode == 2 and res.stdout == ""  # nothing unpickled, nothing printed
    assert "Traceback" not in res.stderr and len(res.stderr.splitlines()) == 1
    message = res.stderr.splitlines()[0].removeprefix(f"gaitsim: error: {path}: ")
    assert _matches(EXPECTED[name], message)


def test_generator_reproduces_the_corpus(tmp_path):
    """The committed files and the generator script agree (names and messages)."""
    spec = importlib.util.spec_from_file_location("make_bad_files", DATA / "make_bad_files.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    paths = module.write(tmp_path)
    assert {p.name for p in paths} == set(EXPECTED)
    for path in paths:
        with pytest.raises(TrajectoryError) as info:
            _load(path)
        assert _matches(EXPECTED[path.name], str(info.value)[len(f"{path}: ") :]), path.name


# --- property-based corruption ------------------------------------------------------------------
_SETTINGS = settings(
    max_examples=80,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)


@pytest.fixture(scope="module")
def valid(tmp_path_factory):
    """A valid file's bytes, header and arrays, and a scratch folder."""
    folder = tmp_path_factory.mktemp("fuzz")
    traj = aoustin7_gait(n=6)
    path = traj.save(folder / "valid.npz")
    arrays = {k: np.array(v) for k, v in traj.arrays().items()}
    return {"bytes": path.read_bytes(), "header": traj.header(), "arrays": arrays, "dir": folder}


def _check_outcome(path: Path, loader=GaitTrajectory.load) -> None:
    try:
        traj = loader(path)
    except TrajectoryError as exc:
        message = str(exc)
        assert "\n" not in message and message.startswith(f"{path}: "), message
        return
    assert isinstance(traj, GaitTrajectory)  # loading means it validated; it saves back
    assert GaitTrajectory.load(traj.save(path.with_suffix(".again.npz"))) == traj


def _write_npz(path: Path, header_bytes: bytes, arrays) -> None:
    payload = {"header": np.frombuffer(header_bytes, dtype=np.uint8), **arrays}
    np.savez_compressed(path, allow_pickle=True, **payload)


@_SETTINGS
@given(data=st.data())
def test_byte_flips_and_truncations_only_raise_trajectory_error(valid, data):
    raw = bytearray(valid["bytes"])
    flips = data.draw(
        st.lists(st.tuples(st.integers(0, len(raw) - 1), st.integers(1, 255)), max_size=6)
    )
    for at, mask in flips:
        raw[at] ^= mask
    cut = data.draw(st.one_of(st.none(), st.integers(0, len(raw))))
    path = valid["dir"] / "flipped.npz"
    path.write_bytes(bytes(raw[:cut]))
    _check_outcome(path)


_DTYPES = st.sampled_from(
    [np.float64, np.float32, np.int64, np.uint8, np.bool_, np.complex128, ">f8", "<U3", "<m8[s]"]
)


@_SETTINGS
@given(data=st.data())
def test_array_replacements_only_raise_trajectory_error(valid, data):
    arrays = dict(valid["arrays"])
    key = data.draw(st.sampled_from([*sorted(arrays), "extra", "event/3/qvel_plus"]))
    kind = data.draw(st.sampled_from(["random", "object", "drop", "reshape", "header"]))
    if kind == "random":
        arrays[key] = data.draw(
            hnp.arrays(_DTYPES, hnp.array_shapes(min_dims=0, max_dims=3, max_side=12))
        )
    elif kind == "object":
        arrays[key] = np.array([None, {"a": 1}, "x"], dtype=object)
    elif kind == "drop":
        arrays.pop(key, None)
    elif kind == "reshape" and key in arrays:
        arrays[key] = arrays[key].reshape(-1)[: data.draw(st.integers(0, arrays[key].size))]
    path = valid["dir"] / "replaced.npz"
    header = json.dumps(valid["header"]).encode()
    if kind == "header":
        arrays["header"] = data.draw(hnp.arrays(_DTYPES, hnp.array_shapes(max_dims=2)))
        np.savez_compressed(path, allow_pickle=True, **arrays)
    else:
        _write_npz(path, header, arrays)
    _check_outcome(path)


_JSON = st.recursive(
    st.none()
    | st.booleans()
    | st.integers(-(10**20), 10**20)
    | st.floats(allow_nan=False)
    | st.text(max_size=8)
    | st.sampled_from(["left_tip", "single_support", "impact", "aoustin7", "rootx"]),
    lambda children: (
        st.lists(children, max_size=4) | st.dictionaries(st.text(max_size=6), children, max_size=4)
    ),
    max_leaves=10,
)


def _paths(node, prefix=()):
    """Every (container, key) location in a JSON tree."""
    out = []
    if isinstance(node, dict):
        for k, v in node.items():
            out.append(prefix + (k,))
            out.extend(_paths(v, prefix + (k,)))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            out.append(prefix + (i,))
            out.extend(_paths(v, prefix + (i,)))
    return out


@_SETTINGS
@given(data=st.data())
def test_header_edits_only_raise_trajectory_error(valid, data):
    header = copy.deepcopy(valid["header"])
    for _ in range(data.draw(st.integers(1, 3))):
        where = data.draw(st.sampled_from(_paths(header)))
        parent = header
        for k in where[:-1]:
            parent = parent[k]
        action = data.draw(st.sampled_from(["replace", "delete", "insert"]))
        if action == "replace":
            parent[where[-1]] = data.draw(_JSON)
        elif action == "delete":
            del parent[where[-1]]
        elif isinstance(parent, dict):
            parent[data.draw(st.text(max_size=6))] = data.draw(_JSON)
        else:
            parent.insert(where[-1], data.draw(_JSON))
        if not _paths(header):
            break
    text = json.dumps(header, allow_nan=True).encode()
    if data.draw(st.booleans()):  # and some raw text damage
        raw = bytearray(text)
        for _ in range(data.draw(st.integers(1, 3))):
            raw[data.draw(st.integers(0, len(raw) - 1))] = data.draw(st.integers(0, 255))
        text = bytes(raw)
    path = valid["dir"] / "edited.npz"
    _write_npz(path, text, valid["arrays"])
    _check_outcome(path)


@pytest.fixture(scope="module")
def valid_sources(tmp_path_factory):
    spec = importlib.util.spec_from_file_location("make_bad_files", DATA / "make_bad_files.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    names, rows = module._columns()
    mat = io.BytesIO()
    import scipy.io

    scipy.io.savemat(mat, {**{n: rows[:, j] for j, n in enumerate(names)}, "units": "rad"})
    return {
        ".csv": module._csv(names, rows),
        ".mat": mat.getvalue(),
        "dir": tmp_path_factory.mktemp("fuzz_sources"),
    }


@settings(max_examples=60, deadline=None, derandomize=True)
@given(data=st.data(), suffix=st.sampled_from([".csv", ".mat"]))
def test_corrupt_csv_and_mat_only_raise_trajectory_error(valid_sources, data, suffix):
    raw = bytearray(valid_sources[suffix])
    for _ in range(data.draw(st.integers(0, 4))):
        raw[data.draw(st.integers(0, len(raw) - 1))] = data.draw(st.integers(0, 255))
    cut = data.draw(st.one_of(st.none(), st.integers(0, len(raw))))
    path = valid_sources["dir"] / f"source{suffix}"
    path.write_bytes(bytes(raw[:cut]))
    _check_outcome(path, loader=lambda p: import_file(p, model=MODEL))
