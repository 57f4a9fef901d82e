#!/usr/bin/env bash
# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
#
# The paper-size model (recipe paper: R = 128, the 55M-parameter DiT) end to end on one GPU
# machine with no network, in one call: simulated stows at seeds of their own -> stage 1 ->
# `forest train --recipe paper` for the mask VAE, the world model and the DLO predictor ->
# `forest eval --protocol both --device cuda` on a fresh test set at seed 2000 ->
# WORK_DIR/report.md (settings, a timings table, nvidia-smi / torch / CUDA versions, the
# training summaries, the test-set N-IoU and eval's own report).
#   tools/gpu_run.sh [WORK_DIR]                 (default /tmp/forest_gpu_run)
# Packages: when PYTHON cannot import pymunk, mcap and rosbags, the wheels in .whl/
# (tools/gpu_wheels.sh downloads them; carry .whl to the GPU machine) are installed into
# /tmp/site; forest_model runs from this source tree (PYTHONPATH). PYTHON: .venv/bin/python
# when there is one, else python3.
# The defaults (DEVICE=cuda) are sized for one H100 with 16 cores and a 10-minute limit:
# 16 seeds x 600 events at height 128 (simulation and stage 1: about 40 s), 3000 VAE steps,
# then a CAL_ITERS-step calibration of the world stage on a small cache of its own (seed
# CAL_SEED) that measures its stows/s and its CPU encoding rate and sets WORLD_ITERS (auto)
# so that the world stage's training loop takes min(WORLD_SECONDS, what TIME_BUDGET leaves
# after RESERVE_S and the encoding) seconds. The DLO predictor trains beside the world model
# (its encoding is CPU-bound, one core). cuBLAS may use TF32 (TF32=0: full fp32). The
# evaluation runs under a timeout that ends it by HARD_LIMIT. Everything is written under
# WORK_DIR (a bag directory already there is reused); with OUT set, report.md, timings.md,
# eval's metrics.json and niou_by_bucket.png, vae_curve.png, world_curves.png and run.log
# (7 files, no checkpoints) are copied to OUT after every phase, so that a run cut short
# still leaves what it did.
# Environment (default): DEVICE (cuda), SEEDS ("201 ... 216"), EVENTS_PER_SEED (600), HEIGHT
# (128), VAE_ITERS (3000), WORLD_ITERS (auto, or a number: no calibration), WORLD_SECONDS
# (240), TIME_BUDGET (540 s, the whole run), RESERVE_S (170 s: the world stage's load, save
# and held-out scoring, and the evaluation), HARD_LIMIT (590 s on cuda, 0 = none on cpu),
# CAL_ITERS (100), CAL_SEED (299), CAL_EVENTS (240), BATCH (64 stows per world step), HOLDOUT
# (8 held-out stows, scored on the CPU at the end of the world stage), EVAL_EVERY (0: at the
# end only), DLO_ITERS (2000), DLO_STOWS (1500, the first stows of the cache), TEST_EVENTS
# (200), PRODUCT (cpu: eval's product protocol at that recipe's sampling config, 16 samples x
# 10 steps at strength 0.4 direct / 0.8 sweep, the shipped model's; checkpoint: the
# checkpoint's own, which for recipe paper is the paper's protocol again), EVAL_ARGS (extra `forest eval` flags, e.g.
# --no-multistow), WORLD_ARGS (extra `forest train --stage world` flags for the calibration
# and the world stage: a smaller model for tiny CPU runs, or e.g. --lr), WORKERS (nproc).
# A tiny run on a CPU (about 6 minutes on 2 busy cores):
#   DEVICE=cpu EVENTS_PER_SEED=40 SEEDS="201 202" WORLD_ITERS=20 VAE_ITERS=20 DLO_ITERS=20 \
#       TEST_EVENTS=30 BATCH=8 WORLD_ARGS="--width 64 --depth 2" tools/gpu_run.sh /tmp/gpu_tiny
# Training never uses the project's test or validation seeds (2000, 3000, 6000, 6100, 9100,
# 9200, 9300); the test set here is seed 2000.
set -euo pipefail

