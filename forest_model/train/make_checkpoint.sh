#!/usr/bin/env bash
# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
#
# Reproduce the shipped checkpoints (forest_model/checkpoints/forest_cpu_j.pt and dlo_cpu.pt)
# from nothing: `forest pipeline` runs the recipe's stages in order (forest_model/train/
# pipeline.py; the recipe in forest_model/train/recipes.py holds every setting).
#   forest_model/train/make_checkpoint.sh [WORK_DIR]     (default /tmp/forest_ckpt)
# RECIPE (default cpu) names another recipe, which writes into WORK_DIR instead.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)"
exec "$root/.venv/bin/forest" pipeline --recipe "${RECIPE:-cpu}" --work "${1:-/tmp/forest_ckpt}"
