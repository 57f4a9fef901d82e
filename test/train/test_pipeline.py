# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""`forest pipeline`: a recipe's stages in order, each the command a person would type."""

import json
from pathlib import Path

from forest_model.checkpoints import CHECKPOINT_DIR, default_world_model_path
from forest_model.cli import main
from forest_model.evaluation.paper_tables import variant_file
from forest_model.train.pipeline import SHIPPED_RECIPES, STAGES, plan, recipes_named, run_plan
from forest_model.train.recipes import ABLATION_RECIPES, recipe
from forest_model.world.model import WorldModel


def test_the_cpu_plan_is_the_recipe_from_nothing_to_the_shipped_files(tmp_path):
    rec = recipe('cpu')
    steps = plan(rec, tmp_path)
    assert [s.stage for s in steps] == ['data', 'data', 'vae', 'placement', 'world', 'dlo']
    sims = steps[0].commands
    assert len(sims) == len(rec.data.seeds)             # the seeds are simulated side by side
    for seed, cmd in zip(rec.data.seeds, sims):
        assert cmd[1:] == ('sim', '--events', str(rec.data.events_per_seed), '--seed', str(seed),
                           '--height', str(rec.data.height_px), '--engine', 'pymunk',
                           '--world', rec.data.family, '--out', str(tmp_path / f'bag_{seed}'),
                           '--no-progress')
    build = steps[1].commands[0]
    assert build[1] == 'build-dataset' and build[-6:] == ('--out', str(tmp_path / 'cache'),
                                                          '--resolution', '64', '--workers', '2')
    world = steps[4].commands[0]
    assert world[0].endswith('torchrun') and world[3] == str(rec.processes)
    shipped = CHECKPOINT_DIR / 'forest_cpu_j.pt'     # the pymunk model, both-worlds' start
    assert world[world.index('--export') + 1] == str(shipped)
    assert world[world.index('--placement') + 1] == str(tmp_path / 'placement.pt')
    dlo = steps[5].commands[0]
    assert dlo[dlo.index('--out') + 1] == str(shipped.parent / 'dlo_cpu.pt')
    # another recipe writes into the work directory, never over the shipped files
    other = plan(recipe('adapt'), tmp_path, stages=('world',))[0].commands[0]
    assert other[other.index('--export') + 1] == str(tmp_path / 'forest_adapt_j.pt')


def test_the_two_world_plan_fine_tunes_the_shipped_model_on_both_worlds(tmp_path):
    rec = recipe('two-world')
    steps = plan(rec, tmp_path)
    # both worlds are simulated side by side, then each is built with its own induct camera
    assert [s.stage for s in steps] == ['data', 'data', 'data', 'placement', 'world', 'dlo']
    sims = steps[0].commands
    assert len(sims) == len(rec.data.seeds) + len(rec.more_data[0].seeds)
    engines = [cmd[cmd.index('--engine') + 1] for cmd in sims]
    assert engines == ['pymunk'] * len(rec.data.seeds) + ['bullet'] * 2
    pymunk, bullet = steps[1].commands[0], steps[2].commands[0]
    assert '--induct-px-per-m' not in pymunk
    assert bullet[bullet.index('--induct-px-per-m') + 1] == '300'
    caches = [str(tmp_path / 'cache'), str(tmp_path / 'cache_1')]
    shipped = CHECKPOINT_DIR / 'forest_cpu_j.pt'
    for step in steps[3:]:
        cmd = step.commands[0]
        at = cmd.index('--cache')
        assert list(cmd[at + 1:at + 3]) == caches, step.stage     # trained on both caches
        start = shipped.parent / ('dlo_cpu.pt' if step.stage == 'dlo' else shipped.name)
        assert cmd[cmd.index('--init') + 1] == str(start), step.stage
        assert '--vae' not in cmd, step.stage                      # the start's VAE is kept
    world = steps[4].commands[0]
    assert world[world.index('--export') + 1] == str(tmp_path / 'forest_two-world_j.pt')


def test_the_default_plan_makes_both_shipped_files_in_order(tmp_path):
    """`forest pipeline` with no recipe: cpu (the pymunk model), then both-worlds from it,
    each into the shipped directory; both-worlds' world file is the default model."""
    exports = []
    for name in SHIPPED_RECIPES:
        world = next(s for s in plan(recipe(name), tmp_path) if s.stage == 'world').commands[0]
        exports.append(world[world.index('--export') + 1])
    assert exports == [str(CHECKPOINT_DIR / 'forest_cpu_j.pt'), str(default_world_model_path())]
    world = next(s for s in plan(recipe('both-worlds'), tmp_path) if s.stage == 'world')
    cmd = world.commands[0]
    assert cmd[cmd.index('--init') + 1] == exports[0]


