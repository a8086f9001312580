"""The ask/tell genetic algorithm at the core of tao-opt."""

from __future__ import annotations

import dataclasses
import logging
import os
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable, Iterable, Mapping, Sequence

import numpy as np
from deap import tools

from tao_opt.archive import Archive, Record
from tao_opt.candidate import BestPoint, Candidate
from tao_opt.decisions import Advice, Recommendation, recommend
from tao_opt.diagnostics import GenerationDiagnostics
from tao_opt.evaluation import MAX_OBJECTIVE_MAGNITUDE, as_objective_value
from tao_opt.ga import operators as ops
from tao_opt.ga.replacement import FailureReplacement
from tao_opt.ga.strategies import GA_SOURCE, GA_TOLD, GAMode, GAState, Strategy, make_strategy
from tao_opt.monitor import TopologyMonitor, own_monitor_conflict
from tao_opt.pipeline import (
    REPLICATE_SOURCE,
    ExpandBounds,
    Phase,
    Pipeline,
    as_expand_bounds,
    start_points,
)
from tao_opt.profile import settings_for
from tao_opt.runcore import (
    as_evaluated,
    batch_pairs,
    best_point,
    best_point_near,
    candidate_id,
    check_settings,
    coerce_value,
    generation_row,
    is_batch,
)
from tao_opt.space import SearchSpace, as_space
from tao_opt.stages.factory import make_stage
from tao_opt.stopping.base import StopDecision, StopRule, check_rules
from tao_opt.stopping.defaults import default_stop_rules
from tao_opt.stopping.rows import row_value
from tao_opt.validation import check_flag, check_int, check_noise_level, check_number

if TYPE_CHECKING:
    from tao_opt.report import TopologyReport

__all__ = ["TAOptimizer", "default_stop_rules", "GA_SOURCE", "STEADY_STATE_MAX_ASK"]

logger = logging.getLogger("tao_opt.ga")

_STATE_KEY = "ga_state"
_SETTINGS_KEY = "ga_settings"
_MODES = tuple(m.value for m in GAMode)
_SELECTIONS = ("best", "tournament")
_INITIALS = ("lhs", "uniform")


class _DefaultMonitor:
    """The ``monitor`` default: a :class:`~tao_opt.monitor.TopologyMonitor` with the run's profile."""

    def __repr__(self) -> str:
        return "<default TopologyMonitor>"


_DEFAULT: Any = _DefaultMonitor()
_DEDUP_TRIES = 10
#: a box with a bound beyond this (user units) runs the default operators in the unit box: their sums overflow
_HUGE_BOUND = float(np.finfo(float).max) / 16
#: Settings added after archives were first written, with the value older archives had.
_SETTINGS_BEFORE = {"profile": "default"}
#: Settings added later whose value older archives cannot tell (the level their own monitor used): not compared there.
_UNKNOWN_BEFORE = ("noise_level",)
_GA_TOLD = GA_TOLD
#: The most candidates one steady-state ``ask(n)`` hands out.
STEADY_STATE_MAX_ASK = 10_000


def _default_monitor(profile: str = "default", noise_level: float | None = None) -> Any:
    return TopologyMonitor(profile=profile, noise_level=noise_level)


def _failed_value(value: Any) -> str:
    """The failure reason of a told value that is no objective value."""
    return f"objective value was {value!r} (None, NaN, infinite or beyond +-{MAX_OBJECTIVE_MAGNITUDE:g})"


