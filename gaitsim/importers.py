"""Importers: gaits computed elsewhere (CSV, MATLAB ``.mat``) as a `GaitTrajectory`.

Both formats hold named columns (CSV) or variables (``.mat``), one per coordinate:

* ``t``: sample times, s, strictly increasing.
* positions, one set for the whole file: either the model's MuJoCo joint names in any order
  (``rootx``, ``rootz``, ``rooty``, ``left_hip``, ...: `Biped.joint_names`) or the model's paper
  coordinates (``x``, ``y``, ``q1`` ... ``q7`` for ``aoustin7``: ``Biped.coordinates.names``),
  which need a stance leg and are mapped with `Biped.from_paper`. Every coordinate is required.
* optional velocities ``<name>_dot`` and accelerations ``<name>_ddot``, for every coordinate or
  for none; missing ones are computed by second-order finite differences (`numpy.gradient` on the
  non-uniform ``t``), and the provenance says which.
* optional torques ``ctrl_<actuator>`` (N*m) for every actuator or none (zeros).

Units must be declared, as an argument or in the file (a ``# units: deg`` comment line before the
CSV header, a char variable ``units`` in a ``.mat`` file): ``rad`` or ``deg`` applies to angles and
their rates; positions ``x``/``y``/``rootx``/``rootz`` are always m. The stance leg is declared the
same way (``stance``: ``left`` or ``right``). Where both are given they must agree.

A file carries no phase schedule: pass ``phases``, or get one ``single_support`` phase over the
whole span on the stance foot (``left`` when no stance is declared).

CSV: UTF-8 (a byte-order mark is accepted), comma-separated, one header line of names, then one
line per sample; lines starting with ``#`` are comments and blank lines are skipped. ``.mat``:
MATLAB v4/v5/v7 files read with `scipy.io.loadmat`; v7.3 (HDF5) files are rejected with a hint.
Only real numeric vectors and the two char variables are read; cells, structs, objects, sparse,
logical and complex variables are rejected, so nothing beyond plain numbers is ever decoded.

Hybrid events (what happens between two steps, or at an impact): pass ``events`` as
``"KIND:T[:SITE,...]"`` strings (CLI ``--event``; in a ``.mat`` file a char variable ``events``,
specs separated by ``;``) and gaitsim computes their data (`gaitsim.hybrid`): an
``impulsive_reset`` to the relabelled next-step start, a passive rigid ``impact``, a
``takeoff``. A cyclic import whose velocity jumps into the next step with no event declared at
its end is refused, naming the jump and the flag to add.

Size: CSV and MAT share the column resolution, the unit and stance handling and the
derivative rules; the MAT reader adds a structural pre-check of the v5 tags (scipy's reader
can crash on corrupt tags), which is most of the length.
"""

from __future__ import annotations

import csv
import io
import math
import os
import re
import struct
import zlib
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from gaitsim import hybrid
from gaitsim.errors import TrajectoryError
from gaitsim.trajectory import Cyclic, Event, GaitTrajectory, Phase, Provenance
from gaitsim.trajectory_checks import describe_exception, load_biped

__all__ = ["STANCES", "UNITS", "from_columns", "import_csv", "import_file", "import_mat"]

UNITS = ("rad", "deg")
STANCES = ("left", "right")
_VEL = "_dot"
_ACC = "_ddot"
_CTRL = "ctrl_"
_DECLARATION_RE = re.compile(r"#\s*(units|stance)\s*:\s*(\S+)\s*\Z", re.IGNORECASE)
_FD = "finite differences (numpy.gradient, second order)"
_MAT_V73 = 2  # major version scipy.io.matlab.matfile_version reports for HDF5 files


def _declared(field: str, argument: str | None, in_file: str | None, source: str) -> str | None:
    """Returns the declared value of ``units``/``stance``; argument and file must agree."""
    if argument is not None and in_file is not None and argument != in_file:
        raise TrajectoryError(
            f"{field}: the argument says {argument!r} but the file declares {in_file!r} ({source})"
        )
    return argument if argument is not None else in_file


def _check_choice(field: str, value: str, choices: Sequence[str]) -> None:
    if value not in choices:
        raise TrajectoryError(f"{field} must be one of {list(choices)}, got {value!r}")


