"""Hostile input at the public boundary: what a fuzzing campaign of the public API found, each fixed.

Each test is one finding: a run that got stuck, a wrong input taken silently, or an internal
error (IndexError, AttributeError, a numpy or pathlib message) where the caller needs a clear
error naming the argument.
"""

import gc
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from tao_opt import TAOptimizer, analyze
from tao_opt.adapters.external import parse_float
from tao_opt.adapters.stoppers import TopologyStopper
from tao_opt.analysis import TooFewDistinctPoints
from tao_opt.archive import Archive
from tao_opt.archive.locking import WriterIdentity, WriterLock
from tao_opt.decisions import Advice, Recommendation, box_exit_distance, decide, local_spacing, recommend
from tao_opt.monitor import TopologyMonitor
from tao_opt.space import SearchSpace
from tao_opt.stages import GradientAscent, MultistartGradientAscent, RidgelineExtrapolation, make_stage


def bowl(x):
    x = np.asarray(x, dtype=float)
    return float(-((x - 0.4) ** 2).sum())


# ---------------------------------------------------------------- a run of repeated points goes on


def test_many_repeats_of_a_few_points_give_a_too_sparse_row_not_an_error_in_tell(tmp_path):
    """15 prior rows at one point + 2 new points: 17 rows, 3 distinct (< N + 2 = 4). The analysis
    cannot run; the generation completes with a ``too-sparse`` row, the run asks again, and the
    SQLite file resumes (before: a ValueError inside tell(), then ask() = [] and stop() falsy forever)."""
    path = tmp_path / "run.sqlite"
    opt = TAOptimizer([(0, 1), (0, 1)], seed=1, population_size=2, max_evaluations=100, archive=path)
    opt.tell_prior(np.tile([0.5, 0.5], (15, 1)), np.linspace(0, 1, 15))
    first = opt.ask()
    opt.tell(first, [0.1, 0.2])
    assert opt.generation == 1
    row = opt.history[-1]
    assert row["verdict"] == "too-sparse"
    assert row["n_points"] == 3  # distinct points, not the 17 rows: the stop rules' count gate stays shut
    live = opt.recommendation
    assert "holds 3 cleaned points, fewer than the 15" in live.text
    assert not opt.stop()
    asked = opt.ask()
    assert len(asked) == 2
    opt.archive.close()
    again = TAOptimizer([(0, 1), (0, 1)], seed=1, population_size=2, max_evaluations=100, archive=path)
    assert [c.x.tolist() for c in again.pending] == [c.x.tolist() for c in asked]
    assert again.history == opt.history
    assert again.recommendation == live  # the same advice text after the resume
    assert not again.stop()


def test_the_analysis_says_which_error_is_too_few_distinct_points():
    X = np.tile([0.5, 0.5], (20, 1))  # 20 rows (>= min_points 15), 3 distinct points (< N + 2 = 4)
    X[:2] = [[0.1, 0.1], [0.9, 0.2]]
    with pytest.raises(TooFewDistinctPoints, match="N \\+ 2 = 4 distinct points") as caught:
        analyze(X, np.arange(20.0))
    assert caught.value.n_distinct == 3
    assert issubclass(TooFewDistinctPoints, ValueError)  # callers catching ValueError still do
    row = TopologyMonitor().diagnose(X, np.arange(20.0), maximize=True, generation=0, space=None)
    assert row["verdict"] == "too-sparse" and row["n_points"] == 3


def test_a_stopper_fed_copies_of_one_point_waits_instead_of_raising():
    """The Optuna case: an integer parameter with two values; 15 copies reached the analysis and raised."""
    stopper = TopologyStopper(bounds=[(0, 1)], maximize=False)
    stopper.observe_batch(np.array([[0.0]] * 8 + [[1.0]] * 8), list(np.linspace(0, 1, 16)))
    row = stopper.end_generation()
    assert row["verdict"] == "too-sparse"
    assert not stopper.stop()


# ---------------------------------------------------------------- wrong input taken silently


