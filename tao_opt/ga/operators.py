"""Small pure GA operators on top of DEAP, with a random stream of their own.

DEAP's operators draw from Python's global :mod:`random` module. tao-opt must
neither depend on nor disturb the caller's global random state, so every call
into DEAP runs inside :meth:`OwnRandom.active`, which swaps the optimizer's own
state in and out under a process-wide lock.

Individuals are plain lists with a DEAP ``Fitness`` attribute, defined here
once; nothing is registered in DEAP's global ``creator`` namespace, so any
number of optimizers and the user's own DEAP code can live in one process.
"""

from __future__ import annotations

import base64
import random
import struct
import threading
from contextlib import contextmanager
from typing import Any, Callable, Iterator, Sequence

import numpy as np
from deap import base, tools

__all__ = [
    "OwnRandom",
    "Individual",
    "make_individual",
    "make_individuals",
    "assign_value",
    "latin_hypercube",
    "uniform_random",
    "vary",
    "select_best",
    "select_tournament",
]

_GLOBAL_RANDOM_LOCK = threading.RLock()


class OwnRandom:
    """A private Mersenne-Twister stream that can stand in for the global ``random`` module.

    Its state is a JSON-serialisable list (:meth:`to_json` / :meth:`from_json`),
    so that it can be stored in an archive and a resumed run continues the same
    stream.
    """

    def __init__(self, seed: int) -> None:
        self._generator = random.Random(seed)
        self._saved: list[Any] | None = None  # to_json of the current state, until the stream moves

    @contextmanager
    def active(self) -> Iterator[Any]:
        """Swap this stream into the global ``random`` module for the duration of the block.

        Yields the ``random`` module itself, now carrying this stream: draw from
        it (``rand.shuffle``, ``rand.random``), so that your draws and DEAP's
        follow each other in one stream. (Drawing from a second copy of the
        state would repeat DEAP's numbers: pairing and crossover would be
        correlated.) The swap is process-wide (the lock only serialises
        optimizers): another thread calling ``random.*`` inside the block would
        draw from this stream.
        """
        self._saved = None
        with _GLOBAL_RANDOM_LOCK:
            saved = random.getstate()
            random.setstate(self._generator.getstate())
            try:
                yield random
            finally:
                self._generator.setstate(random.getstate())
                random.setstate(saved)

    def numpy_generator(self) -> np.random.Generator:
        """A numpy Generator seeded from (and advancing) this stream."""
        self._saved = None
        return np.random.default_rng(self._generator.getrandbits(64))

    def to_json(self) -> list[Any]:
        # the 625 words of the Mersenne-Twister state as base64 of little-endian uint32:
        # saved twice per generation, so the compact encoding and a cache until the stream moves
        if self._saved is None:
            version, internal, gauss_next = self._generator.getstate()
            words = base64.b64encode(struct.pack(f"<{len(internal)}I", *internal)).decode("ascii")
            self._saved = [version, words, gauss_next]
        return list(self._saved)

    def load_json(self, state: Sequence[Any]) -> None:
        """Restore a state written by :meth:`to_json` (the word list may also be a plain JSON list)."""
        self._saved = None
        version, internal, gauss_next = state
        if isinstance(internal, str):
            internal = np.frombuffer(base64.b64decode(internal), dtype="<u4").tolist()
        self._generator.setstate((int(version), tuple(int(v) for v in internal), gauss_next))


class _Fitness(base.Fitness):
    """DEAP's Fitness without its per-instance check of the class's ``weights``.

    DEAP validates ``weights`` (an ``isinstance(..., Sequence)`` ABC check) in
    every ``__init__``, about half the cost of cloning an individual; the
    weights here are fixed class constants, checked once below.
    """

    def __init__(self, values: Sequence[float] = ()) -> None:
        if values:
            self.values = values


class _MaximizeFitness(_Fitness):
    weights = (1.0,)


class _MinimizeFitness(_Fitness):
    weights = (-1.0,)


for _cls in (_MaximizeFitness, _MinimizeFitness):
    base.Fitness.__init__(_cls())  # DEAP's own check of the weights, once per class


class Individual(list):
    """A list of floats (user units) with a DEAP fitness and the archive id it came from."""

    __slots__ = ("fitness", "record_id")

    def __init__(self, values: Sequence[float], maximize: bool, record_id: int | None = None) -> None:
        super().__init__(map(float, values))
        self.fitness = _MaximizeFitness() if maximize else _MinimizeFitness()
        self.record_id = record_id

    def clone(self) -> "Individual":
        twin = Individual.__new__(Individual)
        list.__init__(twin, self)  # the values are floats already
        twin.fitness = fitness = type(self.fitness)()
        fitness.wvalues = self.fitness.wvalues  # a tuple: shared, as DEAP's deepcopy-free clones do
        twin.record_id = self.record_id
        return twin


def make_individual(
    x: Sequence[float], value: float | None, maximize: bool, record_id: int | None = None
) -> Individual:
    """An :class:`Individual` at ``x`` whose fitness is ``value`` (None leaves it invalid)."""
    ind = Individual(x, maximize, record_id)
    if value is not None:
        assign_value(ind, value)
    return ind


def assign_value(ind: Individual, value: float) -> None:
    """Give ``ind`` the objective ``value`` (user's sign): what DEAP's ``fitness.values = (value,)``
    stores, without its checks (the weights are this module's constants)."""
    ind.fitness.wvalues = (float(value) * ind.fitness.weights[0],)


