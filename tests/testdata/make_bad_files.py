"""Writes the corpus of malformed trajectory files in ``tests/testdata/bad/``.

Run from the repository root: ``.venv/bin/python tests/testdata/make_bad_files.py [FOLDER]``.
Every file is small and broken in one way; ``tests/test_bad_files.py`` pins the exact one-line
error for each. The files are committed: the test also regenerates them into a temporary folder
and checks that the messages agree, so this script and the corpus cannot drift apart.

Base content: the ``aoustin7`` example of ``tests/gait_examples.py`` with 6 samples over 0.5 s.
CSV and ``.mat`` files use MuJoCo joint names unless the name says otherwise.
"""

import builtins
import copy
import io
import json
import pickle
import sys
import zipfile
from pathlib import Path

import numpy as np
import scipy.io
import scipy.sparse

TESTS = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(TESTS))

import gait_examples  # noqa: E402

from gaitsim import models  # noqa: E402

N = 6


class _Payload:
    """Pickles to a call of ``print``: proof that loading never unpickles (nothing is printed)."""

    def __reduce__(self):
        return (builtins.print, ("gaitsim unpickled a trajectory file",))


def _base():
    traj = gait_examples.aoustin7_gait(n=N)
    return traj.header(), {k: np.array(v) for k, v in traj.arrays().items()}


def _npz_bytes(header, arrays, *, header_array=None, compressed=True, allow_pickle=False) -> bytes:
    buf = io.BytesIO()
    payload = {}
    if header is not None or header_array is not None:
        payload["header"] = (
            header_array
            if header_array is not None
            else np.frombuffer(json.dumps(header).encode(), dtype=np.uint8)
        )
    payload.update(arrays)
    save = np.savez_compressed if compressed else np.savez
    save(buf, allow_pickle=allow_pickle, **payload)
    return buf.getvalue()


def _npy_bytes(arr: np.ndarray) -> bytes:
    buf = io.BytesIO()
    np.save(buf, arr)
    return buf.getvalue()


def _zip(members: list[tuple[str, bytes]]) -> bytes:
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as zf:
        for name, data in members:
            zf.writestr(name, data)
    return buf.getvalue()