def from_columns(
    columns: Mapping[str, Any],
    *,
    model: str,
    variant: Mapping[str, Any] | None = None,
    units: str,
    stance: str | None = None,
    phases: Sequence[Phase] | None = None,
    events: Sequence[Event | hybrid.EventSpec | str] = (),
    cyclic: Cyclic | None = None,
    source: str = "columns",
    generator: str = "from_columns",
) -> GaitTrajectory:
    """Builds a trajectory from named sample columns (see the module docstring for names).

    Args:
        columns: name -> (N,) samples; ``t`` and every coordinate of one naming scheme.
        model: model id, e.g. ``"kaddar9"``.
        variant: `gaitsim.models.load_model` options.
        units: ``"rad"`` or ``"deg"`` for angles and their rates.
        stance: ``"left"`` or ``"right"``; required with paper coordinates.
        phases: the phase schedule; None gives one single-support phase on the stance foot.
        events: `Event` objects, and events for gaitsim to compute: `hybrid.EventSpec` or
            ``"KIND:T[:SITE,...]"`` strings (`gaitsim.hybrid`).
        cyclic: step relabelling, or None.
        source: what the columns came from, recorded in the provenance.
        generator: provenance generator name.

    Returns:
        The validated trajectory; ``provenance.parameters`` records source, units, naming,
        stance and how ``qvel``, ``qacc``, ``ctrl`` and ``phases`` were obtained.

    Raises:
        TrajectoryError: unknown, missing or mixed names, bad values or a failed validation.
    """
    arrays = {}
    for name, value in columns.items():
        if not isinstance(name, str):
            raise TrajectoryError(f"column names must be strings, got {name!r}")
        try:
            arr = np.asarray(value)
        except (TypeError, ValueError):
            raise TrajectoryError(
                f"column {name!r} must be a 1-D real numeric array (N,)"
            ) from None
        if arr.dtype.kind not in "iuf" or arr.ndim != 1:
            raise TrajectoryError(
                f"column {name!r} must be a 1-D real numeric array (N,), got dtype {arr.dtype}"
                f" shape {arr.shape}"
            )
        arrays[name] = arr.astype(np.float64)
    return _build(
        arrays,
        label="column",
        locate=lambda i: f"sample {i}",
        model=model,
        variant=variant,
        units=units,
        stance=stance,
        phases=phases,
        events=events,
        cyclic=cyclic,
        source=source,
        generator=generator,
        file_format="columns",
    )