@pytest.mark.parametrize(
    "build",
    [
        lambda space, archive: TopologyStopper(maximize="no"),
        lambda space, archive: GradientAscent([0.5, 0.5], archive=archive, space=space, maximize="no"),
        lambda space, archive: MultistartGradientAscent([[0.5, 0.5]], archive=archive, space=space, maximize=0),
        lambda space, archive: TAOptimizer(space, maximize="yes"),
    ],
)
def test_maximize_must_be_a_bool_everywhere(build):
    space = SearchSpace.from_bounds([(0, 1), (0, 1)])
    with pytest.raises(ValueError, match="maximize must be True or False"):
        build(space, Archive())


def test_a_csv_round_trip_keeps_parameter_names_with_outer_spaces(tmp_path):
    space = SearchSpace.from_bounds([(0, 1), (0, 2)], names=[" chord", "twist "])
    archive = Archive(space=space)
    archive.add_evaluated(np.array([[0.1, 0.2], [0.3, 0.4]]), [1.0, 2.0])
    archive.to_csv(tmp_path / "a.csv")
    back = Archive.from_csv(tmp_path / "a.csv", space=space)
    assert [r.x.tolist() for r in back.records()] == [[0.1, 0.2], [0.3, 0.4]]
    assert [r.value for r in back.records()] == [1.0, 2.0]


def test_a_wide_csv_reads_and_a_repeated_name_among_many_is_named(tmp_path):
    n = 3000
    path = tmp_path / "wide.csv"
    path.write_text(",".join([f"p{i}" for i in range(n)] + ["value"]) + "\n" + ",".join(["0.5"] * n + ["1"]) + "\n")
    archive = Archive.from_csv(path, objective="value")
    assert archive.dim == n and len(archive) == 1
    names = [f"p{i}" for i in range(n)]
    names[2500] = "p7"
    path.write_text(",".join(names + ["value"]) + "\n" + ",".join(["0.5"] * n + ["1"]) + "\n")
    with pytest.raises(ValueError, match=r"repeated column names \['p7'\]"):
        Archive.from_csv(path, objective="value")


@pytest.mark.parametrize("bounds", [[("0", "1")], [(False, True)], [(0, b"1")]])
def test_bounds_must_be_numbers_not_strings_or_bools(bounds):
    with pytest.raises(ValueError, match="must be a pair of numbers"):
        SearchSpace.from_bounds(bounds)


@pytest.mark.parametrize("text", ["1_000", "\u0661\u0662\u0663", "0.5 0.6", "abc"])
def test_parse_float_takes_plain_numbers_only(text):
    with pytest.raises(ValueError, match="not a single number"):
        parse_float(f"solver log\n{text}\n")
    with pytest.raises(TypeError, match="text must be a string"):
        parse_float(None)


@pytest.mark.parametrize(
    "text, value", [(" -1.5e-3 ", -1.5e-3), ("1.0e+03", 1000.0), ("+.5", 0.5), ("1.", 1.0), ("-inf", -np.inf)]
)
def test_parse_float_still_takes_every_plain_form(text, value):
    assert parse_float(f"log\n{text}\n") == value


# ---------------------------------------------------------------- paths


