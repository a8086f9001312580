"""SQLite backend: resume, exact storage, refusal of foreign files, atomicity, crash safety."""

import os
import sqlite3
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from tao_opt.archive import Archive
from tao_opt.space import SearchSpace


@pytest.fixture
def space():
    return SearchSpace.from_bounds([(0.0, 1.0), (0.0, 2.0)], names=["a", "b"])


def fill(a):
    ids = a.add_candidates([[0.1, 0.2], [0.3, 0.4], [0.5, 0.6]], generation=0)
    a.mark_asked(ids, when=10.0)
    a.set_value(ids[0], 1.25, when=11.0)
    a.set_failed(ids[1], "mesh error, code 3", when=12.0)
    a.add_evaluated([[0.9, 1.9]], [4.0], source="gradient-ascent")
    a.set_meta("rng", {"bit_generator": "PCG64", "state": {"state": 2**100 + 7, "inc": 5}})
    a.append_history({"generation": 0, "best": 1.25})
    a.append_history({"generation": 1, "best": 4.0, "noise": None})


def test_reopen_reproduces_everything(tmp_path, space):
    path = tmp_path / "run.sqlite"
    with Archive(path, space=space) as a:
        fill(a)
        records = a.records()
    with Archive(path) as b:
        assert b.records() == records
        assert b.space == space
        assert b.get_meta("rng")["state"]["state"] == 2**100 + 7
        assert b.history() == [{"generation": 0, "best": 1.25}, {"generation": 1, "best": 4.0, "noise": None}]
        assert (b.n_evaluated, b.n_failed, b.n_pending) == (2, 1, 1)
        assert b.add_candidates([[0.0, 0.0]], 2) == [4]  # ids continue
        np.testing.assert_array_equal(b.points()[1], [1.25, 4.0])


def test_floats_round_trip_exactly(tmp_path):
    rng = np.random.default_rng(7)
    X = np.vstack(
        [
            rng.standard_normal((50, 3)) * 10.0 ** rng.integers(-300, 300, (50, 3)),
            [[5e-324, -0.0, 1 / 3], [np.nextafter(1.0, 2.0), 0.1 + 0.2, -1.7976931348623157e308]],
        ]
    )
    y = rng.standard_normal(52) * 1e-7 + 1.0
    path = tmp_path / "exact.sqlite"
    with Archive(path) as a:
        a.add_evaluated(X, y)
    with Archive(path) as b:
        Xb, yb = b.evaluated_arrays()
    assert Xb.tobytes() == X.tobytes()  # bit for bit, including the sign of -0.0
    assert yb.tobytes() == y.tobytes()


def test_different_space_on_reopen_is_refused(tmp_path, space):
    path = tmp_path / "run.sqlite"
    Archive(path, space=space).close()
    other = SearchSpace.from_bounds([(0.0, 1.0), (0.0, 3.0)], names=["a", "b"])
    with pytest.raises(ValueError, match="upper bound of 'b' differs: archive has 2.0, given 3.0"):
        Archive(path, space=other)


def test_newer_schema_version_is_refused(tmp_path):
    path = tmp_path / "run.sqlite"
    Archive(path).close()
    con = sqlite3.connect(path)
    con.execute("UPDATE tao_opt_info SET value='99' WHERE key='schema_version'")
    con.commit()
    con.close()
    with pytest.raises(ValueError, match="schema version '99'.*version 1 only"):
        Archive(path)


def test_foreign_sqlite_file_is_refused_and_untouched(tmp_path):
    path = tmp_path / "other.sqlite"
    con = sqlite3.connect(path)
    con.execute("CREATE TABLE customers (name TEXT)")
    con.commit()
    con.close()
    with pytest.raises(ValueError, match="not a tao-opt archive.*customers"):
        Archive(path)
    con = sqlite3.connect(path)
    assert [r[0] for r in con.execute("SELECT name FROM sqlite_master")] == ["customers"]
    con.close()


def test_non_sqlite_file_is_refused(tmp_path):
    path = tmp_path / "notes.sqlite"
    path.write_text("just some text, long enough to look like a header of a file " * 5)
    with pytest.raises(ValueError, match="not a valid tao-opt archive or is damaged"):
        Archive(path)


def test_missing_folder(tmp_path):
    with pytest.raises(FileNotFoundError, match="nowhere"):
        Archive(tmp_path / "nowhere" / "run.sqlite")


