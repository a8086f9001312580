from dataclasses import dataclass, field

import pytest

from tao_opt.stopping import (
    FailureStreak,
    MaxEvaluations,
    MaxGenerations,
    ResolutionConvergence,
    Stagnation,
    StopDecision,
    StopReason,
    TargetValue,
)
from tao_opt.stopping.base import check_rules


@dataclass
class Run:
    maximize: bool = True
    n_evaluations: int = 0
    generation: int = 0
    space: None = None
    best_values: list = field(default_factory=list)
    history: list = field(default_factory=list)


def test_decision_is_falsy_without_reasons_and_carries_figures():
    assert not StopDecision()
    decision = check_rules([MaxEvaluations(10), MaxGenerations(5)], Run(n_evaluations=12, generation=3))
    assert decision and decision.rules == ["max-evaluations"]
    assert decision.reasons[0].figures == {"n_evaluations": 12, "max_evaluations": 10}
    assert "12 evaluations" in str(decision)
    assert decision.to_dict()["stop"] is True


def test_max_generations_and_target_respect_the_sense():
    assert MaxGenerations(3).check(Run(generation=3))
    assert not MaxGenerations(3).check(Run(generation=2))
    assert TargetValue(1.0).check(Run(best_values=[0.5, 1.2]))
    assert not TargetValue(1.0).check(Run(best_values=[0.5, 0.9]))
    assert TargetValue(1.0).check(Run(maximize=False, best_values=[3.0, 0.8]))
    assert not TargetValue(1.0).check(Run(maximize=False, best_values=[3.0, 1.2]))


def test_stagnation_measures_improvement_over_the_window():
    rule = Stagnation(tol=0.1, generations=2)
    assert rule.check(Run(best_values=[1.0, 1.05, 1.08])) is not None  # +0.08 over 2 generations
    assert rule.check(Run(best_values=[1.0, 1.05, 1.2])) is None
    assert rule.check(Run(best_values=[1.0, 1.0])) is None  # window not yet full
    reason = Stagnation(tol=0.1, generations=1).check(Run(maximize=False, best_values=[5.0, 4.95]))
    assert isinstance(reason, StopReason) and reason.figures["improvement"] == pytest.approx(0.05)


@pytest.mark.parametrize("make", [lambda: MaxEvaluations(0), lambda: MaxGenerations(-1), lambda: MaxEvaluations(2.5),
                                  lambda: Stagnation(tol=-1), lambda: TargetValue(float("nan"))])
def test_bad_rule_arguments_are_rejected(make):
    with pytest.raises(ValueError):
        make()


def _row(best, mean, noise=1.3e-9, deterministic=True):
    return {"best_value": best, "elite_mean": mean, "elite_size": 15, "noise_level": noise,
            "deterministic": deterministic}


def test_resolution_convergence_needs_a_noise_free_elite_at_the_best_value_and_a_stall():
    rule = ResolutionConvergence()
    flat = [_row(1.3, 1.3 - 2e-9) for _ in range(3)]
    reason = rule.check(Run(history=flat))
    assert reason is not None and reason.figures["elite_spread"] == pytest.approx(2e-9)
    assert rule.check(Run(history=flat[:2])) is None  # k + 1 rows are needed
    # the elite 11 N_L below the best: not converged to the tolerance
    assert rule.check(Run(history=[_row(1.3, 1.3 - 11 * 1.3e-9) for _ in range(3)])) is None
    # exact ties are a flat region (a needle's plateau), not convergence: no stop (it stopped at value 0 before)
    assert rule.check(Run(history=[_row(0.0, 0.0, noise=1e-300) for _ in range(3)])) is None
    assert rule.check(Run(history=[_row(1.3, 1.3) for _ in range(3)])) is None
    # noisy rows never agree, however tight the elite
    assert rule.check(Run(history=[_row(1.3, 1.3, noise=0.01, deterministic=False) for _ in range(3)])) is None
    # still improving by more than N_L per window: not stalled
    climbing = [_row(1.3 + 1e-6 * g, 1.3 + 1e-6 * g) for g in range(3)]
    assert rule.check(Run(history=climbing)) is None
    # minimising: the stall is in the user's sense
    assert rule.check(Run(maximize=False, history=[_row(2.0 - 1e-6 * g, 2.0 - 1e-6 * g) for g in range(3)])) is None
    assert rule.check(Run(maximize=False, history=[_row(2.0, 2.0 + 1e-9) for _ in range(3)])) is not None


@pytest.mark.parametrize("kw", [{"generations": 0}, {"generations": True}, {"factor": 0}, {"factor": float("inf")},
                                {"factor": "10"}])
def test_resolution_convergence_arguments_are_checked(kw):
    with pytest.raises(ValueError, match=next(iter(kw))):
        ResolutionConvergence(**kw)


def test_failure_streak_stops_when_every_result_of_the_window_failed():
    rows = [{"n_evaluations": 50 * g, "n_failed": f} for g, f in zip(range(1, 5), (30, 70, 120, 170))]
    reason = FailureStreak(2).check(Run(history=rows))
    assert reason is not None and reason.figures == {"generations": 2, "failed": 100}
    assert FailureStreak(3).check(Run(history=rows)) is None  # the window reaches back to a successful result
    # no failure at all while duplicates merge (n_points stalls): no stop (it stopped on n_points before)
    merging = [{"n_evaluations": 50 * g, "n_points": 30, "n_failed": 0} for g in range(1, 5)]
    assert FailureStreak(2).check(Run(history=merging)) is None
    assert FailureStreak(2).check(Run(history=[{"n_evaluations": 50 * g} for g in range(1, 5)])) is None
    with pytest.raises(ValueError, match="generations"):
        FailureStreak(0)
