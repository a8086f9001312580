"""CSV export and import: exact round trip, foreign (DOE) tables, error messages."""

import csv
import dataclasses
import tempfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tao_opt.archive import Archive
from tao_opt.evaluation import MAX_OBJECTIVE_MAGNITUDE
from tao_opt.space import SearchSpace


@pytest.fixture
def space():
    return SearchSpace.from_bounds([(0.0, 1.0), (-5.0, 5.0)], names=["chord", "twist"])


def full_archive(space):
    rng = np.random.default_rng(3)
    a = Archive(space=space)
    ids = a.add_candidates(space.denormalize(rng.random((6, 2))), generation=0)
    a.mark_asked(ids[:5])
    for i in ids[:3]:
        a.set_value(i, float(rng.standard_normal()) / 3)
    a.set_failed(ids[3], 'solver said "no", then, crashed\nsecond line')
    a.set_failed(ids[4], "  leading spaces kept")
    a.add_evaluated([[0.1 + 0.2, 1 / 3]], [-0.0], source="gradient-ascent", generation=4)
    return a


def write(path, rows):
    with open(path, "w", newline="") as f:
        csv.writer(f).writerows(rows)
    return path


def test_round_trip_gives_identical_records(tmp_path, space):
    a = full_archive(space)
    a.to_csv(tmp_path / "run.csv")
    b = Archive.from_csv(tmp_path / "run.csv", space=space)
    assert b.records() == a.records()
    assert (b.n_evaluated, b.n_failed, b.n_pending) == (4, 2, 1)
    assert b.evaluated_arrays()[0].tobytes() == a.evaluated_arrays()[0].tobytes()


def test_header_and_cells(tmp_path, space):
    a = full_archive(space)
    a.to_csv(tmp_path / "run.csv")
    with open(tmp_path / "run.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert list(rows[0]) == [
        "id",
        "generation",
        "status",
        "source",
        "chord",
        "twist",
        "value",
        "reason",
        "ask_time",
        "tell_time",
        "created_time",
    ]
    last = rows[-1]
    assert (last["chord"], last["twist"], last["value"]) == ("0.30000000000000004", "0.3333333333333333", "-0.0")
    assert rows[5]["status"] == "pending" and rows[5]["value"] == "" and rows[5]["ask_time"] == ""


def test_round_trip_into_sqlite(tmp_path, space):
    a = full_archive(space)
    a.to_csv(tmp_path / "run.csv")
    Archive.from_csv(tmp_path / "run.csv", space=space, path_out=tmp_path / "run.sqlite").close()
    with Archive(tmp_path / "run.sqlite") as b:
        assert b.records() == a.records() and b.space == space
    with pytest.raises(ValueError, match="already holds 7 records"):
        Archive.from_csv(tmp_path / "run.csv", path_out=tmp_path / "run.sqlite")


def test_doe_table_import(tmp_path):
    path = write(
        tmp_path / "doe.csv",
        [
            ["case", "span", "pitch", "thrust"],
            ["run-a", "1.5", "10", "120.5"],
            ["run-b", "2.5", "12", ""],
            ["run-c", "3.5", "14", "nan"],
            ["run-d", "2.5", "12", "130.5"],
            ["run-e", "2.5", "12.0", "135.5"],
        ],
    )
    a = Archive.from_csv(path, objective="thrust")
    assert (len(a), a.n_evaluated, a.n_failed) == (5, 3, 2)
    assert [r.reason for r in a.records(status="failed")] == ["missing value in CSV"] * 2
    assert {r.source for r in a.records()} == {"csv"} and {r.generation for r in a.records()} == {-1}
    X, y = a.points()  # the repeated (2.5, 12) merges: mean 133, spread of the two
    np.testing.assert_array_equal(X, [[1.5, 10.0], [2.5, 12.0]])
    np.testing.assert_allclose(y, [120.5, 133.0])
    np.testing.assert_allclose(a.cleaned().spread, [0.0, np.sqrt(12.5)])


