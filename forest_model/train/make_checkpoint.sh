#!/usr/bin/env bash
# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
#
# Reproduce the shipped checkpoints forest_model/checkpoints/forest_cpu_j.pt (FOREST-J, cpu
# preset) and dlo_cpu.pt from nothing: simulated stows at fixed seeds -> stage 1 -> mask VAE
# -> world model -> DLO predictor.
#   forest_model/train/make_checkpoint.sh [WORK_DIR]     (default /tmp/forest_ckpt)
# Environment: ITERS (world steps, default 4000), VAE_ITERS (default 800), THREADS (1),
# STRENGTH (sampling strength stored in the checkpoint, 0.6: chosen on validation seed 6000,
# where 0.3 / 0.45 / 0.6 / 0.8 / 1.0 gave N-IoU direct 0.357 / 0.363 / 0.372 / 0.343 / 0.335
# and sweep 0.159 / 0.172 / 0.197 / 0.237 / 0.240 for the shipped model, CP+G 0.364 / 0.185),
# WORLD_ARGS (extra `forest train --stage world` flags, e.g. --no-residual-prior).
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)"
work="${1:-/tmp/forest_ckpt}"
forest="$root/.venv/bin/forest"
mkdir -p "$work"
for seed in 101 102; do
  [ -d "$work/bag_$seed" ] || "$forest" sim --events 2500 --seed "$seed" --height 64 \
      --out "$work/bag_$seed" --no-progress &
done
wait
"$forest" build-dataset "$work/bag_101" "$work/bag_102" --out "$work/cache" --workers 2
"$forest" train --stage vae --cache "$work/cache" --out "$work/vae.pt" \
    --iters "${VAE_ITERS:-800}" --batch-size 48 --lr 3e-3 --threads "${THREADS:-1}"
"$forest" train --stage world --cache "$work/cache" --vae "$work/vae.pt" \
    --out "$work/world.pt" --iters "${ITERS:-4000}" --batch-size 64 --lr 2e-3 --eval-every 500 \
    --threads "${THREADS:-1}" --sample-strength "${STRENGTH:-0.6}" ${WORLD_ARGS:-} --export "$root/forest_model/checkpoints/forest_cpu_j.pt"
# The DLO predictor shipped beside it (frozen mask-VAE encoder, ground-truth post masks only).
"$forest" train --stage dlo --cache "$work/cache" --vae "$work/vae.pt" \
    --out "$root/forest_model/checkpoints/dlo_cpu.pt" --iters "${DLO_ITERS:-2000}" --seed 0
