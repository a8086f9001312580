"""Property-based fuzzing of the public boundary: analyze, ask/tell sequences, CSV import.

Each property: the call finishes (a per-example alarm guards against hangs),
raises only ValueError / TypeError / KeyError with a message, leaves the
archive unchanged when it refuses, and returns finite figures where finite
ones are promised.

Profiles: ``TAO_FUZZ_PROFILE=small`` (default: few examples, derandomised, the
file runs in well under a minute) or ``large`` (``benchmarks/fuzz.py`` runs it
in rounds with fresh seeds). With ``TAO_FUZZ_REPORT=path.json`` the number of
cases and their outcomes per property are written there at the end.
"""

from __future__ import annotations

import json
import math
import os
import signal
import sqlite3
import tempfile
import threading
import warnings
from collections import Counter, defaultdict
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, Phase, assume, given, settings
from hypothesis import strategies as st

import tao_opt
from tao_opt import TAOptimizer, analyze
from tao_opt.archive import Archive

PROFILE = os.environ.get("TAO_FUZZ_PROFILE", "small")
_COMMON = dict(deadline=None, suppress_health_check=list(HealthCheck), database=None)
settings.register_profile("tao-small", max_examples=10, derandomize=True, **_COMMON)
_PHASES = [Phase.explicit, Phase.generate] if os.environ.get("TAO_FUZZ_NOSHRINK") else list(Phase)
settings.register_profile("tao-large", max_examples=int(os.environ.get("TAO_FUZZ_EXAMPLES", "150")), phases=_PHASES,
                          **_COMMON)
FUZZ = settings.get_profile("tao-large" if PROFILE == "large" else "tao-small")
#: For properties of items fixed on other branches: no shrinking (each shrink step of a hang costs a guard).
KNOWN = settings(FUZZ, phases=[Phase.explicit, Phase.generate], max_examples=30 if PROFILE == "large" else 5)
#: Seconds one example may take before it counts as a hang.
GUARD = float(os.environ.get("TAO_FUZZ_GUARD", "20"))
ALLOWED = (ValueError, TypeError, KeyError)

OUTCOMES: dict[str, Counter] = defaultdict(Counter)


class Hang(Exception):
    """An example ran past the guard."""


@contextmanager
def guard(seconds: float = GUARD):
    """Raise :class:`Hang` in the main thread when the block runs longer than ``seconds``."""
    if threading.current_thread() is not threading.main_thread() or not hasattr(signal, "setitimer"):
        yield
        return

    def alarm(signum, frame):
        raise Hang(f"no result after {seconds:g} s")

    previous = signal.signal(signal.SIGALRM, alarm)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)


def count(prop: str, outcome: str) -> None:
    """Count one case; with ``TAO_FUZZ_REPORT`` the counts are on disk after every case (a cut run keeps them)."""
    OUTCOMES[prop][outcome] += 1
    target = os.environ.get("TAO_FUZZ_REPORT")
    if target:
        # written whole, then renamed: a round the time budget kills mid-write leaves the last complete counts
        tmp = Path(target).with_suffix(".tmp")
        tmp.write_text(json.dumps({k: dict(v) for k, v in OUTCOMES.items()}, indent=1))
        os.replace(tmp, target)


def refused(prop: str, exc: BaseException) -> None:
    """A refusal must be one of the allowed types and carry a message."""
    count(prop, f"refused {type(exc).__name__}")
    assert isinstance(exc, ALLOWED), f"{type(exc).__name__}: {exc}"
    assert str(exc).strip(), f"{type(exc).__name__} without a message"


# --------------------------------------------------------------------------- analyze

magnitudes = st.sampled_from([1e-300, 1e-150, 1e-12, 1e-3, 1.0, 1e3, 1e12, 1e150, 1e200, 1e300, 1.7e308])


