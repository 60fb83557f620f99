#!/usr/bin/env bash
# GPU work in stages that each fit one device call (10 minutes); results under $OUT.
#   bash bench/gpu_session.sh check            # CUDA checks, CUDA tests, env and update benchmarks
#   MINUTES=7 bash bench/gpu_session.sh low    # low-level pretraining
#   MINUTES=7 bash bench/gpu_session.sh dodge  # feudal (full, partial) and end-to-end side by side
#   RUNS=high_k5 LOW=runs/low/policy.pt ...   # some of the dodge runs; another low level
#   bash bench/gpu_session.sh compile          # the update benchmark with torch.compile (cold: minutes)
#   bash bench/gpu_session.sh speed            # physics options, learner arithmetic, memory (bench_speed.py, ~7 min)
#   MINUTES=6 bash bench/gpu_session.sh go1_low   # the Go1: env benchmark, low-level pretraining
#   MINUTES=4 bash bench/gpu_session.sh go1_high  # the Go1: the feudal agent over runs/go1_low
#   MINUTES=7 bash bench/gpu_session.sh react     # feudal (full, partial) and end-to-end on DodgeBallReact-v0
#   bash bench/gpu_session.sh eval                # wdodge.eval of the react runs against the built-ins, both presets
#   EVAL_TASKS=DodgeBallReact-v0 EVAL_SEEDS="11 12" ...  # one preset, two env seeds
#   bash bench/gpu_session.sh balls               # the env step with 1, 3 and 8 balls against bare mujoco-warp
#   MINUTES=4 bash bench/gpu_session.sh ddp       # train_high gpu plain, then under torchrun --nproc-per-node 1
#   bash bench/gpu_session.sh profile             # one epoch of each training script's gpu preset, by phase (profile_epoch.py)
#   bash bench/gpu_session.sh bench               # the collection (eager, captured), its capture's drift, the profile, the depth step,
#                                                 # collection and updates overlapped (overlap_speed.py)
#   MINUTES=3 bash bench/gpu_session.sh arith     # train_high gpu at float32 and at tf32, 4,096 worlds each
#   VARIANTS="tf32_w16k bf16" ...                # other variants (the arith stage's table), in this order;
#                                                 # a later call's table adds the variants run before it
#   MINUTES=2 GPUS="1 2 4 8" bash bench/gpu_session.sh scaling  # train_high gpu data-parallel on n GPUs (multi-GPU host)
#   MINUTES=8 SEEDS="0 1 2 3" PER_DEVICE=1 bash bench/gpu_session.sh sweep  # independent seeds over the GPUs
#   MINUTES=6 bash bench/gpu_session.sh experiment  # wdodge/experiments/experiment.py gpu: feudal full and partial, seeds 0-2, one card
#   PRESET=react AGENTS="e2e_full e2e_partial" SEEDS="0 1" PARALLEL=4 ...  # another preset, agents, seeds, sharing
#   EVALUATE=0 ...                                # no reaction evaluation (a later call, or --no-train, makes it)
# EXTRA="--device cpu ..." adds flags to every training run.
# Several stages in one call run one after the other, each into its own $OUT/STAGE/:
#   MINUTES=3 bash bench/gpu_session.sh balls react eval
set -uo pipefail
STAGE=${1:-check}
OUT=${OUT:-runs/gpu}
STAGES=" check low dodge react eval balls experiment compile speed arith go1_low go1_high ddp scaling sweep profile bench "
for stage in "${@:-$STAGE}"; do
  [[ $STAGES == *" $stage "* ]] || { echo "stage must be one of${STAGES% }, got $stage" >&2; exit 2; }
