# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""Imports point one way: each module of forest_model, forest_ros, bench/ and tools/ imports
only its own layer or lower ones (docs/design.md, "Layers"), never inside a function, never a
command-line module or another module's private name; forest_model never imports ROS; a
command-line module's functions of parsed arguments stay short. Read from the source (ast)."""

from __future__ import annotations

import ast
from pathlib import Path
import re

import pytest

REPO = Path(__file__).resolve().parents[1]
#: what is read: the two packages, and the scripts under bench/ and tools/.
PACKAGES = ('forest_model', 'forest_ros', 'bench', 'tools')
DESIGN = REPO / 'docs' / 'design.md'

#: Bottom to top. A module belongs to the layer of the longest prefix that names it; a name in
#: EXACT names that module alone (the package forest_model is base, its new modules are not).
LAYERS: tuple[tuple[str, tuple[str, ...]], ...] = (
    ('base', ('forest_model', 'forest_model.types', 'forest_model.errors',
              'forest_model.settings', 'forest_model.geometry', 'forest_model.checkpoints',
              'forest_model.parallel')),
    ('data', ('forest_model.sim', 'forest_model.bag', 'forest_model.stage1',
              'forest_model.armbench')),
    ('model', ('forest_model.world', 'forest_model.dlo')),
    ('application', ('forest_model.train', 'forest_model.online', 'forest_model.planning')),
    ('evaluation', ('forest_model.evaluation',)),
    ('cli', ('forest_model.cli', 'forest_model.commands', 'forest_model.bench_cli',
             'forest_model.demo', 'forest_model.launch')),
    ('ros', ('forest_ros',)),
    ('scripts', ('bench', 'tools')),
)
EXACT = frozenset({'forest_model'})
LAYER_NAMES = tuple(name for name, _ in LAYERS)

#: Top-level names of ROS client libraries and message packages: forest_model trains and
#: evaluates on machines with no ROS at all (rosbags, pure Python, is not ROS).
ROS_PREFIXES = ('rclpy', 'rosidl', 'rmw', 'launch', 'launch_ros', 'ament_index_python',
                'message_filters', 'cv_bridge', 'tf2_ros', 'builtin_interfaces',
                'forest_interfaces')
ROS_SUFFIXES = ('_msgs', '_srvs', '_interfaces')

#: The only module that imports by name at run time: `forest` loads just the subcommand it
#: runs, so that `forest --help` does not import torch.
DYNAMIC_IMPORTS_ALLOWED = {'forest_model.commands'}


def _modules() -> dict[str, Path]:
    out = {}
    for package in PACKAGES:
        paths = sorted((REPO / package).rglob('*.py'))
        if package == 'tools':  # scripts without a suffix that are Python
            paths += [p for p in sorted((REPO / package).iterdir())
                      if p.is_file() and not p.suffix and p.read_text(errors='replace')
                      .startswith('#!/usr/bin/env python')]
        for path in paths:
            parts = list(path.relative_to(REPO).with_suffix('').parts)
            if '.venv' in parts or '__pycache__' in parts:
                continue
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
            under = module.startswith(prefix + '.') and prefix not in EXACT
            if (module == prefix or under) and len(prefix) > best_len:
                best, best_len = index, len(prefix)
    return best


class _Import:
    def __init__(self, node: ast.stmt, targets: list[str], nested_in: str | None,
                 names: list[str] = ()):
        self.line = node.lineno
        self.targets = targets
        self.nested_in = nested_in
        #: `from base import a, b`: (base, a), (base, b); empty for `import x`.
        self.names = list(names)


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
                found.append(_Import(child, targets, scope,
                                     [(base, a.name) for a in child.names]))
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
        if own is None:   # test_every_module_has_a_layer names it
            continue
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


def _is_cli(module: str) -> bool:
    """A command-line module: `forest` itself, `<pkg>.cli` or `<pkg>.<name>_cli`."""
    last = module.rsplit('.', 1)[-1]
    return module in MODULES and (last == 'cli' or last.endswith('_cli'))


def test_no_module_imports_a_command_line_module():
    # Command-line modules parse flags and print; what two commands share lives in a library
    # module both import. `forest` loads its subcommands by name (DYNAMIC_IMPORTS_ALLOWED).
    wrong = []
    for module, path in MODULES.items():
        for imp in _imports(module, path):
            wrong += [f'{_where(path, imp.line)}: {module} imports {t}'
                      for t in imp.targets if t != module and _is_cli(t)]
    assert not wrong, 'command-line modules imported as libraries:\n' + '\n'.join(wrong)


#: The most lines a function of parsed arguments in a command-line module spans: it builds
#: a config from them, calls the library function that takes it and prints what that returns.
CLI_FUNCTION_MAX_LINES = 30


