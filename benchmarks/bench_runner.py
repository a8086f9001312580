"""Generational against asynchronous (steady-state) evaluation with uneven evaluation times.

Each evaluation sleeps for a time that depends on the candidate (from ``--fast`` to
``--slow`` seconds, uniformly spread by a hash of x), standing in for CFD cases whose
run time varies. Four workers (a thread pool: the objective only waits, so the
measurement does not depend on free CPUs on a shared machine). The same budget of
evaluations is run

* generationally: ``TAOptimizer(mode="generational")`` with ``run(opt, f, executor=...)``
  (each generation waits for its slowest case);
* asynchronously: ``TAOptimizer(mode="steady-state")`` with
  ``run(opt, f, executor=..., asynchronous=True)`` (a finished case frees its worker
  for a new candidate at once).

The per-generation topological analysis is off (``monitor=None``) so that only the
scheduling is compared. Worker utilisation = summed evaluation time / (wall time x
workers). The variants alternate in every repeat; the table gives medians and the
median of the per-repeat ratios of wall times (asynchronous / generational).

    python benchmarks/bench_runner.py [--evaluations 96] [--population 8] [--workers 4] [--repeats 5]
"""

from __future__ import annotations

import argparse
from pathlib import Path
import sys
import concurrent.futures as cf
import hashlib
import statistics
import time

import numpy as np

from tao_opt import TAOptimizer
from tao_opt.adapters import run
from tao_opt.stopping.rules import MaxEvaluations

sys.path.insert(0, str(Path(__file__).resolve().parent))
from report import markdown_report  # noqa: E402


class UnevenSleep:
    """-|x - 0.3|^2 after sleeping fast + (slow - fast) * u(x) seconds, u(x) in [0, 1) from a hash of x."""

    def __init__(self, fast: float, slow: float) -> None:
        self.fast, self.slow = fast, slow

    def duration(self, x: np.ndarray) -> float:
        digest = hashlib.sha1(np.asarray(x, dtype=float).tobytes()).digest()
        u = int.from_bytes(digest[:8], "little") / 2**64
        return self.fast + (self.slow - self.fast) * u

    def __call__(self, x: np.ndarray) -> float:
        time.sleep(self.duration(x))
        return -float(np.sum((np.asarray(x) - 0.3) ** 2))


def one_run(mode: str, args: argparse.Namespace, objective: UnevenSleep, seed: int) -> tuple[float, float]:
    opt = TAOptimizer([(0, 1)] * 3, population_size=args.population, seed=seed, monitor=None, mode=mode,
                      stop_rules=[MaxEvaluations(args.evaluations)])
    busy = []
    with cf.ThreadPoolExecutor(max_workers=args.workers) as pool:
        start = time.perf_counter()
        run(opt, objective, executor=pool, asynchronous=mode == "steady-state",
            progress=lambda event: busy.append(event.result.wall_time))
        wall = time.perf_counter() - start
    return wall, sum(busy) / (wall * args.workers)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--evaluations", type=int, default=96)
    parser.add_argument("--population", type=int, default=8)
    parser.add_argument("--workers", type=int, default=4)
    parser.add_argument("--fast", type=float, default=0.01, help="shortest evaluation, s")
    parser.add_argument("--slow", type=float, default=0.10, help="longest evaluation, s")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--markdown", metavar="PATH", help="also write the results as a Markdown report (docs/benchmarks/)")
    args = parser.parse_args()
    with markdown_report(args.markdown, 'Generational against asynchronous evaluation', sys.argv):
        objective = UnevenSleep(args.fast, args.slow)
        results: dict[str, list[tuple[float, float]]] = {"generational": [], "steady-state": []}
        for repeat in range(args.repeats):
            for mode in results:
                results[mode].append(one_run(mode, args, objective, seed=repeat))
        ratios = [a[0] / g[0] for a, g in zip(results["steady-state"], results["generational"])]
        print(f"{args.evaluations} evaluations of {args.fast:g}-{args.slow:g} s, {args.workers} workers, "
              f"population {args.population}, {args.repeats} repeats (medians)")
        print("| mode | wall time (s) | worker utilisation | wall time / generational |")
        print("|---|---|---|---|")
        for mode, label in (("generational", "generational"), ("steady-state", "asynchronous (steady-state)")):
            walls, use = zip(*results[mode])
            ratio = "1 (baseline)" if mode == "generational" else f"{statistics.median(ratios):.2f}"
            print(f"| {label} | {statistics.median(walls):.2f} | {100 * statistics.median(use):.0f} % | {ratio} |")


if __name__ == "__main__":
    main()