def make_individuals(
    X: np.ndarray, values: Sequence[float], maximize: bool, record_ids: Sequence[int]
) -> list[Individual]:
    """One :class:`Individual` per row of ``X`` (shape ``(n, N)``) with its value and record id.

    The batch form of :func:`make_individual`: the rows are converted to
    Python floats in one ``tolist()``, which is most of the cost of one by one.
    """
    fitness_type = _MaximizeFitness if maximize else _MinimizeFitness
    individuals = []
    for row, value, record_id in zip(np.asarray(X, dtype=float).tolist(), values, record_ids):
        ind = Individual.__new__(Individual)
        list.__init__(ind, row)
        ind.fitness = fitness_type()
        ind.record_id = record_id
        assign_value(ind, value)
        individuals.append(ind)
    return individuals


def latin_hypercube(n: int, lower: np.ndarray, upper: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """``n`` points of a Latin hypercube in the box, shape ``(n, N)``, user units.

    Each coordinate's ``n`` strata of width ``1 / n`` hold one point each, at a uniform position inside
    its stratum; the strata are paired across coordinates by independent random permutations. The draws
    from a child generator spawned from ``rng``'s seed sequence (``rng``'s own stream is not drawn from),
    the uniforms first, then one shuffle per coordinate: the points of scipy's ``qmc.LatinHypercube``
    (scrambled, no optimisation, scipy >= 1.15), so that runs keep their seeds' streams, without importing
    :mod:`scipy.stats` (about a second per process)."""
    child = _spawn(rng)
    u = child.uniform(size=(n, lower.size))
    strata = np.tile(np.arange(1, n + 1), (lower.size, 1))
    for row in strata:
        child.shuffle(row)
    return (strata.T - u) / n * (upper - lower) + lower


def _spawn(rng: np.random.Generator) -> np.random.Generator:
    """One child generator from ``rng``'s seed sequence (``Generator.spawn``, numpy >= 1.25, by hand before)."""
    if hasattr(rng, "spawn"):
        return rng.spawn(1)[0]
    bits = rng.bit_generator
    return np.random.Generator(type(bits)(bits._seed_seq.spawn(1)[0]))  # type: ignore[attr-defined]


def uniform_random(n: int, lower: np.ndarray, upper: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """``n`` independent uniform points in the box, shape ``(n, N)``, user units."""
    return lower + rng.random((n, lower.size)) * (upper - lower)


Operator = Callable[..., Any]


def vary(
    parents: Sequence[Individual],
    n_offspring: int,
    *,
    mate: Operator,
    mutate: Operator,
    crossover_prob: float,
    rand: Any,
) -> list[Individual]:
    """Make ``n_offspring`` children: shuffle the parents, pair them, cross each
    pair with probability ``crossover_prob``, then mutate every child.

    This is DEAP's ``varAnd`` scheme on clones, so the parents are untouched; as
    in ``varAnd``, what the operators return is the result (``mate`` returns the
    two children, ``mutate`` a one-element tuple), whether they changed their
    arguments in place or made new individuals (a plain sequence of floats is
    taken as the new coordinates). Must run inside :meth:`OwnRandom.active`
    (the operators draw from ``random``); ``rand`` is what :meth:`OwnRandom.active`
    yields (the same stream), used for the shuffling.

    Raises:
        ValueError: no parents (there is nothing to breed from), or an operator
            that returns something other than individuals.
    """
    if not parents:
        raise ValueError("vary needs at least one parent, got none")
    children: list[Individual] = []
    while len(children) < n_offspring:
        pool = [p.clone() for p in parents]
        rand.shuffle(pool)
        if len(pool) == 1:
            pool.append(pool[0].clone())
        for first, second in zip(pool[::2], pool[1::2]):
            if rand.random() < crossover_prob:
                first, second = _returned(mate(first, second), (first, second), "mate")
            children.extend((first, second))
    children = children[:n_offspring]
    for i, child in enumerate(children):
        (child,) = _returned(mutate(child), (child,), "mutate")
        children[i] = child
        child.record_id = None
        del child.fitness.values
    return children


def _returned(out: Any, given: tuple[Individual, ...], name: str) -> tuple[Individual, ...]:
    """The individuals a DEAP operator returned (its arguments when it returned None)."""
    if out is None:
        return given
    try:
        items = tuple(out)
    except TypeError:
        raise ValueError(
            f"{name} must return a tuple of {len(given)} individual(s) (DEAP's convention), got {out!r}"
        ) from None
    if len(items) != len(given):
        raise ValueError(f"{name} must return {len(given)} individual(s) (DEAP's convention), got {len(items)}")
    result = []
    for new, old in zip(items, given):
        if isinstance(new, Individual):
            result.append(new)
            continue
        twin = old.clone()
        try:
            twin[:] = [float(v) for v in new]
        except (TypeError, ValueError):
            raise ValueError(f"{name} returned {new!r}, not an individual (a sequence of floats)") from None
        if len(twin) != len(old):
            raise ValueError(f"{name} returned an individual of {len(twin)} values, expected {len(old)}")
        result.append(twin)
    return tuple(result)


def select_best(pool: Sequence[Individual], k: int) -> list[Individual]:
    """The ``k`` fittest individuals (what NSGA-II's ranking reduces to with one
    objective); ties keep the earlier archive id first, so the choice is deterministic."""
    ordered = sorted(
        pool, key=lambda ind: (-ind.fitness.wvalues[0], ind.record_id if ind.record_id is not None else -1)
    )
    return ordered[:k]


def select_tournament(pool: Sequence[Individual], k: int, tournament_size: int) -> list[Individual]:
    """DEAP's tournament selection of ``k`` individuals, with elitism: the best one
    always survives. Must run inside :meth:`OwnRandom.active`."""
    elite = select_best(pool, 1)
    return elite + list(tools.selTournament(list(pool), k - 1, tournsize=tournament_size))
