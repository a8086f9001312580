"""Choose the default k of the persistence graph by experiment.

Landscapes with a known number of peaks: sums of 1, 3 or 5 separated Gaussian
bumps (heights in [0.6, 1], width sigma(N) = 0.1 * sqrt(N / 2), centres in
[0.1, 0.9]^N at least 3 sigma apart, so the sum has exactly that many
maxima) in N = 2, 4, 8, sampled at M uniform random points of the unit box,
plus uniform noise in [-a, a]. For each k rule the script counts the graph
maxima with prominence > 2a (``exact_count(prominence, a)``) and compares the
count with the true number of peaks.

Usage:
    python benchmarks/choose_graph_k.py [--seeds 5] [--noise 0.02] [--sizes 300 1000 3000]

Prints a markdown table: for each N and rule, the share of landscapes whose
count is exactly right, the mean |count - true|, the mean signed error
(positive: spurious peaks, negative: merged peaks) and the mean time of
``knn_graph_edges`` + ``superlevel_persistence`` at the largest M.
"""

from __future__ import annotations

import argparse
import time
from collections import defaultdict

import numpy as np

from tao_opt.topology.persistence import exact_count, knn_graph_edges, superlevel_persistence

RULES = {
    "N+1": lambda n: n + 1,
    "2N": lambda n: 2 * n,
    "2N+2": lambda n: 2 * n + 2,
    "3N": lambda n: 3 * n,
    "4N": lambda n: 4 * n,
    "4N+8": lambda n: 4 * n + 8,
    "max(2N+2,16)": lambda n: max(2 * n + 2, 16),
    "max(2N+2,24)": lambda n: max(2 * n + 2, 24),
    "6N": lambda n: 6 * n,
    "8N": lambda n: 8 * n,
}


def landscape(rng: np.random.Generator, n_dims: int, n_peaks: int):
    """Centres, heights and width of a sum of separated Gaussian bumps."""
    sigma = 0.1 * np.sqrt(n_dims / 2)
    centres: list[np.ndarray] = []
    tries = 0
    while len(centres) < n_peaks:
        tries += 1
        if tries % 200 == 0:  # a bad start blocks the box: start again
            centres = []
        c = rng.uniform(0.1, 0.9, n_dims)
        if all(np.linalg.norm(c - o) >= 3 * sigma for o in centres):
            centres.append(c)
    return np.array(centres), rng.uniform(0.6, 1.0, n_peaks), sigma


def evaluate(X: np.ndarray, centres: np.ndarray, heights: np.ndarray, sigma: float) -> np.ndarray:
    d2 = ((X[:, None, :] - centres[None]) ** 2).sum(-1)
    return (heights * np.exp(-d2 / (2 * sigma**2))).sum(1)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=5)
    parser.add_argument("--noise", type=float, default=0.02)
    parser.add_argument("--sizes", type=int, nargs="+", default=[300, 1000, 3000])
    parser.add_argument("--dims", type=int, nargs="+", default=[2, 4, 8])
    args = parser.parse_args()

    exact = defaultdict(list)
    abs_err = defaultdict(list)
    signed = defaultdict(list)
    seconds = defaultdict(list)
    for n_dims in args.dims:
        for n_peaks in (1, 3, 5):
            for m in args.sizes:
                for seed in range(args.seeds):
                    rng = np.random.default_rng([n_dims, n_peaks, m, seed])
                    centres, heights, sigma = landscape(rng, n_dims, n_peaks)
                    X = rng.random((m, n_dims))
                    y = evaluate(X, centres, heights, sigma) + rng.uniform(-args.noise, args.noise, m)
                    for name, rule in RULES.items():
                        t0 = time.perf_counter()
                        diagram = superlevel_persistence(y, knn_graph_edges(X, rule(n_dims)))
                        elapsed = time.perf_counter() - t0
                        count = exact_count(diagram.prominence, args.noise)
                        key = (n_dims, name)
                        exact[key].append(count == n_peaks)
                        abs_err[key].append(abs(count - n_peaks))
                        signed[key].append(count - n_peaks)
                        if m == max(args.sizes):
                            seconds[key].append(elapsed)

    print(f"noise a = {args.noise}, threshold prominence > 2a, sizes {args.sizes}, "
          f"peaks 1/3/5, {args.seeds} seeds: {3 * len(args.sizes) * args.seeds} landscapes per N")
    print()
    print(f"| N | rule | k | exactly right | mean abs error | mean signed error | ms at M={max(args.sizes)} |")
    print("|---|------|---|---------------|----------------|-------------------|------|")
    for n_dims in args.dims:
        for name, rule in RULES.items():
            key = (n_dims, name)
            print(f"| {n_dims} | {name} | {rule(n_dims)} | {np.mean(exact[key]):.2f} | "
                  f"{np.mean(abs_err[key]):.2f} | {np.mean(signed[key]):+.2f} | "
                  f"{1000 * np.mean(seconds[key]):.0f} |")


if __name__ == "__main__":
    main()
