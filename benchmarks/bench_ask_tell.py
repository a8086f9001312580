"""Per-candidate ask+tell overhead of TAOptimizer against a plain DEAP loop and pycma.

The objective is trivial (a sphere), so what is timed is the optimizer's own
cost per candidate: variation, selection, bookkeeping and (for SQLite) the
commit of each told result. The per-generation topological analysis is off
(``monitor=None``); its cost is measured by ``bench_monitor.py``.

    python benchmarks/bench_ask_tell.py [--generations 40] [--repeats 7]

Two DEAP loops apply the same operators (bounded SBX with probability 0.9 per
pair, bounded polynomial mutation of every child with 1/N per parameter,
(mu + lambda) survivor selection by value):

* ``DEAP varAnd loop``: the loop as DEAP's documentation writes it: a
  ``Toolbox`` with the operators registered, ``algorithms.varAnd`` (which clones
  with the toolbox's default ``clone``, ``copy.deepcopy``), evaluation of the
  invalid individuals, ``tools.selBest``. This is what "using DEAP directly"
  costs.
* ``lean DEAP loop``: the same steps hand-tuned: a list copy instead of
  ``deepcopy``, no toolbox. Nobody writes DEAP like this; it is the floor, kept
  so that the ratio against it shows what tao-opt's bookkeeping costs.

Targets (issue 2): in memory at most 2x the plain DEAP loop (read here as DEAP's
documented varAnd loop; the ratio to the lean loop is given beside it); with
SQLite at most 1 ms per told result. The variants are interleaved in every
repeat; the table gives median times and the median of the per-repeat ratios.
"""

from __future__ import annotations

import argparse
import random
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from deap import algorithms, base, tools

from tao_opt import TAOptimizer

sys.path.insert(0, str(Path(__file__).resolve().parent))
from report import markdown_report  # noqa: E402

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
    """The same operators in a hand-tuned DEAP (mu + lambda) loop (list copies, no toolbox); returns evaluations."""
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


def deap_varand(dim: int, generations: int, seed: int) -> int:
    """DEAP's documented (mu + lambda) loop with ``algorithms.varAnd`` and a toolbox; returns evaluations.

    DEAP draws from the global ``random`` module, which is seeded here (this
    benchmark owns its process).
    """
    random.seed(seed)
    toolbox = base.Toolbox()  # its default clone is copy.deepcopy
    toolbox.register("mate", tools.cxSimulatedBinaryBounded, eta=15.0, low=-5.0, up=5.0)
    toolbox.register("mutate", tools.mutPolynomialBounded, eta=20.0, low=-5.0, up=5.0, indpb=1.0 / dim)
    toolbox.register("select", tools.selBest)
    toolbox.register("evaluate", lambda ind: (sphere(np.array(ind)),))
    pop = [_Ind([random.uniform(-5, 5) for _ in range(dim)]) for _ in range(POPULATION)]
    for ind, fit in zip(pop, map(toolbox.evaluate, pop)):
        ind.fitness.values = fit
    n = POPULATION
    for _ in range(generations):
        offspring = algorithms.varAnd(pop, toolbox, cxpb=0.9, mutpb=1.0)
        invalid = [ind for ind in offspring if not ind.fitness.valid]
        for ind, fit in zip(invalid, map(toolbox.evaluate, invalid)):
            ind.fitness.values = fit
        n += len(invalid)
        pop = toolbox.select(pop + offspring, POPULATION)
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


def seconds_per_candidate(run) -> float:
    start = time.perf_counter()
    n = run()
    return (time.perf_counter() - start) / n


def interleaved(runs: dict, repeats: int) -> dict[str, list[float]]:
    """Per-candidate times of each run, the runs interleaved in every repeat.

    On a shared, noisy machine the load changes between seconds; running the
    baseline next to each measured variant and taking the median of the
    per-repeat ratios keeps the ratio honest when absolute times are not.
    """
    times: dict[str, list[float]] = {name: [] for name in runs}
    for r in range(repeats):
        for name, run in runs.items():
            times[name].append(seconds_per_candidate(lambda: run(r)))
    return times


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--generations", type=int, default=40)
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--markdown", metavar="PATH", help="also write the results as a Markdown report (docs/benchmarks/)")
    args = parser.parse_args()
    g, reps = args.generations, args.repeats
    with markdown_report(args.markdown, "Ask/tell overhead against DEAP's varAnd loop", sys.argv):
        _measure(g, reps)


def _measure(g: int, reps: int) -> None:
    print(f"population {POPULATION}, {g} generations after the first, {reps} interleaved repeats; "
          "median microseconds per candidate, and the median of the per-repeat ratios")
    print("| N | DEAP varAnd loop | lean DEAP loop | tao-opt in memory | ratio to varAnd loop | ratio to lean loop "
          "| tao-opt SQLite | ratio to varAnd loop | pycma ask/tell | ratio to varAnd loop |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    with tempfile.TemporaryDirectory() as tmp:
        for dim in (4, 20):
            runs = {
                "varand": lambda r, dim=dim: deap_varand(dim, g, r),
                "lean": lambda r, dim=dim: plain_deap(dim, g, r),
                "memory": lambda r, dim=dim: tao(dim, g, r),
                "sqlite": lambda r, dim=dim: tao(dim, g, r, archive=Path(tmp) / f"b{dim}_{r}_{time.time_ns()}.sqlite"),
                "cma": lambda r, dim=dim: pycma(dim, g, r),
            }
            t = interleaved(runs, reps)
            med = {k: statistics.median(v) * 1e6 for k, v in t.items()}

            def ratio(name: str, base: str = "varand") -> float:
                return statistics.median(a / b for a, b in zip(t[name], t[base]))

            print(f"| {dim} | {med['varand']:.1f} | {med['lean']:.1f} | {med['memory']:.1f} | {ratio('memory'):.2f}x | "
                  f"{ratio('memory', 'lean'):.2f}x | {med['sqlite']:.1f} | {ratio('sqlite'):.2f}x | {med['cma']:.1f} | "
                  f"{ratio('cma'):.2f}x |")


if __name__ == "__main__":
    main()
