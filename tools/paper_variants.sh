#!/usr/bin/env bash
# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
#
# Train the FOREST variants of the paper's tables (`forest paper-tables --variants WORK_DIR`):
#   tools/paper_variants.sh [WORK_DIR] [NAME...]      (default /tmp/forest_variants, all)
# NAME: a variant of forest_model/train/recipes.py's ABLATIONS (J, the reference trained like
# the others, DI, SI, J-noRGB, J-noProp, J-noRGB-noProp, paper-arch), each a recipe of its own
# (ABLATION_RECIPES: cpu-ablation, the cpu recipe at 2000 world steps, with the variant's
# switches). Each is WORK_DIR/forest_<NAME>.pt (about 4.6 MB; not tracked), trained on the cpu
# recipe's data
# (simulated into WORK_DIR by `forest pipeline --stages data`, or reused
# when WORK_DIR/cache exists) with the shipped model's mask VAE, so that the variants differ
# in the one switch only. About 9 minutes per variant on a 2-core CPU; an existing file is
# kept (delete it to retrain). ITERS=8000 trains at the cpu recipe's full world budget.
set -euo pipefail

root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
work="${1:-/tmp/forest_variants}"
shift || true
mkdir -p "$work"
[ -f "$work/cache/index.json" ] || "$root/.venv/bin/forest" pipeline --stages data --work "$work"
# name recipe, one line per variant asked for (all by default); an unknown name is an error
"$root/.venv/bin/python" -c 'import sys
from forest_model.train.recipes import ABLATION_RECIPES as R
bad = [n for n in sys.argv[1:] if n not in R]
sys.exit(f"paper_variants.sh: unknown variant(s) {bad}; expected {list(R)}") if bad else None
print("\n".join(f"{n} {R[n]}" for n in (sys.argv[1:] or R)))' "$@" |
while read -r name recipe; do
  [ -f "$work/forest_$name.pt" ] && { echo "$work/forest_$name.pt exists, kept"; continue; }
  echo "== $name (recipe $recipe)"
  "$root/.venv/bin/torchrun" --standalone --nproc-per-node 2 -m forest_model.cli \
      train --stage world --recipe "$recipe" --cache "$work/cache" --threads 1 \
      --vae "$root/forest_model/checkpoints/forest_cpu_j.pt" --out "$work/$name.full.pt" \
      --export "$work/forest_$name.pt" ${ITERS:+--iters "$ITERS"} </dev/null
done
