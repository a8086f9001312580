"""Topology-aware stopping for other optimizers: pycma, Optuna, pymoo, or your own loop.

:class:`TopologyStopper` is fed ``(x, value)`` pairs from any optimizer. It keeps
them in a :class:`tao_opt.Archive` (duplicates merged as tao-opt merges them) and
treats every ``batch_size`` pairs, or each explicit :meth:`~TopologyStopper.end_generation`,
as one generation. After each generation it runs the same
:meth:`tao_opt.monitor.TopologyMonitor.diagnose` as :class:`tao_opt.TAOptimizer`
and writes the same history row, so the same stop rule
(:class:`tao_opt.stopping.topology.TopologyConvergence` by default) reads the same
figures: for the same data it gives the same stop decision and the same
recommendation as tao-opt's own run.

The hooks:

* :class:`PycmaCallback`: a pycma ``termination_callback`` (pycma minimises);
* :class:`OptunaCallback`: an Optuna study callback ``(study, trial)`` that
  calls ``study.stop()``;
* :class:`PymooTermination`: a ``pymoo.core.termination.Termination`` (pymoo minimises).

cma, optuna and pymoo are imported only by the hook that needs them.
"""

from __future__ import annotations

import copy
import logging
import os
import threading
from pathlib import Path
from typing import TYPE_CHECKING, Any, Iterable, Mapping, Sequence

import numpy as np

from tao_opt.archive import Archive
from tao_opt.candidate import BestPoint
from tao_opt.decisions import Advice, recommend
from tao_opt.diagnostics import GenerationDiagnostics
from tao_opt.evaluation import as_objective_value, unusable_value_reason
from tao_opt.monitor import TopologyMonitor, own_monitor_conflict
from tao_opt.runcore import best_point, check_settings, generation_row
from tao_opt.space import SearchSpace, as_space
from tao_opt.stopping.base import StopDecision, StopRule, check_rules
from tao_opt.stopping.topology import TopologyConvergence
from tao_opt.validation import check_flag, check_int, check_noise_level

if TYPE_CHECKING:  # pragma: no cover
    from tao_opt.report import TopologyReport

# PymooTermination is importable by name too (built on first access, see the end of the module);
# it is left out of __all__ so that a star import does not import pymoo.
__all__ = ["TopologyStopper", "PycmaCallback", "OptunaCallback", "OBSERVED_SOURCE"]

logger = logging.getLogger("tao_opt.adapters.stoppers")

#: ``source`` of the archive records a stopper creates.
OBSERVED_SOURCE = "observed"
#: Archive metadata key holding the stopper's settings (read by ``tao-opt report``).
SETTINGS_KEY = "stopper_settings"


def _default_monitor(profile: str = "default", noise_level: float | None = None) -> Any:
    # a stopper only watches another optimizer's evaluations: it cannot ask for replicates
    return TopologyMonitor(profile=profile, noise_level=noise_level, replicate_budget=0)


def _default_rules() -> list[StopRule]:
    # the watched optimizer's own points are not concentrated by tao-opt's GA, and no replicates
    # can measure the noise there: the count and the stall of the best value decide (the rule
    # before the basin test), and the watched optimizer finishes the job itself
    return [TopologyConvergence(basin=False, stall=True)]


def _check_batch_size(batch_size: Any) -> int | None:
    if batch_size is None:
        return None
    check_int("batch_size", batch_size, minimum=1, allow_none=True)
    return int(batch_size)


def _check_rules(rule: Any) -> list[StopRule]:
    if rule is None:
        return _default_rules()
    rules = [rule] if isinstance(rule, StopRule) else list(rule) if isinstance(rule, Iterable) else [rule]
    for r in rules:
        if not isinstance(r, StopRule):
            raise ValueError(f"rule must be a StopRule or a sequence of StopRule objects, got {r!r}")
    if not rules:
        raise ValueError("rule must hold at least one StopRule, got an empty sequence")
    return rules


