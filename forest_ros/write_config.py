# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""Regenerate config/forest_ros.yaml from the declared parameter table (keeps them in step)."""

from pathlib import Path
import sys

import yaml

from forest_ros.params import PARAMETERS

NODES = {'foresight_node': 'foresight', 'planner_node': 'planner', 'bag_replay': 'replay'}
HEADER = ('# Parameters of the forest_ros nodes, with their defaults. Generated from\n'
          '# forest_ros/params.py by `python -m forest_ros.write_config`; edit a copy and\n'
          '# pass it with `ros2 run forest_ros foresight_node --ros-args --params-file F`.\n')


def render() -> str:
    doc = {node: {'ros__parameters': {name: spec.default
                                      for name, spec in PARAMETERS[table].items()}}
           for node, table in NODES.items()}
    return HEADER + yaml.safe_dump(doc, sort_keys=False)


def main(argv=None) -> int:
    out = Path(argv[0] if argv else Path(__file__).resolve().parents[1] / 'config'
               / 'forest_ros.yaml')
    out.write_text(render())
    print(f'wrote {out}')
    return 0


if __name__ == '__main__':
    sys.exit(main(sys.argv[1:]))