def test_doe_with_explicit_params_and_space(tmp_path):
    path = write(tmp_path / "doe.csv", [["p", "q", "r", "f"], ["1", "2", "3", "4"], ["2", "3", "4", "5"]])
    space = SearchSpace.from_bounds([(0, 10), (0, 10)], names=["p", "r"])
    a = Archive.from_csv(path, objective="f", space=space)
    assert a.evaluated_arrays()[0].tolist() == [[1.0, 3.0], [2.0, 4.0]] and a.space == space
    b = Archive.from_csv(path, objective="f", params=["q"])
    assert b.evaluated_arrays()[0].tolist() == [[2.0], [3.0]]


def test_status_column_is_kept(tmp_path):
    path = write(
        tmp_path / "t.csv",
        [
            ["x", "value", "status", "reason"],
            ["1", "2.0", "evaluated", ""],
            ["2", "", "pending", ""],
            ["3", "", "failed", "timeout"],
        ],
    )
    a = Archive.from_csv(path)
    assert [(r.status, r.value, r.reason) for r in a.records()] == [
        ("evaluated", 2.0, None),
        ("pending", None, None),
        ("failed", None, "timeout"),
    ]


def test_rows_are_taken_in_id_order(tmp_path):
    path = write(tmp_path / "t.csv", [["id", "x", "value"], ["5", "1", "10"], ["2", "2", "20"]])
    a = Archive.from_csv(path)
    assert [(r.id, r.x[0], r.value) for r in a.records()] == [(0, 2.0, 20.0), (1, 1.0, 10.0)]


@pytest.mark.parametrize(
    "rows, kwargs, pattern",
    [
        ([["x", "y"], ["1", "2"]], {}, r"line 1, column 'value': no such objective column"),
        ([["x", "value"], ["1", "2"]], {"params": ["z"]}, r"line 1, column 'z': no such parameter column"),
        ([["x", "value"], ["1", "2"], ["oops", "3"]], {"params": ["x"]}, r"line 3, column 'x': 'oops' is not a number"),
        ([["x", "value"], ["1", "2"], ["2", "high"]], {}, r"line 3, column 'value': 'high' is not a number"),
        ([["x", "value"], ["1", "2"], ["", "3"]], {}, r"line 3, column 'x': '' is not a number"),
        ([["x", "value"], ["inf", "2"]], {}, r"line 2, column 'x': 'inf' is not a finite number"),
        ([["x", "value", "status"], ["1", "2", "done"]], {}, r"line 2, column 'status': status 'done'"),
        ([["x", "value", "status"], ["1", "", "evaluated"]], {}, r"line 2, column 'value': an evaluated row"),
        ([["x", "value"], ["1", "2", "3"]], {}, r"line 2: 3 fields, the header has 2"),
        ([["name", "value"], ["a", "2"]], {}, r"line 1: no parameter column"),
        ([["id", "x", "value"], ["0", "1", "2"], ["0", "2", "3"]], {}, r"line 3, column 'id': id 0 repeats line 2"),
        ([["x", "value"], ["1", "2"]], {"status_column": "state"}, r"column 'state': no such status column"),
        ([["x", "x", "value"], ["1", "1", "2"]], {}, r"line 1: repeated column names \['x'\]"),
    ],
)
def test_errors_name_file_line_and_column(tmp_path, rows, kwargs, pattern):
    path = write(tmp_path / "bad.csv", rows)
    with pytest.raises(ValueError, match=pattern) as info:
        Archive.from_csv(path, **kwargs)
    assert "bad.csv" in str(info.value)


def test_missing_and_empty_files(tmp_path):
    with pytest.raises(FileNotFoundError, match="absent.csv"):
        Archive.from_csv(tmp_path / "absent.csv")
    (tmp_path / "empty.csv").write_text("")
    with pytest.raises(ValueError, match="empty"):
        Archive.from_csv(tmp_path / "empty.csv")