class TAOptimizer:
    """A DEAP-based single-objective genetic algorithm with an ask/tell interface, run to the final answer.

    The archive of every evaluation is analysed after each completed generation
    (when a monitor is set, the default), and the stop rules read those
    diagnostics. A plain ``while not opt.stop(): ...`` loop goes through every
    phase (:mod:`tao_opt.pipeline`): the GA until its rules say it is done, the
    recommended stage (gradient ascent, multistart, ridgeline extrapolation;
    back to the GA when a stage hands back), a widening of the box when
    ``expand_bounds`` allows it, a noise-aware confirmation, and the final
    answer (:attr:`best`); :attr:`phase` tells where the run is.

    Variation uses DEAP's bounded simulated-binary crossover
    (``cxSimulatedBinaryBounded``) and bounded polynomial mutation
    (``mutPolynomialBounded``), in user units (both are scale invariant).
    Survivor selection is elitist (mu + lambda): with ``selection="best"`` the
    ``population_size`` fittest of parents and offspring survive, which is what
    NSGA-II's ranking reduces to with one objective (the paper's GA); with
    ``selection="tournament"`` DEAP's tournament selection picks the survivors
    and the best individual always survives. Mating partners are paired at
    random (DEAP's ``varAnd`` scheme).

    Args:
        bounds: ``[(lo, hi), ...]`` per parameter, a mapping ``name -> (lo, hi)``,
            or a :class:`~tao_opt.space.SearchSpace`.
        names: parameter names (default ``x0, x1, ...``).
        max_evaluations: the run's total budget of told results (GA, replicates,
            follow-up stage and confirmation together; prior data aside), or None.
            Never exceeded: a generation it cuts short is completed with the
            results told, and the run ends with the best answer so far. A run
            resumed before its end takes a new budget; a run its budget ended
            refuses a larger one (ValueError).
        expand_bounds: what to do with an ``expand-bounds`` verdict: False/None
            (default) recommend only (the run ends with it among its reasons),
            True or an :class:`~tao_opt.pipeline.ExpandBounds` (how far, how
            often): widen the box and go on with the GA. The archive keeps the
            box it was created with; ``space`` is the current box.
        follow_up: True (default) to carry out the recommended stage when the
            GA is done; False ends the run with the GA (for manual control with
            :meth:`next_stage`).
        population_size: mu, the parents kept per generation (default 50).
        offspring_size: lambda, candidates per generation after the first
            (default ``population_size``). The first generation has
            ``population_size`` candidates.
        seed: seed of the optimizer's own random stream (default: drawn from the
            OS and stored in the archive, so that a resume continues the stream).
        maximize: True to maximise the objective (default), False to minimise.
        archive: an :class:`~tao_opt.archive.Archive`, or a path to a SQLite file
            (created, or resumed when it exists), or None for an in-memory archive.
        mode: ``"generational"`` (default): ``ask`` hands out one generation at a
            time and returns ``[]`` while the generation waits for results.
            ``"steady-state"``: ``ask`` always returns candidates (after a resume,
            those asked before it and never told go out again first, alone); each told result
            joins the population (the ``population_size`` best evaluated so far,
            i.e. replace-worst), new candidates are bred from parents picked by
            tournament of ``tournament_size``, and a "generation" is counted (and
            analysed) every ``population_size`` results. For asynchronous runs.
        initial: ``"lhs"`` (Latin hypercube, default) or ``"uniform"``.
        crossover_prob: probability that a pair is crossed (default 0.9).
        crossover_eta: SBX distribution index (default 15, pymoo's default).
        mutation_eta: polynomial-mutation distribution index (default 20).
        mutation_prob: per-parameter mutation probability (default ``1/N``).
        selection: ``"best"`` (default) or ``"tournament"`` (survivor selection).
        tournament_size: tournament size (default 2).
        max_replacements: failed candidates replaced by fresh ones per
            generation (default ``population_size``); later failures are not
            replaced and the generation completes without them.
        stop_rules: the rules :meth:`stop` asks (default :func:`default_stop_rules`).
        monitor: the per-generation analysis (default a
            :class:`tao_opt.monitor.TopologyMonitor`; None disables it).
        profile: ``"default"`` or ``"paper"``: the default monitor's analysis
            settings (:mod:`tao_opt.profile`); stored and checked on resume.
        noise_level: the objective's noise level N_L when you know it (objective units: the
            mean absolute difference of two evaluations of one design; 0 declares the objective
            deterministic, so that a relative tolerance on the values replaces the noise), given
            to the default monitor instead of its estimate from the data; None (default):
            estimated. Stored and checked on resume (as the level the monitor decides with, so
            ``monitor=TopologyMonitor(noise_level=x)`` resumes as ``noise_level=x``).
        mate, mutate, select: your own DEAP toolbox operators (DEAP signatures:
            ``mate(ind1, ind2)``, ``mutate(ind)``, ``select(individuals, k)``),
            used instead of the defaults. Individuals are lists of floats in user
            units with a DEAP ``fitness``; children are clipped to the bounds.
        duplicate_tol: for a new archive (in memory or a new SQLite file), the distance in normalised
            coordinates below which two points are one (see :class:`Archive`).

    Raises:
        ValueError: invalid bounds or settings (the message names the argument),
            or settings that differ from those stored in a resumed archive (``noise_level``: the
            level the monitor decides with, given here or to your own monitor); ``profile``
            given with your own ``monitor``, or ``noise_level`` with your own ``monitor`` or
            ``monitor=None``.
        TypeError: ``monitor`` is not a TopologyMonitor (an object with ``diagnose``) or None.
    """

    def __init__(
        self,
        bounds: SearchSpace | Sequence[Sequence[float]] | Mapping[str, Sequence[float]],
        *,
        names: Sequence[str] | None = None,
        max_evaluations: int | None = None,
        expand_bounds: bool | ExpandBounds | None = False,
        follow_up: bool = True,
        population_size: int = 50,
        offspring_size: int | None = None,
        seed: int | None = None,
        maximize: bool = True,
        archive: Archive | str | os.PathLike[str] | None = None,
        mode: str = "generational",
        initial: str = "lhs",
        crossover_prob: float = 0.9,
        crossover_eta: float = 15.0,
        mutation_eta: float = 20.0,
        mutation_prob: float | None = None,
        selection: str = "best",
        tournament_size: int = 2,
        max_replacements: int | None = None,
        stop_rules: Iterable[StopRule] | None = None,
        monitor: Any = _DEFAULT,
        profile: str = "default",
        noise_level: float | None = None,
        mate: Callable[..., Any] | None = None,
        mutate: Callable[..., Any] | None = None,
        select: Callable[..., Any] | None = None,
        duplicate_tol: float | None = None,
    ) -> None:
        self.space = as_space(bounds, names)
        self._width0 = self.space.width.copy()
        self.max_evaluations = check_int("max_evaluations", max_evaluations, minimum=1, allow_none=True)
        self.expand_bounds = as_expand_bounds(expand_bounds)
        self.follow_up = check_flag("follow_up", follow_up)
        self._box_lists = (self.space.lower.tolist(), self.space.upper.tolist())  # DEAP operators take lists
        self.maximize = check_flag("maximize", maximize)
        self.population_size = check_int("population_size", population_size, minimum=2)
        self.offspring_size = (
            check_int("offspring_size", offspring_size, minimum=1)
            if offspring_size is not None
            else self.population_size
        )
        self.mode = _check_choice("mode", mode, _MODES)
        self.initial = _check_choice("initial", initial, _INITIALS)
        self.selection = _check_choice("selection", selection, _SELECTIONS)
        self.crossover_prob = _check_probability("crossover_prob", crossover_prob)
        self.crossover_eta = check_number("crossover_eta", crossover_eta, minimum=0, strict=True)
        self.mutation_eta = check_number("mutation_eta", mutation_eta, minimum=0, strict=True)
        self.mutation_prob = (
            _check_probability("mutation_prob", mutation_prob) if mutation_prob is not None else 1.0 / self.space.dim
        )
        self.tournament_size = check_int("tournament_size", tournament_size, minimum=2)
        self.max_replacements = (
            check_int("max_replacements", max_replacements, minimum=0)
            if max_replacements is not None
            else self.population_size
        )
        for name, op in (("mate", mate), ("mutate", mutate), ("select", select)):
            if op is not None and not callable(op):
                raise ValueError(f"{name} must be callable (a DEAP toolbox operator), got {op!r}")
        self._user_ops = {"mate": mate, "mutate": mutate, "select": select}
        self.stop_rules: list[StopRule] = list(stop_rules) if stop_rules is not None else default_stop_rules()
        for rule in self.stop_rules:
            if not isinstance(rule, StopRule):
                raise ValueError(f"stop_rules must hold StopRule objects, got {rule!r}")
        self.profile = settings_for(profile).profile.value  # ValueError naming profile
        if monitor is not _DEFAULT and monitor is not None and profile != "default":
            raise own_monitor_conflict("profile", profile, monitor)
        self.noise_level = check_noise_level(noise_level)
        if monitor is not _DEFAULT and self.noise_level is not None:
            raise own_monitor_conflict("noise_level", self.noise_level, monitor)
        if monitor is not _DEFAULT and monitor is not None and not callable(getattr(monitor, "diagnose", None)):
            raise TypeError(f"monitor must be a TopologyMonitor (or None), got {type(monitor).__name__} {monitor!r}")
        self.monitor = _default_monitor(self.profile, self.noise_level) if monitor is _DEFAULT else monitor

        self.archive = _open_archive(archive, duplicate_tol)
        self.archive.bind_space(self.space)
        self.seed = self._check_settings(seed)
        self._rng = ops.OwnRandom(self.seed)
        self._replacement = FailureReplacement(self.seed, self.max_replacements)
        self._state = GAState()
        self._queue: list[int] = []  # pending GA records not yet handed out, in id order
        self._reasked: set[int] = set()  # steady-state: asked before a resume, not told
        self._open: set[int] = set()  # pending GA records of the current generation
        self._population: list[ops.Individual] = []
        self._children: dict[int, ops.Individual] = {}  # record id -> child of the current generation
        self._n_evaluations = (
            0  # results told for asked candidates, every source (GA, replicates, stages, confirmations)
        )
        self._history: list[GenerationDiagnostics] = []
        self._strategy: Strategy = make_strategy(self.mode, self)
        self._pipe = Pipeline(
            self, max_evaluations=self.max_evaluations, expand=self.expand_bounds, follow_up=self.follow_up
        )
        self._load()
        self._pipe.load()

    # ------------------------------------------------------------------ public API

    @property
    def generation(self) -> int:
        """Number of completed GA generations (= index of the generation being evaluated).

        Generations are numbered from 0 everywhere (``Candidate.generation``,
        the history rows' ``generation``, log messages): generation 0 is the
        initial sample, and ``generation == 3`` means generations 0, 1, 2 are complete.
        """
        return self._state.generation

    @property
    def n_evaluations(self) -> int:
        """Results told (successful or failed) for candidates this run asked, every phase included
        (GA, replicates, stages, confirmations); prior data does not count."""
        return self._n_evaluations

    @property
    def phase(self) -> Phase:
        """Where the run is: :class:`~tao_opt.pipeline.Phase` ``GA``, ``STAGE``, ``CONFIRM`` or ``DONE``
        (as of the last :meth:`ask`, :meth:`tell` or :meth:`stop`)."""
        return self._pipe.phase

    @property
    def stage(self) -> Any:
        """The follow-up stage being carried out in phase ``STAGE`` (else None)."""
        return self._pipe.stage

    @property
    def history(self) -> list[GenerationDiagnostics]:
        """One :class:`~tao_opt.diagnostics.GenerationDiagnostics` per completed generation (stored in the archive)."""
        return list(self._history)

    @property
    def best_values(self) -> list[float]:
        """Best cleaned value after each completed generation (user's sign)."""
        return [v for row in self._history if (v := row_value(row, "best_value")) is not None]

    @property
    def pending(self) -> list[Candidate]:
        """Candidates handed out by :meth:`ask` that wait for a result (every phase)."""
        records = (
            self.archive.record(i) for i in sorted(self._open | self._strategy.waiting() | self._pipe.outstanding())
        )
        return [_candidate(r) for r in records if r.ask_time is not None and r.status == "pending"]

    @property
    def best(self) -> BestPoint | None:
        """The answer: in phase ``DONE`` the final answer of the whole run; before, the best cleaned
        point of the archive (mean of repeated evaluations), or the stage's best during a stage.
        None before any result."""
        pipe = self._pipe
        if pipe.phase == Phase.DONE:
            return pipe.final
        if pipe.phase == Phase.STAGE and pipe.stage is not None:
            found = pipe.stage.best
            if found is not None:
                return found
        return best_point(self.archive, self.maximize)

    def ask(self, n: int | None = None) -> list[Candidate]:
        """Hand out candidates to evaluate, in whatever phase the run is.

        Args:
            n: how many at most (default: in the GA's generational mode, all that
                remain of the current generation; in steady-state mode, one; in a
                stage, all its current batch). Never more than what
                ``max_evaluations`` leaves.

        Returns:
            ``Candidate`` objects (``id``, ``x`` in user units, ``generation``).
            The list is empty while every candidate of the current batch has
            been handed out and some wait for results, and once the run is done.

        Raises:
            ValueError: ``n`` is not an integer >= 1, or above
                :data:`STEADY_STATE_MAX_ASK` in steady-state mode (nothing is recorded).
        """
        if n is not None:
            n = check_int("n", n, minimum=1)
            if self.mode == "steady-state" and n > STEADY_STATE_MAX_ASK:
                raise ValueError(f"n must be at most {STEADY_STATE_MAX_ASK} in steady-state mode, got {n}")
        return self._pipe.ask(n)

    def _ga_ask(self, n: int | None) -> list[Candidate]:
        return self._strategy.ask(n)

    def tell(self, candidate: Candidate | int | Iterable[Candidate | int], value: Any = None) -> None:
        """Record the result of one candidate, or of a batch: ``tell(candidates, values)``.

        A batch is any iterable of candidates (or ids) with an iterable of as
        many values. Values follow :func:`tao_opt.evaluation.as_objective_value`
        (Python or numpy real numbers, one-element arrays); None, NaN,
        infinite or beyond 1e150 mark the candidate failed (a GA candidate is then replaced by a
        fresh one, up to ``max_replacements`` per generation). Results may
        arrive in any order; telling a pending candidate that was asked before
        a resume is allowed.

        Raises:
            KeyError: an unknown candidate id.
            ValueError: a candidate told twice, never asked, or created by another
                optimizer; mismatched batch lengths; an integer value too large
                for a float (the message names the candidate).
            TypeError: a value that is not a real number (a bool, a string, a
                timedelta...), or a candidate that is neither a Candidate nor an id.
            In every case the archive is left unchanged (a batch is all or nothing).
        """
        if not is_batch(candidate):  # one result, the common case: one write, one commit, no outer transaction
            record = self._record_of(candidate)
            if record.source not in _GA_TOLD:
                self._tell_other([(record, value)])
                return
            record = self._check_told(record)
            number = coerce_value(value, record.id)
            if number is not None:
                self._record_result(record, number, None)
                self._advance()
                return
            checked: list[tuple[int, float | None, str | None]] = [(record.id, None, _failed_value(value))]
        else:
            candidates = list(candidate)
            pairs = batch_pairs(candidates, value)
            records = [self._record_of(c) for c in candidates]
            if any(r.source not in _GA_TOLD for r in records):
                self._tell_other(list(zip(records, (v for _, v in pairs))))
                return
            checked = self._check_results(pairs)
        with self.archive.transaction():  # a batch, or a failure with its replacement: all or nothing
            for record_id, number, reason in checked:
                self._record_result(self.archive.record(record_id), number, reason)
        self._advance()

    def _tell_other(self, items: list[tuple[Record, Any]], failure: str | None = None) -> None:
        """Results that involve a stage's or a confirmation's candidates (checked whole, then written)."""
        checked = []
        for record, value in items:
            if record.source in _GA_TOLD:
                record = self._check_told(record)
            elif record.status != "pending" or not self._pipe.owns(record):
                self._refuse(record)
            number = None if failure is not None else coerce_value(value, record.id)
            checked.append((record, number, failure or (None if number is not None else _failed_value(value))))
        with self.archive.transaction():
            for record, number, reason in checked:
                if record.source in _GA_TOLD:
                    self._record_result(record, number, reason)
                else:
                    self._pipe.tell(record, number, reason)
        self._advance()

    def _refuse(self, record: Record) -> None:
        if record.status != "pending":
            told = f"value {record.value!r}" if record.status == "evaluated" else f"failure {record.reason!r}"
            raise ValueError(f"candidate {record.id} was already told ({record.status}, {told})")
        raise ValueError(
            f"candidate {record.id} was created by {record.source!r}, and is not a candidate this optimizer waits for"
        )

    def tell_failure(self, candidate: Candidate | int, reason: str) -> None:
        """Mark a candidate failed (the solver crashed, did not converge...) with the reason.

        The candidate never enters selection or analysis; a GA candidate is
        replaced as :meth:`tell` describes. Raises as :meth:`tell`; ``TypeError``
        when ``reason`` is not a string.
        """
        if not isinstance(reason, str):
            raise TypeError(f"reason must be a string, got {type(reason).__name__} {reason!r}")
        record = self._record_of(candidate)
        if record.source not in _GA_TOLD:
            self._tell_other([(record, None)], failure=str(reason) or "failed")
            return
        record = self._check_told(record)
        with self.archive.transaction():
            self._record_result(record, None, str(reason) or "failed")
        self._advance()

    def tell_prior(self, X: Any, values: Iterable[Any], *, source: str = "prior") -> list[int]:
        """Add evaluations of points that were never asked (a DOE table, an earlier run).

        They join the archive (``source``), the analysis and the next selection;
        they do not count against ``n_evaluations`` or ``max_evaluations``.
        Non-finite values are recorded as failed.

        Returns:
            The new record ids, one per point in the order given (failed ones included).

        Raises:
            ValueError: wrong number of coordinates, points outside the bounds,
                a number of values that does not match, an integer value too
                large for a float (the message names its index).
            TypeError: ``values`` is not a sequence, or a value that is not a real number
                (the message names its index).
        """
        points = self.space.check_points(X, argument="X", inside=True)
        if isinstance(values, (str, bytes)) or not isinstance(values, Iterable) or getattr(values, "ndim", 1) == 0:
            raise TypeError(
                f"values must be a sequence of numbers, one per point, got {type(values).__name__} {values!r}"
            )
        values = list(values)
        if len(values) != len(points):
            raise ValueError(f"tell_prior needs one value per point: {len(points)} points, {len(values)} values")
        numbers = [as_prior_value(v, i) for i, v in enumerate(values)]
        ids: list[int] = [0] * len(numbers)
        with self.archive.transaction():
            ok = [i for i, v in enumerate(numbers) if v is not None]
            evaluated = (
                self.archive.add_evaluated(points[ok], [numbers[i] for i in ok], generation=-1, source=source)
                if ok
                else []
            )
            for i, rid in zip(ok, evaluated):
                ids[i] = rid
            for i in (i for i, v in enumerate(numbers) if v is None):
                (ids[i],) = self.archive.add_candidates(points[i : i + 1], -1, source=source)
                self.archive.set_failed(ids[i], _failed_value(values[i]).replace("objective value", "prior value"))
        return ids

    def stop(self) -> StopDecision:
        """Falsy while the run goes on (GA, stage or confirmation); truthy once it is done.

        The decision carries every phase's reasons with their figures (each
        reason's ``figures["phase"]`` names the phase it ended), the last being
        ``"final-answer"``, e.g. ``[r.message for r in opt.stop().reasons]``.
        """
        return self._pipe.decision()

    def _ga_decision(self) -> StopDecision:
        """What the GA's own stop rules say (the GA phase ends when it is truthy)."""
        return check_rules(self.stop_rules, self)

    @property
    def recommendation(self) -> Advice:
        """What to do next (a :class:`tao_opt.decisions.Advice`), from the latest analysis.

        Uses the monitor's last verdict when there is one (after a resume, the
        verdict stored with the last generation's row, as the run's own phases use it),
        otherwise analyses the archive now.

        Raises:
            ValueError: without a monitor, an archive the analysis cannot take
                (fewer than N + 2 distinct points).
        """
        advice = self._advice()
        if advice is not None:
            return advice
        return recommend(self.analyze(levels=0))

    def analyze(self, **options: Any) -> TopologyReport:
        """The topological report of the archive (``tao_opt.analyze`` with this run's bounds and sense)."""
        options.setdefault("bounds", self.space)
        return self.archive.analyze(maximize=self.maximize, **options)

    def next_stage(self, **options: Any) -> Any:
        """The follow-up stage the recommendation names, as an ask/tell optimizer, for manual control.

        It is seeded with this run's archive and writes into it. Options are
        passed to :func:`tao_opt.stages.make_stage`. (A plain ``ask``/``tell``
        loop needs no call: the run carries out the stage itself.)

        Returns:
            The stage, or None when the recommendation names nothing to carry
            out in this box: ``continue-ga`` (keep running the GA) and
            ``expand-bounds`` (widen the bounds, or give ``expand_bounds=``);
            the reason is logged at INFO.

        Raises:
            ValueError: the archive holds no evaluated point yet (nothing to analyse).
        """
        if self.archive.n_evaluated == 0:
            raise ValueError("next_stage() needs evaluated points: tell some results first (the archive holds none)")
        report = self.analyze(levels=0, noise_multiples=(getattr(self.monitor, "noise_multiple", 2.0),))
        advice = self.recommendation if getattr(self.monitor, "last_advice", None) is not None else recommend(report)
        if advice.recommendation in (Recommendation.CONTINUE_GA, Recommendation.EXPAND_BOUNDS):
            logger.info("next_stage: no stage to carry out: %s", advice.text)
            return None
        return make_stage(
            advice,
            archive=self.archive,
            space=self.space,
            maximize=self.maximize,
            report=report,
            seed=self.seed,
            **options,
        )

    def _advice(self) -> Advice | None:
        """The verdict the GA phase ends on: the monitor's last advice (after a resume, the one stored
        with the last row; recomputed from the archive, on the same data the last row was made from,
        for an archive that stored none); None without a monitor."""
        if self.monitor is None:
            return None
        advice = getattr(self.monitor, "last_advice", None)
        if advice is None:
            # the raw rows, as generation_row gives them: the cleaned points hold no repeat, so the noise
            # level measured from the repeats (the monitor's replicates) would be missing
            X, y = self.archive.evaluated_arrays()
            if y.size == 0:
                return None
            saved = _monitor_state(self.monitor)  # the analysis again must not move the monitor's warm start
            try:
                self.monitor.diagnose(
                    X, y, space=self.space, maximize=self.maximize, generation=max(0, self.generation - 1)
                )
            except (ArithmeticError, np.linalg.LinAlgError) as exc:  # as in generation_row: no verdict
                logger.warning("the topological analysis failed (%s: %s); no recommendation", type(exc).__name__, exc)
                return None
            finally:
                _restore_monitor(self.monitor, saved)
            advice = getattr(self.monitor, "last_advice", None)  # a monitor of the user's may keep none
        if advice is not None and advice.recommendation.value != "continue-ga" and start_points(advice) is None:
            advice = _with_starts(advice, self.archive, self.maximize)
        return advice

    def _set_box(self, lower: np.ndarray, upper: np.ndarray) -> None:
        """Widen the search box (an expansion of the bounds); the archive keeps its original space."""
        self.space = SearchSpace.from_bounds(np.column_stack([lower, upper]).tolist(), names=list(self.space.names))
        self._box_lists = (self.space.lower.tolist(), self.space.upper.tolist())

    def _ga_idle(self) -> bool:
        """The GA is between generations, with no candidate of its own out."""
        return self._strategy.idle()

    def _ga_partial(self) -> bool:
        """The current generation has results but is not complete (the budget ended it)."""
        return self._strategy.partial()

    def _ga_force_complete(self) -> None:
        """Complete the current generation with what was told (the budget ends the run)."""
        self._open.clear()
        self._queue.clear()
        self._complete_generation()

    def __repr__(self) -> str:
        return (
            f"TAOptimizer(dim={self.space.dim}, population_size={self.population_size}, mode={self.mode!r}, "
            f"phase={self.phase.value!r}, generation={self.generation}, n_evaluations={self.n_evaluations})"
        )

    # ------------------------------------------------------------------ settings and resume

    def _settings(self) -> dict[str, Any]:
        return {
            "space": self.space.to_dict(),
            "maximize": self.maximize,
            "population_size": self.population_size,
            "offspring_size": self.offspring_size,
            "mode": self.mode,
            "initial": self.initial,
            "crossover_prob": self.crossover_prob,
            "crossover_eta": self.crossover_eta,
            "mutation_eta": self.mutation_eta,
            "mutation_prob": self.mutation_prob,
            "selection": self.selection,
            "tournament_size": self.tournament_size,
            "profile": self.profile,
            # the level the monitor decides with, given here or to the user's own monitor (the same run)
            "noise_level": getattr(self.monitor, "noise_level", None),
            "max_replacements": self.max_replacements,
            "duplicate_tol": self.archive.duplicate_tol,
            "operators": {k: _operator_name(op) for k, op in self._user_ops.items()},
        }

    def _check_settings(self, seed: int | None) -> int:
        stored = self.archive.get_meta(_SETTINGS_KEY)
        if seed is not None:
            seed = check_int("seed", seed, minimum=0)
        settings = self._settings()
        if stored is None:
            seed = seed if seed is not None else int.from_bytes(os.urandom(8), "little")
            self.archive.set_meta(_SETTINGS_KEY, {**settings, "seed": seed})
            return seed
        if seed is not None:  # the seed first: a different seed is a different run
            check_settings(stored, {"seed": seed})
        check_settings(stored, settings, defaults=_SETTINGS_BEFORE, unknown_before=_UNKNOWN_BEFORE)
        return int(stored["seed"])

    def _load(self) -> None:
        self._history = [GenerationDiagnostics.from_dict(row) for row in self.archive.history()]
        ga_records = sorted((r for src in _GA_TOLD for r in self.archive.records(source=src)), key=lambda r: r.id)
        self._n_evaluations = sum(1 for r in self.archive.records() if r.status != "pending" and r.ask_time is not None)
        stored = self.archive.get_meta(_STATE_KEY)
        if stored is None:
            return
        stored = dict(stored)
        self._rng.load_json(stored.pop("random"))
        self._state = GAState(**stored)
        _restore_monitor(self.monitor, self._state.monitor)
        _restore_advice(self.monitor, self._state.advice)
        self._strategy.restore(ga_records)
        pending = [r.id for r in ga_records if r.status == "pending"]
        if pending:
            logger.info(
                "resuming at generation %d: %d pending candidates will be asked again", self.generation, len(pending)
            )
        self._advance()

    # ------------------------------------------------------------------ generations

    def _create_generation(self, hand_out: int | None = 0) -> int:
        """Make the candidates of the current generation (lazily, at the first ask).

        ``hand_out`` of them (None: all) are about to be handed out: when nothing
        else waits in the queue they are recorded as asked in the same write,
        and they are the first of the queue. Returns how many were recorded as asked.
        """
        g = self._state.generation
        children: list[ops.Individual] = []
        with self._rng.active() as rand:
            if g == 0:
                xs = self._initial_points(self.population_size)
            elif not self._population:  # every candidate so far failed: sample afresh rather than breed from nothing
                xs = ops.uniform_random(
                    self.offspring_size, self.space.lower, self.space.upper, self._rng.numpy_generator()
                )
            else:
                children, xs = self._offspring(self._population, self.offspring_size, rand)
        replicates = self._replicates(g) if g > 0 and self._history else np.zeros((0, self.space.dim))
        with self.archive.transaction():
            # the monitor's replicates are handed out first, outside the population; they never move the GA's stream
            extra = self.archive.add_candidates(replicates, g, source=REPLICATE_SOURCE) if len(replicates) else []
            asked = 0 if (self._queue or extra) else (len(xs) if hand_out is None else min(hand_out, len(xs)))
            ids = self.archive.add_candidates(xs, g, source=GA_SOURCE, asked=asked)
            self._state.created = True
            self._save_state()
        if extra:
            self._queue.extend(extra)
            self._open.update(extra)
        if self._user_ops["mate"] is None and self._user_ops["mutate"] is None:  # lists of floats equal to xs
            self._children = dict(zip(ids, children))
        self._queue.extend(ids)
        self._open.update(ids)
        return asked

    def _initial_points(self, n: int) -> np.ndarray:
        rng = self._rng.numpy_generator()
        sample = ops.latin_hypercube if self.initial == "lhs" else ops.uniform_random
        return sample(n, self.space.lower, self.space.upper, rng)

    def _advance(self) -> None:
        """Complete the current generation once every one of its candidates is told."""
        if self._strategy.complete():
            self._complete_generation()

    def _complete_generation(self) -> None:
        row = self._diagnose()
        self._state.monitor = _monitor_state(self.monitor)
        self._state.advice = _advice_state(self.monitor)  # committed with the row it was made from
        self._strategy.select()
        self._state.generation += 1
        replicates = self._strategy.replicates_after(row)
        if replicates is not None:  # steady-state: asked before the next children, recorded when asked
            self._state.replicates = [[float(v) for v in x] for x in replicates] or None
        with self.archive.transaction():
            self.archive.append_history(row)
            self._save_state()
        self._history.append(row)
        logger.info(
            "generation %d complete: %d evaluations, best %s",
            row["generation"],
            row["n_evaluations"],
            row.get("best_value"),
        )

    def _diagnose(self) -> GenerationDiagnostics:
        return generation_row(
            self.archive, self.monitor, self.space, self.maximize, self._state.generation, self._n_evaluations
        )

    def _save_state(self) -> None:
        self.archive.set_meta(_STATE_KEY, self._state.to_json(self._rng))

    # ------------------------------------------------------------------ results

    def _check_results(self, pairs: Sequence[tuple[int, Any]]) -> list[tuple[int, float | None, str | None]]:
        checked = []
        for record_id, value in pairs:
            record = self._check_told(self._lookup(record_id))
            number = coerce_value(value, record.id)
            reason = None if number is not None else _failed_value(value)
            checked.append((record.id, number, reason))
        return checked

    def _record_of(self, candidate: Any) -> Record:
        """The record a told candidate (or id) names; a Candidate must carry that record's x.

        Raises:
            KeyError: an unknown id. ValueError: a Candidate whose x is not its record's
            (it came from another optimizer: its value would be stored at another point).
        """
        record = self._lookup(candidate_id(candidate))
        if isinstance(candidate, Candidate) and not np.array_equal(np.asarray(candidate.x, dtype=float), record.x):
            raise ValueError(
                f"candidate {record.id}: its x {np.asarray(candidate.x).tolist()} is not record {record.id}'s "
                f"{record.x.tolist()}: it was created by another optimizer"
            )
        return record

    def _lookup(self, record_id: int) -> Record:
        try:
            return self.archive.record(record_id)
        except KeyError:
            raise KeyError(f"candidate {record_id} is unknown to this optimizer's archive") from None

    def _check_told(self, record: Record) -> Record:
        """``record`` when it is a GA (or replicate) candidate waiting for its result; else ValueError."""
        if record.source not in _GA_TOLD:
            raise ValueError(f"candidate {record.id} was created by {record.source!r}, not by this optimizer's GA")
        if record.status != "pending":
            self._refuse(record)
        if record.ask_time is None:
            raise ValueError(f"candidate {record.id} was never asked")
        return record

    def _record_result(self, record: Record, value: float | None, reason: str | None) -> None:
        record_id = record.id
        if value is not None:
            self.archive.set_value(record_id, value)
        else:
            self.archive.set_failed(record_id, reason or "failed")
        self._n_evaluations += 1
        self._pipe.handed.discard(record_id)
        self._open.discard(record_id)
        if record_id in self._queue:
            self._queue.remove(record_id)
        self._strategy.fold(record, value)

    def _replace_failed(self) -> None:
        """Add a fresh candidate in place of a failed one of the current generation
        (:class:`~tao_opt.ga.replacement.FailureReplacement`: the limit and the draw)."""
        generation, k = self._state.generation, self._state.replacements
        if not self._replacement.allowed(generation, k):
            return
        xs = self._replacement.draw(generation, k, self._population, self.space, self._offspring)
        (new_id,) = self.archive.add_candidates(xs, self._state.generation, source=GA_SOURCE)
        self._state.replacements += 1
        self._save_state()
        self._queue.append(new_id)
        self._open.add(new_id)

    def _hand_out(self, ids: list[int], mark: bool = True) -> list[Candidate]:
        if not ids:
            return []
        if mark:
            self.archive.mark_asked(ids)
        return [_candidate(self.archive.record(i)) for i in ids]

    def _replicates(self, generation: int, row: Any = None) -> np.ndarray:
        """The points a diagnostics row (default the last) asks to evaluate again (``replicate_x``), user units:
        finite, of the right dimension, inside the box, and none at a point whose evaluation failed."""
        if row is None:
            row = self._history[-1] if self._history else None
        xs = row_value(row, "replicate_x") if row is not None else None
        if not xs:
            return np.zeros((0, self.space.dim))
        try:
            X = self.space.check_points(xs, argument="replicate_x", inside=True)
        except ValueError as exc:
            logger.warning("generation %d: the monitor's replicate request is ignored (%s)", generation, exc)
            return np.zeros((0, self.space.dim))
        failed = [r.x for r in self.archive.records(status="failed")]
        if failed:
            F = np.array(failed)
            tol = 1e-12 * float(np.max(self.space.width))
            X = np.array([x for x in X if not np.any(np.all(np.abs(F - x) <= tol, axis=1))]).reshape(-1, self.space.dim)
        return self._exact_copies(X)

    def _exact_copies(self, X: np.ndarray) -> np.ndarray:
        """Each row of ``X`` that is a cleaned point (within the archive's duplicate distance) replaced by
        that point's evaluated row, bit for bit (:func:`~tao_opt.runcore.as_evaluated`): a replicate asked
        at the cleaned coordinates (a mean, a unit-box round trip) can differ from the evaluated point in
        the last bit, and a noise-free objective then gives a value that differs too, so exact repeats
        never show it."""
        out = np.array(X, dtype=float, copy=True)
        for i, x in enumerate(out):
            point = as_evaluated(self.archive, best_point_near(self.archive, x))
            if point is not None:
                gap = float(np.linalg.norm(self.space.normalize(point.x) - self.space.normalize(x)))
                if gap <= self.archive.duplicate_tol:
                    out[i] = point.x
        return out

    # ------------------------------------------------------------------ operators

    def _offspring(
        self, parents: Sequence[ops.Individual], n: int, rand: Any
    ) -> tuple[list[ops.Individual], np.ndarray]:
        """``n`` children of ``parents``, clipped to the box, none a copy of an evaluated point.

        An expensive evaluation of an exact copy (a child that crossover and
        mutation left unchanged) would be wasted, so such children are mutated
        again (polynomial mutation of every parameter) up to ``_DEDUP_TRIES``
        times. Returns the children (their values set to the clipped rows) and
        their rows ``xs``. Must run inside the optimizer's random stream.
        """
        children = ops.vary(
            parents, n, mate=self._mate, mutate=self._mutate, crossover_prob=self.crossover_prob, rand=rand
        )
        try:
            xs = np.array(children, dtype=float).reshape(len(children), self.space.dim)
        except (TypeError, ValueError):
            raise ValueError(
                f"the mate/mutate operators must return individuals of {self.space.dim} numbers each"
            ) from None
        if not np.isfinite(xs).all():
            raise ValueError("the mate/mutate operators produced a child with a NaN or infinite coordinate")
        xs = self.space.clip(xs)
        copies = self.archive.repeats(xs)
        for _ in range(_DEDUP_TRIES):
            if not copies.any():
                break
            changed = np.flatnonzero(copies)
            for i in changed:
                children[i][:] = xs[i].tolist()  # mutated again from its clipped values (in the box)
                self._default_op(tools.mutPolynomialBounded, [children[i]], self.mutation_eta, 1.0)
            xs = self.space.clip(np.array(children, dtype=float))
            copies = self.archive.repeats(xs, rows=changed)  # the others were checked against the archive already
        for i in np.flatnonzero((xs != np.array(children, dtype=float)).any(axis=1)):
            children[i][:] = xs[i].tolist()
        return children, xs

    def _individuals(self, ids: Iterable[int]) -> list[ops.Individual]:
        records = [r for r in map(self.archive.record, ids) if r.status == "evaluated"]
        if not records:
            return []
        X = np.array([r.x for r in records])
        values = [r.value for r in records if r.value is not None]  # every evaluated record has one
        return ops.make_individuals(X, values, self.maximize, [r.id for r in records])

    def _mate(self, first: ops.Individual, second: ops.Individual) -> Any:
        if self._user_ops["mate"] is not None:
            return self._user_ops["mate"](first, second)
        return self._default_op(tools.cxSimulatedBinaryBounded, [first, second], self.crossover_eta)

    def _mutate(self, individual: ops.Individual) -> Any:
        if self._user_ops["mutate"] is not None:
            return self._user_ops["mutate"](individual)
        return self._default_op(tools.mutPolynomialBounded, [individual], self.mutation_eta, self.mutation_prob)

    def _default_op(self, op: Any, individuals: list[ops.Individual], eta: float, *rest: float) -> Any:
        """DEAP's bounded ``op`` on ``individuals`` (in place), in user units: it is scale invariant. In a box
        whose bounds come near the float range's end (beyond fmax / 16) its sums of two coordinates
        overflow, so there it works in the unit box and the children are mapped back."""
        low, up = self._box_lists
        if max(map(abs, low + up)) <= _HUGE_BOUND:
            return op(*individuals, eta, low, up, *rest)
        lower, width = self.space.lower, self.space.width
        before = [np.asarray(ind, dtype=float) for ind in individuals]
        units = [(x - lower) / width for x in before]
        for ind, u in zip(individuals, units):
            ind[:] = u.tolist()
        out = op(*individuals, eta, [0.0] * len(low), [1.0] * len(low), *rest)
        for ind, x, u in zip(individuals, before, units):
            new = np.asarray(ind, dtype=float)
            mapped = np.clip(lower + new * width, lower, self.space.upper)
            ind[:] = np.where(new == u, x, mapped).tolist()  # a coordinate the operator left keeps its value
        return out


