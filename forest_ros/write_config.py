# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""Regenerate what is generated from the declarations: config/forest_ros.yaml (the node
parameters with their defaults) and the node-parameter and command-line tables of
docs/design.md (between its `<!-- generated: NAME -->` and `<!-- end -->` lines)."""

from __future__ import annotations

import argparse
from pathlib import Path
import re
import sys

import yaml

from forest_model.commands import build_parser
from forest_ros.params import PARAMETERS

__all__ = ['CLI_TABLES', 'NODES', 'cli_table', 'main', 'parameter_table', 'render',
           'render_design']

NODES = {'foresight_node': 'foresight', 'planner_node': 'planner', 'bag_replay': 'replay'}
#: the commands whose options docs/design.md lists.
CLI_TABLES = ('train', 'eval', 'plan-eval')
HEADER = ('# Parameters of the forest_ros nodes, with their defaults. Generated from\n'
          '# forest_ros/params.py by `python -m forest_ros.write_config`; edit a copy and\n'
          '# pass it with `ros2 run forest_ros foresight_node --ros-args --params-file F`.\n')
REPO = Path(__file__).resolve().parents[1]


def render() -> str:
    doc = {node: {'ros__parameters': {name: spec.default
                                      for name, spec in PARAMETERS[table].items()}}
           for node, table in NODES.items()}
    return HEADER + yaml.safe_dump(doc, sort_keys=False)


def _cell(text: object) -> str:
    return ' '.join(str(text).split()).replace('|', '\\|')


def parameter_table(table: str) -> str:
    """The parameters of one node as a markdown table."""
    lines = ['| parameter | default | set at run time | sets | description |',
             '|---|---|---|---|---|']
    for name, spec in PARAMETERS[table].items():
        cls, field = spec.field
        lines.append(f'| `{name}` | `{spec.default!r}` | {"no" if spec.read_only else "yes"} '
                     f'| `{cls.__name__}.{field}` | {_cell(spec.description)} |')
    return '\n'.join(lines)


def cli_table(command: str) -> str:
    """The options of `forest COMMAND` as a markdown table."""
    parser = build_parser([command])
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    lines = ['| option | sets | help |', '|---|---|---|']
    for action in sub.choices[command]._actions:
        if not action.option_strings or action.option_strings[0] in ('-h', '--help'):
            continue
        setting = getattr(action, 'setting', None)
        sets = f'`{setting[0].__name__}.{setting[1]}`' if setting else '-'
        lines.append(f'| `{action.option_strings[0]}` | {sets} | {_cell(action.help or "")} |')
    return '\n'.join(lines)


def render_design(text: str) -> str:
    """docs/design.md with its generated sections rewritten."""
    tables = {f'parameters {node}': parameter_table(table) for node, table in NODES.items()}
    tables.update({f'forest {c}': cli_table(c) for c in CLI_TABLES})

    def replace(match: re.Match) -> str:
        name = match.group(1)
        if name not in tables:
            raise KeyError(f'docs/design.md: no generated table named {name!r}')
        return f'<!-- generated: {name} -->\n{tables[name]}\n<!-- end -->'

    return re.sub(r'<!-- generated: (.+?) -->\n.*?<!-- end -->', replace, text, flags=re.S)


def main(argv: list[str] | None = None) -> int:
    out = Path(argv[0] if argv else REPO / 'config' / 'forest_ros.yaml')
    out.write_text(render())
    print(f'wrote {out}')
    if not argv:
        design = REPO / 'docs' / 'design.md'
        design.write_text(render_design(design.read_text()))
        print(f'wrote {design}')
    return 0


if __name__ == '__main__':
    sys.exit(main(sys.argv[1:]))
