"""Launch-file test helpers: load a launch file, the package's console scripts, an ament prefix."""

from __future__ import annotations

import importlib.util
import os
import stat
import sys
from pathlib import Path
from types import ModuleType

import pytest

REPO = Path(__file__).resolve().parents[2]
LAUNCH_DIR = REPO / 'launch'
PACKAGE = 'biped_balance'


def load_launch_file(name: str) -> ModuleType:
    """Import launch/<name> (e.g. 'mock.launch.py') as a module."""
    path = LAUNCH_DIR / name
    spec = importlib.util.spec_from_file_location(name.replace('.', '_'), path)
    assert spec is not None and spec.loader is not None, path
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def write_wrapper(path: Path, target: str) -> None:
    """An executable that runs `module:function` of this checkout with this interpreter."""
    module, func = target.split(':')
    path.write_text(
        f'#!{sys.executable}\n'
        'import sys\n'
        f'sys.path.insert(0, {str(REPO)!r})\n'
        f'from {module} import {func}\n'
        f'sys.exit({func}())\n')
    path.chmod(path.stat().st_mode | stat.S_IXUSR | stat.S_IXGRP | stat.S_IXOTH)


@pytest.fixture
def ament_prefix(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                 installed_scripts: dict[str, str]) -> Path:
    """A throw-away install prefix where ament_index finds this checkout as biped_balance.

    share/ament_index marker, share/biped_balance/{package.xml,config,launch} (symlinks to the
    checkout) and lib/biped_balance/<executable> wrappers for every console script, put first
    on AMENT_PREFIX_PATH (as a sourced colcon install would be).
    """
    prefix = tmp_path / 'install'
    index = prefix / 'share' / 'ament_index' / 'resource_index' / 'packages'
    index.mkdir(parents=True)
    (index / PACKAGE).write_text('')
    share = prefix / 'share' / PACKAGE
    share.mkdir(parents=True)
    for name in ('package.xml', 'config', 'launch'):
        (share / name).symlink_to(REPO / name)
    lib = prefix / 'lib' / PACKAGE
    lib.mkdir(parents=True)
    for exe, target in installed_scripts.items():
        write_wrapper(lib / exe, target)
    old = os.environ.get('AMENT_PREFIX_PATH', '')
    monkeypatch.setenv('AMENT_PREFIX_PATH', os.pathsep.join(p for p in (str(prefix), old) if p))
    return prefix


@pytest.fixture(scope='session')
def launch_files() -> dict[str, ModuleType]:
    """The package's launch files as modules: {'mock': ..., 'robot': ...}."""
    return {'mock': load_launch_file('mock.launch.py'),
            'robot': load_launch_file('robot.launch.py')}


@pytest.fixture(scope='session')
def installed_scripts(ros_loop: ModuleType) -> dict[str, str]:
    """setup.py's console_scripts (name -> 'module:function'), as bench/ros_loop.py reads them."""
    return ros_loop.console_scripts()
