# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""ruff passes on the whole tree."""

from pathlib import Path
import subprocess
import sys

REPO = Path(__file__).resolve().parents[1]


def test_ruff_clean():
    ruff = Path(sys.executable).with_name('ruff')
    result = subprocess.run([str(ruff), 'check', str(REPO)], capture_output=True, text=True)
    assert result.returncode == 0, result.stdout + result.stderr
