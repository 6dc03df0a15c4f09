"""Which ranks of a ranking are tried, and the success rates they estimate.

Every method is asked for the same number of ranked pairs, `n_requested` (512 as in the
paper), and the buckets (top 1%, 30%, 50%) are cut from that number, not from what a
method returned: a rank a method did not fill counts as a failed trial, so a method that
proposes fewer pairs is not judged on an easier, shorter list.

Rank sampling (when `max_trials` < the top-50% count): the ranking is cut into three
strata, S1 = top 1%, S2 = the rest of the top 30%, S3 = the rest of the top 50%. S1 is
always tried in full; the remaining budget is split between S2 and S3 in proportion to
their sizes, and within each stratum the tried ranks are evenly spaced (deterministic,
always including the stratum's first rank). The top-30% (top-50%) success rate is the
stratum-size-weighted mean of the strata's observed rates, i.e. an unbiased estimate of
the rate over all its ranks.
"""

from __future__ import annotations

import math

import numpy as np

TOP_SUCCESS = (0.01, 0.30, 0.50)
TOP_DIVERSITY = (0.30, 0.50)
DEFAULT_MAX_TRIALS = 128


def bucket_size(n_pairs: int, fraction: float) -> int:
    """Number of ranks in the top `fraction` of `n_pairs` (at least 1 when n_pairs > 0)."""
    if n_pairs <= 0:
        return 0
    return min(n_pairs, max(1, int(round(fraction * n_pairs))))


def _even(lo: int, hi: int, m: int) -> np.ndarray:
    """`m` evenly spaced integers in [lo, hi), starting at lo (all of them if m >= hi - lo)."""
    size = hi - lo
    if size <= 0 or m <= 0:
        return np.zeros(0, dtype=np.int64)
    if m >= size:
        return np.arange(lo, hi, dtype=np.int64)
    return lo + np.floor(np.arange(m) * size / m).astype(np.int64)


def strata(n_pairs: int) -> tuple[tuple[int, int], tuple[int, int], tuple[int, int]]:
    """Rank ranges [lo, hi) of S1 (top 1%), S2 (to 30%), S3 (to 50%)."""
    k1, k30, k50 = (bucket_size(n_pairs, f) for f in TOP_SUCCESS)
    return (0, k1), (k1, max(k1, k30)), (max(k1, k30), max(k1, k30, k50))


def sample_ranks(n_pairs: int, max_trials: int | None = DEFAULT_MAX_TRIALS) -> np.ndarray:
    """The ranks to try (sorted), per the module's stratified rule; all top-50% ranks if
    `max_trials` is None or 0 or at least the top-50% count."""
    (a0, a1), (b0, b1), (c0, c1) = strata(n_pairs)
    if not max_trials or max_trials >= c1:
        return np.arange(c1, dtype=np.int64)
    rest = max(0, int(max_trials) - (a1 - a0))
    size_b, size_c = b1 - b0, c1 - c0
    m_b = int(round(rest * size_b / max(1, size_b + size_c)))
    if rest >= 2 and size_b and size_c:  # every stratum gets at least one trial
        m_b = min(max(m_b, 1), rest - 1)
    m_c = rest - m_b
    return np.concatenate([np.arange(a0, a1), _even(b0, b1, m_b), _even(c0, c1, m_c)]).astype(np.int64)


def success_rates(n_pairs: int, ranks: np.ndarray, success: np.ndarray) -> tuple[float, float, float]:
    """Estimated success [%] of the top 1%, 30%, 50% of `n_pairs` ranks from trials at `ranks`.

    Each stratum's rate is the mean over its tried ranks; a top-k rate is the mean of the
    strata it contains, weighted by their sizes. NaN where nothing was tried.
    """
    ranks = np.asarray(ranks)
    success = np.asarray(success, dtype=bool)
    rates, sizes = [], []
    for lo, hi in strata(n_pairs):
        tried = (ranks >= lo) & (ranks < hi)
        rates.append(float(success[tried].mean()) if tried.any() else math.nan)
        sizes.append(hi - lo)
    out = []
    for n_strata in (1, 2, 3):
        r = np.array(rates[:n_strata])
        w = np.array(sizes[:n_strata], dtype=np.float64)
        keep = (w > 0) & np.isfinite(r)  # untried strata drop out of the estimate
        out.append(100.0 * float(np.sum(r[keep] * w[keep]) / np.sum(w[keep])) if keep.any() else math.nan)
    return out[0], out[1], out[2]