class TopologyStopper:
    """Topology-aware stop decision for any optimizer, fed ``(x, value)`` pairs.

    Satisfies the stop-rule ``RunView`` protocol (``maximize``, ``n_evaluations``,
    ``generation``, ``space``, ``best_values``, ``history``), so any
    :class:`~tao_opt.stopping.base.StopRule` can be asked about it.

    Args:
        bounds: the search box (``[(lo, hi), ...]``, a mapping ``name -> (lo, hi)``
            or a :class:`~tao_opt.SearchSpace`), user units. ``None`` (default):
            no box; distances are normalised by the range of the data seen so far
            (each coordinate's max - min), and the ``expand-bounds``
            recommendation cannot be given.
        names: parameter names (with ``bounds`` given as pairs).
        maximize: True (default) when larger values are better. pycma and pymoo
            minimise: their hooks need ``maximize=False``.
        batch_size: every this many observed pairs complete a generation (the
            analogue of a GA's population size). ``None`` (default): only
            :meth:`end_generation` completes one (the pycma and pymoo hooks call
            it once per iteration of their optimizer).
        monitor: the per-generation analysis (default a new
            :class:`tao_opt.monitor.TopologyMonitor` with ``replicate_budget=0``: a
            stopper cannot ask the watched optimizer for repeated evaluations).
        rule: the stop rule, or a sequence of them (default
            ``[TopologyConvergence(basin=False, stall=True)]``: the count of persistent
            maxima and the stall of the best value, since without replicates the basin
            test has no local noise level to measure against; budgets are left to the
            optimizer being watched).
        archive: an :class:`~tao_opt.Archive`, a path to a SQLite file (created,
            or resumed: its history and counts are read back), or None (in memory).
        duplicate_tol: for a new archive, the distance in normalised coordinates
            below which two points are one (default: the archive's).
        profile: ``"default"`` or ``"paper"``: the default monitor's analysis
            settings (:mod:`tao_opt.profile`).
        noise_level: the objective's noise level N_L when you know it (objective
            units; 0: deterministic), given to the default monitor instead of its
            estimate. A noise-free objective that the watched optimizer never
            evaluates twice cannot show itself: give ``noise_level=0``. None
            (default): estimated from the data.

    Raises:
        ValueError: bad bounds, batch size, rules, noise level or archive (the
            message names the argument), an archive whose stored settings differ
            (``maximize``, and the level the monitor decides with), or ``profile`` or
            ``noise_level`` given with your own ``monitor``.
    """

    def __init__(
        self,
        bounds: SearchSpace | Sequence[Sequence[float]] | Mapping[str, Sequence[float]] | None = None,
        *,
        names: Sequence[str] | None = None,
        maximize: bool = True,
        batch_size: int | None = None,
        monitor: Any = None,
        rule: StopRule | Sequence[StopRule] | None = None,
        archive: Archive | str | os.PathLike[str] | None = None,
        duplicate_tol: float | None = None,
        profile: str = "default",
        noise_level: float | None = None,
    ) -> None:
        self.space: SearchSpace | None = None if bounds is None else as_space(bounds, names)
        if bounds is None and names is not None:
            raise ValueError("names= needs bounds=: without bounds the parameters stay unnamed (x0, x1, ...)")
        self.maximize = check_flag("maximize", maximize)
        self.batch_size = _check_batch_size(batch_size)
        if monitor is not None and profile != "default":
            raise own_monitor_conflict("profile", profile, monitor)
        noise_level = check_noise_level(noise_level)
        if monitor is not None and noise_level is not None:
            raise own_monitor_conflict("noise_level", noise_level, monitor)
        self.monitor = _default_monitor(profile, noise_level) if monitor is None else monitor
        if not callable(getattr(self.monitor, "diagnose", None)):
            raise ValueError(
                f"monitor must have a diagnose(X, y, *, space, maximize, generation) method, got {monitor!r}"
            )
        self.rules = _check_rules(rule)
        self.archive = _open_archive(archive, duplicate_tol)
        if self.space is not None:
            self.archive.bind_space(self.space)
        elif self.archive.space is not None:
            self.space = self.archive.space
        self._check_settings()
        self._lock = threading.RLock()
        self._history: list[GenerationDiagnostics] = [
            GenerationDiagnostics.from_dict(r) for r in self.archive.history()
        ]
        observed = self.archive.records(source=OBSERVED_SOURCE)
        self._n_evaluations = sum(1 for r in observed if r.status != "pending")
        self._in_generation = sum(1 for r in observed if r.generation == self.generation)

    # ------------------------------------------------------------------ RunView

    @property
    def generation(self) -> int:
        """Number of completed generations."""
        return len(self._history)

    @property
    def n_evaluations(self) -> int:
        """Pairs observed (successful or failed)."""
        return self._n_evaluations

    @property
    def history(self) -> list[GenerationDiagnostics]:
        """One diagnostics row per completed generation (the rows TAOptimizer writes)."""
        return list(self._history)

    @property
    def best_values(self) -> list[float]:
        """Best cleaned value after each completed generation (user's sign)."""
        return [row["best_value"] for row in self._history if row.get("best_value") is not None]

    @property
    def n_pending(self) -> int:
        """Pairs observed in the current, not yet completed, generation."""
        return self._in_generation

    # ------------------------------------------------------------------ feeding

    def observe(self, x: Any, value: Any) -> GenerationDiagnostics | None:
        """Record one evaluation ``f(x) = value``.

        Args:
            x: the point, user units, shape ``(N,)``.
            value: its objective value (user's sign); None, NaN, inf or a magnitude
                above 1e150 record a failed evaluation: counted, never analysed.

        Returns:
            The history row of the generation this pair completed (with
            ``batch_size``), else None.

        Raises:
            ValueError: wrong number of coordinates, non-finite coordinates, a point
                outside ``bounds``. TypeError: a value that is not a real number.
        """
        try:
            point = np.asarray(x, dtype=float)
        except (TypeError, ValueError):
            raise ValueError(f"x must be one point of numbers, shape (N,), got {x!r}") from None
        rows = self.observe_batch(point[None, ...], [value])
        return rows[-1] if rows else None

    def observe_batch(self, X: Any, values: Any) -> list[GenerationDiagnostics]:
        """Record several evaluations (a generation of your optimizer, or part of one).

        With ``batch_size``, a generation completes each time ``batch_size`` pairs
        have been observed since the last one (a batch may complete several).

        Args:
            X: points, user units, shape ``(M, N)``.
            values: their values, shape ``(M,)`` (None/NaN/inf/beyond 1e150: failed).

        Returns:
            The history rows of the generations completed, oldest first.

        Raises:
            ValueError: mis-shaped or non-finite points, points outside ``bounds``,
                a number of values that differs from the number of points.
            TypeError: a value that is not a real number.
            Any error of the archive or of the monitor's analysis of a generation the
            batch completes is re-raised.
            Nothing is recorded when an error is raised: the whole batch is undone
            (its records, the history rows of the generations it completed, the
            counts and the monitor's last verdict), so the batch can be given again.
        """
        points, numbers_, raw = self._check_pairs(X, values)
        rows: list[GenerationDiagnostics] = []
        with self._lock:
            saved = (self._n_evaluations, self._in_generation, len(self._history), self._monitor_verdict())
            try:
                with self.archive.transaction():  # an exception undoes every write of the batch
                    start = 0
                    while start < len(points):
                        room = len(points) - start if self.batch_size is None else self.batch_size - self._in_generation
                        chunk = slice(start, start + room)
                        self._record(points[chunk], numbers_[chunk], raw[chunk])
                        start += room
                        if self.batch_size is not None and self._in_generation >= self.batch_size:
                            rows.append(self._complete_generation())
            except BaseException:
                self._n_evaluations, self._in_generation = saved[0], saved[1]
                del self._history[saved[2] :]
                for name, value in saved[3].items():
                    setattr(self.monitor, name, value)
                if rows:
                    logger.warning(
                        "observe_batch: an error undid the whole batch of %d pairs, with the %d generation(s) it "
                        "had completed",
                        len(points),
                        len(rows),
                    )
                raise
        return rows

    def end_generation(self) -> GenerationDiagnostics | None:
        """Complete the current generation now: analyse the data and append its history row.

        Returns:
            The new history row, or None when nothing was observed since the last
            generation (no row is added: an empty generation carries no news).
        """
        with self._lock:
            if self._in_generation == 0:
                logger.debug("end_generation: nothing observed since generation %d; no row added", self.generation)
                return None
            return self._complete_generation()

    # ------------------------------------------------------------------ decisions

    def stop(self) -> StopDecision:
        """Ask every rule (as ``TAOptimizer.stop()``); falsy while the run should go on."""
        return check_rules(self.rules, self)

    @property
    def recommendation(self) -> Advice:
        """What to do next (a :class:`tao_opt.decisions.Advice`), as TAOptimizer gives it.

        The monitor's verdict of the last generation when there is one, otherwise
        the recommendation of an analysis of the data now.

        Raises:
            ValueError: no generation analysed yet and too few points to analyse.
        """
        advice = getattr(self.monitor, "last_advice", None)
        if advice is not None:
            return advice

        return recommend(self.analyze(levels=0))

    @property
    def best(self) -> BestPoint | None:
        """The best cleaned point (mean of repeated evaluations), or None before any value."""
        return best_point(self.archive, self.maximize)

    def analyze(self, **options: Any) -> TopologyReport:
        """The full topological report of the data (``tao_opt.analyze`` with this run's bounds and sense).

        Raises:
            ValueError: too few distinct points (from the analysis).
        """
        return self.archive.analyze(maximize=self.maximize, **options)

    def __repr__(self) -> str:
        dim = "?" if self.archive.dim is None else self.archive.dim
        return (
            f"TopologyStopper(dim={dim}, maximize={self.maximize}, batch_size={self.batch_size}, "
            f"generation={self.generation}, n_evaluations={self.n_evaluations})"
        )

    # ------------------------------------------------------------------ internals

    def _check_settings(self) -> None:
        # the level the monitor decides with (given here or to your own monitor), as TAOptimizer stores it
        settings: dict[str, Any] = {
            "maximize": self.maximize,
            "noise_level": getattr(self.monitor, "noise_level", None),
        }
        stored = self.archive.get_meta(SETTINGS_KEY)
        if stored is None:
            self.archive.set_meta(SETTINGS_KEY, {**settings, "batch_size": self.batch_size})
        else:  # an archive written before the level was stored cannot tell the one its monitor used
            check_settings(stored, settings, unknown_before=("noise_level",))

    def _check_pairs(self, X: Any, values: Any) -> tuple[np.ndarray, list[float | None], list[Any]]:
        """The checked points, their values as numbers (None: a failure) and the values as given."""
        if self.space is not None:
            points = self.space.check_points(X, argument="X", inside=True)
        else:
            try:
                points = np.asarray(X, dtype=float)
            except (TypeError, ValueError):
                raise ValueError(f"X must be points of numbers, shape (M, N), got {type(X).__name__}") from None
            if points.ndim == 1:
                points = points[None, :]  # one point, as SearchSpace.check_points reads it
            dim = self.archive.dim
            if points.ndim != 2 or points.shape[1] < 1 or (dim is not None and points.shape[1] != dim):
                want = f"(M, {dim})" if dim is not None else "(M, N)"
                raise ValueError(f"X must have shape {want}, got shape {np.shape(X)}")
            bad = ~np.isfinite(points)
            if bad.any():
                row, col = np.argwhere(bad)[0]
                raise ValueError(f"X: coordinate {col} of row {row} is {points[row, col]!r}; it must be finite")
        vals = list(np.asarray(values, dtype=object).ravel()) if not np.isscalar(values) else [values]
        if len(vals) != len(points):
            raise ValueError(f"values must hold one value per point: got {len(points)} points and {len(vals)} values")
        return points, [as_objective_value(v, f"values[{i}]") for i, v in enumerate(vals)], vals

    def _monitor_verdict(self) -> dict[str, Any]:
        """The monitor's verdict of the last generation, as :meth:`observe_batch` restores it after an error
        (only what the monitor holds itself: a monitor that hands these on to another object keeps its own)."""
        own = getattr(self.monitor, "__dict__", {})
        return {name: own[name] for name in _MONITOR_VERDICT if name in own}

    def _record(self, points: np.ndarray, values: Sequence[float | None], raw: Sequence[Any]) -> None:
        g = self.generation
        with self.archive.transaction():
            ok = [i for i, v in enumerate(values) if v is not None]
            if ok:
                self.archive.add_evaluated(points[ok], [values[i] for i in ok], generation=g, source=OBSERVED_SOURCE)
            for i, v in enumerate(values):
                if v is None:
                    (rid,) = self.archive.add_candidates(points[i : i + 1], g, source=OBSERVED_SOURCE)
                    self.archive.set_failed(rid, unusable_value_reason(raw[i]))
        self._n_evaluations += len(values)
        self._in_generation += len(values)

    def _complete_generation(self) -> GenerationDiagnostics:
        row = _generation_row(
            self.archive, self.monitor, self.space, self.maximize, self.generation, self._n_evaluations
        )
        self.archive.append_history(row)
        self._history.append(row)
        self._in_generation = 0
        logger.info(
            "generation %d complete: %d evaluations, best %s, recommendation %s",
            row["generation"],
            row["n_evaluations"],
            row.get("best_value"),
            row.get("recommendation"),
        )
        return row


