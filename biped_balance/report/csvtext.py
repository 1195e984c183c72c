"""CSV text of a float array, `%.9g` per value, one Python format call per block of rows.

`np.savetxt(fmt='%.9g')` formats row by row: for each row a tuple of numpy scalars, one `%`
call, one write. `format_rows` turns a whole block of rows into Python floats at once
(`tolist`) and formats the block with one `%` call on a format string repeated for its
rows: the same text byte for byte (the same `%.9g` of the same floats; the tests compare
it with `np.savetxt`), about twice as fast, measured beside `np.savetxt` in the same window
on a loaded machine. (Formatting the digits by numpy array arithmetic instead was tried:
it came out no faster than this, Python's own float formatting being most of the cost.)
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

#: Rows formatted by one call (bounds the text held at once: ~100 bytes a row).
BLOCK_ROWS = 20_000


def format_rows(block: np.ndarray, delimiter: str = ',') -> bytes:
    """The text `np.savetxt(fmt='%.9g', delimiter=delimiter)` writes for a 2-D block.

    Raises:
        ValueError: `block` is not 2-D.
    """
    block = np.asarray(block, dtype=np.float64)
    if block.ndim != 2:
        msg = f'format_rows takes a 2-D array, got {block.ndim} dimensions'
        raise ValueError(msg)
    rows, cols = block.shape
    if not rows:
        return b''
    row = delimiter.join(['%.9g'] * cols) + '\n'
    return ((row * rows) % tuple(block.ravel().tolist())).encode()


def write_csv(path: str | Path, data: np.ndarray, header: str) -> Path:
    """Write `header` and the rows of `data` (`%.9g`, comma separated), block by block.

    The file is what `np.savetxt(path, data, fmt='%.9g', delimiter=',', header=header,
    comments='')` writes.
    """
    path = Path(path)
    with path.open('wb') as f:
        f.write(header.encode() + b'\n')
        for lo in range(0, data.shape[0], BLOCK_ROWS):
            f.write(format_rows(data[lo:lo + BLOCK_ROWS]))
    return path
