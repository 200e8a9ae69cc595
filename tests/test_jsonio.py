"""One JSON helper for reports: plain types, NaN and inf as null, strict JSON, atomic files."""

import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pytest

from gaitsim import jsonio


def test_non_finite_floats_become_null():
    data = {"nan": float("nan"), "inf": math.inf, "minus": -math.inf, "ok": 1.5}
    assert jsonio.to_jsonable(data) == {"nan": None, "inf": None, "minus": None, "ok": 1.5}
    text = jsonio.dumps(data)
    assert "NaN" not in text and "Infinity" not in text
    assert json.loads(text) == {"inf": None, "minus": None, "nan": None, "ok": 1.5}


def test_numpy_types():
    data = {
        "f64": np.float64(0.25),
        "f32": np.float32(np.nan),
        "i": np.int64(7),
        "b": np.bool_(True),
        "arr": np.array([[1.0, np.inf], [np.nan, -2.0]]),
        "iarr": np.arange(3, dtype=np.int32),
        "t": (1, 2),
    }
    out = jsonio.to_jsonable(data)
    assert out == {
        "f64": 0.25,
        "f32": None,
        "i": 7,
        "b": True,
        "arr": [[1.0, None], [None, -2.0]],
        "iarr": [0, 1, 2],
        "t": [1, 2],
    }
    assert type(out["f64"]) is float and type(out["i"]) is int and type(out["b"]) is bool
    with pytest.raises(TypeError):
        jsonio.to_jsonable(np.array(["a"], dtype=object))
    with pytest.raises(TypeError):
        jsonio.to_jsonable({1, 2})


@dataclasses.dataclass
class _Point:
    x: float
    tags: tuple


class _Custom:
    def to_json(self):
        return {"v": np.float64(np.inf)}


def test_mappings_dataclasses_and_to_json():
    assert jsonio.to_jsonable({1: "a", "b": _Point(np.nan, ("p",))}) == {
        "1": "a",
        "b": {"x": None, "tags": ["p"]},
    }
    assert jsonio.to_jsonable([_Custom(), Path("/x/y")]) == [{"v": None}, "/x/y"]


def test_raise_policy_for_contracts():
    assert jsonio.dumps({"a": 1.0}, nonfinite="raise") == '{\n  "a": 1.0\n}'
    with pytest.raises(ValueError, match="non-finite"):
        jsonio.to_jsonable([1.0, np.nan], nonfinite="raise")


def test_round_trip_and_file_format(tmp_path):
    data = {"b": [1, 2.5, None, True, "s"], "a": {"z": -0.0, "y": 1e300}}
    path = jsonio.write_json(tmp_path / "sub" / "report.json", data)
    text = path.read_text()
    assert text.endswith("}\n") and text.startswith('{\n  "a"')  # indent 2, sorted keys
    assert json.loads(text) == data
    assert jsonio.to_jsonable(json.loads(text)) == data
    assert [p.name for p in path.parent.iterdir()] == ["report.json"]


def test_write_json_converts_before_touching_the_file(tmp_path):
    path = tmp_path / "report.json"
    path.write_text("old\n")
    with pytest.raises(TypeError):
        jsonio.write_json(path, {"bad": object()})
    assert path.read_text() == "old\n" and [p.name for p in tmp_path.iterdir()] == ["report.json"]