@st.composite
def datasets(draw):
    m = draw(st.integers(1, 45))
    n = draw(st.integers(1, 4))
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    shape = draw(st.sampled_from(["uniform", "collinear", "clustered", "grid", "constant-y", "integer"]))
    X = rng.uniform(0, 1, (m, n))
    if shape == "collinear":
        X = np.outer(rng.uniform(0, 1, m), rng.uniform(-1, 1, n))
    elif shape == "clustered":
        X = rng.uniform(0, 1, (1, n)) + 1e-12 * rng.standard_normal((m, n))
    elif shape == "grid":
        X = np.round(X * 3) / 3
    elif shape == "integer":
        X = rng.integers(0, 3, (m, n)).astype(float)
    y = np.sin(7 * X).sum(axis=1) + 0.1 * rng.standard_normal(m)
    if shape == "constant-y":
        y = np.full(m, 1.0)
    repeats = draw(st.integers(0, 3))
    if repeats and m > 1:
        rows = rng.integers(0, m, repeats)
        X = np.vstack([X, X[rows]])
        y = np.r_[y, y[rows] + 0.01 * rng.standard_normal(repeats)]
    x_scale, y_scale = draw(magnitudes), draw(magnitudes)
    x_shift = draw(st.sampled_from([0.0, 1.0, -1e6]))
    y_sign = draw(st.sampled_from([1.0, -1.0]))
    with np.errstate(over="ignore"):
        X = (X + x_shift) * x_scale
        y = y * y_scale * y_sign
    return X, y


analyze_options = st.fixed_dictionaries(
    {},
    optional={
        "maximize": st.booleans(),
        "normalize": st.booleans(),
        "levels": st.sampled_from([0, 1, 5, 20, (0.0, 0.5), (1e300,)]),
        "noise_multiples": st.sampled_from([(), (2.0,), (0.5, 3.0)]),
        "duplicate_tol": st.sampled_from([1e-9, 1e-3, 0.1]),
        "erm_step": st.sampled_from(["normalized", "paper"]),
        "erm_solver": st.sampled_from(["active-set", "iterate"]),
        "erm_max_iter": st.sampled_from([1, 50, 1000]),
        "noise_estimator": st.sampled_from(["close-pairs", "corrected"]),
        "compute_depth": st.booleans(),
        "compute_mds": st.booleans(),
        "noise_level": st.sampled_from([None, 0.0, 1.0]),
    },
)


def check_report(report, y: np.ndarray) -> None:
    assert np.isfinite(report.y).all(), "report.y not finite"
    assert np.isfinite(report.spread).all(), "report.spread not finite"
    assert all(math.isfinite(m.value) and np.isfinite(m.x).all() for m in report.maxima), "maximum not finite"
    assert math.isfinite(report.noise.level) and report.noise.level >= 0, f"noise level {report.noise.level}"
    assert np.isfinite(report.persistence.eps).all(), "eps grid not finite"
    assert report.y.max() <= y.max() and report.y.min() >= y.min(), "merged values outside the data's range"


def run_analyze(prop: str, X, y, kw, seconds: float = GUARD) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # a warning is not a failure; its consequences are checked
        try:
            with guard(seconds):
                report = analyze(X, y, **kw)
        except Hang as hang:  # re-raised without the interrupted frames (pytest cannot format them)
            count(prop, "hang")
            raise AssertionError(f"{prop}: {hang}") from None
        except Exception as exc:
            refused(prop, exc)
            return
    check_report(report, y)
    count(prop, "ok")


@FUZZ
@given(data=datasets(), kw=analyze_options)
def test_analyze_finishes_and_refuses_cleanly(data, kw):
    X, y = data
    assume(np.isfinite(X).all() and np.isfinite(y).all())
    run_analyze("analyze", X, y, kw)


@KNOWN
@given(data=datasets())
def test_analyze_with_duplicate_tol_zero(data):
    X, y = data
    assume(np.isfinite(X).all() and np.isfinite(y).all())
    run_analyze("analyze duplicate_tol=0", X, y, {"duplicate_tol": 0.0}, seconds=5.0)


@FUZZ
@given(
    bad=st.sampled_from([
        {"X": [[np.nan, 1.0]] * 5}, {"X": "abc"}, {"X": [[1 + 1j, 0.0]] * 5}, {"y": [True] * 5},
        {"y": [[1.0]] * 5}, {"kw": {"maximize": "yes"}}, {"kw": {"noise_multiples": 2.0}},
        {"kw": {"levels": -1}}, {"kw": {"levels": "5"}}, {"kw": {"tie_tol": math.inf}},
        {"kw": {"graph_k": 1}}, {"kw": {"erm_alpha": 2.0}}, {"kw": {"seed": -1}},
        {"kw": {"bounds": [(0, 1), (0, 0.5)]}}, {"kw": {"noise_level": -1.0}},
        {"kw": {"duplicate_tol": math.nan}}, {"y": [1e308, -1e308, 0.0, 1.0, 2.0]},
    ]),
)
def test_analyze_refuses_bad_input_with_a_named_argument(bad):
    X = bad.get("X", [[0.1, 0.2], [0.4, 0.9], [0.8, 0.3], [0.5, 0.5], [0.9, 0.9]])
    y = bad.get("y", [1.0, 2.0, 3.0, 4.0, 5.0])
    with guard():
        with pytest.raises(ALLOWED) as info:
            analyze(X, y, **bad.get("kw", {}))
    count("analyze bad input", f"refused {info.type.__name__}")
    assert str(info.value).strip()