def _build(
    arrays: Mapping[str, np.ndarray],
    *,
    label: str,
    locate: Callable[[int], str],
    model: str,
    variant: Mapping[str, Any] | None,
    units: str | None,
    stance: str | None,
    phases: Sequence[Phase] | None,
    events: Sequence[Event | hybrid.EventSpec | str],
    cyclic: Cyclic | None,
    source: str,
    generator: str,
    file_format: str,
) -> GaitTrajectory:
    """Maps named (N,) float arrays onto the model's coordinates and builds the trajectory.

    Size: every column rule of the module docstring in the order it is documented (positions,
    units, stance mapping, rates, torques, forces), each with its one-line error.
    """
    biped = load_biped(model, variant or {})
    if units is None:
        raise TrajectoryError(
            "units are not declared: pass units='rad' or 'deg' (CLI: --units), or declare them in"
            " the file ('# units: deg' before the CSV header, a 'units' char variable in .mat)"
        )
    _check_choice("units", units, UNITS)
    if stance is not None:
        _check_choice("stance", stance, STANCES)
    joints = biped.joint_names
    paper = biped.coordinates.names
    actuators = biped.actuator_names
    if "t" not in arrays:
        raise TrajectoryError(f"missing {label} 't' (sample times, s)")
    kinds: dict[str, tuple[str, str]] = {}  # name -> (quantity, coordinate)
    for name in arrays:
        if name == "t":
            continue
        if name.startswith(_CTRL) and name[len(_CTRL) :] in actuators:
            kinds[name] = ("ctrl", name[len(_CTRL) :])
            continue
        for suffix, quantity in ((_ACC, "qacc"), (_VEL, "qvel"), ("", "qpos")):
            base = name[: len(name) - len(suffix)] if suffix else name
            if (not suffix or name.endswith(suffix)) and (base in joints or base in paper):
                kinds[name] = (quantity, base)
                break
        else:
            raise TrajectoryError(
                f"unknown {label} {name!r} for model {biped.name!r}; expected 't', the MuJoCo"
                f" joints {list(joints)} or the paper coordinates {list(paper)}"
                f" (velocities '<name>{_VEL}', accelerations '<name>{_ACC}', torques"
                f" '{_CTRL}<actuator>')"
            )
    used_joints = sorted({c for q, c in kinds.values() if q != "ctrl" and c in joints})
    used_paper = sorted(
        {c for q, c in kinds.values() if q != "ctrl" and c in paper and c not in joints}
    )
    if used_joints and used_paper:
        raise TrajectoryError(
            f"{label}s mix MuJoCo joint names {used_joints} and paper coordinates {used_paper};"
            " use one naming for every coordinate"
        )
    naming, order = ("paper", paper) if used_paper else ("mujoco", joints)
    if naming == "paper" and stance is None:
        raise TrajectoryError(
            "paper coordinates need a stance leg: pass stance='left' or 'right' (CLI: --stance),"
            " or declare it in the file ('# stance: left', a 'stance' char variable in .mat)"
        )
    given = {q: {c: n for n, (qq, c) in kinds.items() if qq == q} for q in ("qpos", "qvel", "qacc")}
    missing = [c for c in order if c not in given["qpos"]]
    if missing:
        raise TrajectoryError(
            f"missing {label}s for model {biped.name!r}: {missing} (positions of every"
            f" coordinate {list(order)} are required)"
        )
    for quantity, suffix, what in (("qvel", _VEL, "velocity"), ("qacc", _ACC, "acceleration")):
        absent = [c + suffix for c in order if c not in given[quantity]]
        if given[quantity] and absent:
            raise TrajectoryError(
                f"{what} {label}s must be given for every coordinate or none; missing {absent}"
            )
    ctrl_given = {c: n for n, (q, c) in kinds.items() if q == "ctrl"}
    absent = [_CTRL + a for a in actuators if a not in ctrl_given]
    if ctrl_given and absent:
        raise TrajectoryError(
            f"torque {label}s must be given for every actuator or none; missing {absent}"
        )

    t = arrays["t"]
    n = t.shape[0]
    for name, arr in arrays.items():
        if arr.shape != (n,):
            raise TrajectoryError(f"{label} {name!r} has {arr.shape[0]} samples, 't' has {n}")
        bad = np.flatnonzero(~np.isfinite(arr))
        if bad.size:
            i = int(bad[0])
            raise TrajectoryError(f"{label} {name!r} must be finite, got {arr[i]} at {locate(i)}")
    if n < 2:
        raise TrajectoryError(f"{label} 't' must have at least 2 samples, got {n}")
    drop = np.flatnonzero(np.diff(t) <= 0)
    if drop.size:
        i = int(drop[0]) + 1
        raise TrajectoryError(
            f"{label} 't' must be strictly increasing, got {float(t[i])!r} at {locate(i)}"
            f" after {float(t[i - 1])!r} at {locate(i - 1)}"
        )

    scale = np.pi / 180.0 if units == "deg" else 1.0
    if naming == "paper":
        is_angle = [target not in ("hip_x", "hip_z") for target in biped.coordinates.targets]
    else:
        slide = mujoco.mjtJoint.mjJNT_SLIDE
        is_angle = [biped.model.jnt_type[biped.model.joint(j).id] != slide for j in joints]
    factors = np.where(is_angle, scale, 1.0)

    def stack(quantity: str, suffix: str) -> np.ndarray | None:
        if not given[quantity]:
            return None
        return np.column_stack([arrays[c + suffix] for c in order]) * factors

    if naming == "paper":
        to_q = lambda x: biped.from_paper(x, stance=stance)  # noqa: E731
        to_v = lambda x: biped.coordinates.velocity_from_paper(x, stance=stance)  # noqa: E731
    else:
        to_q = to_v = lambda x: x  # noqa: E731
    record: dict[str, Any] = {
        "source": source,
        "format": file_format,
        "units": units,
        "coordinates": naming,
        "stance": stance,
    }
    if (not given["qvel"] or not given["qacc"]) and n < 3:
        raise TrajectoryError(
            f"finite differences need at least 3 samples, got {n}; give velocity and"
            f" acceleration {label}s ('<name>{_VEL}', '<name>{_ACC}')"
        )
    with np.errstate(all="ignore"):  # overflow shows as a non-finite value, checked below
        qpos = to_q(stack("qpos", ""))
        qvel = stack("qvel", _VEL)
        qacc = stack("qacc", _ACC)
        if qvel is None:
            qvel = np.gradient(qpos, t, axis=0, edge_order=2)
            record["qvel"] = f"{_FD} of qpos"
        else:
            qvel = to_v(qvel)
            record["qvel"] = f"{label}s"
        if qacc is None:
            qacc = np.gradient(qvel, t, axis=0, edge_order=2)
            record["qacc"] = f"{_FD} of qvel"
        else:
            qacc = to_v(qacc)
            record["qacc"] = f"{label}s"
    for name, arr in (("qpos", qpos), ("qvel", qvel), ("qacc", qacc)):
        if not np.isfinite(arr).all():
            how = record.get(name, f"{label}s")
            raise TrajectoryError(
                f"{name} from {how} is not finite: the {label}s hold values or time steps"
                " outside floating-point range"
            )
    if ctrl_given:
        ctrl = np.column_stack([arrays[_CTRL + a] for a in actuators])
        record["ctrl"] = f"{label}s"
    else:
        ctrl = np.zeros((n, biped.nu))
        record["ctrl"] = f"zeros (no {_CTRL}<actuator> {label}s)"
    if phases is None:
        side = stance or "left"
        phases = (Phase(float(t[0]), float(t[-1]), "single_support", biped.contact_sites[side]),)
        record["phases"] = f"default: one single_support phase on the {side} foot"
    else:
        record["phases"] = "declared"
    given = [e for e in events if isinstance(e, Event)]
    specs = [
        e if isinstance(e, hybrid.EventSpec) else hybrid.parse_event(e)
        for e in events
        if not isinstance(e, Event)
    ]
    if specs:
        record["events"] = [
            f"{e.kind}:{e.t:g}" + (f":{','.join(e.contacts)}" if e.contacts else "") for e in specs
        ]
    traj = GaitTrajectory.from_biped(
        biped,
        t=t,
        qpos=qpos,
        qvel=qvel,
        qacc=qacc,
        ctrl=ctrl,
        phases=tuple(phases),
        events=tuple(given),
        cyclic=cyclic,
        provenance=Provenance(generator=generator, parameters=record),
    )
    traj = hybrid.with_events(traj, specs)
    hybrid.check_continuity(traj)
    return traj


