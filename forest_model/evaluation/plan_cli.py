# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""`forest plan-eval`: closed-loop planning in the simulator, every policy on the same bins."""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path
import shlex
import sys

from forest_model.checkpoints import (
    default_dlo_path,
    default_value_path,
    default_world_model_path,
)
from forest_model.errors import InvalidInputError
from forest_model.evaluation.closed_loop import POLICIES, VALIDATION_SEED, ClosedLoopConfig
from forest_model.evaluation.plan_eval import PlanEvalConfig, evaluate_plan
from forest_model.evaluation.pod import POD_POLICIES, POD_SEEDS, PodConfig
from forest_model.planning import POD_OBJECTIVE, Objective, PlannerConfig
from forest_model.settings import add_arguments as add_arguments_of
from forest_model.settings import values_from
from forest_model.sim.family import BASE, FAMILIES

__all__ = ['add_arguments', 'config_of', 'run']

DEFAULT_POLICIES = tuple(p for p in POLICIES if p != 'forest_node')
#: plan-eval's names of the Objective settings (planner_node: objective, sweep_cost_m).
OBJECTIVE_FLAGS = {'dlo': '--objective', 'sweep_cost_m': '--sweep-cost'}
#: The Objective settings of the single-bin protocol (the pod's: all, POD_OBJECTIVE_FLAGS).
SINGLE_OBJECTIVE = ('dlo', 'confidence_weight', 'sweep_cost_m')
POD_OBJECTIVE_FLAGS = {'dlo': '--pod-objective', 'confidence_weight': '--pod-confidence-weight',
                       'sweep_cost_m': '--pod-sweep-cost',
                       'item_width_min_m': '--pod-item-width-min-m',
                       'item_width_max_m': '--pod-item-width-max-m'}
