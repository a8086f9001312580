"""Archive behaviour common to all backends (run here in memory)."""

import threading

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from tao_opt.archive import Archive, Record
from tao_opt.space import SearchSpace


@pytest.fixture
def space():
    return SearchSpace.from_bounds([(0.0, 10.0), (-1.0, 1.0)], names=["chord", "twist"])


@pytest.fixture
def archive(space):
    a = Archive(space=space)
    a.add_candidates([[1.0, 0.0], [2.0, 0.5], [3.0, -0.5]], generation=0)
    return a


def snapshot(a):
    return (a.records(), len(a), a.n_evaluated, a.n_failed, a.n_pending, a.history(), a.space)


def test_ids_statuses_and_counts(archive):
    assert [r.id for r in archive.records()] == [0, 1, 2]
    assert archive.n_pending == 3 and len(archive) == 3
    archive.mark_asked([0, 1], when=100.0)
    archive.set_value(0, 2.5, when=101.0)
    archive.set_failed(1, "solver diverged", when=102.0)
    ids = archive.add_evaluated([[5.0, 0.0]], [7.0])
    assert ids == [3]
    r0, r1 = archive.record(0), archive.record(1)
    assert (r0.status, r0.value, r0.ask_time, r0.tell_time) == ("evaluated", 2.5, 100.0, 101.0)
    assert (r1.status, r1.value, r1.reason, r1.tell_time) == ("failed", None, "solver diverged", 102.0)
    prior = archive.record(3)
    assert (prior.source, prior.generation, prior.ask_time) == ("prior", -1, None)
    assert (archive.n_evaluated, archive.n_failed, archive.n_pending) == (2, 1, 1)
    assert [r.id for r in archive.records(status="evaluated")] == [0, 3]
    assert [r.id for r in archive.records(source="prior")] == [3]
    assert [r.id for r in archive.records(status="pending", source="ga")] == [2]


def test_record_is_immutable(archive):
    with pytest.raises(ValueError):
        archive.record(0).x[0] = 99.0
    assert archive.record(0).x[0] == 1.0


@pytest.mark.parametrize(
    "call, error, words",
    [
        (lambda a: a.set_value(0, 1.0), ValueError, ["record 0", "evaluated"]),
        (lambda a: a.set_failed(0, "x"), ValueError, ["record 0", "evaluated"]),
        (lambda a: a.set_value(1, 1.0), ValueError, ["record 1", "failed"]),
        (lambda a: a.mark_asked([2, 0]), ValueError, ["record 0", "evaluated"]),
        (lambda a: a.set_value(17, 1.0), KeyError, ["17"]),
        (lambda a: a.set_failed(-1, "x"), KeyError, ["-1"]),
        (lambda a: a.set_value(2, float("nan")), ValueError, ["nan"]),
        (lambda a: a.set_value(2, float("inf")), ValueError, ["inf"]),
        (lambda a: a.set_value(2, "abc"), ValueError, ["abc"]),
        (lambda a: a.add_candidates([[1.0, 2.0, 3.0]], 1), ValueError, ["2 coordinates", "(1, 3)"]),
        (lambda a: a.add_candidates([[np.nan, 0.0]], 1), ValueError, ["chord", "finite"]),
        (lambda a: a.add_evaluated([[1.0, 0.0]], [np.inf]), ValueError, ["finite"]),
        (lambda a: a.add_evaluated([[1.0, 0.0]], [1.0, 2.0]), ValueError, ["2 values for 1 points"]),
        (lambda a: a.add_candidates([[1.0, 0.0]], 1.5), ValueError, ["generation", "1.5"]),
        (lambda a: a.set_value(2, 1.0, when="noon"), ValueError, ["when", "noon"]),
        (lambda a: a.set_meta("k", object()), TypeError, ["'k'", "JSON"]),
        (lambda a: a.append_history([1, 2]), TypeError, ["mapping"]),
    ],
)
def test_errors_name_the_problem_and_leave_archive_unchanged(archive, call, error, words):
    archive.set_value(0, 1.0, when=5.0)
    archive.set_failed(1, "boom", when=6.0)
    before = snapshot(archive)
    with pytest.raises(error) as info:
        call(archive)
    for word in words:
        assert word in str(info.value)
    assert snapshot(archive) == before


def test_unknown_status_filter_is_refused(archive):
    with pytest.raises(ValueError, match="'done'"):
        archive.records(status="done")