root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
work="${1:-/tmp/forest_gpu_run}"
DEVICE="${DEVICE:-cuda}"
SEEDS="${SEEDS:-$(seq -s ' ' 201 216)}"
EVENTS_PER_SEED="${EVENTS_PER_SEED:-600}"
HEIGHT="${HEIGHT:-128}"
VAE_ITERS="${VAE_ITERS:-3000}"
WORLD_ITERS="${WORLD_ITERS:-auto}"
WORLD_SECONDS="${WORLD_SECONDS:-240}"
CAL_ITERS="${CAL_ITERS:-100}"
CAL_SEED="${CAL_SEED:-299}"
CAL_EVENTS="${CAL_EVENTS:-240}"
RESERVE_S="${RESERVE_S:-170}"
TIME_BUDGET="${TIME_BUDGET:-540}"
BATCH="${BATCH:-64}"
HOLDOUT="${HOLDOUT:-8}"
EVAL_EVERY="${EVAL_EVERY:-0}"
DLO_ITERS="${DLO_ITERS:-2000}"
DLO_STOWS="${DLO_STOWS:-1500}"
TEST_EVENTS="${TEST_EVENTS:-200}"
TEST_SEED=2000
EVAL_ARGS="${EVAL_ARGS:-}"
PRODUCT="${PRODUCT:-cpu}"
WORLD_ARGS="${WORLD_ARGS:-}"
WORKERS="${WORKERS:-$(nproc)}"
if [ "$DEVICE" = cuda ]; then default_limit=590; else default_limit=0; fi
HARD_LIMIT="${HARD_LIMIT:-$default_limit}"
if [ "${TF32:-1}" = 1 ]; then export TORCH_ALLOW_TF32_CUBLAS_OVERRIDE=1; fi
if [ -z "${PYTHON:-}" ]; then
  if [ -x "$root/.venv/bin/python" ]; then PYTHON="$root/.venv/bin/python"; else PYTHON=python3; fi
fi
py="$PYTHON"
for seed in $SEEDS $CAL_SEED; do
  case " 2000 3000 6000 6100 9100 9200 9300 " in
    *" $seed "*) echo "gpu_run.sh: seed $seed is a test or validation seed, not for training" >&2
                 exit 2 ;;
  esac
done

# This run's outputs only (bags and sample caches already in WORK_DIR are reused).
rm -rf "$work/eval" "$work/logs" "$work"/{report.md,timings.md,calibration.txt,settings.md,env.md}
rm -f "$work"/{vae,world,dlo,forest_paper_j}.{pt,png}
mkdir -p "$work/logs"
log="$work/run.log"
: > "$log"
exec > >(tee -a "$log") 2>&1
t_start=$SECONDS
phase="setup" phase_t0=$SECONDS
timings="$work/timings.tsv"
: > "$timings"
say() { printf '[%s +%4ds] %s\n' "$(date +%H:%M:%S)" "$((SECONDS - t_start))" "$*"; }
begin() { phase="$1" phase_t0=$SECONDS; say "== $1: ${2:-}"; }
end() {
  printf '%s\t%d\t%s\n' "$phase" "$((SECONDS - phase_t0))" "${1:-}" >> "$timings"
  say "== $phase done in $((SECONDS - phase_t0)) s${1:+ ($1)}"
  publish
}
forest() { "$py" -m forest_model.cli "$@"; }
die() { echo "gpu_run.sh: $*" >&2; exit 1; }
# The JSON summary line a `forest train` log ends with, formatted (floats to 3 places).
summary() {
  grep '^{' "$1" | tail -n1 | "$py" -c 'import json, sys
d = {k: round(v, 3) if isinstance(v, float) else v for k, v in json.load(sys.stdin).items()}
print(sys.argv[1].format(**d))' "$2" || true
}
# Progress bars out of the logs: TQDM_DISABLE for the bars that leave it to tqdm, this filter
# for the others (forest eval draws its own).
export TQDM_DISABLE=1
quiet() { tr '\r' '\n' | sed -u -E '/^[^|]*: +[0-9]+%\|/d; /^ *$/d'; }

