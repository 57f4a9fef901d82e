# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""Imports point one way: each module of forest_model imports only its own layer or lower
ones (DESIGN.md section 2), never inside a function, never ROS; read from the source (ast)."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
PACKAGES = ('forest_model', 'forest_ros')

#: Bottom to top. A module belongs to the layer of the longest prefix that names it.
LAYERS: tuple[tuple[str, tuple[str, ...]], ...] = (
    ('base', ('forest_model', 'forest_model.types', 'forest_model.errors',
              'forest_model.geometry', 'forest_model.checkpoints')),
    ('data', ('forest_model.sim', 'forest_model.bag', 'forest_model.stage1',
              'forest_model.armbench')),
    ('model', ('forest_model.world', 'forest_model.dlo')),
    ('application', ('forest_model.train', 'forest_model.online', 'forest_model.planning')),
    ('evaluation', ('forest_model.evaluation',)),
    ('cli', ('forest_model.cli', 'forest_model.bench_cli', 'forest_model.demo',
             'forest_model.launch')),
    ('ros', ('forest_ros',)),
)
LAYER_NAMES = tuple(name for name, _ in LAYERS)

#: Top-level names of ROS client libraries and message packages: forest_model trains and
#: evaluates on machines with no ROS at all (rosbags, pure Python, is not ROS).
ROS_PREFIXES = ('rclpy', 'rosidl', 'rmw', 'launch', 'launch_ros', 'ament_index_python',
                'message_filters', 'cv_bridge', 'tf2_ros', 'builtin_interfaces',
                'forest_interfaces')
ROS_SUFFIXES = ('_msgs', '_srvs', '_interfaces')

#: The only module that imports by name at run time: `forest` loads just the subcommand it
#: runs, so that `forest --help` does not import torch.
DYNAMIC_IMPORTS_ALLOWED = {'forest_model.cli'}


def _modules() -> dict[str, Path]:
    out = {}
    for package in PACKAGES:
        for path in sorted((REPO / package).rglob('*.py')):
            parts = list(path.relative_to(REPO).with_suffix('').parts)
            if parts[-1] == '__init__':
                parts.pop()
            out['.'.join(parts)] = path
    return out


MODULES = _modules()


def layer_of(module: str) -> int | None:
    """Index into LAYERS of the longest matching prefix; None outside our packages."""
    best, best_len = None, -1
    for index, (_, prefixes) in enumerate(LAYERS):
        for prefix in prefixes:
            if (module == prefix or module.startswith(prefix + '.')) and len(prefix) > best_len:
                best, best_len = index, len(prefix)
    return best


class _Import:
    def __init__(self, node: ast.stmt, targets: list[str], nested_in: str | None):
        self.line = node.lineno
        self.targets = targets
        self.nested_in = nested_in


def _resolve(module: str, is_package: bool, node: ast.ImportFrom) -> str:
    if not node.level:
        return node.module or ''
    base = module.split('.') if is_package else module.split('.')[:-1]
    base = base[:len(base) - (node.level - 1)]
    return '.'.join(base + ([node.module] if node.module else []))


def _imports(module: str, path: Path) -> list[_Import]:
    tree = ast.parse(path.read_text(), filename=str(path))
    is_package = path.name == '__init__.py'
    found: list[_Import] = []

    def visit(node: ast.AST, scope: str | None) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
                visit(child, child.name if scope is None else f'{scope}.{child.name}')
                continue
            if isinstance(child, ast.Import):
                found.append(_Import(child, [a.name for a in child.names], scope))
            elif isinstance(child, ast.ImportFrom):
                base = _resolve(module, is_package, child)
                # `from pkg import sub` imports pkg and, where sub is a module, pkg.sub.
                targets = [base] + [f'{base}.{a.name}' for a in child.names
                                    if f'{base}.{a.name}' in MODULES]
                found.append(_Import(child, targets, scope))
            visit(child, scope)

    visit(tree, None)
    return found