# --- CSV ----------------------------------------------------------------------------------------
def _read_csv(path: Path) -> tuple[dict[str, np.ndarray], dict[str, str], dict[int, int]]:
    """Returns the columns, the ``# key: value`` declarations and sample -> line numbers."""
    try:
        raw = path.read_bytes()
    except FileNotFoundError:
        raise TrajectoryError("file not found") from None
    except IsADirectoryError:
        raise TrajectoryError("is a directory, expected a CSV file") from None
    except OSError as exc:
        raise TrajectoryError(f"cannot read file: {exc.strerror or exc}") from None
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise TrajectoryError(
            f"is not UTF-8 text ({exc.reason} at byte {exc.start}); save the CSV as UTF-8"
        ) from None
    declared: dict[str, str] = {}
    names: list[str] | None = None
    rows: list[list[float]] = []
    lines: dict[int, int] = {}
    for number, line in enumerate(text.splitlines(), start=1):
        if not line.strip():
            continue
        if line.lstrip().startswith("#"):
            match = _DECLARATION_RE.match(line.strip())
            if match and names is None:
                key, value = match.group(1).lower(), match.group(2).lower()
                if key in declared and declared[key] != value:
                    raise TrajectoryError(
                        f"line {number} declares {key} {value!r}, an earlier line {declared[key]!r}"
                    )
                declared[key] = value
            continue
        try:
            fields = [f.strip() for f in next(csv.reader([line], skipinitialspace=True))]
        except csv.Error as exc:
            raise TrajectoryError(f"line {number} is not valid CSV ({exc})") from None
        if names is None:
            for j, name in enumerate(fields):
                if not name:
                    raise TrajectoryError(
                        f"header line {number} has an empty name in column {j + 1}"
                    )
                if fields.index(name) != j:
                    raise TrajectoryError(f"header line {number} names column {name!r} twice")
            names = fields
            continue
        if len(fields) != len(names):
            raise TrajectoryError(
                f"line {number} has {len(fields)} fields, the header has {len(names)}"
            )
        values = []
        for name, field in zip(names, fields, strict=True):
            try:
                values.append(float(field))
            except ValueError:
                raise TrajectoryError(
                    f"line {number}, column {name!r}: cannot read {field!r} as a number"
                ) from None
        lines[len(rows)] = number
        rows.append(values)
    if names is None:
        raise TrajectoryError(
            "has no header line; expected a line of column names such as t,q1,..."
        )
    if not rows:
        raise TrajectoryError("has no data lines after the header")
    data = np.array(rows, dtype=np.float64)
    return {name: data[:, j] for j, name in enumerate(names)}, declared, lines


