# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""bags/README.md's seed roles table agrees with the code's recipes and defaults, and no
seed has two roles (what decides a setting never reports it)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
import re

from markdown_tables import table_rows

from forest_model.checkpoints import default_value_path
from forest_model.evaluation.closed_loop import VALIDATION_SEED, ClosedLoopConfig
from forest_model.evaluation.pod import POD_SEEDS, PodConfig
from forest_model.online.pod_value import PodValueHead
from forest_model.train.recipes import RECIPES

README = Path(__file__).resolve().parents[1] / 'bags' / 'README.md'
#: The start of each role cell -> the role it names (a new row needs an entry here).
ROLES = {'training': 'training', 'validation': 'validation', 'test': 'test',
         'adaptation pool': 'adaptation', 'sample bags': 'sample',
         'bullet world: test': 'bullet test', 'bullet world: validation': 'bullet validation',
         'bullet world: sample bags': 'bullet sample', 'bullet world: training': 'bullet training',
         'pod value head: training': 'pod training',
         'ranking value head: training': 'ranking training'}
#: The closed-loop row names no role of its own: its seeds are the validation and test ones.
CLOSED_LOOP = 'closed loop'


@dataclass
class Seeds:
    """The seeds of one cell: listed ones, and all from ``open_from`` on ('N and up')."""

    listed: set[int]
    open_from: int | None = None

    def __contains__(self, seed: int) -> bool:
        return seed in self.listed or (self.open_from is not None and seed >= self.open_from)

    def shared_with(self, other: Seeds) -> set[int]:
        shared = {s for s in self.listed if s in other} | {s for s in other.listed if s in self}
        if self.open_from is not None and other.open_from is not None:
            shared.add(max(self.open_from, other.open_from))
        return shared


def parse_seeds(cell: str) -> Seeds:
    """'101-104', '6000 (base), 6100 (randomized)', '7600 and up' -> Seeds."""
    text = re.sub(r'`[^`]*`', '', cell)                       # commands name no seed here
    open_from = None
    if (m := re.search(r'\b(\d+) and up\b', text)) is not None:
        open_from = int(m.group(1))
        text = text[:m.start()] + text[m.end():]
    listed: set[int] = set()
    for lo, hi in re.findall(r'\b(\d+)-(\d+)\b', text):
        listed |= set(range(int(lo), int(hi) + 1))
    text = re.sub(r'\b\d+-\d+\b', '', text)
    listed |= {int(n) for n in re.findall(r'\b\d+\b', text)}
    return Seeds(listed, open_from)


def _rows(heading: str) -> list[list[str]]:
    return table_rows(README.read_text(), heading)


def role_table() -> tuple[dict[str, Seeds], dict[str, Seeds]]:
    """(role -> its seeds, the closed-loop row's 'decides'/'reports' seeds)."""
    roles: dict[str, Seeds] = {}
    closed: dict[str, Seeds] = {}
    for role, cell, _ in _rows('| role | seeds |'):
        if role.startswith(CLOSED_LOOP):
            for verb in ('decides', 'reports'):
                closed[verb] = Seeds({int(n) for n in re.findall(rf'\b(\d+) {verb}\b', cell)})
            continue
        name = next((v for k, v in sorted(ROLES.items(), key=lambda kv: -len(kv[0]))
                     if role.startswith(k)), None)
        assert name is not None, f'bags/README.md: seed role {role!r} unknown to this test'
        assert name not in roles, f'bags/README.md: role {name!r} has two rows'
        # the sample bags' row says after ';' which seed sample_pod draws (a role's, below)
        roles[name] = parse_seeds(cell.split(';')[0] if name == 'sample' else cell)
    assert set(roles) == set(ROLES.values()), f'bags/README.md: roles missing from the table: ' \
        f'{sorted(set(ROLES.values()) - set(roles))}'
    return roles, closed


def sample_bag_seeds() -> dict[str, int]:
    """bag name -> the --seed of its command in the sample bags table."""
    out = {}
    for bag, command, _ in _rows('| bag | command |'):
        m = re.search(r'--seed (\d+)', command)
        assert m is not None, f'bags/README.md: {bag}: no --seed in {command!r}'
        out[bag.strip('`')] = int(m.group(1))
    return out


def _data_recipes():
    for name, recipe in RECIPES.items():
        for data in (recipe.data, *recipe.more_data):
            yield name, data


def test_no_seed_has_two_roles():
    roles, _ = role_table()
    names = sorted(roles)
    clashes = {(a, b): sorted(roles[a].shared_with(roles[b]))
               for i, a in enumerate(names) for b in names[i + 1:]
               if roles[a].shared_with(roles[b])}
    assert not clashes, f'bags/README.md: seeds with two roles: {clashes}'
    for free in (4000,):           # the table's note: free for larger sets
        assert not any(free in s for s in roles.values()), f'{free} is said free but has a role'


def test_training_seeds_are_the_recipes():
    roles, _ = role_table()
    cpu = RECIPES['cpu']
    assert (cpu.data.engine, cpu.more_data) == ('pymunk', ())
    assert roles['training'].listed == set(cpu.data.seeds) and roles['training'].open_from \
        is None, f'training row {roles["training"]} != the cpu recipe\'s {cpu.data.seeds}'
    held_out = {k: v for k, v in roles.items() if 'training' not in k}
    shipped = PodValueHead.load(default_value_path()).meta
    pod_seeds = {int(re.search(r'(\d+)\.npz$', p).group(1)) for p in shipped['data']}
    assert pod_seeds == roles['pod training'].listed, \
        f'the shipped value head trained on pod seeds {pod_seeds}, the table says ' \
        f'{roles["pod training"]}'
    for name, data in _data_recipes():
        own = roles['bullet training' if data.engine == 'bullet' else 'training']
        for seed in data.seeds:
            other = [k for k, v in held_out.items() if seed in v]
            assert not other, f'recipe {name!r} trains on seed {seed}, a {other} seed'
            if data.engine == 'bullet':
                assert seed in own, f'recipe {name!r}: bullet seed {seed} outside {own}'


def test_validation_and_test_seeds_are_the_code_defaults():
    roles, closed = role_table()
    assert ClosedLoopConfig().seed == VALIDATION_SEED
    assert closed['decides'].listed == {VALIDATION_SEED}, closed
    assert VALIDATION_SEED in roles['validation']
    assert closed['reports'].listed and all(s in roles['test'] for s in closed['reports'].listed)
    assert PodConfig().seed == POD_SEEDS['pymunk']['validation']
    for engine, prefix in (('pymunk', ''), ('bullet', 'bullet ')):
        for role in ('validation', 'test'):
            seed = POD_SEEDS[engine][role]
            assert seed in roles[prefix + role], \
                f'POD_SEEDS[{engine!r}][{role!r}] = {seed} is not a {prefix + role} seed'


def test_sample_bag_seeds_are_the_sample_bags_commands():
    roles, _ = role_table()
    bags = sample_bag_seeds()
    # the pod sample bag draws pods of the pod protocol's validation seed (its own tag)
    assert bags.pop('sample_pod') == POD_SEEDS['pymunk']['validation']
    bullet = {s for b, s in bags.items() if 'bullet' in b}
    assert roles['bullet sample'].listed == bullet
    assert roles['sample'].listed == set(bags.values()) - bullet
