"""The run CSV's formatter writes exactly what np.savetxt(fmt='%.9g') writes."""

from __future__ import annotations

import io

import numpy as np
import pytest

from biped_balance.report.csvtext import format_rows, write_csv

SPECIAL = [0.0, -0.0, 0.5, 1.25, 123456789.5, 1e-5, 1e-4, 9.99999999e-5, 0.00009999999995,
           999999999.6, 999999999.4, 1e9, 1e8, 99999999.95, np.nan, np.inf, -np.inf, 1e20,
           5e-324, 1e-14, 1e15, 123456789.0, 1.5, 2.5, 0.125, 1e-300, -1.7976931348623157e308,
           0.1, 0.2, 0.3, 1 / 3, 2 / 3, 100.0, 1e5, -1.0, 2.0, 4.0, 1032.123456789,
           -0.000123456789, 12345678.9, 123456789.4999999]


def _savetxt(a: np.ndarray) -> bytes:
    out = io.StringIO()
    np.savetxt(out, a, fmt='%.9g', delimiter=',')
    return out.getvalue().encode()


@pytest.mark.parametrize('seed', [0, 1, 2])
def test_same_bytes_as_savetxt_over_every_magnitude(seed):
    rng = np.random.default_rng(seed)
    n = 3000
    a = np.column_stack([
        rng.normal(size=n) * 10.0 ** rng.integers(-18, 18, size=n),
        rng.uniform(-1, 1, size=n) * 0.01,
        np.arange(n) * 1e-3 + 1032.123456789,
        np.round(rng.normal(size=n), 3),
        rng.integers(-1, 5, size=n).astype(float),
        np.resize(np.array(SPECIAL), n),
        # values on rounding ties of the ninth digit, and next to them
        (rng.integers(10**8, 10**9, size=n) + 0.5) * 10.0 ** rng.integers(-12, 4, size=n),
    ])
    assert format_rows(a) == _savetxt(a)


def test_one_column_one_row_and_empty():
    assert format_rows(np.array([[1.5]])) == b'1.5\n'
    assert format_rows(np.array([[-2.0], [0.25]])) == b'-2\n0.25\n'
    assert format_rows(np.empty((0, 3))) == b''
    assert format_rows(np.array([[1.0, 2.0]]), ';') == b'1;2\n'
    with pytest.raises(ValueError, match='2-D'):
        format_rows(np.zeros(3))


def test_write_csv_is_savetxt_with_a_header(tmp_path):
    rng = np.random.default_rng(3)
    a = rng.normal(size=(45_000, 4)) * 0.05           # several blocks
    path = write_csv(tmp_path / 'a.csv', a, 't,x,y,z')
    ref = tmp_path / 'ref.csv'
    np.savetxt(ref, a, fmt='%.9g', delimiter=',', header='t,x,y,z', comments='')
    assert path.read_bytes() == ref.read_bytes()
    np.testing.assert_array_equal(np.loadtxt(path, delimiter=',', skiprows=1),
                                  np.array([[float(f'{x:.9g}') for x in r] for r in a]))
