"""Where the package's config files are looked up: env, source tree, install prefixes."""

from __future__ import annotations

import os
import sys
from pathlib import Path
from typing import Final

#: Environment variable that points at a directory holding the config files.
CONFIG_DIR_ENV: Final[str] = 'BIPED_BALANCE_CONFIG_DIR'


def config_search_dirs(packages_dir: Path | None = None) -> list[Path]:
    """Return the directories searched for config files, in order.

    1. `$BIPED_BALANCE_CONFIG_DIR` when set;
    2. the repository's `config/` (source checkout or editable install);
    3. `<prefix>/share/biped_balance/config` of the prefix the package is installed in
       (`<prefix>/lib/pythonX.Y/site-packages/<package>`: a colcon install space, or a
       pip install with `--prefix`);
    4. `<p>/share/biped_balance/config` for each `p` of `$AMENT_PREFIX_PATH` (a sourced
       ROS 2 workspace);
    5. `<sys.prefix>/share/biped_balance/config` (a pip install into a venv).

    Args:
        packages_dir: the directory holding the calling top-level package (the repository
            root, or a site-packages); default: biped_common's.
    """
    share = Path('share') / 'biped_balance' / 'config'
    root = Path(__file__).resolve().parents[1] if packages_dir is None else packages_dir
    dirs = []
    env = os.environ.get(CONFIG_DIR_ENV)
    if env:
        dirs.append(Path(env))
    dirs.append(root / 'config')
    if root.name in ('site-packages', 'dist-packages'):
        dirs.append(root.parents[2] / share)
    dirs.extend(Path(p) / share for p in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep)
                if p)
    dirs.append(Path(sys.prefix) / share)
    unique: list[Path] = []
    for d in dirs:
        if d not in unique:
            unique.append(d)
    return unique


def shipped_config(name: str) -> Path | None:
    """A file of the package's config/ found in `config_search_dirs()` (None if absent)."""
    return next((d / name for d in config_search_dirs() if (d / name).is_file()), None)
