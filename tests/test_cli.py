"""The ``tao-opt`` command line: analyze a CSV, report a run's archive, --help, errors and exit codes.

The JSON written by the CLI is checked number by number against ``tao_opt.analyze`` and
``tao_opt.decisions.recommend`` on the same data (the CLI's defaults: 50 levels, c = 2, seed 0).
"""

import csv
import hashlib
import json
import shutil
import subprocess
import sys

import numpy as np
import pytest

import tao_opt
from tao_opt import TAOptimizer, analyze
from tao_opt.archive import Archive
from tao_opt.cli import main
from tao_opt.decisions import recommend
from tao_opt.monitor import TopologyMonitor
from tao_opt.stopping.rules import MaxEvaluations

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def two_bumps(X):
    X = np.atleast_2d(X)
    return (np.exp(-4 * ((X[:, 0] - 0.5) ** 2 + (X[:, 1] + 0.2) ** 2))
            + 0.8 * np.exp(-6 * ((X[:, 0] + 0.6) ** 2 + (X[:, 1] - 0.5) ** 2)))


def bumps_point(x):
    return float(two_bumps(x)[0])


@pytest.fixture(scope="module")
def table(tmp_path_factory):
    """A CSV with bookkeeping (id), a text column (note), an extra numeric column (c) and the objective f."""
    rng = np.random.default_rng(7)
    X = rng.uniform(-1, 1, size=(40, 2))
    c = rng.uniform(0, 1, size=40)
    y = two_bumps(X)
    path = tmp_path_factory.mktemp("cli") / "doe.csv"
    with open(path, "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(["id", "a", "b", "note", "c", "f"])
        for i in range(len(y)):
            writer.writerow([i, repr(float(X[i, 0])), repr(float(X[i, 1])), f"case {i}", repr(float(c[i])),
                             repr(float(y[i]))])
    return path, X, y, c


@pytest.fixture(scope="module")
def run_archive(tmp_path_factory):
    """A real small run (4 generations of 10) kept in a closed SQLite archive: the GA phase only (no follow-up
    stage) and no replicate evaluations, so that every record is one of the GA's 40."""
    path = tmp_path_factory.mktemp("run") / "run.sqlite"
    opt = TAOptimizer([(-1, 1), (-1, 1)], names=["a", "b"], population_size=10, seed=4, archive=str(path),
                      stop_rules=[MaxEvaluations(40)], follow_up=False, monitor=TopologyMonitor(replicate_budget=0))
    while not opt.stop():
        for cand in opt.ask():
            opt.tell(cand, bumps_point(cand.x))
    history = [dict(row) for row in opt.history]
    opt.archive.close()
    return path, history


def cli(*args):
    """Run ``python -m tao_opt.cli`` in a subprocess: (exit status, stdout, stderr)."""
    proc = subprocess.run([sys.executable, "-m", "tao_opt.cli", *map(str, args)], capture_output=True, text=True,
                          timeout=120)
    return proc.returncode, proc.stdout, proc.stderr


def assert_report_matches(document, expected):
    """The CLI's JSON report equals the library's report on the same data, number by number."""
    got = document["report"]
    assert got["n_points"] == len(expected.y)
    assert [m["index"] for m in got["maxima"]] == [m.index for m in expected.maxima]
    assert [m["kind"] for m in got["maxima"]] == [m.kind for m in expected.maxima]
    assert [m["L"] for m in got["maxima"]] == [m.L for m in expected.maxima]
    np.testing.assert_allclose([m["value"] for m in got["maxima"]], [m.value for m in expected.maxima], rtol=1e-12)
    np.testing.assert_allclose([m["x"] for m in got["maxima"]], [m.x for m in expected.maxima], rtol=1e-12)
    assert got["best_index"] == expected.best_index and got["depth"] == expected.depth
    assert got["noise"]["level"] == pytest.approx(expected.noise.level, rel=1e-12)
    assert got["noise"]["max_discrepancy"] == pytest.approx(expected.noise.max_discrepancy, rel=1e-12)
    np.testing.assert_allclose(got["persistence"]["eps"], expected.persistence.eps, rtol=1e-12)
    assert got["persistence"]["exact"] == list(expected.persistence.exact)
    assert got["persistence"]["exact_interior"] == list(expected.persistence.exact_interior)
    assert got["persistence"]["erm_interior"] == list(expected.persistence.erm_interior)


def analyze_like_cli(X, y, **kw):
    report = analyze(X, y, levels=50, noise_multiples=(2.0,), seed=0, **kw)
    return report, recommend(report, noise_multiple=2.0)


# ---------------------------------------------------------------------- --help


@pytest.mark.parametrize("command, options", [
    ((), ["analyze", "report", "export", "--version"]),
    (("analyze",), ["--objective", "--params", "--minimize", "--bounds", "--json", "--plots", "--progress"]),
    (("report",), ["--minimize", "--maximize", "--json", "--plots", "--no-progress", "--profile"]),
    (("export",), ["RUN.sqlite", "OUT.csv"]),
])
def test_help_of_every_command(command, options, capsys):
    assert main([*command, "--help"]) == 0
    text = capsys.readouterr().out
    assert text.startswith("usage: tao-opt")
    for option in options:
        assert option in text


def test_console_script_and_module_run(table):
    code, out, err = cli("--help")
    assert code == 0 and "analyze" in out and "report" in out and err == ""
    script = shutil.which("tao-opt")
    if script is None:
        pytest.skip("the tao-opt console script is not on PATH (package not installed)")
    proc = subprocess.run([script, "analyze", str(table[0]), "--objective", "f", "--params", "a", "b"],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert "Recommendation:" in proc.stdout and "global" in proc.stdout


# ---------------------------------------------------------------------- analyze


def test_analyze_json_equals_the_library(table, tmp_path, capsys):
    path, X, y, _ = table
    out = tmp_path / "report.json"
    assert main(["analyze", str(path), "--objective", "f", "--params", "a", "b", "--json", str(out)]) == 0
    stdout = capsys.readouterr().out
    document = json.loads(out.read_text())
    expected, advice = analyze_like_cli(X, y, maximize=True)
    assert document["command"] == "analyze"
    assert document["source"] == {"path": str(path), "objective": "f", "params": ["a", "b"], "maximize": True,
                                  "bounds": None, "rows": 40, "evaluated": 40, "failed": 0}
    assert_report_matches(document, expected)
    assert document["recommendation"]["recommendation"] == advice.recommendation.value
    assert document["recommendation"]["text"] == advice.text
    # the text output is the library's summary and advice
    assert expected.summary() in stdout and f"Recommendation: {advice.text}" in stdout
    # the global maximum found is the best row of the table
    best = next(m for m in document["report"]["maxima"] if m["kind"] == "global")
    assert best["value"] == pytest.approx(y.max(), rel=1e-12)


def test_analyze_minimize_finds_the_smallest_value(table, tmp_path):
    path, X, y, _ = table
    out = tmp_path / "min.json"
    assert main(["analyze", str(path), "--objective", "f", "--params", "a", "b", "--minimize",
                 "--json", str(out), "--no-progress"]) == 0
    document = json.loads(out.read_text())
    assert document["source"]["maximize"] is False and document["report"]["maximize"] is False
    expected, _ = analyze_like_cli(X, y, maximize=False)
    assert_report_matches(document, expected)
    # the best point is the smallest value of the table (on the box's edge here, so one-sided)
    best = next(m for m in document["report"]["maxima"] if m["index"] == document["report"]["best_index"])
    assert best["value"] == pytest.approx(y.min(), rel=1e-12)
    np.testing.assert_allclose(best["x"], X[np.argmin(y)], rtol=1e-12)


def test_default_parameters_are_the_numeric_non_bookkeeping_columns(table, tmp_path):
    path, X, y, c = table
    out = tmp_path / "all.json"
    assert main(["analyze", str(path), "--objective", "f", "--json", str(out)]) == 0
    document = json.loads(out.read_text())
    assert document["source"]["params"] == ["a", "b", "c"]  # not id (bookkeeping), not note (text)
    assert document["report"]["n_dims"] == 3
    expected, _ = analyze_like_cli(np.column_stack([X, c]), y, maximize=True)
    assert_report_matches(document, expected)


def test_analyze_with_bounds_and_plots(table, tmp_path):
    path, X, y, _ = table
    out, figures = tmp_path / "b.json", tmp_path / "figures"
    code, stdout, stderr = cli("analyze", path, "--objective", "f", "--params", "a", "b",
                               "--bounds", -1, 1, "--bounds", -1, 1, "--json", out, "--plots", figures)
    assert code == 0, stderr
    document = json.loads(out.read_text())
    assert document["source"]["bounds"] == {"names": ["a", "b"], "lower": [-1.0, -1.0], "upper": [1.0, 1.0]}
    expected, _ = analyze_like_cli(X, y, maximize=True, bounds=[(-1, 1), (-1, 1)])
    assert_report_matches(document, expected)
    names = sorted(p.name for p in figures.iterdir())
    assert names == ["cliff.png", "history.png", "persistence.png", "proximity_map.png"]
    for name in names:
        assert (figures / name).read_bytes()[:8] == PNG_MAGIC
    assert f"Plots written to {figures}" in stdout


def test_failed_rows_are_counted_not_analysed(tmp_path, table):
    _, X, y, _ = table
    path = tmp_path / "with_failures.csv"
    with open(path, "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(["a", "b", "f"])
        for i in range(len(y)):
            writer.writerow([X[i, 0], X[i, 1], "" if i % 10 == 3 else y[i]])
    out = tmp_path / "f.json"
    assert main(["analyze", str(path), "--objective", "f", "--json", str(out)]) == 0
    document = json.loads(out.read_text())
    assert (document["source"]["evaluated"], document["source"]["failed"]) == (36, 4)
    keep = np.arange(len(y)) % 10 != 3
    expected, _ = analyze_like_cli(X[keep], y[keep], maximize=True)
    assert_report_matches(document, expected)


# ---------------------------------------------------------------------- report


def test_report_of_a_run_with_its_history(run_archive, tmp_path, capsys):
    path, history = run_archive
    before = hashlib.sha256(path.read_bytes()).hexdigest()
    out, figures = tmp_path / "run.json", tmp_path / "figures"
    assert main(["report", str(path), "--json", str(out), "--plots", str(figures)]) == 0
    stdout = capsys.readouterr().out
    assert hashlib.sha256(path.read_bytes()).hexdigest() == before  # the run's file is never written
    document = json.loads(out.read_text())
    archive = Archive(path)
    try:
        X, y = archive.evaluated_arrays()
        stored_history = archive.history()
    finally:
        archive.close()
    assert document["command"] == "report"
    assert document["source"]["maximize"] is True and document["source"]["evaluated"] == 40 == len(y)
    assert document["source"]["bounds"] == {"names": ["a", "b"], "lower": [-1.0, -1.0], "upper": [1.0, 1.0]}
    expected, advice = analyze_like_cli(X, y, maximize=True, bounds=[(-1, 1), (-1, 1)])
    assert_report_matches(document, expected)
    assert document["recommendation"]["text"] == advice.text
    # the per-generation history: the run's own rows, in JSON and as a table
    assert [row["generation"] for row in document["history"]] == [0, 1, 2, 3]
    assert [row["n_evaluations"] for row in document["history"]] == [10, 20, 30, 40]
    for got, run_row, stored in zip(document["history"], history, stored_history):
        assert got["best_value"] == pytest.approx(run_row["best_value"], rel=1e-12)
        assert got["recommendation"] == run_row["recommendation"] == stored["recommendation"]
    assert "History (4 generations):" in stdout
    table_lines = stdout.split("History (4 generations):")[1].strip().splitlines()
    assert table_lines[0].split()[:3] == ["gen", "evals", "points"]
    assert [line.split()[:2] for line in table_lines[1:5]] == [["0", "10"], ["1", "20"], ["2", "30"], ["3", "40"]]
    assert {p.name for p in figures.iterdir()} == {"persistence.png", "proximity_map.png", "cliff.png",
                                                   "history.png", "diagnostics.png"}


def test_report_minimize_overrides_the_stored_sense(run_archive, tmp_path):
    path, _ = run_archive
    out = tmp_path / "min.json"
    code, _, stderr = cli("report", path, "--minimize", "--json", out)
    assert code == 0, stderr
    document = json.loads(out.read_text())
    assert document["source"]["maximize"] is False
    values = [m["value"] for m in document["report"]["maxima"] if m["index"] == document["report"]["best_index"]]
    archive = Archive(path)
    try:
        _, y = archive.evaluated_arrays()
    finally:
        archive.close()
    assert values == [pytest.approx(y.min(), rel=1e-12)]


# ---------------------------------------------------------------------- errors


def one_error_line(stderr):
    lines = stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("tao-opt: error: "), stderr
    return lines[0]


def test_missing_file_exit_1(tmp_path, capsys):
    # in-process (the exit status of a real process: test_console_script_and_module_run)
    code = main(["analyze", str(tmp_path / "nope.csv"), "--objective", "f"])
    out, err = capsys.readouterr()
    assert code == 1 and out == ""
    assert "data file" in one_error_line(err) and "nope.csv' not found" in err
    code = main(["report", str(tmp_path / "run.sqlite")])
    err = capsys.readouterr().err
    assert code == 1 and "archive" in one_error_line(err) and "not found" in err


def test_unknown_column_exit_2(table, capsys):
    path = str(table[0])
    assert main(["analyze", path, "--objective", "thrust"]) == 2
    line = one_error_line(capsys.readouterr().err)
    assert "no column 'thrust' (--objective)" in line and "the columns are: id, a, b, note, c, f" in line
    assert main(["analyze", path, "--objective", "f", "--params", "a", "chord"]) == 2
    assert "no column 'chord' (--params)" in one_error_line(capsys.readouterr().err)


@pytest.mark.parametrize("rows, column, cell, line", [
    ([["0.1", "0.2", "1.0"], ["0.3", "x", "2.0"]], "b", "x", 3),
    ([["0.1", "0.2", "1.0"], ["0.3", "0.4", "2.0"], ["0.5", "0.6", "n/a"]], "f", "n/a", 4),
])
def test_non_numeric_data_exit_1(tmp_path, capsys, rows, column, cell, line):
    path = tmp_path / "bad.csv"
    path.write_text("a,b,f\n" + "".join(",".join(r) + "\n" for r in rows))
    assert main(["analyze", str(path), "--objective", "f", "--params", "a", "b"]) == 1
    message = one_error_line(capsys.readouterr().err)
    assert f"line {line}, column '{column}': '{cell}' is not a number" in message


def test_other_data_and_usage_errors(tmp_path, table, capsys):
    few = tmp_path / "few.csv"
    few.write_text("a,b,f\n1,2,3\n2,3,4\n")
    assert main(["analyze", str(few), "--objective", "f"]) == 1
    assert "2 evaluated points; the analysis needs at least N + 2 = 4" in one_error_line(capsys.readouterr().err)
    assert main(["report", str(table[0])]) == 1  # a CSV is not an archive
    assert "is not a SQLite archive" in one_error_line(capsys.readouterr().err)
    assert main(["analyze", str(table[0]), "--objective", "f", "--params", "a", "b", "--bounds", "0", "1"]) == 2
    assert "--bounds given 1 times for 2 parameters" in one_error_line(capsys.readouterr().err)
    assert main(["analyze", str(table[0]), "--objective", "f", "--params", "a", "b",
                 "--bounds", "0", "1", "--bounds", "0", "1"]) == 2  # the data reach below 0
    assert "the bounds do not contain the data" in one_error_line(capsys.readouterr().err)
    assert main(["analyze", str(table[0])]) == 2  # --objective is required for a table tao-opt did not write
    assert "--objective is required" in capsys.readouterr().err


def test_report_of_a_live_run_sees_its_committed_results(tmp_path):
    path = tmp_path / "live.sqlite"
    opt = TAOptimizer([(-1, 1), (-1, 1)], population_size=10, seed=9, archive=str(path), monitor=None,
                      stop_rules=[MaxEvaluations(100)])
    try:
        for generation in range(2):
            for cand in opt.ask():
                opt.tell(cand, bumps_point(cand.x))
        opt.ask()  # the third generation is handed out and not told: pending in the archive
        assert (path.parent / (path.name + "-wal")).exists()  # the writer still holds the file
        out = tmp_path / "live.json"
        code, stdout, stderr = cli("report", path, "--json", out)
        assert code == 0, stderr
        source = json.loads(out.read_text())["source"]
        assert (source["evaluated"], source["pending"], source["records"]) == (20, 10, 30)
        assert "30 records, 20 evaluated, 0 failed, 10 pending" in stdout
        for cand in opt.ask() or opt.pending:  # the writer goes on undisturbed
            opt.tell(cand, bumps_point(cand.x))
        assert opt.archive.n_evaluated == 30
    finally:
        opt.archive.close()


def live_writer(path, n=20):
    """An open Archive on ``path`` whose ``n`` evaluated records are committed into its ``-wal`` only."""
    writer = Archive(path)
    rng = np.random.default_rng(5)
    X = rng.uniform(-1, 1, size=(n, 2))
    ids = writer.add_candidates(X, 0)
    writer.mark_asked(ids)
    for i, y in zip(ids, two_bumps(X)):
        writer.set_value(i, float(y))
    assert (path.parent / (path.name + "-wal")).exists()
    return writer


def test_export_and_json_refuse_the_archives_companion_files(tmp_path, capsys):
    """Found by fuzzing: `export RUN.sqlite RUN.sqlite-wal` (or --json onto it, or the .lock)
    overwrote the write-ahead log of the run, and its committed records were lost."""
    path = tmp_path / "run.sqlite"
    (tmp_path / "latest.sqlite").symlink_to(path.name)
    writer = live_writer(path)
    try:
        wal, lock = path.with_name(path.name + "-wal"), path.with_name(path.name + ".lock")
        kept = {wal: wal.read_bytes(), lock: lock.read_bytes()}
        for archive in (path, tmp_path / "latest.sqlite"):
            for suffix in ("-wal", "-shm", "-journal", ".lock"):
                target = path.with_name(path.name + suffix)
                assert main(["export", str(archive), str(target)]) == 2
                line = one_error_line(capsys.readouterr().err)
                assert f"OUT.csv {str(target)!r} is the archive or one of its companion files" in line
            for target in (wal, lock):
                assert main(["report", str(archive), "--minimize", "--json", str(target)]) == 2
                line = one_error_line(capsys.readouterr().err)
                assert f"--json {str(target)!r} is a companion file of the archive" in line
        assert not path.with_name(path.name + "-journal").exists()
        assert {p: p.read_bytes() for p in kept} == kept
        writer.add_candidates([[0.0, 0.0]], 1)  # the writer goes on undisturbed
    finally:
        writer.close()
    with Archive(path, read_only=True) as again:
        assert (len(again), again.n_evaluated) == (21, 20)


def test_export_and_report_through_a_symbolic_link_read_the_wal(tmp_path, capsys):
    """Found by fuzzing: through a link, the -wal was looked for beside the link, not found, and
    the file read as immutable: the records committed in the real -wal were left out (exit 0)."""
    path = tmp_path / "run.sqlite"
    link = tmp_path / "latest.sqlite"
    link.symlink_to(path.name)
    writer = live_writer(path)
    try:
        out = tmp_path / "via_link.csv"
        assert main(["export", str(link), str(out)]) == 0, capsys.readouterr().err
        assert "20 records (20 evaluated" in capsys.readouterr().out
        assert Archive.from_csv(out).n_evaluated == 20
        document = tmp_path / "via_link.json"
        assert main(["report", str(link), "--json", str(document)]) == 0, capsys.readouterr().err
        assert json.loads(document.read_text())["source"]["evaluated"] == 20
    finally:
        writer.close()


# ---------------------------------------------------------------------- export, tao-opt's own CSV, --profile


@pytest.fixture()
def mixed_archive(tmp_path):
    """A closed SQLite run with evaluated, failed and pending records (12 + 12 candidates)."""
    path = tmp_path / "mixed.sqlite"
    opt = TAOptimizer([(-1, 1), (-1, 1)], names=["a", "b"], population_size=12, seed=3, archive=str(path))
    first = opt.ask()
    opt.tell(first[:-2], [bumps_point(c.x) for c in first[:-2]])
    for cand in first[-2:]:
        opt.tell_failure(cand, "mesh failed")
    second = opt.ask()  # the replacements of the two failures, then the next generation
    while len(second) < 10:
        opt.tell(second, [bumps_point(c.x) for c in second])
        second = opt.ask()
    opt.tell(second[:9], [bumps_point(c.x) for c in second[:9]])
    opt.tell_failure(second[9], "solver crashed")
    records = opt.archive.records()
    opt.archive.close()
    return path, records


def test_export_writes_every_record_readable_by_from_csv(mixed_archive, tmp_path, capsys):
    path, records = mixed_archive
    out = tmp_path / "run.csv"
    assert main(["export", str(path), str(out)]) == 0
    assert f"{len(records)} records" in capsys.readouterr().out
    with open(out, newline="") as f:
        rows = list(csv.DictReader(f))
    assert [int(r["id"]) for r in rows] == [r.id for r in records]
    assert [r["status"] for r in rows] == [r.status for r in records]
    assert [r["source"] for r in rows] == [r.source for r in records]
    assert [int(r["generation"]) for r in rows] == [r.generation for r in records]
    statuses = {r.status for r in records}
    assert statuses == {"evaluated", "failed", "pending"}
    back = Archive.from_csv(out)
    assert len(back) == len(records)
    for a, b in zip(back.records(), records):
        assert (a.id, a.status, a.source, a.generation, a.value, a.reason) == (b.id, b.status, b.source,
                                                                             b.generation, b.value, b.reason)
        np.testing.assert_array_equal(a.x, b.x)  # full precision round trip


def test_analyze_reads_tao_opts_own_export_without_options(mixed_archive, tmp_path):
    path, records = mixed_archive
    out = tmp_path / "run.csv"
    assert main(["export", str(path), str(out)]) == 0
    report_json = tmp_path / "r.json"
    assert main(["analyze", str(out), "--json", str(report_json)]) == 0
    document = json.loads(report_json.read_text())
    assert document["source"]["objective"] == "value"
    assert document["source"]["params"] == ["a", "b"]  # bookkeeping columns are not parameters
    evaluated = [r for r in records if r.status == "evaluated"]
    assert document["source"]["evaluated"] == len(evaluated)
    assert document["source"]["failed"] == sum(r.status == "failed" for r in records)
    X = np.array([r.x for r in evaluated])
    y = np.array([r.value for r in evaluated])
    expected, _ = analyze_like_cli(X, y)
    assert_report_matches(document, expected)


def test_analyze_of_a_foreign_table_still_needs_the_objective(table, capsys):
    assert main(["analyze", str(table[0])]) == 2
    err = capsys.readouterr().err
    assert "--objective is required" in err and "not a tao-opt CSV export" in err and "f" in err


def test_export_errors(mixed_archive, tmp_path, capsys):
    path, _ = mixed_archive
    assert main(["export", str(tmp_path / "absent.sqlite"), str(tmp_path / "x.csv")]) == 1
    assert "not found" in capsys.readouterr().err
    assert main(["export", str(path), str(tmp_path / "no" / "x.csv")]) == 1
    assert "does not exist" in capsys.readouterr().err
    assert main(["export", str(path), str(path)]) == 2
    assert "must not be the archive" in capsys.readouterr().err
    not_archive = tmp_path / "plain.sqlite"
    not_archive.write_text("hello")
    assert main(["export", str(not_archive), str(tmp_path / "y.csv")]) == 1
    assert not (tmp_path / "y.csv").exists()


def test_profile_is_passed_to_analyze_only_when_it_accepts_one(table, tmp_path, monkeypatch, capsys):
    import tao_opt.analysis as analysis
    from tao_opt import cli as cli_module

    accepts = "profile" in __import__("inspect").signature(analysis.analyze).parameters
    assert cli_module._profile_options("default") == ({"profile": "default"} if accepts else {})
    seen = {}

    def fake(X, y, *, profile="default", **kw):
        seen["profile"] = profile
        return analyze(X, y, **kw)

    monkeypatch.setattr(analysis, "analyze", fake)
    path = table[0]
    assert main(["analyze", str(path), "--objective", "f", "--params", "a", "b", "--profile", "paper"]) == 0
    assert seen["profile"] == "paper"

    def without_profile(X, y, **kw):
        assert "profile" not in kw
        return analyze(X, y, **kw)

    monkeypatch.setattr(analysis, "analyze", without_profile)
    assert main(["analyze", str(path), "--objective", "f", "--params", "a", "b"]) == 0
    assert main(["analyze", str(path), "--objective", "f", "--params", "a", "b", "--profile", "paper"]) == 2
    assert "no profile option" in capsys.readouterr().err
    assert main(["analyze", str(path), "--objective", "f", "--profile", "fast"]) == 2


def test_levels_are_bounded_and_a_zero_noise_level_means_noise_free(table, tmp_path, capsys):
    args = ["analyze", str(table[0]), "--objective", "f", "--params", "a", "b"]
    assert main([*args, "--levels", "1000000"]) == 2  # refused before any work (it ran for ~40 min before)
    assert "must be in [0, 10000]" in capsys.readouterr().err
    out = tmp_path / "r.json"
    assert main([*args, "--noise-level", "0", "--json", str(out)]) == 0  # refused as "must be > 0" before
    capsys.readouterr()
    document = json.loads(out.read_text())
    assert "noise-free" in json.dumps(document)


def test_report_of_a_run_told_its_noise_level_uses_that_level(tmp_path, capsys):
    # a run told noise_level=0 decided with the relative tolerance; its report says so and analyses the same way
    path = tmp_path / "told.sqlite"
    tao_opt.minimize(lambda x: float(np.sum(np.asarray(x) ** 2)), [(-1, 1)] * 2, noise_level=0, max_evaluations=300,
                     seed=1, archive=path, progress=False)
    assert main(["report", str(path)]) == 0
    told = capsys.readouterr().out
    assert "the run decided with noise_level=0 (--noise-level overrides it)" in told.splitlines()[0]
    assert "noise-free (user): relative tolerance" in told
    # --noise-level overrides it, and without the setting the report estimates from the data
    assert main(["report", str(path), "--noise-level", "0.01"]) == 0
    given = capsys.readouterr().out
    assert "decided with noise_level" not in given and "N_L = 0.01 " in given
    with Archive(path) as a:
        settings = dict(a.get_meta("ga_settings"))
        a.set_meta("ga_settings", {**settings, "noise_level": -1})  # damaged: not a level
    assert main(["report", str(path)]) == 0
    damaged = capsys.readouterr().out
    assert "decided with noise_level" not in damaged and "relative tolerance" not in damaged.split("Near the best")[0]


def test_report_of_a_stoppers_run_and_of_a_paper_profile_run_uses_their_settings(tmp_path, capsys):
    from tao_opt.adapters import TopologyStopper

    path = tmp_path / "watched.sqlite"
    stopper = TopologyStopper([(-1, 1)] * 2, maximize=False, batch_size=20, noise_level=0, archive=path)
    X = np.random.default_rng(0).uniform(-1, 1, (120, 2))
    stopper.observe_batch(X, np.sum(X**2, axis=1))
    stopper.archive.close()
    assert main(["report", str(path)]) == 0
    out = capsys.readouterr().out
    assert "decided with noise_level=0" in out.splitlines()[0] and "relative tolerance" in out
    paper = tmp_path / "paper.sqlite"
    tao_opt.minimize(lambda x: float(np.sum(np.asarray(x) ** 2)), [(-1, 1)] * 2, profile="paper", max_evaluations=200,
                     seed=1, archive=paper, progress=False)
    assert main(["report", str(paper)]) == 0
    assert "profile 'paper'" in capsys.readouterr().out.splitlines()[0]
    assert main(["report", str(paper), "--profile", "default"]) == 0
    assert "profile" not in capsys.readouterr().out.splitlines()[0]
