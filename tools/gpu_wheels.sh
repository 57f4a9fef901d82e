#!/usr/bin/env bash
# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
#
# Download into .whl/ (git-ignored) the wheels that tools/gpu_run.sh installs on a GPU machine
# with no network: the packages forest_model needs beyond that machine's python image (torch,
# numpy, scipy, opencv-python-headless, matplotlib, tqdm, pyyaml, pytest and typing-extensions
# are there), for CPython 3.12 on manylinux x86_64, at the versions of .venv (tools/setup.sh
# pins it with constraints.txt; without .venv, constraints.txt's). No dependencies are
# resolved: the list below is the closure of pymunk, mcap and rosbags (their Requires-Dist)
# minus what the image has; ruamel.yaml.clib is only an extra of ruamel.yaml 0.19 and
# typing-extensions only for Python < 3.12, so neither is needed.
#   tools/gpu_wheels.sh            (about 12 MiB; a wheel already in .whl/ is kept)
# Then carry .whl to the GPU machine beside the working tree.
set -euo pipefail

root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
names=(pymunk cffi pycparser mcap rosbags lz4 zstandard ruamel.yaml apsw backports.zstd)
version_of() {  # the installed version in .venv, else the pin in constraints.txt
  local v=""
  [ -x .venv/bin/pip ] && v="$(.venv/bin/pip show "$1" 2>/dev/null | sed -n 's/^Version: //p')"
  [ -n "$v" ] || v="$(grep -i "^$1==" constraints.txt | head -n1 | cut -d= -f3)"
  [ -n "$v" ] || { echo "gpu_wheels.sh: no version of $1 in .venv or constraints.txt" >&2
                   exit 1; }
  echo "$v"
}
pins=()
for name in "${names[@]}"; do pins+=("$name==$(version_of "$name")"); done
echo "gpu_wheels.sh: ${pins[*]}"
mkdir -p .whl
python3 -m pip download -q --no-deps --only-binary=:all: --python-version 3.12 \
    --implementation cp --platform manylinux_2_28_x86_64 --platform manylinux_2_27_x86_64 \
    --platform manylinux_2_17_x86_64 --platform manylinux2014_x86_64 \
    --platform manylinux1_x86_64 -d .whl "${pins[@]}"
ls -1 .whl
du -sh .whl