#: The monitor's attributes that hold the verdict of its last analysis (read by ``recommendation``).
_MONITOR_VERDICT = ("last_report", "last_facts", "last_advice", "_last_barrier")


def _generation_row(
    archive: Archive, monitor: Any, space: SearchSpace | None, maximize: bool, generation: int, n_evaluations: int
) -> GenerationDiagnostics:
    return generation_row(archive, monitor, space, maximize, generation, n_evaluations)


def _open_archive(archive: Any, duplicate_tol: float | None) -> Archive:
    kwargs: dict[str, Any] = {} if duplicate_tol is None else {"duplicate_tol": duplicate_tol}
    if archive is None:
        return Archive(**kwargs)
    if isinstance(archive, Archive):
        return archive
    if isinstance(archive, (str, os.PathLike)):
        return Archive(Path(archive), **kwargs)
    raise ValueError(f"archive must be an Archive, a path to a SQLite file, or None; got {archive!r}")


def _finite_box(lower: Any, upper: Any, dim: int) -> list[tuple[float, float]] | None:
    """``[(lo, hi), ...]`` when both bounds are finite for every coordinate, else None."""
    if lower is None or upper is None:
        return None
    try:
        lo = np.broadcast_to(np.asarray(lower, dtype=float), (dim,))
        hi = np.broadcast_to(np.asarray(upper, dtype=float), (dim,))
    except (TypeError, ValueError):
        return None
    if not (np.isfinite(lo).all() and np.isfinite(hi).all() and (hi > lo).all()):
        return None
    return [(float(a), float(b)) for a, b in zip(lo, hi)]


