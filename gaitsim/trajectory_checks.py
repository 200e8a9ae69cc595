"""Validators of the trajectory contract: one-line `TrajectoryError` messages, model lookups.

The checks `gaitsim.trajectory` and its parts run on construction: finite numbers, distinct
names, read-only float64 arrays with the model's shape, strictly increasing time, JSON data for
provenance; plus the names and sizes of the model variant a trajectory names (`model_info`,
memoised) and bounded reprs of bad values for the messages. Internal to gaitsim: the public
contract is `gaitsim.trajectory`.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import numbers
import reprlib
from collections.abc import Mapping, Sequence
from types import MappingProxyType
from typing import Any

import numpy as np

from gaitsim import models, user_mjcf
from gaitsim.errors import ModelError, TrajectoryError

__all__ = [
    "ModelInfo",
    "as_array",
    "check_finite",
    "check_names",
    "check_samples",
    "check_scalar",
    "check_time",
    "describe_exception",
    "fmt_num",
    "freeze",
    "json_data",
    "load_biped",
    "model_info",
    "same_array",
    "same_arrays",
    "short",
    "swap_side",
    "thaw",
]

_REPR = reprlib.Repr()  # bounded reprs of bad values in messages (keywords need Python 3.12)
_REPR.maxstring, _REPR.maxother, _REPR.maxlevel = 60, 60, 3
_REPR.maxlist, _REPR.maxtuple, _REPR.maxdict = 8, 8, 6


# --- messages -----------------------------------------------------------------------------------
def short(value: Any) -> str:
    """Returns a bounded one-line repr of a value for an error message."""
    return " ".join(_REPR.repr(value).split())


def describe_exception(exc: BaseException) -> str:
    """Returns ``"Type: message"`` on one line, bounded in length."""
    text = " ".join(str(exc).split())
    if len(text) > 160:
        text = text[:157] + "..."
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


def fmt_num(x: float) -> str:
    """Formats a float for a message (shortest repr, no numpy wrapper)."""
    return repr(float(x))


# --- values -------------------------------------------------------------------------------------
def swap_side(name: str) -> str:
    """Relabels a ``left_*`` name as ``right_*`` and vice versa; other names are unchanged."""
    for a, b in (("left_", "right_"), ("right_", "left_")):
        if name.startswith(a):
            return b + name[len(a) :]
    return name


def check_scalar(name: str, value: Any) -> float:
    """Returns ``value`` as a finite float, rejecting bools, strings and non-finite values."""
    if isinstance(value, bool | np.bool_) or not isinstance(value, numbers.Real):
        raise TrajectoryError(f"{name} must be a finite number, got {short(value)}")
    try:
        out = float(value)
    except (OverflowError, TypeError, ValueError):
        raise TrajectoryError(f"{name} must be a finite number, got {short(value)}") from None
    if not math.isfinite(out):
        raise TrajectoryError(f"{name} must be a finite number, got {out}")
    return out


def check_names(name: str, value: Any) -> tuple[str, ...]:
    """Returns a sequence of distinct strings as a tuple."""
    if isinstance(value, str | bytes):
        raise TrajectoryError(f"{name} must be a sequence of names, got the string {value!r}")
    try:
        items = tuple(value)
    except TypeError:
        raise TrajectoryError(f"{name} must be a sequence of names, got {short(value)}") from None
    for item in items:
        if not isinstance(item, str):
            raise TrajectoryError(f"{name} must hold strings, got {short(item)}")
    seen = set()
    for item in items:
        if item in seen:
            raise TrajectoryError(f"{name} names {item!r} twice")
        seen.add(item)
    return items


def as_array(name: str, value: Any) -> np.ndarray:
    """Returns a read-only float64 copy of real numeric input."""
    try:
        arr = np.asarray(value)
    except (TypeError, ValueError):
        raise TrajectoryError(f"{name} must be a numeric array, got {short(value)}") from None
    if arr.dtype.kind not in "iuf":
        raise TrajectoryError(f"{name} must be a real numeric array, got dtype {arr.dtype}")
    out = np.array(arr, dtype=np.float64, copy=True)
    out.setflags(write=False)
    return out


def check_finite(name: str, arr: np.ndarray, columns: Sequence[str] | None = None) -> None:
    """Raises if ``arr`` holds NaN or inf, naming the first offending sample (and column)."""
    bad = ~np.isfinite(arr)
    if not bad.any():
        return
    index = tuple(int(i) for i in np.argwhere(bad)[0])
    if columns is not None and arr.ndim == 2:
        where = f"sample {index[0]}, column {columns[index[1]]!r}"
    elif arr.ndim == 0:
        where = "its only value"
    elif arr.ndim == 1:
        where = f"index {index[0]}"
    else:
        where = f"index {index}"
    raise TrajectoryError(
        f"{name} must be finite, got {arr[index]} at {where} ({int(bad.sum())} non-finite)"
    )


def check_time(t: np.ndarray) -> None:
    """Checks ``t``: (N,), N >= 2, finite, strictly increasing."""
    if t.ndim != 1:
        raise TrajectoryError(f"t must be a 1-D array (N,), got shape {t.shape}")
    if t.shape[0] < 2:
        raise TrajectoryError(f"t must have at least 2 samples, got {t.shape[0]}")
    check_finite("t", t)
    with np.errstate(over="ignore"):  # a step of inf (from +-1e308) still counts as increasing
        bad = np.flatnonzero(np.diff(t) <= 0)
    if bad.size:
        i = int(bad[0]) + 1
        raise TrajectoryError(
            f"t must be strictly increasing, got t[{i}] = {fmt_num(t[i])} <= t[{i - 1}] = "
            f"{fmt_num(t[i - 1])}"
        )


def check_samples(name: str, arr: np.ndarray, n: int, ncols: int, what: str, model: str) -> None:
    """Checks an (N, ncols) sample array; ``what`` names the columns (``"nq"``, ``"nu"``)."""
    if arr.ndim != 2:
        raise TrajectoryError(
            f"{name} must be a 2-D array (N, {what}) = ({n}, {ncols}), got shape {arr.shape}"
        )
    if arr.shape[1] != ncols:
        raise TrajectoryError(
            f"{name} must have {ncols} columns ({what}) for model {model!r}, got {arr.shape[1]}"
        )
    if arr.shape[0] != n:
        raise TrajectoryError(
            f"{name} must have {n} rows (one per sample of t), got {arr.shape[0]}"
        )


def json_data(name: str, value: Any) -> Any:
    """Returns ``value`` as plain JSON data (str-keyed dicts, lists, finite numbers)."""
    if value is None or isinstance(value, bool | str):
        return value
    if isinstance(value, np.generic):
        return json_data(name, value.item())
    if isinstance(value, int):
        return value
    if isinstance(value, float):
        if not math.isfinite(value):
            raise TrajectoryError(f"{name} must be finite to be stored as JSON, got {value}")
        return value
    if isinstance(value, np.ndarray):
        return json_data(name, value.tolist())
    if isinstance(value, Mapping):
        out = {}
        for key, item in value.items():
            if not isinstance(key, str):
                raise TrajectoryError(f"{name} keys must be strings, got {short(key)}")
            out[key] = json_data(f"{name}[{key!r}]", item)
        return out
    if isinstance(value, list | tuple):
        return [json_data(f"{name}[{i}]", item) for i, item in enumerate(value)]
    raise TrajectoryError(
        f"{name} must be JSON data (str, number, bool, None, list, str-keyed mapping),"
        f" got {type(value).__name__}"
    )


def freeze(value: Any) -> Any:
    """Returns JSON data made immutable: dicts become read-only mappings, lists tuples."""
    if isinstance(value, dict):
        return MappingProxyType({k: freeze(v) for k, v in value.items()})
    if isinstance(value, list):
        return tuple(freeze(v) for v in value)
    return value


def thaw(value: Any) -> Any:
    """Inverse of `freeze`: plain dicts and lists for `json.dumps`."""
    if isinstance(value, Mapping):
        return {k: thaw(v) for k, v in value.items()}
    if isinstance(value, tuple):
        return [thaw(v) for v in value]
    return value


def same_array(a: np.ndarray, b: np.ndarray) -> bool:
    """Returns True when two arrays are bitwise identical (shape, dtype, bytes)."""
    return a.shape == b.shape and a.dtype == b.dtype and a.tobytes() == b.tobytes()


def same_arrays(a: Mapping[str, np.ndarray] | None, b: Mapping[str, np.ndarray] | None) -> bool:
    """Returns True when two optional mappings of arrays are bitwise identical."""
    if a is None or b is None:
        return a is b
    return a.keys() == b.keys() and all(same_array(a[k], b[k]) for k in a)


# --- the model a trajectory names ---------------------------------------------------------------
@dataclasses.dataclass(frozen=True, eq=False)
class ModelInfo:
    """The names and sizes of one model variant that validation needs (immutable)."""

    name: str
    variant: Mapping[str, Any]
    joint_names: tuple[str, ...]
    actuator_names: tuple[str, ...]
    foot_of: Mapping[str, str]  # contact site -> "left" | "right"
    sites: tuple[str, ...]
    mirror_q: np.ndarray  # (nq,) qpos permutation swapping left and right
    mirror_u: np.ndarray  # (nu,) ctrl permutation swapping left and right
    rootx: int

    @property
    def nq(self) -> int:
        """Number of position coordinates (= nv)."""
        return len(self.joint_names)

    @property
    def nu(self) -> int:
        """Number of actuators."""
        return len(self.actuator_names)


@functools.lru_cache(maxsize=32)
def _model_info_cached(name: str, items: tuple[tuple[str, Any], ...]) -> ModelInfo:
    return _model_info(name, items)


def _model_info(name: str, items: tuple[tuple[str, Any], ...]) -> ModelInfo:
    biped = models.load_model(name, **dict(items))
    mirror_u = biped.mirror_ctrl(np.arange(biped.nu))
    mirror_q = biped.mirror_permutation()
    mirror_u.setflags(write=False)
    mirror_q.setflags(write=False)
    return ModelInfo(
        name=name,
        variant=MappingProxyType(dict(biped.variant)),
        joint_names=biped.joint_names,
        actuator_names=biped.actuator_names,
        foot_of=MappingProxyType(
            {site: side for side, sites in biped.contact_sites.items() for site in sites}
        ),
        sites=biped.all_contact_sites,
        mirror_q=mirror_q,
        mirror_u=mirror_u,
        rootx=biped.root_index("x"),
    )


def _variant_items(variant: Any) -> tuple[tuple[str, Any], ...]:
    if not isinstance(variant, Mapping):
        raise TrajectoryError(f"variant must be a mapping of model options, got {short(variant)}")
    items = []
    for key, value in variant.items():
        if not isinstance(key, str):
            raise TrajectoryError(f"variant option names must be strings, got {short(key)}")
        if not isinstance(value, str | int | float | bool):
            raise TrajectoryError(
                f"variant option {key!r} must be a string or a number, got {short(value)}"
            )
        items.append((key, value))
    return tuple(sorted(items))


def model_info(name: Any, variant: Any) -> ModelInfo:
    """Returns the names and sizes of a model variant; bad names raise `TrajectoryError`."""
    if not isinstance(name, str):
        raise TrajectoryError(
            f"model must be a model id; available: {models.model_names()}, got {short(name)}"
        )
    items = _variant_items(variant)
    try:
        if name == user_mjcf.USER_MODEL:  # a file that may change: read and hash it each time
            return _model_info(name, items)
        return _model_info_cached(name, items)
    except ModelError as exc:
        field = "variant" if name in models.model_names() else "model"
        raise TrajectoryError(f"{field}: {exc}") from None


def load_biped(name: Any, variant: Any) -> models.Biped:
    """Builds the model a trajectory names; bad names raise `TrajectoryError`."""
    info = model_info(name, variant)
    return models.load_model(info.name, **dict(info.variant))
