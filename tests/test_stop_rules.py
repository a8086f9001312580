from dataclasses import dataclass, field

import pytest

from tao_opt.stopping import MaxEvaluations, MaxGenerations, Stagnation, StopDecision, StopReason, TargetValue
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