done
if [ $# -gt 1 ]; then
  for stage in "$@"; do OUT="$OUT/$stage" bash "$0" "$stage"; done
  exit 0
fi
MINUTES=${MINUTES:-7}
RUNS_ROOT=runs
# shellcheck source=bench/gpu_common.sh
source "$(dirname "${BASH_SOURCE[0]}")/gpu_common.sh"
# What every stage imports, checked before any of them: a missing wheel fails here, not minutes in.
python -c "import tyro, gymnasium, mujoco, mujoco_warp, warp, matplotlib, wdodge.train.common" ||
  { echo "missing packages: stage their wheels with the others (tyro, docstring_parser, typeguard)" >&2; exit 1; }
SHIPPED_LOW=results/training/cpu
# The ant's frozen low level (dodge picks its own, the Go1 stages theirs): $LOW, else the H200's
# of the gpu preset (healthy reward 1).
FROZEN_LOW=${LOW:-results/training-healthy/h200/low_policy.pt}
# Every stage's log starts with the card it ran on.
card_header "$OUT/stage_$STAGE.log"
case "$STAGE" in
  check)
    python bench/gpu_check.py --out "$OUT/gpu_check.json"
    python bench/bench_env.py --device cuda:0 --num-worlds 1024 8192 32768 131072 --seconds 1.5 --out "$OUT/bench.jsonl"
    # The contact and constraint buffers of earlier releases (16 and 64 a world), against the model's bound above.
    python bench/bench_env.py --device cuda:0 --num-worlds 8192 32768 131072 --seconds 1.5 --nconmax 16 --njmax 64 \
      --out "$OUT/bench.jsonl"
    python -m pytest -q -p no:cacheprovider tests/test_sac_graphed.py 2>&1 | tail -3
    python bench/bench_update.py --device cuda --batch-sizes 256 8192 32768 --modes eager graph --out "$OUT/update.jsonl"
    ;;
  low)
    train low pretrain_low gpu || train low pretrain_low gpu --sac.no-cuda-graph
    ;;
  dodge)
    # The low level: $LOW, else runs/low's (stage low) where its return beats the shipped one's.
    low=${LOW:-$SHIPPED_LOW/low_policy.pt}
    if [ -z "${LOW:-}" ] && [ -e runs/low/policy.pt ] && python -c "import json, sys
