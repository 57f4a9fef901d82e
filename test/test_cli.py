# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""The forest command line lists every subcommand and reports its version."""

from pathlib import Path
import subprocess
import sys

from forest_model import __version__
from forest_model.cli import SUBCOMMANDS

FOREST = Path(sys.executable).with_name('forest')


def test_help_lists_every_subcommand():
    out = subprocess.run([str(FOREST), '--help'], capture_output=True, text=True, check=True)
    for name in ('sim', 'armbench2bag', 'build-dataset', 'train', 'eval', 'demo', 'bench'):
        assert name in SUBCOMMANDS and name in out.stdout


def test_version():
    out = subprocess.run([str(FOREST), '--version'], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == f'forest {__version__}'


def test_no_command_prints_help_and_fails():
    out = subprocess.run([str(FOREST)], capture_output=True, text=True)
    assert out.returncode == 2 and 'usage: forest' in out.stdout
