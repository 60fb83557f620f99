#!/usr/bin/env bash
# The learners tests against each learner library's newest release, so that a release that
# breaks an adapter (as rsl-rl-lib 6 did) is seen the day it ships. CI keeps the pins of
# pyproject.toml's learners extra; this installs the newest of rsl-rl-lib, stable-baselines3,
# torchrl with tensordict, and skrl, with wdodge's own pins (torch, gymnasium) kept.
#   bash bench/learners_latest.sh                  # a fresh venv in .venv-latest, then the tests
#   VENV=/tmp/v bash bench/learners_latest.sh -k sb3   # another venv; arguments go to pytest
set -euo pipefail
cd "$(dirname "$0")/.."

venv="${VENV:-.venv-latest}"
rm -rf "$venv"
python3 -m venv "$venv"
"$venv/bin/pip" install -q --upgrade pip
# moviepy: SB3's VecVideoRecorder writes through it.
"$venv/bin/pip" install -q torch==2.13.0 -e '.[test,gym-wrappers]' rsl-rl-lib stable-baselines3 torchrl tensordict \
  skrl moviepy
"$venv/bin/pip" list 2>/dev/null | grep -iE '^(rsl-rl-lib|stable.baselines3|torchrl|tensordict|skrl|gymnasium|torch) '
"$venv/bin/python" -m pytest -q -m learners tests/test_learners*.py "$@"
