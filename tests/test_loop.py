import threading
import time
from concurrent.futures import ProcessPoolExecutor, ThreadPoolExecutor

import numpy as np
import pytest

import tao_opt
from tao_opt.stopping import MaxGenerations


def paraboloid(x):
    return -float(np.sum((np.asarray(x) - 0.3) ** 2))


def flaky(x):
    if x[0] > 0.8:
        raise RuntimeError(f"solver diverged at {x[0]:.3f}")
    return paraboloid(x)


def test_maximize_returns_a_result_near_the_optimum():
    result = tao_opt.maximize(paraboloid, [(-1, 1)] * 2, max_evaluations=400, seed=0, monitor=None, population_size=20)
    assert result.n_evaluations == 400
    assert result.stop_reasons[0].rule == "max-evaluations"
    np.testing.assert_allclose(result.x, [0.3, 0.3], atol=0.05)
    assert result.value == pytest.approx(paraboloid(result.x))
    assert result.archive.n_evaluated == 400


def test_minimize_flips_the_sense():
    result = tao_opt.minimize(lambda x: -paraboloid(x), [(-1, 1)] * 2, max_evaluations=300, seed=1, monitor=None,
                              population_size=20)
    np.testing.assert_allclose(result.x, [0.3, 0.3], atol=0.08)
    assert result.value >= 0


def test_an_exception_fails_only_that_candidate_and_the_run_goes_on():
    result = tao_opt.maximize(flaky, [(-1, 1)] * 2, stop_rules=[MaxGenerations(4)], seed=2, monitor=None,
                              population_size=10)
    failed = result.archive.records(status="failed")
    assert failed and all(r.reason.startswith("RuntimeError: solver diverged at") for r in failed)
    assert all(r.x[0] > 0.8 for r in failed)
    assert result.optimizer.generation == 4


@pytest.mark.parametrize("executor_type", [ThreadPoolExecutor, ProcessPoolExecutor])
def test_an_executor_gives_the_same_run_as_serial_evaluation(executor_type):
    kw = dict(stop_rules=[MaxGenerations(3)], seed=3, monitor=None, population_size=8)
    serial = tao_opt.maximize(flaky, [(-1, 1)] * 2, **kw)
    with executor_type(max_workers=2) as pool:
        parallel = tao_opt.maximize(flaky, [(-1, 1)] * 2, executor=pool, **kw)
    a = [(r.id, tuple(r.x), r.status, r.value) for r in serial.archive.records()]
    b = [(r.id, tuple(r.x), r.status, r.value) for r in parallel.archive.records()]
    assert a == b


def test_bad_arguments_are_named():
    with pytest.raises(ValueError, match="func must be callable"):
        tao_opt.maximize(3, [(0, 1)])
    with pytest.raises(ValueError, match="executor must be a concurrent.futures.Executor"):
        tao_opt.maximize(paraboloid, [(0, 1)], executor="pool")


def test_progress_bar_counts_the_evaluations_on_stderr(capsys):
    pytest.importorskip("tqdm")
    tao_opt.maximize(paraboloid, [(-1, 1)] * 2, max_evaluations=60, seed=0, monitor=None, population_size=20,
                     progress=True)
    err = capsys.readouterr().err
    assert "60/60" in err and "best" in err


def test_progress_bar_is_off_when_stderr_is_not_a_terminal(capsys):
    tao_opt.maximize(paraboloid, [(-1, 1)] * 2, max_evaluations=40, seed=0, monitor=None, population_size=20)
    assert capsys.readouterr().err == ""


def test_bad_progress_argument_is_named():
    with pytest.raises(ValueError, match="progress must be"):
        tao_opt.maximize(paraboloid, [(-1, 1)] * 2, max_evaluations=40, progress="yes")


def test_a_lambda_for_a_process_pool_is_refused_with_advice():
    with ProcessPoolExecutor(max_workers=1) as pool:
        with pytest.raises(TypeError, match="cannot be sent to a process pool"):
            tao_opt.maximize(lambda x: 1.0, [(-1, 1)] * 2, max_evaluations=20, executor=pool)


@pytest.mark.parametrize("budget", [0, 2.5, True])
def test_bad_budget_is_named(budget):
    with pytest.raises(ValueError, match="max_evaluations must be an integer >= 1"):
        tao_opt.maximize(paraboloid, [(-1, 1)] * 2, max_evaluations=budget)


def test_numpy_integer_budget_and_the_maximize_option_clash():
    result = tao_opt.maximize(paraboloid, [(-1, 1)] * 2, max_evaluations=np.int64(40), seed=0, monitor=None,
                              population_size=20)
    assert result.n_evaluations == 40
    with pytest.raises(ValueError, match="use tao_opt.maximize or tao_opt.minimize"):
        tao_opt.maximize(paraboloid, [(-1, 1)] * 2, maximize=False)


def test_a_broken_evaluator_ends_the_run_instead_of_spending_the_budget():
    calls = [0]

    def f(x):
        calls[0] += 1
        if calls[0] > 30:
            raise RuntimeError("solver licence expired")
        return -float(np.sum((np.asarray(x) - 0.3) ** 2))

    result = tao_opt.maximize(f, [(0, 1)] * 2, max_evaluations=2000, seed=1, progress=False)
    # before: 2,000 evaluations, 1,970 of them failed, status 1 (the budget)
    assert result.nfev <= 400 and result.status == 2 and not result.success
    assert [r.rule for r in result.stop_reasons] == ["evaluations-failing", "final-answer"]
    assert result.optimizer.archive.n_evaluated == 30 and result.fun > -0.1


def test_steady_state_with_an_executor_keeps_its_workers_busy():
    lock, running, seen = threading.Lock(), [0], []

    def f(x):
        with lock:
            running[0] += 1
            seen.append(running[0])
        time.sleep(0.005)
        with lock:
            running[0] -= 1
        return -float(np.sum((np.asarray(x) - 0.3) ** 2))

    with ThreadPoolExecutor(4) as pool:
        result = tao_opt.maximize(f, [(0, 1)] * 2, max_evaluations=120, seed=1, mode="steady-state", executor=pool,
                                  progress=False, follow_up=False, stop_rules=[MaxGenerations(100)])
    assert result.nfev == 120
    assert max(seen) >= 3  # one evaluation at a time (max 1) once ask() returned one candidate and the runner waited


@pytest.mark.parametrize(
    "value, words",
    [
        (1e300, "objective returned 1e+300, beyond the largest magnitude accepted (1e+150"),
        (float("nan"), "objective returned a non-finite value nan"),
        (None, "objective returned None"),
    ],
)
def test_a_failure_says_why_the_value_was_refused(value, words):
    # 1e300 is finite: the failure said "non-finite value 1e+300" before; it is refused for its magnitude
    with pytest.raises(RuntimeError, match="no evaluation succeeded") as err:
        tao_opt.minimize(lambda x: value, [(-1, 1)], max_evaluations=20, seed=0, progress=False)
    assert words in str(err.value)

