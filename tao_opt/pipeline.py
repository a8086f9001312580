"""The run's phases, from the first generation to the final answer: a small state machine.

:class:`~tao_opt.TAOptimizer` drives it; a user's ``while not opt.stop(): ...``
loop goes through every phase without knowing them:

``GA``
    the genetic algorithm runs until its stop rules (``stopping/``) say it is
    done; then the recommendation of the last generation's analysis decides:
    ``gradient-ascent``, ``multistart-gradient-ascent`` or
    ``ridgeline-extrapolation`` start that stage (phase ``STAGE``);
    ``expand-bounds`` widens the box and the GA goes on when the optimizer was
    given ``expand_bounds=``; with a fixed box the recommendation is recorded
    and, when a verdict rule stopped the GA, the GA goes on while the best point
    is short of the box (0016), once a ridgeline carries it to the face, and
    later verdicts are deferred (0017); a limit rule's stop ends the run with
    the recommendation among its reasons; ``continue-ga`` (no verdict:
    stagnation, generation limit) ends the run with the GA's best point.
``STAGE``
    the stage runs until its own ``stop()``; a reason with rule
    ``"hand-back"`` sends the run back to the GA (which continues from its
    population, the stage's evaluations staying in the archive). With
    ``expand_bounds=`` and an expansion left, a stage that stops on the box
    (``at-bounds``) widens it toward the faces its best point lies on, and the
    GA goes on.
``CONFIRM``
    when the stage's best and the GA's incumbent differ by less than 2 noise
    levels, both are evaluated ``CONFIRM_REPEATS`` times more (records with
    source ``"confirm"``; the better one alone when they are farther apart),
    and the maximum of a full quadratic fit around the better one, when that
    model has one, ``MODEL_REPEATS`` times (once when noise-free; 0022); the
    best pooled mean is the answer. On a noisy objective, when the GA's
    incumbent wins with the stage's best and the model's point trailing it
    beyond the noise (:data:`HAND_BACK_Z` standard errors), the run goes back
    to the GA for the rest of its budget instead, its verdicts off (0029).
    When the budget leaves no room for them
    (or ends during the stage), the better current mean is the answer. The *final confirmation*: on a noisy objective (the
    last row measured N_L > 0) the GA's share of the budget leaves
    ``FINAL_RESERVE_PER_DIM (N + 1)`` evaluations (at most 1/20 of it); when
    the budget ends the GA, the ``FINAL_CANDIDATES`` best points by mean are
    evaluated again with them and the best mean of those new evaluations is
    the answer (0021, 0036: the earlier ones, among which the points were
    chosen, favour a lucky draw), with the maximum of a full quadratic fit around the best mean
    as one more candidate when that model has one (0022). On a noise-free
    objective the GA's share leaves ``POLISH_PER_DIM (N + 1)`` (at most 1/10
    of the budget): first *model steps*, the model's maximum around the best
    point, then the next model's with that value, one at a time while a model
    has a new maximum, at most ``MODEL_STEPS_PER_DIM (N + 1)`` (1/20 of the
    budget), each fit narrower (``MODEL_STEP_WIDTHS``) after a step that did
    not improve (0023); then a quasi-Newton ascent from the best point with
    the rest (:class:`~tao_opt.stages.QuasiNewton`, phase ``STAGE``, 0032),
    whose leftover goes back to the GA; the best value is the answer.
``DONE``
    the final answer is :attr:`TAOptimizer.best`; ``stop()`` carries every
    phase's reasons (each reason's figures name its ``phase``).

The total budget ``max_evaluations`` (stages and confirmations included) is
never exceeded. Everything the machine needs to resume is one JSON value in
the archive (meta key ``"pipeline"``), written in the same transaction as the
records it refers to.
"""

from __future__ import annotations

import enum
import logging
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from tao_opt.archive import Archive
from tao_opt.candidate import BestPoint, Candidate
from tao_opt.decisions import WALL_TOLERANCE
from tao_opt.runcore import as_evaluated, best_point, best_point_near
from tao_opt.space import max_width
from tao_opt.stages.agreement import QuasiNewtonAgreement
from tao_opt.stages.gradient import GradientAscent, default_budget
from tao_opt.stages.multistart import MultistartGradientAscent
from tao_opt.stages.quasi_newton import TRIALS as POLISH_TRIALS  # the evaluations of one line search
from tao_opt.stages.quasi_newton import QuasiNewton
from tao_opt.stages.ridgeline import RidgelineExtrapolation
from tao_opt.stopping.agreement import OneBasinTest
from tao_opt.stopping.base import StopDecision, StopReason
from tao_opt.stopping.resolution import ResolutionConvergence
from tao_opt.topology.duplicates import near_rows
from tao_opt.topology.regression import noise_sd_from_level, quadratic_optimum
from tao_opt.validation import check_int, check_number

__all__ = [
    "Phase",
    "ExpandBounds",
    "as_expand_bounds",
    "CONFIRM_REPEATS",
    "CONFIRM_SOURCE",
    "FINAL_CANDIDATES",
    "FINAL_RESERVE_PER_DIM",
    "MODEL_REPEATS",
    "MODEL_STEPS_PER_DIM",
    "AGREEMENT_KIND",
    "AGREEMENT_RULE",
    "AGREEMENT_PER_SEARCH",
    "AGREEMENT_MIN_SPREAD",
    "POLISH_KIND",
    "POLISH_PER_DIM",
    "REPLICATE_SOURCE",
    "STATE_KEY",
    "expanded_box",
    "noise_of_row",
    "reason_in_phase",
    "best_to_json",
    "best_from_json",
]

logger = logging.getLogger("tao_opt.pipeline")

#: Evaluations of each of the two points compared at the end of a stage.
CONFIRM_REPEATS = 2
#: The final confirmation of a noisy run the budget ends in the GA: the best FINAL_CANDIDATES points by
#: mean are evaluated again, FINAL_RESERVE_PER_DIM (N + 1) evaluations in all (at most 1/20 of the
#: budget), kept from the GA's share, and the best mean of those new evaluations is the answer. The best of
#: many single draws is biased toward a lucky one (design record 0021), and so is a pooled mean that keeps the
#: draws a point was chosen by (0036).
FINAL_CANDIDATES = 3
FINAL_RESERVE_PER_DIM = 4
#: Evaluations of the quadratic model's maximum in a stage's confirmation (a new point: it has none yet),
#: one on a noise-free objective (design record 0022).
MODEL_REPEATS = 2 * CONFIRM_REPEATS
#: A noise-free run the budget ends in the GA keeps MODEL_STEPS_PER_DIM (N + 1) evaluations (at most 1/20 of
#: the budget) for quadratic-model points, one at a time, each fitted with the last one's value (0022); as
#: many as a noisy run keeps to confirm its answer (0023).
MODEL_STEPS_PER_DIM = FINAL_RESERVE_PER_DIM
#: A noise-free run the budget ends in the GA keeps POLISH_PER_DIM (N + 1) evaluations (at most 1/10 of the
#: budget): the model steps (0023) take at most their own MODEL_STEPS_PER_DIM (N + 1) (1/20 of the budget),
#: then a quasi-Newton ascent from the best point has the rest (design record 0032); what it leaves goes
#: back to the GA.
POLISH_PER_DIM = 25
POLISH_KIND = "quasi-newton"
#: The noise-free test for one basin (design record 0041), when the GA's rule ``agreement-test``
#: (:class:`~tao_opt.stopping.OneBasinTest`) says it is due: quasi-Newton ascents from the best point and from
#: the elite point farthest from it (the best AGREEMENT_ELITE_SHARE of the cleaned points, at least 2 (N + 1)),
#: together at most 2 AGREEMENT_PER_SEARCH of the budget and what is left but one generation (the polish's reserve
#: included: their ends are polished points), the first ascent half of it, the second what the first left; they
#: end at one point (the verdict), or the GA goes on. The starts must lie AGREEMENT_MIN_SPREAD of the box's diagonal apart: an elite packed closer cannot
#: show a second basin. A quarter of the budget per ascent is about 50 BFGS iterations at N = 5.
AGREEMENT_KIND = "quasi-newton-agreement"
AGREEMENT_RULE = OneBasinTest.name
AGREEMENT_PER_SEARCH = 0.25
AGREEMENT_MIN_SPREAD = 0.1
AGREEMENT_ELITE_SHARE = 0.25
#: Fit widths of the noise-free model steps, in points per coefficient: a step that does not improve the
#: best value (or fails, or finds no new maximum) narrows the next fit, as a trust region shrinks; one that
#: improves keeps it. Exact values need no averaging, and a narrower fit follows a curved valley (0023).
MODEL_STEP_WIDTHS = (15, 6, 3, 2)
MODEL_STEPS_RULE = "model-steps"
#: ``source`` of the confirmation records and of the monitor's replicate requests.
CONFIRM_SOURCE = "confirm"
REPLICATE_SOURCE = "replicate"
#: Meta key of the pipeline's state in the archive.
STATE_KEY = "pipeline"
#: A point trails the GA's incumbent "beyond the noise" when their means differ by more than this many standard
#: errors of the difference (0029).
HAND_BACK_Z = 2.0
#: The least growth of a side, as a fraction of the first box's width, that counts as an expansion (near the
#: limit of float64 the box may grow by an ulp only).
EXPAND_MIN_GROWTH = 1e-9
#: Most stages one run carries out (hand-backs and repeated verdicts cannot loop forever).
MAX_STAGES = 8
#: The GA's rules whose stop is a verdict of the data (deferred or acted on); any other rule's stop is a limit.
VERDICT_RULES = ("topology-convergence", "few-maxima-convergence", "boundary-convergence")


class Phase(str, enum.Enum):
    """Where a run is (``TAOptimizer.phase``); a string enum (``Phase.GA == "ga"``)."""

    GA = "ga"
    STAGE = "stage"
    CONFIRM = "confirm"
    DONE = "done"

    def __str__(self) -> str:
        return self.value


