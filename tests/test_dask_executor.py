"""Dask distributed: a real LocalCluster (2 worker processes), lost workers, each result told once."""

import hashlib
import os
import signal
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

distributed = pytest.importorskip("distributed", reason="the dask extra is not installed")
import dask  # noqa: E402

from helpers.fake_optimizer import FakeOptimizer  # noqa: E402
from tao_opt.adapters.dask import DaskExecutor, import_distributed  # noqa: E402
from tao_opt.adapters.runner import run  # noqa: E402


@pytest.fixture(scope="module")
def client():
    # allowed-failures=0: Dask does not silently rerun a task whose worker died, so the
    # runner's own policy (retries per candidate id) is what the tests see.
    with dask.config.set({"distributed.scheduler.allowed-failures": 0}):
        cluster = distributed.LocalCluster(
            n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None, silence_logs=40
        )
        client = distributed.Client(cluster)
        try:
            yield client
        finally:
            client.close()
            cluster.close()


def wait_for_workers(client, n=2):
    client.wait_for_workers(n, timeout=60)


def key(x):
    return hashlib.sha1(np.asarray(x, dtype=float).tobytes()).hexdigest()[:16]


def neg_sum(x):
    return -float(np.sum(x))


class DieOnceAbove:
    """Kills its worker process the first time it sees a point with x[0] > threshold."""

    def __init__(self, marker_dir, threshold):
        self.marker_dir, self.threshold = str(marker_dir), threshold

    def __call__(self, x):
        marker = Path(self.marker_dir) / key(x)
        if x[0] > self.threshold and not marker.exists():
            marker.write_text(str(os.getpid()))
            os.kill(os.getpid(), signal.SIGKILL)
        return -float(np.sum((x - 0.3) ** 2))


def die_always_above(x):
    if x[0] > 0.75:
        os._exit(17)
    return float(x[0])


class SlowWithPid:
    def __init__(self, pid_dir):
        self.pid_dir = str(pid_dir)

    def __call__(self, x):
        (Path(self.pid_dir) / f"{os.getpid()}-{key(x)}").write_text("running")
        time.sleep(1.5)
        return float(x[0])


def check_archive(opt, stats):
    records = opt.archive.records()
    told = [r.id for r in records if r.status != "pending"]
    assert sorted(stats.told_ids) == sorted(told)  # each told once, and every told record came from this run
    assert len(set(stats.told_ids)) == len(stats.told_ids)
    # nothing handed out is left pending (a replacement created but never asked may be)
    assert opt.pending == [] and [r.id for r in records if r.status == "pending" and r.ask_time is not None] == []
    for r in records:
        assert (r.status == "evaluated") == (r.value is not None)
        assert (r.status == "failed") == (r.reason is not None)
    return records


def test_client_is_wrapped_and_evaluates(client):
    opt = FakeOptimizer(generations=2, size=4)
    stats = run(opt, neg_sum, executor=client)
    assert stats.n_told == 8 and stats.n_resubmitted == 0
    assert opt.values[6] == pytest.approx(-(0.6 + 0.65))


def test_dask_executor_properties(client):
    wait_for_workers(client)
    ex = DaskExecutor(client)
    assert ex.n_workers == 2
    assert ex.submit(pow, 2, 10).result(timeout=30) == 1024
    with pytest.raises(TypeError, match=r"unsupported DaskExecutor arguments \['pure'\]"):
        DaskExecutor(client, pure=True)
    with pytest.raises(TypeError, match="client must be a dask.distributed.Client, got str"):
        DaskExecutor("tcp://scheduler:8786")


def test_missing_dask_names_the_extra(monkeypatch):
    monkeypatch.setitem(sys.modules, "distributed", None)
    with pytest.raises(ImportError, match=r"install the 'dask' extra, pip install 'tao-opt\[dask\]'"):
        import_distributed()


def test_taoptimizer_worker_dies_once_resubmitted(client, tmp_path):
    from tao_opt import TAOptimizer
    from tao_opt.stopping.rules import MaxEvaluations

    wait_for_workers(client)
    opt = TAOptimizer([(0, 1), (0, 1)], population_size=4, seed=3, monitor=None, stop_rules=[MaxEvaluations(8)])
    markers = tmp_path / "markers"
    markers.mkdir()
    stats = run(opt, DieOnceAbove(markers, 0.5), executor=DaskExecutor(client), max_in_flight=1)
    records = check_archive(opt, stats)
    died = len(list(markers.iterdir()))
    assert died >= 1 and stats.n_resubmitted == died
    assert all(r.status == "evaluated" for r in records) and stats.n_failed == 0
    assert len(records) == stats.n_told >= 8


def test_taoptimizer_worker_dies_twice_marks_failed(client):
    from tao_opt import TAOptimizer
    from tao_opt.stopping.rules import MaxEvaluations

    wait_for_workers(client)
    opt = TAOptimizer([(0, 1)], population_size=4, seed=5, monitor=None, stop_rules=[MaxEvaluations(4)])
    stats = run(opt, die_always_above, executor=client, max_in_flight=1, retries=1)
    records = check_archive(opt, stats)
    failed = [r for r in records if r.status == "failed"]
    assert failed and stats.n_failed == len(failed) and stats.n_resubmitted == len(failed)
    assert all(r.x[0] > 0.75 for r in failed)
    assert all(r.x[0] <= 0.75 for r in records if r.status == "evaluated")
    assert all(r.reason.startswith("worker lost during evaluation (2 attempts): KilledWorker") for r in failed)


def test_worker_killed_from_outside_mid_evaluation(client, tmp_path):
    wait_for_workers(client)
    worker_pids = set(client.run(os.getpid).values())
    opt = FakeOptimizer(generations=1, size=3)
    killed = []

    def killer():
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and not killed:
            for entry in tmp_path.iterdir():
                pid = int(entry.name.split("-")[0])
                if pid in worker_pids:
                    os.kill(pid, signal.SIGKILL)
                    killed.append(pid)
                    return
            time.sleep(0.02)

    thread = threading.Thread(target=killer)
    thread.start()
    stats = run(opt, SlowWithPid(tmp_path), executor=client, max_in_flight=2)
    thread.join()
    assert len(killed) == 1
    assert sorted(opt.values) == [0, 1, 2] and opt.failures == {}
    assert 1 <= stats.n_resubmitted <= 2 and len(opt.tell_order) == 3
    wait_for_workers(client)
    assert killed[0] not in set(client.run(os.getpid).values())
