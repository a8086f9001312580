"""The paper's one-dimensional example of the topological analysis.

    python examples/paper_1d.py [--seed 1] [--points 30] [--plot persistence_1d.png]

J(b) = exp(-b^2) - (b + 15) / 40 * sin(2 pi b) on [-3, 3] has 6 maxima there,
the global one near b = -0.22. 30 seeded random samples are analysed with
``tao_opt.analyze``; the report lists the maxima the data shows (the
definitions work on the samples alone: no derivative, no smoothing) and the
two persistence curves, whose last surviving interior maximum is the sample
nearest the global maximum. With ``--plot`` (and matplotlib installed) the
persistence curves are saved to that file.

The default seed is 1: with seed 0 the 30 samples miss the global peak (the
nearest sample, b = -0.46, lies below the sample at b = 0.69 on the next
peak), so the data cannot show it; seeds 1 to 4 all sample it.
"""

from __future__ import annotations

import argparse

import numpy as np

from tao_opt import analyze
from tao_opt.report import TopologyReport

BOUNDS = (-3.0, 3.0)
#: Location of the global maximum of J on [-3, 3] (the paper's -0.22).
GLOBAL_MAXIMUM = -0.22


def objective(b: np.ndarray) -> np.ndarray:
    """The paper's 1-D test function J(b)."""
    b = np.asarray(b, dtype=float)
    return np.exp(-(b**2)) - (b + 15.0) / 40.0 * np.sin(2.0 * np.pi * b)


DEFAULT_SEED = 1


def paper_data(seed: int = DEFAULT_SEED, n_points: int = 30) -> tuple[np.ndarray, np.ndarray]:
    """``n_points`` uniform random samples of [-3, 3] (seeded) and their J values."""
    b = np.random.default_rng(seed).uniform(*BOUNDS, n_points)
    return b, objective(b)


def paper_report(seed: int = DEFAULT_SEED, n_points: int = 30) -> TopologyReport:
    """The analysis of :func:`paper_data` in the unit interval of the search box."""
    b, J = paper_data(seed, n_points)
    return analyze(b, J, bounds=[BOUNDS], levels=50)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seed", type=int, default=DEFAULT_SEED)
    parser.add_argument("--points", type=int, default=30)
    parser.add_argument("--plot", default=None, help="save the persistence curves to this image file")
    args = parser.parse_args()
    report = paper_report(args.seed, args.points)
    print(report.summary())
    p = report.persistence
    print()
    print("   eps   ERM interior  ERM one-sided  exact  exact interior")
    for row in zip(p.eps, p.erm_interior, p.erm_one_sided, p.exact, p.exact_interior):
        print(f"{row[0]:7.4f} {row[1]:9d} {row[2]:14d} {row[3]:7d} {row[4]:10d}")
    if args.plot:
        try:
            from tao_opt.plots import plot_persistence
        except ImportError:
            print("matplotlib is not installed: no plot")
        else:
            plot_persistence(report, path=args.plot)
            print(f"persistence curves saved to {args.plot}")


if __name__ == "__main__":
    main()