# --------------------------------------------------------------------------- ask / tell

told_values = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.none(),
    st.sampled_from(["1.0", "x", [1.0], (2.0,), {"v": 1}, True, np.float32(0.5), np.int64(3), np.nan]),
)
operations = st.lists(
    st.one_of(
        st.tuples(st.just("ask"), st.one_of(st.none(), st.integers(1, 6), st.sampled_from([0, -1, 2.5, "3", True]))),
        st.tuples(st.just("tell"), st.integers(0, 30), told_values),
        st.tuples(st.just("tell-pending"), st.integers(0, 30), st.floats(-1e6, 1e6)),
        st.tuples(st.just("tell-batch"), st.integers(0, 30), st.lists(told_values, max_size=3)),
        st.tuples(st.just("failure"), st.integers(0, 30), st.sampled_from(["crash", "", 5])),
        st.tuples(st.just("prior"), st.integers(0, 3), st.floats(-10, 10)),
        st.tuples(st.just("reopen"), st.none(), st.none()),
    ),
    min_size=1,
    max_size=30,
)


def snapshot(archive: Archive) -> list[tuple]:
    return [(r.id, r.status, r.value, r.reason, r.x.tobytes()) for r in archive.records()]


def first_pending(opt: TAOptimizer, handed: dict):
    for rid in sorted(handed):
        if opt.archive.record(rid).status == "pending":
            return handed[rid]
    return None


def apply(opt: TAOptimizer, op, handed: dict, prop: str):
    kind, a, b = op
    if kind == "ask":
        out = opt.ask() if a is None else opt.ask(a)
        for c in out:
            handed[c.id] = c
        if out:  # keep every batch alive: its first result is a number (an all-failed generation is item 1)
            opt.tell(out[0], float(out[0].x.sum()))
        return
    if kind == "tell":
        target = handed.get(a, a)
        opt.tell(target, b)
    elif kind == "tell-pending":
        c = first_pending(opt, handed)
        if c is not None:
            opt.tell(c, b)
    elif kind == "tell-batch":
        ids = [handed.get(a + i, a + i) for i in range(len(b))]
        opt.tell(ids, b)
    elif kind == "failure":
        opt.tell_failure(handed.get(a, a), b)
    elif kind == "prior":
        opt.tell_prior(np.full((a, 2), 0.25), [b] * a)


@FUZZ
@given(ops=operations, sqlite=st.booleans(), mode=st.sampled_from(["generational", "steady-state"]),
       pop=st.integers(4, 8))
def test_ask_tell_sequences(ops, sqlite, mode, pop):
    prop = f"ask/tell {'sqlite' if sqlite else 'memory'}"
    tmp = tempfile.TemporaryDirectory(prefix="tao-fuzz-") if sqlite else None
    path = None if tmp is None else Path(tmp.name) / "run.sqlite"

    def make():
        return TAOptimizer([(-1, 1), (0, 2)], population_size=pop, seed=3, monitor=None, archive=path, mode=mode)

    opt = make()
    handed: dict = {}
    try:
        for op in ops:
            if op[0] == "reopen":
                if path is not None:
                    opt.archive.close()
                    opt = make()
                continue
            before = snapshot(opt.archive)
            try:
                with guard():
                    apply(opt, op, handed, prop)
            except Hang as hang:
                count(prop, "hang")
                raise AssertionError(f"{prop}: {hang} at {op!r}") from None
            except Exception as exc:
                refused(prop, exc)
                assert snapshot(opt.archive) == before, f"a refused {op[0]} changed the archive"
                continue
            count(prop, "ok")
        X, y = opt.archive.evaluated_arrays()
        assert np.isfinite(X).all() and np.isfinite(y).all()
        assert opt.archive.n_pending + opt.archive.n_evaluated + opt.archive.n_failed == len(opt.archive)
        if path is not None:
            mine = snapshot(opt.archive)
            opt.archive.close()
            with Archive(path, read_only=True) as again:
                assert snapshot(again) == mine, "the file differs from the archive in memory"
    finally:
        opt.archive.close()
        if tmp is not None:
            tmp.cleanup()


