"""result.json: strict JSON, insertion order kept, NaN as null, numpy values converted."""

import json
import math

import numpy as np
import pytest

from runout.writers.jsonable import to_jsonable
from runout.writers.result_json import write_result_json


def test_numpy_and_non_finite_values(tmp_path):
    summary = {
        "runout": {"final_m": np.float64(0.387), "time_s": np.array([0.0, 0.5]),
                   "length_m": [np.float32(0.25), math.nan]},
        "numerics": {"steps": np.int64(1739), "ok": np.bool_(True), "dt_s": math.inf},
        "peaks": {"vz": {"value_m_s": np.nan, "time_s": None}},
        "matrix": np.arange(4).reshape(2, 2),
    }
    path = write_result_json(tmp_path / "result.json", summary)
    text = path.read_text(encoding="utf-8")
    assert "NaN" not in text and "Infinity" not in text
    loaded = json.loads(text)
    assert loaded == {
        "runout": {"final_m": 0.387, "time_s": [0.0, 0.5], "length_m": [0.25, None]},
        "numerics": {"steps": 1739, "ok": True, "dt_s": None},
        "peaks": {"vz": {"value_m_s": None, "time_s": None}},
        "matrix": [[0, 1], [2, 3]],
    }
    assert type(loaded["numerics"]["steps"]) is int


def test_insertion_order_and_indent(tmp_path):
    summary = {"zeta": 1, "alpha": {"b": 2, "a": 3}}
    text = write_result_json(tmp_path / "r.json", summary).read_text()
    assert text == '{\n  "zeta": 1,\n  "alpha": {\n    "b": 2,\n    "a": 3\n  }\n}\n'


def test_unserialisable_value_is_refused_and_nothing_written(tmp_path):
    with pytest.raises(TypeError, match="object"):
        write_result_json(tmp_path / "r.json", {"bad": object()})
    assert list(tmp_path.iterdir()) == []


def test_non_string_keys():
    assert to_jsonable({3: "a", np.int64(4): "b"}) == {"3": "a", "4": "b"}
    with pytest.raises(TypeError):
        to_jsonable({(1, 2): "tuple key"})
