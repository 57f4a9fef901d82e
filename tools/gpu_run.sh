#!/usr/bin/env bash
# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
#
# The paper-size model on one GPU machine in one call of about 10 minutes: the recipe
# paper-short (forest_model/train/recipes.py holds every setting) by `forest pipeline`, then
# `forest eval --protocol both` on test seed 2000; WORK_DIR/pipeline.md times every step.
#   tools/gpu_run.sh [WORK_DIR]                      (default /tmp/forest_gpu_run)
# Without network, the wheels of tools/gpu_wheels.sh (carried in .whl/) go to /tmp/site.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)" work="${1:-/tmp/forest_gpu_run}"
py="${PYTHON:-$( [ -x "$root/.venv/bin/python" ] && echo "$root/.venv/bin/python" || echo python3)}"
export PYTHONPATH="/tmp/site:$root${PYTHONPATH:+:$PYTHONPATH}"
"$py" -c 'import pymunk, mcap, rosbags' 2>/dev/null || "$py" -m pip install -q --no-index \
    --no-deps --target /tmp/site "$root"/.whl/*.whl
forest() { "$py" -m forest_model.cli "$@"; }
forest pipeline --recipe paper-short --device cuda --work "$work" --no-progress
[ -d "$work/test_2000" ] || forest sim --events 200 --seed 2000 --height 128 --out "$work/test_2000"
forest eval --checkpoint "$work/forest_paper-short_j.pt" --dlo "$work/dlo_paper-short.pt" \
    --bags "$work/test_2000" --out "$work/eval" --protocol both --device cuda --no-multistow