def _takes_parsed_arguments(node: ast.FunctionDef | ast.AsyncFunctionDef) -> bool:
    a = node.args
    return any(p.arg == 'args' or (p.annotation is not None and ast.unparse(p.annotation) in
                                   ('argparse.Namespace', 'Namespace'))
               for p in (*a.posonlyargs, *a.args, *a.kwonlyargs))


def test_command_line_functions_only_parse_and_print():
    # A command-line module's functions of parsed arguments stay short: the workflow they
    # start is a library function of a config (docs/design.md, "Layers").
    wrong = []
    for module, path in MODULES.items():
        if not (module.startswith('forest_model') and _is_cli(module)):
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)) \
                    and _takes_parsed_arguments(node):
                lines = node.end_lineno - node.lineno + 1
                if lines > CLI_FUNCTION_MAX_LINES:
                    wrong.append(f'{_where(path, node.lineno)}: {node.name} spans {lines} lines')
    assert not wrong, (f'command-line functions over {CLI_FUNCTION_MAX_LINES} lines (move the '
                       'workflow into a library function of a config):\n' + '\n'.join(wrong))


def _private(name: str) -> bool:
    return name.startswith('_') and not (name.startswith('__') and name.endswith('__'))


def test_no_module_uses_another_modules_private_names():
    wrong = []
    for module, path in MODULES.items():
        aliases: dict[str, str] = {}
        for imp in _imports(module, path):
            for base, name in imp.names:
                if base in MODULES and base != module and _private(name):
                    wrong.append(f'{_where(path, imp.line)}: {module} imports {base}.{name}')
                if f'{base}.{name}' in MODULES:
                    aliases[name] = f'{base}.{name}'
        tree = ast.parse(path.read_text())
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                for a in node.names:
                    if a.name in MODULES:
                        aliases[a.asname or a.name] = a.name
            elif isinstance(node, ast.ImportFrom):
                for a in node.names:
                    if a.asname and a.name in aliases:
                        aliases[a.asname] = aliases[a.name]
        for node in ast.walk(tree):
            if isinstance(node, ast.Attribute) and _private(node.attr):
                owner = ast.unparse(node.value)
                if owner in aliases and aliases[owner] != module:
                    wrong.append(f'{_where(path, node.lineno)}: {module} uses '
                                 f'{aliases[owner]}.{node.attr}')
    assert not wrong, "another module's private names:\n" + '\n'.join(wrong)


def _design_layers() -> dict[str, list[str]]:
    """layer -> its modules, as docs/design.md's "Layers" table lists them: a name that starts
    with '.' is a module of the package named first in its cell (`.types`: forest_model.types),
    a folder (`bench/`) is the package of that name."""
    section = DESIGN.read_text().split('## Layers', 1)[1].split('\n## ', 1)[0]
    out: dict[str, list[str]] = {}
    for line in section.splitlines():
        cells = [c.strip() for c in line.strip().strip('|').split('|')]
        if len(cells) < 3 or cells[0] in ('layer', '') or set(cells[0]) <= set('-'):
            continue
        names, package = [], ''
        for name in re.findall(r'`([^`]+)`', cells[1]):
            name = name.rstrip('/')
            if name.startswith('.'):
                name = package + name
            else:
                package = name.split('.')[0]
            names.append(name)
        out[cells[0]] = names
    return out


def test_design_doc_lists_the_layer_table():
    # docs/design.md is the project's account of the layers; this table is its check: the
    # same layers, in the same order, each with the same modules.
    doc = _design_layers()
    assert list(doc) == list(LAYER_NAMES), (f'{DESIGN.relative_to(REPO)}: layers {list(doc)}, '
                                            f'test_layers.LAYERS has {list(LAYER_NAMES)}')
    wrong = [f'{name}: the doc lists {doc[name]}, LAYERS {list(modules)}'
             for name, modules in LAYERS if doc[name] != list(modules)]
    assert not wrong, f'{DESIGN.relative_to(REPO)} "Layers" differs:\n' + '\n'.join(wrong)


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
    ('forest_model', 'base'),
    ('bench.bench_world', 'scripts'),
    ('forest_ros.foresight_node', 'ros'),
])
def test_layer_table(module, layer):
    assert LAYER_NAMES[layer_of(module)] == layer


def test_a_new_module_under_the_bare_package_has_no_layer():
    # forest_model itself is base, but that must not place every new forest_model.x there.
    assert layer_of('forest_model.something_new') is None
    assert layer_of('forest_model.world.something_new') == LAYER_NAMES.index('model')