#: The PodConfig settings plan-eval sets, and their option names where not --name.
POD_SETTINGS = ('engine', 'pods', 'first_pod', 'bins', 'budget', 'oracle_seeds', 'judge')
POD_FLAGS = {'bins': '--pod-bins', 'budget': '--pod-budget',
             'oracle_seeds': '--pod-oracle-seeds'}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.description = (
        'Fill simulated bins stow by stow under each planning policy (random, leftmost '
        'heuristic, CP+G DLO, the DLO predictor on CP+G, FOREST, an oracle that executes '
        'every candidate): the same bins, items and execution-noise seeds for every policy. '
        'Writes DIR/report.md, DIR/metrics.json (with every stow) and DIR/closed_loop.png.')
    parser.add_argument('--out', required=True, metavar='DIR', help='output directory')
    parser.add_argument('--seed', type=int, default=None, metavar='S',
                        help=f'simulator seed of the bins (default {VALIDATION_SEED}, the '
                             "validation seed, on which choices such as the planner's "
                             'objective are made; report on a test seed, e.g. 2000, once; '
                             "with --pod the engine's validation seed: "
                             f'{POD_SEEDS["pymunk"]["validation"]} pymunk, '
                             f'{POD_SEEDS["bullet"]["validation"]} bullet; test '
                             f'{POD_SEEDS["pymunk"]["test"]} and {POD_SEEDS["bullet"]["test"]})')
    parser.add_argument('--bins', type=int, default=30, metavar='N',
                        help='number of bins (default 30)')
    parser.add_argument('--first-bin', type=int, default=0, metavar='N',
                        help='index of the first bin (default 0)')
    parser.add_argument('--budget', type=int, default=8, metavar='N',
                        help='stows per bin at most (default 8)')
    parser.add_argument('--fill-max', type=float, default=None, metavar='F',
                        help='pre-fill of each bin drawn in [0.05, F] of its width (default: '
                             f"the world's, {BASE.fill_max:g} in base; smaller: emptier bins, "
                             'more stows per bin)')
    parser.add_argument('--world', default=None, choices=sorted(FAMILIES),
                        help="the simulator's world family of the bins (default base; with "
                             '--pod --engine bullet randomized; unseen: the held-out family, '
                             'its induct camera described to the FOREST policies)')
    parser.add_argument('--policies', default=None, metavar='LIST',
                        help=f'comma-separated, of {", ".join(POLICIES)} (default: all but '
                             "forest_node, FOREST at the foresight node's sampling); with --pod "
                             f'of {", ".join(POD_POLICIES)} (default: all but oracle_lo)')
    parser.add_argument('--oracle-seeds', type=int, default=3, metavar='N',
                        help="noise seeds the oracle executes each candidate with (its own, "
                             "never the evaluation's; default 3)")
    add_arguments_of(parser, PlannerConfig, note="the planner's:")
    add_arguments_of(parser, Objective, SINGLE_OBJECTIVE,
                     note="the forest policies' choice (the planner's):", flags=OBJECTIVE_FLAGS)
    parser.add_argument('--checkpoint', metavar='CKPT',
                        help='FOREST world-model checkpoint (default: the shipped one)')
    parser.add_argument('--dlo', metavar='DLO.pt',
                        help='DLO predictor (default: the shipped one)')
    parser.add_argument('--height', type=int, default=64, metavar='PX',
                        help="rendered image height (default 64, the cpu recipe's data)")
    parser.add_argument('--workers', type=int, default=1, metavar='N',
                        help='processes, each running whole bins (default 1)')
    parser.add_argument('--threads', type=int, default=1, metavar='N',
                        help='torch CPU threads with --workers 1 (default 1)')
    parser.add_argument('--no-progress', action='store_true', help='no progress bar')
    pod = parser.add_argument_group(
        'pod protocol (--pod): a stream of items into a pod of bins; each stow the policy '
        'picks the bin and the intent (forest_model/evaluation/pod.py)')
    pod.add_argument('--pod', action='store_true',
                     help='run the pod protocol instead of filling single bins')
    add_arguments_of(pod, PodConfig, POD_SETTINGS, flags=POD_FLAGS)
    add_arguments_of(pod, Objective, defaults=dataclasses.asdict(POD_OBJECTIVE),
                     note="the pod forest and CP+G policies' choice (planner_node's pod_*):",
                     flags=POD_OBJECTIVE_FLAGS)
    pod.add_argument('--value-head', metavar='PT',
                     help="the pod value head the objective 'value' ranks by (default: the "
                          'shipped one, forest_model/checkpoints/pod_value.pt)')
    pod.add_argument('--save-ranking', metavar='NPZ',
                     help="with --judge on: write the forest policy's judged decisions (every "
                          "candidate's features and the oracle's value) as a value head's "
                          'training data (forest train-value)')


def _check(args: argparse.Namespace) -> tuple[str, ...]:
    known = POD_POLICIES if args.pod else POLICIES
    default = (tuple(p for p in POD_POLICIES if p != 'oracle_lo') if args.pod
               else DEFAULT_POLICIES)
    names = (default if args.policies is None
             else tuple(p.strip() for p in args.policies.split(',') if p.strip()))
    unknown = [p for p in names if p not in known]
    if not names or unknown:
        raise InvalidInputError(f'--policies: unknown {unknown or "(none given)"}; expected '
                                f'a comma-separated list of {", ".join(known)}')
    for flag, value, low in (('--workers', args.workers, 1), ('--threads', args.threads, 1)):
        if value < low:
            raise InvalidInputError(f'{flag}: expected >= {low}, got {value}')
    if args.fill_max is not None and not 0.05 <= args.fill_max <= 1:
        raise InvalidInputError(f'--fill-max: expected in [0.05, 1], got {args.fill_max}')
    for flag, path in (('--checkpoint', args.checkpoint), ('--dlo', args.dlo)):
        if path is not None and not Path(path).is_file():
            raise InvalidInputError(f'{flag}: no such file: {path}')
    return names