def test_cleaning_merges_within_tolerance_not_beyond(space):
    # tol 1e-3 in normalised units is 0.01 in chord (width 10)
    a = Archive(space=space, duplicate_tol=1e-3)
    a.add_evaluated([[1.0, 0.0], [1.004, 0.0], [1.008, 0.0]], [1.0, 2.0, 4.0])  # a chain within tol
    a.add_evaluated([[1.03, 0.0]], [10.0])  # 3e-3 from the last: separate
    merged = a.cleaned()
    np.testing.assert_array_equal(merged.counts, [3, 1])
    np.testing.assert_allclose(merged.y, [7.0 / 3.0, 10.0])
    np.testing.assert_allclose(merged.spread, [np.sqrt(7.0 / 3.0), 0.0])
    np.testing.assert_allclose(merged.X, [[1.004, 0.0], [1.03, 0.0]])
    np.testing.assert_array_equal(merged.groups, [0, 0, 0, 1])
    X, y = a.points()
    assert X.shape == (2, 2) and y.tolist() == merged.y.tolist()


def test_cleaning_without_space_normalises_by_data_range():
    a = Archive(duplicate_tol=1e-3)
    # chord spans 0..100, so 0.05 is 5e-4 normalised (merged) and 0.2 is 2e-3 (not merged);
    # the second coordinate is constant: its zero range counts as 1, no division by zero
    a.add_evaluated([[0.0, 5.0], [100.0, 5.0], [50.0, 5.0], [50.05, 5.0], [50.25, 5.0]], [0, 1, 2, 4, 8])
    merged = a.cleaned()
    np.testing.assert_array_equal(merged.counts, [1, 1, 2, 1])
    np.testing.assert_allclose(merged.y, [0.0, 1.0, 3.0, 8.0])
    np.testing.assert_allclose(merged.spread[2], np.sqrt(2.0))
    assert np.isfinite(merged.X).all()


def test_failed_and_pending_never_enter_points(space):
    a = Archive(space=space)
    a.add_evaluated([[1.0, 0.0]], [3.0])
    ids = a.add_candidates([[1.0, 0.0], [1.0, 0.0], [4.0, 0.0]], generation=0)
    a.set_failed(ids[0], "crash")
    merged = a.cleaned()
    assert merged.counts.tolist() == [1] and merged.y.tolist() == [3.0]
    X, y = a.evaluated_arrays()
    assert X.tolist() == [[1.0, 0.0]] and y.tolist() == [3.0]


def test_cleaned_is_cached_until_the_evaluated_data_changes(archive):
    archive.set_value(0, 1.0)
    first = archive.cleaned()
    assert archive.cleaned() is first
    assert archive.evaluated_arrays()[1] is archive.evaluated_arrays()[1]
    # writes that do not touch the evaluated points keep the cache
    archive.set_meta("note", 1)
    archive.append_history({"generation": 0})
    new = archive.add_candidates([[4.0, 0.0]], 1)
    archive.mark_asked(new)
    archive.set_failed(1, "crash")
    assert archive.cleaned() is first
    archive.set_value(2, 5.0)
    second = archive.cleaned()
    assert second is not first and second.y.tolist() == [1.0, 5.0]
    with pytest.raises(RuntimeError), archive.transaction():
        archive.set_value(new[0], 9.0)
        assert archive.cleaned().y.tolist() == [1.0, 5.0, 9.0]
        raise RuntimeError
    assert archive.cleaned().y.tolist() == [1.0, 5.0]


def test_records_by_status_are_in_id_order_whatever_the_tell_order(archive):
    archive.add_candidates([[4.0, 0.0], [5.0, 0.0]], 1)
    for i in (4, 1, 3):
        archive.set_value(i, float(i))
    assert [r.id for r in archive.records(status="evaluated")] == [1, 3, 4]
    assert [r.id for r in archive.records(status="pending")] == [0, 2]
    assert archive.evaluated_arrays()[1].tolist() == [1.0, 3.0, 4.0]


def test_empty_archive_points_have_the_space_dimension(space):
    X, y = Archive(space=space).points()
    assert X.shape == (0, 2) and y.shape == (0,)


