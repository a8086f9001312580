"""run(): generational and asynchronous driving of an ask/tell optimizer, with a fake optimizer."""

import concurrent.futures as cf
import os
import threading
from pathlib import Path

import numpy as np
import pytest

from helpers.fake_optimizer import FakeOptimizer
from tao_opt.adapters.evaluators import VectorizedEvaluator
from tao_opt.adapters.runner import RunEvent, run


def neg_sum(x):
    return -float(np.sum(x))


def expected(opt, cid):
    return neg_sum(np.array([0.1 * cid + 0.05 * j for j in range(opt.dim)]))


def fails_for_odd_ids(x):
    if round(x[0] * 10) % 2:
        raise ValueError(f"diverged at {x[0]:.1f}")
    return 1.0


def test_generational_with_threads():
    opt = FakeOptimizer(generations=3, size=4)
    with cf.ThreadPoolExecutor(max_workers=2) as pool:
        stats = run(opt, neg_sum, executor=pool)
    assert stats.n_told == 12 and stats.n_failed == 0 and stats.n_resubmitted == 0 and stats.decision
    assert sorted(opt.values) == list(range(12))
    assert all(opt.values[i] == pytest.approx(expected(opt, i)) for i in range(12))
    # asks of the next generation came only after the previous one was all told
    assert [returned for _, returned, _ in opt.ask_calls if returned] == [4, 4, 4]
    assert sorted(stats.told_ids) == list(range(12)) and opt.pending == []


def test_default_process_pool():
    opt = FakeOptimizer(generations=2, size=3)
    stats = run(opt, neg_sum)
    assert stats.n_told == 6 and sorted(opt.values) == list(range(6))
    assert opt.values[5] == pytest.approx(expected(opt, 5))


def test_failures_are_told_with_reasons():
    opt = FakeOptimizer(generations=1, size=4)
    with cf.ThreadPoolExecutor(max_workers=2) as pool:
        stats = run(opt, fails_for_odd_ids, executor=pool)
    assert stats.n_failed == 2 and sorted(opt.failures) == [1, 3] and sorted(opt.values) == [0, 2]
    assert opt.failures[3] == "ValueError: diverged at 0.3"


def test_asynchronous_keeps_slots_full():
    opt = FakeOptimizer(steady=True, max_tells=10)
    with cf.ThreadPoolExecutor(max_workers=3) as pool:
        stats = run(opt, neg_sum, executor=pool, asynchronous=True)
    # default max_in_flight = the pool's 3 workers: each ask fills exactly the free slots
    assert opt.ask_calls[0] == (3, 3, 0)
    assert all(n + before == 3 and returned == n for n, returned, before in opt.ask_calls)
    assert stats.n_told == opt.n_told >= 10 and opt.pending == []
    assert len(set(opt.tell_order)) == len(opt.tell_order)


def test_max_in_flight_in_generational_mode():
    opt = FakeOptimizer(generations=2, size=5)
    with cf.ThreadPoolExecutor(max_workers=4) as pool:
        run(opt, neg_sum, executor=pool, max_in_flight=2)
    assert max(before + returned for _, returned, before in opt.ask_calls) == 2
    assert opt.n_told == 10


def test_vectorized_evaluator_gets_whole_asks():
    calls = []
    lock = threading.Lock()

    def batch(X):
        with lock:
            calls.append(len(X))
        return -X.sum(axis=1)

    opt = FakeOptimizer(generations=2, size=6)
    with cf.ThreadPoolExecutor(max_workers=2) as pool:
        run(opt, VectorizedEvaluator(batch), executor=pool)
    assert calls == [6, 6]
    assert opt.values[7] == pytest.approx(expected(opt, 7))


def test_vectorized_batch_size_splits():
    calls = []
    opt = FakeOptimizer(generations=1, size=5)
    with cf.ThreadPoolExecutor(max_workers=1) as pool:
        run(opt, VectorizedEvaluator(lambda X: calls.append(len(X)) or X[:, 0], batch_size=2), executor=pool)
    assert sorted(calls) == [1, 2, 2] and opt.n_told == 5


def test_stop_drains_running_evaluations():
    opt = FakeOptimizer(steady=True, max_tells=1)
    with cf.ThreadPoolExecutor(max_workers=4) as pool:
        stats = run(opt, neg_sum, executor=pool, asynchronous=True)
    assert stats.n_told == 4 and opt.pending == [] and len(opt.ask_calls) == 1


