"""Trajectory files: the ``.npz`` archive with its versioned JSON header, written and read.

A trajectory file is one ``.npz`` archive, read with ``np.load(..., allow_pickle=False)`` only
(nothing is ever unpickled). It holds plain float64 arrays and a versioned JSON header stored as
a uint8 byte array under the key ``"header"``. Keys of the archive:

* ``header``: UTF-8 JSON ``{"schema": "gaitsim.trajectory", "schema_version": 1, "model",
  "variant", "joint_names", "actuator_names", "phases", "events", "contact_force_sites",
  "cyclic", "provenance"}``; events list the names of their arrays;
* ``t`` (N,) s; ``qpos``, ``qvel``, ``qacc`` (N, nq) in MuJoCo coordinates (m, rad and rates);
  ``ctrl`` (N, nu) reference actuator torques, N*m;
* ``contact_force/<site>`` (N, 2) reference contact force [tangential x, normal z], N;
* ``event/<i>/<key>``: the named arrays of event ``i``.

The header is compact JSON in the key order of `gaitsim.trajectory.GaitTrajectory.header`.
Unlike reports (`gaitsim.jsonio`, where NaN and inf become null) it refuses non-finite values,
on writing and on reading (``NaN``/``Infinity`` constants are rejected), so a load reproduces the
saved trajectory exactly. Writes are atomic (`gaitsim.atomic`: temporary file in the target
folder, fsync, `os.replace`, fsync of the folder); the folder must exist.

This module knows the file format only; `gaitsim.trajectory` turns a header and its arrays into
a `GaitTrajectory` and back (`GaitTrajectory.save` / `GaitTrajectory.load`).
"""

from __future__ import annotations

import json
import math
import re
import zipfile
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from gaitsim import jsonio
from gaitsim.atomic import atomic_path
from gaitsim.errors import TrajectoryError
from gaitsim.trajectory_checks import describe_exception, short

__all__ = [
    "CORE_ARRAYS",
    "EVENT_PREFIX",
    "FORCE_PREFIX",
    "HEADER_KEY",
    "HEADER_KEYS",
    "SCHEMA",
    "SCHEMA_VERSION",
    "header_object",
    "parse_header",
    "read_npz",
    "split_header",
    "write_npz",
]

SCHEMA = "gaitsim.trajectory"
SCHEMA_VERSION = 1
CORE_ARRAYS = ("t", "qpos", "qvel", "qacc", "ctrl")
FORCE_PREFIX = "contact_force/"
EVENT_PREFIX = "event/"
HEADER_KEY = "header"
HEADER_KEYS = (
    "schema",
    "schema_version",
    "model",
    "variant",
    "joint_names",
    "actuator_names",
    "phases",
    "events",
    "contact_force_sites",
    "cyclic",
    "provenance",
)
_MAX_MEMBER_BYTES = 1 << 30  # largest uncompressed npz member accepted, bytes
MAX_TOTAL_BYTES = 2 << 30  # largest uncompressed archive accepted (all members), bytes
_KNOWN = re.compile(r"(header|t|qpos|qvel|qacc|ctrl|contact_force/[^/]+|event/[0-9]+/[^/]+)\.npy\Z")
_ZIP_MAGIC = b"PK\x03\x04"
_NPY_MAGIC = b"\x93NUMPY"


# --- writing ------------------------------------------------------------------------------------
def write_npz(path: Path, header: Mapping[str, Any], arrays: Mapping[str, np.ndarray]) -> Path:
    """Writes a header and its arrays to an ``.npz`` file atomically.

    The file is written to a temporary name in the same folder, flushed to disk and renamed
    over ``path``, so a crash never leaves a truncated file.

    Args:
        path: destination, conventionally ``*.npz`` (no suffix is added).
        header: the JSON header (finite values only).
        arrays: the other members, by key.

    Returns:
        The path written.

    Raises:
        TrajectoryError: the destination cannot be written (its folder missing included).
        ValueError: the header holds a non-finite number.
    """
    text = jsonio.dumps(
        header, indent=None, sort_keys=False, separators=(",", ":"), nonfinite="raise"
    )
    payload = {HEADER_KEY: np.frombuffer(text.encode("utf-8"), dtype=np.uint8)}
    payload.update(arrays)
    try:
        with atomic_path(path, parents=False) as tmp, open(tmp, "wb") as f:
            np.savez_compressed(f, allow_pickle=False, **payload)  # a file: no suffix added
    except OSError as exc:
        raise TrajectoryError(
            f"cannot write trajectory to {str(path)!r}: {exc.strerror or exc}"
        ) from None
    return path