# ---------------------------------------------------------------------- helpers


def _open_archive(archive: Archive | str | os.PathLike[str] | None, duplicate_tol: float | None) -> Archive:
    kwargs: dict[str, Any] = {} if duplicate_tol is None else {"duplicate_tol": duplicate_tol}
    if archive is None:
        return Archive(**kwargs)
    if isinstance(archive, Archive):
        if duplicate_tol is not None and float(duplicate_tol) != archive.duplicate_tol:
            raise ValueError(
                f"duplicate_tol={duplicate_tol!r} differs from the given archive's "
                f"duplicate_tol={archive.duplicate_tol!r}; set it on the Archive"
            )
        return archive
    if isinstance(archive, (str, os.PathLike)):
        return Archive(Path(archive), **kwargs)
    raise ValueError(f"archive must be an Archive, a path to a SQLite file, or None; got {archive!r}")


def as_prior_value(value: Any, index: int) -> float | None:
    """A prior value by the one value rule (:func:`~tao_opt.evaluation.as_objective_value`), errors naming its index."""
    return as_objective_value(value, f"values[{index}]")


def _monitor_state(monitor: Any) -> Any:
    """What the monitor carries from one analysis to the next, as JSON (a resumed run must analyse
    as the uninterrupted one): ``monitor.get_state()`` when it has one, else the default monitor's
    warm start of the depth search (the last barrier vector)."""
    if monitor is None:
        return None
    if callable(getattr(monitor, "get_state", None)):
        return monitor.get_state()
    barrier = getattr(monitor, "_last_barrier", None)
    return None if barrier is None else {"last_barrier": [float(v) for v in np.asarray(barrier).ravel()]}


