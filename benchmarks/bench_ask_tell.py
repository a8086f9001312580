"""Per-candidate ask+tell overhead of TAOptimizer against a plain DEAP loop and pycma.

The objective is trivial (a sphere), so what is timed is the optimizer's own
cost per candidate: variation, selection, bookkeeping and (for SQLite) the
commit of each told result. The per-generation topological analysis is off
(``monitor=None``); its cost is measured by ``bench_monitor.py``.

    python benchmarks/bench_ask_tell.py [--generations 40] [--repeats 5]

Targets (issue 2): in memory at most 2x the plain DEAP loop; with SQLite at most
1 ms per told result. Medians over the repeats; ratios are against the DEAP loop
measured in the same run.
"""

from __future__ import annotations

import argparse
import random
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np
from deap import base, tools

from tao_opt import TAOptimizer

POPULATION = 50


def sphere(x) -> float:
    return -float(np.dot(x, x))


class _Fitness(base.Fitness):
    weights = (1.0,)


class _Ind(list):
    __slots__ = ("fitness",)

    def __init__(self, values):
        super().__init__(values)
        self.fitness = _Fitness()


def plain_deap(dim: int, generations: int, seed: int) -> int:
    """The same operators in a textbook DEAP (mu + lambda) loop; returns evaluations."""
    rnd = random.Random(seed)
    low, up = [-5.0] * dim, [5.0] * dim
    random.seed(seed)
    pop = [_Ind([rnd.uniform(-5, 5) for _ in range(dim)]) for _ in range(POPULATION)]
    for ind in pop:
        ind.fitness.values = (sphere(np.array(ind)),)
    n = POPULATION
    for _ in range(generations):
        offspring = [_Ind(list(ind)) for ind in pop]
        rnd.shuffle(offspring)
        for a, b in zip(offspring[::2], offspring[1::2]):
            if rnd.random() < 0.9:
                tools.cxSimulatedBinaryBounded(a, b, 15.0, low, up)
        for child in offspring:
            tools.mutPolynomialBounded(child, 20.0, low, up, 1.0 / dim)
            child.fitness.values = (sphere(np.array(child)),)
        n += len(offspring)
        pop = tools.selBest(pop + offspring, POPULATION)
    return n


def tao(dim: int, generations: int, seed: int, archive=None) -> int:
    opt = TAOptimizer([(-5.0, 5.0)] * dim, population_size=POPULATION, seed=seed, monitor=None, stop_rules=[],
                      archive=archive)
    for _ in range(generations + 1):
        for c in opt.ask():
            opt.tell(c, sphere(c.x))
    if opt.archive.path is not None:
        opt.archive.close()
    return opt.n_evaluations


def pycma(dim: int, generations: int, seed: int) -> int:
    import cma

    es = cma.CMAEvolutionStrategy([1.0] * dim, 2.0, {"popsize": POPULATION, "seed": seed + 1, "verbose": -9,
                                                      "bounds": [-5, 5]})
    n = 0
    for _ in range(generations + 1):
        xs = es.ask()
        es.tell(xs, [-sphere(np.asarray(x)) for x in xs])
        n += len(xs)
    return n


def per_candidate(run, repeats: int) -> float:
    times = []
    for r in range(repeats):
        start = time.perf_counter()
        n = run(r)
        times.append((time.perf_counter() - start) / n)
    return statistics.median(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--generations", type=int, default=40)
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    g, reps = args.generations, args.repeats
    print(f"population {POPULATION}, {g} generations after the first, median of {reps} repeats; microseconds per candidate")
    print(f"| N | plain DEAP loop | tao-opt in memory | ratio | tao-opt SQLite | ratio | pycma ask/tell |")
    print(f"|---|---|---|---|---|---|---|")
    with tempfile.TemporaryDirectory() as tmp:
        for dim in (4, 20):
            deap_t = per_candidate(lambda r: plain_deap(dim, g, r), reps)
            mem_t = per_candidate(lambda r: tao(dim, g, r), reps)
            sql_t = per_candidate(lambda r: tao(dim, g, r, archive=Path(tmp) / f"b{dim}_{r}_{time.time_ns()}.sqlite"), reps)
            cma_t = per_candidate(lambda r: pycma(dim, g, r), reps)
            print(f"| {dim} | {deap_t * 1e6:.1f} | {mem_t * 1e6:.1f} | {mem_t / deap_t:.2f}x | {sql_t * 1e6:.1f} | "
                  f"{sql_t / deap_t:.2f}x | {cma_t * 1e6:.1f} |")


if __name__ == "__main__":
    main()
