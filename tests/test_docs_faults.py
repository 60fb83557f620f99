"""docs/faults.md's bad-input table is what a user gets: every row is run as written."""

import builtins
import math
import pathlib
import re

import pytest
import torch

import wdodge

_GUIDE = pathlib.Path(__file__).parents[1] / "docs" / "faults.md"


def _rows() -> list[tuple[str, str, str]]:
  text = _GUIDE.read_text()
  table = text[text.index("<!-- bad-input-table -->") : text.index("<!-- end bad-input-table -->")]
  rows = re.findall(r"^\| `(.+?)` \| `(\w+): (.+?)`", table, flags=re.M)
  assert len(rows) >= 15, "the table's rows no longer parse"
  return rows


@pytest.fixture(scope="module")
def namespace():
  env = wdodge.make("DodgeBall-v0", num_worlds=2)
  partial = wdodge.make("DodgeBall-v0", num_worlds=2, partial=True)
  env.reset()
  partial.reset()
  return {"wdodge": wdodge, "torch": torch, "math": math, "env": env, "partial": partial}


@pytest.mark.parametrize("code, error, message", _rows(), ids=[row[0][:60] for row in _rows()])
def test_bad_input_table_row(namespace, code, error, message):
  with pytest.raises(getattr(builtins, error), match=re.escape(message)):
    eval(code, namespace)  # the guide's own rows
