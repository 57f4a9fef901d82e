#!/usr/bin/env bash
# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
#
# Reproduce the shipped checkpoints forest_model/checkpoints/forest_cpu_j.pt (FOREST-J) and
# dlo_cpu.pt from nothing with the training recipe cpu (forest_model/train/recipes.py holds
# every setting; docs/model.md describes the result): simulated stows at the recipe's seeds
# -> stage 1 -> `forest train --recipe cpu` for the mask VAE, the learned placement prior
# (when the recipe's model has learned_prior), the world model (on the recipe's DDP
# processes, one thread each) and the DLO predictor.
#   forest_model/train/make_checkpoint.sh [WORK_DIR]     (default /tmp/forest_ckpt)
# Environment: RECIPE (default cpu; another recipe writes forest_<recipe>_j.pt and
# dlo_<recipe>.pt into WORK_DIR instead); WORLD_ARGS (extra `forest train --stage world` flags,
# e.g. --iters 100 for a smoke run); STAGES=data (simulate and build WORK_DIR/cache, then
# stop). About 47 minutes on a 2-core CPU.
set -euo pipefail

root="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)"
work="${1:-/tmp/forest_ckpt}"
recipe="${RECIPE:-cpu}"
forest="$root/.venv/bin/forest"
py="$root/.venv/bin/python"
mkdir -p "$work"
# The recipe's data and processes: "seed events height" per line, then the process count.
read -r procs learned < <("$py" -c "from forest_model.train.recipes import recipe
r = recipe('$recipe')
print(r.processes, int(r.model.learned_prior))")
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
# STAGES=data: the recipe's sample cache only (tools/paper_variants.sh trains on it).
[ "${STAGES:-all}" = data ] && exit 0
common=(--recipe "$recipe" --cache "$work/cache" --threads 1)
# The recipe cpu replaces the shipped files; any other recipe writes its own into WORK_DIR.
if [ "$recipe" = cpu ]; then
  dest="$root/forest_model/checkpoints" world_file=forest_cpu_j dlo_file=dlo_cpu
else
  dest="$work" world_file="forest_${recipe}_j" dlo_file="dlo_${recipe}"
fi
"$forest" train --stage vae "${common[@]}" --out "$work/vae.pt"
cp "$work/vae.png" "$dest/${world_file}_vae_curve.png"
prior=()
if [ "$learned" = 1 ]; then
  # The learned placement prior (world/placement.py) on every core; the world stage encodes
  # the new item's slot prior with it and stores it in the world checkpoint.
  "$forest" train --stage placement --recipe "$recipe" --cache "$work/cache" --threads 0 \
      --out "$work/placement.pt"
  cp "$work/placement.png" "$dest/${world_file}_placement_curve.png"
  prior=(--placement "$work/placement.pt")
fi
"$root/.venv/bin/torchrun" --standalone --nproc-per-node "$procs" -m forest_model.cli \
    train --stage world "${common[@]}" --vae "$work/vae.pt" "${prior[@]}" \
    --out "$work/world.pt" --export "$dest/$world_file.pt" ${WORLD_ARGS:-}
cp "$work/world.png" "$dest/${world_file}_curves.png"
# The DLO predictor shipped beside it (frozen mask-VAE encoder, ground-truth post masks only).
"$forest" train --stage dlo "${common[@]}" --vae "$work/vae.pt" --out "$dest/$dlo_file.pt"
# The sampling config stored in the checkpoint (the recipe's: strengths 0.4 direct / 0.8
# sweep, keep-in-place 0.6, the new item kept at its prior from IoU 0.3, 16 samples x 10
# steps) was chosen on validation seed 6000 (docs/experiments/).
