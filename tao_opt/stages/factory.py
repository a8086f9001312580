"""``make_stage``: build the follow-up stage an :class:`~tao_opt.decisions.Advice` names."""

from __future__ import annotations

import logging
from typing import Any

import numpy as np

from tao_opt.decisions import Advice, Recommendation
from tao_opt.space import SearchSpace, as_space
from tao_opt.stages.gradient import GradientAscent
from tao_opt.stages.multistart import MultistartGradientAscent
from tao_opt.stages.ridgeline import RidgelineExtrapolation

__all__ = ["make_stage"]

logger = logging.getLogger("tao_opt.stages")


def _noise_level(advice: Advice, report: Any) -> float | None:
    nl = advice.figures.get("noise_level") if advice.figures else None
    if nl is None and report is not None:
        nl = getattr(getattr(report, "noise", None), "level", None)
    try:
        nl = float(nl) if nl is not None else None
    except (TypeError, ValueError):
        return None
    return nl if nl is not None and np.isfinite(nl) and nl >= 0 else None


def _starts(advice: Advice, report: Any) -> np.ndarray:
    """Start points in user units: the advice's stored coordinates, else the report's rows."""
    if advice.start_points is not None:
        return np.asarray(advice.start_points, dtype=float)
    if report is None:
        raise ValueError(
            f"make_stage needs the report the advice {advice.recommendation.value!r} was made from "
            "(its starts are rows of the report's data)"
        )
    if not hasattr(report, "X"):
        raise TypeError(f"report must be the TopologyReport the advice was made from, got {type(report).__name__}")
    X = np.asarray(report.X, dtype=float)
    bad = [
        s
        for s in advice.starts
        if isinstance(s, (bool, np.bool_)) or not isinstance(s, (int, np.integer)) or not 0 <= s < X.shape[0]
    ]
    if bad:
        raise ValueError(f"advice.starts {bad} are not rows of the report's data (integers 0 to {X.shape[0] - 1})")
    return X[list(advice.starts)]


def make_stage(
    advice: Advice,
    *,
    archive: Any,
    space: SearchSpace | Any,
    maximize: bool,
    report: Any = None,
    seed: int | None = None,
    **options: Any,
) -> GradientAscent | MultistartGradientAscent | RidgelineExtrapolation:
    """Build the stage that carries out ``advice``, seeded with and writing into ``archive``.

    ``gradient-ascent`` gives a :class:`GradientAscent` from ``advice.starts[0]``;
    ``multistart-gradient-ascent`` a :class:`MultistartGradientAscent` from every
    start; ``ridgeline-extrapolation`` a :class:`RidgelineExtrapolation` from
    ``advice.starts[0]`` along ``advice.direction``. The noise level is the one
    the advice was decided with (``advice.figures["noise_level"]``), else the
    report's. The start points are ``advice.start_points`` (user units) when set,
    else the rows ``advice.starts`` of ``report``. New records get ``source`` = the
    recommendation's value.

    Args:
        advice: from :func:`tao_opt.decisions.recommend` or ``TopologyMonitor.last_advice``.
        archive: the run's archive.
        space: the search space.
        maximize: the sense of the objective.
        report: the report the advice was made from (needed when the advice
            does not carry its start coordinates).
        seed: seed of the stage's random generator.
        **options: passed to the stage's constructor (e.g. ``max_evaluations``).

    Raises:
        ValueError: the advice is ``continue-ga`` (nothing to carry out: keep
            running the GA) or ``expand-bounds`` (nothing tao-opt can do inside
            this box: widen the bounds and resume), or it has no start point, or
            its ``starts`` are not rows of ``report``'s data.
        TypeError: ``advice`` is not an :class:`Advice`, or ``report`` is not a report.
    """
    if not isinstance(advice, Advice):
        raise TypeError(
            f"advice must be an Advice (from recommend() or monitor.last_advice), got {type(advice).__name__}"
        )
    space = as_space(space)
    rec = advice.recommendation
    if rec == Recommendation.CONTINUE_GA:
        raise ValueError(
            "the advice is 'continue-ga': there is no follow-up stage to carry out; keep running the GA "
            f"({advice.text})"
        )
    if rec == Recommendation.EXPAND_BOUNDS:
        raise ValueError(
            "the advice is 'expand-bounds': no stage can carry it out inside this search box; widen the "
            f"bounds in the outward direction and resume ({advice.text})"
        )
    if not advice.starts and advice.start_points is None:
        raise ValueError(f"the advice {rec.value!r} names no start point")
    noise = _noise_level(advice, report)
    starts = _starts(advice, report)
    common = dict(archive=archive, space=space, maximize=maximize, noise_level=noise, seed=seed)
    options.setdefault("source", rec.value)
    logger.info("follow-up stage %s from %d start(s), N_L = %s", rec.value, len(starts), noise)
    if rec == Recommendation.GRADIENT_ASCENT:
        return GradientAscent(starts[0], **common, **options)
    if rec == Recommendation.MULTISTART:
        return MultistartGradientAscent(starts, **common, **options)
    if rec == Recommendation.RIDGELINE:
        if advice.direction is None:
            raise ValueError("the advice 'ridgeline-extrapolation' has no direction e*")
        return RidgelineExtrapolation(starts[0], advice.direction, **common, **options)
    raise ValueError(f"unknown recommendation {rec!r}")  # pragma: no cover
