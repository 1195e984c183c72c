"""Synthetic bags for the report tests (short, 200 Hz, all topics of the table)."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import pytest

from biped_balance.report.synthetic import SyntheticRun, write_synthetic_bag

#: A short run: HOLD to 1 s, slope change at 3 s, 6 s long, 200 Hz.
SHORT = SyntheticRun(duration_s=6.0, rate_hz=200.0, switch_s=1.0, disturbance_s=3.0,
                     cop_peak_m=0.04, cop_tau_s=0.3)


@pytest.fixture(scope='session')
def short_run() -> SyntheticRun:
    """The closed-form run the session bags hold."""
    return SHORT


@pytest.fixture(scope='session')
def mcap_bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """An MCAP bag of SHORT with every topic (written once per session)."""
    return write_synthetic_bag(tmp_path_factory.mktemp('bags') / 'short_mcap', SHORT)


@pytest.fixture(scope='session')
def zstd_bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """An MCAP bag of SHORT with zstd-compressed chunks."""
    return write_synthetic_bag(tmp_path_factory.mktemp('bags') / 'short_zstd', SHORT,
                               compression=True)


@pytest.fixture
def make_bag(tmp_path: Path) -> Callable[..., Path]:
    """A writer of synthetic bags in tmp_path (name, run=SHORT, write options)."""

    def make(name: str = 'bag', run: SyntheticRun = SHORT, **kwargs) -> Path:
        return write_synthetic_bag(tmp_path / name, run, **kwargs)

    return make
