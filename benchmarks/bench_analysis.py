"""Benchmark of the topological analysis: the cost of `analyze()` and of its parts.

Run:
    python benchmarks/bench_analysis.py                  # target + full table
    python benchmarks/bench_analysis.py --quick          # M <= 2,000, 1 repeat
    python benchmarks/bench_analysis.py --sizes 200 2000 --dims 2 4 --repeats 3

Data: M uniform random points of the unit box in N dimensions, objective
``f(x) = -|x - 0.5|^2 + 0.1 sum_i sin(4 x_i)`` (smooth, one broad peak with
ripples) plus Gaussian noise of standard deviation 0.01, seeded.

Part 1, the target case M = 10,000, N = 10 (targets: <= 3 s and <= 30 s):
  * core = ``analyze(..., levels=0, compute_depth=False, compute_mds=False)``:
    validation, duplicate merging, k-d tree neighbourhoods, maxima
    classification, diameter and noise level, exact persistence (kNN graph +
    union-find);
  * ERM = ``erm_persistence`` with 50 levels on prepared neighbourhoods
    (fresh hull-test cache: every level's hull tests are included);
  * analyze = the whole ``tao_opt.analyze`` call (adds depth and MDS).
Part 2, a table of the same three times over M x N, and the growth exponent
``log(t(M2) / t(M1)) / log(M2 / M1)`` between the two largest M.
Times are medians over ``--repeats`` runs (wall clock, seconds).
"""

from __future__ import annotations

import argparse
from pathlib import Path
import sys
import math
import statistics
import time

import numpy as np

from tao_opt.analysis import analyze
from tao_opt.topology.duplicates import merge_duplicates
from tao_opt.topology.erm import default_beta, erm_persistence
from tao_opt.topology.maxima import HullCache
from tao_opt.topology.neighbors import Neighborhoods
from tao_opt.topology.persistence import default_graph_k

sys.path.insert(0, str(Path(__file__).resolve().parent))
from report import markdown_report  # noqa: E402


def sample(m: int, n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng([m, n, seed])
    X = rng.random((m, n))
    y = -((X - 0.5) ** 2).sum(axis=1) + 0.1 * np.sin(4 * X).sum(axis=1) + 0.01 * rng.standard_normal(m)
    return X, y


def time_parts(X: np.ndarray, y: np.ndarray, levels: int) -> dict[str, float]:
    """Seconds of the core analysis, of the ERM curve, of a full analyze() call, and of merging the
    duplicates of the data with a tenth of its rows repeated (as the monitor's replicates make them)."""
    bounds = [(0.0, 1.0)] * X.shape[1]
    t0 = time.perf_counter()
    analyze(X, y, bounds=bounds, levels=0, compute_depth=False, compute_mds=False)
    t1 = time.perf_counter()
    value_range = float(np.ptp(y))
    nb = Neighborhoods(X, base_k=default_graph_k(X.shape[1]))  # as analyze builds it (core time)
    t2 = time.perf_counter()
    curve = erm_persistence(y, np.linspace(0, value_range / 2, levels), nb, tie=1e-9 * value_range,
                            beta=default_beta(value_range, X.shape[0]), cache=HullCache())
    t3 = time.perf_counter()
    analyze(X, y, bounds=bounds, levels=levels)
    t4 = time.perf_counter()
    extra = X.shape[0] // 10
    Xd, yd = np.vstack([X, X[:extra]]), np.concatenate([y, y[:extra] + 0.01])
    t5 = time.perf_counter()
    merge_duplicates(Xd, yd)
    t6 = time.perf_counter()
    if not curve.converged.all():
        print(f"  note: ERM not converged at {(~curve.converged).sum()} levels")
    return {"core": t1 - t0, "erm": t3 - t2, "analyze": t4 - t3, "merge": t6 - t5}


def medians(m: int, n: int, repeats: int, levels: int) -> dict[str, float]:
    runs = [time_parts(*sample(m, n, seed), levels) for seed in range(repeats)]
    return {k: statistics.median(r[k] for r in runs) for k in runs[0]}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[200, 2000, 20000])
    parser.add_argument("--dims", type=int, nargs="+", default=[2, 4, 10, 20])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--levels", type=int, default=50)
    parser.add_argument("--quick", action="store_true", help="M <= 2,000, 1 repeat, no target case")
    parser.add_argument("--target-only", action="store_true", help="only the M = 10,000, N = 10 case")
    parser.add_argument("--markdown", metavar="PATH", help="also write the results as a Markdown report (docs/benchmarks/)")
    args = parser.parse_args()
    with markdown_report(args.markdown, 'Cost of the topological analysis', sys.argv):
        sizes = [m for m in args.sizes if m <= 2000] if args.quick else args.sizes
        repeats = 1 if args.quick else args.repeats

        if not args.quick:
            t = medians(10_000, 10, repeats, args.levels)
            print(f"M = 10,000, N = 10, {args.levels} levels, median of {repeats}:")
            print(f"  core (classification + noise + exact persistence): {t['core']:.2f} s (target <= 3 s)")
            print(f"  ERM persistence curve: {t['erm']:.2f} s (target <= 30 s)")
            print(f"  whole analyze() (with depth and MDS): {t['analyze']:.2f} s")
            print(f"  merging duplicates (11,000 rows, 1,000 repeated): {t['merge']:.4f} s")
            print()
        if args.target_only:
            return

        print(f"median of {repeats} runs, seconds, {args.levels} levels")
        print("| N | M | core | ERM curve | analyze() | merge duplicates (M + M/10 rows) |")
        print("|---|---|------|-----------|-----------|------------------|")
        growth = {}
        for n in args.dims:
            row = {}
            for m in sizes:
                row[m] = medians(m, n, repeats, args.levels)
                t = row[m]
                print(f"| {n} | {m:,} | {t['core']:.3f} | {t['erm']:.3f} | {t['analyze']:.3f} | {t['merge']:.4f} |",
                      flush=True)
            if len(sizes) >= 2:
                m1, m2 = sizes[-2], sizes[-1]
                growth[n] = {k: math.log(row[m2][k] / row[m1][k]) / math.log(m2 / m1) for k in row[m2]}
        if growth:
            print()
            print(f"growth exponent between M = {sizes[-2]:,} and {sizes[-1]:,} (time ~ M^k)")
            print("| N | core | ERM curve | analyze() |")
            print("|---|------|-----------|-----------|")
            for n, g in growth.items():
                print(f"| {n} | {g['core']:.2f} | {g['erm']:.2f} | {g['analyze']:.2f} |")


if __name__ == "__main__":
    main()