def _import_file(
    path: str | os.PathLike[str],
    read: Callable[[Path], tuple[dict[str, np.ndarray], dict[str, str], Callable[[int], str]]],
    *,
    label: str,
    where: tuple[str, str],
    generator: str,
    file_format: str,
    model: str,
    variant: Mapping[str, Any] | None,
    units: str | None,
    stance: str | None,
    phases: Sequence[Phase] | None,
    events: Sequence[Event | hybrid.EventSpec | str],
    cyclic: Cyclic | None,
) -> GaitTrajectory:
    """Reads a file with ``read`` and builds its trajectory; errors read ``"<path>: <reason>"``."""
    path = Path(path)
    try:
        arrays, declared, locate = read(path)
        in_file = [e for e in re.split(r"[;\n]", declared.get("events", "")) if e.strip()]
        return _build(
            arrays,
            label=label,
            locate=locate,
            model=model,
            variant=variant,
            units=_declared("units", units, declared.get("units"), where[0]),
            stance=_declared("stance", stance, declared.get("stance"), where[1]),
            phases=phases,
            events=[*events, *in_file],
            cyclic=cyclic,
            source=path.name,
            generator=generator,
            file_format=file_format,
        )
    except TrajectoryError as exc:
        raise TrajectoryError(f"{os.fspath(path)}: {exc}") from None


def import_csv(
    path: str | os.PathLike[str],
    *,
    model: str,
    variant: Mapping[str, Any] | None = None,
    units: str | None = None,
    stance: str | None = None,
    phases: Sequence[Phase] | None = None,
    events: Sequence[Event | hybrid.EventSpec | str] = (),
    cyclic: Cyclic | None = None,
) -> GaitTrajectory:
    """Imports a CSV file (format in the module docstring).

    Args:
        path: the ``.csv`` file.
        model: model id.
        variant: `gaitsim.models.load_model` options.
        units: ``"rad"`` or ``"deg"``; None reads the file's ``# units:`` line.
        stance: ``"left"`` or ``"right"``; None reads the file's ``# stance:`` line.
        phases: the phase schedule; None gives one single-support phase on the stance foot.
        events: `Event` objects, and events for gaitsim to compute: `hybrid.EventSpec` or
            ``"KIND:T[:SITE,...]"`` strings (`gaitsim.hybrid`).
        cyclic: step relabelling, or None.

    Returns:
        The validated trajectory.

    Raises:
        TrajectoryError: ``"<path>: <reason>"``, one line, for any bad file or argument.
    """

    def read(path: Path) -> tuple[dict[str, np.ndarray], dict[str, str], Callable[[int], str]]:
        arrays, declared, lines = _read_csv(path)
        return arrays, declared, lambda i: f"line {lines[i]}"

    return _import_file(
        path,
        read,
        label="column",
        where=("'# units:' line", "'# stance:' line"),
        generator="import_csv",
        file_format="csv",
        model=model,
        variant=variant,
        units=units,
        stance=stance,
        phases=phases,
        events=events,
        cyclic=cyclic,
    )


