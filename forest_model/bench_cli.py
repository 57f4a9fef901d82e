# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""`forest bench`: run the benchmark scripts under bench/ (each prints its figures)."""

from __future__ import annotations

import argparse
from pathlib import Path
import subprocess
import sys

from forest_model.errors import ForestError

__all__ = ['add_arguments', 'available', 'run']

BENCH_DIR = Path(__file__).resolve().parents[1] / 'bench'


def available() -> dict[str, Path]:
    """name -> script, for bench/bench_<name>.py."""
    return {p.stem.removeprefix('bench_'): p for p in sorted(BENCH_DIR.glob('bench_*.py'))}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.epilog = ('benchmarks: ' + ', '.join(available()) +
                     ". Options after '--' go to the benchmark script (see its --help).")
    parser.add_argument('names', nargs='*', metavar='NAME',
                        help='benchmarks to run (default: all, in turn)')
    parser.add_argument('--list', action='store_true', help='list the benchmarks and exit')


def run(args: argparse.Namespace) -> int:
    scripts = available()
    if args.list:
        for name, path in scripts.items():
            doc = path.read_text().split('"""')[1].strip().splitlines()[0] if '"""' in \
                path.read_text() else ''
            print(f'{name:12s} {doc}')
        return 0
    names, extra = list(args.names), []
    # argparse drops the '--' itself: options for the script start at the first '-' word.
    cut = next((i for i, n in enumerate(names) if n.startswith('-')), len(names))
    names, extra = names[:cut], names[cut:]
    unknown = [n for n in names if n not in scripts]
    if unknown:
        raise ForestError(f'unknown benchmark(s) {unknown}; available: {list(scripts)}')
    status = 0
    for name in names or list(scripts):
        print(f'== bench {name}', flush=True)
        status |= subprocess.call([sys.executable, str(scripts[name]), *extra])
    return status
