#!/usr/bin/env bash
# The adaptation curve on the bullet world, as a cell would run it (docs/experiments/
# 2026-12-18-cell-adaptation.md): bullet stows replayed through foresight_node with its
# recording on, `forest adapt` on the first N training stows of that recording from the
# shipped pymunk-only model, then `forest eval` (product protocol) of each model on the
# held-out bullet test seed 7100.
#   bash run_curve.sh WORK [N ...]     (default N: 100 300 1000)
# N above the recording's training pool (3000): the stows of bullet training seeds 7601-7602
# join the recording as two more recordings of that cell (a node recording holds the stow
# topics of the bag it replayed, unchanged), a cache and a split of their own (adapt3_N).
set -euo pipefail
work="$1"; shift
sizes=("${@:-100 300 1000}")
forest=.venv/bin/forest
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
[ -d "$work/train_7600" ] || $forest sim --events 1300 --seed 7600 --engine bullet \
  --world randomized --height 64 --out "$work/train_7600" --no-progress
[ -d "$work/test_7100" ] || $forest sim --events 300 --seed 7100 --engine bullet \
  --world randomized --height 64 --out "$work/test_7100" --no-progress
[ -d "$work/cell/recording" ] || $forest demo --bag "$work/train_7600" --no-planner --events 0 \
  --rate 4 --induct-px-per-m 300 --out "$work/cell" --timeout 1200
eval_of() {  # checkpoint out
  $forest eval --bags "$work/test_7100" --cache "$work/test_7100_cache" --checkpoint "$1" \
    --out "$2" --induct-px-per-m 300 --protocol product --no-multistow --no-dlo --json
}
[ -f "$work/eval_0/metrics.json" ] || eval_of forest_model/checkpoints/forest_cpu_j.pt "$work/eval_0"
for n in ${sizes[@]}; do
  recordings=("$work/cell/recording") cache="$work/cell_cache" run="adapt_$n"
  if [ "$n" -gt 1000 ]; then
    for seed in 7601 7602; do
      [ -d "$work/train_$seed" ] || $forest sim --events 1500 --seed $seed --engine bullet \
        --world randomized --height 64 --out "$work/train_$seed" --no-progress
      recordings+=("$work/train_$seed")
    done
    cache="$work/cell3_cache" run="adapt3_$n"
  fi
  [ -f "$work/$run/adapt.json" ] || $forest adapt "${recordings[@]}" \
    --out "$work/$run" --cache "$cache" --induct-px-per-m 300 --max-stows "$n" \
    --no-progress
  adapted="$work/$run/world_adapted.pt"       # what training made, whatever the verdict
  [ -f "$adapted" ] || adapted="$work/$run/world.pt"
  [ -f "$work/eval_$n/metrics.json" ] || eval_of "$adapted" "$work/eval_$n"
done
