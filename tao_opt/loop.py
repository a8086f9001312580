"""Convenience loops: ``maximize(func, bounds)`` and ``minimize(func, bounds)``."""

from __future__ import annotations

import logging
from concurrent.futures import Executor, ProcessPoolExecutor
from dataclasses import dataclass, field
from typing import Any, Callable, Iterable, Mapping, Sequence

import numpy as np

from tao_opt.adapters.executors import InlineExecutor
from tao_opt.adapters.runner import run
from tao_opt.archive import Archive
from tao_opt.diagnostics import GenerationDiagnostics
from tao_opt.evaluation import check_picklable
from tao_opt.ga.optimizer import TAOptimizer
from tao_opt.progress import progress_bar
from tao_opt.space import SearchSpace
from tao_opt.stopping import MaxEvaluations, MaxGenerations, StopReason, StopRule
from tao_opt.validation import check_int

__all__ = ["OptimizeResult", "maximize", "minimize", "run_optimizer", "result_of"]

logger = logging.getLogger("tao_opt.loop")


#: ``OptimizeResult.status`` values.
STATUS_CONVERGED = 0  # a topology verdict ended the GA, and its stage (if any) ended on its own test
STATUS_BUDGET = 1  # max_evaluations ended the run
STATUS_LIMIT = (
    2  # another limit of the GA (stagnation, generation limit, failing evaluations) ended it without a verdict
)
STATUS_ACT = 3  # the run holds a recommendation the user must carry out (expand-bounds while expand_bounds is off)
_INFO_RULES = ("final-answer", "expand-bounds-deferred", "hand-back")  # what happened on the way, not an ending
_LIMIT_RULES = ("stagnation", "max-generations", "max-evaluations", "target-value", "evaluations-failing")


@dataclass
class OptimizeResult:
    """What :func:`maximize` / :func:`minimize` return: scipy.optimize's fields beside tao-opt's.

    Attributes:
        x: the final answer of the whole run (GA, stage, confirmation), user units.
        fun: its objective value (the mean of its evaluations), the user's sign
            (scipy's name); ``value`` is the same number.
        nfev: results told during the run, every phase (successful or failed);
            ``n_evaluations`` is the same number.
        nit: completed GA generations (numbered from 0: the last one is ``nit - 1``).
        success: True when the run ended on a convergence verdict (``status == 0``).
        status: 0 converged, 1 the evaluation budget ended it, 2 another limit
            (stagnation, generation limit, evaluations all failing) ended it, 3 its reasons hold a
            recommendation to carry out (``expand-bounds`` with ``expand_bounds`` off;
            the budget's ending, 1, comes first).
        message: one line saying why it ended (and, when the answer was evaluated only once on a
            noisy objective, that it may be a lucky draw to re-evaluate).
        stop_reasons: every phase's reasons, each with its figures (``figures["phase"]``).
        phases: the phases the run went through, in order, a phase the run returned to listed again
            (``"ga"``, ``"stage"``, ``"confirm"``, ``"done"``; e.g. ``["ga", "stage", "ga", "done"]`` after
            a stage handed the run back).
        archive: every evaluation of the run.
        optimizer: the optimizer (its history, phase, archive).
    """

    x: np.ndarray
    fun: float
    nfev: int
    nit: int
    success: bool
    status: int
    message: str
    stop_reasons: list[StopReason]
    phases: list[str]
    archive: Archive
    optimizer: TAOptimizer = field(repr=False)

    @property
    def value(self) -> float:
        """The final answer's value (= ``fun``)."""
        return self.fun

    @property
    def n_evaluations(self) -> int:
        """Results told during the run (= ``nfev``)."""
        return self.nfev

    @property
    def history(self) -> list[GenerationDiagnostics]:
        """Per-generation diagnostics."""
        return self.optimizer.history

    @property
    def recommendation(self) -> Any:
        """The last analysis' recommendation (see :attr:`TAOptimizer.recommendation`)."""
        return self.optimizer.recommendation