def test_wal_and_synchronous_settings(tmp_path):
    with Archive(tmp_path / "a.sqlite") as a:
        assert a._storage._con.execute("PRAGMA journal_mode").fetchone()[0] == "wal"
        assert a._storage._con.execute("PRAGMA synchronous").fetchone()[0] == 1  # NORMAL
    with Archive(tmp_path / "b.sqlite", durable=True) as b:
        assert b._storage._con.execute("PRAGMA synchronous").fetchone()[0] == 2  # FULL


def count_rows(path, status=None):
    con = sqlite3.connect(path)
    try:
        if status is None:
            return con.execute("SELECT COUNT(*) FROM records").fetchone()[0]
        return con.execute("SELECT COUNT(*) FROM records WHERE status=?", (status,)).fetchone()[0]
    finally:
        con.close()


def test_each_tell_commits_and_a_transaction_is_one_commit(tmp_path):
    path = tmp_path / "run.sqlite"
    with Archive(path) as a:
        a.add_candidates([[0.0], [1.0], [2.0]], 0)
        a.set_value(0, 1.0)
        assert count_rows(path, "evaluated") == 1  # visible to another connection at once
        with a.transaction():
            a.set_value(1, 2.0)
            a.add_candidates([[3.0]], 1)
            a.set_meta("rng", 1)
            assert count_rows(path, "evaluated") == 1 and count_rows(path) == 3
        assert count_rows(path, "evaluated") == 2 and count_rows(path) == 4


def test_transaction_rollback_in_file_and_memory(tmp_path, space):
    path = tmp_path / "run.sqlite"
    with Archive(path, space=space) as a:
        fill(a)
        before = a.records(), a.history(), a.get_meta("rng")
        with pytest.raises(OSError, match="disk full"), a.transaction():
            a.add_candidates([[0.5, 0.5]] * 3, 1)
            a.set_value(2, 9.0)
            a.set_meta("rng", "overwritten")
            a.append_history({"generation": 2})
            raise OSError("disk full")
        assert (a.records(), a.history(), a.get_meta("rng")) == before
        a.set_value(2, 3.0)  # the archive goes on working after the rollback
    with Archive(path) as b:
        assert len(b) == 4 and b.record(2).value == 3.0
        assert b.history() == before[1] and b.get_meta("rng") == before[2]


CHILD = textwrap.dedent(
    """
    import os, signal, sys
    from tao_opt.archive import Archive
    path, k = sys.argv[1], int(sys.argv[2])
    a = Archive(path)
    ids = a.add_candidates([[float(i), 0.5] for i in range(k + 5)], generation=0)
    for i in ids[:k]:
        a.set_value(i, i * 0.1)
    os.kill(os.getpid(), signal.SIGKILL)
    """
)


def test_sigkill_loses_nothing_committed(tmp_path):
    path = tmp_path / "killed.sqlite"
    k = 7
    proc = subprocess.run(
        [sys.executable, "-c", CHILD, str(path), str(k)], capture_output=True, timeout=60, check=False
    )
    assert proc.returncode == -9, proc.stderr.decode()
    assert os.path.exists(str(path) + "-wal")  # the process died without checkpointing
    with Archive(path) as a:
        assert (len(a), a.n_evaluated, a.n_pending) == (k + 5, k, 5)
        assert a.evaluated_arrays()[1].tolist() == [i * 0.1 for i in range(k)]


@pytest.mark.parametrize("in_file", [False, True])
def test_writes_after_close_are_refused_reads_work(tmp_path, in_file):
    a = Archive(tmp_path / "run.sqlite" if in_file else None)
    a.add_candidates([[1.0]], 0)
    a.close()
    a.close()
    with pytest.raises(RuntimeError, match="closed"):
        a.set_value(0, 1.0)
    assert a.record(0).status == "pending" and len(a) == 1


def test_an_old_archive_with_values_beyond_the_bound_loads_with_a_warning(tmp_path, caplog):
    """Written before the +-1e150 bound: kept as stored (nothing lost), and the load says so."""
    path = tmp_path / "old.sqlite"
    with Archive(path) as a:
        a.add_evaluated([[0.1], [0.2]], [1.0, 2.0])
    con = sqlite3.connect(path)
    con.execute("UPDATE records SET value=1e200 WHERE id=1")
    con.commit()
    con.close()
    with caplog.at_level("WARNING", logger="tao_opt.archive"), Archive(path) as b:
        assert b.points()[1].tolist() == [1.0, 1e200]
    assert "1 evaluated records hold values beyond +-1e+150" in caplog.text