def _make_stopper(
    stopper: TopologyStopper | None,
    options: dict[str, Any],
    *,
    hook: str,
    maximize: bool,
    bounds: Any = None,
    names: Sequence[str] | None = None,
) -> TopologyStopper:
    if stopper is not None:
        if stopper.maximize != maximize:
            sense = "maximises" if maximize else "minimises"
            raise ValueError(
                f"{hook} {sense}: give a TopologyStopper(maximize={maximize}), got maximize={stopper.maximize}"
            )
        return stopper
    options = dict(options)
    if "bounds" not in options and bounds is not None:
        options["bounds"] = bounds
        if names is not None:
            options.setdefault("names", list(names))
    options.setdefault("maximize", maximize)
    if options["maximize"] != maximize:
        raise ValueError(
            f"{hook} {'maximises' if maximize else 'minimises'}: maximize={options['maximize']!r} contradicts it"
        )
    return TopologyStopper(**options)


# ---------------------------------------------------------------------- pycma


class PycmaCallback:
    """A pycma ``termination_callback``: ``CMAEvolutionStrategy(x0, sigma0, {"termination_callback": cb})``.

    pycma calls it from ``es.stop()`` with the strategy. Once per iteration
    (``es.countiter``) it feeds that iteration's solutions and f-values to the
    stopper: the solutions are the phenotypes of ``es.pop_sorted`` (what
    ``es.ask()`` handed out, in bounds; the elitist point pycma may prepend is
    left out), the values are ``es.fit.fit`` (sorted, as told). With
    ``stopper.batch_size`` None each iteration is one generation. It returns
    True (pycma then stops with reason ``"callback"``) when the stopper says stop.

    Args:
        stopper: a :class:`TopologyStopper` with ``maximize=False`` (pycma
            minimises). None: one is made at the first call, with ``bounds``
            from ``es.opts["bounds"]`` when both are finite for every coordinate.
        **stopper_options: for the stopper made here (``batch_size``, ``rule``...).

    Attributes:
        stopper: the stopper (None before the first call when made here).
        decision: the last :class:`~tao_opt.stopping.StopDecision`.

    Raises:
        ValueError: a stopper with ``maximize=True``; both ``stopper`` and options.
    """

    def __init__(self, stopper: TopologyStopper | None = None, **stopper_options: Any) -> None:
        if stopper is not None and stopper_options:
            raise ValueError(f"give either stopper or stopper options, not both (got {sorted(stopper_options)})")
        if stopper is not None:
            _make_stopper(stopper, {}, hook="pycma", maximize=False)
        self.stopper = stopper
        self._options = stopper_options
        self._last_iteration = 0
        self.decision = StopDecision()

    def __call__(self, es: Any) -> bool:
        iteration = int(es.countiter)
        if iteration <= self._last_iteration:
            return bool(self.decision)  # stop() asked again within one iteration
        self._last_iteration = iteration
        if self.stopper is None:
            bounds = es.opts.get("bounds") if hasattr(es.opts, "get") else None
            box = (
                _finite_box(bounds[0], bounds[1], int(es.N))
                if isinstance(bounds, (list, tuple)) and len(bounds) == 2
                else None
            )
            self.stopper = _make_stopper(None, self._options, hook="pycma", maximize=False, bounds=box)
        values = np.asarray(es.fit.fit, dtype=float)
        genotypes = list(es.pop_sorted)[-len(values) :]  # drop the prepended elitist, if any
        X = np.array([es.to_phenotype(g) for g in genotypes], dtype=float)
        self.stopper.observe_batch(X, values)
        if self.stopper.batch_size is None:
            self.stopper.end_generation()
        self.decision = self.stopper.stop()
        if self.decision:
            logger.info("pycma: stop at iteration %d: %s", iteration, self.decision)
        return bool(self.decision)


