"""Property-based fuzzing of the public boundary: analyze, ask/tell sequences, whole runs through ask/tell
(GA, stage, confirmation, final answer; killed and resumed on SQLite), CSV import.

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


# --------------------------------------------------------------------------- the whole run through ask/tell

#: Objective families, written in the unit box of the bounds the run starts with (u = (x - lo) / (hi - lo)) as a
#: "goodness" to maximise; a minimising run is told its negative, so the optimum lies at the same point.
FAMILIES = ("bowl", "cone", "plateau", "ridge", "peaks", "corner")
NOISES = ("none", "additive", "multiplicative")
#: How the driver hands out and tells: whole batches told in order / in one batch tell / shuffled; partial asks
#: (ask(n)) told in full; steady-state (tell some of what is out, in any order, ask more before the rest).
PATTERNS = ("full", "batch", "shuffled", "partial", "steady")
#: What a failed evaluation is told as: tell(c, x) with x one of None, NaN, +-inf, beyond 1e150; tell_failure.
FAILURE_KINDS = (None, math.nan, math.inf, -math.inf, 1e200, "tell_failure")
#: Told before the real result, at random: each must be refused (type and message naming the candidate).
HOSTILE_VALUES = ("1.0", True, 10**400, [1.0, 2.0], np.array([1.0, 2.0]), 1 + 1j)


@st.composite
def boxes(draw):
    """1 to 4 parameters, each the unit box, an offset one, a narrow one (1e-6, 1e-9 relative), one a few ulps wide,
    a huge one (up to +-6e307, or [0, 1.7e308]); all alike or mixed."""
    kind = draw(st.sampled_from(["unit", "offset", "narrow", "ulps", "huge", "mixed"]))
    pairs = []
    for _ in range(draw(st.integers(1, 4))):
        k = draw(st.sampled_from(["unit", "offset", "narrow", "ulps", "huge"])) if kind == "mixed" else kind
        if k == "unit":
            pairs.append((-1.0, 1.0))
        elif k == "offset":
            lo = draw(st.sampled_from([-1e6, -3.5, 0.0, 2.0, 1e9]))
            pairs.append((lo, lo + draw(st.sampled_from([1e-3, 0.5, 10.0, 1e4]))))
        elif k == "narrow":
            c = draw(st.sampled_from([0.0, 1.0, -7.25, 1e6]))
            pairs.append((c, c + draw(st.sampled_from([1e-6, 1e-9])) * max(1.0, abs(c))))
        elif k == "ulps":
            c = draw(st.sampled_from([1.0, -3.0, 1e6]))
            pairs.append((c, c + draw(st.sampled_from([2, 16, 1000])) * float(np.spacing(c))))
        else:
            pairs.append(draw(st.sampled_from([(-1e12, 1e12), (-1e100, 1e100), (-1e300, 1e300), (-6e307, 6e307),
                                               (0.0, 1.7e308)])))
    return pairs


#: Largest drawn budget and generation limit: the product's range in the large profile; smaller in the default one,
#: which stays cheap (a run costs one analysis per generation, about 0.1-0.2 s).
MAX_BUDGET = 600 if PROFILE == "large" else 120
MAX_GENERATIONS = 12 if PROFILE == "large" else 6

@st.composite
def pipeline_runs(draw, kills: bool = False):
    """One whole run: box, sense, budget (30-600, or None with a generation or evaluation limit rule), GA settings,
    an objective of a family with its noise, scale and failures, a driving pattern and, with ``kills``, the tell
    counts at which the process is "killed" (everything not told is lost) and a new optimizer resumes the file."""
    bounds = draw(boxes())
    budget = None if draw(st.integers(0, 4)) == 0 else draw(st.integers(30, MAX_BUDGET))
    limit = None
    if budget is None:
        limit = draw(st.one_of(st.tuples(st.just("generations"), st.integers(2, MAX_GENERATIONS)),
                               st.tuples(st.just("evaluations"), st.integers(30, 2 * MAX_BUDGET // 3))))
    run = dict(
        bounds=bounds, budget=budget, limit=limit, maximize=draw(st.booleans()),
        seed=draw(st.integers(0, 2**31 - 1)), population_size=draw(st.sampled_from([4, 6, 10, 20, 50])),
        mode=draw(st.sampled_from(["generational", "steady-state"])), expand_bounds=draw(st.integers(0, 5)) == 0,
        family=draw(st.sampled_from(FAMILIES)), noise=draw(st.sampled_from(NOISES)),
        sd=draw(st.sampled_from([1e-3, 0.05, 0.5])), scale=draw(st.sampled_from([1.0, 1e-9, 1e8, 1e140])),
        offset=draw(st.sampled_from([0.0, 1.0, -1e6])), p_fail=draw(st.sampled_from([0.0, 0.0, 0.05, 0.3, 1.0])),
        fail_region=draw(st.booleans()), p_hostile=draw(st.sampled_from([0.0, 0.05])),
        pattern=draw(st.sampled_from(PATTERNS)), driver=draw(st.integers(0, 2**32 - 1)),
    )
    if kills:  # fractions of the run's tells (the budget, or a nominal 200)
        at = draw(st.lists(st.floats(0.0, 1.0), min_size=1, max_size=2))
        run["kills"] = sorted({1 + int(f * ((budget or 200) - 1)) for f in at})
    return run


def pipeline_objective(run):
    """``value(id, x) -> ("tell", v) | ("failure", reason)``: the run's objective, keyed on the record (a repeat
    of a point gets fresh noise; a candidate asked again after a resume gets what it would have got)."""
    bounds = np.array(run["bounds"], dtype=float)
    lo, width = bounds[:, 0], bounds[:, 1] - bounds[:, 0]
    dim = len(lo)
    start = np.random.default_rng([run["seed"], 99])
    centre, weights = start.uniform(0.15, 0.85, dim), start.uniform(1.0, 10.0, dim)
    family, sign = run["family"], 1.0 if run["maximize"] else -1.0

    def goodness(u):
        d2 = float(np.sum(weights * (u - centre) ** 2))
        if family == "bowl":
            return -d2
        if family == "cone":
            return -math.sqrt(d2)
        if family == "plateau":
            return 0.0
        if family == "ridge":  # a curved, ill-conditioned valley along u1 = u0 ** 2 (a bowl in one dimension)
            return -((u[0] - centre[0]) ** 2) - 1e3 * float(np.sum((u[1:] - u[0] ** 2) ** 2))
        if family == "peaks":
            return float(np.sum(np.cos(6 * np.pi * (u - centre)))) - d2
        return float(np.sum(u - 0.2 * u**2))  # "corner": rises toward the upper corner of the box

    def value(record_id, x):
        u = (np.asarray(x, dtype=float) - lo) / width
        draws = np.random.default_rng([run["seed"], record_id])
        z, fail, kind = draws.standard_normal(), draws.random(), int(draws.integers(len(FAILURE_KINDS)))
        if fail < run["p_fail"] or (run["fail_region"] and u[0] > 0.85):
            told = FAILURE_KINDS[kind]
            return ("failure", "the solver crashed") if told == "tell_failure" else ("tell", told)
        g = goodness(u)
        if run["noise"] == "additive":
            g += run["sd"] * z
        elif run["noise"] == "multiplicative":
            g = (g - 1.0) * (1.0 + run["sd"] * z)
        return "tell", sign * (run["offset"] + run["scale"] * g)

    return value


def pipeline_optimizer(run, path=None):
    from tao_opt.stopping import MaxEvaluations, MaxGenerations
    from tao_opt.stopping.defaults import default_stop_rules

    rules = None
    if run["limit"] is not None:
        kind, n = run["limit"]
        rules = (default_stop_rules()[:-1] + [MaxGenerations(n)] if kind == "generations"
                 else default_stop_rules() + [MaxEvaluations(n)])
    return TAOptimizer(run["bounds"], max_evaluations=run["budget"], maximize=run["maximize"], seed=run["seed"],
                       population_size=run["population_size"], mode=run["mode"], archive=path,
                       expand_bounds=run["expand_bounds"], stop_rules=rules)


def tell_cap(run) -> int:
    """The most results a run may be told: its budget; without one, what its limit rule lets the GA spend (with
    failures replaced and the monitor's replicates) and every stage's default budget with its confirmation."""
    from tao_opt.pipeline import MAX_STAGES, default_stage_budget

    if run["budget"] is not None:
        return run["budget"]
    dim, pop = len(run["bounds"]), run["population_size"]
    kind, n = run["limit"]
    ga = (n + 2) * (2 * pop + 20) if kind == "generations" else n + 2 * pop + 20
    stages = MAX_STAGES * (default_stage_budget("multistart-gradient-ascent", dim, 6) + 2 * pop + 40)
    return ga + stages


def told_records(archive: Archive) -> dict[int, tuple]:
    return {r.id: (r.status, r.value) for r in archive.records() if r.status != "pending"}


def check_hostile_tell(opt: TAOptimizer, c, told: dict, rng) -> None:
    """A value that is no real number, a second result for a told candidate, an unknown id: each is refused with
    an allowed exception whose message names the candidate, and the archive is unchanged."""
    before = snapshot(opt.archive)
    if told and rng.random() < 0.3:
        target, value = int(rng.choice(list(told))), 1.0
    elif rng.random() < 0.1:
        target, value = 10**9 + int(rng.integers(1000)), 1.0
    else:
        target, value = c, HOSTILE_VALUES[int(rng.integers(len(HOSTILE_VALUES)))]
    with pytest.raises(ALLOWED) as info:
        opt.tell(target, value)
    rid = target.id if isinstance(target, tao_opt.Candidate) else target
    assert f"candidate {rid}" in str(info.value), f"the refusal names no candidate: {info.value}"
    assert snapshot(opt.archive) == before, f"a refused tell of {value!r} changed the archive"


def drive_pipeline(prop: str, run, path=None) -> str:
    """Drive one whole run through ask/tell as ``run`` says and check it (:func:`run_and_check`); its outcome,
    counted, or "refused" (the optimizer refused the settings: counted by :func:`refused`)."""
    try:
        outcome = run_and_check(run, path)
    except Hang as hang:  # re-raised without the interrupted frames (pytest cannot format them)
        count(prop, "hang")
        raise AssertionError(f"{prop}: {hang}") from None
    except (AssertionError, pytest.fail.Exception):
        count(prop, "failed")
        raise
    except Exception as exc:  # any exception from a valid ask/tell is a failure; counted, then reported by pytest
        count(prop, f"error {type(exc).__name__}")
        raise
    if isinstance(outcome, Exception):
        refused(prop, outcome)
        return "refused"
    count(prop, outcome)
    return outcome


def run_and_check(run, path=None) -> str | Exception:
    """The README loop, driven as ``run`` says (pattern, failures, hostile tells, kills and resumes), then the
    checks: an end within a bounded number of asks, never more results than the budget, every told result kept
    as told (after each resume too, and none handed out again), and a final answer that is a point of the box
    evaluated with a finite value, or a reason why there is none. Returns the outcome, or the exception with
    which TAOptimizer refused the settings. The optimizer lives in this frame alone: a "kill" drops the only
    reference, and the dropped archive's lock goes when it is collected (as a killed process's goes)."""
    try:
        with guard():
            opt = pipeline_optimizer(run, path)
    except Hang:
        raise
    except Exception as exc:
        return exc
    value = pipeline_objective(run)
    rng = np.random.default_rng(run["driver"])
    cap, kills = tell_cap(run), list(run.get("kills", ()))
    told: dict[int, tuple] = {}  # what the driver told: id -> (status, value)
    finite: list[float] = []
    out: list = []  # handed out and not told yet
    steps, resumed = 0, 0
    max_steps = 4 * cap + 50 * (1 + len(kills))

    def tell_one(c):
        if run["p_hostile"] and rng.random() < run["p_hostile"]:
            check_hostile_tell(opt, c, told, rng)
        kind, v = value(c.id, c.x)
        target = c if rng.random() < 0.8 else int(c.id)
        if kind == "failure":
            opt.tell_failure(target, v)
            told[c.id] = ("failed", None)
            return
        opt.tell(target, wrap(v))
        record_told(c, v)

    def wrap(v):
        """A numpy scalar or a one-element array now and then, as an evaluator may return."""
        r = rng.random()
        return v if v is None or r < 0.7 else (np.float64(v) if r < 0.85 else np.array([v]))

    def record_told(c, v):
        ok = v is not None and abs(v) <= 1e150  # NaN fails the comparison
        told[c.id] = ("evaluated", float(v)) if ok else ("failed", None)
        if ok:
            finite.append(float(v))

    def kill_due() -> bool:
        return bool(kills) and len(told) >= kills[0]

    def step() -> bool:
        """One ask and the tells that follow it; True when the driver was "killed"."""
        nonlocal out
        pattern = run["pattern"]
        if pattern in ("partial", "steady"):
            fresh = opt.ask(int(rng.integers(1, 6))) if (pattern == "partial" or not out or rng.random() < 0.7) else []
        else:
            fresh = opt.ask()
        for c in fresh:
            assert c.id not in told, f"candidate {c.id} was handed out again after it was told (a re-evaluation)"
            assert all(c.id != o.id for o in out), f"candidate {c.id} was handed out twice"
            assert np.isfinite(c.x).all() and (c.x >= opt.space.lower).all() and (c.x <= opt.space.upper).all(), (
                f"candidate {c.id} at {c.x.tolist()} is outside the box")
        out += fresh
        assert len(told) + len(out) <= cap, f"{len(told)} told and {len(out)} out exceed the cap {cap}"
        if not out:
            assert opt.stop(), "ask() gave nothing, nothing is out, and stop() is falsy: the driver waits forever"
            return False
        if pattern == "steady":  # tell some (at least one when ask gave nothing), in any order; the rest stays out
            k = int(rng.integers(0 if fresh else 1, len(out) + 1))
            order = rng.permutation(len(out))
            now, out = [out[i] for i in order[:k]], [out[i] for i in order[k:]]
        else:
            now, out = (list(rng.permutation(out)) if pattern == "shuffled" else out), []
        if pattern == "batch":  # one tell for the batch: tell_failure takes one candidate, so a failure is None
            values = [v if kind == "tell" else None for kind, v in (value(c.id, c.x) for c in now)]
            opt.tell(now, [wrap(v) for v in values])
            for c, v in zip(now, values):
                record_told(c, v)
            return kill_due()
        for c in now:
            tell_one(c)
            if kill_due():
                return True
        return False

    while True:
        with guard():
            if opt.stop():
                break
            steps += 1
            assert steps <= max_steps, f"no end after {max_steps} asks ({len(told)} told)"
            killed = step()
        if killed:  # everything not told is lost; a new optimizer resumes the file
            kills.pop(0)
            opt, out = None, []  # a kill closes nothing: the dropped optimizer's lock goes with it
            with guard():
                opt = pipeline_optimizer(run, path)
            resumed += 1
            assert opt.n_evaluations == len(told), f"resumed with {opt.n_evaluations} of {len(told)} told"
            assert told_records(opt.archive) == told, "the resumed archive lost or changed told records"

    # the end: within the budget, every told result kept as told, a final answer that was evaluated
    decision = opt.stop()
    reasons = decision.reasons
    assert reasons, "stop() is truthy without a reason"
    assert opt.n_evaluations == len(told) <= cap, f"{opt.n_evaluations} evaluations, {len(told)} told, cap {cap}"
    assert told_records(opt.archive) == told, "the archive's told records differ from what was told"
    assert opt.ask() == [] and opt.ask(3) == [] and opt.stop().rules == decision.rules, "a done run went on"
    if opt.archive.n_evaluated == 0:
        assert opt.best is None and reasons[-1].rule != "final-answer", "a final answer without an evaluation"
        assert reasons[-1].message.strip(), f"the run ends with no answer and no word why: {decision.rules}"
        outcome = f"ok no answer ({reasons[-1].rule})"
    else:
        assert reasons[-1].rule == "final-answer", f"the reasons end with {reasons[-1].rule!r}: {decision.rules}"
        fig = reasons[-1].figures
        x, v = np.asarray(fig["x"], dtype=float), fig["value"]
        assert math.isfinite(v) and np.isfinite(x).all(), f"final answer {x.tolist()} {v!r} is not finite"
        assert (x >= opt.space.lower).all() and (x <= opt.space.upper).all(), f"final answer {x.tolist()} off the box"
        record = opt.archive.record(fig["id"])
        assert record.status == "evaluated" and told.get(record.id, (None,))[0] == "evaluated", (
            f"the final answer's record {record.id} was not evaluated")
        space = opt.archive.space
        gap = float(np.linalg.norm(space.normalize(record.x) - space.normalize(x)))
        assert gap <= 2 * opt.archive.duplicate_tol + 1e-12, f"final x {x.tolist()} is {gap:g} from record {record.id}"
        assert min(finite) <= v <= max(finite), f"final value {v!r} outside the told values"
        best = opt.best
        assert best is not None and best.value == v and np.array_equal(best.x, x) and best.id == record.id
        outcome = "ok with stage" if "stage" in {r.figures.get("phase") for r in reasons} else "ok ga only"
    if "kills" in run and not outcome.startswith("ok no answer"):
        outcome = f"ok resumed {resumed}x" if resumed else "ok ended before the kill"
    if path is not None:  # the file says the same, and a finished run reopened spends nothing
        mine = snapshot(opt.archive)
        opt.archive.close()
        with Archive(path, read_only=True) as again:
            assert snapshot(again) == mine, "the file differs from the archive in memory"
        opt = None
        with guard():
            reopened = pipeline_optimizer(run, path)
        try:
            assert reopened.stop().rules == decision.rules, "a finished run reopened says otherwise"
            assert reopened.ask() == [] and reopened.n_evaluations == len(told), "a finished run reopened went on"
        finally:
            reopened.archive.close()
    else:
        opt.archive.close()
    return outcome


@FUZZ
@given(run=pipeline_runs())
def test_pipeline_runs_through_ask_tell_to_a_final_answer(run):
    prop = "pipeline ask/tell"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # a warning is not a failure; its consequences are checked
        drive_pipeline(prop, run)


@FUZZ
@given(run=pipeline_runs(kills=True))
def test_pipeline_killed_and_resumed_keeps_every_told_result(run):
    prop = "pipeline kill/resume"
    with tempfile.TemporaryDirectory(prefix="tao-fuzz-") as tmp, warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        drive_pipeline(prop, run, Path(tmp) / "run.sqlite")


def test_a_box_wider_than_the_analysis_takes_is_refused_or_run_to_the_end():
    # found by the pipeline fuzz: tell() raised the analysis's ValueError at the 16th result, and ask() gave [] for ever
    try:
        opt = TAOptimizer([(0.0, 1.0), (0.0, 1.7e308)], seed=0, population_size=4, max_evaluations=100)
    except ValueError as exc:  # refusing the box up front, naming it, is a fix too
        assert "bounds" in str(exc)
        return
    for _ in range(200):
        if opt.stop():
            break
        for c in opt.ask():
            opt.tell(c, -float(np.sum((c.x / [1.0, 1.7e308] - 0.3) ** 2)))
    assert opt.stop() and opt.stop().rules[-1] == "final-answer"


def test_an_expansion_beyond_float64_is_refused_or_run_to_the_end():
    # found by the pipeline fuzz: the expansion made an infinite bound; the 182nd tell raised, every ask() after too
    try:
        opt = TAOptimizer([(0.0, 1.7e308)], seed=1, max_evaluations=400, population_size=10, expand_bounds=True)
    except ValueError as exc:
        assert "bounds" in str(exc)
        return
    for _ in range(500):
        if opt.stop():
            break
        for c in opt.ask():
            opt.tell(c, float(c.x[0] / 1.7e308) + 0.01 * np.random.default_rng(c.id).standard_normal())
    assert opt.stop() and opt.stop().rules[-1] == "final-answer" and np.isfinite(opt.space.upper).all()


def test_the_final_answers_x_is_its_records_x_when_two_cleaned_means_coincide():
    # found by the pipeline fuzz: seven equal rows at the upper bound of a box
    # 2 ulps wide average to 1 ulp below it, the coordinates of the best point, and as_evaluated takes the first match
    from tao_opt.runcore import as_evaluated, best_point

    lo = 1e6
    ulp = float(np.spacing(lo))
    archive = Archive(space=tao_opt.SearchSpace.from_bounds([(lo, lo + 2 * ulp)]))
    archive.add_evaluated([[lo + 2 * ulp]] * 7, [0.0] * 7)
    archive.add_evaluated([[lo + ulp]] * 3, [5.0] * 3)
    final = as_evaluated(archive, best_point(archive, maximize=True))
    assert final.value == 5.0 and final.x[0] == archive.record(final.id).x[0] == lo + ulp


def test_the_final_answer_is_an_evaluated_point_when_its_rows_differ_by_an_ulp():
    # found by the pipeline fuzz (a noise-free bowl, a stage, its confirmation asked
    # at the cleaned point: the answer's x[2] was -999999.999151789, every evaluation's -999999.9991517891)
    from tao_opt.runcore import as_evaluated, best_point

    a, b = -3.400170925067379, -999999.9991517891
    space = tao_opt.SearchSpace.from_bounds([(-3.5, -3.0), (-1e6, -999999.999)])
    archive = Archive(space=space)
    archive.add_evaluated([[a, b]] * 4, [1e-14] * 4)
    archive.add_evaluated([[np.nextafter(a, 0), b]], [1.1e-14])
    archive.add_evaluated([[-3.2, -999999.9995]] * 3, [1.0] * 3)
    final = as_evaluated(archive, best_point(archive, maximize=False))
    rows = np.array([r.x for r in archive.records(status="evaluated")])
    assert np.linalg.norm(space.normalize(rows) - space.normalize(final.x), axis=1).min() <= archive.duplicate_tol
    assert np.array_equal(archive.record(final.id).x, final.x)  # the id names the record whose x it is


def test_the_cleaned_mean_of_points_near_the_float64_limit_is_finite():
    # found by the pipeline fuzz (a run in (0, 1.7e308): LinAlgError from stop())
    archive = Archive(space=tao_opt.SearchSpace.from_bounds([(0.0, 1.7e308)]))
    archive.add_evaluated([[1.6e308], [1.6e308], [1e307]], [1.0, 1.1, 0.0])
    box = Archive(space=tao_opt.SearchSpace.from_bounds([(-6e307, 6e307)]))  # 4 repeats: -inf (a run's confirmation)
    box.add_evaluated([[-5.9e307]] * 4 + [[0.0]] * 3, [1.0] * 4 + [0.0] * 3)
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)  # "overflow encountered in at" before
        assert archive.cleaned().X.ravel().tolist() == [1.6e308, 1e307]
        assert box.cleaned().X.ravel().tolist() == [-5.9e307, 0.0]


def test_an_expansion_near_the_float64_limit_is_finite_silent_and_not_a_mere_ulp():
    # a review of the expansion's fix: 2 widths overflowed to inf and gave a NaN bound; and a box already at the
    # width limit could "grow" by an ulp, which spent an expansion and changed nothing
    from tao_opt.pipeline import expanded_box

    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        low, up = expanded_box(np.array([1e300]), np.array([1e308]), np.array([1e308 - 1e300]), None, 2.0)
        assert np.isfinite(low).all() and np.isfinite(up).all() and low[0] < 1e300 and up[0] > 1e308
        tao_opt.SearchSpace.from_bounds(list(zip(low, up)))  # a valid box
        low, up = expanded_box(np.zeros(2), np.ones(2), np.ones(2), [1.0, 0.0], 0.5)
        assert low.tolist() == [0.0, 0.0] and up.tolist() == [1.5, 1.0]
    opt = TAOptimizer([(0.0, 1.7e308)], seed=1, max_evaluations=400, population_size=10, expand_bounds=True)
    for _ in range(500):
        if opt.stop():
            break
        for c in opt.ask():
            opt.tell(c, float(c.x[0] / 1.7e308) + 0.01 * np.random.default_rng(c.id).standard_normal())
    widths = [r.figures["upper"][0] - r.figures["lower"][0] for r in opt.stop().reasons if r.rule == "expand-bounds"
              and "upper" in r.figures]
    assert all(b > a * (1 + 1e-9) for a, b in zip([1.7e308, *widths], widths))  # each expansion grew the box


def test_a_limit_rule_stop_with_expand_bounds_advice_does_not_blame_float64():
    # a review of the note: a [0, 1]^2 box ended by a generation limit said "cannot grow within float64"
    from tao_opt.stopping import MaxGenerations

    for g in (4, 8):
        opt = TAOptimizer([(0.0, 1.0)] * 2, seed=2, expand_bounds=True, stop_rules=[MaxGenerations(g)])
        while not opt.stop():
            for c in opt.ask():
                opt.tell(c, float(c.x[0] + c.x[1]) + 0.01 * np.random.default_rng(c.id).standard_normal())
        assert all("float64" not in r.message for r in opt.stop().reasons)


def test_an_archive_stored_with_a_box_wider_than_the_limit_still_opens(tmp_path):
    # boxes wider than fmax / sqrt(N) are refused now; an archive written before can still be read and exported
    import sqlite3 as sq

    path = tmp_path / "old.sqlite"
    with Archive(path, space=tao_opt.SearchSpace.from_bounds([(0.0, 1.0), (0.0, 1.0)])) as a:
        a.add_evaluated([[0.2, 0.3]], [1.0])
    db = sq.connect(path)
    with db:  # the box as an earlier version would have stored it
        db.execute("UPDATE tao_opt_info SET value = ? WHERE key = 'space'",
                   (json.dumps({"names": ["x0", "x1"], "lower": [0.0, 0.0], "upper": [1.0, 1.7e308]}),))
    db.close()
    with Archive(path, read_only=True) as a:
        assert a.space is not None and a.space.upper[1] == 1.7e308 and len(a) == 1
    with pytest.raises(ValueError, match="x1"):
        tao_opt.SearchSpace.from_bounds(a.space.as_pairs())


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
    with pytest.raises(ValueError, match=r"noise_level must be a finite number >= 0 and <= 1e\+150 or None"):
        recommend(analyze(X, y), noise_level=1e308)
    with pytest.raises(ValueError, match="overflows float64"):  # figures["eps"] was inf
        recommend(analyze(X, y), noise_multiple=1e308, noise_level=1e10)
    archive = tao_opt.Archive()
    archive.add_evaluated(X, y)
    with pytest.raises(ValueError, match="noise_level must be a finite number"):
        GradientAscent([0.5, 0.5], archive=archive, space=tao_opt.SearchSpace.from_bounds([(0, 1)] * 2),
                       noise_level=1e300)


@pytest.mark.parametrize("bad", [-1.0, float("nan"), float("inf"), True, "0.1", 1e151])
def test_every_entry_point_refuses_a_bad_noise_level_with_the_same_message(bad):
    from tao_opt.decisions import recommend
    from tao_opt.monitor import TopologyMonitor
    from tao_opt.stages import GradientAscent

    X = np.random.default_rng(0).uniform(0, 1, (40, 2))
    y = -np.sum(X**2, axis=1)
    archive = tao_opt.Archive()
    archive.add_evaluated(X, y)
    space = tao_opt.SearchSpace.from_bounds([(0, 1)] * 2)
    message = r"noise_level must be a finite number >= 0 and <= 1e\+150 or None, got "
    for build in (
        lambda: TAOptimizer([(0, 1)] * 2, noise_level=bad),
        lambda: TopologyMonitor(noise_level=bad),
        lambda: recommend(analyze(X, y), noise_level=bad),
        lambda: GradientAscent([0.5, 0.5], archive=archive, space=space, noise_level=bad),
    ):
        with pytest.raises(ValueError, match=message):
            build()


def test_a_numpy_integer_noise_level_is_a_number_everywhere():
    from tao_opt.decisions import recommend

    X = np.random.default_rng(0).uniform(0, 1, (40, 2))
    y = -np.sum(X**2, axis=1)
    # recommend() refused numpy integers while the optimizer and the monitor took them
    assert recommend(analyze(X, y), noise_level=np.int64(0)) is not None
    assert TAOptimizer([(0, 1)] * 2, noise_level=np.int64(0)).noise_level == 0.0
