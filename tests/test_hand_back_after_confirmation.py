"""A stage whose best and model point trail the GA's incumbent beyond the noise hands the run back to the GA,
which goes on to the budget without verdict stops (design record 0029), and a resumed run does the same.
Points within the noise of each other keep the stop (tests/test_pipeline.py's steady-state run)."""

import numpy as np

from tao_opt import Archive, TAOptimizer

X_PEAK = np.array([0.4, -0.7])
WEIGHTS = np.array([1.0, 30.0])
BUDGET = 450
SEED = 50  # a run whose stage and model point trail the GA's incumbent beyond the noise in its confirmation
VERDICTS = {"topology-convergence", "few-maxima-convergence", "boundary-convergence"}


def distance(x):
    """The cone's value above its tip (noise-free), in the metric of its weights."""
    return float(np.sqrt(np.sum(WEIGHTS * (np.asarray(x, dtype=float) - X_PEAK) ** 2)))


def value(c):
    """A sharp minimum (an ill-conditioned cone) whose noise scales with the value, keyed on the record."""
    z = np.random.default_rng([SEED, c.id]).standard_normal()
    return (1.0 + distance(c.x)) * (1.0 + 0.03 * z)


def make(path=None):
    return TAOptimizer([(-2.0, 2.0)] * 2, seed=SEED, maximize=False, max_evaluations=BUDGET, archive=path)


def drive(opt, kill_at=None, path=None):
    told = 0
    while not opt.stop():
        for c in opt.ask():
            opt.tell(c, value(c))
            told += 1
            if told == kill_at:
                opt = make(path)  # abandon this one mid-batch: what a kill leaves behind
                break
    return opt


def test_a_confirmation_the_gas_incumbent_wins_sends_the_run_on_to_the_budget():
    opt = drive(make())
    reasons = opt.stop().reasons
    rules = [r.rule for r in reasons]
    first = rules.index("confirmed")
    assert reasons[first].figures["winner"] == "ga"
    assert rules[first + 1] == "hand-back" and reasons[first + 1].figures["phase"] == "confirm"
    # no verdict ends the run again: the budget does, then the final confirmation
    assert not VERDICTS & set(rules[first + 1 :])
    assert rules[-3:] == ["max-evaluations", "confirmed", "final-answer"]
    assert opt._n_evaluations == BUDGET
    # noise-free, the answer is closer to the tip than the GA's incumbent that the stage could not improve
    # (the first confirmation's first point): 0.024 against 0.055 on this seed
    incumbent = next(r for r in opt.archive.records() if r.source == "confirm")
    assert distance(reasons[-1].figures["x"]) < 0.6 * distance(incumbent.x)


def test_a_run_killed_after_the_hand_back_resumes_without_verdict_stops(tmp_path):
    expected = drive(make(tmp_path / "a.sqlite"))
    left = next(r for r in expected.stop().reasons if r.rule == "hand-back").figures["left"]
    path = tmp_path / "b.sqlite"
    again = drive(make(path), kill_at=BUDGET - left + 7, path=path)
    assert again.stop().rules == expected.stop().rules
    with Archive(tmp_path / "a.sqlite") as a, Archive(path) as b:
        assert [(r.id, tuple(r.x), r.value, r.source) for r in a.records()] == [
            (r.id, tuple(r.x), r.value, r.source) for r in b.records()
        ]
