"""What a result records of the machine and the code it ran on."""

import pathlib
import subprocess

from wdodge.machine import git_commit

ROOT = pathlib.Path(__file__).resolve().parents[1]


def test_git_commit_is_head_in_a_checkout_and_unknown_outside_one(tmp_path):
  head = subprocess.run(["git", "rev-parse", "HEAD"], cwd=ROOT, capture_output=True, text=True)
  assert git_commit() == (head.stdout.strip() if head.returncode == 0 else "unknown")
  assert git_commit(tmp_path) == "unknown"  # an installed wheel's folder: no git tree