# --- MATLAB -------------------------------------------------------------------------------------
_MI_TYPES = frozenset({1, 2, 3, 4, 5, 6, 7, 9, 12, 13, 14, 15, 16, 17, 18})  # MAT v5 data types
_MI_ITEMSIZE = {1: 1, 2: 1, 3: 2, 4: 2, 5: 4, 6: 4, 7: 4, 9: 8, 12: 8, 13: 8}  # numeric, bytes
_MI_TEXT = (16, 17, 18)  # miUTF8, miUTF16, miUTF32
_MI_INT8, _MI_INT32, _MI_UINT32, _MI_MATRIX, _MI_COMPRESSED = 1, 5, 6, 14, 15
_MX_CHAR = 4
_MX_NUMERIC = range(6, 16)  # double, single, int8 ... uint64
_MX_REJECTED = {
    1: "a cell array",
    2: "a struct",
    3: "a MATLAB object",
    5: "a sparse matrix",
    16: "a function handle",
    17: "an opaque MATLAB object",
}
_MAT_HEADER = 128  # bytes
_MAT_MAX_BYTES = 1 << 28  # largest decompressed variable accepted, bytes
_ONLY_VECTORS = (
    "only real numeric vectors are read: save each coordinate as its own numeric variable"
)


def _mat5_elements(
    buf: bytes, start: int, end: int, order: str, *, padded: bool
) -> list[tuple[int, int, int, int]]:
    """Returns ``(type, tag offset, data offset, nbytes)`` of the data elements in a range.

    Raises:
        TrajectoryError: a tag is truncated, of unknown type or larger than the range.
    """
    out = []
    off = start
    while off < end:
        if end - off < 8:
            if padded and not any(buf[off:end]):
                break
            raise TrajectoryError(f"is a corrupt MATLAB .mat file: truncated tag at byte {off}")
        first, second = struct.unpack_from(order + "II", buf, off)
        if first >> 16:  # small data element: size and type packed in 4 bytes, data in 4
            mtype, nbytes = first & 0xFFFF, first >> 16
            if mtype not in _MI_TYPES or mtype in (_MI_MATRIX, _MI_COMPRESSED) or nbytes > 4:
                raise TrajectoryError(
                    f"is a corrupt MATLAB .mat file: bad small data element at byte {off}"
                )
            out.append((mtype, off, off + 4, nbytes))
            off += 8
            continue
        mtype, nbytes = first, second
        if mtype not in _MI_TYPES:
            raise TrajectoryError(
                f"is a corrupt MATLAB .mat file: unknown data type {mtype} at byte {off}"
            )
        if nbytes > end - off - 8:
            raise TrajectoryError(
                f"is a corrupt MATLAB .mat file: the element at byte {off} declares {nbytes}"
                f" bytes, {end - off - 8} remain"
            )
        out.append((mtype, off, off + 8, nbytes))
        off += 8 + nbytes + (-nbytes % 8 if padded else 0)
    return out


def _check_mat5_matrix(buf: bytes, at: int, nbytes: int, order: str, where: int) -> None:
    """Checks one top-level matrix: a real numeric or char array with consistent sizes."""
    subs = _mat5_elements(buf, at, at + nbytes, order, padded=True)
    if len(subs) < 3:
        raise TrajectoryError(f"is a corrupt MATLAB .mat file: incomplete matrix at byte {where}")
    (ft, _, fo, fn), (dt, _, do, dn), (nt, _, no, nn) = subs[:3]
    if ft != _MI_UINT32 or fn != 8 or dt != _MI_INT32 or dn < 8 or dn % 4 or nt != _MI_INT8:
        raise TrajectoryError(
            f"is a corrupt MATLAB .mat file: bad array flags, dimensions or name in the matrix"
            f" at byte {where}"
        )
    flags = struct.unpack_from(order + "I", buf, fo)[0]
    mclass, is_complex = flags & 0xFF, (flags >> 11) & 1
    name = buf[no : no + nn].decode("ascii", "replace")
    dims = struct.unpack_from(order + f"{dn // 4}i", buf, do)
    if mclass in _MX_REJECTED:
        raise TrajectoryError(f"variable {name!r} is {_MX_REJECTED[mclass]}; {_ONLY_VECTORS}")
    if mclass != _MX_CHAR and mclass not in _MX_NUMERIC:
        raise TrajectoryError(f"variable {name!r} has unknown MATLAB class {mclass}")
    if is_complex:
        raise TrajectoryError(f"variable {name!r} is complex; expected real values")
    if min(dims) < 0:
        raise TrajectoryError(f"variable {name!r} has negative dimensions {list(dims)}")
    if len(subs) != 4:
        raise TrajectoryError(
            f"is a corrupt MATLAB .mat file: variable {name!r} has {len(subs) - 3} data parts,"
            " expected 1"
        )
    rt, _, _, rn = subs[3]
    if rt in _MI_ITEMSIZE:
        if rn != math.prod(dims) * _MI_ITEMSIZE[rt]:
            raise TrajectoryError(
                f"is a corrupt MATLAB .mat file: variable {name!r} holds {rn} bytes of data for"
                f" dimensions {list(dims)}"
            )
    elif not (mclass == _MX_CHAR and rt in _MI_TEXT):
        raise TrajectoryError(
            f"is a corrupt MATLAB .mat file: variable {name!r} has data of type {rt}"
        )