# The report: run settings, timings, environment, training summaries, then eval's report.
publish() {
  "$py" - "$work" "$timings" "${status:-running}" <<'EOF' || true
import json, os, sys
from pathlib import Path
work, timings, status = Path(sys.argv[1]), Path(sys.argv[2]), sys.argv[3]
rows = [line.split('\t') for line in timings.read_text().splitlines() if line.strip()]
tab = ['| phase | seconds | notes |', '|---|---:|---|']
tab += [f'| {r[0]} | {r[1]} | {r[2] if len(r) > 2 else ""} |' for r in rows]
total = sum(int(r[1]) for r in rows if not r[0].endswith('(concurrent)'))
tab.append(f'| **total** | **{total}** | {status} |')
env = (work / 'env.md').read_text() if (work / 'env.md').is_file() else ''
(work / 'timings.md').write_text('# gpu_run.sh timings\n\n' + '\n'.join(tab) + '\n\n' + env)
out = ['# FOREST paper-size run (tools/gpu_run.sh)', '', f'Status: **{status}**', '']
if (work / 'settings.md').is_file():
    out += [(work / 'settings.md').read_text()]
out += ['## Timings', ''] + tab + ['', env, '## Training', '']
for name in ('vae', 'calibrate', 'world', 'dlo'):
    f = work / 'logs' / f'{name}.log'
    if f.is_file():
        lines = [x for x in f.read_text().splitlines() if x.startswith(('{', 'dlo', 'step ',
                                                                         'paper', '--holdout'))]
        if lines:
            out += [f'{name}:', '', *[f'    {x}' for x in lines[-4:]], '']
for f in ('calibration.txt',):
    if (work / f).is_file():
        out += ['World-stage sizing: ' + (work / f).read_text().strip(), '']
metrics = work / 'eval' / 'metrics.json'
if metrics.is_file():
    m = json.loads(metrics.read_text())
    out += ['## Test set (seed 2000): N-IoU by mode', '']
    for mode, entry in m['post_iou'].items():
        cells = ', '.join(f'{k} {v["n_iou"]:.3f}' for k, v in entry['methods'].items()
                          if v.get('n_iou') is not None)
        out.append(f'- {mode} ({entry["count"]} events): {cells}')
    out += ['',
            '\n'.join('#' + x if x.startswith('#') else x for x in
                      (work / 'eval' / 'report.md').read_text().replace('](', '](eval/')
                      .splitlines())]
(work / 'report.md').write_text('\n'.join(out) + '\n')
EOF
  if [ -n "${OUT:-}" ]; then
    mkdir -p "$OUT"
    for f in report.md timings.md eval/metrics.json vae.png world.png eval/niou_by_bucket.png; do
      [ -f "$work/$f" ] && cp "$work/$f" "$OUT/" || true
    done
    [ -f "$OUT/vae.png" ] && mv "$OUT/vae.png" "$OUT/vae_curve.png"
    [ -f "$OUT/world.png" ] && mv "$OUT/world.png" "$OUT/world_curves.png"
    tail -c 4000000 "$log" > "$OUT/run.log" || true
  fi
}
finish() {
  local rc=$?
  if [ "$rc" != 0 ]; then
    status="FAILED (exit $rc) in phase $phase"
    [ "$rc" = 124 ] && status="$status: its timeout (HARD_LIMIT $HARD_LIMIT s)"
    printf '%s\t%d\t%s\n' "$phase" "$((SECONDS - phase_t0))" "failed, exit $rc" >> "$timings"
  else
    status="complete"
  fi
  publish
  [ -f "$work/timings.md" ] && sed -n '3,/^$/p' "$work/timings.md"
  say "gpu_run.sh: $status; $work/report.md"
}
trap finish EXIT

