"""The paper's one-dimensional example of the topological analysis.

    python examples/paper_1d.py [--seed 1] [--points 30] [--profile default|paper] [--plot persistence_1d.png]
    python examples/paper_1d.py --profile paper --scatter 20

J(b) = exp(-b^2) - (b + 15) / 40 * sin(2 pi b) on [-3, 3] has 6 maxima there,
the global one near b = -0.22. 30 seeded random samples are analysed with
``tao_opt.analyze``; the report lists the maxima the data shows (no
derivative, no smoothing) and the persistence curves. ``--profile paper``
uses the paper's ERM rule run to its fixed point (:mod:`tao_opt.profile`);
with seed 1 it leaves one maximum (the sample nearest the global maximum)
from eps = 0.449 and none from eps = 0.609, the paper's figure (0.45 and
about 0.55). ``--scatter K`` repeats the analysis for seeds 1..K and prints
the median and range of both eps over the seeds (the 30 samples differ per
seed, and so do the figures). With ``--plot`` (and matplotlib) the curves
are saved to that file. With seed 0 the 30 samples miss the global peak (the
nearest sample, b = -0.46, lies below the sample at b = 0.69).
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


def paper_report(seed: int = DEFAULT_SEED, n_points: int = 30, profile: str = "default") -> TopologyReport:
    """The analysis of :func:`paper_data` in the unit interval of the search box."""
    b, J = paper_data(seed, n_points)
    return analyze(b, J, bounds=[BOUNDS], levels=50, profile=profile)


def erm_figures(report: TopologyReport) -> tuple[float | None, float | None]:
    """The paper's two figures from the ERM curve: the smallest eps leaving exactly one
    maximum (interior or one-sided), and the smallest later eps leaving none (None: never)."""
    p = report.persistence
    total = p.erm_interior + p.erm_one_sided
    one = np.flatnonzero(total == 1)
    if one.size == 0:
        none = np.flatnonzero(total == 0)
        return None, (float(p.eps[none[0]]) if none.size else None)
    none = np.flatnonzero((total == 0) & (np.arange(total.size) > one[0]))
    return float(p.eps[one[0]]), (float(p.eps[none[0]]) if none.size else None)


def _stats(values: list[float | None]) -> str:
    got = np.array([v for v in values if v is not None])
    if got.size == 0:
        return f"never (0 of {len(values)} seeds)"
    return (f"median {np.median(got):.3f}, range {got.min():.3f} to {got.max():.3f} "
            f"({got.size} of {len(values)} seeds; the others: never)")


def scatter(n_seeds: int, n_points: int, profile: str) -> None:
    """Print both figures for seeds 1..n_seeds, then their median and range."""
    ones, nones = [], []
    print(" seed  best sample b  one maximum from eps  none from eps")
    for seed in range(1, n_seeds + 1):
        report = paper_report(seed, n_points, profile)
        one, none = erm_figures(report)
        ones.append(one)
        nones.append(none)
        fmt = lambda v: "never" if v is None else f"{v:.3f}"  # noqa: E731
        print(f"{seed:5d} {report.X[report.best_index, 0]:14.3f} {fmt(one):>20s} {fmt(none):>14s}")
    print(f"one maximum left from eps: {_stats(ones)}")
    print(f"no maximum left from eps:  {_stats(nones)}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seed", type=int, default=DEFAULT_SEED)
    parser.add_argument("--points", type=int, default=30)
    parser.add_argument("--profile", choices=("default", "paper"), default="default",
                        help="analysis profile (tao_opt.profile); 'paper': the paper's ERM rule at its fixed point")
    parser.add_argument("--scatter", type=int, default=0, metavar="K",
                        help="analyse seeds 1..K and print the median and range of the two eps figures")
    parser.add_argument("--plot", default=None, help="save the persistence curves to this image file")
    args = parser.parse_args()
    if args.scatter:
        scatter(args.scatter, args.points, args.profile)
        return
    report = paper_report(args.seed, args.points, args.profile)
    print(report.summary())
    one, none = erm_figures(report)
    fmt = lambda v: "never" if v is None else f"{v:.3f}"  # noqa: E731
    print(f"ERM ({report.persistence.erm_step} rule): one maximum left from eps = {fmt(one)}, none from eps = {fmt(none)}")
    p = report.persistence
    print()
    print("   eps   ERM interior  ERM one-sided  graph bound  interior at eps=0")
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
