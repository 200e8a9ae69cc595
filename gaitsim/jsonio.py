"""Placeholder JSON helper (replaced by the traj branch's gaitsim/jsonio.py on merge)."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from gaitsim.atomic import atomic_path


def to_jsonable(value: Any) -> Any:
    if isinstance(value, dict):
        return {str(k): to_jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [to_jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return to_jsonable(value.tolist())
    if isinstance(value, np.generic):
        return to_jsonable(value.item())
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def dumps(value: Any, **kw: Any) -> str:
    return json.dumps(to_jsonable(value), allow_nan=False, **kw)


def write_json(path: Any, value: Any) -> Path:
    with atomic_path(path) as tmp:
        tmp.write_text(dumps(value, indent=2, sort_keys=True) + "\n")
    return Path(path)
