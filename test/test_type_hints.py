# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""Every public function and method of forest_model has type hints (parameters and return)."""

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1] / 'forest_model'


def _missing(tree: ast.Module, path: Path) -> list[str]:
    out = []

    def visit(node: ast.AST, prefix: str) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.ClassDef) and not child.name.startswith('_'):
                visit(child, f'{prefix}{child.name}.')
            elif isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef)):
                if child.name.startswith('_') and child.name != '__init__':
                    continue
                a = child.args
                params = [p for p in a.posonlyargs + a.args + a.kwonlyargs
                          if p.arg not in ('self', 'cls')]
                params += [p for p in (a.vararg, a.kwarg) if p is not None]
                bare = [p.arg for p in params if p.annotation is None]
                if bare or (child.returns is None and child.name != '__init__'):
                    what = f'parameters {bare}' if bare else 'the return type'
                    out.append(f'{path.relative_to(ROOT.parent)}:{child.lineno} '
                               f'{prefix}{child.name}: no hint for {what}')
    visit(tree, '')
    return out


def test_public_functions_have_type_hints():
    missing = []
    for path in sorted(ROOT.rglob('*.py')):
        missing += _missing(ast.parse(path.read_text()), path)
    assert not missing, '\n'.join(missing)