def _check_mat5(raw: bytes) -> None:
    """Checks the structure of a MAT v5 file before scipy reads it.

    scipy's compiled reader trusts the tags (it indexes tables by data type and reads an
    imaginary part the complex flag announces), so a corrupt file can crash the interpreter.
    This pure-Python walk accepts only real numeric and char matrices with consistent sizes.
    """
    if len(raw) < _MAT_HEADER:
        raise TrajectoryError(
            f"is not a MATLAB .mat file: {len(raw)} bytes, shorter than the {_MAT_HEADER}-byte"
            " header"
        )
    marker = raw[126:128]
    if marker not in (b"IM", b"MI"):
        raise TrajectoryError(f"is not a MATLAB .mat file: endian marker {marker!r}")
    order = "<" if marker == b"IM" else ">"
    for mtype, off, at, nbytes in _mat5_elements(raw, _MAT_HEADER, len(raw), order, padded=False):
        if mtype == _MI_COMPRESSED:
            try:
                inflater = zlib.decompressobj()
                inner = inflater.decompress(raw[at : at + nbytes], _MAT_MAX_BYTES)
            except zlib.error as exc:
                raise TrajectoryError(
                    f"is a corrupt MATLAB .mat file: compressed element at byte {off} ({exc})"
                ) from None
            if inflater.unconsumed_tail:
                raise TrajectoryError(
                    f"has a compressed variable at byte {off} larger than {_MAT_MAX_BYTES} bytes"
                )
            elements = _mat5_elements(inner, 0, len(inner), order, padded=False)
            if len(elements) != 1 or elements[0][0] != _MI_MATRIX:
                raise TrajectoryError(
                    f"is a corrupt MATLAB .mat file: compressed element at byte {off} does not"
                    " hold one matrix"
                )
            _check_mat5_matrix(inner, elements[0][2], elements[0][3], order, off)
        elif mtype == _MI_MATRIX:
            _check_mat5_matrix(raw, at, nbytes, order, off)
        else:
            raise TrajectoryError(
                f"is a corrupt MATLAB .mat file: top-level element of type {mtype} at byte {off};"
                " expected a matrix"
            )


