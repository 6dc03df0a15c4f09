"""The distinct rows of a 2-D array, found by their bytes: grasps shared by several pairs,
patches shared by several grasps, each computed once."""

from __future__ import annotations

import numpy as np


def distinct_rows(rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(first (D,), again (N,)) for the N rows of a 2-D array: a row of each distinct one,
    and which of those each row is (`rows[first][again]` is `rows`). Rows are alike when
    their bytes are (a -0.0 and a 0.0 stay apart, harmlessly): ten times faster than
    `np.unique(axis=0)`, which compares them field by field."""
    rows = np.ascontiguousarray(rows)
    keys = rows.view(np.dtype((np.void, rows.dtype.itemsize * rows.shape[1]))).ravel()
    _, first, again = np.unique(keys, return_index=True, return_inverse=True)
    return first, again.reshape(-1)
