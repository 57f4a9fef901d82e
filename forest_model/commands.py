# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""The subcommands of `forest` and their parser: each lives in its own module exposing
``add_arguments(parser)`` and ``run(args) -> int``, imported only when it runs (or when its
options are listed), so that ``forest --help`` is instant and a broken optional dependency
breaks only its own verb."""

from __future__ import annotations

import argparse
import importlib

from forest_model import __version__

__all__ = ['SUBCOMMANDS', 'build_parser']

#: name -> (module, one-line help)
SUBCOMMANDS: dict[str, tuple[str, str]] = {
    'sim': ('forest_model.sim.cli', 'generate simulated stow events into MCAP bags'),
    'armbench2bag': ('forest_model.armbench', 'convert an ARMBench-style directory to a bag'),
    'build-dataset': ('forest_model.stage1.cli', 'stage 1: bags -> slot-aligned sample cache'),
    'train': ('forest_model.train.cli', 'train the mask VAE, the world model or the DLO '
              'predictor'),
    'pipeline': ('forest_model.train.pipeline', "a recipe's stages in order: simulated stows "
                 '-> stage 1 -> VAE, placement prior, world model, DLO predictor'),
    'eval': ('forest_model.evaluation.cli', 'score baselines and a checkpoint: tables, '
             'metrics.json, plots'),
    'paper-tables': ('forest_model.evaluation.paper_tables_cli', "the paper's tables and appendix "
                     'figures for the shipped model and its trained variants'),
    'adapt': ('forest_model.evaluation.adapt_cli', "fine-tune a model on a cell's own "
              'recordings and say whether to switch to it'),
    'plan-eval': ('forest_model.evaluation.plan_cli', 'closed-loop planning in the simulator: '
                  'FOREST vs heuristics and an oracle'),
    'train-value': ('forest_model.online.value_cli', 'fit the pod value head on judged pod '
                    'decisions (forest plan-eval --pod --judge on --save-ranking)'),
    'demo': ('forest_model.demo', 'the main job: bag replay -> foresight_node -> planner_node'),
    'bench': ('forest_model.bench_cli', 'run the benchmarks under bench/'),
}


def _load(name: str):
    module_name = SUBCOMMANDS[name][0]
    try:
        return importlib.import_module(module_name)  # lazy: --help never imports torch
    except ModuleNotFoundError as exc:
        if exc.name and module_name.startswith(exc.name):
            return None
        raise


def build_parser(argv: list[str]) -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog='forest',
        description='FOREST visual foresight for robotic stow.',
        epilog="Run 'forest <command> --help' for the options of one command.")
    parser.add_argument('--version', action='version', version=f'forest {__version__}')
    sub = parser.add_subparsers(dest='command', metavar='<command>')
    # Only the subcommand being run is imported (its arguments are needed); the others
    # are listed by name.
    chosen = next((a for a in argv if a in SUBCOMMANDS), None)
    for name, (_, help_text) in SUBCOMMANDS.items():
        p = sub.add_parser(name, help=help_text, description=help_text)
        if name == chosen:
            module = _load(name)
            if module is not None:
                module.add_arguments(p)
                p.set_defaults(_module=module)
    return parser