@dataclass(frozen=True)
class ExpandBounds:
    """How the library carries out an ``expand-bounds`` recommendation.

    Attributes:
        factor: how far a face moves per expansion, as a fraction of that
            parameter's width in the original box (> 0, default 0.5). The faces
            moved are those the outward direction e* points to (components of
            size > 0.3, else the largest one); without a direction every face
            moves by half of it.
        max_expansions: how many expansions at most (integer >= 1, default 2).

    Raises:
        ValueError: an argument out of range.
    """

    factor: float = 0.5
    max_expansions: int = 2

    def __post_init__(self) -> None:
        check_number("ExpandBounds factor", self.factor, minimum=0, strict=True)
        check_int("ExpandBounds max_expansions", self.max_expansions, minimum=1)


def as_expand_bounds(value: Any) -> ExpandBounds | None:
    """``expand_bounds=`` as settings: False/None (recommend only), True (defaults) or an :class:`ExpandBounds`.

    Raises:
        TypeError: any other value.
    """
    if value is None or value is False:
        return None
    if value is True:
        return ExpandBounds()
    if isinstance(value, ExpandBounds):
        return value
    raise TypeError(f"expand_bounds must be True, False, None or an ExpandBounds, got {type(value).__name__} {value!r}")


def expanded_box(
    lower: np.ndarray, upper: np.ndarray, width0: np.ndarray, direction: Any, factor: float
) -> tuple[np.ndarray, np.ndarray]:
    """The box after one expansion (see :class:`ExpandBounds`), user units, cut back where it would leave
    what float64 holds: bounds within +-fmax and each range at most :func:`~tao_opt.space.max_width`.
    Equal to the box (or grown by rounding only) when it cannot grow."""
    lo0, up0 = np.array(lower, dtype=float), np.array(upper, dtype=float)
    big = float(np.finfo(float).max)
    # the room each range has left (with a margin for rounding): a range grows by at most that in all, since
    # its step is split between the two sides (every face) or goes to one
    room = np.maximum(max_width(lo0.size) * (1 - 1e-12) - (up0 - lo0), 0.0)
    with np.errstate(over="ignore"):  # factor * width0, lo0 + big and big - up0 may overflow: no limit there
        step = np.minimum(factor * np.asarray(width0, dtype=float), room)
        if direction is None:
            grow_lo, grow_up = step / 2, step / 2
        else:
            e = np.asarray(direction, dtype=float).reshape(-1)
            chosen = np.abs(e) > 0.3
            if not chosen.any():
                chosen[int(np.argmax(np.abs(e)))] = True
            grow_lo = np.where(chosen & (e < 0), step, 0.0)
            grow_up = np.where(chosen & (e > 0), step, 0.0)
        return lo0 - np.minimum(grow_lo, lo0 + big), up0 + np.minimum(grow_up, big - up0)


def noise_of_row(row: Any) -> float | None:
    """The noise level a decision on ``row`` uses: ``noise_local`` when present, else ``noise_level`` (None: unknown)."""
    if row is None:
        return None
    for key in ("noise_local", "noise_level"):
        value = row.get(key) if isinstance(row, dict) else getattr(row, key, None)
        if value is not None:
            try:
                value = float(value)
            except (TypeError, ValueError):
                continue
            if math.isfinite(value) and value >= 0:
                return value
    return None


def noisy_level(row: Any) -> float | None:
    """``row``'s decision noise level when it shows a noisy objective (a level > 0, not noise-free), else None."""
    level = noise_of_row(row)
    if level is None or level <= 0 or (row is not None and row.get("deterministic")):
        return None
    return level


def reason_in_phase(reason: StopReason, phase: Phase | str) -> StopReason:
    """``reason`` with ``figures["phase"]`` set (the phase whose end it explains)."""
    return StopReason(reason.rule, reason.message, {**reason.figures, "phase": str(phase)})


def best_to_json(best: BestPoint | None) -> dict[str, Any] | None:
    """A BestPoint as JSON (floats round-trip exactly)."""
    if best is None:
        return None
    return {
        "x": [float(v) for v in best.x],
        "value": float(best.value),
        "n_evaluations": int(best.n_evaluations),
        "id": int(best.id),
    }


def best_from_json(data: dict[str, Any] | None) -> BestPoint | None:
    """The inverse of :func:`best_to_json`."""
    if data is None:
        return None
    x = np.array(data["x"], dtype=float)
    x.setflags(write=False)
    return BestPoint(x, float(data["value"]), int(data["n_evaluations"]), int(data["id"]))


# ---------------------------------------------------------------------- the state machine


STAGE_KINDS = ("gradient-ascent", "multistart-gradient-ascent", "ridgeline-extrapolation")


def default_stage_budget(kind: str, n_dims: int, n_starts: int) -> int:
    """A stage's evaluation budget when the run's budget leaves room: ``40 (N + 1)`` per ascent
    (in total over a multistart's ascents), ``20 (N + 1)`` for a ridgeline extrapolation."""
    if kind == "ridgeline-extrapolation":
        return 20 * (n_dims + 1)
    return default_budget(n_dims) * (max(1, n_starts) if kind == "multistart-gradient-ascent" else 1)


def build_stage(spec: dict[str, Any], *, archive: Any, space: Any, maximize: bool) -> Any:
    """The stage a pipeline ``spec`` (JSON: kind, starts, direction, noise_level, seed, max_evaluations) names."""
    kind = spec["kind"]
    starts = np.asarray(spec["starts"], dtype=float)
    common = dict(
        archive=archive,
        space=space,
        maximize=maximize,
        noise_level=spec.get("noise_level"),
        max_evaluations=int(spec["max_evaluations"]),
        source=kind,
    )
    if kind == "gradient-ascent":
        return GradientAscent(starts[0], seed=spec.get("seed"), **common)
    if kind == "multistart-gradient-ascent":
        return MultistartGradientAscent(starts, seed=spec.get("seed"), **common)
    if kind == "ridgeline-extrapolation":
        return RidgelineExtrapolation(
            starts[0], np.asarray(spec["direction"], dtype=float), seed=spec.get("seed"), **common
        )
    if kind == POLISH_KIND:
        return QuasiNewton(starts[0], hand_back=not spec.get("polish", False), **common)
    if kind == AGREEMENT_KIND:
        return QuasiNewtonAgreement(starts, **common)
    raise ValueError(f"unknown stage kind {kind!r}")  # pragma: no cover


