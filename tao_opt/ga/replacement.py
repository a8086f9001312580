"""What becomes of a GA candidate whose evaluation failed: the replacement rule.

A failed (or None/NaN) candidate of the generation being evaluated is replaced
by one fresh candidate, up to a limit per generation; later failures are not
replaced and the generation completes without them. Replicates (re-evaluations
asked by the monitor) and steady-state candidates are never replaced.
"""

from __future__ import annotations

import logging
from typing import Any, Callable, Sequence

import numpy as np

from tao_opt.ga import operators as ops
from tao_opt.space import SearchSpace

__all__ = ["FailureReplacement", "derived_seed"]

logger = logging.getLogger("tao_opt.ga")

#: ``breed(parents, n, rand) -> (children, xs)``: the optimizer's variation (clipped, de-duplicated).
Breed = Callable[[Sequence[ops.Individual], int, Any], tuple[list[ops.Individual], np.ndarray]]


def derived_seed(seed: int, *keys: int) -> int:
    """A 64-bit seed derived from ``seed`` and integer ``keys`` (numpy's ``SeedSequence``)."""
    return int(np.random.SeedSequence([seed, *keys]).generate_state(2, dtype=np.uint64)[0])


class FailureReplacement:
    """The replacement of failed candidates, at most ``limit`` per generation.

    The k-th replacement of generation g draws from its own stream seeded by
    (seed, g, k), so the replacements do not depend on the order in which
    results (and failures) arrive: parallel runs stay reproducible.

    Args:
        seed: the optimizer's seed.
        limit: replacements allowed per generation (an integer >= 0).
    """

    def __init__(self, seed: int, limit: int) -> None:
        self.seed = int(seed)
        self.limit = int(limit)
        self._warned: int | None = None  # the generation whose limit was already reported

    def allowed(self, generation: int, done: int) -> bool:
        """Whether one more replacement is allowed after ``done`` in ``generation`` (warns once per generation)."""
        if done < self.limit:
            return True
        if self._warned != generation:
            self._warned = generation
            logger.warning(
                "generation %d: replacement limit %d reached; later failed candidates are not replaced",
                generation,
                self.limit,
            )
        return False

    def draw(
        self, generation: int, k: int, population: Sequence[ops.Individual], space: SearchSpace, breed: Breed
    ) -> np.ndarray:
        """The point (shape ``(1, N)``, user units) of the k-th replacement of ``generation``.

        Uniform in the box for generation 0 or with fewer than two parents; else
        a child of ``population`` by ``breed``.
        """
        stream = ops.OwnRandom(derived_seed(self.seed, generation, k))
        with stream.active() as rand:
            if generation == 0 or len(population) < 2:
                return ops.uniform_random(1, space.lower, space.upper, stream.numpy_generator())
            _, xs = breed(population, 1, rand)
        return xs
