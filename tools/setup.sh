#!/usr/bin/env bash
# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
#
# Idempotent set-up: a virtual environment in .venv with pinned requirements (real ROS 2
# Jazzy from the ros-jazzy-* wheels, torch CPU), forest_interfaces built with CMake and
# installed into the venv's own prefix, forest_ros installed in editable mode.
# Writes nothing outside the repository and the pip cache. Re-running is a no-op (seconds).
set -euo pipefail

root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
venv="$root/.venv"
py="${FOREST_PYTHON:-python3}"
stamp_dir="$venv/.forest-stamps"

log() { printf '[setup] %s\n' "$*"; }
hash_of() { cat "$@" | sha256sum | cut -d' ' -f1; }

if [ ! -x "$venv/bin/python" ]; then
  "$py" -c 'import sys; sys.exit(0 if sys.version_info[:2] == (3, 11) else 1)' || {
    echo "[setup] error: Python 3.11 is required (the ros-jazzy-* wheels are cp311);" \
         "set FOREST_PYTHON to a python3.11" >&2; exit 1; }
  log "creating virtual environment in .venv"
  "$py" -m venv "$venv"
fi
mkdir -p "$stamp_dir"

# 1. Python requirements.
req_hash="$(hash_of requirements.txt constraints.txt)"
if [ "$(cat "$stamp_dir/requirements" 2>/dev/null)" != "$req_hash" ]; then
  log "installing pinned requirements (first run: about two minutes)"
  "$venv/bin/python" -m pip install --quiet --disable-pip-version-check \
    -r requirements.txt -c constraints.txt
  echo "$req_hash" > "$stamp_dir/requirements"
fi

# 2. forest_interfaces, built with CMake into the venv prefix: no environment variables at run
#    time (the wheels' bootstrapper puts .venv/lib on LD_LIBRARY_PATH; site-packages is on
#    sys.path).
iface_hash="$(hash_of $(find forest_interfaces -type f | sort) "$stamp_dir/requirements")"
if [ "$(cat "$stamp_dir/interfaces" 2>/dev/null)" != "$iface_hash" ] \
    || ! "$venv/bin/python" -c 'import forest_interfaces.srv' 2>/dev/null; then
  log "building forest_interfaces with CMake"
  build="$root/build/forest_interfaces_venv"
  rm -rf "$build"; mkdir -p "$root/build"
  (
    export PATH="$venv/bin:$PATH" AMENT_PREFIX_PATH="$venv"
    cmake -S forest_interfaces -B "$build" -DCMAKE_INSTALL_PREFIX="$venv" \
      -DPython3_EXECUTABLE="$venv/bin/python" -DBUILD_TESTING=OFF \
      -DCMAKE_BUILD_TYPE=Release > "$build.log" 2>&1 \
      && cmake --build "$build" -j "$(nproc)" >> "$build.log" 2>&1 \
      && cmake --install "$build" >> "$build.log" 2>&1
  ) || { echo "[setup] error: building forest_interfaces failed; see $build.log" >&2; exit 1; }
  "$venv/bin/python" -c 'import forest_interfaces.msg, forest_interfaces.srv' \
    || { echo "[setup] error: forest_interfaces built but does not import" >&2; exit 1; }
  echo "$iface_hash" > "$stamp_dir/interfaces"
fi

# 3. forest_ros (and forest_model) in editable mode.
pkg_hash="$(hash_of setup.py setup.cfg package.xml "$stamp_dir/requirements")"
if [ "$(cat "$stamp_dir/package" 2>/dev/null)" != "$pkg_hash" ] \
    || [ ! -x "$venv/bin/forest" ]; then
  log "installing forest_ros in editable mode"
  "$venv/bin/python" -m pip install --quiet --disable-pip-version-check --no-deps \
    --no-build-isolation -e .
  echo "$pkg_hash" > "$stamp_dir/package"
fi
log "ready: $venv"