def npz_files() -> dict[str, bytes]:
    """Returns file name -> content of every malformed ``.npz`` file."""
    header, arrays = _base()
    valid = _npz_bytes(header, arrays)
    out: dict[str, bytes] = {}

    def edit(name, change_header=None, change_arrays=None, **kw):
        h, a = copy.deepcopy(header), {k: v.copy() for k, v in arrays.items()}
        if change_header:
            change_header(h)
        if change_arrays:
            change_arrays(a)
        out[name] = _npz_bytes(h, a, **kw)

    # not an npz at all
    out["empty.npz"] = b""
    out["text.npz"] = b"this is not a trajectory\n"
    out["pickle.npz"] = pickle.dumps({"qpos": [[0.0] * 9]}, protocol=4)
    out["single_npy.npz"] = _npy_bytes(arrays["qpos"])
    out["truncated.npz"] = valid[: len(valid) // 2]
    out["truncated_tail.npz"] = valid[:-10]
    raw = bytearray(_npz_bytes(header, arrays, compressed=False))
    at = raw.find(arrays["qpos"].tobytes())
    raw[at + 8] ^= 0xFF
    out["crc_error.npz"] = bytes(raw)
    out["not_npy_member.npz"] = _zip(
        [
            ("header.npy", _npy_bytes(np.frombuffer(json.dumps(header).encode(), np.uint8))),
            ("notes.txt", b"hello"),
        ]
    )
    buf = io.BytesIO()
    big = {"descr": "<f8", "fortran_order": False, "shape": (10**9, 9)}
    np.lib.format.write_array_header_1_0(buf, big)
    out["huge_shape.npz"] = _zip([("t.npy", buf.getvalue() + bytes(16))])

    # pickled content
    def objects(a):
        a["qpos"] = np.array([{"left_hip": 0.1}] * N, dtype=object)

    edit("object_array.npz", change_arrays=objects, allow_pickle=True)

    def payload(a):
        a["ctrl"] = np.array([_Payload()], dtype=object)

    edit("pickle_payload.npz", change_arrays=payload, allow_pickle=True)

    # header
    out["missing_header.npz"] = _npz_bytes(None, arrays)
    out["header_float.npz"] = _npz_bytes(None, arrays, header_array=np.zeros(4))
    out["header_not_utf8.npz"] = _npz_bytes(
        None, arrays, header_array=np.frombuffer(b'{"schema": "\xff\xfe"}', dtype=np.uint8)
    )
    text = json.dumps(header).encode()
    out["header_bad_json.npz"] = _npz_bytes(
        None, arrays, header_array=np.frombuffer(text[:40], dtype=np.uint8)
    )
    out["header_nan.npz"] = _npz_bytes(
        None,
        arrays,
        header_array=np.frombuffer(text.replace(b'"t0": 0.0', b'"t0": NaN'), dtype=np.uint8),
    )
    out["header_list.npz"] = _npz_bytes(
        None, arrays, header_array=np.frombuffer(b"[1, 2]", dtype=np.uint8)
    )
    edit("wrong_schema.npz", lambda h: h.update(schema="other.format"))
    edit("schema_version_2.npz", lambda h: h.update(schema_version=2))
    edit("header_missing_key.npz", lambda h: h.pop("phases"))
    edit("header_unknown_key.npz", lambda h: h.update(comment="hello"))
    edit("unknown_model.npz", lambda h: h.update(model="hydroid"))
    edit("bad_variant.npz", lambda h: h.update(variant={"params_set": "metric"}))

    def joint_order(h):
        j = h["joint_names"]
        j[3], j[5] = j[5], j[3]

    edit("joint_order.npz", joint_order)
    edit("actuator_names.npz", lambda h: h["actuator_names"].reverse())
    edit("cyclic_bad.npz", lambda h: h.update(cyclic={"mirror": "yes", "advance_x": 0.45}))
    edit("provenance_cost.npz", lambda h: h["provenance"]["costs"].update(W="cheap"))

    # arrays
    def setter(key, value):
        return lambda a: a.__setitem__(key, value)

    q = arrays["qpos"]
    edit("qpos_columns.npz", change_arrays=setter("qpos", q[:, :8].copy()))
    edit("qvel_rows.npz", change_arrays=setter("qvel", arrays["qvel"][:5].copy()))
    qacc = arrays["qacc"].copy()
    qacc[3, 4] = np.nan
    edit("qacc_nan.npz", change_arrays=setter("qacc", qacc))
    ctrl = arrays["ctrl"].copy()
    ctrl[2, 1] = np.inf
    edit("ctrl_inf.npz", change_arrays=setter("ctrl", ctrl))
    edit("ctrl_nu.npz", change_arrays=setter("ctrl", np.zeros((N, 8))))
    t = arrays["t"].copy()
    t[3] = t[2]
    edit("t_repeated.npz", change_arrays=setter("t", t))
    edit("t_2d.npz", change_arrays=setter("t", arrays["t"].reshape(2, 3)))
    edit("qpos_int.npz", change_arrays=setter("qpos", np.zeros((N, 9), dtype=np.int64)))
    edit("missing_array.npz", change_arrays=lambda a: a.pop("qacc"))
    edit("extra_array.npz", change_arrays=setter("notes", np.zeros(3)))
    edit("force_shape.npz", change_arrays=setter("contact_force/left_tip", np.zeros((N, 3))))

    def force_site(h):
        h["contact_force_sites"] = ["left_heel"]

    edit(
        "force_unknown_site.npz",
        force_site,
        lambda a: a.__setitem__("contact_force/left_heel", a.pop("contact_force/left_tip")),
    )

    # schedule
    def phases(*items):
        return lambda h: h.update(
            phases=[{"t0": a, "t1": b, "kind": k, "contacts": c} for a, b, k, c in items]
        )

    edit(
        "phase_gap.npz",
        phases(
            (0.0, 0.2, "single_support", ["left_tip"]), (0.3, 0.5, "single_support", ["left_tip"])
        ),
    )
    edit(
        "phase_overlap.npz",
        phases(
            (0.0, 0.3, "single_support", ["left_tip"]), (0.2, 0.5, "single_support", ["left_tip"])
        ),
    )
    edit("phase_short.npz", phases((0.0, 0.4, "single_support", ["left_tip"])))
    edit("phase_late_start.npz", phases((0.1, 0.5, "single_support", ["left_tip"])))
    edit("phase_unknown_site.npz", phases((0.0, 0.5, "single_support", ["left_heel"])))
    edit("phase_kind.npz", phases((0.0, 0.5, "flight", ["left_tip"])))
    edit("phase_both_feet.npz", phases((0.0, 0.5, "single_support", ["left_tip", "right_tip"])))
    edit("phase_reversed.npz", phases((0.5, 0.0, "single_support", ["left_tip"])))
    edit("no_phases.npz", phases())

    # events
    def event(**fields):
        return lambda h: h["events"][0].update(fields)

    edit("event_outside.npz", event(t=0.6))
    edit("event_kind.npz", event(kind="landing"))
    edit("event_unknown_site.npz", event(contacts=["left_toe"]))
    edit("event_data_shape.npz", change_arrays=setter("event/0/qvel_plus", np.zeros(8)))
    edit("event_data_missing.npz", change_arrays=lambda a: a.pop("event/0/I_plus"))

    def impulse_site(h):
        h["events"][0]["data"][-1] = "impulse_left_heel"

    edit(
        "event_impulse_site.npz",
        impulse_site,
        lambda a: a.__setitem__("event/0/impulse_left_heel", a.pop("event/0/impulse_left_tip")),
    )
    return out


def _columns(*, paper: bool = False):
    """Returns (names, rows (N, k)) of the base gait as CSV / .mat columns, rad."""
    traj = gait_examples.aoustin7_gait(n=N)
    if paper:
        biped = models.load_model("aoustin7")
        return ["t", *biped.coordinates.names], np.column_stack(
            [traj.t, biped.to_paper(traj.qpos, stance="left")]
        )
    return ["t", *traj.joint_names], np.column_stack([traj.t, traj.qpos])


def _csv(names, rows, *, head="# units: rad\n") -> bytes:
    lines = [head + ",".join(names)]
    lines += [",".join(repr(float(v)) for v in row) for row in rows]
    return ("\n".join(lines) + "\n").encode()


def csv_files() -> dict[str, bytes]:
    """Returns file name -> content of every malformed CSV file."""
    names, rows = _columns()
    pnames, prows = _columns(paper=True)
    out: dict[str, bytes] = {}
    out["csv_empty.csv"] = b""
    out["csv_header_only.csv"] = _csv(names, rows[:0])
    out["csv_no_units.csv"] = _csv(names, rows, head="# exported by a solver\n")
    out["csv_bad_units.csv"] = _csv(names, rows, head="# units: grad\n")
    out["csv_bad_stance.csv"] = _csv(pnames, prows, head="# units: rad\n# stance: middle\n")
    text = _csv(names, rows).decode().splitlines()
    text[4] += ",0.0"
    out["csv_column_count.csv"] = ("\n".join(text) + "\n").encode()
    out["csv_unknown_coordinate.csv"] = _csv([*names[:-1], "q8"], rows)
    out["csv_missing_coordinate.csv"] = _csv(names[:-1], rows[:, :-1])
    out["csv_mixed_names.csv"] = _csv([*names[:-1], "q7"], rows)
    out["csv_paper_no_stance.csv"] = _csv(pnames, prows)
    text = _csv(names, rows).decode().splitlines()
    text[3] = text[3].replace(text[3].split(",")[2], "abc", 1)
    out["csv_non_numeric.csv"] = ("\n".join(text) + "\n").encode()
    bad = rows.copy()
    bad[2, 4] = np.nan
    out["csv_nan.csv"] = _csv(names, bad)
    bad = rows.copy()
    bad[4, 0] = bad[2, 0]
    out["csv_t_not_increasing.csv"] = _csv(names, bad)
    out["csv_no_t.csv"] = _csv(["time", *names[1:]], rows)
    out["csv_duplicate_column.csv"] = _csv([*names[:-1], names[1]], rows)
    vnames = [*names, *(n + "_dot" for n in names[1:4])]
    out["csv_partial_velocity.csv"] = _csv(vnames, np.column_stack([rows, rows[:, 1:4]]))
    out["csv_one_sample.csv"] = _csv(names, rows[:1])
    out["csv_two_samples.csv"] = _csv(names, rows[:2])
    out["csv_latin1.csv"] = b"# caf\xe9 (latin-1)\n" + _csv(names, rows)
    return out


def _mat(variables) -> bytes:
    buf = io.BytesIO()
    scipy.io.savemat(buf, variables)
    return buf.getvalue()


def mat_files() -> dict[str, bytes]:
    """Returns file name -> content of every malformed ``.mat`` file."""
    names, rows = _columns()
    base = {name: rows[:, j] for j, name in enumerate(names)}
    base["units"] = "rad"
    out: dict[str, bytes] = {}

    def edit(name, **changes):
        variables = dict(base)
        for key, value in changes.items():
            if value is None:
                variables.pop(key)
            else:
                variables[key] = value
        out[name] = _mat(variables)

    # a v7.3 file is HDF5 behind MATLAB's 128-byte text header; its version field is 0x0200
    text = (
        b"MATLAB 7.3 MAT-file, Platform: GLNXA64, Created on: Mon Jan  1 00:00:00 2024 HDF5 schema"
    )
    out["mat_v73.mat"] = text.ljust(116) + b"\x00" * 8 + b"\x00\x02IM" + b"\x89HDF\r\n\x1a\n" * 8
    out["mat_text.mat"] = b"t,q1\n0,0.1\n"
    valid = _mat(base)
    out["mat_truncated.mat"] = valid[: len(valid) // 2]
    # two corruptions that crash scipy's compiled reader (segfault) unless rejected first:
    raw = bytearray(valid)  # the small element holding 'rad' gets data type 0x6a10
    raw[raw.find(b"\x10\x00\x03\x00rad") + 1] = 0x6A
    out["mat_bad_tag.mat"] = bytes(raw)
    raw = bytearray(valid)  # rootz announces an imaginary part it does not have
    raw[raw.find(b"rootz") - 31] |= 0x08
    out["mat_complex_flag.mat"] = bytes(raw)
    edit("mat_struct.mat", gait={"t": rows[:, 0], "q": rows[:, 1:]})
    edit("mat_cell.mat", notes=np.array(["a", 1.0], dtype=object))
    edit("mat_complex.mat", left_hip=rows[:, 4] + 1j)
    edit("mat_text_variable.mat", author="someone")
    edit("mat_matrix.mat", left_knee=np.column_stack([rows[:, 5], rows[:, 5]]))
    edit("mat_length.mat", right_hip=rows[:-1, 6])
    edit("mat_unknown_variable.mat", q_extra=rows[:, 1])
    edit("mat_sparse.mat", rooty=scipy.sparse.csc_matrix(rows[:, 3:4]))
    edit("mat_no_units.mat", units=None)
    edit("mat_inf.mat", rootz=np.where(np.arange(N) == 3, np.inf, rows[:, 2]))
    return out


def all_files() -> dict[str, bytes]:
    """Returns file name -> content of the whole corpus."""
    return {**npz_files(), **csv_files(), **mat_files()}


def write(folder: Path) -> list[Path]:
    """Writes the corpus into ``folder`` and returns the paths written."""
    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    for name, data in sorted(all_files().items()):
        path = folder / name
        path.write_bytes(data)
        paths.append(path)
    return paths


if __name__ == "__main__":
    target = Path(sys.argv[1]) if len(sys.argv) > 1 else Path(__file__).resolve().parent / "bad"
    for p in write(target):
        print(f"{p.stat().st_size:>6d}  {p.name}")