# --- reading ------------------------------------------------------------------------------------
def _peek_member(zf: zipfile.ZipFile, info: zipfile.ZipInfo) -> None:
    """Reads the .npy header of one archive member and rejects objects and impossible sizes."""
    key = info.filename[: -len(".npy")]
    try:
        with zf.open(info) as f:
            version = np.lib.format.read_magic(f)
            if version == (1, 0):
                shape, _, dtype = np.lib.format.read_array_header_1_0(f)
            elif version == (2, 0):
                shape, _, dtype = np.lib.format.read_array_header_2_0(f)
            else:
                raise TrajectoryError(
                    f"array {key!r} uses .npy format version {version}; expected 1.0 or 2.0"
                )
    except TrajectoryError:
        raise
    except Exception as exc:  # zipfile, zlib and numpy raise many types on corrupt input
        raise TrajectoryError(f"array {key!r} is unreadable ({describe_exception(exc)})") from None
    if dtype.hasobject:
        raise TrajectoryError(
            f"array {key!r} holds Python objects (dtype {dtype}); trajectory files hold only"
            " numeric arrays and are never unpickled"
        )
    nbytes = math.prod(shape) * dtype.itemsize
    if nbytes > info.file_size:
        raise TrajectoryError(
            f"array {key!r} declares shape {shape} of {dtype} ({nbytes} bytes) but its archive"
            f" member holds {info.file_size} bytes"
        )


def read_npz(path: Path) -> dict[str, np.ndarray]:
    """Returns the arrays of an ``.npz`` file (header included), read without unpickling.

    Every member is checked before any is decompressed, from the zip directory alone: a name
    of the trajectory format (header, the core arrays, ``contact_force/<site>``,
    ``event/<i>/<key>``; anything else is refused unread), no duplicates, at most
    `_MAX_MEMBER_BYTES` uncompressed each and `MAX_TOTAL_BYTES` all together (a small archive
    of huge zero-filled members is refused in milliseconds). Then each ``.npy`` header is read:
    no object dtype, a declared size that fits the member.
    """
    try:
        with open(path, "rb") as f:
            magic = f.read(len(_NPY_MAGIC))
    except FileNotFoundError:
        raise TrajectoryError("file not found") from None
    except IsADirectoryError:
        raise TrajectoryError("is a directory, expected an .npz trajectory file") from None
    except OSError as exc:
        raise TrajectoryError(f"cannot read file: {exc.strerror or exc}") from None
    if not magic:
        raise TrajectoryError("file is empty, expected an .npz trajectory archive")
    if magic.startswith(_NPY_MAGIC):
        raise TrajectoryError("is a single .npy array, expected an .npz trajectory archive")
    if not magic.startswith(_ZIP_MAGIC):
        hint = ""
        if path.suffix.lower() in (".csv", ".mat"):
            hint = "; import CSV and .mat gaits with gaitsim.importers ('gaitsim import')"
        raise TrajectoryError(
            f"is not an .npz (zip) archive: starts with {magic[:4]!r}, expected {_ZIP_MAGIC!r}"
            + hint
        )
    try:
        with zipfile.ZipFile(path) as zf:
            infos = zf.infolist()
            names = [i.filename for i in infos]
            for name in names:
                if names.count(name) > 1:
                    raise TrajectoryError(f"archive member {name!r} appears more than once")
                if not name.endswith(".npy"):
                    raise TrajectoryError(f"archive member {name!r} is not an .npy array")
                if not _KNOWN.match(name):
                    raise TrajectoryError(
                        f"archive member {name!r} is not part of a gaitsim trajectory (expected"
                        " header, t, qpos, qvel, qacc, ctrl, contact_force/SITE, event/I/KEY)"
                    )
            total = sum(i.file_size for i in infos)
            if total > MAX_TOTAL_BYTES:
                raise TrajectoryError(
                    f"archive holds {total} bytes uncompressed; the limit is {MAX_TOTAL_BYTES}"
                )
            for info in infos:
                if info.file_size > _MAX_MEMBER_BYTES:
                    raise TrajectoryError(
                        f"array {info.filename[:-4]!r} is {info.file_size} bytes uncompressed;"
                        f" the limit is {_MAX_MEMBER_BYTES}"
                    )
                _peek_member(zf, info)
    except TrajectoryError:
        raise
    except Exception as exc:  # BadZipFile, OSError, EOFError, ValueError, zlib.error, ...
        raise TrajectoryError(
            f"is not a readable .npz archive ({describe_exception(exc)})"
        ) from None
    out: dict[str, np.ndarray] = {}
    try:
        npz = np.load(path, allow_pickle=False)
    except Exception as exc:
        raise TrajectoryError(
            f"is not a readable .npz archive ({describe_exception(exc)})"
        ) from None
    with npz:
        for key in npz.files:
            try:
                out[key] = npz[key]
            except Exception as exc:  # CRC, zlib, truncated data, bad .npy header, ...
                raise TrajectoryError(
                    f"array {key!r} is unreadable ({describe_exception(exc)})"
                ) from None
    return out