def test_to_csv_refuses_clashing_parameter_names(tmp_path):
    a = Archive(space=SearchSpace.from_bounds([(0, 1)], names=["value"]))
    with pytest.raises(ValueError, match=r"\['value'\] clash"):
        a.to_csv(tmp_path / "t.csv")
    assert not list(tmp_path.iterdir())


def test_to_csv_refuses_the_archives_own_file_and_its_companions(tmp_path, space):
    """Found by fuzzing: to_csv onto the open archive's file (or its -wal) replaced the database
    with the CSV, and the run was lost ("file is not a database" on reopening)."""
    path = tmp_path / "run.sqlite"
    a = Archive(path, space=space)
    ids = a.add_candidates([[0.5, 0.0], [0.2, 1.0]], generation=0)
    a.mark_asked(ids)
    a.set_value(ids[0], 1.0)
    (tmp_path / "latest.sqlite").symlink_to(path.name)
    targets = [path, tmp_path / "latest.sqlite", *(path.with_name(path.name + s) for s in
                                                   ("-wal", "-shm", "-journal", ".lock"))]
    for target in targets:
        with pytest.raises(ValueError, match=r"path '.*%s' is this archive's own file" % target.name):
            a.to_csv(target)
    assert not (tmp_path / "run.sqlite-journal").exists()
    a.set_value(ids[1], 2.0)  # the archive goes on undisturbed
    a.to_csv(tmp_path / "run.csv")
    a.close()
    with Archive(path, read_only=True) as again:
        assert [r.value for r in again.records()] == [1.0, 2.0]
    assert [r.value for r in Archive.from_csv(tmp_path / "run.csv").records()] == [1.0, 2.0]


finite = st.floats(allow_nan=False, allow_infinity=False)
# values as tell() takes them: finite, of magnitude at most MAX_OBJECTIVE_MAGNITUDE (1e150)
usable = st.floats(min_value=-MAX_OBJECTIVE_MAGNITUDE, max_value=MAX_OBJECTIVE_MAGNITUDE)


@settings(max_examples=25, deadline=None)
@given(rows=st.lists(st.tuples(finite, finite, st.one_of(st.none(), usable)), min_size=1, max_size=8))
def test_any_finite_floats_round_trip_exactly_through_csv_and_sqlite(rows):
    a = Archive()
    for x0, x1, value in rows:
        (rid,) = a.add_candidates([[x0, x1]], 0)
        if value is None:
            a.set_failed(rid, "no value")
        else:
            a.set_value(rid, value)
    with tempfile.TemporaryDirectory() as folder:
        a.to_csv(Path(folder) / "t.csv")
        b = Archive.from_csv(Path(folder) / "t.csv", path_out=Path(folder) / "t.sqlite")
        b.close()
        with Archive(Path(folder) / "t.sqlite") as c:
            assert c.records() == a.records()
            assert c.evaluated_arrays()[0].tobytes() == a.evaluated_arrays()[0].tobytes()


