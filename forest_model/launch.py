# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""Starting the forest_ros nodes as separate processes (no launch_ros on pip ROS).

Used by `forest demo`, the benchmarks and the end-to-end tests. Nothing here imports rclpy:
each node is its own process talking over DDS.
"""

from __future__ import annotations

import os
from pathlib import Path
import random
import shutil
import signal
import subprocess
import sys
import time

from forest_model.errors import ForestError

__all__ = ['NodeProcess', 'executable', 'local_ros_env']

_REPO = Path(__file__).resolve().parents[1]


def executable(name: str) -> str:
    """Path of a forest_ros executable: next to this interpreter, else on PATH."""
    here = Path(sys.executable).with_name(name)
    if here.exists():
        return str(here)
    found = shutil.which(name)
    if found is None:
        raise ForestError(f'executable {name!r} not found next to {sys.executable} or on PATH')
    return found


def local_ros_env(*, domain_id: int | None = None, log_dir: str | os.PathLike | None = None,
                  base: dict | None = None) -> dict[str, str]:
    """Environment for ROS processes that stay on this machine (loopback DDS only).

    A random ROS_DOMAIN_ID unless one is given; the Fast DDS discovery profile of config/.
    """
    env = dict(os.environ if base is None else base)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env['ROS_DOMAIN_ID'] = str(domain_id if domain_id is not None
                               else random.SystemRandom().randint(1, 101))
    profile = _REPO / 'config' / 'fastdds_discovery.xml'
    if profile.is_file():
        env.setdefault('FASTRTPS_DEFAULT_PROFILES_FILE', str(profile))
    if log_dir is not None:
        Path(log_dir).mkdir(parents=True, exist_ok=True)
        env['ROS_LOG_DIR'] = str(log_dir)
    env['PYTHONUNBUFFERED'] = '1'
    return env


def _param_text(value) -> str:
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, str):
        return value if value else "''"
    return repr(value)


class NodeProcess:
    """One node in its own process, its output in a log file; stop() ends it cleanly."""

    def __init__(self, name: str, params: dict | None = None, *, env: dict,
                 log_path: str | os.PathLike,
                 extra_args: list[str] | None = None):
        self.name = name
        self.log_path = Path(log_path)
        self.log_path.parent.mkdir(parents=True, exist_ok=True)
        cmd = [executable(name), *(extra_args or []), '--ros-args']
        for key, value in (params or {}).items():
            cmd += ['-p', f'{key}:={_param_text(value)}']
        self.command = cmd
        self._log = self.log_path.open('w')
        self.proc = subprocess.Popen(cmd, env=env, stdout=self._log, stderr=subprocess.STDOUT)

    def running(self) -> bool:
        return self.proc.poll() is None

    def wait(self, timeout: float | None = None) -> int:
        return self.proc.wait(timeout=timeout)

    def wait_for_log(self, text: str, timeout: float) -> bool:
        """Wait until the node's log contains text (or it exits); True when found."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if text in self.output():
                return True
            if not self.running():
                return text in self.output()
            time.sleep(0.1)
        return False

    def output(self) -> str:
        if not self._log.closed:
            self._log.flush()
        return self.log_path.read_text(errors='replace')

    def stop(self, sig: int = signal.SIGINT, timeout: float = 20.0) -> int:
        """Send sig (SIGINT: a clean shutdown), escalate to SIGKILL after timeout."""
        if self.running():
            self.proc.send_signal(sig)
            try:
                self.proc.wait(timeout=timeout)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        self._log.close()
        return self.proc.returncode

    def __enter__(self) -> NodeProcess:
        return self

    def __exit__(self, *exc) -> None:
        self.stop()
