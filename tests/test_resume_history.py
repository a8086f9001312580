"""A resumed run's records and history equal the uninterrupted run's, field by field, in both modes
and whatever the driver's ``ask(n)`` (a new optimizer on the file stands for a kill: every write is committed)."""

import numpy as np
import pytest

import tao_opt
from tao_opt import Archive, TAOptimizer
from tao_opt.stopping import MaxEvaluations, MaxGenerations


def f(x):
    return float(np.cos(3 * x).sum() - np.sum(x**2) + 0.01 * np.sin(1e4 * x.sum()))


def run(path, *, mode, n, kills, reopen_each_ask=False, budget=120):
    def make():
        return TAOptimizer([(-1, 1)] * 3, population_size=8, seed=5, archive=path, mode=mode,
                           stop_rules=[MaxEvaluations(budget), MaxGenerations(40)], follow_up=False)

    opt, told = make(), 0
    while not opt.stop():
        if reopen_each_ask:
            opt = make()
        batch = opt.ask(n) if n else opt.ask()
        for c in batch:
            opt.tell(c, f(c.x))
            told += 1
            if told in kills:
                opt = make()  # abandon this one mid-batch: what a kill leaves behind
                break
    with Archive(path) as archive:
        records = [(r.id, tuple(r.x), r.generation, r.status, r.value, r.source) for r in archive.records()]
        history = [{k: v for k, v in row.items() if not k.endswith("_seconds")} for row in archive.history()]
    return records, history


# steady-state ask(2) lies between ask(1) and ask(3), which are kept
@pytest.mark.parametrize("mode,n", [("generational", None), ("generational", 3), ("steady-state", None),
                                    ("steady-state", 1), ("steady-state", 3)])
def test_interrupted_runs_keep_records_and_history_field_by_field(tmp_path, mode, n):
    expected = run(tmp_path / "a.sqlite", mode=mode, n=n, kills=set())
    again = run(tmp_path / "b.sqlite", mode=mode, n=n, kills={3, 10, 17, 30, 31, 45, 60, 77, 90})
    assert again[0] == expected[0]
    # the monitor's replicates are among them, all evaluated (a steady-state request becomes a record when asked)
    replicates = [r for r in expected[0] if r[5] == "replicate"]
    assert replicates and all(r[3] == "evaluated" for r in replicates)
    assert again[1] == expected[1] and len(expected[1]) >= 10


def test_reopened_before_every_generation_the_history_is_the_same(tmp_path):
    expected = run(tmp_path / "a.sqlite", mode="generational", n=None, kills=set(), budget=120)
    again = run(tmp_path / "b.sqlite", mode="generational", n=None, kills=set(), reopen_each_ask=True, budget=120)
    assert len(expected[1]) >= 10  # generations of 8 (and the monitor's replicates), each reopened
    assert again == expected  # the monitor's warm start (depth search) is resumed too


def test_a_finished_run_is_not_reopened_silently_by_a_larger_budget(tmp_path):
    def f(x):
        return -float(np.sum((x - 0.3) ** 2))

    path = tmp_path / "r.sqlite"
    first = tao_opt.maximize(f, [(0, 1)] * 2, archive=path, max_evaluations=60, seed=1, progress=False)
    assert first.nfev == 60
    # before, it returned at once with nfev 60 while opt.max_evaluations said 1000
    with pytest.raises(ValueError, match="max_evaluations=1000 is larger than the budget of 60"):
        tao_opt.maximize(f, [(0, 1)] * 2, archive=path, max_evaluations=1000, seed=1, progress=False)
    again = tao_opt.maximize(f, [(0, 1)] * 2, archive=path, max_evaluations=60, seed=1, progress=False)
    assert again.nfev == 60 and np.array_equal(again.x, first.x)  # the same budget: the same answer, no evaluation


def test_a_finished_run_with_a_users_budget_rule_runs_again_and_unlimited_is_refused(tmp_path):
    def f(x):
        return -float(np.sum((x - 0.3) ** 2))

    path = tmp_path / "r.sqlite"
    rules = [MaxEvaluations(60)]
    first = tao_opt.maximize(f, [(0, 1)] * 2, archive=path, stop_rules=rules, seed=1, progress=False)
    # the user's rule is not the run's budget: the same script again returns the same answer (it raised before)
    again = tao_opt.maximize(f, [(0, 1)] * 2, archive=path, stop_rules=rules, seed=1, progress=False)
    assert again.nfev == first.nfev and np.array_equal(again.x, first.x)
    budget = tmp_path / "b.sqlite"
    tao_opt.maximize(f, [(0, 1)] * 2, archive=budget, max_evaluations=60, seed=1, progress=False)
    with pytest.raises(ValueError, match="max_evaluations=None is larger than the budget of 60"):
        tao_opt.maximize(f, [(0, 1)] * 2, archive=budget, seed=1, progress=False)