def test_the_data_stage_runs_for_real_and_resumes(tmp_path):
    rec = recipe('cpu').with_('data', seeds=(11,), events_per_seed=6)
    log = tmp_path / 'pipeline.md'
    run_plan(plan(rec, tmp_path, stages=('data',)), progress=False, log=log)
    index = json.loads((tmp_path / 'cache' / 'index.json').read_text())
    assert index['counts']['events'] == 6 and index['counts']['kept'] > 0
    rows = [r for r in log.read_text().splitlines() if r.startswith('| data |')]
    assert len(rows) == 2 and all('| done |' in r for r in rows)    # sim, then stage 1
    # a bag already there is not simulated again
    again = plan(rec, tmp_path, stages=('data',))
    assert again[0].commands == ()


def test_the_ablation_group_trains_each_variant_on_the_shipped_vae(tmp_path):
    recipes = recipes_named(['ablations', 'cpu-ablation'])       # a name given twice runs once
    assert [r.name for r in recipes] == list(ABLATION_RECIPES.values())
    shipped = CHECKPOINT_DIR / 'forest_cpu_j.pt'
    for rec in recipes:
        steps = plan(rec, tmp_path, stages=('data', 'vae', 'world'))
        assert 'vae' not in [s.stage for s in steps], rec.name     # the shipped VAE instead
        world = steps[-1].commands[0]
        assert world[world.index('--vae') + 1] == str(shipped), rec.name
        assert '--init' not in world, rec.name                     # the world from scratch
        # what paper-tables --variants finds
        export = Path(world[world.index('--export') + 1])
        export.touch()
        name = next(n for n, r in ABLATION_RECIPES.items() if r == rec.name)
        assert variant_file(tmp_path, name) == export


def test_paper_tables_finds_variants_under_their_earlier_names_too(tmp_path):
    assert variant_file(tmp_path, 'DI') is None
    (tmp_path / 'forest_DI.pt').touch()              # a directory of earlier runs
    assert variant_file(tmp_path, 'DI') == tmp_path / 'forest_DI.pt'
    (tmp_path / 'forest_cpu-ablation-DI_j.pt').touch()
    assert variant_file(tmp_path, 'DI') == tmp_path / 'forest_cpu-ablation-DI_j.pt'


def test_the_paper_recipe_on_a_gpu_builds_at_its_resolution_without_thread_limits(tmp_path):
    rec = recipe('paper-short')
    steps = plan(rec, tmp_path, device='cuda')
    build = next(s for s in steps if s.stage == 'data' and s.commands
                 and s.commands[0][1] == 'build-dataset').commands[0]
    assert build[build.index('--resolution') + 1] == str(rec.model.resolution) == '128'
    for step in steps:
        for cmd in step.commands:
            if 'train' in cmd:
                assert cmd[cmd.index('--device') + 1] == 'cuda' and '--threads' not in cmd


def test_forest_pipeline_dry_run_prints_the_steps(tmp_path, capsys):
    assert main(['pipeline', '--recipe', 'cpu', '--work', str(tmp_path), '--dry-run']) == 0
    out = capsys.readouterr().out
    assert out.count('[cpu data] ') == len(recipe('cpu').data.seeds) + 1
    for stage in STAGES[1:]:
        assert f'[cpu {stage}] ' in out
    assert main(['pipeline', '--work', str(tmp_path), '--stages', 'vae,nope',
                 '--dry-run']) == 1


def test_an_ablation_variant_trains_through_the_pipeline_for_real(tmp_path):
    """The world stage of a variant recipe, run as forest pipeline runs it (torchrun, the
    shipped VAE), on a small cache of its own: the file paper-tables reads, and its row in
    pipeline.md."""
    bag = tmp_path / 'bag'
    assert main(['sim', '--events', '40', '--seed', '11', '--height', '64', '--out', str(bag),
                 '--no-progress']) == 0
    assert main(['build-dataset', str(bag), '--out', str(tmp_path / 'cache')]) == 0
    assert main(['pipeline', '--recipe', 'cpu-ablation-J-noRGB', '--stages', 'world',
                 '--work', str(tmp_path), '--no-progress', '--world-arg=--iters',
                 '--world-arg=2', '--world-arg=--holdout', '--world-arg=0']) == 0
    found = variant_file(tmp_path, 'J-noRGB')
    assert found == tmp_path / 'forest_cpu-ablation-J-noRGB_j.pt'
    model = WorldModel.load(found)
    assert not model.config.use_rgb                      # the variant's one switch
    rows = [r for r in (tmp_path / 'pipeline.md').read_text().splitlines()
            if r.startswith('| world |')]
    assert len(rows) == 1 and '| done |' in rows[0]