def test_progress_events():
    events = []
    opt = FakeOptimizer(generations=1, size=3)
    with cf.ThreadPoolExecutor(max_workers=1) as pool:
        run(opt, fails_for_odd_ids, executor=pool, progress=events.append)
    assert [e.n_told for e in events] == [1, 2, 3]
    assert events[-1].n_failed == 1 and isinstance(events[0], RunEvent)


def test_interrupt_cancels_and_keeps_told_results():
    opt = FakeOptimizer(generations=1, size=8)
    release = threading.Event()

    def objective(x):
        if x[0] > 0.25:  # ids 3..7 wait until the interrupt happened
            release.wait(10)
        return 1.0

    def interrupt(event):
        if event.n_told == 3:
            raise KeyboardInterrupt

    with cf.ThreadPoolExecutor(max_workers=2) as pool:
        with pytest.raises(KeyboardInterrupt):
            run(opt, objective, executor=pool, progress=interrupt)
        release.set()
    assert sorted(opt.values) == [0, 1, 2]
    assert sorted(c.id for c in opt.pending) == [3, 4, 5, 6, 7]


class Starving(FakeOptimizer):
    def ask(self, n=None):
        return []


def test_optimizer_that_waits_forever_is_an_error():
    with cf.ThreadPoolExecutor(max_workers=1) as pool:
        with pytest.raises(RuntimeError, match="returned no candidate while no evaluation was running"):
            run(Starving(), neg_sum, executor=pool)


def test_unpicklable_objective_is_refused_before_anything_is_asked():
    opt = FakeOptimizer(generations=1, size=2)
    with pytest.raises(TypeError, match="cannot be sent to a process pool.*ThreadPoolExecutor"):
        run(opt, lambda x: 1.0)
    assert opt.n_told == 0 and len(opt.pending) == 0
    with cf.ThreadPoolExecutor(max_workers=2) as pool:  # a thread pool takes the same lambda
        run(opt, lambda x: 1.0, executor=pool)
    assert opt.n_told == 2


def die_once(x, marker_dir):
    marker = Path(marker_dir) / f"{x[0]:.3f}"
    if x[0] > 0.15 and not marker.exists():
        marker.write_text("died")
        os._exit(13)
    return float(x[0])


def die_always(x):
    if x[0] > 0.15:
        os._exit(13)
    return float(x[0])


class DieOnce:
    """Picklable evaluator-free callable: a partial of die_once."""

    def __init__(self, marker_dir):
        self.marker_dir = str(marker_dir)

    def __call__(self, x):
        return die_once(x, self.marker_dir)


def test_process_pool_worker_death_is_resubmitted(tmp_path):
    opt = FakeOptimizer(generations=1, size=4)
    stats = run(opt, DieOnce(tmp_path), max_in_flight=1)
    assert sorted(opt.values) == [0, 1, 2, 3] and opt.failures == {}
    assert stats.n_resubmitted == 2  # ids 2 and 3 died once each
    assert opt.values[3] == pytest.approx(0.3) and len(opt.tell_order) == 4


def test_process_pool_worker_death_twice_is_a_failure():
    opt = FakeOptimizer(generations=1, size=3)
    stats = run(opt, die_always, max_in_flight=1, retries=1)
    assert sorted(opt.values) == [0, 1] and list(opt.failures) == [2]
    assert opt.failures[2].startswith("worker lost during evaluation (2 attempts): BrokenProcessPool")
    assert stats.n_resubmitted == 1


def test_retries_zero_fails_at_once():
    opt = FakeOptimizer(generations=1, size=3)
    stats = run(opt, die_always, max_in_flight=1, retries=0)
    assert list(opt.failures) == [2] and "(1 attempt)" in opt.failures[2] and stats.n_resubmitted == 0


def test_validation():
    opt = FakeOptimizer()
    with pytest.raises(TypeError, match="optimizer must be an ask/tell optimizer.*lacks \\['tell_failure'\\]"):
        run(type("Half", (), {"ask": len, "tell": len, "stop": len})(), neg_sum)
    with pytest.raises(ValueError, match="max_in_flight must be an integer >= 1 or None, got 0"):
        run(opt, neg_sum, max_in_flight=0)
    with pytest.raises(ValueError, match="retries must be an integer >= 0, got -1"):
        run(opt, neg_sum, retries=-1)
    with pytest.raises(TypeError, match="executor must be a concurrent.futures.Executor.*got str"):
        run(opt, neg_sum, executor="dask")
    with pytest.raises(TypeError, match="progress must be callable"):
        run(opt, neg_sum, progress=3)
    assert opt.ask_calls == []