@KNOWN
@given(value=st.sampled_from([10**400, -(10**400), np.timedelta64(3, "s"), np.datetime64("2020-01-01")]))
def test_tell_refuses_values_that_are_not_real_numbers(value):
    opt = TAOptimizer([(-1, 1)] * 2, population_size=4, seed=1, monitor=None)
    (c, *_) = opt.ask()
    before = snapshot(opt.archive)
    with pytest.raises(ALLOWED):
        opt.tell(c, value)
    assert snapshot(opt.archive) == before
    with pytest.raises(ALLOWED):
        opt.tell_prior([[0.1, 0.1]], [value])
    assert snapshot(opt.archive) == before
    count("tell hostile values", "refused")


# --------------------------------------------------------------------------- CSV import

cells = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.integers(-(10**20), 10**20).map(str),
    st.sampled_from(["", " ", "1_0", "0x1A", "1e400", "-0", "nan", "\u0661\u0662", "caf\u00e9", "a,b", 'q"uote',
                     "line\nbreak", "\x00", "pending", "evaluated", "failed", "\u00a0"]),
    st.text(max_size=8),
)


@st.composite
def tables(draw):
    if draw(st.booleans()):
        return draw(numeric_tables())
    n_cols = draw(st.integers(1, 5))
    header = draw(st.lists(st.sampled_from(["a", "b", "c", "value", "status", "id", "generation", "reason", "x0",
                                            "note", " a", "\u00e9"]), min_size=n_cols, max_size=n_cols))
    rows = draw(st.lists(st.lists(cells, min_size=n_cols, max_size=n_cols + draw(st.integers(0, 1))), max_size=8))
    text = "\n".join(",".join(f'"{c}"' if ("," in c or "\n" in c) and '"' not in c else c for c in row)
                     for row in [header, *rows])
    if draw(st.booleans()):
        text += "\n" + "x" * draw(st.sampled_from([10, 140_000]))
    encoding = draw(st.sampled_from(["utf-8", "utf-8-sig", "latin-1", "utf-16"]))
    data = text.encode(encoding, errors="replace")
    if draw(st.integers(0, 9)) == 0:
        data = draw(st.binary(max_size=64)) + data
    return data


@st.composite
def numeric_tables(draw):
    """Tables of evaluations (parameters a, b and a value), sometimes with one hostile cell or byte."""
    rows = draw(st.lists(st.tuples(st.floats(-1e6, 1e6), st.floats(-1e300, 1e300), st.one_of(
        st.floats(allow_nan=True, allow_infinity=True), st.none())), min_size=1, max_size=12))
    header = draw(st.sampled_from([["a", "b", "value"], ["value", "a", "b"], ["id", "a", "b", "value"]]))
    lines = [",".join(header)]
    for i, (a, b, v) in enumerate(rows):
        cell = {"a": repr(a), "b": repr(b), "value": "" if v is None else repr(v), "id": str(len(rows) - 1 - i)}
        lines.append(",".join(cell[h] for h in header))
    if draw(st.integers(0, 2)) == 0:  # one hostile cell
        line = draw(st.integers(1, len(lines) - 1))
        cells = lines[line].split(",")
        cells[draw(st.integers(0, len(cells) - 1))] = draw(st.sampled_from(["1_0", "n/a", "\x00", "\u0661", "1e999",
                                                                          " 2 ", "", "caf\u00e9", "0x10"]))
        lines[line] = ",".join(cells)
    return "\n".join(lines).encode(draw(st.sampled_from(["utf-8", "utf-8-sig", "latin-1"])), errors="replace")


csv_options = st.fixed_dictionaries(
    {},
    optional={
        "objective": st.sampled_from(["value", "a", "missing"]),
        "params": st.sampled_from([None, ["a"], ["a", "b"], ["value"], ["nope"]]),
        "status_column": st.sampled_from(["status", "b"]),
    },
)


