"""One writer per archive file: a second Archive, optimizer or process is refused, never silently overwrites."""

from __future__ import annotations

import contextlib
import os
import signal
import sqlite3
import subprocess
import sys
import textwrap

import pytest

from tao_opt import TAOptimizer
from tao_opt.archive import Archive
from tao_opt.archive.locking import ArchiveLockedError

HOLD = textwrap.dedent(
    """
    import sys
    from tao_opt.archive import Archive
    a = Archive(sys.argv[1])
    ids = a.add_candidates([[0.1, 0.2], [0.3, 0.4]], 0)
    a.set_value(ids[0], 1.0)
    print("ready", flush=True)
    sys.stdin.read()   # hold the file until the parent closes our stdin
    a.set_value(ids[1], 2.0)
    a.close()
    """
)


def start_holder(path):
    proc = subprocess.Popen([sys.executable, "-c", HOLD, str(path)], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                            text=True)
    assert proc.stdout.readline().strip() == "ready"
    return proc


@contextlib.contextmanager
def live_writer(path):
    """A writer process holding ``path`` while the block runs; then its last write goes through and the
    archive holds its two values."""
    holder = start_holder(path)
    try:
        yield holder
    finally:
        holder.stdin.close()
        assert holder.wait(timeout=60) == 0  # its last write went through
    with Archive(path) as a:
        assert [r.value for r in a.records()] == [1.0, 2.0]


def test_two_archives_on_one_file_in_one_process(tmp_path):
    """Item 10: two objects on one file; the second's write is refused and the first's value is kept."""
    path = tmp_path / "run.sqlite"
    first = Archive(path)
    (rid,) = first.add_candidates([[0.5, 0.5]], 0)
    second = Archive(path)
    assert second.record(rid).status == "pending"
    with pytest.raises(ArchiveLockedError, match="being written by another Archive .*pid"):
        second.set_value(rid, 2.0)
    first.set_value(rid, 1.0)
    first.close()
    with pytest.raises(ArchiveLockedError, match="changed by another writer since this Archive opened it"):
        second.set_value(rid, 2.0)  # stale: it still believes the record pending
    second.close()
    with Archive(path) as again:
        assert again.record(rid).value == 1.0


def test_two_optimizers_on_one_file_refuse_a_double_tell(tmp_path):
    path = tmp_path / "opt.sqlite"
    one = TAOptimizer([(-1, 1)] * 2, population_size=4, seed=1, monitor=None, archive=path)
    cands = one.ask()
    with pytest.raises(ArchiveLockedError):
        two = TAOptimizer([(-1, 1)] * 2, population_size=4, seed=1, monitor=None, archive=path)
        two.tell(cands[0], 5.0)
    one.tell(cands[0], 1.0)
    one.archive.close()
    with Archive(path, read_only=True) as reader:
        assert reader.record(cands[0].id).value == 1.0


def test_a_second_process_cannot_write_while_the_first_holds_the_file(tmp_path):
    """Item 10: process B resuming the file of a live process A gets an error, and A's results stay."""
    path = tmp_path / "shared.sqlite"
    with live_writer(path) as holder:
        b = Archive(path)
        assert b.n_evaluated == 1
        with pytest.raises(ArchiveLockedError, match=r"pid %d" % holder.pid):
            b.set_value(1, 99.0)
        with pytest.raises(ArchiveLockedError):
            b.add_candidates([[0.9, 0.9]], 1)
        b.close()


def test_a_killed_writer_leaves_a_lock_that_is_reclaimed(tmp_path):
    path = tmp_path / "killed.sqlite"
    holder = start_holder(path)
    os.kill(holder.pid, signal.SIGKILL)
    holder.wait(timeout=60)
    with Archive(path) as a:
        a.set_value(1, 3.0)  # the dead writer's row is reclaimed
        assert a.n_evaluated == 2
    with sqlite3.connect(path) as con:
        assert con.execute("SELECT COUNT(*) FROM tao_opt_writer").fetchone()[0] == 0  # released at close