def result_of(opt: TAOptimizer) -> OptimizeResult:
    """The :class:`OptimizeResult` of a finished optimizer.

    Raises:
        RuntimeError: no evaluation succeeded (the message gives the first failure's reason).
    """
    best = opt.best
    reasons = list(opt.stop().reasons)
    if best is None:
        failed = opt.archive.records(status="failed")
        first = f"; the first failure: {failed[0].reason}" if failed else ""
        raise RuntimeError(f"no evaluation succeeded in {opt.n_evaluations} attempts{first}")
    rules = [r.rule for r in reasons if r.rule not in _INFO_RULES]
    if "max-evaluations" in rules:
        status = STATUS_BUDGET
    elif "expand-bounds" in rules and opt.expand_bounds is None:  # the advice stands, however the run ended
        status = STATUS_ACT
    elif rules and rules[-1] not in _LIMIT_RULES:  # the run's last deciding reason: a verdict or a stage's own test
        status = STATUS_CONVERGED
    else:
        status = STATUS_LIMIT
    phases: list[str] = []
    for r in reasons:
        phase = r.figures.get("phase")
        if phase and (not phases or phases[-1] != phase):  # a phase returned to is listed again
            phases.append(str(phase))
    ended = [r for r in reasons if r.rule != "final-answer"]
    message = ended[-1].message if ended else "done"
    final = [r for r in reasons if r.rule == "final-answer"]
    if final and final[-1].figures.get("unconfirmed"):
        level = final[-1].figures.get("noise_level")
        message += f"; the answer was evaluated once (noise N_L {level:.3g}): re-evaluate x before relying on it"
    return OptimizeResult(
        best.x,
        best.value,
        opt.n_evaluations,
        opt.generation,
        status == STATUS_CONVERGED,
        status,
        message,
        reasons,
        phases,
        opt.archive,
        opt,
    )


def run_optimizer(
    optimizer: Any, func: Callable[[np.ndarray], Any], *, executor: Executor | None = None, progress: Any = None
) -> None:
    """Drive any ask/tell optimizer until its ``stop()`` is truthy (the one driver: :func:`tao_opt.adapters.run`).

    Each candidate is evaluated with :func:`~tao_opt.evaluation.evaluate_safely`:
    an exception raised by ``func`` marks that candidate failed with the
    exception text as its reason, and the run goes on. Without an ``executor``
    the candidates are evaluated one by one in this thread
    (:class:`~tao_opt.adapters.executors.InlineExecutor`); with one (any
    :class:`concurrent.futures.Executor`), a whole batch is evaluated in
    parallel and results are told as they complete. On ``KeyboardInterrupt`` the
    results already computed are told, the outstanding futures are cancelled,
    and the interrupt propagates; a resume asks the rest again.
    ``progress`` (a :class:`~tao_opt.progress.ProgressBar`) is moved after every result.
    """
    run(
        optimizer,
        func,
        executor=InlineExecutor() if executor is None else executor,
        progress=None if progress is None else progress.tracker(optimizer),
        # steady-state: keep every worker busy (one candidate per free worker), never a whole batch at once
        asynchronous=getattr(optimizer, "mode", None) == "steady-state",
    )