def header_object(
    field: str, value: Any, keys: Sequence[str], optional: Sequence[str] = ()
) -> Mapping[str, Any]:
    """Checks a header JSON object has exactly ``keys``, and perhaps some of ``optional``."""
    where = f"header {field}" if field else "header"
    if not isinstance(value, dict):
        raise TrajectoryError(f"{where} must be a JSON object, got {short(value)}")
    missing = [k for k in keys if k not in value]
    if missing:
        raise TrajectoryError(f"{where} is missing key {missing[0]!r}; expected {list(keys)}")
    unknown = sorted(k for k in value if k not in keys and k not in optional)
    if unknown:
        raise TrajectoryError(f"{where} has unknown key {unknown[0]!r}; expected {list(keys)}")
    return value


def parse_header(raw: np.ndarray) -> Mapping[str, Any]:
    """Decodes the header array: strict UTF-8 JSON object of this schema and version."""
    if raw.dtype != np.uint8 or raw.ndim != 1:
        raise TrajectoryError(
            f"header must be a 1-D uint8 array of UTF-8 JSON, got dtype {raw.dtype}"
            f" shape {raw.shape}"
        )
    try:
        text = raw.tobytes().decode("utf-8")
    except UnicodeDecodeError as exc:
        raise TrajectoryError(
            f"header is not UTF-8 text ({exc.reason} at byte {exc.start})"
        ) from None

    def reject(constant: str) -> Any:
        raise TrajectoryError(f"header is not valid JSON: {constant} is not allowed")

    try:
        header = json.loads(text, parse_constant=reject)
    except TrajectoryError:
        raise
    except json.JSONDecodeError as exc:
        raise TrajectoryError(
            f"header is not valid JSON ({exc.msg}: line {exc.lineno} column {exc.colno})"
        ) from None
    except (ValueError, RecursionError) as exc:
        raise TrajectoryError(f"header is not valid JSON ({describe_exception(exc)})") from None
    if not isinstance(header, dict):
        raise TrajectoryError(f"header must be a JSON object, got {type(header).__name__}")
    if header.get("schema") != SCHEMA:
        got = short(header["schema"]) if "schema" in header else "no schema key"
        raise TrajectoryError(f"header schema must be {SCHEMA!r}, got {got}")
    version = header.get("schema_version")
    if type(version) is not int or version != SCHEMA_VERSION:
        got = short(version) if "schema_version" in header else "no schema_version key"
        hint = "; upgrade gaitsim to read it" if isinstance(version, int) and version > 1 else ""
        raise TrajectoryError(f"header schema_version must be {SCHEMA_VERSION}, got {got}{hint}")
    return header_object("", header, HEADER_KEYS)


def split_header(arrays: dict[str, np.ndarray]) -> tuple[Mapping[str, Any], dict[str, np.ndarray]]:
    """Removes the header from the arrays of a file; returns it parsed, and the other arrays."""
    if HEADER_KEY not in arrays:
        raise TrajectoryError(
            f"has no {HEADER_KEY!r} array, so it is not a gaitsim trajectory file"
            f" (expected a JSON header with schema {SCHEMA!r})"
        )
    header = parse_header(arrays.pop(HEADER_KEY))
    return header, arrays