def test_a_writer_through_a_symbolic_link_is_refused_while_the_first_is_alive(tmp_path):
    """Found by fuzzing: the lock was named after the link, so a second writer through a link
    was admitted, took the writer row over, and the live writer's next write failed."""
    path = tmp_path / "run.sqlite"
    link = tmp_path / "latest.sqlite"
    link.symlink_to(path.name)
    with live_writer(path) as holder:
        b = Archive(link)
        with pytest.raises(ArchiveLockedError, match=r"being written by another Archive \(pid %d" % holder.pid):
            b.set_value(1, 99.0)
        b.close()
    assert not (tmp_path / "latest.sqlite.lock").exists()


def test_a_removed_lock_file_does_not_hand_a_live_writers_file_over(tmp_path):
    """Found by fuzzing: after someone removed the lock file, a second writer took the row of the
    live writer over (flock on the new lock file succeeded); now the row's live process is checked."""
    path = tmp_path / "run.sqlite"
    with live_writer(path) as holder:
        os.remove(tmp_path / "run.sqlite.lock")
        b = Archive(path)
        with pytest.raises(ArchiveLockedError, match=r"being written by pid %d .*lock file .* was removed" % holder.pid):
            b.set_value(1, 99.0)
        with pytest.raises(ArchiveLockedError, match=r"pid %d" % holder.pid):  # and again: the lock file is back
            b.add_candidates([[0.9, 0.9]], 1)
        b.close()


def test_a_removed_lock_file_in_one_process_and_after_a_kill(tmp_path):
    # in one process: the first Archive still holds the row; once it is closed (or dropped), a writer is admitted
    path = tmp_path / "one.sqlite"
    first = Archive(path)
    (rid,) = first.add_candidates([[0.5, 0.5]], 0)
    os.remove(tmp_path / "one.sqlite.lock")
    second = Archive(path)
    with pytest.raises(ArchiveLockedError, match="was removed"):
        second.set_value(rid, 2.0)
    second.close()
    first.set_value(rid, 1.0)
    del first  # dropped without close(): its row stays, its lock goes with it
    os.remove(tmp_path / "one.sqlite.lock")
    with Archive(path) as third:
        third.add_candidates([[0.1, 0.1]], 1)
        assert third.record(rid).value == 1.0
    # a killed writer whose lock file was removed afterwards: its row is reclaimed (its process has ended)
    path = tmp_path / "killed.sqlite"
    holder = start_holder(path)
    os.kill(holder.pid, signal.SIGKILL)
    holder.wait(timeout=60)
    os.remove(tmp_path / "killed.sqlite.lock")
    with Archive(path) as a:
        a.set_value(1, 3.0)
        assert a.n_evaluated == 2


def test_readers_open_read_only_beside_a_writer(tmp_path):
    path = tmp_path / "read.sqlite"
    holder = start_holder(path)
    try:
        with Archive(path, read_only=True) as reader:
            assert len(reader) == 2 and reader.n_evaluated == 1
            with pytest.raises(RuntimeError, match="read-only"):
                reader.set_value(1, 1.0)
    finally:
        holder.stdin.close()
        assert holder.wait(timeout=60) == 0


def test_waiting_for_sqlites_lock_is_bounded_and_says_so(tmp_path, monkeypatch):
    import tao_opt.archive.storage as storage

    monkeypatch.setattr(storage, "BUSY_TIMEOUT", 0.2)
    path = tmp_path / "busy.sqlite"
    Archive(path).close()
    other = sqlite3.connect(path, isolation_level=None)
    other.execute("BEGIN IMMEDIATE")  # a foreign connection holds SQLite's write lock
    try:
        a = Archive(path)
        with pytest.raises(ArchiveLockedError, match=r"waited 0.2 s for SQLite's write lock"):
            a.add_candidates([[0.1]], 0)
        assert len(a) == 0
        a.close()
    finally:
        other.execute("ROLLBACK")
        other.close()
