"""Dependencies: every one capped, the installed ones inside, the rosbags pin the writer's."""

from __future__ import annotations

import ast
import re
from importlib.metadata import version
from pathlib import Path

import pytest

from biped_balance.recording import writer

SETUP = Path(__file__).resolve().parents[1] / 'setup.py'


def _requirements() -> dict[str, list[str]]:
    """{'install': [...], extra: [...]} as written in setup.py (read, never executed)."""
    tree = ast.parse(SETUP.read_text(encoding='utf8'))
    call = next(n for n in ast.walk(tree) if isinstance(n, ast.Call)
                and getattr(n.func, 'id', '') == 'setup')
    kw = {k.arg: k.value for k in call.keywords}
    out = {'install': ast.literal_eval(kw['install_requires'])}
    out.update(ast.literal_eval(kw['extras_require']))
    return out


def _split(req: str) -> tuple[str, list[tuple[str, tuple[int, ...]]]]:
    m = re.fullmatch(r'([A-Za-z0-9_.-]+)(?:\[[^\]]*\])?(.*)', req)
    assert m, req
    specs = []
    for part in filter(None, m.group(2).split(',')):
        op, ver = re.fullmatch(r'\s*(>=|<)\s*([0-9.]+)\s*', part).groups()
        specs.append((op, tuple(int(x) for x in ver.split('.'))))
    return m.group(1), specs


def _installed(name: str) -> tuple[int, ...]:
    return tuple(int(re.match(r'\d+', x).group()) for x in version(name).split('.')[:3])


@pytest.mark.parametrize('group', ['install', 'test', 'ros'])
def test_every_dependency_has_an_upper_bound_and_the_installed_release_is_inside(group):
    reqs = _requirements()[group]
    assert reqs
    for req in reqs:
        name, specs = _split(req)
        ops = [op for op, _ in specs]
        assert ops.count('<') == 1 and ops.count('>=') == 1, req
        found = _installed(name)
        for op, bound in specs:
            assert (found >= bound) if op == '>=' else (found < bound), (req, found)


def test_the_rosbags_pin_is_the_range_the_writer_is_tested_with():
    (req,) = [r for r in _requirements()['install'] if r.startswith('rosbags')]
    _, specs = _split(req)
    assert dict(specs) == {'>=': writer.ROSBAGS_TESTED[0], '<': writer.ROSBAGS_TESTED[1]}
    writer.check_rosbags_version()  # the installed one passes
    assert writer.rosbags_version() == _installed('rosbags')


@pytest.mark.parametrize('found', [(0, 11, 8), (0, 12), (0, 12, 0), (1, 0, 0), (0, 10, 2)])
def test_a_rosbags_outside_the_tested_range_is_refused(found):
    with pytest.raises(RuntimeError, match=r'outside the range .*>=0\.11\.9,<0\.12'):
        writer.check_rosbags_version(found)
