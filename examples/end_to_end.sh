#!/usr/bin/env bash
# record -> train-model (fine-tune the bundled D-CODA model) -> augment -> train ACT -> eval, on a small CPU config.
#   bash examples/end_to_end.sh [task] [workdir]
#   STEPS=20 EVAL_EPISODES=2 FT_STEPS=20 bash examples/end_to_end.sh   # a quick smoke run of the whole flow
# With the defaults (1500 ACT steps at 128 px) ACT training dominates: ~0.5 s/step on 2 idle cores;
# the fine-tune (FT_STEPS=300 denoiser steps on the bundled model) takes a few minutes.
set -euo pipefail
cd "$(dirname "$0")/.."
TASK=${1:-coordinated_lift_ball}
WORK=${2:-outputs/example_$TASK}
STEPS=${STEPS:-1500}
EVAL_EPISODES=${EVAL_EPISODES:-10}
FT_STEPS=${FT_STEPS:-300}
export HF_HUB_OFFLINE=1
BIN=.venv/bin

# 1. Demonstrations from the scripted expert (seeds 0.., successful episodes only).
$BIN/lerobot-dcoda record --task "$TASK" --num-episodes 10 --repo-id "local/${TASK}" --root "$WORK/demos" --overwrite

# 2. Fine-tune the bundled synthesis model on these demos (autoencoder kept, joint denoiser trained further).
$BIN/lerobot-dcoda train-model --repo-id "local/${TASK}" --root "$WORK/demos" --init bundled \
  --output-dir "$WORK/model" --autoencoder-steps 0 --denoiser-steps "$FT_STEPS" --save-every "$FT_STEPS" --overwrite

# 3. D-CODA: every 6th state replaced by a perturbed twin with synthesised wrist views and IK-relabelled joints.
$BIN/lerobot-dcoda augment --repo-id "local/${TASK}" --root "$WORK/demos" \
  --output-repo-id "local/${TASK}_dcoda" --output-root "$WORK/augmented" --synthesizer dcoda --model "$WORK/model" \
  --overwrite
$BIN/lerobot-dcoda visualize --repo-id "local/${TASK}_dcoda" --root "$WORK/augmented" --output-dir "$WORK/visualize"

# 4. ACT on original + augmented data: the paper's config, shrunk to fit a CPU (smaller model, few steps,
#    lr 1e-4: the paper's 1e-5 left lift-ball at 0/30 successes after 1500 steps, 1e-4 reached 6/30 with the
#    original 10 demos alone; benchmarks/downstream.py's CPU config).
rm -rf "$WORK/train"
$BIN/lerobot-train --config_path=policies/act_dcoda_chunk15.yaml \
  --dataset.repo_id="local/${TASK}_dcoda" --dataset.root="$WORK/augmented" \
  --policy.device=cpu --policy.dim_model=256 --policy.dim_feedforward=1024 --policy.n_decoder_layers=1 \
  --policy.optimizer_lr=1e-4 --policy.optimizer_lr_backbone=1e-4 \
  --batch_size=8 --steps="$STEPS" --save_freq="$STEPS" --num_workers=0 --output_dir="$WORK/train"

# 5. Success rate in the simulator, seeds disjoint from the demonstrations.
$BIN/lerobot-dcoda eval --policy-path "$WORK/train/checkpoints/last/pretrained_model" --task "$TASK" \
  --n-episodes "$EVAL_EPISODES" --output-dir "$WORK/eval"