# ---------------------------------------------------------------------- Optuna


class OptunaCallback:
    """An Optuna study callback: ``study.optimize(objective, callbacks=[OptunaCallback()])``.

    Each finished trial is fed once (a completed trial with its value; a failed
    or pruned one as a failed evaluation: counted, never analysed), in the
    order of the parameters' distributions; at the first call the trials the
    study already holds are fed too (a resumed study). Every ``batch_size``
    trials make a generation; when the stopper says stop, ``study.stop()`` is
    called (Optuna then lets the running trials finish). Thread-safe
    (``n_jobs > 1``).

    Args:
        stopper: a :class:`TopologyStopper` whose ``maximize`` matches the study's
            direction. None: one is made at the first call with ``maximize`` from
            the study's direction and ``bounds`` from the trial's distributions
            (FloatDistribution / IntDistribution ``low``, ``high``; linear units,
            also for ``log=True`` parameters).
        batch_size: trials per generation for the stopper made here (default 10).
        **stopper_options: for the stopper made here.

    Attributes:
        stopper, decision: as :class:`PycmaCallback`.

    Raises:
        ValueError (at the first call): a multi-objective study, a categorical
        parameter, a stopper whose direction differs from the study's.
    """

    def __init__(self, stopper: TopologyStopper | None = None, *, batch_size: int = 10, **stopper_options: Any) -> None:
        if stopper is not None and stopper_options:
            raise ValueError(f"give either stopper or stopper options, not both (got {sorted(stopper_options)})")
        self.stopper = stopper
        self._options = {"batch_size": _check_batch_size(batch_size), **stopper_options}
        self._names: list[str] | None = None
        self._seen: set[int] = set()
        self._lock = threading.Lock()
        self.decision = StopDecision()

    def __call__(self, study: Any, trial: Any) -> None:
        with self._lock:
            if self.stopper is None or self._names is None:
                self._start(study, trial)
                earlier = [t for t in study.get_trials(deepcopy=False) if t.number != trial.number]
                for t in sorted(earlier, key=lambda t: t.number):
                    self._feed(t)
            self._feed(trial)
            self.decision = self.stopper.stop()  # type: ignore[union-attr]
            if self.decision:
                logger.info("optuna: stop after trial %d: %s", trial.number, self.decision)
                study.stop()

    def _start(self, study: Any, trial: Any) -> None:
        import optuna

        if len(study.directions) != 1:
            raise ValueError(f"OptunaCallback needs a single-objective study, got {len(study.directions)} objectives")
        maximize = study.direction == optuna.study.StudyDirection.MAXIMIZE
        names = list(trial.distributions)
        for name, dist in trial.distributions.items():
            if not hasattr(dist, "low"):
                raise ValueError(f"parameter {name!r} has a {type(dist).__name__}: the topology analysis needs numbers")
        if self.stopper is not None and self.stopper.space is not None:
            names = list(self.stopper.space.names)
        bounds = [(float(trial.distributions[n].low), float(trial.distributions[n].high)) for n in names]
        self.stopper = _make_stopper(
            self.stopper,
            self._options,
            hook=f"the study ({study.direction.name.lower()})",
            maximize=maximize,
            bounds=bounds,
            names=names,
        )
        self._names = names

    def _feed(self, trial: Any) -> None:
        import optuna

        state = trial.state
        if trial.number in self._seen or not state.is_finished():
            return
        self._seen.add(trial.number)
        assert self._names is not None and self.stopper is not None
        if any(n not in trial.params for n in self._names):
            logger.debug("optuna: trial %d lacks some of the parameters %s; not fed", trial.number, self._names)
            return
        x = [float(trial.params[n]) for n in self._names]
        value = trial.value if state == optuna.trial.TrialState.COMPLETE else None
        self.stopper.observe(x, value)


