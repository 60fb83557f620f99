"""The committed results under results/ are strict JSON, so that any parser (jq, JavaScript, a
browser) reads the numbers that the docs quote: Python's json would write and read NaN; and
every results folder is in results/README.md's index, with its README."""

import json
import pathlib

import pytest

RESULTS = pathlib.Path(__file__).resolve().parents[1] / "results"
FILES = sorted([*RESULTS.rglob("*.json"), *RESULTS.rglob("*.jsonl")])


def refuse(constant: str):
  raise ValueError(f"{constant} is not JSON")


@pytest.mark.parametrize("path", FILES, ids=[str(p.relative_to(RESULTS)) for p in FILES])
def test_committed_results_are_strict_json(path):
  text = path.read_text()
  lines = text.splitlines() if path.suffix == ".jsonl" else [text]
  for line in filter(str.strip, lines):
    json.loads(line, parse_constant=refuse)


def test_every_results_folder_is_indexed_and_has_a_readme():
  index = (RESULTS / "README.md").read_text()
  for folder in sorted(p for p in RESULTS.iterdir() if p.is_dir()):
    assert f"[`{folder.name}`]({folder.name}/)" in index, f"results/README.md does not list {folder.name}"
    assert any(folder.rglob("README.md")), f"results/{folder.name} has no README.md"