def die_for_the_last(x):
    if x[0] > 0.25:  # only candidate 3 of FakeOptimizer(size=4): its worker dies on every attempt
        os._exit(13)
    return float(x[0])


@pytest.mark.parametrize("users_pool", [False, True])
def test_a_lost_worker_costs_only_its_own_candidate(users_pool):
    opt = FakeOptimizer(generations=1, size=4)
    if users_pool:
        pool = cf.ProcessPoolExecutor(2)
        try:
            stats = run(opt, die_for_the_last, executor=pool, retries=1)
        finally:
            pool.shutdown(wait=False, cancel_futures=True)
    else:
        stats = run(opt, die_for_the_last, retries=1)
    assert sorted(opt.values) == [0, 1, 2]  # the candidates beside the culprit were evaluated, not failed
    assert list(opt.failures) == [3] and opt.failures[3].startswith("worker lost during evaluation (2 attempts)")
    assert len(opt.tell_order) == 4 and stats.n_told == 4  # nothing left pending


def _run_in_a_thread(limit, *args, **kwargs):
    """``run(*args, **kwargs)`` in a daemon thread: ("returned", stats), ("raised", exc), or None when it hung."""
    out = []

    def target():
        try:
            out.append(("returned", run(*args, **kwargs)))
        except BaseException as exc:  # noqa: BLE001 (handed to the test)
            out.append(("raised", exc))

    worker = threading.Thread(target=target, daemon=True)
    worker.start()
    worker.join(limit)
    return out[0] if out else None


def test_a_pool_shut_down_with_cancel_futures_behind_the_run_is_a_clear_error_not_a_hang():
    # shutdown(cancel_futures=True) leaves the queued futures CANCELLED but not notified: cf.wait never woke for them
    opt = FakeOptimizer(generations=1, size=4)
    pool = cf.ThreadPoolExecutor(max_workers=1)

    def objective(x):
        if x[0] < 0.05:  # candidate 0: a clean-up handler shuts the pool down while 1..3 are queued
            pool.shutdown(wait=False, cancel_futures=True)
        return 1.0

    outcome = _run_in_a_thread(10, opt, objective, executor=pool)
    assert outcome is not None, "run() hung on futures cancelled behind its back"
    kind, exc = outcome
    assert kind == "raised" and isinstance(exc, RuntimeError)
    assert "refused an evaluation" in str(exc) and "after shutdown" in str(exc) and "ThreadPoolExecutor" in str(exc)
    # nothing lost, nothing told twice: the cancelled candidates stay pending
    assert list(opt.values) == [0] and sorted(c.id for c in opt.pending) == [1, 2, 3]


class CancellingExecutor(cf.Executor):
    """Hands back futures already cancelled (never notified): a custom executor dropping its work."""

    n_workers = 2

    def submit(self, fn, /, *args, **kwargs):
        future = cf.Future()
        future.cancel()
        return future


def test_futures_handed_back_cancelled_are_lost_evaluations_not_a_hang():
    opt = FakeOptimizer(generations=1, size=2)
    outcome = _run_in_a_thread(10, opt, neg_sum, executor=CancellingExecutor(), retries=1)
    assert outcome is not None, "run() hung on futures handed back cancelled"
    kind, stats = outcome
    assert kind == "returned" and stats.n_told == 2 and stats.n_failed == 2 and stats.n_resubmitted == 2
    assert sorted(opt.failures) == [0, 1]
    assert opt.failures[0] == "worker lost during evaluation (2 attempts): CancelledError"


class WrongResults(cf.Executor):
    """Futures holding the bare value, or a list of bare values, instead of the task's list of EvalResult."""

    n_workers = 2

    def __init__(self, as_list):
        self.as_list = as_list

    def submit(self, fn, /, *args, **kwargs):
        future = cf.Future()
        future.set_running_or_notify_cancel()
        future.set_result([1.0] * len(args[2]) if self.as_list else 1.0)
        return future


@pytest.mark.parametrize("as_list, held", [(False, "held float 1.0"), (True, "held a list holding float")])
def test_an_executor_whose_futures_hold_the_wrong_thing_is_named(as_list, held):
    opt = FakeOptimizer(generations=1, size=2)
    expected = f"a future of the executor .*WrongResults.* {held}, not the list of EvalResult"
    with pytest.raises(TypeError, match=expected):
        run(opt, neg_sum, executor=WrongResults(as_list))
    assert opt.values == {} and opt.failures == {} and sorted(c.id for c in opt.pending) == [0, 1]