class Pipeline:
    """The phases of one run (module docstring); driven by its host, a :class:`~tao_opt.TAOptimizer`.

    The host provides the GA: ``_ga_ask(n)``, ``_ga_idle()``, ``_ga_partial()``,
    ``_ga_force_complete()``, ``_ga_decision()``, ``_set_box(lower, upper)``,
    ``_advice()``, and ``archive``, ``space``, ``maximize``, ``history``,
    ``generation``, ``seed``, ``_n_evaluations`` (results told for asked
    candidates, every source).
    """

    def __init__(
        self, host: Any, *, max_evaluations: int | None, expand: ExpandBounds | None, follow_up: bool = True
    ) -> None:
        self.host = host
        self.follow_up = follow_up
        self.max_evaluations = max_evaluations
        self.expand = expand
        self.phase = Phase.GA
        self.reasons: list[StopReason] = []
        self.expansions = 0
        self.hold = -1  # the GA's rules are asked once the generation count exceeds this
        self.stage: Any = None
        self.spec: dict[str, Any] | None = None
        self.stage_runs = 0
        self.face_ridgeline = False  # a fixed box: the one ridgeline to the face was started (or could not be)
        self.agreement_tried = False  # a noise-free run's one test for one basin (0041) was started or skipped
        self.apart = False  # the test's ascents converged at different points: the polish starts outside them
        self.confirm: dict[str, Any] | None = None
        self.final: BestPoint | None = None
        self.handed: set[int] = set()  # handed out in this session, not told yet (every source)
        self.draining = False  # steady-state: the GA's rules said stop; no new GA candidate, the rest is awaited
        self.released = False  # the final reserve went back to the GA (no model point to start the model steps)
        # the GA's incumbent a hand-back went on from (0029): a candidate of the final confirmation; once set, the
        # GA's verdicts no longer end the run (:attr:`verdicts_off`)
        self.kept: list[float] | None = None
        self._reissue: list[Any] = []  # a resumed stage's candidates asked before the resume

    @property
    def verdicts_off(self) -> bool:
        """A hand-back whose stage and model point missed (0029) happened: no verdict of the data ends the run."""
        return self.kept is not None

    # ------------------------------------------------------------------ budget

    def room(self) -> int | None:
        """Evaluations that may still be handed out in this phase (None: no budget); the GA's
        share leaves :meth:`final_reserve` for the final confirmation."""
        left = self._left()
        if left is None:
            return None
        return max(0, left - (self.final_reserve() if self.phase == Phase.GA else 0))

    def _left(self) -> int | None:
        """Evaluations of the budget not spent or handed out (None: no budget)."""
        if self.max_evaluations is None:
            return None
        return max(0, self.max_evaluations - self.host._n_evaluations - len(self.handed))

    def _noise_free(self) -> bool:
        """The last row found the objective noise-free (exact repeats, or the user's ``noise_level=0``)."""
        row = self.host.history[-1] if self.host.history else None
        return row is not None and bool(row.get("deterministic"))

    def final_reserve(self) -> int:
        """Evaluations the GA leaves for the end: ``FINAL_RESERVE_PER_DIM (N + 1)``, at most 1/20 of the
        budget, for the final confirmation when the last row measured a noise level > 0 on a noisy
        objective (0 when too small to repeat each of ``FINAL_CANDIDATES`` points twice);
        ``MODEL_STEPS_PER_DIM (N + 1)``, at most 1/20 of the budget, for the model steps on a noise-free
        objective; 0 without a budget, without follow-up, or when the noise is not known yet."""
        if self.max_evaluations is None or not self.follow_up or self.released:
            return 0
        if self._noise_free():
            return min(POLISH_PER_DIM * (self.host.space.dim + 1), self.max_evaluations // 10)
        if noisy_level(self.host.history[-1] if self.host.history else None) is None:
            return 0
        reserve = min(FINAL_RESERVE_PER_DIM * (self.host.space.dim + 1), self.max_evaluations // 20)
        return reserve if reserve >= 2 * FINAL_CANDIDATES else 0

    # ------------------------------------------------------------------ persistence

    def to_json(self) -> dict[str, Any]:
        host = self.host
        box = None
        if self.expansions:
            box = [host.space.lower.tolist(), host.space.upper.tolist()]
        return {
            "phase": self.phase.value,
            "reasons": [r.to_dict() for r in self.reasons],
            "expansions": self.expansions,
            "box": box,
            "hold": self.hold,
            "spec": self.spec,
            "stage_runs": self.stage_runs,
            "face_ridgeline": self.face_ridgeline,
            "agreement_tried": self.agreement_tried,
            "apart": self.apart,
            "confirm": self.confirm,
            "final": best_to_json(self.final),
            "released": self.released,
            "kept": self.kept,
        }

    def save(self) -> None:
        self.host.archive.set_meta(STATE_KEY, self.to_json())

    def load(self) -> None:
        state = self.host.archive.get_meta(STATE_KEY)
        if state is None:
            return
        self.phase = Phase(state["phase"])
        self.reasons = [StopReason(r["rule"], r["message"], dict(r["figures"])) for r in state["reasons"]]
        # the run's own budget ended it (not a user's MaxEvaluations rule, whose reason has no run_budget)
        spent = next((r for r in self.reasons if r.rule == "max-evaluations" and r.figures.get("run_budget")), None)
        if self.phase == Phase.DONE and spent is not None:
            old = spent.figures.get("max_evaluations")
            if isinstance(old, int) and (self.max_evaluations is None or self.max_evaluations > old):
                raise ValueError(  # never a silent change
                    f"max_evaluations={self.max_evaluations} is larger than the budget of {old} that ended the run "
                    "in this archive; a finished run is not reopened: start a new archive and give it these "
                    "results with tell_prior"
                )
        self.expansions = int(state["expansions"])
        if state.get("box") is not None:
            self.host._set_box(np.array(state["box"][0], dtype=float), np.array(state["box"][1], dtype=float))
        self.hold = int(state["hold"])
        self.spec = state.get("spec")
        self.stage_runs = int(state["stage_runs"])
        self.face_ridgeline = bool(state.get("face_ridgeline", False))
        self.agreement_tried = bool(state.get("agreement_tried", False))
        self.apart = bool(state.get("apart", False))
        self.confirm = state.get("confirm")
        self.final = best_from_json(state.get("final"))
        self.released = bool(state.get("released", False))
        self.kept = state.get("kept")
        if self.phase == Phase.STAGE and self.spec is not None:
            self.stage, self._reissue = replay_stage(
                self.spec, archive=self.host.archive, space=self.host.space, maximize=self.host.maximize
            )

    # ------------------------------------------------------------------ ask

    def ask(self, n: int | None) -> list[Any]:
        """Candidates of the current phase, at most ``n`` and at most what the budget leaves."""
        asked = n
        for _ in range(MAX_STAGES + 4):  # each pass either hands out, waits, or moves to a later phase
            self.advance()
            if self.phase == Phase.DONE:
                return []
            n = asked
            if n is None and self.phase == Phase.GA and self.host.mode == "steady-state":
                n = 1  # the steady-state default, with a budget too: the budget caps a request, it is not one
            room = self.room()
            if room is not None:
                if room <= 0:
                    # GA candidates asked before a resume had their budget committed then; a reserve that
                    # grew since (another version, another follow_up) must not strand them
                    orphans = self._orphans()
                    if not orphans:
                        return []
                    room = orphans
                n = room if n is None else min(n, room)
            if self.phase == Phase.GA:
                out = [] if self.draining else self.host._ga_ask(n)
            elif self.phase == Phase.STAGE:
                archive = self.host.archive
                self._reissue = [c for c in self._reissue if archive.record(c.id).status == "pending"]
                out = self._reissue[:n] if n is not None else list(self._reissue)
                self._reissue = self._reissue[len(out) :]
                if n is None or len(out) < n:
                    out += self.stage.ask(None if n is None else n - len(out))
            else:
                out = self._ask_confirm(n)
            self.handed.update(c.id for c in out)
            if out or self.handed or self._waiting():
                return out
        return []  # pragma: no cover (a bounded loop: every pass above ends in a return)

    def _orphans(self) -> int:
        """GA candidates asked before a resume that wait for a result and were not handed out again."""
        if self.phase != Phase.GA:
            return 0
        return sum(1 for c in self.host.pending if c.id not in self.handed)

    def _waiting(self) -> bool:
        """Some candidate of the current phase waits for a result (asked before a resume, perhaps)."""
        if self.phase == Phase.GA:
            return bool(self.host.pending)
        if self.phase == Phase.STAGE:
            return bool(self.stage.pending)
        return False

    def _ask_confirm(self, n: int | None) -> list[Any]:
        archive = self.host.archive
        assert self.confirm is not None
        ids = [i for i in self.confirm["ids"] if i not in self.handed and archive.record(i).status == "pending"]
        ids = ids if n is None else ids[:n]
        if ids:
            archive.mark_asked(ids)
        return [Candidate._trusted(i, archive.record(i).x, archive.record(i).generation) for i in ids]

    # ------------------------------------------------------------------ tell (stage and confirmation records)

    def owns(self, record: Any) -> bool:
        """Whether a pending record is a candidate of the current stage or confirmation."""
        if self.stage is not None and self.stage.owns(record.id):
            return True
        return self.confirm is not None and record.source == CONFIRM_SOURCE and record.id in self.confirm["ids"]

    def tell(self, record: Any, value: float | None, reason: str | None) -> None:
        """Record a checked result of a stage or confirmation candidate (``value`` None: failed)."""
        if self.stage is not None and self.stage.owns(record.id):
            if value is None:
                self.stage.tell_failure(record.id, reason or "failed")
            else:
                self.stage.tell(record.id, value)
        else:
            if value is None:
                self.host.archive.set_failed(record.id, reason or "failed")
            else:
                self.host.archive.set_value(record.id, value)
        self.host._n_evaluations += 1
        self.handed.discard(record.id)
        if self._reissue:  # a candidate asked before a resume, told before it was handed out again
            self._reissue = [c for c in self._reissue if c.id != record.id]

    def outstanding(self) -> set[int]:
        """Ids of the candidates of this phase that wait for a result: those handed out in this session, a
        resumed stage's candidates asked before the resume (not handed out again yet) and a confirmation's
        asked ones."""
        waiting = self.handed | {c.id for c in self._reissue}
        if self.confirm is not None:  # a confirmation's candidates asked before a resume
            archive = self.host.archive
            waiting |= {
                i for i in self.confirm["ids"] if archive.record(i).status == "pending" and archive.record(i).ask_time
            }
        return waiting

    # ------------------------------------------------------------------ the transitions

    def decision(self) -> Any:
        self.advance()
        return StopDecision(tuple(self.reasons)) if self.phase == Phase.DONE else StopDecision(())

    def advance(self) -> None:
        """Move to the next phase while the current one is over (bounded: each pass ends a phase)."""
        for _ in range(2 * MAX_STAGES + 8):
            before = self._progress()
            if self.phase == Phase.DONE:
                return
            if self.phase == Phase.GA:
                self._advance_ga()
            elif self.phase == Phase.STAGE:
                self._advance_stage()
            else:
                self._advance_confirm()
            if self.phase != Phase.DONE and self.room() == 0 and not self.handed and not self._waiting():
                self._end_for_budget()
            if self._progress() == before:
                return

    def _progress(self) -> tuple[Any, ...]:
        """What a pass of :meth:`advance` may change: one more pass follows any change, so that a step that
        only releases the final reserve (``released``) or records a reason is followed by the phase it leads to
        before ``stop()`` answers (a stale "go on" with nothing left to ask would stall a caller's loop)."""
        return (self.phase, self.stage_runs, self.expansions, self.released, len(self.reasons))

    def _advance_ga(self) -> None:
        host = self.host
        idle = host._ga_idle()
        if not idle and host.mode != "steady-state":  # generational: the rules decide between generations
            return
        if host.archive.n_evaluated == 0 and host.generation >= 2:
            self._done(
                None,
                StopReason(
                    "no-success",
                    f"no evaluation succeeded in {host._n_evaluations} attempts over {host.generation} generations",
                    {"n_evaluations": host._n_evaluations},
                ),
                Phase.GA,
            )
            return
        if host.generation <= self.hold:
            return
        decision = host._ga_decision()
        if decision:
            # after a hand-back whose stage and model missed (0029), or the test for one basin's (0041), no verdict
            # of the data ends the run again; a limit rule still does, with no new stage in the basin the stage
            # found empty. The resolution rule is off too: its elite would be the ascents' stencil points, which
            # agree with their end to the tolerance by construction (on a noisy run it never fires)
            muted = (*VERDICT_RULES, ResolutionConvergence.name) if self.verdicts_off else ()
            heard = tuple(r for r in decision.reasons if r.rule not in muted)
            if heard and all(r.rule == AGREEMENT_RULE for r in heard) and not self.agreement_tried:
                if not idle:
                    self.draining = True  # steady-state: the test starts once the candidates still out are in
                    return
                if self._start_agreement(heard[0]):
                    return
            # the test's rule is heard once (tried, or it cannot run): then the GA goes on
            heard = tuple(r for r in heard if r.rule != AGREEMENT_RULE)
            if not heard:
                self.hold = host.generation
                self.draining = False
                return
            decision = StopDecision(heard)
        self.draining = bool(decision) and not idle  # steady-state: wait for the candidates still out
        if not decision or not idle:
            return
        ga_reasons = [reason_in_phase(r, Phase.GA) for r in decision.reasons]
        advice = host._advice() if self.follow_up and self.stage_runs < MAX_STAGES and not self.verdicts_off else None
        rec = None if advice is None else advice.recommendation.value
        if rec in STAGE_KINDS and self._start_stage(advice, ga_reasons):
            return
        if advice is not None and rec == "expand-bounds":
            # only a verdict of the data is deferred or acted on: a limit rule's stop (budget, generations,
            # stagnation, failing evaluations, the noise-free tolerance) ends the run with the advice
            verdict = all(r.rule in VERDICT_RULES for r in decision.reasons)
            if verdict and self._can_expand(advice.direction):
                self._expand(advice.direction, ga_reasons)
                return
            if verdict and not advice.figures.get("best_on_box", True):
                self._defer_expand(advice, ga_reasons)
                return
            note = "" if self.expand is None else self._no_expansion_note(verdict)
            direction = None if advice.direction is None else [float(v) for v in advice.direction]
            text = f"{advice.text}{note or ' (expand_bounds is off: recommend only)'}"
            if verdict and self.expand is None:
                # the box stays: the best answer it allows lies on the face, so one ridgeline carries the best
                # point there (it ends at the bounds, or hands back when it gains nothing by N_L) (0017)
                if not self.face_ridgeline:
                    self.face_ridgeline = True
                    advised = StopReason(
                        "expand-bounds",
                        text + "; a ridgeline extrapolation takes the best point to the face",
                        {"phase": Phase.GA.value, "direction": direction},
                    )
                    if self.stage_runs < MAX_STAGES and self._start_stage(
                        advice, [*ga_reasons, advised], kind="ridgeline-extrapolation"
                    ):
                        return
                    self.reasons.append(
                        StopReason("expand-bounds", text, {"phase": Phase.GA.value, "direction": direction})
                    )
                # the data cannot tell the face's answer from the GA's, whose bounded operators still close in
                # on the face; ending here left 10 to 1,000x the loss of the same GA at the budget in 5 of 10
                # noisy corner runs (0017), so the GA goes on
                self._defer_expand(advice, ga_reasons, on_box=True)
                return
            self.reasons.extend(ga_reasons)
            self._done(None, StopReason("expand-bounds", text, {"direction": direction}), Phase.GA)
            return
        self.reasons.extend(ga_reasons)
        self._done(None, None, Phase.GA)

    def _start_stage(self, advice: Any, ga_reasons: list[StopReason], kind: str | None = None) -> bool:
        host = self.host
        kind = advice.recommendation.value if kind is None else kind
        starts = start_points(advice)
        if starts is None or len(starts) == 0:
            return False
        starts = host.space.clip(np.asarray(starts, dtype=float))
        budget = default_stage_budget(kind, host.space.dim, len(starts))
        room = self._left()
        if room is not None:
            budget = min(budget, room - 2 * CONFIRM_REPEATS - MODEL_REPEATS)
        if budget < 2 * host.space.dim + 2:  # not even one probe of the gradient: no stage
            return False
        if kind == "ridgeline-extrapolation" and advice.direction is None:
            return False
        noise = advice.figures.get("noise_level") if advice.figures else None
        incumbent = best_point(host.archive, host.maximize)
        spec = {
            "kind": kind,
            "starts": starts.tolist(),
            "direction": None if advice.direction is None else [float(v) for v in advice.direction],
            "noise_level": None if noise is None or not math.isfinite(float(noise)) else float(noise),
            "seed": int(np.random.SeedSequence([host.seed, 7, self.stage_runs]).generate_state(1)[0]),
            "max_evaluations": int(budget),
            "first_id": len(host.archive),
            "incumbent": best_to_json(incumbent),
            "noise": noise_of_row(host.history[-1] if host.history else None),
            "deterministic": self._noise_free(),
        }
        try:
            stage = build_stage(spec, archive=host.archive, space=host.space, maximize=host.maximize)
        except ValueError as exc:  # e.g. a ridgeline on too few points: the run ends with the GA's answer
            logger.warning("the %s stage cannot start (%s); the GA's best point is the answer", kind, exc)
            return False
        self.reasons.extend(ga_reasons)
        self.stage, self.spec, self.phase = stage, spec, Phase.STAGE
        self.stage_runs += 1
        self.save()
        logger.info("phase stage: %s from %d start(s), budget %d evaluations", kind, len(starts), budget)
        return True

    def _agreement_starts(self) -> tuple[np.ndarray, float] | None:
        """The best point and the elite point farthest from it (user units), and their distance over the box's
        diagonal; None without data."""
        host = self.host
        merged = host.archive.cleaned()
        n = host.space.dim
        if merged.y.size < 2:
            return None
        order = np.argsort(-merged.y if host.maximize else merged.y, kind="stable")
        elite = order[: max(int(AGREEMENT_ELITE_SHARE * merged.y.size), 2 * (n + 1))]
        best = best_point(host.archive, host.maximize)
        first = merged.X[elite[0]] if best is None else np.asarray(best.x, dtype=float)
        d = np.linalg.norm(host.space.normalize(merged.X[elite]) - host.space.normalize(first), axis=1)
        far = int(np.argmax(d))
        pts = host.space.clip(np.array([first, merged.X[elite[far]]]))
        return pts, float(d[far]) / math.sqrt(n)

    def _start_agreement(self, due: StopReason) -> bool:
        """Start the test for one basin (0041) on the rule's ``due`` reason; False (the test skipped for good,
        the GA goes on) without follow-up or a budget, after a hand-back's verdicts-off, with the elite packed
        within :data:`AGREEMENT_MIN_SPREAD` of the diagonal, or with too little budget left."""
        host = self.host
        self.agreement_tried = True
        self.draining = False  # steady-state: the candidates the test waited for are in
        n = host.space.dim
        got = self._agreement_starts()
        left = self._left() or 0
        budget = min(2 * int(AGREEMENT_PER_SEARCH * (self.max_evaluations or 0)), left - host.population_size)
        why = None
        if not self.follow_up or self.max_evaluations is None or self.released:
            why = "no follow-up stage in this run"
        elif self.verdicts_off:
            why = "the verdicts of the data are off after a hand-back"
        elif self.stage_runs >= MAX_STAGES:
            why = f"{MAX_STAGES} stages have run"
        elif got is None:
            why = "no data"
        elif got[1] < AGREEMENT_MIN_SPREAD:
            why = f"the elite lies within {got[1]:.3g} of the box's diagonal: it cannot show a second basin"
        elif budget < 2 * (n + 5):
            why = f"{max(budget, 0)} evaluations left for it"
        if why is not None or got is None:
            logger.info("no test for one basin (%s): the GA goes on", why)
            self.save()
            return False
        starts, spread = got
        row = host.history[-1] if host.history else None
        noise = noise_of_row({"noise_level": row.get("noise_level")} if row is not None else None)
        spec = {
            "kind": AGREEMENT_KIND,
            "starts": starts.tolist(),
            "direction": None,
            "noise_level": noise,
            "seed": None,
            "max_evaluations": int(budget),
            "first_id": len(host.archive),
            "incumbent": best_to_json(best_point(host.archive, host.maximize)),
            "noise": noise,
            "deterministic": True,
        }
        try:
            stage = build_stage(spec, archive=host.archive, space=host.space, maximize=host.maximize)
        except ValueError as exc:  # e.g. a duplicate_tol so wide that no stencil fits in the box: the GA goes on
            logger.warning("the test for one basin cannot start (%s): the GA goes on", exc)
            self.save()
            return False
        note = StopReason(
            due.rule,
            f"{due.message} (from the best point and from the elite point {spread:.3g} of the box's diagonal away, "
            f"up to {budget} evaluations)",
            {**due.figures, "phase": Phase.GA.value, "start_distance": spread, "stage_budget": int(budget)},
        )
        with host.archive.transaction():
            self.reasons.append(note)
            self.stage, self.spec, self.phase = stage, spec, Phase.STAGE
            self.stage_runs += 1
            self.save()
        logger.info("phase stage: %s, up to %d evaluations", AGREEMENT_KIND, budget)
        return True

    def _defer_expand(self, advice: Any, ga_reasons: list[StopReason], *, on_box: bool = False) -> None:
        """``expand-bounds`` with the box fixed, on a verdict: the GA goes on.

        Either the best point is not on the box yet (``on_box`` False), or it is and
        the one ridgeline to the face has run (``on_box`` True; 0017).

        Ending here would leave the user a point short of the face, where the
        best answer inside a fixed box lies; and the data does not press on the
        box yet, so the verdict rests on a slope extrapolated to the face. The
        GA's bounded operators put points on the face when the maximum is beyond
        it; its rules are asked again from the next generation on.
        """
        host = self.host
        self.hold = host.generation
        count = 1
        if self.reasons and self.reasons[-1].rule == "expand-bounds-deferred":  # one entry for a run of them
            count += int(self.reasons.pop().figures.get("count", 1))
        distance = advice.figures.get("wall_distance")
        why = (
            "The best point is on the box, and the data cannot tell the face's answer from the GA's (the ridgeline "
            "to the face gained nothing by N_L, or could not run)"
            if on_box
            else "The best point is not on the bounds yet (distance to the nearest face "
            f"{'unknown' if distance is None else format(distance, '.3g')}, normalised units)"
        )
        self.reasons.append(
            StopReason(
                "expand-bounds-deferred",
                f"{advice.text} {why} and the box is fixed: the GA goes on (deferred {count} "
                f"time{'s' if count > 1 else ''}).",
                {
                    "phase": Phase.GA.value,
                    "generation": int(host.generation),
                    "count": count,
                    "ga_rules": [r.rule for r in ga_reasons],
                },
            )
        )
        self.save()
        logger.info("expand-bounds deferred (%s): the GA goes on", "on the box" if on_box else "not on the box yet")

    def _no_expansion_note(self, verdict: bool) -> str:
        """Why an expand-bounds advice was not carried out (``expand_bounds`` on)."""
        assert self.expand is not None
        n = self.expand.max_expansions
        if self.expansions >= n:
            return f" (the {n} expansion{'s' if n > 1 else ''} allowed are used)"
        if not verdict:
            return " (a limit rule ended the run: an expansion follows a verdict only)"
        return " (the box cannot grow that way within what float64 holds)"

    def _can_expand(self, direction: Any) -> bool:
        """An expansion is left and the box can still grow toward ``direction`` within float64."""
        if self.expand is None or self.expansions >= self.expand.max_expansions:
            return False
        host = self.host
        low, up = expanded_box(host.space.lower, host.space.upper, host._width0, direction, self.expand.factor)
        grown = np.maximum(host.space.lower - low, up - host.space.upper)
        return bool(np.any(grown > EXPAND_MIN_GROWTH * np.asarray(host._width0, dtype=float)))

    def _expand(self, direction: Any, ga_reasons: list[StopReason]) -> None:
        """Widen the box toward ``direction`` (the outward e*, normalised; None: every face) and go on (the caller
        checked :meth:`_can_expand`)."""
        host = self.host
        assert self.expand is not None
        low, up = expanded_box(host.space.lower, host.space.upper, host._width0, direction, self.expand.factor)
        host._set_box(low, up)
        self.expansions += 1
        self.hold = host.generation
        self.reasons.extend(ga_reasons)
        box = ", ".join(f"{n} [{lo:.6g}, {hi:.6g}]" for n, lo, hi in zip(host.space.names, low, up))
        self.reasons.append(
            StopReason(
                "expand-bounds",
                f"expansion {self.expansions} of {self.expand.max_expansions}: the box is now {box}; the GA goes on",
                {"phase": Phase.GA.value, "expansion": self.expansions, "lower": low.tolist(), "upper": up.tolist()},
            )
        )
        self.save()
        logger.info("expand-bounds carried out (%d/%d): %s", self.expansions, self.expand.max_expansions, box)

    def _advance_stage(self) -> None:
        stage = self.stage
        decision = stage.stop()
        if not decision or stage.pending or self._reissue:
            return
        stage_reasons = [reason_in_phase(r, Phase.STAGE) for r in decision.reasons]
        self.reasons.extend(stage_reasons)
        if self.spec is not None and self.spec.get("polish"):
            self._finish_polish()
            return
        on_face = any(r.figures.get("on_face") for r in decision.reasons)
        if on_face and stage.best is not None and self._can_expand_toward(stage.best):
            # the test for one basin ended on the box's face and an expansion is left: widen the box toward the
            # faces its best point lies on, and the GA goes on, as after a stage that stops at the bounds
            outward = self._faces_of(stage.best)
            self.stage, self.spec, self.phase = None, None, Phase.GA
            self._expand(outward, [])
            return
        if any(r.rule == "hand-back" for r in decision.reasons):
            if self.spec is not None and self.spec.get("kind") == AGREEMENT_KIND and not on_face:
                # the data at the ascents' ends is their stencils', one-sided by construction: the maxima tests
                # would misread it, so no verdict of the data ends the run again (as after 0029's hand-back);
                # the limit rules and the polish at the budget still do. An end on the box's face leaves the
                # verdicts on: the boundary verdicts (a ridgeline, expand-bounds) are that case's (0041)
                ended = stage.best or best_point(self.host.archive, self.host.maximize)
                if ended is not None:
                    self.kept = [float(v) for v in np.asarray(ended.x, dtype=float)]
                self.apart = any(r.figures.get("ends_apart") for r in decision.reasons)
            self.stage, self.spec, self.phase = None, None, Phase.GA
            self.hold = self.host.generation
            self.save()
            logger.info("the stage handed back: phase ga")
            return
        best = stage.best
        faces = self._faces_reached(best, decision)
        if faces is not None:
            # the stage ended on the box (the data presses on it) and an expansion is left: widen the box
            # toward the faces its best point touches, and the GA goes on, as after an expand-bounds verdict
            self.stage, self.spec, self.phase = None, None, Phase.GA
            self._expand(faces, [])
            return
        self._compare(best)

    def _faces_reached(self, best: BestPoint | None, decision: StopDecision) -> np.ndarray | None:
        """With expansions left and room to grow, the outward direction (-1, 0, +1 per coordinate) of the faces
        the stage's best point lies on when the stage stopped at the bounds (``at-bounds``), else None."""
        if not any(r.rule == "at-bounds" for r in decision.reasons) or best is None:
            return None
        return self._faces_of(best) if self._can_expand_toward(best) else None

    def _faces_of(self, best: BestPoint) -> np.ndarray:
        """The outward direction (-1, 0, +1 per coordinate) of the faces ``best`` lies on."""
        u = self.host.space.normalize(np.asarray(best.x, dtype=float))
        return np.where(u <= WALL_TOLERANCE, -1.0, np.where(u >= 1.0 - WALL_TOLERANCE, 1.0, 0.0))

    def _can_expand_toward(self, best: BestPoint) -> bool:
        """An expansion is left and the box can grow toward a face ``best`` lies on."""
        if self.expand is None or self.expansions >= self.expand.max_expansions:
            return False
        faces = self._faces_of(best)
        return bool(faces.any()) and self._can_expand(faces)

    def _compare(self, stage_best: BestPoint | None) -> None:
        """The noise-aware comparison of the stage's best with the GA's incumbent (module docstring).

        The two are evaluated again when they differ by less than 2 N_L; the maximum of a full
        quadratic fit around the better one (0022), when the model has one and the budget leaves
        room, is evaluated ``MODEL_REPEATS`` times beside them (beside the better one alone when
        they are far apart). The best pooled mean is the answer."""
        host = self.host
        assert self.spec is not None
        incumbent = best_from_json(self.spec["incumbent"])
        inc = best_point_near(host.archive, incumbent.x) if incumbent is not None else None
        sign = 1.0 if host.maximize else -1.0
        if stage_best is None or inc is None:
            self._done(stage_best if inc is None else inc, None, Phase.STAGE)
            return
        noise = self.spec.get("noise")
        same = bool(np.array_equal(stage_best.x, inc.x))
        diff = 0.0 if same else sign * (stage_best.value - inc.value)
        leader = stage_best if same or diff > 0 else inc
        close = not same and (noise is None or abs(diff) < 2.0 * noise)
        # a noise-free objective (found so when the stage started): a repeat tells nothing new
        exact = bool(self.spec.get("deterministic", noise is not None and noise <= 0))
        room = self._left()
        compared = [("ga", inc), ("stage", stage_best)] if close else [("stage" if diff > 0 else "ga", leader)]
        repeats = 0 if exact else CONFIRM_REPEATS
        model = self._model_point(leader.x, np.array([inc.x, stage_best.x]))
        model_repeats = 1 if exact else MODEL_REPEATS
        if model is not None and room is not None and room < repeats * len(compared) + model_repeats:
            model = None
        if model is None and (not close or (room is not None and room < 2 * CONFIRM_REPEATS)):
            if (
                leader is inc
                and not same
                and not close
                and not exact
                and noise is not None
                and noise > 0
                and self._room_for_the_ga()
            ):
                self._hand_back_to_ga(
                    f"the stage's best {stage_best.value:.6g} lay more than 2 N_L behind the GA's incumbent "
                    f"{inc.value:.6g}, and no model point was left to evaluate",
                    Phase.STAGE,
                    {"gap": float(-diff), "noise_level": float(noise)},
                    keep=inc.x,
                )
                return
            self._done(leader, None, Phase.STAGE)
            return
        labels = [label for label, _ in compared] + (["model"] if model is not None else [])
        points = [np.asarray(p.x, dtype=float) for _, p in compared] + ([model] if model is not None else [])
        xs = [p.x for _, p in compared for _ in range(repeats)]
        with host.archive.transaction():
            ids = (
                [int(i) for i in host.archive.add_candidates(np.array(xs), host.generation, source=CONFIRM_SOURCE)]
                if xs
                else []
            )
            model_ids = []
            if model is not None:
                model_ids = [
                    int(i)
                    for i in host.archive.add_candidates(
                        np.array([model] * model_repeats), host.generation, source=CONFIRM_SOURCE
                    )
                ]
            self.confirm = {
                "ids": ids + model_ids,
                "points": [list(map(float, p)) for p in points],
                "labels": labels,
                "model_ids": model_ids,
                # each compared point's own evaluations, for the hand-back's test (_fresh_values)
                "by_label": {label: ids[k * repeats : (k + 1) * repeats] for k, (label, _) in enumerate(compared)},
            }
            if not close and not same:  # the point left out, for the record
                other = inc if leader is stage_best else stage_best
                self.confirm["apart"] = {
                    "label": "ga" if other is inc else "stage",
                    "value": float(other.value),
                    "n_evaluations": int(other.n_evaluations),
                }
            self.stage, self.phase = None, Phase.CONFIRM
            self.save()
        logger.info(
            "phase confirm: %s (the stage's best and the GA's incumbent differ by %.3g, 2 N_L = %s)",
            ", ".join(labels),
            diff,
            None if noise is None else 2 * noise,
        )

    def _model_point(
        self,
        center: np.ndarray,
        exclude: np.ndarray | None = None,
        points_per_coefficient: int = MODEL_STEP_WIDTHS[0],
    ) -> np.ndarray | None:
        """The maximum of a full quadratic fit of the cleaned data around ``center`` (user units), over
        ``points_per_coefficient`` points per coefficient, or None when the model has none or it lies
        within the archive's duplicate distance of a cleaned point or of a point of ``exclude`` (0022)."""
        host = self.host
        X, y = (np.asarray(a, dtype=float) for a in host.archive.points())
        if len(y) == 0:
            return None
        sign = 1.0 if host.maximize else -1.0
        u = quadratic_optimum(
            host.space.normalize(X),
            sign * y,
            host.space.normalize(np.asarray(center, dtype=float)),
            points_per_coefficient=points_per_coefficient,
        )
        if u is None:
            return None
        # a new point, by the archive's own duplicate distance: one within it would merge into an existing one
        extra = np.asarray([] if exclude is None else exclude, dtype=float).reshape(-1, X.shape[1])
        if near_rows(u[None, :], host.space.normalize(np.vstack([X, extra])), host.archive.duplicate_tol)[0]:
            return None
        return np.asarray(host.space.clip(host.space.denormalize(u)), dtype=float)

    def _confirmed_points(self) -> list[tuple[str, BestPoint]]:
        """The confirmation's points with their labels; the model's point only when it was evaluated."""
        archive = self.host.archive
        assert self.confirm is not None
        labels = self.confirm.get("labels") or ["ga", "stage"]  # a stage's confirmation (the final one has its own)
        model_ids = self.confirm.get("model_ids", [])
        evaluated = any(archive.record(i).status == "evaluated" for i in model_ids)
        out = []
        for label, p in zip(labels, self.confirm["points"]):
            if label == "model" and not evaluated:  # a new point: without a successful evaluation, no candidate
                continue
            found = best_point_near(archive, np.array(p))
            if found is not None:
                out.append((label, found))
        return out

    def _advance_confirm(self) -> None:
        archive = self.host.archive
        assert self.confirm is not None
        if any(archive.record(i).status == "pending" for i in self.confirm["ids"]):
            return
        if self.confirm.get("steps") and self._next_model_step():
            return
        self._finish_confirm()

    def _finish_confirm(self) -> None:
        assert self.confirm is not None
        if self.confirm.get("steps"):
            self._finish_model_steps()
            return
        if self.confirm.get("final"):
            self._finish_final_confirm()
            return
        sign = 1.0 if self.host.maximize else -1.0
        points = self._confirmed_points()
        won = max(points, key=lambda t: sign * t[1].value) if points else None  # a tie: the earlier (GA first)
        value = {label: p.value for label, p in points}
        names = {"ga": "the GA's incumbent", "stage": "the stage's best", "model": "the quadratic model's maximum"}
        text = " against ".join(f"{names[label]} {p.value:.6g} (mean of {p.n_evaluations})" for label, p in points)
        apart = self.confirm.get("apart")
        if apart is not None:  # farther than 2 N_L behind: not evaluated again
            value.setdefault(apart["label"], apart["value"])
            text += (
                f" ({names[apart['label']]} {apart['value']:.6g}, mean of {apart['n_evaluations']}, lay more than "
                "2 N_L behind and was not evaluated again)"
            )
        winner = "unknown" if won is None else {"ga": "GA's", "stage": "stage's", "model": "model's"}[won[0]]
        reason = StopReason(
            "confirmed",
            f"confirmation: {text or 'no point evaluated'}; the {winner} point is the answer",
            {
                "incumbent": value.get("ga"),
                "stage_best": value.get("stage"),
                "model": value.get("model"),
                "winner": None if won is None else won[0],
            },
        )
        leads = won is not None and won[0] == "ga" and self._room_for_the_ga()
        trail = self._trail_beyond_noise([label for label, _ in points], apart) if leads else None
        if trail is not None and won is not None:
            reason = StopReason(
                "confirmed",
                f"confirmation: {text}; the GA's point leads beyond the noise, so the run goes back to the GA",
                {**reason.figures, "trail": trail},
            )
            self.reasons.append(reason_in_phase(reason, Phase.CONFIRM))
            self._hand_back_to_ga(
                "the stage's best and the quadratic model's point trail the GA's incumbent beyond the noise in the "
                "confirmation's own evaluations",
                Phase.CONFIRM,
                trail,
                keep=won[1].x,
            )
            return
        self._done(None if won is None else won[1], reason, Phase.CONFIRM)

    def _fresh_values(self) -> dict[str, list[float]]:
        """The values the confirmation itself evaluated, by label (its repeats only: a point's earlier evaluations,
        among which it was chosen as the best, would favour it)."""
        assert self.confirm is not None
        labels = list(self.confirm.get("labels") or ["ga", "stage"])
        model_ids = [int(i) for i in self.confirm.get("model_ids", [])]
        stored = self.confirm.get("by_label")
        if stored is not None:
            groups = {str(label): [int(i) for i in group] for label, group in stored.items()}
        else:  # a state written before the ids were stored per label: _compare's order, an equal share each
            in_model = set(model_ids)
            ids = [int(i) for i in self.confirm["ids"] if int(i) not in in_model]
            compared = [label for label in labels if label != "model"]
            per = len(ids) // len(compared) if compared else 0
            groups = {label: ids[k * per : (k + 1) * per] for k, label in enumerate(compared)}
        if "model" in labels:
            groups["model"] = model_ids
        return {label: self._values_of(group) for label, group in groups.items()}

    def _values_of(self, ids: list[int]) -> list[float]:
        """The finite values of the evaluated records among ``ids`` (failed and pending ones left out)."""
        records = [self.host.archive.record(int(i)) for i in ids]
        values = [float(r.value) for r in records if r.status == "evaluated" and r.value is not None]
        return [v for v in values if math.isfinite(v)]

    def _trail_beyond_noise(self, labels: list[str], apart: dict[str, Any] | None) -> dict[str, Any] | None:
        """On a noisy objective, the figures of the test that the stage's best and the model's point, where
        evaluated, all trail the GA's incumbent beyond the noise, or None when one of them does not (or nothing
        can be tested): on the confirmation's own evaluations, each mean more than :data:`HAND_BACK_Z` standard
        errors of the difference behind the GA's (noise sd from the stage's N_L); a stage's best left out as
        more than 2 N_L behind is tested with its earlier mean. The model of the verdict's basin and the stage
        then both missed, so the basin was not what the verdict saw. Points within the noise of each other are
        a basin's top reached (no hand-back; 0029)."""
        spec = self.spec or {}
        noise = spec.get("noise")
        if spec.get("deterministic") or noise is None or not noise > 0:
            return None
        sd = noise_sd_from_level(float(noise))
        sign = 1.0 if self.host.maximize else -1.0
        fresh = self._fresh_values()
        ga = fresh.get("ga", [])
        if not ga:
            return None
        others = {label: (float(np.mean(v)), len(v)) for label, v in fresh.items() if label != "ga" and v}
        if apart is not None and apart.get("label") == "stage" and "stage" not in others:
            others["stage"] = (float(apart["value"]), int(apart["n_evaluations"]))
        missing = [label for label in labels if label != "ga" and label not in others]
        if not others or missing:
            return None
        ga_mean = float(np.mean(ga))
        figures: dict[str, Any] = {"noise_sd": sd, "z": HAND_BACK_Z, "incumbent": ga_mean, "n_incumbent": len(ga)}
        for label, (mean, n) in others.items():
            se = sd * math.sqrt(1.0 / len(ga) + 1.0 / n)
            gap = sign * (ga_mean - mean)
            if not gap > HAND_BACK_Z * se:  # a NaN gap is no evidence either
                return None
            figures[label] = {"mean": mean, "n": n, "gap_in_se": gap / se}
        return figures

    def _room_for_the_ga(self) -> bool:
        """A budget is set and leaves the GA at least one population beyond the final reserve."""
        left = self._left()
        return left is not None and left - self.final_reserve() >= self.host.population_size

    def _hand_back_to_ga(self, why: str, phase: Phase, figures: dict[str, Any], *, keep: Any) -> None:
        """Send the run back to the GA for the rest of its budget, its verdicts off (the caller checked
        :meth:`_room_for_the_ga`).

        A stage whose best and whose model point trail the GA's incumbent beyond the noise found no basin to
        climb where the verdict saw one. The same verdict would come again from the same data, so the GA goes
        on to the budget without verdict stops (a limit rule still ends it, with no new stage), and the final
        confirmation chooses the answer among all the data, with ``keep`` (the GA's incumbent, user units) among
        its candidates (design record 0029)."""
        left = self._left() or 0
        self.reasons.append(
            StopReason(
                "hand-back",
                f"{why}: the GA goes on to the budget ({left} evaluations left, {self.final_reserve()} of them kept "
                "for the final confirmation) and no topology verdict ends the run again",
                {"phase": phase.value, "left": left, "reserve": self.final_reserve(), **figures},
            )
        )
        self.stage, self.spec, self.confirm, self.phase = None, None, None, Phase.GA
        self.kept = [float(v) for v in np.asarray(keep, dtype=float)]
        self.hold = self.host.generation
        self.save()
        logger.info("phase ga: %s; the GA goes on to the budget", why)

    def _end_for_budget(self) -> None:
        host = self.host
        phase = self.phase
        # a reserve given back to the GA (no model point to spend it on) is said where the run ends
        given_back = (
            "; the evaluations kept for the final answer that were not spent went back to the GA (no new "
            "quadratic-model point to evaluate)"
            if self.released
            else ""
        )
        reason = StopReason(
            "max-evaluations",
            f"{host._n_evaluations} evaluations reached the budget of {self.max_evaluations}{given_back}",
            {
                "n_evaluations": host._n_evaluations,
                "max_evaluations": self.max_evaluations,
                "run_budget": True,
                "reserve_released": self.released,
            },
        )
        if phase == Phase.GA:
            if host._ga_partial():
                host._ga_force_complete()
            if self._start_final_confirm(reason):
                return
            if not self.released and self.final_reserve() > 0 and (self._left() or 0) > 0:
                # nothing to spend the reserve on (no model point on a linear slope, say): the GA gets it back
                self.released = True
                self.save()
                logger.info("the final reserve goes back to the GA: no quadratic-model point to evaluate")
                return
            self._done(None, reason, phase)
        elif phase == Phase.STAGE:
            self.reasons.append(reason_in_phase(reason, phase))
            self._compare_without_confirm()
        else:
            self.reasons.append(reason_in_phase(reason, phase))
            self._finish_confirm()

    def _start_final_confirm(self, reason: StopReason) -> bool:
        """The GA's share of the budget is spent: evaluate the best ``FINAL_CANDIDATES`` points by
        mean again with what is left (False: nothing is left for it, or no reserve applies)."""
        if self._noise_free():
            return self._start_model_steps(reason) or (
                self.final_reserve() > 0
                and self._start_polish(self._ga_spent(reason, "for a quasi-Newton ascent from the best point"))
            )
        host = self.host
        left = self._left() or 0
        if self.final_reserve() == 0 or left < FINAL_CANDIDATES:
            return False
        X, y = (np.asarray(a, dtype=float) for a in host.archive.points())
        if len(y) == 0:
            return False
        sign = 1.0 if host.maximize else -1.0
        top = np.argsort(-sign * y, kind="stable")[:FINAL_CANDIDATES]
        points = X[top]
        if self.kept is not None:
            # the incumbent a hand-back went on from (0029), measured many times: the best few means, among which
            # some lucky single draws, must beat it on their new evaluations
            kept = np.asarray(self.kept, dtype=float)
            if not near_rows(
                host.space.normalize(kept)[None, :], host.space.normalize(points), host.archive.duplicate_tol
            )[0]:
                points = np.vstack([points, kept])
        # the maximum of a full quadratic fit around the best mean joins them (0022): a GA's best point is
        # one of its samples, the model's locates the optimum between them; it wins only by its own mean
        model = self._model_point(X[top[0]])  # the 3 points are cleaned points: never the model's
        if model is not None:
            points = np.vstack([points, model])
        per = left // len(points)
        xs = points[[i % len(points) for i in range(left)]]  # round-robin, the whole rest
        gave = (
            f"{host._n_evaluations} evaluations: the GA's share of the budget of {self.max_evaluations} is "
            f"spent ({left} kept to confirm the answer)"
        )
        with host.archive.transaction():
            ids = host.archive.add_candidates(xs, host.generation, source=CONFIRM_SOURCE)
            self.reasons.append(reason_in_phase(StopReason(reason.rule, gave, reason.figures), Phase.GA))
            k = len(points)
            self.confirm = {
                "ids": [int(i) for i in ids],
                "points": points.tolist(),
                "labels": ["data"] * (len(points) - (model is not None)) + (["model"] if model is not None else []),
                "model_ids": [int(i) for i in ids[k - 1 :: k]] if model is not None else [],
                "final": True,
            }
            self.phase = Phase.CONFIRM
            self.save()
        logger.info(
            "phase confirm: the %d best points by mean%s, %d or %d evaluations of each",
            len(top),
            " and the quadratic model's maximum" if model is not None else "",
            per,
            per + 1,
        )
        return True

    def _start_polish(self, note: StopReason) -> bool:
        """Noise-free, the GA's share spent: a quasi-Newton ascent from the best point with what is left of the
        reserve (0032), after the model steps. ``note``: the reason to record in the phase that hands over
        (the GA's budget, or the model steps' end). False: too little left for one gradient and one line
        search, or no result yet."""
        host = self.host
        left = self._left() or 0
        n = host.space.dim
        best = self._polish_start()
        if self.released or left < n + 1 + len(POLISH_TRIALS) or best is None:
            return False
        # the noise-free N_L (a relative tolerance on the value, like pycma's tolfun): gains below it are none
        row = host.history[-1] if host.history else None
        noise = noise_of_row({"noise_level": row.get("noise_level")} if row is not None else None)
        spec = {
            "kind": POLISH_KIND,
            "starts": [[float(v) for v in best.x]],
            "direction": None,
            "noise_level": noise,
            "seed": None,
            "max_evaluations": int(left),
            "first_id": len(host.archive),
            "incumbent": best_to_json(best),
            "noise": noise,
            "deterministic": True,
            "polish": True,
        }
        stage = build_stage(spec, archive=host.archive, space=host.space, maximize=host.maximize)
        with host.archive.transaction():
            self.reasons.append(note)
            self.stage, self.spec, self.phase, self.confirm = stage, spec, Phase.STAGE, None
            self.stage_runs += 1
            self.save()
        logger.info("phase stage: quasi-newton polish of a noise-free run, up to %d evaluations", left)
        return True

    def _polish_start(self) -> BestPoint | None:
        """The polish's start: the best point; after the test for one basin found its ascents' ends apart, the
        best point outside the test's records. Those ends are converged maxima already, and one of them can
        outrank a GA point of a better basin that no ascent has climbed (0041)."""
        host = self.host
        best = best_point(host.archive, host.maximize)
        if not self.apart or best is None:
            return best
        sign = 1.0 if host.maximize else -1.0
        rest = [
            r
            for r in host.archive.records(status="evaluated")
            if r.source != AGREEMENT_KIND and r.value is not None and math.isfinite(float(r.value))
        ]
        if not rest:
            return best
        top = max(rest, key=lambda r: sign * float(r.value))
        return best_point_near(host.archive, np.asarray(top.x, dtype=float)) or best

    def _finish_polish(self) -> None:
        """The noise-free polish ended: its best (never worse than its start) is the answer; what it left of
        the reserve goes back to the GA, which would have spent it without the reserve."""
        host = self.host
        left = self._left() or 0
        self.stage, self.spec = None, None
        if left > 0 and not self.released:
            self.reasons.append(
                StopReason(
                    POLISH_KIND,
                    f"the quasi-Newton ascent ended with {left} evaluations of the reserve left: they go back to the GA",
                    {"phase": Phase.STAGE.value, "returned": left},
                )
            )
            self.released = True
            self.phase = Phase.GA
            self.save()
            logger.info("the polish ends with %d evaluations left: they go back to the GA", left)
            return
        self._done(best_point(host.archive, host.maximize), None, Phase.STAGE)

    def _ga_spent(self, reason: StopReason, what: str) -> StopReason:
        """The GA-phase reason of a budget whose GA share is spent, the rest kept ``what`` for."""
        gave = (
            f"{self.host._n_evaluations} evaluations: the GA's share of the budget of {self.max_evaluations} is "
            f"spent ({self._left()} kept {what})"
        )
        return reason_in_phase(StopReason(reason.rule, gave, reason.figures), Phase.GA)

    def _model_steps_cap(self) -> int:
        """The most model steps a noise-free run takes: ``MODEL_STEPS_PER_DIM (N + 1)``, at most 1/20 of the
        budget (0023); the rest of the reserve is the quasi-Newton polish's (0032)."""
        return min(MODEL_STEPS_PER_DIM * (self.host.space.dim + 1), (self.max_evaluations or 0) // 20)

    def _start_model_steps(self, reason: StopReason) -> bool:
        """Noise-free, the GA's share spent: evaluate the quadratic model's maximum around the best point,
        then the next model's with that value, while :meth:`_model_steps_cap` lasts and a model has a new
        maximum (False: no reserve, or no model point to start with). Exact values: the best one is the
        answer. The polish follows with what is left."""
        host = self.host
        if self.final_reserve() == 0 or (self._left() or 0) < 1:
            return False
        best = best_point(host.archive, host.maximize)
        width, model = (0, None) if best is None else self._narrowest_new_model(best.x, [], 0)
        if best is None or model is None:
            return False
        with host.archive.transaction():
            self.reasons.append(self._ga_spent(reason, "for the quadratic model's points, then a quasi-Newton ascent"))
            self.confirm = {
                "ids": [],
                "points": [],
                "labels": [],
                "model_ids": [],
                "final": True,
                "steps": True,
                "start": float(best.value),
                "width": width,  # the index in MODEL_STEP_WIDTHS of the fit the next step uses
            }
            self._add_model_step(model)
            self.phase = Phase.CONFIRM
            self.save()
        logger.info("phase confirm: quadratic-model steps on a noise-free objective, up to %d", self._left())
        return True

    def _next_model_step(self) -> bool:
        """One more model point while the reserve and the cap last (False: none left, or no new model maximum)."""
        host = self.host
        assert self.confirm is not None
        if (self._left() or 0) < 1 or len(self.confirm["model_ids"]) >= self._model_steps_cap():
            return False
        best = best_point(host.archive, host.maximize)
        if best is None:
            return False
        ids = self.confirm["model_ids"]
        last = host.archive.record(ids[-1]) if ids else None
        # the last step improved when it is the best point now (exact values): keep the fit's width, else narrow it
        improved = (
            last is not None and last.status == "evaluated" and np.array_equal(last.x, np.asarray(best.x, dtype=float))
        )
        width = int(self.confirm.get("width", 0)) + (0 if improved else 1)
        # never a point tried before (a failed one is in no cleaned point)
        tried = [host.archive.record(i).x for i in ids]
        width, model = self._narrowest_new_model(best.x, tried, width)
        if model is None:
            return False
        with host.archive.transaction():
            self.confirm["width"] = width
            self._add_model_step(model)
            self.save()
        return True

    def _narrowest_new_model(self, center: Any, tried: list[Any], width: int) -> tuple[int, np.ndarray | None]:
        """The model point of the fit ``MODEL_STEP_WIDTHS[width]`` around ``center``, else of the next
        narrower fit that has a new one: ``(index of that width, point)``, or ``(len, None)`` when none has."""
        exclude = np.array(tried, dtype=float) if tried else None
        for w in range(width, len(MODEL_STEP_WIDTHS)):
            model = self._model_point(center, exclude, MODEL_STEP_WIDTHS[w])
            if model is not None:
                return w, model
        return len(MODEL_STEP_WIDTHS), None

    def _add_model_step(self, model: np.ndarray) -> None:
        """One model point as a confirmation candidate (inside the caller's transaction)."""
        assert self.confirm is not None
        (cid,) = self.host.archive.add_candidates(model[None, :], self.host.generation, source=CONFIRM_SOURCE)
        self.confirm["ids"].append(int(cid))
        self.confirm["model_ids"].append(int(cid))

    def _finish_model_steps(self) -> None:
        host = self.host
        assert self.confirm is not None
        best = best_point(host.archive, host.maximize)
        ids = self.confirm["model_ids"]
        evaluated = [i for i in ids if host.archive.record(i).status == "evaluated"]
        won = best is not None and any(
            np.array_equal(host.archive.record(i).x, np.asarray(best.x, dtype=float)) for i in evaluated
        )
        start = float(self.confirm["start"])
        left = self._left() or 0
        capped = len(ids) >= self._model_steps_cap()
        steps = (
            f"model steps on a noise-free objective: {len(ids)} quadratic-model point"
            f"{'s' if len(ids) != 1 else ''} evaluated ({len(evaluated)} successfully); the best value went from "
            f"{start:.6g} to {'unknown' if best is None else format(best.value, '.6g')}"
        )
        figures = {
            "n_points": len(ids),
            "start": start,
            "value": None if best is None else best.value,
            "winner": "model" if won else "data",
        }
        why = f"{'the model steps allowed are taken' if capped else 'no model has a new maximum'}"
        polish = StopReason(
            MODEL_STEPS_RULE,
            f"{steps}; {why}, the {left} evaluations left go to a quasi-Newton ascent from the best point",
            {**figures, "returned": 0, "polish": left, "phase": Phase.CONFIRM.value},
        )
        if left > 0 and self._start_polish(polish):
            return
        # the narrowest fit has no new maximum before the reserve is spent (and too little is left for the
        # polish): the rest goes back to the GA, which would have spent it without the reserve (no harm against
        # the same GA at the budget)
        back = left > 0 and not self.released
        reason = StopReason(
            MODEL_STEPS_RULE,
            steps + (f"; {why}, the {left} evaluations left go back to the GA" if back else ""),
            {**figures, "returned": left if back else 0},
        )
        if back:
            with self.host.archive.transaction():
                self.reasons.append(reason_in_phase(reason, Phase.CONFIRM))
                self.released = True
                self.confirm = None
                self.phase = Phase.GA
                self.save()
            logger.info("the model steps end with %d evaluations left: they go back to the GA", left)
            return
        self._done(best, reason, Phase.CONFIRM)

    def _final_fresh_means(self) -> list[float | None]:
        """The mean of each final-confirmation point's own new evaluations (None: none succeeded), in the order
        of ``confirm["points"]``: point j's are ``ids[j::k]``, the round-robin of :meth:`_start_final_confirm`."""
        assert self.confirm is not None
        ids = [int(i) for i in self.confirm["ids"]]
        k = len(self.confirm["points"])
        means = [self._values_of(ids[j::k]) for j in range(k)]
        return [float(np.mean(v)) if v else None for v in means]

    def _finish_final_confirm(self) -> None:
        """The answer of the final confirmation: the best mean of the points' new evaluations (0036). A point
        is among the best by mean partly by lucky earlier draws, so its pooled mean keeps part of that luck,
        while the new evaluations are independent of the choice; the answer's value is still its pooled mean
        (every evaluation of it). Without any new value, the best pooled mean."""
        assert self.confirm is not None
        sign = 1.0 if self.host.maximize else -1.0
        labels = self.confirm.get("labels") or ["data"] * len(self.confirm["points"])
        archive = self.host.archive
        found: list[tuple[str, BestPoint, float | None]] = []
        for label, p, fresh in zip(labels, self.confirm["points"], self._final_fresh_means()):
            if label == "model" and fresh is None:  # a new point: without a successful evaluation, no candidate
                continue
            point = best_point_near(archive, np.array(p))
            if point is not None:
                found.append((label, point, fresh))
        scored = [(label, p, fresh) for label, p, fresh in found if fresh is not None]
        won: tuple[str, BestPoint, float | None] | None = None
        if scored:  # a tie: the earlier point (the best by mean first)
            won = max(scored, key=lambda t: sign * (t[2] or 0.0))
        elif found:
            won = max(found, key=lambda t: sign * t[1].value)
        model = next((p for label, p, _ in found if label == "model"), None)
        means = ", ".join(
            f"{'failed' if fresh is None else format(fresh, '.6g')} (new; {p.value:.6g} mean of {p.n_evaluations}"
            f"{', the model' if label == 'model' else ''})"
            for label, p, fresh in found
        )
        what = "the best points by mean" + (" and the quadratic model's maximum" if model is not None else "")
        rule = "the best mean of the new evaluations" if scored else "the best pooled mean"
        reason = StopReason(
            "confirmed",
            f"final confirmation: {what}, evaluated again: {means}; {rule} is the answer",
            {
                "values": [p.value for _, p, _ in found],
                "fresh_values": [fresh for _, _, fresh in found],
                "n_evaluations": [p.n_evaluations for _, p, _ in found],
                "model": None if model is None else model.value,
                "winner": None if won is None else won[0],
                "pick": "fresh" if scored else "pooled",
            },
        )
        self._done(None if won is None else won[1], reason, Phase.CONFIRM)

    def _compare_without_confirm(self) -> None:
        stage_best = self.stage.best if self.stage is not None else None
        incumbent = best_from_json(self.spec["incumbent"]) if self.spec else None
        inc = best_point_near(self.host.archive, incumbent.x) if incumbent is not None else None
        sign = 1.0 if self.host.maximize else -1.0
        if inc is None or (stage_best is not None and sign * (stage_best.value - inc.value) > 0):
            self._done(stage_best, None, Phase.STAGE)
        else:
            self._done(inc, None, Phase.STAGE)

    def _done(self, best: BestPoint | None, reason: StopReason | None, phase: Phase) -> None:
        host = self.host
        if reason is not None:
            self.reasons.append(reason_in_phase(reason, phase))
        final = as_evaluated(host.archive, best if best is not None else best_point(host.archive, host.maximize))
        self.final = final
        if final is not None:
            word = "maximum" if host.maximize else "minimum"
            level = noisy_level(host.history[-1] if host.history else None)
            # one evaluation on a noisy objective: the best of many single draws is biased toward luck
            # (the winner's curse); say so, with the noise the last decision used
            single = final.n_evaluations == 1 and level is not None
            caveat = (
                f"; evaluated once, with noise N_L {level:.3g} measured near the best point: the value may be a "
                "lucky draw, re-evaluate x before relying on it"
                if single
                else ""
            )
            self.reasons.append(
                StopReason(
                    "final-answer",
                    f"final answer ({word} found): value {final.value:.6g} (mean of {final.n_evaluations} "
                    f"evaluation{'s' if final.n_evaluations != 1 else ''}) at record {final.id}, after {phase.value}"
                    + caveat,
                    {
                        "phase": Phase.DONE.value,
                        "value": final.value,
                        "x": [float(v) for v in final.x],
                        "id": final.id,
                        "n_evaluations": final.n_evaluations,
                        "noise_level": level,
                        "unconfirmed": single,
                    },
                )
            )
        self.phase, self.stage = Phase.DONE, None
        self.save()
        logger.info("phase done: %s", "; ".join(r.message for r in self.reasons[-2:]))


def start_points(advice: Any) -> np.ndarray | None:
    """An advice's start points in user units, best first (None when it carries none)."""
    pts = advice.start_points
    return None if pts is None else np.atleast_2d(np.asarray(pts, dtype=float))


def replay_stage(spec: dict[str, Any], *, archive: Any, space: Any, maximize: bool) -> tuple[Any, list[Any]]:
    """Rebuild a stage killed mid-run: build it on a copy of the archive as it was when it started,
    then hand it the stage's records in the order they were asked and told (the stage reads the
    archive, so it must see what it saw). Returns the stage (now on ``archive``) and its candidates
    asked before the resume and not told (to hand out again).

    Raises:
        RuntimeError: the records do not match what the stage asks (a different version or settings).
    """
    first = int(spec["first_id"])
    shadow = Archive(duplicate_tol=archive.duplicate_tol)
    if archive.space is not None:
        shadow.bind_space(archive.space)
    records = archive.records()
    before = [r for r in records if r.id < first]
    if before:
        _copy_records(shadow, before)
    stage = build_stage(spec, archive=shadow, space=space, maximize=maximize)
    mine = [r for r in records if r.id >= first and r.source == spec["kind"]]
    tells = sorted((r for r in mine if r.status != "pending"), key=lambda r: (r.tell_time or 0.0, r.id))
    told: set[int] = set()
    asked: list[Any] = []
    for record in mine:
        if record.ask_time is None:
            break
        # results told before this record was asked come first (a stage's next batch follows its last results)
        for t in tells:
            if t.id not in told and t.id in {c.id for c in asked} and (t.tell_time or 0.0) <= record.ask_time:
                _replay_tell(stage, t)
                told.add(t.id)
        got = _replay_ask(stage, record)
        if got is None:
            break
        asked.append(got)
    for t in tells:
        if t.id not in told and t.id in {c.id for c in asked}:
            _replay_tell(stage, t)
            told.add(t.id)
    _rebind(stage, archive)
    reissue = [c for c in asked if c.id not in told]
    logger.info("resumed the %s stage: %d evaluations replayed, %d asked again", spec["kind"], len(told), len(reissue))
    return stage, reissue


def _copy_records(shadow: Any, records: list[Any]) -> None:
    with shadow.transaction():
        for r in records:
            (new,) = shadow.add_candidates(r.x[None, :], r.generation, source=r.source)
            assert new == r.id, (new, r.id)
            if r.status == "evaluated":
                shadow.set_value(new, r.value)
            elif r.status == "failed":
                shadow.set_failed(new, r.reason or "failed")


def _replay_ask(stage: Any, record: Any) -> Any:
    ascents = getattr(stage, "ascents", None)
    if ascents is not None:
        stage._merge_check()
        for ascent in ascents:
            if not ascent.stopped and ascent._queue:
                x = ascent.space.clip(ascent.space.denormalize(np.array(ascent._queue[:1])))[0]
                if np.allclose(x, record.x, rtol=0, atol=1e-12 * float(np.max(ascent.space.width))):
                    (c,) = ascent.ask(1)
                    return c
        raise RuntimeError(f"cannot resume the multistart stage: record {record.id} matches no ascent's next point")
    got = stage.ask(1)
    if not got:
        raise RuntimeError(f"cannot resume the {stage.name} stage: it asks nothing where record {record.id} was asked")
    if got[0].id != record.id or not np.allclose(got[0].x, record.x, rtol=0, atol=1e-9):
        raise RuntimeError(
            f"cannot resume the {stage.name} stage: it asks {got[0].x.tolist()} where record "
            f"{record.id} holds {record.x.tolist()}"
        )
    return got[0]


def _replay_tell(stage: Any, record: Any) -> None:
    if record.status == "evaluated":
        stage.tell(record.id, record.value)
    else:
        stage.tell_failure(record.id, record.reason or "failed")


def _rebind(stage: Any, archive: Any) -> None:
    for part in getattr(stage, "ascents", None) or [stage]:
        part.archive = archive
    if hasattr(stage, "archive"):
        stage.archive = archive