def test_dimension_is_fixed_by_first_points_without_space():
    a = Archive()
    a.add_candidates([[1.0, 2.0, 3.0]], 0)
    with pytest.raises(ValueError, match=r"\(M, 3\)"):
        a.add_candidates([[1.0, 2.0]], 0)
    with pytest.raises(ValueError, match="2 parameters"):
        a.bind_space(SearchSpace.from_bounds([(0, 1), (0, 1)]))


def test_bind_space_mismatch_names_the_difference(space):
    a = Archive(space=space)
    a.bind_space(SearchSpace.from_bounds([(0.0, 10.0), (-1.0, 1.0)], names=["chord", "twist"]))  # same: fine
    with pytest.raises(ValueError, match="upper bound of 'twist'"):
        a.bind_space(SearchSpace.from_bounds([(0.0, 10.0), (-1.0, 2.0)], names=["chord", "twist"]))
    with pytest.raises(ValueError, match="names differ"):
        a.bind_space(SearchSpace.from_bounds([(0.0, 10.0), (-1.0, 1.0)], names=["chord", "sweep"]))


def test_transaction_rollback_restores_everything():
    a = Archive()
    a.add_candidates([[1.0], [2.0]], 0)
    a.set_meta("rng", {"state": 1})
    before = snapshot(a), a.get_meta("rng")
    with pytest.raises(RuntimeError, match="abort"), a.transaction():
        a.bind_space(SearchSpace.from_bounds([(0, 5)]))
        a.add_candidates([[3.0], [4.0]], 1)
        a.set_value(0, 1.0)
        a.set_failed(1, "x")
        a.mark_asked([2])
        a.set_meta("rng", {"state": 2})
        a.set_meta("new", 3)
        a.append_history({"generation": 1})
        assert len(a) == 4 and a.n_evaluated == 1
        raise RuntimeError("abort")
    assert (snapshot(a), a.get_meta("rng")) == before
    assert a.get_meta("new") is None and a.space is None and a.points()[1].size == 0
    assert a.add_candidates([[5.0]], 1) == [2]  # ids continue from the restored state


def test_nested_transaction_inner_failure_undoes_only_inner():
    a = Archive()
    with a.transaction():
        a.add_candidates([[1.0]], 0)
        with pytest.raises(KeyError), a.transaction():
            a.add_candidates([[2.0]], 0)
            a.set_value(5, 1.0)
        a.set_value(0, 3.0)
    assert len(a) == 1 and a.record(0).value == 3.0


def test_meta_accepts_numpy_and_returns_copies(archive):
    archive.set_meta("state", {"pos": np.int64(3), "key": np.arange(3, dtype=np.uint32), "x": np.float32(0.5)})
    got = archive.get_meta("state")
    assert got == {"pos": 3, "key": [0, 1, 2], "x": 0.5}
    got["pos"] = 99
    assert archive.get_meta("state")["pos"] == 3
    assert archive.get_meta("missing", default="d") == "d"


def test_history_keeps_order(archive):
    for g in range(3):
        archive.append_history({"generation": g, "best": g * 1.5})
    assert archive.history() == [{"generation": g, "best": g * 1.5} for g in range(3)]


