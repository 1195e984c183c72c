"""CSV text of a float array, `%.9g` per value, written without a Python call per value.

`np.savetxt(fmt='%.9g')` formats every value with Python's `%` (about a microsecond a
value: a minute per hour of a 1 kHz bag's run CSV). `format_rows` gives the same bytes
from array arithmetic: each value's nine significant digits are an integer (the value
scaled by an exact power of ten, rounded), the digits are laid out in a fixed-width byte
matrix (fixed or exponent notation, trailing zeros dropped, as `%.9g` does) and the
matrix is compacted into the text in one boolean selection. A value whose scaled form
lies within 1e-6 of a rounding tie (where the scaled float might round the other way than
the exact decimal value), and every value outside [1e-14, 1e15) in magnitude, nan and
inf, is formatted by Python's `%.9g` itself. The output is that of `np.savetxt(path, a,
fmt='%.9g', delimiter=',')` byte for byte (the tests compare them).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

#: Rows formatted at once (the byte matrix: rows x columns x 18 bytes; small enough for the
#: allocator to reuse its buffers block after block, without new pages each time).
BLOCK_ROWS = 4096
#: Bytes of one value's text (the longest `%.9g` text: '-1.23456789e+100').
_WIDTH = 16
#: Scaled values this close to a rounding tie go to Python's formatting.
_TIE_MARGIN = 1e-6
#: Magnitudes formatted by the array path (their power-of-ten scales are exact floats).
_LOW, _HIGH = 1e-14, 1e15
_ZERO, _DOT, _MINUS, _PLUS, _E = (ord(c) for c in '0.-+e')


def _digit_table(width: int, dtype: str) -> np.ndarray:
    """The ASCII digits of 0 .. 10**width - 1, zero-padded, packed into one integer each.

    A gather of these integers, viewed as bytes, gives `width` digit characters per value
    (then padding).
    """
    values = np.arange(10 ** width, dtype=np.int64)
    size = np.dtype(dtype).itemsize
    chars = np.zeros((values.size, size), np.uint8)
    chars[:, :width] = values[:, None] // 10 ** np.arange(width - 1, -1, -1) % 10 + _ZERO
    return chars.view(dtype).ravel()


#: The nine digits of m: the five of m // 10**4, then the four of m % 10**4.
_HIGH_DIGITS = _digit_table(5, '<u8')
_LOW_DIGITS = _digit_table(4, '<u4')


def _layouts() -> tuple[np.ndarray, np.ndarray]:
    """(digit columns (14, 9), '.' column (14,)) of the 14 layouts of a value's text.

    Layout e (0..8): fixed notation, a '.' after digit e; 8 + k (k = 1..4): fixed, '0.'
    and k - 1 zeros before the digits (exponent -k); 13: exponent notation, a '.' after
    the first digit.
    """
    k = np.arange(9)
    cols = [k + (k > e) for e in range(9)] + [1 + j + k for j in range(1, 5)] + [k + (k > 0)]
    dots = [*range(1, 10), 1, 1, 1, 1, 1]
    return np.array(cols, np.int64), np.array(dots, np.int64)


_COLUMNS, _DOTS = _layouts()


def _scaled(a: np.ndarray, e: np.ndarray) -> np.ndarray:
    """The value a * 10**(8 - e) with one rounding (10**k is an exact float for |k| <= 22)."""
    p = 8 - e
    up = np.power(10.0, np.abs(p))
    return np.where(p >= 0, a * up, a / up)


def format_values(v: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(body (n, 16) uint8, length (n,), negative (n,) bool): `%.9g` of each value.

    The text of value i is '-' if negative[i], then body[i, :length[i]].
    """
    v = np.asarray(v, dtype=np.float64).ravel()
    with np.errstate(over='ignore', invalid='ignore', divide='ignore'):
        return _format_values(v)


