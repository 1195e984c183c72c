"""config/foxglove_layout.json: every topic and field it names is in the topic table and types."""

from __future__ import annotations

import copy
import dataclasses
from pathlib import Path

from biped_balance.lab.foxglove import (
    LAYOUT_PATH,
    check_layout,
    layout_references,
    load_layout,
    render_layout,
    table_topics,
)

REPO = Path(__file__).resolve().parents[3]
README = (REPO / 'README.md').read_text(encoding='utf8')


def _panels(tree) -> list[str]:
    if isinstance(tree, str):
        return [tree]
    return _panels(tree['first']) + _panels(tree['second'])


def test_every_topic_and_field_of_the_layout_is_in_the_table_and_the_types():
    layout = load_layout()
    assert check_layout(layout, README) == []
    topics = {r.topic for r in layout_references(layout)}
    # what the layout is for: ankle angles, CoP, torques, state, diagnostics, run_info
    for name in ('/joint_states', '/joint_commands', '/cop', '/balance/state', '/diagnostics',
                 '/run_info', '/studio_script/cop_edges', '/studio_script/supervisor_state'):
        assert name in topics, name
    # the README's table is the one parsed (not another table of the README)
    assert {'joint_states', 'cop', 'joint_commands', '/diagnostics'} <= table_topics(README)
    assert 'analyze' not in table_topics(README)


def test_the_panels_of_the_arrangement_are_configured_and_the_file_is_installed():
    layout = load_layout()
    assert sorted(_panels(layout['layout'])) == sorted(layout['configById'])
    setup = (REPO / 'setup.py').read_text()
    assert "glob('config/*.json')" in setup and LAYOUT_PATH.parent.name == 'config'


def test_the_check_finds_a_wrong_field_a_wrong_topic_and_a_wrong_script_field():
    layout = load_layout()
    bad = copy.deepcopy(layout)
    bad['configById']['Plot!ankles']['paths'][0]['value'] = '/joint_states.positions[2]'
    bad['configById']['Plot!torques']['paths'][0]['value'] = '/joint_command.effort[2]'
    bad['configById']['Plot!copx']['paths'][0]['value'] = '/studio_script/cop_edges.cop_z_m'
    node = next(iter(bad['userNodes'].values()))
    node['sourceCode'] = node['sourceCode'].replace('event.message.point.x',
                                                    'event.message.pose.x')
    problems = check_layout(bad, README)
    text = '\n'.join(problems)
    assert "no field 'positions'" in text
    assert '/joint_command is not in the topic table' in text
    assert 'cop_z_m' in text
    assert 'event.message.pose.x' in text
    assert len(problems) == 4


def test_the_rendering_draws_the_layout_from_a_bag(tmp_path):
    from biped_balance.lockstep.runner import LockstepRunner
    from biped_balance.lockstep.scenarios import builtin_scenario

    run = dataclasses.replace(builtin_scenario('pilot-slope').runs[0], duration_s=1.0)
    LockstepRunner(run, tmp_path / 'bag', stage_timing=False).run()
    out = render_layout(tmp_path / 'bag', tmp_path / 'layout.png')
    assert out.stat().st_size > 20_000