def test_concurrent_tells_from_threads():
    a = Archive()
    ids = a.add_candidates(np.zeros((400, 1)) + np.arange(400)[:, None], 0)

    def tell(part):
        for i in part:
            a.set_value(i, float(i))

    threads = [threading.Thread(target=tell, args=(ids[k::4],)) for k in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert a.n_evaluated == 400 and a.n_pending == 0
    assert a.evaluated_arrays()[1].tolist() == [float(i) for i in range(400)]


def test_record_equality_compares_parameters():
    r = Record(0, [1.0, 2.0], 0, "pending")
    assert r == Record(0, np.array([1.0, 2.0]), 0, "pending")
    assert r != Record(0, [1.0, 2.5], 0, "pending")


def test_invalid_duplicate_tol():
    with pytest.raises(ValueError, match="duplicate_tol.*-1"):
        Archive(duplicate_tol=-1)


def test_analyze_passes_raw_rows_bounds_and_options(space, monkeypatch):
    import tao_opt.archive.core as core

    seen = {}
    monkeypatch.setattr(core, "_analyze", lambda X, y, **kw: seen.update(X=X, y=y, kw=kw) or "report")
    a = Archive(space=space)
    a.add_evaluated([[1.0, 0.0], [1.0, 0.0], [2.0, 0.5]], [1.0, 3.0, 2.0])  # a repeat: passed unmerged
    a.add_candidates([[3.0, 0.0]], 0)
    assert a.analyze(maximize=False, levels=7) == "report"
    assert seen["X"].tolist() == [[1.0, 0.0], [1.0, 0.0], [2.0, 0.5]] and seen["y"].tolist() == [1.0, 3.0, 2.0]
    assert seen["kw"] == {"maximize": False, "levels": 7, "bounds": space, "duplicate_tol": a.duplicate_tol}
    a.analyze(bounds=None, duplicate_tol=0.1)
    assert seen["kw"] == {"bounds": None, "duplicate_tol": 0.1}


def test_analyze_runs_the_real_analysis(space):
    pytest.importorskip("tao_opt.analysis")
    rng = np.random.default_rng(1)
    a = Archive(space=space)
    X = space.denormalize(rng.random((25, 2)))
    y = -((X[:, 0] - 5.0) ** 2) - 10 * X[:, 1] ** 2
    a.add_evaluated(X, y)
    report = a.analyze(maximize=True)
    assert max(m.value for m in report.maxima) == y.max()


def test_candidates_handed_out_at_creation_carry_their_ask_time(space):
    archive = Archive(space=space)
    ids = archive.add_candidates(np.full((3, 2), 0.5) + np.arange(3)[:, None] * 0.1, generation=0, asked=2)
    times = [archive.record(i).ask_time for i in ids]
    assert times[0] is not None and times[0] == times[1] and times[2] is None
    archive.mark_asked(ids[2])
    assert archive.record(ids[2]).ask_time >= times[0]
    with pytest.raises(ValueError, match="asked must be between 0 and the number of candidates 1, got 2"):
        archive.add_candidates([[0.1, 0.1]], generation=0, asked=2)
    assert len(archive) == 3


def test_repeats_flags_copies_of_evaluated_points_and_of_earlier_rows(space):
    a = Archive(space=space)
    a.add_evaluated([[1.0, 0.0], [2.0, 0.5]], [1.0, 2.0])
    a.add_candidates([[3.0, 0.0]], 0)  # pending: not a known point
    found = a.repeats([[1.0, 0.0], [3.0, 0.0], [1.0 + 1e-12, 0.5], [2.0, 0.5 + 1e-10], [1.0, 0.5]])
    assert found.tolist() == [True, False, False, True, True]  # row 4 repeats row 2 within 1e-9
    # rows=: only those are compared with the evaluated points; every row still with the earlier rows
    found = a.repeats([[1.0, 0.0], [2.0, 0.5], [1.0 + 1e-12, 0.5], [1.0, 0.5]], rows=[1])
    assert found.tolist() == [False, True, False, True]
    for bad in ([4], [-1], [[0]], [0.5]):
        with pytest.raises(ValueError, match="rows must be indices of the 2 rows"):
            a.repeats([[1.0, 0.0], [2.0, 0.5]], rows=bad)


@pytest.mark.parametrize("make, error, words", [
    (lambda: Archive(duplicate_tol="x"), ValueError, "duplicate_tol must be a finite number"),
    (lambda: Archive(duplicate_tol=True), ValueError, "duplicate_tol must be a finite number"),
    (lambda: Archive(5), TypeError, "path must be a file path"),
    (lambda: Archive().add_candidates([[0.1], [0.1, 0.2]], 0), ValueError, "xs must be numbers"),
    (lambda: Archive(space=SearchSpace.from_bounds([(0, 1)])).add_candidates([["a"]], 0), ValueError, "xs must be numbers"),
])
def test_bad_constructor_and_point_arguments_are_named(make, error, words):
    with pytest.raises(error, match=words):
        make()


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 10_000))
def test_cleaned_kept_incrementally_equals_cleaning_everything(seed):
    """cleaned() extends the previous result when it can; it must equal merge_duplicates on all rows."""
    from tao_opt.topology.duplicates import merge_duplicates

    rng = np.random.default_rng(seed)
    space = SearchSpace.from_bounds([(-1.0, 1.0), (0.0, 10.0), (5.0, 6.0)])
    archive = Archive(space=space)
    pending: list[int] = []
    for _ in range(40):
        action = rng.integers(7)
        if action == 0 or not pending:
            pending += archive.add_candidates(space.denormalize(rng.random((int(rng.integers(1, 8)), 3))), 0)
        elif action == 1:  # a result, in any order (sometimes an old candidate told late)
            archive.set_value(pending.pop(int(rng.integers(len(pending)))), float(rng.normal()))
        elif action == 2:  # a repeat of an evaluated point: merges
            X, _ = archive.evaluated_arrays()
            if len(X):
                archive.add_evaluated(X[int(rng.integers(len(X)))][None] + 1e-12, [float(rng.normal())])
        elif action == 3:
            archive.set_failed(pending.pop(), "crashed")
        elif action == 5:  # a point 0.9 tolerances from an evaluated row: chains groups, as merge_duplicates does
            X, _ = archive.evaluated_arrays()
            if len(X):
                u = space.normalize(X[int(rng.integers(len(X)))]) + 0.9 * archive.duplicate_tol * np.array([1.0, 0, 0])
                archive.add_evaluated(space.denormalize(u)[None], [float(rng.normal())])
        elif action == 4 and len(pending) >= 2:  # a batch that fails half way: rolled back
            try:
                with archive.transaction():
                    archive.set_value(pending[0], 1.0)
                    raise RuntimeError
            except RuntimeError:
                pass
        merged = archive.cleaned()
        X, y = archive.evaluated_arrays()
        full = merge_duplicates(space.normalize(X), y, archive.duplicate_tol)
        np.testing.assert_array_equal(merged.groups, full.groups)
        np.testing.assert_array_equal(merged.counts, full.counts)
        np.testing.assert_allclose(merged.y, full.y, rtol=0, atol=1e-12)
        np.testing.assert_allclose(merged.spread, full.spread, rtol=0, atol=1e-12)
        np.testing.assert_allclose(space.normalize(merged.X), full.X, rtol=0, atol=1e-12)
        assert (archive.repeats(X) if len(X) else np.zeros(0, bool)).all()  # every evaluated row is known