# ---------------------------------------------------------------------- pymoo

_PYMOO_CLASS: type | None = None


def _pymoo_class() -> type:
    """Build the Termination subclass at first use (pymoo is imported only then)."""
    global _PYMOO_CLASS
    if _PYMOO_CLASS is not None:
        return _PYMOO_CLASS
    try:
        from pymoo.core.termination import Termination
    except ImportError as exc:  # pragma: no cover - pymoo is in the test extra
        raise ImportError('PymooTermination needs pymoo: pip install "tao-opt[test]" or pip install pymoo') from exc

    class PymooTermination(Termination):  # noqa: D401 - documented below
        __doc__ = _PYMOO_DOC

        def __init__(self, stopper: TopologyStopper | None = None, **stopper_options: Any) -> None:
            super().__init__()
            if stopper is not None and stopper_options:
                raise ValueError(f"give either stopper or stopper options, not both (got {sorted(stopper_options)})")
            if stopper is not None:
                _make_stopper(stopper, {}, hook="pymoo", maximize=False)
            # pymoo's minimize() deep-copies the termination; the copies share this
            # state (the stopper holds an archive, which is not to be copied), so the
            # object you passed sees the stopper and the decision
            self._state: dict[str, Any] = {
                "stopper": stopper,
                "decision": StopDecision(),
                "iteration": None,
                "previous": {},
                "evaluator": None,  # the evaluator whose evaluations are captured
                "captured": [],  # the individuals it evaluated since the last generation
            }
            self._options = stopper_options

        def __deepcopy__(self, memo: dict[int, Any]) -> Any:
            clone = copy.copy(self)
            memo[id(self)] = clone
            return clone

        @property
        def stopper(self) -> TopologyStopper | None:
            """The stopper (None before the first generation when made here)."""
            return self._state["stopper"]

        @property
        def decision(self) -> StopDecision:
            """The last stop decision."""
            return self._state["decision"]

        def _update(self, algorithm: Any) -> float:
            state = self._state
            iteration = int(getattr(algorithm, "n_iter", 0) or 0)
            if iteration == state["iteration"]:
                return 1.0 if state["decision"] else 0.0
            state["iteration"] = iteration
            problem = algorithm.problem
            if int(problem.n_obj) != 1:
                raise ValueError(f"PymooTermination needs a single-objective problem, got n_obj={problem.n_obj}")
            if state["stopper"] is None:
                box = _finite_box(getattr(problem, "xl", None), getattr(problem, "xu", None), int(problem.n_var))
                state["stopper"] = _make_stopper(None, self._options, hook="pymoo", maximize=False, bounds=box)
            stopper = state["stopper"]
            X, values = self._new_evaluations(algorithm)
            if len(X):
                stopper.observe_batch(X, values)
            if stopper.batch_size is None:
                stopper.end_generation()
            state["decision"] = stopper.stop()
            if state["decision"]:
                logger.info("pymoo: stop at generation %d: %s", iteration, state["decision"])
            return 1.0 if state["decision"] else 0.0

        def _new_evaluations(self, algorithm: Any) -> tuple[np.ndarray, list[float | None]]:
            # Every evaluation goes through algorithm.evaluator.eval, which pymoo calls
            # before the first update (the initial population) and then any number of
            # times per iteration (NelderMead and PatternSearch evaluate one point per
            # call, several calls per iteration, and algorithm.off holds only the last).
            # At the first update of an algorithm the initial population is fed
            # (algorithm.off, or its population) and the evaluator's eval is wrapped;
            # from then on every individual it evaluates is fed once, at the next update.
            state = self._state
            evaluator = getattr(algorithm, "evaluator", None)
            if evaluator is not None and state["evaluator"] is evaluator:
                pop: Any = list(state["captured"])
                state["captured"].clear()  # the list the evaluator's wrapper appends to
            else:
                pop = algorithm.off if getattr(algorithm, "off", None) is not None else None
                if pop is None:
                    current = {id(ind): ind for ind in algorithm.pop}
                    pop = [ind for key, ind in current.items() if key not in state["previous"]]
                    state["previous"] = current  # kept alive, so no new individual reuses an id
                if not hasattr(pop, "__len__"):  # one Individual
                    pop = [pop]
                self._capture(evaluator)
            if len(pop) == 0:
                return np.zeros((0, int(algorithm.problem.n_var))), []
            X = np.array([ind.X for ind in pop], dtype=float)
            F = np.array([np.ravel(ind.F)[0] if ind.F is not None else np.nan for ind in pop], dtype=float)
            feasible = np.array([bool(np.all(np.ravel(ind.CV) <= 0)) if ind.CV is not None else True for ind in pop])
            values = [float(f) if ok else None for f, ok in zip(F, feasible)]  # infeasible: counted as failed
            return X, values

        def _capture(self, evaluator: Any) -> None:
            state = self._state
            if not callable(getattr(evaluator, "eval", None)):
                if not state.get("warned"):
                    state["warned"] = True
                    logging.getLogger("tao_opt").warning(
                        "PymooTermination: the algorithm's evaluator %r has no eval method; only algorithm.off "
                        "is fed, so evaluations made between two generations may be missed",
                        evaluator,
                    )
                return
            state["captured"] = []
            evaluator.eval = _CapturingEval(evaluator.eval, evaluator, state["captured"])
            state["evaluator"] = evaluator

    _PYMOO_CLASS = PymooTermination
    return PymooTermination


