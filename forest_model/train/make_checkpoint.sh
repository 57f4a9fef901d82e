#!/usr/bin/env bash
# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
#
# Reproduce the shipped checkpoints forest_model/checkpoints/forest_cpu_j.pt (FOREST-J) and
# dlo_cpu.pt from nothing with the training recipe cpu (forest_model/train/recipes.py holds
# every setting; docs/model.md describes the result): simulated stows at the recipe's seeds
# -> stage 1 -> `forest train --recipe cpu` for the mask VAE, the world model (on the
# recipe's DDP processes, one thread each) and the DLO predictor.
#   forest_model/train/make_checkpoint.sh [WORK_DIR]     (default /tmp/forest_ckpt)
# Environment: RECIPE (default cpu); WORLD_ARGS (extra `forest train --stage world` flags,
# e.g. --iters 100 for a smoke run). About 47 minutes on a 2-core CPU.
set -euo pipefail

root="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)"
work="${1:-/tmp/forest_ckpt}"
recipe="${RECIPE:-cpu}"
forest="$root/.venv/bin/forest"
py="$root/.venv/bin/python"
mkdir -p "$work"
# The recipe's data and processes: "seed events height" per line, then the process count.
read -r procs < <("$py" -c "from forest_model.train.recipes import recipe
print(recipe('$recipe').processes)")
bags=()
while read -r seed events height family; do
  bags+=("$work/bag_$seed")
  [ -d "$work/bag_$seed" ] || "$forest" sim --events "$events" --seed "$seed" \
      --height "$height" --world "$family" --out "$work/bag_$seed" --no-progress &
done < <("$py" -c "from forest_model.train.recipes import recipe
d = recipe('$recipe').data
print('\n'.join(f'{s} {d.events_per_seed} {d.height_px} {d.family}' for s in d.seeds))")
wait
"$forest" build-dataset "${bags[@]}" --out "$work/cache" --workers 2
common=(--recipe "$recipe" --cache "$work/cache" --threads 1)
"$forest" train --stage vae "${common[@]}" --out "$work/vae.pt"
cp "$work/vae.png" "$root/forest_model/checkpoints/forest_cpu_j_vae_curve.png"
"$root/.venv/bin/torchrun" --standalone --nproc-per-node "$procs" -m forest_model.cli \
    train --stage world "${common[@]}" --vae "$work/vae.pt" --out "$work/world.pt" \
    --export "$root/forest_model/checkpoints/forest_cpu_j.pt" ${WORLD_ARGS:-}
cp "$work/world.png" "$root/forest_model/checkpoints/forest_cpu_j_curves.png"
# The DLO predictor shipped beside it (frozen mask-VAE encoder, ground-truth post masks only).
"$forest" train --stage dlo "${common[@]}" --vae "$work/vae.pt" \
    --out "$root/forest_model/checkpoints/dlo_cpu.pt"
# The sampling config stored in the checkpoint (strengths 0.8 / 0.8, keep-in-place 0.6,
# 16 samples x 10 steps) was chosen on validation seed 6000:
# docs/experiments/2026-12-13-sampling-strengths-keep-in-place.md.
