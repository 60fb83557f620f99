"""What a result records of the machine and the code it ran on."""

import pathlib
import subprocess

from wdodge.machine import git_commit

ROOT = pathlib.Path(__file__).resolve().parents[1]


def test_git_commit_is_head_in_a_checkout_and_unknown_outside_one(tmp_path):
  head = subprocess.run(["git", "rev-parse", "HEAD"], cwd=ROOT, capture_output=True, text=True)
  assert git_commit().removesuffix("-dirty") == (head.stdout.strip() if head.returncode == 0 else "unknown")
  assert git_commit(tmp_path) == "unknown"  # an installed wheel's folder: no git tree


def test_git_commit_says_dirty_where_tracked_files_differ_from_it(tmp_path):
  def git(*args):
    return subprocess.run(["git", "-c", "user.name=t", "-c", "user.email=t@t", *args], cwd=tmp_path, check=True,
                          capture_output=True, text=True).stdout.strip()  # fmt: skip

  git("init", "-q")
  (tmp_path / "code.py").write_text("x = 1\n")
  git("add", "code.py")
  git("commit", "-qm", "first")
  head = git("rev-parse", "HEAD")
  (tmp_path / "untracked.txt").write_text("not code")
  assert git_commit(tmp_path) == head  # an untracked file is not the code that ran
  (tmp_path / "code.py").write_text("x = 2  # edited\n")
  git_commit.cache_clear()  # it asks git once per tree and process
  assert git_commit(tmp_path) == f"{head}-dirty"
  (tmp_path / "code.py").unlink()
  git_commit.cache_clear()
  assert git_commit(tmp_path) == f"{head}-dirty"  # a tracked file gone (a copy without it)