class _CapturingEval:
    """Stands for a pymoo evaluator's ``eval``: calls it, and appends the individuals it evaluated to ``sink``.

    The individuals evaluated are those pymoo's ``Evaluator.eval`` does not skip: all of them with
    ``skip_already_evaluated=False``, else those lacking one of ``evaluate_values_of``.
    """

    def __init__(self, original: Any, evaluator: Any, sink: list[Any]) -> None:
        self.original, self.evaluator, self.sink = original, evaluator, sink

    def __call__(self, problem: Any, pop: Any, *args: Any, **kwargs: Any) -> Any:
        options = dict(zip(("skip_already_evaluated", "evaluate_values_of"), args))
        options.update({k: kwargs[k] for k in ("skip_already_evaluated", "evaluate_values_of") if k in kwargs})
        skip = options.get("skip_already_evaluated")
        skip = getattr(self.evaluator, "skip_already_evaluated", True) if skip is None else skip
        wanted = options.get("evaluate_values_of")
        wanted = getattr(self.evaluator, "evaluate_values_of", ["F"]) if wanted is None else wanted
        members = [pop] if not hasattr(pop, "__len__") else list(pop)
        todo = [ind for ind in members if not skip or not all(e in getattr(ind, "evaluated", ()) for e in wanted)]
        result = self.original(problem, pop, *args, **kwargs)
        self.sink.extend(ind for ind in todo if getattr(ind, "F", None) is not None)
        return result


