"""The ask/tell bookkeeping every tao-opt optimizer shares (the GA, each stage, the stoppers).

One rule for each of: what a told value may be (:func:`coerce_value`), how a
candidate is named (:func:`candidate_id`), how a batch tell is paired
(:func:`batch_pairs`), which cleaned point is the best (:func:`best_point`), and
whether a resumed archive was written with the same settings (:func:`check_settings`).
"""

from __future__ import annotations

import logging
import math
from typing import Any, Iterable, Mapping, Sequence, TypeGuard

import numpy as np

from tao_opt.archive import Archive
from tao_opt.candidate import BestPoint, Candidate
from tao_opt.diagnostics import GenerationDiagnostics
from tao_opt.evaluation import as_objective_value

logger = logging.getLogger("tao_opt.runcore")

__all__ = [
    "generation_row",
    "coerce_value",
    "candidate_id",
    "is_batch",
    "batch_pairs",
    "best_point",
    "best_point_near",
    "best_point_at",
    "cleaned_row_at",
    "cleaned_rows_at",
    "check_settings",
]


def coerce_value(value: Any, candidate: int | None = None) -> float | None:
    """:func:`tao_opt.evaluation.as_objective_value` with the error message naming ``candidate``."""
    return as_objective_value(value, "objective value" if candidate is None else f"candidate {candidate}: value")


def candidate_id(candidate: Any) -> int:
    """The record id a tell names: a :class:`Candidate` or a (numpy) integer.

    Raises:
        TypeError: anything else (bools included).
    """
    if isinstance(candidate, Candidate):
        return int(candidate.id)
    if isinstance(candidate, (int, np.integer)) and not isinstance(candidate, (bool, np.bool_)):
        return int(candidate)
    raise TypeError(f"tell takes a Candidate or its integer id, got {type(candidate).__name__} {candidate!r}")


def is_batch(candidate: Any) -> TypeGuard[Iterable[Any]]:
    """Whether a tell's first argument is a batch: any iterable that is not a Candidate, a number or a string."""
    return not isinstance(candidate, (Candidate, int, np.integer, str, bytes)) and isinstance(candidate, Iterable)


def batch_pairs(candidates: Iterable[Any], values: Any) -> list[tuple[int, Any]]:
    """Pair a batch of candidates (any iterable) with its values (any iterable of the same length).

    Raises:
        ValueError: the lengths differ, ``values`` is not an iterable, or a
            candidate appears twice.
        TypeError: an element that is not a Candidate or an integer id.
    """
    ids = [candidate_id(c) for c in candidates]
    if isinstance(values, np.ndarray):
        vals = list(values.reshape(-1)) if values.ndim <= 1 else None
    elif isinstance(values, (str, bytes)) or not isinstance(values, Iterable):
        vals = None
    else:
        vals = list(values)
    if vals is None or len(vals) != len(ids):
        got = "no sequence" if vals is None else f"{len(vals)} values"
        raise ValueError(f"tell(candidates, values) needs one value per candidate: got {len(ids)} candidates and {got}")
    seen: set[int] = set()
    for i in ids:
        if i in seen:
            raise ValueError(f"candidate {i} appears twice in one tell")
        seen.add(i)
    return list(zip(ids, vals))


def check_settings(
    stored: Mapping[str, Any],
    given: Mapping[str, Any],
    *,
    defaults: Mapping[str, Any] | None = None,
    unknown_before: Sequence[str] = (),
) -> None:
    """Refuse to resume an archive whose stored settings differ from the given ones.

    Every key of ``given`` is compared (``==``) with the same key of ``stored``
    (the settings the archive was created with); a key missing from ``stored``
    takes its value from ``defaults`` (settings added after older archives were
    written), else None, except the keys of ``unknown_before``: settings whose
    value an older archive cannot tell, compared only when stored. Keys of
    ``stored`` not in ``given`` are not compared.

    Raises:
        ValueError: a setting differs; the message names each differing setting
            (in sorted order) with both values, e.g. ``"maximize=False differs from
            the value stored in the archive being resumed (maximize: stored True,
            given False)"``.
    """
    before = defaults or {}
    compared = [k for k in given if k in stored or k not in unknown_before]
    differ = sorted(k for k in compared if stored.get(k, before.get(k)) != given[k])
    if differ:
        raise ValueError(
            "; ".join(
                f"{k}={given[k]!r} differs from the value stored in the archive being resumed "
                f"({k}: stored {stored.get(k, before.get(k))!r}, given {given[k]!r})"
                for k in differ
            )
        )


def best_point(archive: Archive, maximize: bool) -> BestPoint | None:
    """The best cleaned point of ``archive`` (mean of its repeats), or None before any result."""
    merged = archive.cleaned()
    if merged.y.size == 0:
        return None
    best = int(np.argmax(merged.y) if maximize else np.argmin(merged.y))
    return _point(archive, merged, best)


def _unit(archive: Archive, X: np.ndarray) -> np.ndarray:
    """``X`` (user units) in the archive's normalised coordinates (as given when no space is bound)."""
    X = np.asarray(X, dtype=float)
    return X if archive.space is None else archive.space.normalize(X)


def nearest_cleaned(archive: Archive, x: np.ndarray) -> tuple[int, float] | None:
    """The row of ``archive.cleaned()`` nearest ``x`` (user units) and its distance (normalised units), or None
    before any result."""
    merged = archive.cleaned()
    if merged.y.size == 0:
        return None
    d2 = np.sum((_unit(archive, merged.X) - _unit(archive, x)) ** 2, axis=1)
    i = int(np.argmin(d2))
    return i, math.sqrt(float(d2[i]))