def _format_values(v: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    n = v.size
    a = np.abs(v)
    zero = a == 0.0
    fast = zero | ((a >= _LOW) & (a < _HIGH))          # nan / inf compare False
    e = np.where(fast & ~zero, np.floor(np.log10(np.where(fast & ~zero, a, 1.0))), 0.0)
    e = e.astype(np.int64)
    scaled = _scaled(a, e)
    # log10 may be a unit off near a power of ten: bring the scaled value into [1e8, 1e9)
    high = scaled >= 999_999_999.5
    low = (scaled < 1e8) & ~zero
    e = e + high - low
    if np.any(high | low):
        scaled = _scaled(a, e)
    scaled = np.where(zero, 1e8, scaled)
    frac = scaled - np.floor(scaled)
    fast &= (np.abs(frac - 0.5) >= _TIE_MARGIN) & (scaled >= 1e8) & (scaled < 999_999_999.5)
    m = np.where(fast & ~zero, np.rint(scaled), 0.0).astype(np.uint32)
    digits = np.empty((n, 9), np.uint8)
    digits[:, :5] = _HIGH_DIGITS[m // 10_000].view(np.uint8).reshape(n, 8)[:, :5]
    digits[:, 5:] = _LOW_DIGITS[m % 10_000].view(np.uint8).reshape(n, 4)
    nz = 9 - np.argmax(digits[:, ::-1] != _ZERO, axis=1)     # significant digits kept
    nz = np.where(zero, 1, nz)
    fixed = (e >= -4) & (e < 9)
    layout = np.where(fixed, np.where(e >= 0, e, 8 - e), 13)
    body = np.full((n, _WIDTH), _ZERO, np.uint8)
    flat = body.reshape(-1)
    base = np.arange(0, n * _WIDTH, _WIDTH)
    flat[base[:, None] + _COLUMNS[layout]] = digits
    flat[base + _DOTS[layout]] = _DOT
    length = np.where(fixed & (e >= 0), np.where(nz <= e + 1, e + 1, nz + 1),
                      np.where(fixed, 1 - e + nz, 0))
    expo = ~fixed
    if np.any(expo):
        at = np.flatnonzero(expo)
        mant = np.where(nz[at] > 1, nz[at] + 1, 1)
        ee = e[at]
        suffix = np.column_stack([np.full(at.size, _E), np.where(ee < 0, _MINUS, _PLUS),
                                  np.abs(ee) // 10 + _ZERO, np.abs(ee) % 10 + _ZERO])
        body[at[:, None], mant[:, None] + np.arange(4)] = suffix.astype(np.uint8)
        length[at] = mant + 4
    negative = np.signbit(v) & fast
    for i in np.flatnonzero(~fast).tolist():                   # Python's own formatting
        text = f'{v[i]:.9g}'.encode()
        body[i, :len(text)] = np.frombuffer(text, np.uint8)
        length[i] = len(text)
    return body, length, negative


def format_rows(block: np.ndarray, delimiter: str = ',') -> bytes:
    """The text `np.savetxt(fmt='%.9g', delimiter=delimiter)` writes for a 2-D block."""
    block = np.asarray(block, dtype=np.float64)
    if block.ndim != 2:
        msg = f'format_rows takes a 2-D array, got {block.ndim} dimensions'
        raise ValueError(msg)
    rows, cols = block.shape
    if not block.size:
        return b'\n' * rows if cols == 0 else b''
    sep = delimiter.encode()
    if len(sep) != 1:
        msg = f'the delimiter must be one byte, got {delimiter!r}'
        raise ValueError(msg)
    body, length, negative = format_values(block)
    text = np.empty((block.size, _WIDTH + 2), np.uint8)
    text[:, 0] = _MINUS
    text[:, 1:_WIDTH + 1] = body
    text[:, -1] = sep[0]
    text.reshape(rows, cols, -1)[:, -1, -1] = ord('\n')
    keep = np.empty(text.shape, bool)
    keep[:, 0] = negative
    keep[:, 1:_WIDTH + 1] = np.arange(_WIDTH) < length[:, None]
    keep[:, -1] = True
    return text[keep].tobytes()


def write_csv(path: str | Path, data: np.ndarray, header: str) -> Path:
    """Write `header` and the rows of `data` (`%.9g`, comma separated), block by block."""
    path = Path(path)
    with path.open('wb') as f:
        f.write(header.encode() + b'\n')
        for lo in range(0, data.shape[0], BLOCK_ROWS):
            f.write(format_rows(data[lo:lo + BLOCK_ROWS]))
    return path
