"""The load-cell calibration file: gains, offsets, date, how they were found (YAML).

Written atomically (a temporary file in the same directory, flushed and fsynced, then
`os.replace`): a crash or a full disk leaves the old file whole, never half a new one.
Read back strictly: a missing file, a file that is not this format, other cell names or
bad numbers raise `CalibrationFileError` naming the file and the field; nothing is
changed then (the caller keeps its configured calibration, the file is left as it is).
"""

from __future__ import annotations

import contextlib
import datetime as _dt
import math
import os
import tempfile
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Final

import yaml

#: The `format` key of a calibration file.
FILE_FORMAT: Final[str] = 'biped_balance/load_cell_calibration/1'


class CalibrationFileError(ValueError):
    """A calibration file that cannot be used (missing, malformed, other cells)."""


@dataclass(frozen=True)
class LoadCellCalibrationRecord:
    """A load-cell calibration as stored: values, date and provenance.

    Attributes:
        cell_names: the cells, in the order of the lists.
        newtons_per_count: gain per cell, N/count (> 0).
        offset_counts: zero-load reading per cell, counts.
        date_utc: when it was made (ISO 8601, UTC).
        method: how ('configured', 'tare', 'scale', 'file', ...).
        details: the method's figures (mass, stances, rank, residual, ...).
    """

    cell_names: tuple[str, ...]
    newtons_per_count: tuple[float, ...]
    offset_counts: tuple[float, ...]
    date_utc: str = ''
    method: str = 'configured'
    details: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        n = len(self.cell_names)
        for name in ('newtons_per_count', 'offset_counts'):
            values = tuple(getattr(self, name))
            if len(values) != n:
                msg = f'{name}: {len(values)} values for {n} cells'
                raise CalibrationFileError(msg)
            for i, v in enumerate(values):
                if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                    msg = f'{name}[{i}] must be a finite number, got {v!r}'
                    raise CalibrationFileError(msg)
            object.__setattr__(self, name, tuple(float(v) for v in values))
        for i, g in enumerate(self.newtons_per_count):
            if g <= 0.0:
                msg = f'newtons_per_count[{i}] = {g} must be > 0'
                raise CalibrationFileError(msg)

    def as_dict(self) -> dict[str, Any]:
        """Plain data (run_info, the file)."""
        return {'format': FILE_FORMAT, 'date_utc': self.date_utc, 'method': self.method,
                'cell_names': list(self.cell_names),
                'newtons_per_count': list(self.newtons_per_count),
                'offset_counts': list(self.offset_counts), 'details': dict(self.details)}


def utc_now_iso() -> str:
    """The current UTC time, ISO 8601 to the second."""
    return _dt.datetime.now(_dt.UTC).replace(microsecond=0).isoformat()


def write_calibration_file(path: str | Path, record: LoadCellCalibrationRecord) -> Path:
    """Write `record` to `path` atomically (tmp in the same directory + os.replace).

    Raises:
        OSError: the directory is not writable (the old file is untouched).
    """
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    text = yaml.safe_dump(_plain(record.as_dict()), sort_keys=False)
    fd, tmp = tempfile.mkstemp(prefix=f'.{target.name}.', suffix='.tmp', dir=target.parent)
    try:
        with os.fdopen(fd, 'w', encoding='utf-8') as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, target)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise
    try:  # the rename itself durable
        dfd = os.open(target.parent, os.O_RDONLY)
    except OSError:
        return target
    try:
        os.fsync(dfd)
    except OSError:
        pass
    finally:
        os.close(dfd)
    return target


def read_calibration_file(path: str | Path,
                          cell_names: Sequence[str] | None = None) -> LoadCellCalibrationRecord:
    """Read a calibration file; check its cells against `cell_names` (reordered to them).

    Raises:
        CalibrationFileError: missing, unreadable, not this format, other cells, bad values.
    """
    p = Path(path)
    where = f'load-cell calibration file {str(p)!r}'
    if not p.is_file():
        msg = f'{where} does not exist' + (' (it is a directory)' if p.is_dir() else '')
        raise CalibrationFileError(msg)
    try:
        data = yaml.safe_load(p.read_text(encoding='utf-8'))
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as exc:
        msg = f'{where} cannot be read: {type(exc).__name__}: {exc}'
        raise CalibrationFileError(msg) from None
    if not isinstance(data, dict):
        msg = f'{where}: expected a mapping, got {type(data).__name__}'
        raise CalibrationFileError(msg)
    if data.get('format') != FILE_FORMAT:
        msg = f'{where}: format must be {FILE_FORMAT!r}, got {data.get("format")!r}'
        raise CalibrationFileError(msg)
    for key in ('cell_names', 'newtons_per_count', 'offset_counts'):
        if not isinstance(data.get(key), list):
            msg = f'{where}: {key} must be a list'
            raise CalibrationFileError(msg)
    names = tuple(str(c) for c in data['cell_names'])
    details = data.get('details') or {}
    if not isinstance(details, dict):
        msg = f'{where}: details must be a mapping'
        raise CalibrationFileError(msg)
    try:
        record = LoadCellCalibrationRecord(names, tuple(data['newtons_per_count']),
                                           tuple(data['offset_counts']),
                                           str(data.get('date_utc') or ''),
                                           str(data.get('method') or 'file'), details)
    except CalibrationFileError as exc:
        msg = f'{where}: {exc}'
        raise CalibrationFileError(msg) from None
    if cell_names is not None:
        want = tuple(cell_names)
        if sorted(want) != sorted(names) or len(set(names)) != len(names):
            msg = f'{where}: cells {list(names)} are not the bridge\'s {list(want)}'
            raise CalibrationFileError(msg)
        idx = [names.index(c) for c in want]
        record = LoadCellCalibrationRecord(
            want, tuple(record.newtons_per_count[i] for i in idx),
            tuple(record.offset_counts[i] for i in idx), record.date_utc, record.method,
            record.details)
    return record


def _plain(value: Any) -> Any:
    """Plain YAML types (tuples as lists, numpy scalars as floats)."""
    if isinstance(value, Mapping):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, bool) or value is None or isinstance(value, (int, str)):
        return value
    if isinstance(value, float):
        return value
    try:
        return float(value)
    except (TypeError, ValueError):
        return str(value)