@FUZZ
@given(data=tables(), kw=csv_options)
def test_csv_import_of_random_bytes(data, kw):
    prop = "csv import"
    with tempfile.TemporaryDirectory(prefix="tao-fuzz-") as tmp:
        path = Path(tmp) / "table.csv"
        path.write_bytes(data)
        try:
            with guard():
                archive = Archive.from_csv(path, **kw)
        except Hang as hang:  # re-raised without the interrupted frames (pytest cannot format them)
            count(prop, "hang")
            raise AssertionError(f"{prop}: {hang}") from None
        except Exception as exc:
            refused(prop, exc)
            assert str(path) in str(exc) or "params" in str(exc), f"the message names no file: {exc}"
            return
        X, y = archive.evaluated_arrays()
        assert np.isfinite(X).all() and np.isfinite(y).all()
        for r in archive.records():
            assert np.isfinite(r.x).all() and r.x.size == archive.dim
        count(prop, "ok")


def archive_bytes() -> bytes:
    with tempfile.TemporaryDirectory(prefix="tao-fuzz-") as tmp:
        path = Path(tmp) / "good.sqlite"
        with Archive(path) as a:
            a.add_evaluated([[i * 0.1, 1.0 - i * 0.1] for i in range(30)], [float(i) for i in range(30)])
            a.set_meta("ga_settings", {"seed": 1, "nested": [[1, 2], {"a": None}]})
            a.append_history({"generation": 0, "best": 1.5})
        return path.read_bytes()


GOOD_ARCHIVE = archive_bytes()


@st.composite
def damaged_archives(draw):
    data = bytearray(GOOD_ARCHIVE)
    for _ in range(draw(st.integers(1, 8))):
        at = draw(st.integers(0, len(data) - 1))
        data[at] = draw(st.integers(0, 255))
    if draw(st.booleans()):
        data = data[: draw(st.integers(0, len(data)))]
    return bytes(data)


@FUZZ
@given(data=st.one_of(tables(), damaged_archives()))
def test_archive_open_of_random_bytes(data):
    """Any file content (random, or a damaged archive): opened, or refused naming the file; never a raw error."""
    prop = "archive open"
    with tempfile.TemporaryDirectory(prefix="tao-fuzz-") as tmp:
        path = Path(tmp) / "run.sqlite"
        path.write_bytes(data)
        try:
            with guard():
                with Archive(path) as opened:
                    X, y = opened.evaluated_arrays()
                    assert np.isfinite(X).all() and np.isfinite(y).all()
                    opened.history(), [opened.get_meta(k) for k in opened.meta_keys()]
        except Hang as hang:  # re-raised without the interrupted frames (pytest cannot format them)
            count(prop, "hang")
            raise AssertionError(f"{prop}: {hang}") from None
        except Exception as exc:
            refused(prop, exc)
            assert "run.sqlite" in str(exc)
            if not data.startswith(b"SQLite format 3"):
                assert path.read_bytes() == data, "a foreign file was changed"
            return
        count(prop, "ok")
        assert len(data) == 0 or sqlite3.connect(path).execute("SELECT 1").fetchone() == (1,)


def test_archive_whose_table_name_is_not_utf8_is_refused_naming_the_file(tmp_path):
    """A damaged byte in a name of sqlite_master (found by the fuzzer): ValueError naming the file, file unchanged."""
    data = bytearray(GOOD_ARCHIVE)
    at = data.find(b"tablerecordsrecords")
    assert at > 0
    data[at + 5] = 0xD3  # "records" -> "\xd3ecords": not UTF-8
    path = tmp_path / "run.sqlite"
    path.write_bytes(bytes(data))
    with pytest.raises(ValueError, match="run.sqlite.*not UTF-8") as info:
        Archive(path)
    assert not isinstance(info.value, UnicodeDecodeError)
    with pytest.raises(ValueError, match="run.sqlite"):
        Archive(path, read_only=True)
    assert path.read_bytes() == bytes(data)


def test_subnormal_objective_values_are_analysed():
    # the rescaling overflowed (math.ldexp(1, 1030)) before
    X = np.random.default_rng(0).uniform(0, 1, (40, 2))
    report = tao_opt.analyze(X, 1e-310 * (1 - np.sum((X - 0.3) ** 2, 1)))
    big = tao_opt.analyze(X, 1 - np.sum((X - 0.3) ** 2, 1))
    assert report.best_index == big.best_index and len(report.maxima) == len(big.maxima) > 0


