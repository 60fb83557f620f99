"""wdodge.jsonfile: strict JSON and atomic text files."""

import json
import math

import pytest

from wdodge import jsonfile


def test_strict_replaces_every_nonfinite_float_with_none():
  value = {"a": math.nan, "b": [1.0, math.inf, (-math.inf, 2)], "c": {"d": math.nan, "e": "nan"}}
  assert jsonfile.strict(value) == {"a": None, "b": [1.0, None, [None, 2]], "c": {"d": None, "e": "nan"}}


def test_write_json_is_parsed_by_a_strict_parser(tmp_path):
  path = tmp_path / "summary.json"
  jsonfile.write_json({"return": math.nan, "steps": 3}, path)

  def refuse(constant):
    raise ValueError(constant)

  assert json.loads(path.read_text(), parse_constant=refuse) == {"return": None, "steps": 3}


def test_write_atomic_keeps_text_as_it_is(tmp_path):
  path = tmp_path / "progress.csv"
  jsonfile.write_atomic(path, "a,b\r\n1,\u00e9\n")
  assert path.read_bytes() == "a,b\r\n1,\u00e9\n".encode()
  assert [p.name for p in tmp_path.iterdir()] == ["progress.csv"]


def test_write_atomic_cut_short_leaves_the_old_file(tmp_path, monkeypatch):
  path = tmp_path / "summary.json"
  path.write_text("old")

  def power_cut(fd):
    raise OSError("disk gone")

  monkeypatch.setattr(jsonfile.os, "fsync", power_cut)
  with pytest.raises(OSError, match="disk gone"):
    jsonfile.write_atomic(path, "new")
  assert path.read_text() == "old"
