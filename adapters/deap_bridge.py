"""The DEAP bridge: analyse DEAP populations, and use a DEAP toolbox's operators in TAOptimizer.

* :func:`analyze_population` runs tao-opt's topological analysis on a DEAP
  population, a ``HallOfFame`` or any list of evaluated individuals.
* :func:`toolbox_operators` picks ``mate``, ``mutate`` and ``select`` from a
  ``deap.base.Toolbox`` for ``TAOptimizer(bounds, **toolbox_operators(toolbox))``.

Nothing here touches DEAP's global ``creator`` namespace.
"""

from __future__ import annotations

import logging
import math
from typing import Any, Callable, Iterable

import numpy as np

from tao_opt.validation import check_flag

__all__ = ["population_arrays", "analyze_population", "toolbox_operators"]

logger = logging.getLogger("tao_opt.adapters")


def population_arrays(
    individuals: Iterable[Any], *, maximize: bool | None = None
) -> tuple[np.ndarray, np.ndarray, bool]:
    """The points and values of evaluated DEAP individuals.

    Each individual is a sequence of numbers (user units) with a single-objective
    DEAP ``fitness``. Individuals whose fitness is not valid (never evaluated) or
    not finite (a penalty of ``inf``, a NaN) are left out, with a log message.

    Args:
        individuals: a population (list), a ``tools.HallOfFame``, or any iterable.
        maximize: the sense of the objective; default: from the fitness weights
            (a positive weight maximises).

    Returns:
        ``(X, y, maximize)``: shape ``(M, N)`` points, shape ``(M,)`` values (the raw
        ``fitness.values[0]``, not the weighted ones), and the sense used.

    Raises:
        TypeError: an individual without a DEAP-like ``fitness`` (the message gives its index).
        ValueError: a multi-objective fitness, individuals of different lengths,
            fitness weights of different signs, a zero weight without ``maximize``,
            or no valid individual at all.
    """
    rows, values, signs = [], [], set()
    skipped = 0
    for index, ind in enumerate(individuals):
        fitness = getattr(ind, "fitness", None)
        weights = getattr(fitness, "weights", None)
        if fitness is None or weights is None:
            raise TypeError(
                f"individuals[{index}] must be a DEAP individual with a fitness, got {type(ind).__name__} {ind!r}"
            )
        if len(weights) != 1:
            raise ValueError(
                f"individuals[{index}] has a {len(weights)}-objective fitness (weights {tuple(weights)}); "
                "tao-opt analyses single-objective runs only"
            )
        signs.add(float(np.sign(weights[0])))
        value = fitness.values[0] if fitness.valid else None
        if value is None or not math.isfinite(float(value)):
            skipped += 1
            continue
        rows.append([float(v) for v in ind])
        values.append(float(value))
    sense = _sense(signs, maximize)
    if skipped:
        logger.info("left out %d individual(s) without a valid finite fitness", skipped)
    if not rows:
        raise ValueError(
            f"individuals must hold at least one evaluated individual, got none ({skipped} without a valid fitness)"
        )
    lengths = {len(r) for r in rows}
    if len(lengths) != 1:
        raise ValueError(f"individuals must all have the same number of parameters, got lengths {sorted(lengths)}")
    return np.array(rows, dtype=float), np.array(values, dtype=float), sense


def analyze_population(
    individuals: Iterable[Any],
    *,
    bounds: Any = None,
    maximize: bool | None = None,
    **options: Any,
) -> Any:
    """The topological report (:class:`tao_opt.TopologyReport`) of evaluated DEAP individuals.

    Args:
        individuals: a population, a ``HallOfFame`` or a list of individuals (see
            :func:`population_arrays`; unevaluated ones are left out).
        bounds: the search box, ``[(lo, hi), ...]`` or a ``SearchSpace`` (default: none;
            normalisation then uses the data range). Every point must lie inside.
        maximize: the sense; default from the fitness weights.
        **options: passed to :func:`tao_opt.analyze` (``levels``, ``noise_multiples``...).

    Raises:
        As :func:`population_arrays`, and as :func:`tao_opt.analyze` (points outside ``bounds``...).
    """
    from tao_opt.analysis import analyze

    X, y, sense = population_arrays(individuals, maximize=maximize)
    return analyze(X, y, maximize=sense, bounds=bounds, **options)


def toolbox_operators(
    toolbox: Any,
    *,
    mate: str | None = "mate",
    mutate: str | None = "mutate",
    select: str | None = "select",
) -> dict[str, Callable[..., Any]]:
    """The ``mate``/``mutate``/``select`` keyword arguments of TAOptimizer, taken from a DEAP toolbox.

    ``TAOptimizer(bounds, **toolbox_operators(toolbox))``. Give another alias to use
    an operator registered under another name (``mutate="mutate_fine"``), or None to
    keep tao-opt's default for that one. DEAP signatures are expected:
    ``mate(ind1, ind2)``, ``mutate(ind)``, ``select(individuals, k)``; individuals are
    lists of floats in user units, children are clipped to the bounds. Operators drawing
    from Python's ``random`` run inside the optimizer's own random stream, so a run stays
    reproducible by its seed; they must be deterministic functions of that stream.

    Raises:
        ValueError: an alias that the toolbox does not have, or that is not callable.
    """
    chosen: dict[str, Callable[..., Any]] = {}
    for keyword, alias in (("mate", mate), ("mutate", mutate), ("select", select)):
        if alias is None:
            continue
        operator = getattr(toolbox, alias, None)
        if not callable(operator):
            raise ValueError(
                f"{keyword}={alias!r}: the toolbox has no callable operator registered as {alias!r} "
                f"(toolbox.register({alias!r}, ...), or {keyword}=None for tao-opt's default)"
            )
        chosen[keyword] = operator
    return chosen


def _sense(signs: set[float], maximize: bool | None) -> bool:
    if maximize is not None:
        return check_flag("maximize", maximize)
    if len(signs) > 1:
        raise ValueError(f"individuals have fitness weights of different signs {sorted(signs)}; pass maximize=")
    if not signs or 0.0 in signs:
        raise ValueError("cannot tell the sense from a fitness weight of 0 (or no individual); pass maximize=")
    return signs.pop() > 0