def test_values_beyond_the_bound_are_refused_by_the_archive_and_failures_in_a_csv(tmp_path):
    """The archive stores what tell() takes: 1e200 told is a failure, so the archive refuses it too,
    and a CSV holding it gives a failed record (a run on it took 1e200 as its best value before)."""
    a = Archive()
    with pytest.raises(ValueError, match=r"magnitude at most 1e\+150, got 1e\+200 at index 1"):
        a.add_evaluated([[0.0], [1.0]], [1.0, 1e200])
    (rid,) = a.add_candidates([[0.5]], 0)
    with pytest.raises(ValueError, match=r"magnitude at most 1e\+150, got -1e\+151"):
        a.set_value(rid, -1e151)
    a.set_value(rid, -1e150)  # the bound itself is a value
    assert a.n_evaluated == 1 and a.points()[1].tolist() == [-1e150]
    path = tmp_path / "big.csv"
    path.write_text("a,value\n0.1,1.0\n0.2,1e200\n0.3,-inf\n")
    b = Archive.from_csv(path)
    recs = b.records()
    assert [r.status for r in recs] == ["evaluated", "failed", "failed"]
    assert recs[1].reason == "value '1e200' beyond +-1e+150 in CSV" and "non-finite" in recs[2].reason
    # an export with a status column (an old archive holding such a value) reads back as tell takes it
    path.write_text("a,value,status\n0.1,1.0,evaluated\n0.2,1e200,evaluated\n")
    recs = Archive.from_csv(path).records()
    assert [r.status for r in recs] == ["evaluated", "failed"] and "beyond +-1e+150" in recs[1].reason
    assert recs[1].value is None
    # add_records, the import path, applies the same bound
    with pytest.raises(ValueError, match=r"record 0: a evaluated record with value 1e\+200 .*at most 1e\+150"):
        Archive().add_records([dataclasses.replace(recs[0], value=1e200)])


# --------------------------------------------------------------------------- hostile tables


def write_bytes(tmp_path, data: bytes, name="bad.csv"):
    path = tmp_path / name
    path.write_bytes(data)
    return path


@pytest.mark.parametrize(
    ("data", "kwargs", "pattern"),
    [
        (b"a,value\n1," + b"x" * 140_000 + b"\n", {}, r"bad.csv', line 2: not a readable CSV row \(field larger"),
        ("a,value\n0.5,1\n0.7,caf\u00e9\n".encode("latin-1"), {}, r"bad.csv', line 3: byte 0xe9 is not UTF-8"),
        (b"a,b,value\n0.1,0.2,1\n0.3,0\x00.4,2\n", {}, r"bad.csv', line 3: a NUL byte"),
        (b"a,value\n0.1,1\n0.2,2\n", {"params": ["value"]}, r"the objective column is also listed in params"),
        (b"a,b,value\n0.1,0.2,1\n0.3,n/a,2\n", {}, r"line 3, column 'b': 'n/a' is not a number, though the column"),
        (b"a,value\n1_0,1\n2,2\n", {}, r"line 2, column 'a': '1_0' is not a number"),
        (b"a,value\n1_0,1\n", {"params": ["a"]}, r"line 2, column 'a': '1_0' is not a number"),
        (b"a,value\n\xd9\xa1,1\n", {"params": ["a"]}, r"line 2, column 'a': .* is not a number"),
    ],
)
def test_hostile_tables_are_refused_with_file_line_and_column(tmp_path, data, kwargs, pattern):
    path = write_bytes(tmp_path, data)
    with pytest.raises(ValueError, match=pattern):
        Archive.from_csv(path, **kwargs)


def test_a_text_column_is_skipped_with_a_warning(tmp_path, caplog):
    path = write_bytes(tmp_path, b"case,a,value\nfirst,0.1,1\nsecond,0.2,2\nthird,0.4,3\n")
    with caplog.at_level("WARNING", logger="tao_opt.archive"):
        a = Archive.from_csv(path)
    assert a.dim == 1 and a.n_evaluated == 3
    assert "['case'] hold no number" in caplog.text


@pytest.mark.parametrize(
    ("data", "pattern"),
    [
        (b"a,b,value\n0.1,0.2,1\n0.3,n/a,2\n0.5,0.6,3\n0.7,0.8,4\n", "column 'b': 'n/a' is not a number"),
        (b"a,b,value\n0.1,0.2,1\n0.3,0.4," + b"9" * 140_000 + b"\n", "not a readable CSV"),
        ("a,b,value\n0.1,0.2,1\n0.3,0.4,caf\u00e9\n".encode("latin-1"), "not a UTF-8 text table"),
        (b"a,b,value\n0.1,0.2,1\n0.3,0\x00.4,2\n", "NUL byte"),
    ],
)
def test_cli_analyze_prints_one_line_and_exits_non_zero(tmp_path, capsys, data, pattern):
    from tao_opt.cli import main

    path = write_bytes(tmp_path, data)
    code = main(["analyze", str(path), "--objective", "value"])
    err = capsys.readouterr().err
    assert code != 0 and pattern in err and "Traceback" not in err
    assert len(err.strip().splitlines()) == 1


