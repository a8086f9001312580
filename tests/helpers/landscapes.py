"""Test landscapes shared by several test modules."""

import numpy as np


def noisy_ellipsoid(seed):
    """A rotated ellipsoid in 3-D (condition 100) with additive noise of sd 0.5, and its noise-free loss.

    The landscape of ``benchmarks/bench_ellipsoid_noise.py`` at N = 3 (same seeds, same draws)."""
    r0 = np.random.default_rng(1000 + seed)
    Q, _ = np.linalg.qr(r0.standard_normal((3, 3)))
    H = Q @ np.diag([1.0, 10.0, 100.0]) @ Q.T
    xs = r0.uniform(-4, 4, 3)
    rng = np.random.default_rng(seed)

    def loss(x):
        d = np.asarray(x) - xs
        return float(d @ H @ d)

    return (lambda x: loss(x) + 0.5 * rng.standard_normal()), loss