def _optimize(
    func: Callable[[np.ndarray], Any],
    bounds: SearchSpace | Sequence[Sequence[float]] | Mapping[str, Sequence[float]],
    *,
    maximize: bool,
    max_evaluations: int | None,
    stop_rules: Iterable[StopRule] | None,
    executor: Executor | None,
    progress: bool | None,
    optimizer_options: dict[str, Any],
) -> OptimizeResult:
    if not callable(func):
        raise ValueError(f"func must be callable, got {func!r}")
    if "maximize" in optimizer_options:
        raise ValueError("maximize is set by the function called: use tao_opt.maximize or tao_opt.minimize")
    if max_evaluations is not None:
        max_evaluations = check_int("max_evaluations", max_evaluations, minimum=1)
    if progress is not None and not isinstance(progress, bool):
        raise ValueError(f"progress must be True, False or None, got {progress!r}")
    if executor is not None and not isinstance(executor, Executor):
        raise ValueError(f"executor must be a concurrent.futures.Executor, got {executor!r}")
    if isinstance(executor, ProcessPoolExecutor):
        check_picklable(func)
    rules = list(stop_rules) if stop_rules is not None else None
    if (
        rules is not None
        and max_evaluations is None
        and not any(isinstance(r, (MaxEvaluations, MaxGenerations)) for r in rules)
    ):
        raise ValueError(
            f"stop_rules {rules!r} hold no MaxEvaluations or MaxGenerations rule and max_evaluations is None: "
            "the run might never end; give max_evaluations or add such a rule"
        )
    opt = TAOptimizer(bounds, maximize=maximize, stop_rules=rules, max_evaluations=max_evaluations, **optimizer_options)
    with progress_bar(total=max_evaluations, enabled=progress) as bar:
        run_optimizer(opt, func, executor=executor, progress=bar)
        bar.track(opt)
    return result_of(opt)


def maximize(
    func: Callable[[np.ndarray], Any],
    bounds: SearchSpace | Sequence[Sequence[float]] | Mapping[str, Sequence[float]],
    *,
    max_evaluations: int | None = None,
    stop_rules: Iterable[StopRule] | None = None,
    executor: Executor | None = None,
    progress: bool | None = None,
    **optimizer_options: Any,
) -> OptimizeResult:
    """Maximise ``func`` over the box ``bounds`` with a :class:`TAOptimizer`.

    Args:
        func: objective, called with a numpy array of parameters in user units;
            returns a real number (None, NaN, inf or a magnitude above 1e150 mark the
            candidate failed; an exception marks it failed with the exception text).
        bounds: ``[(lo, hi), ...]``, a mapping ``name -> (lo, hi)`` or a SearchSpace.
        max_evaluations: the total evaluation budget of the run (GA, stage and
            confirmation together); never exceeded (a generation the budget
            cuts short is completed with the results told).
        stop_rules: the GA's rules (default :func:`~tao_opt.stopping.default_stop_rules`);
            when they say the GA is done, the recommended stage runs.
        executor: evaluate each generation in parallel with this executor
            (``func`` must then be picklable, e.g. a module-level function).
        progress: a progress bar over evaluations on standard error: None
            (default) shows it when tqdm is installed (the ``progress`` extra)
            and standard error is a terminal, True always (ImportError without
            tqdm), False never.
        **optimizer_options: passed to :class:`TAOptimizer` (``population_size``,
            ``seed``, ``archive``, ``expand_bounds``...).

    Returns:
        An :class:`OptimizeResult` with the final answer of the whole run.
        Run again with the same ``archive`` file, a finished run spends no
        evaluation and returns the same answer.

    Raises:
        ValueError: invalid arguments (also ``stop_rules`` with no MaxEvaluations or
        MaxGenerations rule while ``max_evaluations`` is None: the run might never end).
        TypeError: ``func`` cannot be pickled for a process-pool ``executor``. RuntimeError: no evaluation succeeded (an
        objective that always fails ends after two generations of failures).
    """
    return _optimize(
        func,
        bounds,
        maximize=True,
        max_evaluations=max_evaluations,
        stop_rules=stop_rules,
        executor=executor,
        progress=progress,
        optimizer_options=optimizer_options,
    )


def minimize(
    func: Callable[[np.ndarray], Any],
    bounds: SearchSpace | Sequence[Sequence[float]] | Mapping[str, Sequence[float]],
    *,
    max_evaluations: int | None = None,
    stop_rules: Iterable[StopRule] | None = None,
    executor: Executor | None = None,
    progress: bool | None = None,
    **optimizer_options: Any,
) -> OptimizeResult:
    """Minimise ``func`` over the box ``bounds``; as :func:`maximize` otherwise."""
    return _optimize(
        func,
        bounds,
        maximize=False,
        max_evaluations=max_evaluations,
        stop_rules=stop_rules,
        executor=executor,
        progress=progress,
        optimizer_options=optimizer_options,
    )
