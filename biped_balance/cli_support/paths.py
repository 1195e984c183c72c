"""Option paths: configuration files by name, output files and directories checked up front."""

from __future__ import annotations

import argparse
import os
from collections.abc import Sequence
from pathlib import Path

from biped_balance.cli_support.parsing import CliError, shown


def config_name(text: str) -> str:
    """Argparse type for a config file option: the name exactly as typed (never a Path).

    `Path('./x.yaml')` is `x.yaml`, a bare name that `find_config_file` would look up in the
    config directories instead of the current one; keep the string and resolve it with
    `config_path`.

    Raises:
        argparse.ArgumentTypeError: the name is empty.
    """
    if not text.strip():
        msg = 'empty file name'
        raise argparse.ArgumentTypeError(msg)
    return text


def config_path(option: str, name: str) -> Path:
    """Resolve a config file option to an existing file, naming the option if not found.

    A name with a directory part ('./x.yaml', 'a/x.yaml', '/abs/x.yaml') is used as given;
    a bare name ('x.yaml') is looked up in the config directories.

    Args:
        option: the option, as the message names it ('--scenario-file').
        name: the value as typed (see `config_name`).

    Returns:
        The existing file, as an absolute path.

    Raises:
        CliError: not found (the message lists where it was looked for).
    """
    from hardware_bridge.codec.params import ConfigError, find_config_file

    if not name.strip():
        raise CliError(option, 'empty file name')
    try:
        return find_config_file(name).absolute()
    except ConfigError as exc:
        raise CliError(option, str(exc)) from None


def _exists(path: Path) -> bool:
    try:
        return path.exists()
    except OSError:  # e.g. ENAMETOOLONG, which Path.exists does not swallow
        return False


def _nearest_existing(path: Path) -> Path:
    probe = path
    while not _exists(probe) and probe != probe.parent:
        probe = probe.parent
    return probe


def _check_creatable(option: str, shown: str, path: Path) -> None:
    base = _nearest_existing(path.absolute())
    if not base.is_dir():
        msg = f'cannot create {shown}: {base} is a file, not a directory'
        raise CliError(option, msg)
    if not os.access(base, os.W_OK | os.X_OK):
        msg = f'cannot create {shown}: directory {base} is not writable'
        raise CliError(option, msg)


def _non_empty(option: str, value: str | os.PathLike[str]) -> Path:
    text = os.fspath(value)
    if not text.strip():
        msg = "empty path: give a name ('.' for the current directory)"
        raise CliError(option, msg)
    path = Path(text)
    base = _nearest_existing(path.absolute())
    try:
        name_max = os.pathconf(base if base.is_dir() else base.parent, 'PC_NAME_MAX')
    except (OSError, ValueError, AttributeError):  # not POSIX, or unknown
        name_max = 255
    for part in path.parts:
        if len(os.fsencode(part)) > name_max:
            msg = f'the name {shown(part)} is longer than a file name may be ({name_max} bytes)'
            raise CliError(option, msg)
    return path


def check_output_dir(option: str, value: str | os.PathLike[str], *, new: bool = False) -> Path:
    """Check, before any work, that an output directory can be written; create nothing.

    Args:
        option: the option, as the message names it ('--out').
        value: the path as typed; '' is refused (it would mean the current directory).
        new: the directory must not exist yet (a rosbag2 bag directory).

    Returns:
        The directory as a Path: an existing writable directory, or a creatable one.

    Raises:
        CliError: empty, an existing file, exists with `new`, or not writable/creatable.
    """
    path = _non_empty(option, value)
    if path.exists():
        if not path.is_dir():
            msg = f'{path} exists and is not a directory'
            raise CliError(option, msg)
        if new:
            msg = f'{path} exists already (give a new directory; nothing is overwritten)'
            raise CliError(option, msg)
        if not os.access(path, os.W_OK | os.X_OK):
            msg = f'directory {path} is not writable'
            raise CliError(option, msg)
        return path
    _check_creatable(option, str(path), path)
    return path


def check_output_file(option: str, value: str | os.PathLike[str], *,
                      suffixes: Sequence[str] = ()) -> Path:
    """Check, before any work, that an output file can be written; create nothing.

    The file's directory must exist (it is not created); an existing file is overwritten.

    Args:
        option: the option, as the message names it ('--csv').
        value: the path as typed; '' is refused.
        suffixes: allowed suffixes, lower case with the dot ('.png'); empty = any.

    Returns:
        The file as a Path.

    Raises:
        CliError: empty, '-', a directory, a wrong suffix, a missing or unwritable directory.
    """
    path = _non_empty(option, value)
    if os.fspath(value).strip() == '-':
        msg = "'-' (standard output) is not supported: give a file name"
        raise CliError(option, msg)
    if path.is_dir() or os.fspath(value).endswith(('/', os.sep)):
        msg = f'{path} is a directory, not a file'
        raise CliError(option, msg)
    if suffixes and path.suffix.lower() not in suffixes:
        msg = f'{path}: the file name must end in {" or ".join(suffixes)}'
        raise CliError(option, msg)
    parent = path.absolute().parent
    if not parent.exists():
        base = _nearest_existing(parent)
        reason = 'is a file' if not base.is_dir() else 'does not exist'
        shown = base if not base.is_dir() else path.parent
        msg = f'cannot write {path}: {shown} {reason}'
        raise CliError(option, msg)
    if not parent.is_dir():
        msg = f'cannot write {path}: {path.parent} is a file, not a directory'
        raise CliError(option, msg)
    if path.exists() and not os.access(path, os.W_OK):
        msg = f'cannot write {path}: the file is not writable'
        raise CliError(option, msg)
    if not path.exists() and not os.access(parent, os.W_OK | os.X_OK):
        msg = f'cannot write {path}: directory {path.parent} is not writable'
        raise CliError(option, msg)
    return path


def check_distinct(paths: dict[str, Path | None]) -> None:
    """Refuse two output options that name the same file (the second would overwrite it).

    Args:
        paths: option -> checked path (None = not given).

    Raises:
        CliError: naming the later option and the earlier one.
    """
    seen: dict[Path, str] = {}
    for option, path in paths.items():
        if path is None:
            continue
        key = Path(os.path.abspath(path))
        if key in seen:
            msg = f'{path} is also the {seen[key]} output; give another name'
            raise CliError(option, msg)
        seen[key] = option