NODES = sorted(p.name for p in (REPO / 'forest_ros').glob('*_node.py'))
#: A backstop; what keeps a node thin is test_a_node_decides_nothing_itself.
NODE_MAX_LINES = 350
#: The choices of foresight_node's `fallback` parameter (online.policy.ServingPolicy's).
FALLBACK_MODES = ('off', 'auto')
#: The only names a node imports from the tracker: the parts it subscribes to.
TRACKER_NAMES = {'PRE_PARTS', 'OPTIONAL_PARTS', 'POST_PARTS'}


def _constants(path: Path, assigned: str | None = None, called: str | None = None) -> set[str]:
    """The strings of a module: the tuple assigned to `assigned`, or the first argument of
    every call of `called`."""
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if assigned and isinstance(node, ast.Assign) and any(
                isinstance(t, ast.Name) and t.id == assigned for t in node.targets):
            out |= {e.value for e in ast.walk(node.value) if isinstance(e, ast.Constant)}
        if called and isinstance(node, ast.Call) and ast.unparse(node.func) == called \
                and node.args and isinstance(node.args[0], ast.Constant):
            out.add(node.args[0].value)
    return out


#: What a node never decides itself: the kinds of the tracker's actions (online.serving
#: carries them out), the DLO sources of the planner's objective (planning) and the fallback
#: modes (online.policy).
ACTION_KINDS = _constants(REPO / 'forest_model' / 'online' / 'tracker.py', called='Action')
DECIDED_ELSEWHERE = (ACTION_KINDS | _constants(REPO / 'forest_model' / 'planning.py',
                                               assigned='DLO_SOURCES') | set(FALLBACK_MODES))


def _decisions(source: str, name: str) -> list[str]:
    """Where a node module branches on what forest_model decides, or reaches into the
    tracker: a comparison with (or a match case on) an action kind, a DLO source or a fallback
    mode; any `.kind`; the tracker itself; another object's private name."""
    tree = ast.parse(source)
    wrong = []

    def at(node: ast.AST, what: str) -> None:
        wrong.append((node.lineno, f'{what}: {ast.unparse(node)[:80]}'))

    for node in ast.walk(tree):
        if isinstance(node, (ast.Compare, ast.match_case)):
            tree_of = node.pattern if isinstance(node, ast.match_case) else node
            names = {c.value for c in ast.walk(tree_of) if isinstance(c, ast.Constant)
                     and isinstance(c.value, str)} & DECIDED_ELSEWHERE
            if names:
                at(tree_of, f'branches on {sorted(names)}')
        elif isinstance(node, ast.Attribute) and node.attr in ('kind', 'tracker'):
            at(node, f'uses .{node.attr}')
        elif isinstance(node, ast.Attribute) and _private(node.attr) and not (
                isinstance(node.value, ast.Name) and node.value.id in ('self', 'cls')):
            at(node, "uses another object's private name")
        elif isinstance(node, ast.ImportFrom) and node.module == 'forest_model.online.tracker':
            extra = {a.name for a in node.names} - TRACKER_NAMES
            if extra:
                at(node, f'imports {sorted(extra)} from the tracker')
        elif isinstance(node, ast.Name) and node.id in ('StowTracker', 'Action'):
            at(node, 'names the tracker')
    return [f'{name}:{line}: {text}' for line, text in sorted(wrong)]


def test_the_tracker_kinds_are_read():
    assert {'predict', 'score', 'reject', 'conflict', 'unscored', 'notice', 'held'} \
        <= ACTION_KINDS
    assert {'learned', 'geometric', 'capacity'} <= DECIDED_ELSEWHERE


@pytest.mark.parametrize('node', NODES)
def test_a_node_decides_nothing_itself(node):
    """A node keeps callbacks, parameters, publishing and the executor (as the nodes of
    ros2/examples do): what is done with a stow's parts is online.serving's (it turns the
    tracker's actions into plain results), what is answered and within which limits
    online.policy's, the planner's choice planning's; the node turns results into messages."""
    wrong = _decisions((REPO / 'forest_ros' / node).read_text(), f'forest_ros/{node}')
    assert not wrong, (f'forest_ros/{node} decides what forest_model decides (move it to '
                       'forest_model.online or forest_model.planning):\n' + '\n'.join(wrong))


def test_the_check_finds_a_dispatch():
    found = _decisions('def f(self, action):\n'
                       '    if action.kind == "predict":\n'
                       '        self.tracker.failed(1)\n'
                       '    match objective:\n'
                       '        case "geometric":\n'
                       '            pass\n'
                       '    other._internal()\n', 'x_node.py')
    assert len(found) == 5, found
    assert any("branches on ['geometric']" in f for f in found), found


@pytest.mark.parametrize('node', NODES)
def test_the_nodes_stay_short(node):
    lines = len((REPO / 'forest_ros' / node).read_text().splitlines())
    assert lines <= NODE_MAX_LINES, (f'forest_ros/{node} has {lines} lines: move logic to '
                                     'forest_model.online')
