"""Dask distributed: a real LocalCluster (2 worker processes), lost workers, each result told once."""

import contextlib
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

# one worker runs this module (setup.cfg: --dist loadgroup), so the shared cluster starts once
pytestmark = pytest.mark.xdist_group("dask")


def start_cluster():
    # allowed-failures=0: Dask does not silently rerun a task whose worker died, so the
    # runner's own policy (retries per candidate id) is what the tests see.
    with dask.config.set({"distributed.scheduler.allowed-failures": 0}):
        cluster = distributed.LocalCluster(
            n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0", silence_logs=40
        )
    return cluster, distributed.Client(cluster)


@contextlib.contextmanager
def cluster_client():
    cluster, client = start_cluster()
    try:
        yield client
    finally:
        client.close()
        cluster.close()


@pytest.fixture(scope="module")
def client():
    """A cluster shared by the tests that never kill a worker."""
    with cluster_client() as c:
        yield c


@pytest.fixture
def fresh_client():
    """A cluster of its own for a test that kills workers.

    Why not the shared one: a Dask nanny does not restart a worker that dies while the
    nanny is still starting it (distributed's ``Nanny._on_worker_exit`` skips the restart
    in state ``starting``); under load a killed, restarted worker that is killed again
    at once can stay gone, and the next test would wait for it in vain (the 60 s
    ``WorkerStartTimeoutError`` seen before). Each killing test below also keeps at
    least one original worker alive, so that its run never depends on a restart.
    """
    with cluster_client() as c:
        yield c


def key(x):
    return hashlib.sha1(np.asarray(x, dtype=float).tobytes()).hexdigest()[:16]


def neg_sum(x):
    return -float(np.sum(x))


class DieFirstTime:
    """Kills its worker process the first time any point reaches it (one death per run)."""

    def __init__(self, marker):
        self.marker = str(marker)

    def __call__(self, x):
        try:
            fd = os.open(self.marker, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
        except FileExistsError:
            return -float(np.sum((x - 0.3) ** 2))
        os.write(fd, key(x).encode())
        os.close(fd)
        os.kill(os.getpid(), signal.SIGKILL)


class DieAt:
    """Exits its worker process whenever it is given the point ``target``."""

    def __init__(self, target):
        self.target = [float(v) for v in target]

    def __call__(self, x):
        if np.allclose(x, self.target, rtol=0, atol=1e-12):
            os._exit(17)
        return float(x[0])


class SlowWithPid:
    def __init__(self, pid_dir):
        self.pid_dir = str(pid_dir)

    def __call__(self, x):
        (Path(self.pid_dir) / f"{os.getpid()}-{key(x)}").write_text("running")
        time.sleep(1.5)
        return float(x[0])


def process_gone(pid):
    try:
        state = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return True
    return state[state.rfind(")") + 2] in "ZX"


def wait_until(predicate, limit=10.0):
    deadline = time.monotonic() + limit
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(0.05)
    return False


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
    client.wait_for_workers(2, timeout=60)
    ex = DaskExecutor(client)
    assert ex.n_workers == 2
    assert ex.submit(pow, 2, 10).result(timeout=30) == 1024
    with pytest.raises(TypeError, match=r"unsupported DaskExecutor arguments \['pure'\]"):
        DaskExecutor(client, pure=True)
    with pytest.raises(TypeError, match="client must be a dask.distributed.Client, got str"):
        DaskExecutor("tcp://scheduler:8786")


def test_resources_no_worker_offers_are_logged(client, caplog):
    client.wait_for_workers(2, timeout=60)
    with caplog.at_level("WARNING", logger="tao_opt"):
        DaskExecutor(client, resources={"licence": 1})
    assert "no worker of the cluster offers the resources {'licence': 1}" in caplog.text
    caplog.clear()
    with caplog.at_level("WARNING", logger="tao_opt"):
        DaskExecutor(client)
    assert "offers the resources" not in caplog.text


def test_missing_dask_names_the_extra(monkeypatch):
    monkeypatch.setitem(sys.modules, "distributed", None)
    with pytest.raises(ImportError, match=r"install the 'dask' extra, pip install 'tao-opt\[dask\]'"):
        import_distributed()


def test_taoptimizer_worker_dies_once_resubmitted(fresh_client, tmp_path):
    from tao_opt import TAOptimizer
    from tao_opt.stopping.rules import MaxEvaluations

    opt = TAOptimizer([(0, 1), (0, 1)], population_size=4, seed=3, monitor=None, stop_rules=[MaxEvaluations(8)])
    marker = tmp_path / "died"
    stats = run(opt, DieFirstTime(marker), executor=DaskExecutor(fresh_client), max_in_flight=1)
    records = check_archive(opt, stats)
    assert marker.exists() and stats.n_resubmitted == 1
    assert all(r.status == "evaluated" for r in records) and stats.n_failed == 0
    assert len(records) == stats.n_told == 8
    # the resubmitted candidate got its own value, computed in a live worker
    victim = next(r for r in records if key(r.x) == marker.read_text())
    assert victim.value == pytest.approx(-float(np.sum((victim.x - 0.3) ** 2)))


def test_taoptimizer_worker_dies_twice_marks_failed(fresh_client):
    from tao_opt import TAOptimizer
    from tao_opt.stopping.rules import MaxEvaluations

    def optimizer():
        return TAOptimizer([(0, 1)], population_size=4, seed=5, monitor=None, stop_rules=[MaxEvaluations(4)],
                           max_evaluations=4)  # the run's budget: the failed candidate's replacement is not asked

    # the twin asks the same seeded first generation: its largest point kills every worker it reaches
    target = max((c.x for c in optimizer().ask()), key=lambda x: x[0])
    opt = optimizer()
    stats = run(opt, DieAt(target), executor=fresh_client, max_in_flight=1, retries=1)
    records = check_archive(opt, stats)
    failed = [r for r in records if r.status == "failed"]
    assert [list(r.x) for r in failed] == [list(target)]
    assert stats.n_failed == 1 and stats.n_resubmitted == 1 and stats.n_told == 4
    assert failed[0].reason.startswith("worker lost during evaluation (2 attempts): KilledWorker")
    assert all(r.value == pytest.approx(r.x[0]) for r in records if r.status == "evaluated")


def test_worker_killed_from_outside_mid_evaluation(fresh_client, tmp_path):
    worker_pids = set(fresh_client.run(os.getpid).values())
    assert len(worker_pids) == 2
    opt = FakeOptimizer(generations=1, size=3)
    killed = []
    finished = threading.Event()

    def killer():
        while not finished.is_set() and not killed:
            for entry in tmp_path.iterdir():
                pid = int(entry.name.split("-")[0])
                if pid in worker_pids:
                    os.kill(pid, signal.SIGKILL)
                    killed.append(pid)
                    return
            time.sleep(0.02)

    thread = threading.Thread(target=killer)
    thread.start()
    try:
        stats = run(opt, SlowWithPid(tmp_path), executor=fresh_client, max_in_flight=2)
    finally:
        finished.set()
        thread.join()
    assert len(killed) == 1
    assert sorted(opt.values) == [0, 1, 2] and opt.failures == {}
    assert [opt.values[i] for i in range(3)] == pytest.approx([0.0, 0.1, 0.2])
    assert 1 <= stats.n_resubmitted <= 2 and len(opt.tell_order) == 3 == len(set(opt.tell_order))
    assert wait_until(lambda: process_gone(killed[0]))
