"""Damaged or foreign archive files: refused at open with the file and the record or field named."""

from __future__ import annotations

import json
import sqlite3

import pytest

from tao_opt.archive import Archive
from tao_opt.space import SearchSpace


def made(tmp_path, n=40):
    path = tmp_path / "run.sqlite"
    with Archive(path, space=SearchSpace.from_bounds([(0, 1), (0, 1)])) as a:
        a.add_evaluated([[i / n, 0.5] for i in range(n)], [float(i) for i in range(n)])
        a.set_meta("ga_settings", {"seed": 1})
        a.append_history({"generation": 0})
    return path


def poke(path, sql, *args):
    con = sqlite3.connect(path)
    with con:
        con.execute(sql, args)
    con.close()


def test_corrupted_page_names_the_file(tmp_path):
    path = made(tmp_path, n=2000)
    data = bytearray(path.read_bytes())
    page = 4096
    data[3 * page : 3 * page + 200] = b"\xa5" * 200  # a b-tree page of the records table
    path.write_bytes(bytes(data))
    with pytest.raises(ValueError, match=r"run.sqlite' is not a valid tao-opt archive or is damaged"):
        Archive(path)


@pytest.mark.parametrize(
    ("sql", "where"),
    [
        ("UPDATE records SET x = ? WHERE id = 3", "record 3, field x"),
        ("UPDATE history SET row = ? WHERE seq = 0", "history row 0"),
        ("UPDATE meta SET value = ? WHERE key = 'ga_settings'", "meta key 'ga_settings'"),
        ("UPDATE tao_opt_info SET value = ? WHERE key = 'space'", "the stored space"),
    ],
)
def test_deeply_nested_json_is_refused_naming_the_field(tmp_path, sql, where):
    path = made(tmp_path)
    poke(path, sql, "[" * 100_000 + "]" * 100_000)
    with pytest.raises(ValueError, match=where):
        Archive(path)


@pytest.mark.parametrize("x", ["[1e999, 0.5]", "[NaN, 0.5]", "[-Infinity, 0.5]"])
def test_non_finite_stored_coordinates_are_refused(tmp_path, x):
    path = made(tmp_path)
    poke(path, "UPDATE records SET x = ? WHERE id = 7", x)
    with pytest.raises(ValueError, match="record 7, field x: non-finite coordinate"):
        Archive(path)


def test_mis_shaped_rows_are_named(tmp_path):
    path = made(tmp_path)
    poke(path, "UPDATE records SET x = ? WHERE id = 5", json.dumps([0.1, 0.2, 0.3]))
    with pytest.raises(ValueError, match="record 5, field x: 3 coordinates where the archive has 2"):
        Archive(path)
    poke(path, "UPDATE records SET x = ? WHERE id = 5", json.dumps({"a": 1}))
    with pytest.raises(ValueError, match="record 5, field x: expected a list of numbers"):
        Archive(path)
    poke(path, "UPDATE records SET x = '[0.1, 0.2]', value = NULL WHERE id = 5")
    with pytest.raises(ValueError, match="record 5 is evaluated but its value is None"):
        Archive(path)


def journal_mode(path):
    con = sqlite3.connect(path)
    try:
        return con.execute("PRAGMA journal_mode").fetchone()[0]
    finally:
        con.close()


def test_a_foreign_file_with_only_a_view_is_refused_and_untouched(tmp_path):
    path = tmp_path / "foreign.sqlite"
    con = sqlite3.connect(path)
    con.execute("CREATE VIEW v AS SELECT 1 AS one")
    con.close()
    before = path.read_bytes()
    with pytest.raises(ValueError, match="not a tao-opt archive .*view 'v'"):
        Archive(path)
    assert path.read_bytes() == before and journal_mode(path) == "delete"


def test_the_marker_table_alone_is_refused_and_not_switched_to_wal(tmp_path):
    path = tmp_path / "marker.sqlite"
    con = sqlite3.connect(path)
    with con:
        con.execute("CREATE TABLE tao_opt_info (key TEXT PRIMARY KEY, value TEXT NOT NULL)")
        con.executemany("INSERT INTO tao_opt_info VALUES (?, ?)", [("format", "tao-opt archive"), ("schema_version", "1")])
    con.close()
    before = path.read_bytes()
    with pytest.raises(ValueError, match="is damaged: no records table"):
        Archive(path)
    assert path.read_bytes() == before and journal_mode(path) == "delete"


def test_an_extra_table_beside_ours_is_refused(tmp_path):
    path = made(tmp_path)
    poke(path, "CREATE TABLE notes (t TEXT)")
    with pytest.raises(ValueError, match="also holds table 'notes'"):
        Archive(path)
