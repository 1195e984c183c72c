"""`runs DIR`: the bags of a directory as a table (scenario, date, outcome, settling x and y)."""

from __future__ import annotations

import sys
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from biped_balance.report.bagio import BagError, open_bag
from biped_balance.report.metrics import MetricOptions, run_metrics
from biped_balance.report.series import EPOCH_CLOCK_S, run_info_value, series_of_bag

#: Run-description keys that may hold the wall-clock start of a run.
DATE_KEYS = ('date', 'started', 'start_time', 'started_at', 'created', 'wall_time')


#: How deep `find_bags` looks below the directory (a lab's DIR/experiment/run/bag).
MAX_DEPTH = 4


def _is_bag_dir(path: Path) -> bool:
    return (path / 'metadata.yaml').is_file() or any(
        p.suffix in ('.mcap', '.db3') for p in path.iterdir())


def find_bags(directory: Path) -> list[Path]:
    """Bags inside `directory`, up to `MAX_DEPTH` levels down: bag directories, bare files.

    A bag directory is not searched further (its .mcap is the bag, not another one).

    Raises:
        BagError: `directory` does not exist or is not a directory.
    """
    if not directory.exists():
        msg = f'{directory}: no such directory'
        raise BagError(msg)
    if not directory.is_dir():
        msg = f'{directory} is not a directory'
        raise BagError(msg)
    out: list[Path] = []

    def walk(folder: Path, depth: int) -> None:
        for entry in sorted(folder.iterdir()):
            if entry.is_dir():
                if _is_bag_dir(entry):
                    out.append(entry)
                elif depth < MAX_DEPTH:
                    walk(entry, depth + 1)
            elif entry.suffix in ('.mcap', '.db3'):
                out.append(entry)

    walk(directory, 1)
    return out


def _date(run: Any, bag_path: Path) -> str:
    start = run.starting_time_ns
    if start is not None and start * 1e-9 >= EPOCH_CLOCK_S:
        return datetime.fromtimestamp(start * 1e-9, UTC).strftime('%Y-%m-%d %H:%M')
    if run.time_origin_s >= EPOCH_CLOCK_S:
        return datetime.fromtimestamp(run.time_origin_s, UTC).strftime(
            '%Y-%m-%d %H:%M')
    value = run_info_value(run.run_info, *DATE_KEYS)
    if isinstance(value, str) and value:
        return value
    mtime = max((p.stat().st_mtime for p in ([bag_path] if bag_path.is_file()
                                              else bag_path.iterdir())), default=0.0)
    return datetime.fromtimestamp(mtime, UTC).strftime('%Y-%m-%d %H:%M') + ' (file)'


def list_runs(directory: str | Path, *, settle_band_m: float = 0.005,
              progress: bool = True) -> list[dict[str, Any]]:
    """One row per bag in `directory` (a bag that cannot be read gets a row saying why).

    Returns:
        Rows with bag, scenario, date, duration_s, outcome, settling_time_x_s and
        settling_time_y_s (CoP x and y, `run_metrics`).
    """
    from tqdm import tqdm

    rows = []
    directory = Path(directory)
    bags = find_bags(directory)
    for path in tqdm(bags, desc='bags', unit='bag', file=sys.stderr,
                     disable=not (progress and sys.stderr.isatty())):
        row: dict[str, Any] = {'bag': path.relative_to(directory).as_posix(),
                               'scenario': None, 'date': None,
                               'duration_s': None, 'outcome': None,
                               'settling_time_x_s': None, 'settling_time_y_s': None}
        try:
            run = series_of_bag(open_bag(path))
        except BagError as exc:
            row['outcome'] = f'unreadable: {str(exc).removeprefix(str(path) + ": ")}'
            rows.append(row)
            continue
        m = run_metrics(run, MetricOptions(settle_band_m=settle_band_m))
        row.update(scenario=m['scenario'], date=_date(run, path), duration_s=m['duration_s'],
                   outcome=m['outcome'], settling_time_x_s=m['settling_time_x_s'],
                   settling_time_y_s=m['settling_time_y_s'])
        rows.append(row)
    return rows


def format_table(rows: list[dict[str, Any]]) -> str:
    """A plain-text table of `list_runs` rows."""
    head = ('bag', 'scenario', 'date', 'duration s', 'outcome', 'settling x s', 'settling y s')
    keys = ('bag', 'scenario', 'date', 'duration_s', 'outcome', 'settling_time_x_s',
            'settling_time_y_s')

    def cell(value: Any) -> str:
        if value is None:
            return '-'
        return f'{value:.3f}' if isinstance(value, float) else str(value)

    table = [head] + [tuple(cell(r[k]) for k in keys) for r in rows]
    widths = [max(len(r[i]) for r in table) for i in range(len(head))]
    return '\n'.join('  '.join(c.ljust(w) for c, w in zip(r, widths, strict=True)).rstrip()
                     for r in table)