_PYMOO_DOC = """A ``pymoo.core.termination.Termination`` that stops on topology (pymoo minimises).

``minimize(problem, algorithm, termination=PymooTermination())``. After each
generation pymoo calls ``update(algorithm)``; every individual evaluated since the
previous call is fed to the stopper once, with its single objective ``F``: the initial
population at the first call (``algorithm.off``), then each individual that
``algorithm.evaluator.eval`` evaluated (the hook wraps that method at the first call),
so algorithms that evaluate several times per generation (NelderMead, PatternSearch
and the other local searches, which evaluate one point at a time) lose none. An
infeasible individual (``CV > 0``) counts as a failed evaluation. With ``stopper.batch_size`` None each pymoo
generation is one topology generation. Combine with a budget through
``pymoo.core.termination.TerminateIfAny(PymooTermination(), get_termination("n_eval", 5000))``.

Args:
    stopper: a :class:`TopologyStopper` with ``maximize=False``. None: one is
        made at the first generation, with ``bounds`` from ``problem.xl``/``xu``
        when finite.
    **stopper_options: for the stopper made here.

Attributes:
    stopper, decision: as :class:`PycmaCallback`.

Raises:
    ImportError: pymoo is not installed (when the class is first used).
    ValueError: a stopper with ``maximize=True``; a multi-objective problem.
"""


def __getattr__(name: str) -> Any:
    # PymooTermination subclasses pymoo's Termination: it is built on first access
    if name == "PymooTermination":
        return _pymoo_class()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