# -- 1. packages and environment ------------------------------------------------------------
begin install "python $py"
shopt -s nullglob
wheels=("$root"/.whl/*.whl)
shopt -u nullglob
if [ ${#wheels[@]} -gt 0 ] && ! "$py" -c 'import pymunk, mcap, rosbags' 2>/dev/null; then
  if "$py" -m pip --version > /dev/null 2>&1; then
    "$py" -m pip install -q --no-index --no-deps --no-compile --no-cache-dir --upgrade \
        --target /tmp/site "${wheels[@]}"
  else  # no pip: a wheel is a zip of what site-packages gets
    for w in "${wheels[@]}"; do "$py" -m zipfile -e "$w" /tmp/site; done
  fi
  export PYTHONPATH="/tmp/site:$root"
  note="${#wheels[@]} wheels -> /tmp/site"
else
  export PYTHONPATH="$root${PYTHONPATH:+:$PYTHONPATH}"
  note="packages importable, nothing installed"
fi
"$py" -c 'import pymunk, mcap, rosbags, torch, cv2, scipy, matplotlib, tqdm, forest_model'
{
  echo '## Environment'
  echo
  echo '```'
  nvidia-smi -L 2>/dev/null || echo "nvidia-smi: not available"
  "$py" - <<'EOF'
import os, platform, torch
print(f'python {platform.python_version()}, torch {torch.__version__}, '
      f'CUDA {torch.version.cuda}, cuDNN {torch.backends.cudnn.version()}')
if torch.cuda.is_available():
    print(f'device: {torch.cuda.get_device_name(0)}, '
          f'{torch.cuda.get_device_properties(0).total_memory / 2**30:.0f} GiB')
print(f'CPU cores: {os.cpu_count()}, TORCH_ALLOW_TF32_CUBLAS_OVERRIDE='
      f'{os.environ.get("TORCH_ALLOW_TF32_CUBLAS_OVERRIDE", "unset")}')
EOF
  echo '```'
} > "$work/env.md"
cat "$work/env.md"
res="$("$py" -c 'from forest_model.train.recipes import recipe
print(recipe("paper").model.resolution)')"
if [ "$DEVICE" = cuda ]; then
  "$py" -c 'import torch, sys; sys.exit(0 if torch.cuda.is_available() else 1)' \
      || die "DEVICE=cuda but torch sees no CUDA device (DEVICE=cpu for a CPU run)"
fi
cat > "$work/settings.md" <<EOF
Recipe paper (R = $res) on $DEVICE: training seeds $SEEDS, $EVENTS_PER_SEED events each at
height $HEIGHT; VAE $VAE_ITERS steps; world WORLD_ITERS=$WORLD_ITERS (batch $BATCH,
held-out $HOLDOUT stows${WORLD_ARGS:+, flags $WORLD_ARGS}); DLO $DLO_ITERS steps on
the first $DLO_STOWS stows; test set seed $TEST_SEED, $TEST_EVENTS events;
${EVAL_ARGS:+eval flags $EVAL_ARGS; }$WORKERS workers.

EOF
end "$note"

# -- 2. simulation: every seed in parallel, the test set and the calibration set beside ------
begin sim "seeds $SEEDS x $EVENTS_PER_SEED events, test seed $TEST_SEED x $TEST_EVENTS"
pids=() names=() bags=()
sim() {  # seed events dir
  if [ -d "$3" ]; then return 0; fi
  forest sim --events "$2" --seed "$1" --height "$HEIGHT" --out "$3" --no-progress \
      > "$work/logs/sim_$1.log" 2>&1 &
  pids+=($!) names+=("sim seed $1")
}
for seed in $SEEDS; do
  bags+=("$work/bags/seed_$seed")
  sim "$seed" "$EVENTS_PER_SEED" "$work/bags/seed_$seed"
done
sim "$TEST_SEED" "$TEST_EVENTS" "$work/test_$TEST_SEED"
if [ "$WORLD_ITERS" = auto ]; then sim "$CAL_SEED" "$CAL_EVENTS" "$work/cal_$CAL_SEED"; fi
for i in "${!pids[@]}"; do
  wait "${pids[$i]}" || { cat "$work/logs/sim_"*.log >&2; die "${names[$i]} failed"; }
done
events=$(( $(wc -w <<< "$SEEDS") * EVENTS_PER_SEED ))
took=$((SECONDS - phase_t0 > 0 ? SECONDS - phase_t0 : 1))
end "$events training events, $((events / took)) events/s over all processes"

# -- 3. stage 1 ---------------------------------------------------------------------------
begin stage1 "build-dataset --resolution $res --workers $WORKERS"
cal_pid=""
if [ "$WORLD_ITERS" = auto ]; then
  forest build-dataset "$work/cal_$CAL_SEED" --out "$work/cal_cache" --resolution "$res" \
      > "$work/logs/stage1_cal.log" 2>&1 &
  cal_pid=$!
fi
forest build-dataset "${bags[@]}" --out "$work/cache" --workers "$WORKERS" --resolution "$res" \
    2>&1 | quiet | tee "$work/logs/stage1.log"
if [ -n "$cal_pid" ]; then
  wait "$cal_pid" || { cat "$work/logs/stage1_cal.log" >&2; die "stage 1 failed (calibration)"; }
fi
end "$(grep -m1 '^events:' "$work/logs/stage1.log" || true)"

common=(--recipe paper --device "$DEVICE" --no-progress)
# -- 4. mask VAE --------------------------------------------------------------------------
begin vae "$VAE_ITERS steps"
forest train --stage vae "${common[@]}" --cache "$work/cache" --out "$work/vae.pt" \
    --iters "$VAE_ITERS" 2>&1 | quiet | tee "$work/logs/vae.log"
end "$(summary "$work/logs/vae.log" 'held-out IoU {iou}, small items {iou_small}')"

# -- 5. world-stage calibration: stows/s and encoding rate -> WORLD_ITERS -----------------
# shellcheck disable=SC2206
world_args=($WORLD_ARGS)
iters="$WORLD_ITERS"
if [ "$WORLD_ITERS" = auto ]; then
  begin calibrate "$CAL_ITERS world steps on seed $CAL_SEED"
  forest train --stage world "${common[@]}" --cache "$work/cal_cache" --vae "$work/vae.pt" \
      --out "$work/cal_world.pt" --iters "$CAL_ITERS" --batch-size "$BATCH" --holdout 0 \
      --eval-every 0 "${world_args[@]}" 2>&1 | quiet | tee "$work/logs/calibrate.log"
  rm -f "$work/cal_world.pt" "$work/cal_world.png"
  iters="$("$py" - "$work" "$((SECONDS - t_start))" "$TIME_BUDGET" "$RESERVE_S" \
      "$WORLD_SECONDS" "$BATCH" <<'EOF'
import json, re, sys
from pathlib import Path
work, elapsed, budget, reserve, cap, batch = sys.argv[1], *map(float, sys.argv[2:])
text = (Path(work) / 'logs' / 'calibrate.log').read_text()
rate = json.loads([x for x in text.splitlines() if x.startswith('{')][-1])['samples_per_s']
m = re.search(r'(\d+) train / \d+ held-out stows encoded in ([0-9.]+) s', text)
n_cal, enc_cal = int(m.group(1)), float(m.group(2))
from forest_model.stage1.cache import SampleCache
n_all = len(SampleCache(Path(work) / 'cache'))
encode = enc_cal * n_all / max(1, n_cal)
seconds = max(30.0, min(cap, budget - elapsed - reserve - encode))
iters = max(50, int(seconds * rate / batch))
Path(work, 'calibration.txt').write_text(
    f'{rate:.1f} stows/s over {int(batch)}-stow steps (calibration, warm-up included); '
    f'encoding {n_cal / max(enc_cal, 1e-9):.0f} stows/s on the CPU (about {encode:.0f} s for '
    f'the {n_all} cached stows); {elapsed:.0f} s elapsed of TIME_BUDGET {budget:.0f} s, '
    f'RESERVE_S {reserve:.0f} s -> {seconds:.0f} s of training loop -> WORLD_ITERS {iters}\n')
print(iters)
EOF
)"
  end "$(cat "$work/calibration.txt")"
fi

# -- 6. world model, the DLO predictor beside it ------------------------------------------
begin world "$iters steps of $BATCH stows; DLO beside it"
dlo_t0=$SECONDS
(forest train --stage dlo "${common[@]}" --cache "$work/cache" --vae "$work/vae.pt" \
    --out "$work/dlo.pt" --iters "$DLO_ITERS" --max-stows "$DLO_STOWS" 2>&1 \
    | quiet > "$work/logs/dlo.log"; echo $((SECONDS - dlo_t0)) > "$work/logs/dlo.seconds") &
dlo_pid=$!
forest train --stage world "${common[@]}" --cache "$work/cache" --vae "$work/vae.pt" \
    --out "$work/world.pt" --export "$work/forest_paper_j.pt" --iters "$iters" \
    --batch-size "$BATCH" --holdout "$HOLDOUT" --eval-every "$EVAL_EVERY" "${world_args[@]}" \
    2>&1 | quiet | tee "$work/logs/world.log"
fmt='{steps} steps, {samples_per_s} stows/s, loop and held-out scoring {seconds} s, '
fmt+='held-out N-IoU {held_out_n_iou} (cp+gravity {cp_gravity_n_iou})'
end "$(summary "$work/logs/world.log" "$fmt")"
begin dlo-wait "the DLO predictor"
wait "$dlo_pid" || { cat "$work/logs/dlo.log" >&2; die "DLO training failed"; }
cat "$work/logs/dlo.log"
printf '%s\t%d\t%s\n' "dlo (concurrent)" "$(cat "$work/logs/dlo.seconds")" \
    "$(grep '^dlo' "$work/logs/dlo.log" | tail -n1)" >> "$timings"
end

# -- 7. evaluation on the test set ----------------------------------------------------------
begin eval "seed $TEST_SEED, both protocols, on $DEVICE"
# Recipe paper stores the paper's protocol as the checkpoint's sampling config, so that
# --protocol both would score it twice: the product column takes recipe PRODUCT's config.
product=()
if [ "$PRODUCT" != checkpoint ]; then
  # shellcheck disable=SC2207
  product=($("$py" -c 'import sys
from forest_model.train.recipes import recipe
s = recipe(sys.argv[1]).sampling
decode = "on" if s.prior_decode else "off"
print(f"--steps {s.steps} --samples {s.samples} --direct-strength {s.direct_strength} "
      f"--sweep-strength {s.sweep_strength} --prior-decode {decode} --snap-iou {s.snap_iou} "
      f"--new-snap-iou {s.new_snap_iou}")' "$PRODUCT"))
  say "product protocol: recipe $PRODUCT's sampling config: ${product[*]}"
fi
limit=()
if [ "$HARD_LIMIT" -gt 0 ]; then
  left=$((HARD_LIMIT - (SECONDS - t_start) - 15))
  [ "$left" -ge 60 ] || left=60
  limit=(timeout "$left")
  say "eval timeout ${left} s (HARD_LIMIT $HARD_LIMIT s)"
fi
# shellcheck disable=SC2086
"${limit[@]}" "$py" -m forest_model.cli eval --checkpoint "$work/forest_paper_j.pt" \
    --dlo "$work/dlo.pt" --bags "$work/test_$TEST_SEED" --out "$work/eval" --protocol both \
    --device "$DEVICE" "${product[@]}" $EVAL_ARGS 2>&1 | quiet | tee "$work/logs/eval.log"
end "$(tail -n1 "$work/logs/eval.log")"