@pytest.mark.parametrize("value", [10**400, np.timedelta64(3), np.datetime64("2020-01-01"), "1.5", b"2", -(10**400)])
def test_values_that_are_not_finite_numbers_are_refused_and_change_nothing(value):
    a = Archive()
    (rid,) = a.add_candidates([[0.1, 0.2]], 0)
    with pytest.raises(ValueError, match="value must be a finite number"):
        a.set_value(rid, value)
    assert a.record(rid).status == "pending" and a.n_evaluated == 0
    with pytest.raises(ValueError, match="values must be"):
        a.add_evaluated([[0.1, 0.3]], [value])
    assert len(a) == 1


def test_add_records_checks_ids_and_fields():
    from tao_opt.archive import Record

    a = Archive()
    a.add_records([Record(id=0, x=[0.1], generation=-1, status="evaluated", value=1.0, source="csv")])
    with pytest.raises(ValueError, match="expected id 1, got 5"):
        a.add_records([Record(id=5, x=[0.1], generation=-1, status="evaluated", value=1.0)])
    with pytest.raises(ValueError, match="record 1: a evaluated record with value None"):
        a.add_records([Record(id=1, x=[0.2], generation=-1, status="evaluated")])
    with pytest.raises(ValueError, match="record 1: x has shape"):
        a.add_records([Record(id=1, x=[0.2, 0.3], generation=-1, status="pending")])
    assert len(a) == 1


def test_a_point_near_a_member_of_a_group_joins_it_when_the_cleaning_is_kept_incrementally():
    """Rows A and B 0.9 tolerances apart are one group (mean between them); C lies 0.95 tolerances beyond B,
    1.4 from the mean. merge_duplicates links C to B, so the incremental cleaning must too: a resumed run
    (cleaning everything from the file) would otherwise see other groups than the run that wrote it."""
    space = SearchSpace.from_bounds([(0.0, 1.0)])
    archive = Archive(space=space)
    tol = archive.duplicate_tol
    archive.add_evaluated([[0.5], [0.5 + 0.9 * tol]], [1.0, 2.0])
    assert archive.cleaned().counts.tolist() == [2]
    assert archive.repeats([[0.5 + 1.85 * tol]]).tolist() == [True]  # the GA would not hand it out
    archive.add_evaluated([[0.5 + 1.85 * tol]], [3.0])
    assert archive.cleaned().counts.tolist() == [3]
    fresh = Archive(space=space)
    fresh.add_evaluated(archive.evaluated_arrays()[0], archive.evaluated_arrays()[1])
    assert fresh.cleaned().counts.tolist() == [3]
