"""Strict JSON (core/jsonout.py): null for an undefined number, never NaN or Infinity; atomic writes."""
import json
import math

import numpy as np
import pytest

from landsim.core.jsonout import dumps, strict, write_json


def _refuse_constants(name):
    raise AssertionError(f"non-strict JSON constant {name}")


def test_non_finite_numbers_become_null_and_numpy_becomes_plain():
    doc = {"mean": math.nan, "rate": math.inf, "low": -math.inf, "n": np.int64(3), "x": np.float32(0.5),
           "ok": np.bool_(True), "v": np.array([1.0, np.nan]), "t": (1, 2), 7: "key"}
    out = json.loads(dumps(doc), parse_constant=_refuse_constants)
    assert out == {"mean": None, "rate": None, "low": None, "n": 3, "x": 0.5, "ok": True, "v": [1.0, None],
                   "t": [1, 2], "7": "key"}
    assert strict([1.5, "a", None, False]) == [1.5, "a", None, False]
    with pytest.raises(TypeError):
        strict(object())


def test_write_is_atomic_and_leaves_no_temporary_file(tmp_path):
    p = tmp_path / "s.json"
    p.write_text("old")
    write_json(p, {"a": math.nan})
    assert json.loads(p.read_text()) == {"a": None}
    assert [q.name for q in tmp_path.iterdir()] == ["s.json"]
    with pytest.raises(TypeError):
        write_json(p, {"bad": object()})
    assert json.loads(p.read_text()) == {"a": None}  # the previous file survives a failed write
    assert [q.name for q in tmp_path.iterdir()] == ["s.json"]
