#!/bin/bash
# Refine the bundled models' shared decoder with the encoder frozen (issue 4 item 1: >= 30 dB reconstructions).
# The latent space is the encoder's, so both bundled denoisers stay valid unchanged; only the decoder learns to
# read the same latents more sharply (the recipe of Stable Diffusion's ft-MSE decoder), with one more residual block
# per decoder stage (it starts as the identity, so training starts from the bundled reconstructions).
# The bundled decoder is two such refinements, each bundled before the next (lerobot_dcoda/models/bundled/README.md):
#   OUT=outputs/refine STEPS=3500 LR=5e-4 bash tools/refine_bundled_decoder.sh
#   .venv/bin/python tools/bundle_model.py outputs/refine --refinement
#   OUT=outputs/refine2 STEPS=3000 LR=3e-4 BALANCE=true bash tools/refine_bundled_decoder.sh
#   .venv/bin/python tools/bundle_model.py outputs/refine2 --refinement
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PY:-.venv/bin/python}
DATA=${DATA:-outputs/train_data}
OUT=${OUT:-outputs/refine}
STEPS=${STEPS:-3500}
EXTRA=${EXTRA:-1}  # residual blocks added per decoder stage (identity at the start)
LR=${LR:-5e-4}
BALANCE=${BALANCE:-false}  # true: every dataset weighs the same (short-episode tasks are otherwise under-drawn)
INIT_DCODA=${INIT_DCODA:-bundled}
INIT_DMD=${INIT_DMD:-bundled:dmd}
export HF_HUB_OFFLINE=1
source tools/bundled_data.sh  # records what is missing; sets ids, roots
common=(--repo-ids "${ids[@]}" --roots "${roots[@]}" --denoiser-steps 0 --resume)
# 1. the joint model's decoder (the dcoda and dmd bundles share one autoencoder)
$PY -m lerobot_dcoda.cli.main train-model "${common[@]}" --output-dir "$OUT/dcoda" --init "$INIT_DCODA" \
  --autoencoder-train decoder --decoder-extra-blocks $EXTRA --autoencoder-steps $STEPS --autoencoder-lr $LR --balance-datasets $BALANCE --num-threads ${THREADS:-0}
# 2. dmd gets the same autoencoder: same encoder as its init, so its denoisers are kept as they are
$PY -m lerobot_dcoda.cli.main train-model "${common[@]}" --output-dir "$OUT/dmd" --init "$INIT_DMD" \
  --autoencoder "$OUT/dcoda"
echo "refined: $OUT/dcoda $OUT/dmd"
