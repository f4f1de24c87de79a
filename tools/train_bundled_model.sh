#!/bin/bash
# The bundled synthesis models' recipe (lerobot_dcoda/models/bundled/README.md): multi-task simulator data,
# one autoencoder, then the joint `dcoda` denoiser and the per-arm `dmd` baseline with the same budget, concurrently.
#   DATA=/work/data OUT=outputs/bundled_training bash tools/train_bundled_model.sh
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PY:-.venv/bin/python}
DATA=${DATA:-outputs/train_data}
OUT=${OUT:-outputs/bundled_training}
AE_STEPS=${AE_STEPS:-4000}
DEN_STEPS=${DEN_STEPS:-6000}
export HF_HUB_OFFLINE=1
source tools/bundled_data.sh  # records what is missing; sets ids, roots
# --scene-motion none: the bundled models' first training used static-warp pairs (one cache for both); the
# bundled dcoda was then fine-tuned on scene-motion pairs (lerobot_dcoda/models/bundled/README.md, step 5)
common=(--repo-ids "${ids[@]}" --roots "${roots[@]}" --cache-dir "$OUT/cache" --resume --scene-motion none)
# 1. the autoencoder (both variants share it)
$PY -m lerobot_dcoda.cli.main train-model "${common[@]}" --output-dir "$OUT/autoencoder" \
  --autoencoder-steps $AE_STEPS --denoiser-steps 0 --num-threads ${AE_THREADS:-0}
# 2. the denoisers, one thread each: dcoda builds the pair cache first, dmd waits for it
OMP_NUM_THREADS=1 $PY -m lerobot_dcoda.cli.main train-model "${common[@]}" --output-dir "$OUT/dcoda" --variant dcoda \
  --autoencoder "$OUT/autoencoder" --denoiser-steps $DEN_STEPS --num-threads 1 --progress false > "$OUT/dcoda.log" 2>&1 &
until ls "$OUT"/cache/pairs_*.pt >/dev/null 2>&1; do sleep 20; done
sleep 30
OMP_NUM_THREADS=1 $PY -m lerobot_dcoda.cli.main train-model "${common[@]}" --output-dir "$OUT/dmd" --variant dmd \
  --autoencoder "$OUT/autoencoder" --denoiser-steps $DEN_STEPS --num-threads 1 --progress false > "$OUT/dmd.log" 2>&1
wait
echo "trained: $OUT/dcoda $OUT/dmd"
