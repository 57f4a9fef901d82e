# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""ruff passes on the whole tree; every shell script parses."""

from pathlib import Path
import subprocess
import sys

import pytest

REPO = Path(__file__).resolve().parents[1]


def test_ruff_clean():
    ruff = Path(sys.executable).with_name('ruff')
    result = subprocess.run([str(ruff), 'check', str(REPO)], capture_output=True, text=True)
    assert result.returncode == 0, result.stdout + result.stderr


#: the repository's shell scripts, tracked or not yet (those a machine here cannot run, such
#: as tools/gpu_run.sh on a GPU machine, are checked at least this far).
SCRIPTS = sorted({*REPO.glob('tools/*.sh'), REPO / 'tools' / 'run', REPO / '.ci' / 'run',
                  *REPO.glob('forest_model/**/*.sh'), *REPO.glob('docs/**/*.sh')})


@pytest.mark.parametrize('script', SCRIPTS, ids=lambda p: str(p.relative_to(REPO)))
def test_shell_script_parses(script):
    result = subprocess.run(['bash', '-n', str(script)], capture_output=True, text=True)
    assert result.returncode == 0, result.stderr
