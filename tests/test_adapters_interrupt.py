"""Ctrl-C: a real run in a subprocess gets SIGINT; the archive stays consistent and a resume asks the rest."""

import concurrent.futures as cf
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import tao_opt

DRIVER = Path(__file__).resolve().parent / "helpers" / "interrupt_driver.py"


def wait_until(predicate, limit=60.0):
    deadline = time.monotonic() + limit
    while time.monotonic() < deadline:
        if predicate():
            return
        time.sleep(0.05)
    raise AssertionError("condition not reached")


def group_members(pgid):
    """Live (non-zombie) processes of process group ``pgid``."""
    members = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                stat = (entry / "stat").read_text()
            except OSError:
                continue
            fields = stat[stat.rfind(")") + 2 :].split()
            if int(fields[2]) == pgid and fields[0] not in ("Z", "X"):
                members.append(int(entry.name))
    return members


def fast(x):
    return -float(np.sum((np.asarray(x) - 0.4) ** 2))


def test_sigint_leaves_archive_consistent_and_resume_asks_again(tmp_path):
    from tao_opt import TAOptimizer
    from tao_opt.archive import Archive
    from tao_opt.adapters.runner import run

    sys.path.insert(0, str(DRIVER.parent))
    try:
        import interrupt_driver
    finally:
        sys.path.remove(str(DRIVER.parent))

    path = tmp_path / "run.sqlite"
    work = tmp_path / "work"
    work.mkdir()
    proc = subprocess.Popen(
        [sys.executable, str(DRIVER), str(path), str(work)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, start_new_session=True,
    )
    try:
        # three results told, and every pool worker (one per CPU, the default) busy with a slow one
        started = 3 + min(3, os.cpu_count() or 1)
        wait_until(lambda: len(list(work.glob("told-*"))) == 3 and len(list(work.glob("slot-*"))) == started)
        os.kill(proc.pid, signal.SIGINT)  # only the driver: it must stop its own workers
        _, stderr = proc.communicate(timeout=120)  # a guard: the evaluations sleep 600 s
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    assert proc.returncode != 0 and b"KeyboardInterrupt" in stderr
    # the pool's workers (blocked in 600 s evaluations) were terminated with the run
    wait_until(lambda: group_members(proc.pid) == [], limit=10)

    told_ids = sorted(int(p.name.split("-")[1]) for p in work.glob("told-*"))
    archive = Archive(path)
    records = archive.records()
    assert len(records) == 6 and archive.n_evaluated == 3 and archive.n_failed == 0
    assert sorted(r.id for r in records if r.status == "evaluated") == told_ids
    unfinished = sorted(r.id for r in records if r.status == "pending")
    assert len(unfinished) == 3 and all(r.ask_time is not None for r in records)
    told_values = {r.id: r.value for r in records if r.status == "evaluated"}
    archive.close()

    opt = TAOptimizer([(0, 1), (0, 1)], **interrupt_driver.settings(str(path)))
    again = opt.ask()
    assert sorted(c.id for c in again) == unfinished
    for c in again:
        opt.tell(c, fast(c.x))
    with cf.ThreadPoolExecutor(max_workers=2) as pool:
        stats = run(opt, fast, executor=pool)
    assert stats.decision and opt.n_evaluations >= 12
    records = opt.archive.records()
    assert all(r.status == "evaluated" for r in records if r.ask_time is not None)
    assert {r.id: r.value for r in records if r.id in told_values} == told_values
    assert len({r.id for r in records}) == len(records)


def test_an_interrupt_in_a_serial_run_keeps_the_results_already_computed(tmp_path):
    calls = [0]

    def f(x):
        calls[0] += 1
        if calls[0] == 37:  # Ctrl-C during the 37th evaluation of the first generation (50)
            raise KeyboardInterrupt
        return fast(x)

    path = tmp_path / "run.sqlite"
    with pytest.raises(KeyboardInterrupt):
        tao_opt.maximize(f, [(0, 1)] * 2, archive=path, seed=1, progress=False)
    with tao_opt.Archive(path, read_only=True) as archive:
        # before, the whole batch was evaluated before anything was told: 0 evaluated, 50 pending
        assert (archive.n_evaluated, archive.n_pending) == (36, 14)
    resumed = tao_opt.maximize(fast, [(0, 1)] * 2, archive=path, seed=1, max_evaluations=100, progress=False)
    with tao_opt.Archive(path, read_only=True) as archive:
        assert resumed.nfev == 100 and archive.n_evaluated == 100  # the 36 count towards the budget