def test_huge_objective_values_end_the_run_as_failures_and_large_ones_are_analysed():
    f = lambda x: 1e160 * (1 - float(np.sum((x - 0.3) ** 2)))  # noqa: E731
    opt = tao_opt.TAOptimizer([(0, 1), (0, 1)], seed=1, max_evaluations=400)
    for _ in range(50):  # the README loop, bounded: it used to spin for ever after a LinAlgError in tell()
        if opt.stop():
            break
        for c in opt.ask():
            opt.tell(c, f(c.x))
    assert opt.stop() and "no-success" in opt.stop().rules
    assert "beyond +-1e+150" in opt.archive.records(status="failed")[0].reason
    g = lambda x: 1e149 * (1 - float(np.sum((x - 0.3) ** 2)))  # noqa: E731
    res = tao_opt.maximize(g, [(0, 1), (0, 1)], seed=1, max_evaluations=300, progress=False)
    assert res.optimizer.history[-1]["noise_level"] is not None and np.linalg.norm(res.x - 0.3) < 0.05


def test_a_numerical_failure_of_the_monitor_is_no_verdict_not_a_stuck_run(monkeypatch, caplog):
    opt = tao_opt.TAOptimizer([(0, 1), (0, 1)], seed=1, max_evaluations=150)

    def broken(*args, **kwargs):
        raise np.linalg.LinAlgError("SVD did not converge")

    monkeypatch.setattr(opt.monitor, "diagnose", broken)
    with caplog.at_level("WARNING", logger="tao_opt"):
        while not opt.stop():
            for c in opt.ask():
                opt.tell(c, -float(np.sum((c.x - 0.3) ** 2)))
    assert opt.n_evaluations == 150 and len(opt.history) == 3
    assert "the topological analysis failed (LinAlgError" in caplog.text


def test_a_run_that_could_never_end_is_refused_and_levels_are_bounded():
    f = lambda x: -float(x[0] ** 2)  # noqa: E731
    with pytest.raises(ValueError, match="stop_rules .* hold no MaxEvaluations or MaxGenerations rule"):
        tao_opt.maximize(f, [(-1, 1)], stop_rules=[], progress=False)  # it ran for ever before
    res = tao_opt.maximize(f, [(-1, 1)], stop_rules=[], max_evaluations=40, progress=False)
    assert res.nfev == 40
    X = np.random.default_rng(0).uniform(0, 1, (30, 2))
    with pytest.raises(ValueError, match=r"levels must be an integer in \[0, 10000\]"):
        analyze(X, X.sum(axis=1), levels=10**6)
    with pytest.raises(ValueError, match="at most 10000 distinct eps values"):
        analyze(X, X.sum(axis=1), levels=np.linspace(0, 1, 20_001))


def test_misuse_of_recommend_and_next_stage_names_the_problem():
    from tao_opt.decisions import recommend

    for bad in (None, {}):  # AttributeError: ... has no attribute 'n_points' before
        with pytest.raises(ValueError, match="report must be a TopologyReport"):
            recommend(bad)
    with pytest.raises(ValueError, match=r"next_stage\(\) needs evaluated points"):  # "X and y hold no point" before
        TAOptimizer([(0, 1)]).next_stage()


def test_a_noise_level_beyond_the_value_bound_is_refused_where_it_would_overflow():
    from tao_opt.decisions import recommend
    from tao_opt.stages import GradientAscent

    X = np.random.default_rng(0).uniform(0, 1, (40, 2))
    y = -np.sum(X**2, axis=1)
    # RuntimeWarnings, an infinite eps and LAPACK's "DLASCL illegal value" on stderr before
    with pytest.raises(ValueError, match="noise_level must be at most 1e"):
        analyze(X, y, noise_level=1e300)
    with pytest.raises(ValueError, match=r"noise_level must be a number in \[0, 1e\+150\]"):
        recommend(analyze(X, y), noise_level=1e308)
    with pytest.raises(ValueError, match="overflows float64"):  # figures["eps"] was inf
        recommend(analyze(X, y), noise_multiple=1e308, noise_level=1e10)
    archive = tao_opt.Archive()
    archive.add_evaluated(X, y)
    with pytest.raises(ValueError, match="noise_level must be a number"):
        GradientAscent([0.5, 0.5], archive=archive, space=tao_opt.SearchSpace.from_bounds([(0, 1)] * 2),
                       noise_level=1e300)