ret = [json.load(open(p))['return'] for p in sys.argv[1:]]
sys.exit(not ret[0] >= ret[1])  # NaN (no episode ended) loses" runs/low/summary.json "$SHIPPED_LOW/low_summary.json"; then low=runs/low/policy.pt; fi
    echo "low level: $low"
    low=(--feudal.low-checkpoint "$low")
    # Runs share the GPU: feudal on the full and the partial obs, end-to-end on the partial;
    # K_SWEEP=1 adds k = 10 and 20; RUNS="high_k5" (say) picks some. Staggered starts: the
    # first compiles the kernels.
    runs=${RUNS:-high_k5 high_partial e2e_partial${K_SWEEP:+ high_k10 high_k20}}
    declare -A args=(
      [high_k5]="train_high gpu --feudal.k 5" [high_partial]="train_high gpu --feudal.k 5 --env.partial"
      [e2e_partial]="train_e2e gpu --env.partial" [high_k10]="train_high gpu --feudal.k 10"
      [high_k20]="train_high gpu --feudal.k 20"
    )
    delay=0
    for name in $runs; do
      read -ra run_args <<<"${args[$name]:?unknown run $name}"
      [[ ${run_args[0]} == train_high ]] && run_args+=("${low[@]}")
      (sleep "$delay" && train "$name" "${run_args[@]}") &
      delay=$((delay + 10))
    done
    wait
    ;;
  go1_low)
    python bench/bench_env.py --device cuda:0 --robot go1 --num-worlds 8192 32768 --seconds 1.5 --out "$OUT/bench_go1.jsonl"
    train go1_low pretrain_low gpu --env.robot go1
    ;;
  go1_high)
    train go1_high train_high gpu --env.robot go1 --feudal.low-checkpoint "${LOW:-runs/go1_low/policy.pt}"
    ;;
  react)
    # DodgeBallReact-v0's fields as --env flags (the training scripts build DodgeBall-v0 from
    # --env), from its TASKS entry in wdodge/envs/__init__.py.
    flags=$(python -m wdodge.envs.flags DodgeBallReact-v0) || exit 1
    read -ra react <<<"$flags"
    low=(--feudal.low-checkpoint "$FROZEN_LOW")
    train react_high train_high gpu --feudal.k 5 "${react[@]}" "${low[@]}" &
    (sleep 10 && train react_high_partial train_high gpu --feudal.k 5 --env.partial "${react[@]}" "${low[@]}") &
    (sleep 20 && train react_e2e_partial train_e2e gpu --env.partial "${react[@]}") &
    wait
    ;;
  balls)
    # The env step against bare mujoco-warp on the same model, with 1, 3 and 8 balls.
    for b in 1 3 8; do
      python bench/bench_env.py --device cuda:0 --task DodgeBallReact-v0 --num-balls "$b" \
        --num-worlds 8192 32768 131072 --seconds 1.5 --out "$OUT/bench_balls.jsonl"
    done
    ;;
  eval)
    # The react stage's policies (runs/react_*) against the built-ins on both presets, full and partial obs.
    low=$FROZEN_LOW
    read -ra seeds <<<"${EVAL_SEEDS:-11 12 13}"
    for task in ${EVAL_TASKS:-DodgeBallReact-v0 DodgeBall-v0}; do
      python -m wdodge.eval --task "$task" --device cuda --num-worlds 1024 --seeds "${seeds[@]}" --low "$low" \
        --controllers still steady random feudal flat --observations full partial \
        --high runs/react_high/policy.pt --high-partial runs/react_high_partial/policy.pt \
        --flat runs/react_e2e_partial/policy.pt --out "$OUT/eval_$task"
    done
    ;;
  profile)
    python bench/profile_epoch.py --preset gpu --out-dir "$OUT"
    ;;
  bench)
    # One after the other, each alone on the card (about 8 minutes in all).
    python bench/capture_divergence.py --out "$OUT/capture/divergence.json" 2>&1 | tail -60
    python bench/collect_speed.py --num-worlds 4096 16384 65536 --steps 100 --out-dir "$OUT/collect"
    python bench/profile_epoch.py --preset gpu --out-dir "$OUT/profile"
    python bench/depth_speed.py --device cuda:0 --num-worlds 1024 8192 32768 --render-every 1 --seconds 1 --rounds 2 \
      --out "$OUT/depth"
    python bench/overlap_speed.py --out-dir "$OUT/overlap"
    ;;
  ddp)
    # One GPU: the plain run and the same run as one torchrun rank, one after the other (not
    # at once: they would share the GPU), MINUTES each; bench_ddp.py tabulates their rates.
    card=$(card)
    low=(--feudal.low-checkpoint "$FROZEN_LOW")
    train ddp_plain train_high gpu "${low[@]}"
    LAUNCH="torchrun --standalone --nproc-per-node 1 -m" train ddp_torchrun1 train_high gpu "${low[@]}"
    python bench/bench_ddp.py --runs plain:1:runs/ddp_plain torchrun:1:runs/ddp_torchrun1 --card "$card" \
      --out "$OUT/ddp.jsonl" | tee "$OUT/ddp.md"
    ;;
  arith)
    # One run per variant, one after the other (not at once: they would share the card), MINUTES
    # each; their rates, minutes to 90 % dodged and curves against env samples and wall time.
    # Every variant names its worlds and precision, whatever the preset's: float32 is the gpu preset
    # before TF32 (4,096 worlds), tf32_w16k today's. The w8k and w16k variants collect the epoch's
    # 4,096,000 env samples over more worlds in fewer steps, at the same updates per sample (4 and 8
    # updates per step). tf32_u1 and tf32_w16k_u4 make half the updates (1 and 4 a step): at the
    # paper's protocol half the updates per sample ended level (docs/reproduction.md).
    epoch="--run.samples-per-epoch 4096000"
    w4k="--num-worlds 4096 $epoch" w8k="--num-worlds 8192 $epoch" w16k="--num-worlds 16384 $epoch"
    half_updates="--sac.utd-ratio 0.000244140625"  # 1 / 4096: half the preset's 1 / 2048
    declare -A variants=(
      [float32]="--sac.precision float32 $w4k" [tf32]="--sac.precision tf32 $w4k" [bf16]="--sac.precision bf16 $w4k"
      [tf32_w8k]="--sac.precision tf32 $w8k" [tf32_w16k]="--sac.precision tf32 $w16k"
      [tf32_u1]="--sac.precision tf32 $w4k $half_updates" [tf32_w16k_u4]="--sac.precision tf32 $w16k $half_updates"
    )
    card=$(card)
    low=(--feudal.low-checkpoint "$FROZEN_LOW")
    # Compile the env's kernels first, so that no variant's first epoch pays for it.
    python bench/bench_env.py --device cuda:0 --num-worlds 4096 --seconds 0.5 --out "$OUT/warmup.jsonl" >/dev/null
    for name in ${VARIANTS:-float32 tf32}; do
      read -ra run_args <<<"${variants[$name]:?unknown variant $name}"
      train "arith_$name" train_high gpu "${low[@]}" "${run_args[@]}"
    done
    # The table and plots hold every variant that finished on this machine, so that a later
    # call's variant (the same card, a lease of calls) joins an earlier call's baseline.
    specs=() curves=()
    for name in float32 tf32 bf16 tf32_w8k tf32_w16k tf32_u1 tf32_w16k_u4; do
      [ -e "runs/arith_$name/summary.json" ] &&
        specs+=("$name:1:runs/arith_$name") curves+=("$name=runs/arith_$name/progress.csv")
    done
    [ ${#specs[@]} -gt 0 ] || { echo "no arith run finished" >&2; exit 1; }
    python bench/bench_ddp.py --runs "${specs[@]}" --card "$card" --out "$OUT/arith.jsonl" | tee "$OUT/arith.md"
    for x in env_samples wall_s; do
      python -m wdodge.experiments.plot_runs --runs "${curves[@]}" --metrics dodged --x "$x" --out "$OUT/arith_$x.png" \
        --title "train_high gpu by variant ($card)"
    done
    ;;
  scaling)
    # train_high gpu data-parallel on n GPUs of this host for each n of GPUS (MINUTES each:
    # 1 2 4 8 at MINUTES=2 fits one call); the preset's worlds and batches of 8,192 on every rank.
    card=$(card)
    count=$(nvidia-smi -L | wc -l)
    low=(--feudal.low-checkpoint "$FROZEN_LOW")
    specs=()
    for n in ${GPUS:-1 2 4 8}; do
      if [ "$n" -gt "$count" ]; then echo "skipping $n GPUs: this host has $count"; continue; fi
      # A failed graphed run (the NCCL all_reduce inside the captured update) is run again eagerly.
      if LAUNCH="torchrun --standalone --nproc-per-node $n -m" train "scale_$n" train_high gpu "${low[@]}"; then
        specs+=("ddp:$n:runs/scale_$n")
      else
        LAUNCH="torchrun --standalone --nproc-per-node $n -m" train "scale_${n}_eager" train_high gpu "${low[@]}" \
          --sac.no-cuda-graph && specs+=("ddp-eager:$n:runs/scale_${n}_eager")
      fi
    done
    python bench/bench_ddp.py --runs "${specs[@]}" --card "$card x $count" --out "$OUT/scaling.jsonl" | tee "$OUT/scaling.md"
    ;;
  sweep)
    # Independent seeds of train_high gpu, PER_DEVICE at a time on each GPU, one summary.
    low=(--feudal.low-checkpoint "$FROZEN_LOW")
    read -ra seeds <<<"${SEEDS:-0 1 2 3}"
    python -m wdodge.train.sweep train_high gpu --seeds "${seeds[@]}" --per-device "${PER_DEVICE:-1}" \
      --dir runs/sweep_high -- "${budget[@]}" "${low[@]}"
    cp runs/sweep_high/sweep_summary.json runs/sweep_high/*.log "$OUT/"
    ;;
  experiment)
    # Every run of the experiment shares the card (PARALLEL at once, staggered starts), for
    # MINUTES each; then its summary, figures and the reaction evaluation. What comes back:
    # summary.json, the figures, eval/, launches.jsonl and each run's log, CSV, summary, config and policy.
    # DEVICE (cuda) runs the training and the evaluation, which would otherwise run on the CPU.
    exp=runs/experiment-${PRESET:-gpu}
    read -ra agents <<<"${AGENTS:-feudal_full feudal_partial}"
    read -ra seeds <<<"${SEEDS:-0 1 2}"
    extra=()
    [ -n "${EXTRA:-}" ] && extra=(--extra="$EXTRA")
    [ "${EVALUATE:-1}" = 0 ] && extra+=(--no-evaluate)
    # A low level of this lease ($LOW, e.g. runs/low/policy.pt of stage low): its card (LOW_CARD
    # for one pretrained elsewhere), and its pretraining seconds from the summary.json beside it.
    if [ -n "${LOW:-}" ]; then
      extra+=(--low-card "${LOW_CARD:-$(card)}")
      [ -e "$(dirname "$LOW")/summary.json" ] && extra+=(--low-summary "$(dirname "$LOW")/summary.json")
    fi
    python -m wdodge.experiments.experiment "${PRESET:-gpu}" --out "$exp" --agents "${agents[@]}" --seeds "${seeds[@]}" \
      --parallel "${PARALLEL:-6}" --max-minutes "$MINUTES" --low "$FROZEN_LOW" --device "${DEVICE:-cuda}" "${extra[@]}"
    cp "$exp"/summary.json "$exp"/launches.jsonl "$exp"/*.png "$exp"/*.log "$OUT/" 2>/dev/null
    [ -d "$exp/eval" ] && cp -r "$exp/eval" "$OUT/eval"
    for run in "$exp"/*-seed*/; do
      name=$(basename "$run")
      for f in progress.csv summary.json config.json policy.pt; do [ -e "$run/$f" ] && cp "$run/$f" "$OUT/${name}_$f"; done
    done
    ;;
  compile)
    python bench/bench_update.py --device cuda --batch-sizes 8192 --modes eager compile graph compile+graph \
      --out "$OUT/update.jsonl"
    ;;
  speed)
    # shellcheck disable=SC2086  # SPEED_FLAGS: more flags, word-split (a CPU dry run: "--device cpu --quick")
    python bench/bench_speed.py --device cuda:0 --out "$OUT/speed" ${SPEED_FLAGS:-}
    # The arithmetic options inside a captured update: graph against eager (CUDA only, ~20 s).
    python -m pytest -q -p no:cacheprovider tests/test_sac_graphed.py tests/test_sac_arithmetic.py 2>&1 | tail -3
    ;;
esac 2>&1 | grep -v "^Module " | tee -a "$OUT/stage_$STAGE.log"
tail -n 3 "$OUT"/*.log
# A device call brings back at most 8 files: the logs and results travel as one archive.
tar -czf "/tmp/$STAGE.tgz" -C "$OUT" --exclude "stage_$STAGE.log" . && find "$OUT" -mindepth 1 ! -name "stage_$STAGE.log" -delete \
  && mv "/tmp/$STAGE.tgz" "$OUT/" && tar -tzvf "$OUT/$STAGE.tgz"
