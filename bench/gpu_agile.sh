#!/usr/bin/env bash
# The agile low level (Velocity-v0) and the feudal agents over it, for the ant and the Go1, in
# stages that each fit one device call (10 minutes); results under $OUT/<stage>/.
#   MINUTES=5.5 bash bench/gpu_agile.sh low      # pretrain_low agile, both robots at once on the card
#   MINUTES=3.5 bash bench/gpu_agile.sh react    # train_high gpu on DodgeBallReact-v0 over them, then wdodge.eval
#   MINUTES=3 bash bench/gpu_agile.sh dodge      # the same on DodgeBall-v0
#   bash bench/gpu_agile.sh agility              # bench/agility.py over the agile low levels
#   ROBOTS=go1 SEEDS="0 1 2" ...                 # one robot; training seeds (each a run, all at once)
#   LOW_go1=results/training-go1/h100/low_policy.pt ...  # a robot's low level other than its agile run
#   K=2 ...                                      # the high level's decision period (env steps)
#   LOW_FLAGS="--env.command-period 5 40" ...    # more flags for pretrain_low agile
#   EXTRA="--device cpu ..." ...                 # more flags for every training run
#   VARIANT=lr1e3 EXTRA="--sac.actor-lr 1e-3" ...  # the runs' names take the variant: two variants of
#                                                # one robot run side by side in one RUNS and OUT
#   EVALUATE=0 ...                               # train only (a later call, or the CPU, evaluates)
#   PACK=1 ...                                   # the stage's files as one $OUT/<stage>.tgz (a call
#                                                # brings back at most 8 files)
# Runs share the card (both robots at once), so each one's samples/s is about half a lone run's.
set -uo pipefail
STAGE=${1:?stage: low, react, dodge or agility}
[[ " low react dodge agility " == *" $STAGE "* ]] || { echo "stage must be low, react, dodge or agility, got $STAGE" >&2; exit 2; }
OUT=${OUT:-runs/gpu}/$STAGE
MINUTES=${MINUTES:-5}
read -ra seeds <<<"${SEEDS:-${SEED:-0}}"
K=${K:-5}
read -ra low_flags <<<"${LOW_FLAGS:-}"
read -ra robots <<<"${ROBOTS:-ant go1}"
read -ra eval_seeds <<<"${EVAL_SEEDS:-23 24}"  # unseen: training draws from seed SEED's stream
RUNS=${RUNS:-/tmp/runs}  # outside the tree, which a later call's copy replaces
RUNS_ROOT=$RUNS
# shellcheck source=bench/gpu_common.sh
source "$(dirname "${BASH_SOURCE[0]}")/gpu_common.sh"
card_header "$OUT/card.txt"
echo "${COMMIT:-$(git rev-parse HEAD 2>/dev/null || echo unknown)}" >"$OUT/commit.txt"

# low ROBOT: the robot's frozen low level, $LOW_<robot> or its agile run's.
low() {
  local var=LOW_$1
  echo "${!var:-$RUNS/agile_$1/policy.pt}"
}

# DodgeBallReact-v0's fields as --env flags (train_high builds DodgeBall-v0 from --env), from
# its TASKS entry in wdodge/envs/__init__.py.
react_flags=$(python -m wdodge.envs.flags DodgeBallReact-v0) || exit 1
read -ra react <<<"$react_flags"

# high TASK NAME FLAGS...: train_high gpu for every robot and seed at once (the subgoal the low
# level's command form), then each robot's evaluation on unseen env seeds, its seeds pooled,
# against the built-ins over the same low level.
high() {
  local task=$1 name=$2 delay=0 robot seed
  shift 2
  for robot in "${robots[@]}"; do
    for seed in "${seeds[@]}"; do
      (sleep "$delay" && train "${name}_${robot}_s$seed" train_high gpu --seed "$seed" --env.robot "$robot" \
        --feudal.low-checkpoint "$(low "$robot")" --feudal.k "$K" "$@") &
      delay=$((delay + 10))  # the first compiles the kernels into the shared cache
    done
  done
  wait
  [ "${EVALUATE:-1}" = 0 ] && return
  # Every robot's evaluation at once (the twin reaction measure doubles the stepping while balls fly).
  for robot in "${robots[@]}"; do
    local highs=()
    for seed in "${seeds[@]}"; do highs+=("$RUNS/${name}_${robot}_s$seed/policy.pt"); done
    python -m wdodge.eval --task "$task" --robot "$robot" --device cuda --num-worlds "${EVAL_WORLDS:-512}" \
      --seeds "${eval_seeds[@]}" --low "$(low "$robot")" --high "${highs[@]}" --k "$K" \
      --controllers still steady random dodger feudal ${EVAL_EXTRA:-} --out "$OUT/eval_${name}_$robot" 2>&1 |
      grep -v "^Module " >"$OUT/eval_${name}_$robot.log" &
  done
  wait
}

case "$STAGE" in
  low)
    delay=0
    for robot in "${robots[@]}"; do
      (sleep "$delay" && train "agile_$robot" pretrain_low agile --seed "${seeds[0]}" --env.robot "$robot" "${low_flags[@]}") &
      delay=$((delay + 10))
    done
    wait
    ;;
  react) high DodgeBallReact-v0 "react${VARIANT:+_$VARIANT}" "${react[@]}" ;;
  dodge) high DodgeBall-v0 "dodge${VARIANT:+_$VARIANT}" ;;
  agility)
    for robot in "${robots[@]}"; do
      python bench/agility.py --low "$(low "$robot")" --device cuda --num-worlds 1024 \
        --out "$OUT/agility_$robot.json" 2>&1 | grep -v "^Module " >"$OUT/agility_$robot.log" &
    done
    wait
    ;;
esac
if [ -n "${PACK:-}" ]; then tar czf "$OUT.tgz" -C "$OUT" . && rm -rf "$OUT"; fi