def _source_line(path: Path, line: int) -> str:
    return path.read_text().splitlines()[line - 1]


def _where(path: Path, line: int) -> str:
    return f'{path.relative_to(REPO)}:{line}'


def test_every_module_has_a_layer():
    missing = [m for m in MODULES if layer_of(m) is None]
    assert not missing, f'modules with no layer in test_layers.LAYERS: {missing}'


def test_no_module_imports_a_higher_layer():
    wrong = []
    for module, path in MODULES.items():
        own = layer_of(module)
        for imp in _imports(module, path):
            for target in imp.targets:
                theirs = layer_of(target)
                if theirs is not None and theirs > own:
                    wrong.append(f'{_where(path, imp.line)}: {module} ({LAYER_NAMES[own]}) '
                                 f'imports {target} ({LAYER_NAMES[theirs]})')
    assert not wrong, 'imports against the layer order:\n' + '\n'.join(wrong)


def test_no_import_inside_a_function():
    wrong = []
    for module, path in MODULES.items():
        for imp in _imports(module, path):
            if imp.nested_in is None:
                continue
            if '# optional:' in _source_line(path, imp.line):
                continue
            wrong.append(f'{_where(path, imp.line)}: {", ".join(imp.targets)} imported inside '
                         f'{imp.nested_in} (move it to the top, or mark an optional heavy '
                         "dependency with '# optional: <why>' on that line)")
    assert not wrong, 'function-level imports:\n' + '\n'.join(wrong)


def test_no_dynamic_imports_outside_the_cli():
    wrong = []
    for module, path in MODULES.items():
        if module in DYNAMIC_IMPORTS_ALLOWED or not module.startswith('forest_model'):
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Call):
                name = ast.unparse(node.func)
                if name in ('importlib.import_module', 'import_module', '__import__'):
                    wrong.append(f'{_where(path, node.lineno)}: {name}(...) in {module}')
    assert not wrong, 'imports by name at run time:\n' + '\n'.join(wrong)


def _is_ros(name: str) -> bool:
    top = name.split('.')[0]
    return top in ROS_PREFIXES or top.endswith(ROS_SUFFIXES)


def test_forest_model_never_imports_ros():
    wrong = []
    for module, path in MODULES.items():
        if not module.startswith('forest_model'):
            continue
        for imp in _imports(module, path):
            wrong += [f'{_where(path, imp.line)}: {module} imports {t}'
                      for t in imp.targets if _is_ros(t)]
    assert not wrong, 'forest_model must run without ROS:\n' + '\n'.join(wrong)


def test_no_import_cycles_between_modules():
    graph = {m: sorted({t for imp in _imports(m, p) for t in imp.targets
                        if t in MODULES and t != m})
             for m, p in MODULES.items()}
    # A package's __init__ importing its own submodules, and those importing siblings
    # directly, is the normal shape; a cycle means a module reaches back to itself.
    state: dict[str, int] = {}
    stack: list[str] = []
    cycles: list[str] = []

    def walk(m: str) -> None:
        state[m] = 1
        stack.append(m)
        for t in graph[m]:
            if state.get(t) == 1:
                cycles.append(' -> '.join(stack[stack.index(t):] + [t]))
            elif t not in state:
                walk(t)
        stack.pop()
        state[m] = 2

    for m in graph:
        if m not in state:
            walk(m)
    assert not cycles, 'import cycles:\n' + '\n'.join(cycles)


@pytest.mark.parametrize(('module', 'layer'), [
    ('forest_model.geometry.overlap', 'base'),
    ('forest_model.stage1.build', 'data'),
    ('forest_model.dlo.model', 'model'),
    ('forest_model.train.dlo_train', 'application'),
    ('forest_model.online.engine', 'application'),
    ('forest_model.evaluation.cli', 'evaluation'),
    ('forest_model.cli', 'cli'),
])
def test_layer_table(module, layer):
    assert LAYER_NAMES[layer_of(module)] == layer
