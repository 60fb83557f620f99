"""docs/headline.md is what wdodge.experiments.headline computes from the committed raw files, and
its goal columns add start-up, compile and pretraining as hand-computed here."""

import json

import pytest

from wdodge.experiments import headline


def test_committed_page_agrees_with_the_raw_files():
  assert headline.PAGE.read_text() == headline.page(), "run python -m wdodge.experiments.headline"


def test_check_fails_on_a_page_that_disagrees(tmp_path, monkeypatch):
  page = tmp_path / "headline.md"
  page.write_text(headline.page().replace("9.52", "9.62"))
  monkeypatch.setattr(headline, "PAGE", page)
  assert headline.main(["--check"]) == 1
  page.write_text(headline.page())
  assert headline.main(["--check"]) == 0


def run(train_s, wall_s, launch_wall_s):
  return {"time_to_dodge": {"0.9": {"train_s": train_s}}, "wall_s": wall_s, "launch_wall_s": launch_wall_s}


@pytest.fixture
def results(tmp_path, monkeypatch):
  monkeypatch.setattr(headline, "RESULTS", tmp_path)

  def write(runs):
    summary = {"cards": ["Card X"], "low_level": {"pretrain_s": 300.0}, "agents": {"feudal_full": {"runs": runs}}}
    (tmp_path / "summary.json").write_text(json.dumps(summary))
    return "summary.json"

  return write


def test_time_goal_adds_each_seeds_start_up_then_the_pretraining(results):
  # Seeds' start-up 30, 40 and 10 s: with it 110, 90 and 105 s; medians 80, 105 and 105 + 300.
  path = results([run(80.0, 200.0, 230.0), run(50.0, 200.0, 240.0), run(95.0, 200.0, 210.0)])
  goal = headline.time_goal(path, "feudal_full", 0.9, 90)
  assert goal.goal == "feudal, full obs: >= 90 % dodged in 90 s (Card X, 3 seeds)"
  assert goal.epochs_only == "80 s: met"
  assert goal.with_startup == "105 s: not met"
  assert goal.with_pretraining == "405 s: not met (300 s of it pretraining)"


def test_time_goal_unreached_by_a_seed_is_not_met(results):
  path = results([run(80.0, 200.0, 210.0), run(None, 200.0, 240.0)])
  goal = headline.time_goal(path, "feudal_full", 0.9, 90)
  assert goal.epochs_only == goal.with_pretraining == "1 of 2 seeds reached it: not met"


def test_one_seed_gives_no_interval():
  assert headline.span({"mean": 9.5, "lo": float("nan"), "hi": float("nan")}) == "none (one seed)"
  assert headline.span({"mean": 0.2, "lo": 0.1, "hi": 0.3}, ".1f", 100) == "[10.0, 30.0]"


@pytest.mark.parametrize("hit, flipped, verdict", [(0.008, 0.004, "met"), (0.008, 0.02, "not met"),
                                                   (0.02, 0.0, "not met")])  # fmt: skip
def test_dodgeball_goal_needs_both_the_dodged_share_and_few_flipped_shots(tmp_path, monkeypatch, hit, flipped, verdict):
  monkeypatch.setattr(headline, "RESULTS", tmp_path)
  feudal = {"flights": 1000, "hit_rate": {"mean": hit}, "flipped": {"mean": flipped}}
  (tmp_path / "eval.json").write_text(json.dumps({"config": {"high": ["a", "b"]}, "results": {"feudal": feudal}}))
  goal = headline.dodgeball_goal("ant", "eval.json")
  dodged = f"{(1 - hit) * 100:.1f} % dodged, {flipped * 100:.1f} % shot at a flipped robot"
  assert goal.epochs_only == f"{dodged} (1,000 flights, 2 trained): {verdict}"
