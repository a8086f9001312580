"""Per-generation cost of the continuous topology analysis on a growing archive.

A seeded GA run (``TAOptimizer``, population 50, ``monitor=None``) on a noisy
10-D test function fills an archive with ``--points`` evaluations (default
5,000). The benchmark then replays the archive's growth one generation of 50
points at a time and times ``TopologyMonitor.diagnose`` exactly as the
optimizer calls it after each completed generation (cleaned archive, the run's
space), over the last ``--generations`` generations (default 10) before the
archive reaches ``--points``, the monitor having seen the generation before
them (so what it carries from one generation to the next is warm).

Configurations (same data, same run, medians over those generations):

* ``monitor``: one :class:`~tao_opt.monitor.TopologyMonitor` kept across
  generations (the optimizer's default; it passes its hull cache to
  ``analyze`` when ``analyze`` accepts ``hull_cache=``);
* ``fresh``: a new monitor for every generation (nothing carried over): the baseline;
* ``depth=always``: the depth of the best point on every row (the default
  computes it only for rows that recommend something other than ``continue-ga``);
* ``maxima only, cache`` / ``maxima only, fresh``: the maxima classification
  alone (``classify_maxima``, the hull-test linear programs) with one
  :class:`~tao_opt.topology.maxima.HullCache` carried across generations
  against none: what the hull cache saves inside ``analyze``.

    python benchmarks/bench_monitor.py [--points 5000] [--dim 10] [--generations 10] [--quick]

Target: median per-generation analysis below 1 s at ~5,000 points in 10-D (docs/benchmarks/).
"""

from __future__ import annotations

import argparse
from pathlib import Path
import sys
import statistics
import time

import numpy as np

from tao_opt import TAOptimizer
from tao_opt.monitor import TopologyMonitor
from tao_opt.space import SearchSpace
from tao_opt.stopping.rules import MaxEvaluations
from tao_opt.topology.duplicates import merge_duplicates
from tao_opt.topology.maxima import HullCache, classify_maxima

sys.path.insert(0, str(Path(__file__).resolve().parent))
from report import markdown_report  # noqa: E402

POPULATION = 50
NOISE_SD = 0.01


def sphere(x: np.ndarray) -> float:
    return -float(np.sum((x - 0.3) ** 2))


def rastrigin(x: np.ndarray) -> float:
    z = x - 0.3
    return -float(np.sum(z**2 - 0.1 * np.cos(2 * np.pi * 3 * z)))


FUNCTIONS = {"sphere": sphere, "rastrigin": rastrigin}


def grow_archive(func, dim: int, points: int, seed: int) -> tuple[SearchSpace, np.ndarray, np.ndarray]:
    """The evaluated points of a seeded GA run, in the order they were told."""
    rng = np.random.default_rng(seed)
    opt = TAOptimizer([(-1.0, 1.0)] * dim, population_size=POPULATION, seed=seed, monitor=None,
                      stop_rules=[MaxEvaluations(points)])
    while not opt.stop():
        cands = opt.ask()
        opt.tell(cands, [func(c.x) + NOISE_SD * rng.standard_normal() for c in cands])
    X, y = opt.archive.evaluated_arrays()
    return opt.space, X, y


def cleaned(space: SearchSpace, X: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """What the optimizer hands the monitor: duplicates merged, user units."""
    merged = merge_duplicates(space.normalize(X), y)
    return space.denormalize(merged.X), merged.y


def time_monitors(space, X, y, sizes, configs: dict) -> dict[str, tuple[list[float], dict]]:
    """Median-ready per-generation times of each configuration, interleaved generation by generation
    (so that the load of a shared machine falls on all of them alike)."""
    monitors = {label: make() for label, (make, keep) in configs.items() if keep}
    warm = sizes[0] - POPULATION
    if warm > 0:
        Xw, yw = cleaned(space, X[:warm], y[:warm])
        for mon in monitors.values():
            mon.diagnose(Xw, yw, space=space, maximize=True, generation=0)
    out: dict[str, tuple[list[float], dict]] = {label: ([], {}) for label in configs}
    for g, m in enumerate(sizes):
        Xc, yc = cleaned(space, X[:m], y[:m])
        for label, (make, keep) in configs.items():
            mon = monitors[label] if keep else make()
            t0 = time.perf_counter()
            row = mon.diagnose(Xc, yc, space=space, maximize=True, generation=g)
            out[label][0].append(time.perf_counter() - t0)
            out[label] = (out[label][0], row)
    return out


def time_maxima(space, X, y, sizes, *, keep: bool) -> tuple[list[float], HullCache | None]:
    cache = HullCache() if keep else None
    warm = sizes[0] - POPULATION
    if keep and warm > 0:
        classify_maxima(space.normalize(X[:warm]), y[:warm], cache=cache)
    times = []
    for m in sizes:
        U = space.normalize(X[:m])
        t0 = time.perf_counter()
        classify_maxima(U, y[:m], cache=cache)
        times.append(time.perf_counter() - t0)
    return times, cache


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--points", type=int, default=5000, help="archive size at the last generation timed")
    ap.add_argument("--dim", type=int, default=10)
    ap.add_argument("--generations", type=int, default=10, help="consecutive generations timed")
    ap.add_argument("--functions", default="sphere,rastrigin")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--quick", action="store_true", help="1,000 points, 5 generations")
    ap.add_argument("--markdown", metavar="PATH", help="also write the results as a Markdown report (docs/benchmarks/)")
    args = ap.parse_args()
    with markdown_report(args.markdown, 'Per-generation cost of the topology monitor', sys.argv):
        if args.quick:
            args.points, args.generations = 1000, 5
        sizes = [args.points - POPULATION * (args.generations - 1 - i) for i in range(args.generations)]
        print(f"archive {sizes[0]}..{sizes[-1]} points, {args.dim}-D, {args.generations} generations of {POPULATION}")
        print("| function | configuration | median s / generation | ratio to fresh | recommendation at the end |")
        print("| --- | --- | ---: | ---: | --- |")
        for name in args.functions.split(","):
            space, X, y = grow_archive(FUNCTIONS[name], args.dim, args.points, args.seed)
            runs = time_monitors(space, X, y, sizes, {
                "fresh": (TopologyMonitor, False),
                "monitor": (TopologyMonitor, True),
                "depth=always": (lambda: TopologyMonitor(depth="always"), True),
            })
            base = statistics.median(runs["fresh"][0])
            for label, (times, row) in runs.items():
                med = statistics.median(times)
                print(f"| {name} | {label} | {med:.3f} | {med / base:.2f} | {row['recommendation']} "
                      f"(N_L {row['noise_level']:.3g}, {row['persistent_exact']} persistent) |")
            fresh, _ = time_maxima(space, X, y, sizes, keep=False)
            kept, cache = time_maxima(space, X, y, sizes, keep=True)
            mf, mk = statistics.median(fresh), statistics.median(kept)
            print(f"| {name} | maxima only, fresh | {mf:.3f} | 1.00 | |")
            print(f"| {name} | maxima only, cache | {mk:.3f} | {mk / mf:.2f} | hull tests reused {cache.hits}, "
                  f"new {cache.misses} |")


if __name__ == "__main__":
    main()