def test_archive_paths_that_name_no_file_are_refused_without_a_stray_lock(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    for path in (".", "", tmp_path):
        with pytest.raises(ValueError, match="path must name a file"):
            Archive(path)
    with pytest.raises(ValueError, match="':memory:' would be SQLite's in-memory database"):
        Archive(":memory:")
    assert list(tmp_path.iterdir()) == []
    with pytest.raises(ValueError, match="path must name a file"):
        TAOptimizer([(0, 1)], archive=".")
    with pytest.raises(ValueError, match="path must name a file"):
        Archive().to_csv(tmp_path)


def test_a_failed_lock_leaves_no_error_at_garbage_collection():
    """A WriterLock whose path has no name fails in __init__; its __del__ must not fail again."""
    seen = []
    old, sys.unraisablehook = sys.unraisablehook, seen.append
    try:
        with pytest.raises(ValueError):
            WriterLock(Path("."), WriterIdentity())
        gc.collect()
    finally:
        sys.unraisablehook = old
    assert seen == []


def test_memory_paths_in_any_spelling_are_refused(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)

    class Spelled:
        def __fspath__(self):
            return ":memory:"

    for path in (":memory:", "./:memory:", Path(":memory:"), Spelled()):
        with pytest.raises(ValueError, match="in-memory database"):
            Archive(path)
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("args", [["analyze", "ok.csv", "--objective", "y", "--json", "."],
                                  ["analyze", "ok.csv", "--objective", "y", "--json", ""],
                                  ["export", "run.sqlite", "."]])  # fmt: skip
def test_cli_output_to_a_folder_is_a_one_line_error(tmp_path, args):
    rng = np.random.default_rng(0)
    X = rng.random((40, 2))
    rows = "".join(f"{a!r},{b!r},{-((a - 0.5) ** 2 + (b - 0.5) ** 2)!r}\n" for a, b in X.tolist())
    (tmp_path / "ok.csv").write_text("a,b,y\n" + rows)
    archive = Archive(tmp_path / "run.sqlite")
    archive.add_evaluated(X, [-((a - 0.5) ** 2) for a, _ in X])
    archive.close()
    proc = subprocess.run(
        [sys.executable, "-m", "tao_opt.cli", *args],
        capture_output=True, text=True, timeout=120, cwd=tmp_path,
    )  # fmt: skip
    assert proc.returncode != 0
    assert "Traceback" not in proc.stderr
    assert proc.stderr.strip().startswith("tao-opt: error:") and len(proc.stderr.strip().splitlines()) == 1


# ---------------------------------------------------------------- clear errors, not internal ones


@pytest.fixture(scope="module")
def report():
    rng = np.random.default_rng(3)
    X = rng.random((40, 2))
    return analyze(X, [bowl(x) for x in X], noise_level=0.01)


@pytest.mark.parametrize("starts", [[1.5], ["a"], [True], [99]])
def test_make_stage_refuses_starts_that_are_not_rows(report, starts):
    space = SearchSpace.from_bounds([(0, 1), (0, 1)])
    advice = Advice(Recommendation.GRADIENT_ASCENT, "test", {}, starts)
    with pytest.raises(ValueError, match=r"advice.starts .* are not rows of the report's data \(integers 0 to 39\)"):
        make_stage(advice, archive=Archive(), space=space, maximize=True, report=report)


def test_make_stage_refuses_a_report_that_is_not_one(report):
    space = SearchSpace.from_bounds([(0, 1), (0, 1)])
    with pytest.raises(TypeError, match="report must be the TopologyReport"):
        make_stage(Advice(Recommendation.GRADIENT_ASCENT, "t", {}, [0]), archive=Archive(), space=space,
                   maximize=True, report=5)  # fmt: skip


def test_advice_takes_the_recommendation_by_its_value_and_refuses_others(report):
    advice = Advice("gradient-ascent", "t", {}, [0])
    assert advice.recommendation is Recommendation.GRADIENT_ASCENT
    space = SearchSpace.from_bounds([(0, 1), (0, 1)])
    stage = make_stage(advice, archive=Archive(), space=space, maximize=True, report=report)
    assert isinstance(stage, GradientAscent)
    with pytest.raises(ValueError, match="recommendation must be one of"):
        Advice("climb", "t")


def test_decisions_functions_name_their_bad_arguments(report):
    with pytest.raises(TypeError, match="facts must be a LandscapeFacts"):
        decide(None)
    with pytest.raises(ValueError, match="u and direction must be"):
        box_exit_distance(np.zeros(1), np.ones(2))
    with pytest.raises(ValueError, match="must be finite"):
        box_exit_distance(np.array([np.nan, 0.5]), np.ones(2))
    U = np.random.default_rng(0).random((40, 2))
    with pytest.raises(ValueError, match=r"index must be a row of U \(0 to 39\), got 100"):
        local_spacing(U, 100)
    text = recommend(report, min_points=10**6).text
    assert "fewer than the 1000000 needed" in text and "(N + 1)" not in text


def test_analyze_refuses_ragged_data_and_an_unbounded_iteration_cap():
    with pytest.raises(ValueError, match="X must be a rectangular array"):
        analyze([[0, 1], [0]], [1, 2])
    X = np.random.default_rng(0).random((20, 2))
    with pytest.raises(ValueError, match=r"erm_max_iter must be an integer in \[1, 1000000\]"):
        analyze(X, X.sum(axis=1), erm_max_iter=2**70)


def test_optimizer_and_stopper_name_their_bad_arguments(tmp_path):
    with pytest.raises(TypeError, match="monitor must be a TopologyMonitor"):
        TAOptimizer([(0, 1)], monitor=5)
    opt = TAOptimizer([(0, 1)], seed=0)
    with pytest.raises(TypeError, match="values must be a sequence of numbers"):
        opt.tell_prior([[0.5]], 3.0)
    with pytest.raises(ValueError, match="x must be one point of numbers"):
        TopologyStopper().observe(["a"], 1.0)
    for archive in (Archive(), Archive(tmp_path / "a.sqlite")):
        for generation in (2**63, -(2**63) - 1, 2**70):
            with pytest.raises(ValueError, match="generation must fit a 64-bit integer"):
                archive.add_candidates([[0.5]], generation=generation)
        assert len(archive) == 0
        archive.add_candidates([[0.5], [0.6]], generation=2**63 - 1)
        archive.add_candidates([[0.7]], generation=-(2**63))
        assert [r.generation for r in archive.records()] == [2**63 - 1, 2**63 - 1, -(2**63)]


def test_a_ridgeline_direction_of_tiny_or_huge_magnitude_is_a_direction():
    space = SearchSpace.from_bounds([(0, 1), (0, 1)])
    archive = Archive(space=space)
    X = np.random.default_rng(0).random((30, 2))
    archive.add_evaluated(X, [bowl(x) for x in X])
    for scale in (1e-200, 1e200):
        stage = RidgelineExtrapolation([0.5, 0.5], [scale, 0.0], archive=archive, space=space)
        assert np.allclose(stage.direction, [1.0, 0.0])


# ---------------------------------------------------------------- a second campaign: adapters, CLI, GA operators


def _small_archive(path):
    archive = Archive(path)
    X = np.random.default_rng(0).random((40, 2))
    archive.add_evaluated(X, [bowl(x) for x in X])
    archive.close()


def test_report_json_onto_the_archive_itself_is_refused_and_the_archive_stays(tmp_path):
    path = tmp_path / "run.sqlite"
    _small_archive(path)
    before = path.read_bytes()
    proc = subprocess.run([sys.executable, "-m", "tao_opt.cli", "report", str(path), "--json", str(path)],
                          capture_output=True, text=True, timeout=120)  # fmt: skip
    assert proc.returncode == 2 and "is the file being read" in proc.stderr
    assert path.read_bytes() == before


def test_an_export_through_a_symbolic_link_writes_its_target_and_keeps_the_link(tmp_path):
    path = tmp_path / "run.sqlite"
    _small_archive(path)
    target = tmp_path / "real.csv"
    target.write_text("old\n")
    link = tmp_path / "link.csv"
    link.symlink_to(target)
    Archive(path, read_only=True).to_csv(link)
    assert link.is_symlink() and target.read_text().startswith("id,generation")


def test_an_empty_file_is_not_an_archive_for_the_cli(tmp_path):
    (tmp_path / "empty.sqlite").write_bytes(b"")
    for args in (["report", "empty.sqlite"], ["export", "empty.sqlite", "out.csv"]):
        proc = subprocess.run([sys.executable, "-m", "tao_opt.cli", *args], capture_output=True, text=True,
                              timeout=120, cwd=tmp_path)  # fmt: skip
        assert proc.returncode != 0 and "an empty file, not a tao-opt archive" in proc.stderr
    assert not (tmp_path / "out.csv").exists()


def test_a_solver_that_makes_its_output_a_folder_fails_its_own_candidate(tmp_path):
    from tao_opt.adapters import SubprocessEvaluator

    ev = SubprocessEvaluator([sys.executable, "-c", "import os; os.mkdir('output.txt')"], workdir_root=tmp_path)
    result = ev.evaluate(np.array([0.5]), candidate_id=1)
    assert not result.ok and "cannot read the output file 'output.txt'" in result.failure


def test_subprocess_evaluator_settings_are_checked_when_it_is_built(tmp_path):
    from tao_opt.adapters import SubprocessEvaluator

    cmd = [sys.executable, "-c", "print(1.5)"]
    for kwargs, error, text in [
        ({"input_file": "."}, ValueError, "input_file must be a file name"),
        ({"output_file": 5}, TypeError, "output_file must be a file name"),
        ({"env": {"A=B": "3"}}, ValueError, "not a valid environment variable"),
        ({"names": ["a{", "b"]}, ValueError, "without braces"),
        ({"names": ["a", "a"]}, ValueError, "must be distinct"),
    ]:
        with pytest.raises(error, match=text):
            SubprocessEvaluator(cmd, workdir_root=tmp_path, **{"output_file": None, **kwargs})
    with pytest.raises(TypeError, match="workdir_root must be a folder path"):
        SubprocessEvaluator(cmd, workdir_root=None)
    ev = SubprocessEvaluator(cmd, workdir_root=tmp_path, output_file=None, input_file="case/params.json")
    result = ev.evaluate(np.array([0.5]), candidate_id=3)
    assert result.ok and result.value == 1.5
    assert (tmp_path / "eval-000003" / "case" / "params.json").is_file()
    with pytest.raises(ValueError, match="candidate_id must be an integer or None"):
        ev.evaluate(np.array([0.5]), candidate_id="a")


def test_a_value_too_large_for_a_float_fails_its_own_row_only():
    from tao_opt.adapters import VectorizedEvaluator

    results = VectorizedEvaluator(lambda X: [10**400] + [0.0] * (len(X) - 1)).evaluate_batch(np.zeros((3, 2)))
    assert [r.ok for r in results] == [False, True, True]


def test_sys_exit_in_the_objective_is_a_failed_candidate_and_a_parallel_run_ends():
    from concurrent.futures import ThreadPoolExecutor

    from tao_opt.adapters import run
    from tao_opt.evaluation import evaluate_safely

    assert "SystemExit: 3" in evaluate_safely(lambda x: sys.exit(3), np.zeros(1)).failure
    opt = TAOptimizer([(0, 1)], seed=0, max_evaluations=30, population_size=10)
    with ThreadPoolExecutor(2) as pool:
        run(opt, lambda x: sys.exit(3), executor=pool)
    assert opt.archive.n_failed == opt.archive.n_evaluated + opt.archive.n_failed > 0
    assert opt.stop()


def test_a_user_mutation_that_leaves_the_box_is_clipped_before_it_is_mutated_again():
    from deap import base, tools

    from tao_opt.adapters import toolbox_operators

    toolbox = base.Toolbox()
    toolbox.register("mutate", tools.mutGaussian, mu=0.0, sigma=10.0, indpb=1.0)
    opt = TAOptimizer([(0, 1), (0, 1)], seed=1, max_evaluations=120, population_size=10,
                      **toolbox_operators(toolbox, mate=None, select=None))  # fmt: skip
    while not opt.stop():
        for c in opt.ask():
            assert np.all((c.x >= 0) & (c.x <= 1))
            opt.tell(c, bowl(c.x))
    assert opt.stop() and opt.archive.n_evaluated >= 20  # ended by its rules, not by an error


def test_a_user_selection_that_returns_nothing_is_named():
    opt = TAOptimizer([(0, 1), (0, 1)], seed=1, max_evaluations=60, population_size=10,
                      select=lambda individuals, k: None)  # fmt: skip
    with pytest.raises(ValueError, match="the select operator must return individuals of the pool"):
        while not opt.stop():
            for c in opt.ask():
                opt.tell(c, bowl(c.x))


def test_the_pymoo_hook_takes_an_algorithm_that_evaluates_one_individual_at_a_time():
    pytest.importorskip("pymoo")
    from pymoo.algorithms.soo.nonconvex.nelder import NelderMead
    from pymoo.core.problem import Problem
    from pymoo.optimize import minimize as pymoo_minimize

    from tao_opt.adapters.stoppers import PymooTermination

    class Bowl(Problem):
        def __init__(self):
            super().__init__(n_var=2, n_obj=1, xl=0.0, xu=1.0)

        def _evaluate(self, X, out, *args, **kwargs):
            out["F"] = ((X - 0.3) ** 2).sum(axis=1)

    from pymoo.core.termination import TerminateIfAny
    from pymoo.termination import get_termination

    term = PymooTermination()  # every evaluation is fed: a budget ends the run on this noise-free bowl
    res = pymoo_minimize(Bowl(), NelderMead(), TerminateIfAny(term, get_termination("n_eval", 300)), seed=1)
    assert term.stopper.n_evaluations == res.algorithm.evaluator.n_eval


def test_cli_bounds_take_negative_numbers_in_scientific_notation(tmp_path):
    """argparse reads "-1e-3" as an option; the command line reads it as the number it is."""
    from tao_opt.cli import main

    X = np.random.default_rng(0).uniform(-1e-3, 1, (40, 2))
    rows = "".join(f"{a!r},{b!r},{bowl([a, b])!r}\n" for a, b in X.tolist())
    (tmp_path / "d.csv").write_text("a,b,y\n" + rows)
    out = tmp_path / "r.json"
    args = ["analyze", str(tmp_path / "d.csv"), "--objective", "y", "--bounds", "-1e-3", "1",
            "--bounds", "-1E-3", "1.0e0", "--json", str(out)]  # fmt: skip
    assert main(args) == 0
    import json

    bounds = json.loads(out.read_text())["source"]["bounds"]
    assert bounds["lower"] == [-1e-3, -1e-3] and bounds["upper"] == [1.0, 1.0]


def test_masked_values_of_a_vectorised_objective_fail_their_rows():
    from tao_opt.adapters import VectorizedEvaluator

    ev = VectorizedEvaluator(lambda X: np.ma.array([1.0, 2.0, 3.0], mask=[False, True, False]))
    assert [r.ok for r in ev.evaluate_batch(np.zeros((3, 1)))] == [True, False, True]


# ---------------------------------------------------------------- a third campaign: the pipeline on odd landscapes


def test_a_stage_that_stops_on_the_box_uses_the_expansion_left():
    """An unbounded linear objective with expand_bounds=True: the ridgeline ended at the bounds after the
    first expansion and the run reported success with 778 of 1,000 evaluations unused (fun -1.08, the
    box allowing -2). The stage's ending at the box now widens it again and the GA goes on."""
    import tao_opt

    r = tao_opt.minimize(lambda x: float(np.sum(x)), [(0.0, 1.0)] * 5, max_evaluations=1000, seed=0,
                         expand_bounds=True, progress=False)  # fmt: skip
    rules = [s.rule for s in r.stop_reasons]
    expansions = [i for i, s in enumerate(r.stop_reasons) if s.rule == "expand-bounds" and "expansion" in s.figures]
    assert len(expansions) == 2  # both expansions used
    assert "at-bounds" in rules and rules.index("at-bounds") < expansions[-1]
    # the widest box's corner: -0.5 - 0.5 + 0 - 1 - 1 (since 0041 the test for one basin reaches it and the
    # expand-bounds advice ends the run there; before, the GA spent the budget and ended above -2.5)
    assert r.nfev <= 1000 and r.fun == pytest.approx(-3.0, abs=1e-9)


def test_the_final_answer_is_the_evaluated_point_itself():
    """The mean of 3 equal floats can differ from them by an ulp: result.x was 1 ulp from the point
    evaluated, so f(result.x) differed from result.fun on a deterministic objective."""
    import tao_opt

    lo, hi = np.array([-5e-7, -5e5]), np.array([5e-7, 5e5])

    def f(x):
        return float(np.sum(((np.asarray(x) - lo) / (hi - lo) - 0.3) ** 2))

    r = tao_opt.minimize(f, list(zip(lo, hi)), max_evaluations=300, seed=0, progress=False)
    X, y = r.optimizer.archive.evaluated_arrays()
    assert any(np.array_equal(row, r.x) for row in X)
    assert f(r.x) == r.fun


def test_a_released_final_reserve_never_leaves_stop_false_with_nothing_to_ask():
    """A small budget whose GA share ends, releases the final reserve and then ends the run: stop() must say so
    in the same call (a stale "go on" made minimize's loop raise with nothing to ask, found by fuzzing)."""
    from tao_opt import minimize

    def f(x):
        return float((4 * np.asarray(x)[0] - 3) ** 2)

    result = minimize(f, [(0.0, 1.0)], max_evaluations=44, seed=1, population_size=10)
    assert abs(result.x[0] - 0.75) < 0.05 and result.nfev <= 44

    opt = TAOptimizer([(0.0, 1.0)], max_evaluations=44, seed=1, population_size=10, maximize=False)
    for _ in range(100):
        if opt.stop():
            break
        candidates = opt.ask()
        assert candidates, f"stop() was false but ask() gave nothing (phase {opt.phase}, {opt.n_evaluations} told)"
        for c in candidates:
            opt.tell(c, f(c.x))
    assert opt.stop() and opt.n_evaluations <= 44


def test_pending_lists_a_confirmations_candidates_asked_before_a_resume(tmp_path):
    """``pending`` holds every phase's waiting candidates after a resume, a confirmation's too (found by review)."""

    def noisy(x, i):
        return float(np.sum((np.asarray(x) - 0.3) ** 2) + 0.02 * (((i * 2654435761) % 1000) / 1000 - 0.5))

    path = tmp_path / "run.sqlite"
    kw = dict(max_evaluations=200, seed=1, population_size=20, maximize=False, archive=path)
    opt = TAOptimizer([(0, 1), (0, 1)], **kw)
    for _ in range(400):
        assert not opt.stop(), "the run ended before its confirmation"
        if opt.phase.value == "confirm":
            break
        for c in opt.ask():
            opt.tell(c, noisy(c.x, c.id))
    asked = [c.id for c in opt.ask()]
    assert asked
    opt.archive.close()
    del opt
    opt = TAOptimizer([(0, 1), (0, 1)], **kw)
    assert sorted(c.id for c in opt.pending) == sorted(asked)
    for i in asked:
        opt.tell(i, noisy(opt.archive.record(i).x, i))
    assert opt.pending == []


def test_a_monitor_of_the_users_without_last_advice_runs_to_its_end():
    """A duck-typed monitor (``diagnose`` only) raised AttributeError when a rule ended the GA phase (found by
    review)."""
    from tao_opt.stopping import MaxGenerations

    class Plain:
        def diagnose(self, X, y, *, space=None, maximize=False, generation=0):
            return {}

    opt = TAOptimizer([(0, 1)] * 2, population_size=8, seed=1, monitor=Plain(), stop_rules=[MaxGenerations(3)],
                      max_evaluations=200)
    for _ in range(50):
        if opt.stop():
            break
        for c in opt.ask():
            opt.tell(c, float(np.sum(c.x**2)))
    assert [r.rule for r in opt.stop().reasons] == ["max-generations", "final-answer"]


def test_ints_beyond_float64_are_value_errors_naming_the_archive_and_solver_arguments(tmp_path):
    """``10**400`` raised a bare OverflowError from ``Archive(duplicate_tol=)`` and the solver wrapper's times
    (found by fuzzing)."""
    from tao_opt.adapters.external import SubprocessEvaluator

    with pytest.raises(ValueError, match="duplicate_tol must be a finite number"):
        Archive(duplicate_tol=10**400)
    for argument in ("timeout", "kill_grace"):
        with pytest.raises(ValueError, match=f"{argument} must be a"):
            SubprocessEvaluator([sys.executable, "-c", "print(1)"], workdir_root=tmp_path, **{argument: 10**400})