def _command() -> str:
    return (shlex.join(['forest', 'plan-eval', *sys.argv[2:]])
            if Path(sys.argv[0]).name == 'forest' else 'forest plan-eval (called in process)')


def _bins(args: argparse.Namespace) -> ClosedLoopConfig:
    return ClosedLoopConfig(seed=VALIDATION_SEED if args.seed is None else args.seed,
                            bins=args.bins, first_bin=args.first_bin, budget=args.budget,
                            oracle_seeds=args.oracle_seeds, positions=args.positions,
                            sweeps=args.sweeps, height_px=args.height, fill_max=args.fill_max,
                            family=args.world or 'base')


def _pods(args: argparse.Namespace, planner: PlannerConfig) -> PodConfig:
    pod = values_from(args, PodConfig, POD_SETTINGS, flags=POD_FLAGS)
    engine = pod['engine']
    return PodConfig(**pod, seed=POD_SEEDS[engine]['validation'] if args.seed is None
                     else args.seed, positions=planner.positions, sweeps=planner.sweeps,
                     height_px=args.height, fill_max=args.fill_max,
                     family=args.world or ('base' if engine == 'pymunk' else 'randomized'))


def config_of(args: argparse.Namespace) -> PlanEvalConfig:
    """The run the command line asks for."""
    names = _check(args)
    planner = PlannerConfig(**values_from(args, PlannerConfig))
    if args.pod:
        objective = Objective(**values_from(args, Objective, flags=POD_OBJECTIVE_FLAGS))
    else:
        objective = Objective(**values_from(args, Objective, SINGLE_OBJECTIVE,
                                            flags=OBJECTIVE_FLAGS))
    return PlanEvalConfig(
        protocol=_pods(args, planner) if args.pod else _bins(args), policies=names,
        out=Path(args.out), checkpoint=args.checkpoint or str(default_world_model_path()),
        dlo=args.dlo or str(default_dlo_path()), planner=planner, objective=objective,
        workers=args.workers, threads=args.threads, progress=not args.no_progress,
        value_head=(args.value_head or str(default_value_path())) if args.pod else None,
        save_ranking=Path(args.save_ranking) if args.save_ranking else None,
        command=_command())


def _print_pods(metrics: dict, out: Path) -> None:
    best = metrics.get('best_heuristic')
    for p, e in metrics['pod'].items():
        d = metrics.get('vs_best_heuristic', {}).get(p)
        vs = (f', minus {best} {d["items_per_pod"]["mean"]:+.2f} '
              f'[{d["items_per_pod"]["lo"]:+.2f}, {d["items_per_pod"]["hi"]:+.2f}]' if d else '')
        items = e['items_per_pod']
        print(f'{p}: items/pod {items["mean"]:.2f} [{items["lo"]:.2f}, {items["hi"]:.2f}]{vs}, '
              f'failed/100 {e["failed_per_100"]["mean"]:.1f}, decision '
              f'{e["decision_ms_median"]["mean"]:.0f} ms')
    print(f'wrote {out / "report.md"}, {out / "metrics.json"} ({metrics["seconds"]:.0f} s)')


def _print_bins(metrics: dict, out: Path) -> None:
    for p, e in metrics['policies'].items():
        items = e['items_per_bin']
        print(f'{p}: items/bin {items["mean"]:.2f} [{items["low"]:.2f}, {items["high"]:.2f}], '
              f'failed/bin {e["failed_per_bin"]["mean"]:.3f}, realized DLO/stow '
              f'{e["dlo_per_stow_m"]["mean"]:+.4f} m')
    print(f'wrote {out / "report.md"}, {out / "metrics.json"}, {out / "closed_loop.png"} '
          f'({metrics["seconds"]:.0f} s)')


def run(args: argparse.Namespace) -> int:
    cfg = config_of(args)
    metrics = evaluate_plan(cfg)
    (_print_pods if args.pod else _print_bins)(metrics, cfg.out)
    return 0