def _read_mat(path: Path) -> tuple[dict[str, np.ndarray], dict[str, str]]:
    """Returns the numeric vectors and the ``units``/``stance`` strings of a ``.mat`` file."""
    import scipy.io
    from scipy.io.matlab import matfile_version

    try:
        raw = path.read_bytes()
        major, _ = matfile_version(io.BytesIO(raw))
    except FileNotFoundError:
        raise TrajectoryError("file not found") from None
    except IsADirectoryError:
        raise TrajectoryError("is a directory, expected a .mat file") from None
    except Exception as exc:  # scipy raises MatReadError, ValueError, ... on foreign files
        raise TrajectoryError(f"is not a MATLAB .mat file ({describe_exception(exc)})") from None
    if major == _MAT_V73:
        raise TrajectoryError(
            "is a MATLAB v7.3 (HDF5) file, which scipy.io.loadmat cannot read; save it as"
            " v7 in MATLAB: save(FILE, ..., '-v7')"
        )
    if major == 1:
        _check_mat5(raw)
    try:
        content = scipy.io.loadmat(
            io.BytesIO(raw), squeeze_me=False, struct_as_record=True, chars_as_strings=True
        )
    except Exception as exc:  # truncated or corrupt: ValueError, OSError, zlib.error, ...
        raise TrajectoryError(
            f"is not a readable MATLAB .mat file ({describe_exception(exc)})"
        ) from None
    arrays: dict[str, np.ndarray] = {}
    declared: dict[str, str] = {}
    for name, value in content.items():
        if name.startswith("__"):  # __header__, __version__, __globals__
            continue
        if not isinstance(value, np.ndarray):
            raise TrajectoryError(
                f"variable {name!r} is a {type(value).__name__}; only real numeric vectors are read"
            )
        kind = value.dtype.kind
        if kind == "U":
            if name not in ("units", "stance", "events"):
                raise TrajectoryError(
                    f"variable {name!r} is text; only 'units', 'stance' and 'events' may be text"
                )
            if value.size != 1:
                raise TrajectoryError(f"variable {name!r} must be one string, got {value.size}")
            text = str(value.reshape(-1)[0]).strip()
            declared[name] = text if name == "events" else text.lower()
            continue
        if kind in "OV":
            what = "a struct" if value.dtype.names else "a cell array or object"
            raise TrajectoryError(f"variable {name!r} is {what}; {_ONLY_VECTORS}")
        if kind == "c":
            raise TrajectoryError(f"variable {name!r} is complex; expected real values")
        if kind not in "iuf":
            raise TrajectoryError(
                f"variable {name!r} has dtype {value.dtype}; expected real numbers"
            )
        if value.ndim > 2 or (value.ndim == 2 and min(value.shape) != 1) or value.size == 0:
            raise TrajectoryError(
                f"variable {name!r} must be a vector of N samples, got shape {value.shape}"
            )
        arrays[name] = value.astype(np.float64).reshape(-1)
    return arrays, declared


def import_mat(
    path: str | os.PathLike[str],
    *,
    model: str,
    variant: Mapping[str, Any] | None = None,
    units: str | None = None,
    stance: str | None = None,
    phases: Sequence[Phase] | None = None,
    events: Sequence[Event | hybrid.EventSpec | str] = (),
    cyclic: Cyclic | None = None,
) -> GaitTrajectory:
    """Imports a MATLAB v4-v7 ``.mat`` file (format in the module docstring).

    Args:
        path: the ``.mat`` file, e.g. written by ``save('gait.mat', 't', 'q1', ..., '-v7')``.
        model: model id.
        variant: `gaitsim.models.load_model` options.
        units: ``"rad"`` or ``"deg"``; None reads the file's ``units`` variable.
        stance: ``"left"`` or ``"right"``; None reads the file's ``stance`` variable.
        phases: the phase schedule; None gives one single-support phase on the stance foot.
        events: `Event` objects, and events for gaitsim to compute: `hybrid.EventSpec` or
            ``"KIND:T[:SITE,...]"`` strings (`gaitsim.hybrid`).
        cyclic: step relabelling, or None.

    Returns:
        The validated trajectory.

    Raises:
        TrajectoryError: ``"<path>: <reason>"``, one line, for any bad file or argument.
    """

    def read(path: Path) -> tuple[dict[str, np.ndarray], dict[str, str], Callable[[int], str]]:
        arrays, declared = _read_mat(path)
        return arrays, declared, lambda i: f"sample {i}"

    return _import_file(
        path,
        read,
        label="variable",
        where=("'units' variable", "'stance' variable"),
        generator="import_mat",
        file_format="mat",
        model=model,
        variant=variant,
        units=units,
        stance=stance,
        phases=phases,
        events=events,
        cyclic=cyclic,
    )


_IMPORTERS: Mapping[str, Callable[..., GaitTrajectory]] = {".csv": import_csv, ".mat": import_mat}


def import_file(path: str | os.PathLike[str], **options: Any) -> GaitTrajectory:
    """Imports a ``.csv`` or ``.mat`` file, chosen by suffix; ``options`` as `import_csv`.

    Raises:
        TrajectoryError: an unsupported suffix, or any error of the importer.
    """
    suffix = Path(path).suffix.lower()
    if suffix not in _IMPORTERS:
        raise TrajectoryError(
            f"{os.fspath(path)}: unsupported file type {suffix or '(none)'!r}; gaitsim imports"
            f" {sorted(_IMPORTERS)}"
        )
    return _IMPORTERS[suffix](path, **options)