@pytest.mark.parametrize("umask", [0o022, 0o077, 0o002])
def test_csv_export_follows_the_umask(tmp_path, space, umask):
    a = Archive(space=space)
    a.add_evaluated([[0.5, 0.0]], [1.0])
    old = __import__("os").umask(umask)
    try:
        a.to_csv(tmp_path / "out.csv")
    finally:
        __import__("os").umask(old)
    assert (tmp_path / "out.csv").stat().st_mode & 0o777 == 0o666 & ~umask
    assert not list(tmp_path.glob(".*.tmp"))


def test_csvio_does_not_import_the_archive_class():
    """No cycle archive.core <-> archive.csvio: the parser produces records, the archive inserts them."""
    import ast
    import tao_opt.archive.csvio as csvio

    tree = ast.parse(Path(csvio.__file__).read_text())
    imported = {n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)}
    imported |= {a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}
    assert not any(m and m.startswith("tao_opt.archive.core") for m in imported)
    assert "_insert_records" not in Path(csvio.__file__).read_text()


def test_csv_export_of_nul_and_over_long_reasons_and_sources_reads_back(tmp_path):
    from tao_opt.archive.csvio import MAX_CSV_TEXT

    sp = SearchSpace.from_bounds([(0, 1)], names=["x"])
    a = Archive(space=sp)
    ids = a.add_candidates([[0.1], [0.2], [0.3], [0.4]], generation=0)
    a.mark_asked(ids)
    a.set_failed(ids[0], "stderr tail:\ncore\x00dump")
    a.set_failed(ids[1], "RuntimeError: solver log\n" + "residual 1e-3\n" * 12000)  # 156 kB
    a.add_evaluated([[0.5]], [1.0], source="s" * 200_000)
    a.to_csv(tmp_path / "t.csv")
    back = Archive.from_csv(tmp_path / "t.csv", space=sp).records()
    assert back[0].reason == "stderr tail:\ncore\ufffddump"
    assert MAX_CSV_TEXT - 10 < len(back[1].reason) <= MAX_CSV_TEXT and back[1].reason.startswith("RuntimeError: solver log\n")
    assert back[1].reason.endswith(" characters cut in the CSV export]")
    assert MAX_CSV_TEXT - 10 < len(back[4].source) <= MAX_CSV_TEXT


@pytest.mark.parametrize("names", [[" id", "x"], ["value ", "x"], [" a", "a "]])
def test_to_csv_refuses_names_that_clash_once_stripped(tmp_path, names):
    a = Archive(space=SearchSpace.from_bounds([(0, 1)] * 2, names=names))
    with pytest.raises(ValueError, match="cannot write CSV: parameter names"):
        a.to_csv(tmp_path / "t.csv")
    assert not list(tmp_path.iterdir())


def test_a_19_digit_generation_round_trips_through_csv(tmp_path):
    sp = SearchSpace.from_bounds([(0, 1)], names=["x"])
    a = Archive(space=sp)
    a.add_candidates([[0.1]], generation=2**63 - 1)
    a.to_csv(tmp_path / "t.csv")
    assert Archive.from_csv(tmp_path / "t.csv", space=sp).records()[0].generation == 2**63 - 1
    write(tmp_path / "big.csv", [["x", "value", "generation"], ["0.1", "1", "9" * 19], ["0.2", "2", "1"]])
    with pytest.raises(ValueError, match="beyond the 64-bit integers"):
        Archive.from_csv(tmp_path / "big.csv")
