"""Points at the same place made one: the inverse of ``np.unique(keys, axis=0)`` over integer rows,
computed through one-dimensional sorts.

``np.unique(..., axis=0)`` sorts the rows as opaque records, several times slower than sorting
integers (0.65 s against 0.06 s for 300k rows here); the stages that weld a mesh by position call it
on every run.  The result is the same array: rows are ranked lexicographically, as ``np.unique``
ranks them, so anything built on the labels is unchanged to the byte.
"""

from __future__ import annotations

import numpy as np

# Keys are packed two columns at a time into one int64; a column spanning more than this falls back.
_MAX_SPAN = 1 << 31


def unique_rows_inverse(keys: np.ndarray) -> np.ndarray:
    """For each row of the (n, k) integer array ``keys``, the index of its row among the sorted
    distinct rows: exactly ``np.unique(keys, axis=0, return_inverse=True)[1].ravel()``."""
    keys = np.asarray(keys)
    if keys.ndim != 2 or len(keys) == 0 or keys.dtype.kind not in "iu":
        return np.unique(keys, axis=0, return_inverse=True)[1].ravel()
    keys = keys.astype(np.int64, copy=False)
    lo = keys.min(axis=0)
    span = keys.max(axis=0) - lo + 1
    if (span > _MAX_SPAN).any():
        return np.unique(keys, axis=0, return_inverse=True)[1].ravel()
    if float(np.prod(span.astype(np.float64))) < 2.0**62:
        # Every column packed into one int64 (mixed radix, first column most significant): one sort.
        packed = keys[:, 0] - lo[0]
        for c in range(1, keys.shape[1]):
            packed = packed * span[c] + (keys[:, c] - lo[c])
        return np.unique(packed, return_inverse=True)[1].ravel()
    # Rank of the rows by their first column, then fold in one column at a time: the rank so far
    # (below n) times the next column's span stays inside int64, and keeps the lexicographic order.
    rank = keys[:, 0] - lo[0]
    for c in range(1, keys.shape[1]):
        _, rank = np.unique(rank, return_inverse=True)
        rank = rank.ravel() * span[c] + (keys[:, c] - lo[c])
    _, rank = np.unique(rank, return_inverse=True)
    return rank.ravel()


def weld_rounded(points: np.ndarray, decimals: int) -> np.ndarray:
    """The inverse of ``np.unique(np.round(points, decimals), axis=0)``: points equal once rounded
    are one.  ``np.round`` is ``rint(x * 10**decimals) / 10**decimals``, and the division keeps
    distinct integers distinct and in order, so the integers themselves give the same labels."""
    points = np.asarray(points, dtype=np.float64)
    scaled = np.rint(points * 10.0**decimals)
    if len(points) == 0 or not np.isfinite(scaled).all() or np.abs(scaled).max() >= 2.0**52:
        return np.unique(np.round(points, decimals), axis=0, return_inverse=True)[1].ravel()
    return unique_rows_inverse(scaled.astype(np.int64))
