#!/usr/bin/env bash
# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
#
# Train the FOREST variants of the paper's tables (`forest paper-tables --variants WORK_DIR`):
#   tools/paper_variants.sh [WORK_DIR] [NAME...]      (default /tmp/forest_variants, all)
# NAME: J (the reference, trained like the others), DI, SI, J-noRGB, J-noProp, J-noRGB-noProp,
# paper-arch (no slot prior, no intent map, no residual prior, epsilon prediction). Each is
# WORK_DIR/forest_<NAME>.pt (about 4.6 MB; not tracked), trained with the recipe cpu-ablation
# (forest_model/train/recipes.py: the cpu recipe at 2000 world steps) on the cpu recipe's data
# (simulated into WORK_DIR by forest_model/train/make_checkpoint.sh's data steps, or reused
# when WORK_DIR/cache exists) with the shipped model's mask VAE, so that the variants differ
# in the one switch only. About 9 minutes per variant on a 2-core CPU; an existing file is
# kept (delete it to retrain). ITERS=8000 trains at the cpu recipe's full world budget.
set -euo pipefail

root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
work="${1:-/tmp/forest_variants}"
shift || true
names=("$@")
[ ${#names[@]} -gt 0 ] || names=(J DI SI J-noRGB J-noProp J-noRGB-noProp paper-arch)
mkdir -p "$work"
[ -f "$work/cache/index.json" ] || STAGES=data "$root/forest_model/train/make_checkpoint.sh" "$work"
for name in "${names[@]}"; do
  case "$name" in
    J) flags=() ;;
    DI|SI) flags=(--variant "$name") ;;
    J-noRGB) flags=(--no-rgb) ;;
    J-noProp) flags=(--no-props) ;;
    J-noRGB-noProp) flags=(--no-rgb --no-props) ;;
    paper-arch) flags=(--no-slot-prior --no-residual-prior --no-intent-map --prediction epsilon) ;;
    *) echo "paper_variants.sh: unknown variant $name" >&2; exit 2 ;;
  esac
  [ -f "$work/forest_$name.pt" ] && { echo "$work/forest_$name.pt exists, kept"; continue; }
  echo "== $name"
  "$root/.venv/bin/torchrun" --standalone --nproc-per-node 2 -m forest_model.cli \
      train --stage world --recipe cpu-ablation --cache "$work/cache" --threads 1 \
      --vae "$root/forest_model/checkpoints/forest_cpu_j.pt" --out "$work/$name.full.pt" \
      --export "$work/forest_$name.pt" ${ITERS:+--iters "$ITERS"} "${flags[@]}"
done
