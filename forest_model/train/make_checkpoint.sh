#!/usr/bin/env bash
# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
#
# Reproduce the shipped checkpoints forest_model/checkpoints/forest_cpu_j.pt (FOREST-J, cpu
# preset) and dlo_cpu.pt from nothing: simulated stows at fixed seeds -> stage 1 -> mask VAE
# -> world model -> DLO predictor.
#   forest_model/train/make_checkpoint.sh [WORK_DIR]     (default /tmp/forest_ckpt)
# Environment: ITERS (world steps, default 8000), PROCS (DDP processes for the world model,
# default 2, one thread each; 64 stows per step in all), VAE_ITERS (default 800), THREADS (1),
# STRENGTH / SWEEP_STRENGTH (sampling strengths of direct / sweep inserts stored in the
# checkpoint) and SNAP_IOU (keep-in-place threshold), all inference-only and chosen on
# validation seed 6000, see the closing comment of this file,
# WORLD_ARGS (extra `forest train --stage world` flags, e.g. --no-residual-prior).
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)"
work="${1:-/tmp/forest_ckpt}"
forest="$root/.venv/bin/forest"
mkdir -p "$work"
for seed in 101 102 103 104; do
  [ -d "$work/bag_$seed" ] || "$forest" sim --events 2500 --seed "$seed" --height 64 \
      --out "$work/bag_$seed" --no-progress &
done
wait
"$forest" build-dataset "$work"/bag_10[1-4] --out "$work/cache" --workers 2
"$forest" train --stage vae --cache "$work/cache" --out "$work/vae.pt" \
    --iters "${VAE_ITERS:-800}" --batch-size 48 --lr 3e-3 --threads "${THREADS:-1}"
cp "$work/vae.png" "$root/forest_model/checkpoints/forest_cpu_j_vae_curve.png"
procs="${PROCS:-2}"
"$root/.venv/bin/torchrun" --standalone --nproc-per-node "$procs" -m forest_model.cli \
    train --stage world --cache "$work/cache" --vae "$work/vae.pt" \
    --out "$work/world.pt" --iters "${ITERS:-8000}" --batch-size $((64 / procs)) --lr 2e-3 \
    --eval-every 1000 --threads "${THREADS:-1}" --sample-strength "${STRENGTH:-0.8}" \
    --sweep-strength "${SWEEP_STRENGTH:-0.8}" --snap-iou "${SNAP_IOU:-0.6}" ${WORLD_ARGS:-} \
    --export "$root/forest_model/checkpoints/forest_cpu_j.pt"
cp "$work/world.png" "$root/forest_model/checkpoints/forest_cpu_j_curves.png"
# The DLO predictor shipped beside it (frozen mask-VAE encoder, ground-truth post masks only).
"$forest" train --stage dlo --cache "$work/cache" --vae "$work/vae.pt" \
    --out "$root/forest_model/checkpoints/dlo_cpu.pt" --iters "${DLO_ITERS:-2000}" --seed 0
# Sampling strengths, chosen on validation seed 6000 (forest sim --events 160 --seed 6000;
# 62 direct / 77 sweep successful stows, CP+G N-IoU 0.364 / 0.185) for the model this
# script trained (8000 steps): direct / sweep N-IoU at 0.45 0.6 0.8 1.0:
#   direct 0.379 0.432 0.449 0.437   sweep 0.269 (0.6) 0.321 (0.8) 0.323 (1.0)
# 0.8 for both: the best direct value, and sweeps within 0.002 of 1.0 at 40 instead of 50
# denoiser passes.
# Keep-in-place threshold (--snap-iou), same validation stows, strengths 0.8: direct / sweep
# O-IoU (N-IoU) at off 0.97 0.9 0.8 0.7 0.6 0.5 0.0:
#   direct 0.949 0.952 0.959 0.963 0.965 0.965 0.969 0.969 (N 0.449 at every value)
#   sweep  0.499 0.500 0.508 0.515 0.520 0.526 0.527 0.520 (N 0.321 0.321 0.323 0.323 0.323
#          0.322 0.317 0.256); CP+G O-IoU 0.969 / 0.523. 0.6: the sweep N-IoU is kept and the
#   O-IoU of both modes is within 0.004 of its best.
