# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""The ROS way: colcon builds both packages and ros2 run's executables land in lib/forest_ros."""

import os
from pathlib import Path
import shutil
import subprocess
import sys

REPO = Path(__file__).resolve().parents[1]
EXECUTABLES = ('foresight_node', 'planner_node', 'bag_replay', 'forest')


def test_colcon_builds_both_packages(tmp_path):
    venv_bin = Path(sys.executable).parent
    colcon = venv_bin / 'colcon'
    assert colcon.exists(), f'colcon is not installed in {venv_bin}'
    env = dict(os.environ, PATH=f'{venv_bin}{os.pathsep}{os.environ["PATH"]}',
               AMENT_PREFIX_PATH=str(Path(sys.prefix)))
    # colcon does not look for a package nested inside another package's folder: name both.
    cmd = [str(colcon), '--log-base', str(tmp_path / 'log'), 'build',
           '--base-paths', str(REPO), str(REPO / 'forest_interfaces'),
           '--build-base', str(tmp_path / 'build'), '--install-base', str(tmp_path / 'install'),
           '--cmake-args', '-DBUILD_TESTING=OFF', f'-DPython3_EXECUTABLE={sys.executable}']
    result = subprocess.run(cmd, env=env, cwd=tmp_path, capture_output=True, text=True,
                            timeout=600)
    assert result.returncode == 0, result.stdout[-4000:] + result.stderr[-4000:]
    assert 'Summary: 2 packages finished' in result.stdout, result.stdout
    lib = tmp_path / 'install' / 'forest_ros' / 'lib' / 'forest_ros'
    for exe in EXECUTABLES:
        assert os.access(lib / exe, os.X_OK), f'{lib / exe} is missing or not executable'
    share = tmp_path / 'install' / 'forest_ros' / 'share'
    assert (share / 'ament_index' / 'resource_index' / 'packages' / 'forest_ros').exists()
    assert (share / 'forest_ros' / 'package.xml').exists()
    assert (tmp_path / 'install' / 'forest_interfaces' / 'share' / 'forest_interfaces' / 'msg'
            / 'StowContext.msg').exists()
    shutil.rmtree(tmp_path / 'build', ignore_errors=True)