def _restore_monitor(monitor: Any, state: Any) -> None:
    """The inverse of :func:`_monitor_state`."""
    if monitor is None or state is None:
        return
    if callable(getattr(monitor, "set_state", None)):
        monitor.set_state(state)
    elif isinstance(state, dict) and "last_barrier" in state and hasattr(monitor, "_last_barrier"):
        monitor._last_barrier = np.array(state["last_barrier"], dtype=float)


def _advice_state(monitor: Any) -> Any:
    """The monitor's last advice as JSON (None without one)."""
    advice = getattr(monitor, "last_advice", None)
    return advice.to_dict() if isinstance(advice, Advice) else None


def _restore_advice(monitor: Any, state: Any) -> None:
    """The inverse of :func:`_advice_state`: the verdict of the last row, as the uninterrupted run holds it."""
    if monitor is None or not isinstance(state, dict) or not hasattr(monitor, "last_advice"):
        return
    monitor.last_advice = Advice(
        recommendation=state["recommendation"],
        text=state["text"],
        figures=dict(state["figures"]),
        starts=[int(i) for i in state["starts"]],
        direction=None if state["direction"] is None else np.array(state["direction"], dtype=float),
        start_points=None if state["start_points"] is None else np.array(state["start_points"], dtype=float),
    )


def _candidate(record: Record) -> Candidate:
    return Candidate._trusted(record.id, record.x, record.generation)  # record.x is a read-only array


def _with_starts(advice: Advice, archive: Archive, maximize: bool) -> Advice:
    """``advice`` with the best cleaned point as its start when it carries no start coordinates."""
    best = best_point(archive, maximize)
    if best is None:
        return advice
    return dataclasses.replace(advice, start_points=np.array([best.x], dtype=float))


def _operator_name(op: Callable[..., Any] | None) -> str | None:
    if op is None:
        return None
    func = getattr(op, "func", op)  # functools.partial, as DEAP's toolbox registers
    return f"{getattr(func, '__module__', '?')}.{getattr(func, '__qualname__', repr(func))}"


def _check_choice(name: str, value: Any, choices: Sequence[str]) -> str:
    if value not in choices:
        raise ValueError(f"{name} must be one of {', '.join(map(repr, choices))}; got {value!r}")
    return str(value)


def _check_probability(name: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0.0 <= value <= 1.0:
        raise ValueError(f"{name} must be a probability in [0, 1], got {value!r}")
    return float(value)
