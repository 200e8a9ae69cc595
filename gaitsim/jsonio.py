"""JSON for reports: one conversion to plain JSON types and one policy for NaN and infinity.

Every JSON report of gaitsim (replay reports, robustness reports, sweep records, CLI output)
goes through `to_jsonable`, `dumps` or `write_json`. The conversion:

* ``None``, ``bool``, ``str``, ``int`` and finite ``float`` stay as they are;
* numpy scalars become the Python scalar they hold (``np.float64`` -> ``float``, ``np.bool_``
  -> ``bool``, ...), numpy arrays nested lists;
* mappings become dicts with string keys (``str(key)`` for keys that are not strings), lists,
  tuples and numpy arrays become lists;
* an object with a ``to_json()`` method is replaced by what that method returns; other dataclass
  instances by a dict of their fields; ``os.PathLike`` objects by their path string;
* anything else raises `TypeError`, as `json.dumps` would.

NaN/inf policy: a non-finite float (NaN, +inf, -inf, numpy's included, inside arrays too)
becomes ``None``, written as JSON ``null``. The text is strict JSON (``allow_nan=False``), so
every JSON parser reads it; a reader takes ``null`` where a number is expected as "not a
number" (undefined, diverged or not measured). A report that needs to tell NaN from inf must
store that distinction in a field of its own.

The one exception is the header of a trajectory file (`gaitsim.storage`): it is a contract,
not a report, and it *refuses* non-finite values instead of nulling them (validation rejects
them on construction, and writing uses ``nonfinite="raise"``), so a loaded trajectory always
equals the one saved.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any, Literal

import numpy as np

from gaitsim.atomic import atomic_path

__all__ = ["dumps", "to_jsonable", "write_json"]

NonFinite = Literal["null", "raise"]


def _number(value: float, nonfinite: NonFinite) -> float | None:
    if math.isfinite(value):
        return value
    if nonfinite == "raise":
        raise ValueError(f"non-finite value {value} is not allowed in JSON here")
    return None


def to_jsonable(value: Any, *, nonfinite: NonFinite = "null") -> Any:
    """Returns ``value`` as plain JSON types under the module's policy.

    Args:
        value: data to convert (see the module docstring for what is accepted).
        nonfinite: ``"null"`` (the policy: NaN and inf become None) or ``"raise"`` (a
            `ValueError`, for contracts that refuse them).

    Returns:
        None, bool, int, float, str, or lists and str-keyed dicts of them; a new object, the
        input is not modified.

    Raises:
        TypeError: a value of a type JSON cannot represent.
        ValueError: a non-finite float with ``nonfinite="raise"``.
    """
    if value is None or isinstance(value, bool | str):
        return value
    if isinstance(value, int):
        return int(value)  # an int subclass (IntEnum) as a plain int
    if isinstance(value, float):
        return _number(float(value), nonfinite)
    if isinstance(value, np.generic):
        if isinstance(value, np.bool_ | np.integer | np.floating):
            return to_jsonable(value.item(), nonfinite=nonfinite)
        raise TypeError(f"numpy {type(value).__name__} is not JSON serializable")
    if isinstance(value, np.ndarray):
        if value.dtype.kind not in "biuf":
            raise TypeError(f"numpy array of dtype {value.dtype} is not JSON serializable")
        return to_jsonable(value.tolist(), nonfinite=nonfinite)
    if isinstance(value, Mapping):
        return {
            k if isinstance(k, str) else str(k): to_jsonable(v, nonfinite=nonfinite)
            for k, v in value.items()
        }
    if isinstance(value, list | tuple):
        return [to_jsonable(v, nonfinite=nonfinite) for v in value]
    to_json = getattr(value, "to_json", None)
    if callable(to_json):
        return to_jsonable(to_json(), nonfinite=nonfinite)
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        fields = {f.name: getattr(value, f.name) for f in dataclasses.fields(value)}
        return to_jsonable(fields, nonfinite=nonfinite)
    if isinstance(value, os.PathLike):
        return os.fspath(value)
    raise TypeError(f"Object of type {type(value).__name__} is not JSON serializable")


def dumps(
    value: Any,
    *,
    indent: int | None = 2,
    sort_keys: bool = True,
    nonfinite: NonFinite = "null",
    **kwargs: Any,
) -> str:
    """Returns ``value`` as strict JSON text (converted by `to_jsonable`, ``allow_nan=False``).

    Args:
        value: the data.
        indent: as `json.dumps` (None for one line).
        sort_keys: as `json.dumps`.
        nonfinite: ``"null"`` (the policy) or ``"raise"`` (see `to_jsonable`).
        **kwargs: further `json.dumps` options (``separators``, ``ensure_ascii``).

    Returns:
        The text, without a trailing newline.
    """
    data = to_jsonable(value, nonfinite=nonfinite)
    return json.dumps(data, indent=indent, sort_keys=sort_keys, allow_nan=False, **kwargs)


def write_json(path: str | os.PathLike[str], value: Any, *, parents: bool = True) -> Path:
    """Writes ``value`` as a JSON report atomically: indent 2, sorted keys, trailing newline.

    Args:
        path: the file (see `gaitsim.atomic.atomic_path`).
        value: the data (converted by `to_jsonable`; NaN and inf become null).
        parents: create the folder when missing.

    Returns:
        The path written.
    """
    text = dumps(value) + "\n"  # converted before the temporary file exists
    path = Path(path)
    with atomic_path(path, parents=parents) as tmp:
        tmp.write_text(text, encoding="utf-8")
    return path
