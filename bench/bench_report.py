"""Bag analysis speed: `report` on a 60 s, 1 kHz bag with every topic of the README's table.

The bag is synthetic (biped_balance.report.synthetic: the topic table's 15 topics, 12 of
them at 1 kHz), written into a temporary directory before the clock starts. Figures:
`report.messages_per_s` (the bag's messages over the time to read them into series: all
messages are scanned, the topics the report does not use are skipped without being
deserialised), `report.wall_s_60s_bag` (the whole report: read, metrics, figure, report.md;
target < 10 s). Quick mode: a 10 s bag (the figure keeps its name, the stderr line says so).
"""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

from biped_balance.report.document import build_report
from biped_balance.report.series import load_series
from biped_balance.report.synthetic import SyntheticRun, write_synthetic_bag


def run(quick: bool) -> list[dict]:
    """Return the two report figures (quick: a 10 s bag)."""
    duration = 10.0 if quick else 60.0
    spec = SyntheticRun(duration_s=duration, rate_hz=1000.0, switch_s=2.0,
                        disturbance_s=duration - 5.0)
    with tempfile.TemporaryDirectory(prefix='bench_report_') as tmp:
        bag = Path(tmp) / 'bag'
        start = time.perf_counter()
        write_synthetic_bag(bag, spec)
        write_wall = time.perf_counter() - start
        size_mb = sum(p.stat().st_size for p in bag.iterdir()) / 1e6
        start = time.perf_counter()
        series = load_series(bag)
        read_wall = time.perf_counter() - start
        start = time.perf_counter()
        build_report([bag], Path(tmp) / 'out', progress=False, warn=lambda _: None)
        report_wall = time.perf_counter() - start
    print(f'bench_report: {duration:g} s bag, {series.message_count} messages, {size_mb:.0f} MB '
          f'(written in {write_wall:.1f} s); read {read_wall:.2f} s, report {report_wall:.2f} s',
          file=sys.stderr)
    return [
        {'name': 'report.messages_per_s', 'value': series.message_count / read_wall,
         'unit': 'msg/s'},
        {'name': 'report.wall_s_60s_bag', 'value': report_wall, 'unit': 's'},
    ]
