"""The few statistical quantiles and rank tests the analysis uses, on :mod:`scipy.special` alone.

Importing :mod:`scipy.stats` costs about a second per process (most of ``import tao_opt.archive``), which
every run, every command-line call and every worker of a cluster paid for four functions. These are the
same statistics:

- :func:`chi2_quantile`, :func:`f_quantile`: the quantiles of the chi-square and F distributions (the
  basin test's residual, the slope's Wald statistic, design records 0012 and 0014);
- :func:`kendall_greater`: the one-sided p-value of Kendall's tau (does the close pairs' corrected
  discrepancy grow with their distance? design record 0004), exact for at most
  :data:`KENDALL_EXACT_MAX` points without ties, else the normal approximation with the tie-corrected
  variance;
- :func:`theil_sen_slope`: the median of the pairwise slopes.

``tests/test_significance.py`` checks each against :mod:`scipy.stats` on random inputs.
"""

from __future__ import annotations

import math

import numpy as np
from scipy import special

__all__ = ["chi2_quantile", "f_quantile", "kendall_greater", "theil_sen_slope", "KENDALL_EXACT_MAX"]

#: Samples up to this size without ties get Kendall's exact null distribution (as scipy's ``method="auto"``).
KENDALL_EXACT_MAX = 33


def chi2_quantile(q: float, dof: float) -> float:
    """The ``q`` quantile (0 < q < 1) of the chi-square distribution with ``dof`` > 0 degrees of freedom."""
    return float(2.0 * special.gammaincinv(dof / 2.0, q))


def f_quantile(q: float, dfn: float, dfd: float) -> float:
    """The ``q`` quantile (0 < q < 1) of the F distribution with ``dfn`` and ``dfd`` degrees of freedom."""
    return float(special.fdtri(dfn, dfd, q))


def _tie_sums(v: np.ndarray) -> tuple[int, int, int]:
    """Over the groups of t equal values: sum t(t-1)/2, sum t(t-1)(t-2), sum t(t-1)(2t+5) (exact integers)."""
    _, counts = np.unique(v, return_counts=True)
    t = [int(c) for c in counts if c > 1]
    return (
        sum(c * (c - 1) // 2 for c in t),
        sum(c * (c - 1) * (c - 2) for c in t),
        sum(c * (c - 1) * (2 * c + 5) for c in t),
    )


def _inversion_counts(n: int, upto: int) -> list[int]:
    """The number of permutations of n items with k inversions, for k = 0..upto (Mahonian numbers: the
    coefficients of prod_{j=1..n} (1 + q + ... + q^(j-1)), truncated), as exact integers."""
    counts = [1] + [0] * upto
    for j in range(2, n + 1):
        # multiply by (1 + q + ... + q^(j-1)): a running sum over a window of j coefficients
        out, window = [0] * (upto + 1), 0
        for k in range(upto + 1):
            window += counts[k]
            if k >= j:
                window -= counts[k - j]
            out[k] = window
        counts = out
    return counts


def kendall_greater(x: np.ndarray, y: np.ndarray) -> float:
    """The p-value of Kendall's tau against the alternative that ``y`` grows with ``x`` (NaN when either
    is constant or the samples are shorter than 2).

    S = concordant - discordant pairs. Without ties and with at most :data:`KENDALL_EXACT_MAX` points (or
    at most one pair on the minority side), ``P(S >= s)`` under independence from the exact distribution
    of a random permutation's inversions; otherwise the normal approximation, with the variance corrected
    for ties in either sample. Memory and time grow as the number of pairs, ``n (n - 1) / 2``."""
    x = np.asarray(x, dtype=float).ravel()
    y = np.asarray(y, dtype=float).ravel()
    n = int(x.size)
    if n != y.size:
        raise ValueError(f"x and y must have the same length, got {x.size} and {y.size}")
    if n < 2:
        return math.nan
    i, j = np.triu_indices(n, k=1)  # every pair i < j
    product = np.sign(x[j] - x[i]) * np.sign(y[j] - y[i])
    tot = n * (n - 1) // 2
    xtie, x0, x1 = _tie_sums(x)
    ytie, y0, y1 = _tie_sums(y)
    if xtie == tot or ytie == tot:
        return math.nan
    s = int(np.sum(product))  # concordant - discordant
    discordant = int(np.count_nonzero(product < 0))
    if xtie == 0 and ytie == 0 and (n <= KENDALL_EXACT_MAX or min(discordant, tot - discordant) <= 1):
        # P(concordant >= tot - discordant) = P(inversions <= discordant); the smaller tail is summed, by the
        # distribution's symmetry k <-> tot - k
        if 2 * discordant <= tot:
            return float(min(1.0, sum(_inversion_counts(n, discordant)) / math.factorial(n)))
        return float(max(0.0, 1.0 - sum(_inversion_counts(n, tot - discordant - 1)) / math.factorial(n)))
    m = n * (n - 1.0)
    var = (m * (2 * n + 5) - x1 - y1) / 18 + (2 * xtie * ytie) / m + x0 * y0 / (9 * m * (n - 2))
    return float(special.ndtr(-s / math.sqrt(var)))


def theil_sen_slope(y: np.ndarray, x: np.ndarray) -> float:
    """The Theil-Sen slope of ``y`` against ``x``: the median of ``(y_j - y_i) / (x_j - x_i)`` over the pairs
    with ``x_j > x_i`` (NaN when every x is equal)."""
    x = np.asarray(x, dtype=float).ravel()
    y = np.asarray(y, dtype=float).ravel()
    dx = x[:, None] - x
    dy = y[:, None] - y
    up = dx > 0
    if not np.any(up):
        return math.nan
    return float(np.median(dy[up] / dx[up]))