def cleaned_rows_at(archive: Archive, xs: np.ndarray) -> list[int | None]:
    """For each point of ``xs`` (user units, shape ``(k, N)``), the row of ``archive.cleaned()`` it would join,
    or None: the group of an evaluated row within the archive's duplicate tolerance (normalised units). Rows,
    not the groups' means: the cleaning links rows one by one, so a point near any member of a group is a
    repeat of it."""
    merged = archive.cleaned()
    if merged.y.size == 0:
        return [None] * len(xs)
    U = _unit(archive, archive.evaluated_arrays()[0])
    out: list[int | None] = []
    for u in _unit(archive, np.atleast_2d(xs)):
        d2 = np.sum((U - u) ** 2, axis=1)
        i = int(np.argmin(d2))
        out.append(None if math.sqrt(float(d2[i])) > archive.duplicate_tol else int(merged.groups[i]))
    return out


def cleaned_row_at(archive: Archive, x: np.ndarray) -> int | None:
    """:func:`cleaned_rows_at` for one point ``x`` (user units)."""
    return cleaned_rows_at(archive, np.asarray(x, dtype=float)[None, :])[0]


def best_point_at(archive: Archive, x: np.ndarray) -> BestPoint | None:
    """The cleaned point that ``x`` (user units) is (:func:`cleaned_row_at`), or None when it has no evaluation."""
    row = cleaned_row_at(archive, x)
    return None if row is None else _point(archive, archive.cleaned(), row)


def best_point_near(archive: Archive, x: np.ndarray) -> BestPoint | None:
    """The cleaned point of ``archive`` nearest ``x`` (user units, normalised distance), or None."""
    hit = nearest_cleaned(archive, x)
    return None if hit is None else _point(archive, archive.cleaned(), hit[0])


def as_evaluated(archive: Archive, point: BestPoint | None) -> BestPoint | None:
    """``point`` with ``x`` the evaluated row itself when every evaluation merged into it was at one x.

    A cleaned point's x is the mean of its group's rows, and the mean of k equal floats can differ
    from them by an ulp (k = 3, 6, ...). The final answer gives the point that was evaluated. When the
    rows differ and the mean lies farther than the duplicate distance from every one of them (a box a
    few ulps wide, or a chain of merged points), it is the nearest row, with that row's record id; the
    value stays the group's mean.
    """
    if point is None:
        return None
    merged = archive.cleaned()
    X, _ = archive.evaluated_arrays()
    if len(X) != len(merged.groups):
        return point
    # the group of the point's own record (two groups' means may coincide in a box a few ulps wide)
    ids = [r.id for r in archive.records(status="evaluated")]
    if point.id not in ids:
        return point
    group = merged.groups[ids.index(point.id)]
    if not np.array_equal(merged.X[group], np.asarray(point.x, dtype=float)):
        return point
    members = np.flatnonzero(merged.groups == group)
    rows = X[members]
    if (rows == rows[0]).all():
        x = np.array(rows[0], dtype=float)
    else:
        # rows that differ: their mean is the answer, unless rounding put it farther than the duplicate
        # distance from every one of them (a box a few ulps wide): then the nearest evaluated row
        space = archive.space
        U = rows if space is None else space.normalize(rows)
        u = np.asarray(point.x, dtype=float) if space is None else space.normalize(np.asarray(point.x, dtype=float))
        d = np.linalg.norm(U - u, axis=1)
        if d.min() <= archive.duplicate_tol:
            return point
        k = int(np.argmin(d))
        x = np.array(rows[k], dtype=float)
        x.setflags(write=False)
        return BestPoint(x, point.value, point.n_evaluations, int(ids[int(members[k])]))  # that row's own record
    x.setflags(write=False)
    return BestPoint(x, point.value, point.n_evaluations, point.id)


def _point(archive: Archive, merged: Any, i: int) -> BestPoint:
    evaluated_ids = [r.id for r in archive.records(status="evaluated")]
    members = np.flatnonzero(merged.groups == i)
    first_id = evaluated_ids[int(members[0])] if len(evaluated_ids) == len(merged.groups) and members.size else -1
    x = np.array(merged.X[i], dtype=float)
    x.setflags(write=False)
    return BestPoint(x, float(merged.y[i]), int(merged.counts[i]), int(first_id))


def generation_row(
    archive: Archive, monitor: Any, space: Any, maximize: bool, generation: int, n_evaluations: int
) -> GenerationDiagnostics:
    """The diagnostics row of a completed generation (the one row format: the GA's and the stoppers').

    ``generation``, ``n_evaluations``, ``n_points`` (cleaned points), ``n_failed`` (failed records),
    ``best_value`` (user's sign,
    None before any result), then the monitor's fields (``monitor.diagnose``; none when
    ``monitor`` is None or there is no data).
    """
    merged = archive.cleaned()
    row: dict[str, Any] = {
        "generation": int(generation),
        "n_evaluations": int(n_evaluations),
        "n_points": int(merged.y.size),
        "n_failed": int(archive.n_failed),
        "best_value": None,
    }
    if merged.y.size:
        row["best_value"] = float(merged.y.max() if maximize else merged.y.min())
        if monitor is not None:
            X, y = archive.evaluated_arrays()  # raw: the monitor measures the noise from the repeats
            try:
                row.update(monitor.diagnose(X, y, space=space, maximize=maximize, generation=generation))
            except (ArithmeticError, np.linalg.LinAlgError) as exc:  # a numerical failure: no verdict, no stuck run
                for stale in ("last_report", "last_facts", "last_advice"):  # the previous generation's verdict
                    if hasattr(monitor, stale):
                        setattr(monitor, stale, None)
                logger.warning(
                    "generation %d: the topological analysis failed (%s: %s); no verdict for this generation",
                    generation,
                    type(exc).__name__,
                    exc,
                )
    return GenerationDiagnostics.from_dict(row)
