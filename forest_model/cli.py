# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""The `forest` command line: one tool, one subcommand per job (forest_model.commands)."""

from __future__ import annotations

import sys

from forest_model.commands import SUBCOMMANDS, build_parser
from forest_model.errors import ForestError

__all__ = ['SUBCOMMANDS', 'build_parser', 'main']


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser(argv)
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return 2
    module = getattr(args, '_module', None)
    if module is None:
        print(f'forest {args.command}: not available in this build', file=sys.stderr)
        return 2
    try:
        return int(module.run(args) or 0)
    except ForestError as exc:
        print(f'forest {args.command}: error: {exc}', file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f'forest {args.command}: interrupted', file=sys.stderr)
        return 130


if __name__ == '__main__':
    sys.exit(main())
