"""Topology-aware stopping against a fixed budget, pycma and pymoo on seeded noisy test functions.

Every run maximises ``f(x) = f0(x) + e`` (``e`` Gaussian with standard
deviation ``sigma``, drawn from a generator seeded by the run) in the box
``[-1, 1]^N``; what is reported is the number of evaluations used and the
noise-free value ``f0`` of the point each method returns (its best evaluated
point: ``opt.best`` for tao-opt, ``result.xbest`` for pycma, ``res.X`` for pymoo).

Methods:

* ``tao-opt``: the product's pipeline, as ``examples/rotor_bemt.py`` runs it:
  ``TAOptimizer`` with its default stop rules (topology convergence with its
  defaults, ``elite="sparse"``, 2.5 N_L over one generation; stagnation; a
  generation cap) and default monitor (landscape-corrected noise level), plus a
  safety cap at the fixed budget (``MaxEvaluations(B)``); then, when the
  recommendation names a stage, ``opt.next_stage()`` run to its own stop. The
  evaluations counted are the GA's plus the stage's; the point returned is the
  stage's ``best`` (the GA's ``opt.best`` when no stage is recommended).
* ``tao-opt GA only``: the same runs' figures at the GA's stop (``opt.best``),
  reported beside the pipeline (not a separate run);
* ``fixed``: the same GA (same seed, so the same trajectory up to tao-opt's
  stop) without the monitor, to the fixed budget ``B = 250 (N + 1)``
  evaluations (15 generations of 50 in 2-D, 55 in 10-D). The choice of B is
  measured, on seeds the comparison does not use, by ``--budget-study``: the
  fixed GA runs to ``4 B``, and the table gives, per unimodal function and N,
  the median (over the study seeds) noise-free value of its best point at
  each multiple of ``50 (N + 1)`` and the smallest budget after which the
  median improves by less than N_L up to ``4 B`` (design record 0007 in docs/design/);
* ``cma``: pycma from the box centre, sigma0 = 0.5, box bounds, default termination;
* ``pymoo-ga``: pymoo's ``GA(pop_size=50)`` with its default single-objective termination.

Functions (f0, maximised; noise sigma; N_L = 2 sigma / sqrt(pi), the mean
absolute difference of two noisy evaluations of one point, which is what the
analysis estimates):

* ``bowl`` (unimodal): ``-sum (x_i - c_i)^2``, ``c_i = 0.3 (-1)^i``; sigma 0.01.
* ``ellipsoid`` (unimodal): ``-sum w_i (x_i - c_i)^2``, weights log-spaced 1..10; sigma 0.01.
* ``peaks`` (multimodal): ``max_k h_k exp(-|x - p_k|^2 / (2 w^2))`` with four
  peaks of heights 1, 0.95, 0.9, 0.85, centres at least ``0.9 sqrt(N / 2)`` apart
  in ``[-0.7, 0.7]^N`` (fixed per N), ``w = 0.2 sqrt(N)``; sigma 0.01. The
  global peak's basin: the points where its term is the largest.
* ``rastrigin`` (multimodal): ``-sum z_i^2 + A cos(2 pi z_i / p)`` with
  ``z = x - 0.2``, A = 0.25, p = 0.5 (cells of width 0.5); sigma 0.01. The
  global basin: ``|z_i| < p / 2`` for every i.

Targets: on the unimodal functions tao-opt stops within 50% of the
fixed budget, losing at most one N_L of noise-free value (median over seeds)
against the fixed-budget run; on the multimodal ones it stops with a
single-maximum verdict (rule ``topology-convergence``) while the global
basin holds no evaluated point in at most 5% of the runs.

    python benchmarks/bench_stopping.py [--seeds 20] [--dims 2,5,10] [--functions ...] [--workers 2] [--quick]
        [--out results.json]
    python benchmarks/bench_stopping.py --collect a.json b.json ...   # tables from saved runs
    python benchmarks/bench_stopping.py --budget-study [--seeds 10] [--dims 2,5,10]
    python benchmarks/bench_stopping.py ... --topology 'elite=\"sparse\",elite_generations=1'  # another pipeline rule
    python benchmarks/bench_stopping.py --trace --seed-offset 100 --seeds 10 --dims 2 --out t2.json  # tuning traces
    python benchmarks/bench_stopping.py --replay t2.json t5.json ...   # candidate stop rules on the traces
    python benchmarks/bench_stopping.py --validation-check --seeds 8 [--validation-settings default]
    python benchmarks/bench_stopping.py ... --noise-estimator close-pairs   # the monitor with the paper's N_L

``--trace`` runs the monitored GA without a topology stop (to ``--cap`` x B) and
keeps every generation's row; since the GA's trajectory does not depend on its
stop rules, ``--replay`` finds where each rule of ``CANDIDATES`` would have
stopped (GA only, no stage), without rerunning anything. Tune on seeds other
than the comparison's (``--seed-offset 100``).

The seeds are 1000 + i (the unit tests use seeds below 1000); the budget study
uses 2000 + i.
"""

from __future__ import annotations

import argparse
from pathlib import Path
import sys
import json
import math
import statistics
import time
import warnings
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from typing import Callable

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from report import markdown_report  # noqa: E402

SIGMA = 0.01
BUDGET_PER_DIM = 250
POPULATION = 50
METHODS = ("tao-opt", "tao-opt GA only", "fixed", "cma", "pymoo-ga")


# ---------------------------------------------------------------------- test functions


@dataclass(frozen=True)
class TestFunction:
    name: str
    dim: int
    f0: Callable[[np.ndarray], float]
    optimum: float
    multimodal: bool
    in_global_basin: Callable[[np.ndarray], np.ndarray] | None = None  # (M, N) -> (M,) bool


def _bowl(dim: int) -> TestFunction:
    c = 0.3 * (-1.0) ** np.arange(dim)
    return TestFunction("bowl", dim, lambda x: -float(np.sum((np.asarray(x) - c) ** 2)), 0.0, False)


def _ellipsoid(dim: int) -> TestFunction:
    c = 0.3 * (-1.0) ** np.arange(dim)
    w = np.logspace(0, 1, dim)
    return TestFunction("ellipsoid", dim, lambda x: -float(np.sum(w * (np.asarray(x) - c) ** 2)), 0.0, False)


def _peak_centres(dim: int, n: int = 4) -> np.ndarray:
    rng = np.random.default_rng(7000 + dim)
    min_sep = 0.9 * math.sqrt(dim / 2)
    while True:
        C = rng.uniform(-0.7, 0.7, (n, dim))
        d = np.sqrt(((C[:, None] - C[None]) ** 2).sum(-1))
        if d[np.triu_indices(n, 1)].min() >= min_sep:
            return C


def _peaks(dim: int) -> TestFunction:
    C = _peak_centres(dim)
    h = np.array([1.0, 0.95, 0.9, 0.85])
    w2 = 2 * (0.2 * math.sqrt(dim)) ** 2

    def terms(X: np.ndarray) -> np.ndarray:
        X = np.atleast_2d(X)
        return h * np.exp(-((X[:, None, :] - C[None]) ** 2).sum(-1) / w2)

    return TestFunction("peaks", dim, lambda x: float(terms(x).max()), 1.0, True,
                        lambda X: terms(X).argmax(axis=1) == 0)


def _rastrigin(dim: int) -> TestFunction:
    A, p, c = 0.25, 0.5, 0.2

    def f0(x: np.ndarray) -> float:
        z = np.asarray(x) - c
        return float(np.sum(-(z**2) + A * np.cos(2 * np.pi * z / p)))

    return TestFunction("rastrigin", dim, f0, A * dim, True,
                        lambda X: (np.abs(np.atleast_2d(X) - c) < p / 2).all(axis=1))


FUNCTIONS = {"bowl": _bowl, "ellipsoid": _ellipsoid, "peaks": _peaks, "rastrigin": _rastrigin}


def budget(dim: int) -> int:
    return BUDGET_PER_DIM * (dim + 1)


# ---------------------------------------------------------------------- one run


def _noisy(tf: TestFunction, seed: int, salt: int) -> Callable[[np.ndarray], float]:
    rng = np.random.default_rng([seed, tf.dim, salt])
    return lambda x: tf.f0(x) + SIGMA * float(rng.standard_normal())


def _loop(opt, f, after_batch: Callable[[], None] | None = None) -> None:
    """Ask, evaluate with ``f`` and tell until ``opt`` stops; ``after_batch()`` after each told batch."""
    while not opt.stop():
        cands = opt.ask()
        if not cands:
            break
        opt.tell(cands, [f(c.x) for c in cands])
        if after_batch is not None:
            after_batch()


#: Keyword arguments of the pipeline's TopologyConvergence (``--topology``; empty: the library default).
TOPOLOGY_KWARGS: dict = {}
#: ``TopologyMonitor(noise_estimator=...)`` of the monitored runs (``--noise-estimator``; None: the library default).
NOISE_ESTIMATOR: str | None = None


def _monitor_kwargs() -> dict:
    """``TAOptimizer`` keywords for the monitored runs: the default monitor, or one with ``NOISE_ESTIMATOR``."""
    if NOISE_ESTIMATOR is None:
        return {}
    from tao_opt.monitor import TopologyMonitor

    return {"monitor": TopologyMonitor(noise_estimator=NOISE_ESTIMATOR)}


def _set_noise_estimator(name: str | None) -> None:
    """Process-pool initializer: the workers use the parent's ``--noise-estimator``."""
    global NOISE_ESTIMATOR
    NOISE_ESTIMATOR = name


def _stop_rules(tf: TestFunction, topology: dict) -> list:
    from tao_opt.ga.optimizer import default_stop_rules
    from tao_opt.stopping import MaxEvaluations
    from tao_opt.stopping.topology import TopologyConvergence

    rules = default_stop_rules()
    if topology:
        rules = [TopologyConvergence(**topology) if isinstance(r, TopologyConvergence) else r for r in rules]
    return rules + [MaxEvaluations(budget(tf.dim))]


def run_tao(tf: TestFunction, seed: int, monitor: bool, topology: dict | None = None) -> dict:
    """One run. With the monitor: the pipeline as a user's loop runs it (``TAOptimizer`` with its
    default stop rules and ``max_evaluations=B`` for the whole run: GA, replicates, the recommended
    stage and the confirmation), its GA-phase figures recorded when the GA ends. Without: the same
    GA to the fixed budget B."""
    from tao_opt import Phase, TAOptimizer
    from tao_opt.stopping import MaxEvaluations

    f = _noisy(tf, seed, 1)
    b = budget(tf.dim)
    space = [(-1.0, 1.0)] * tf.dim
    if not monitor:
        opt = TAOptimizer(space, population_size=POPULATION, seed=seed, monitor=None, stop_rules=[MaxEvaluations(b)])
    else:
        rules = _stop_rules(tf, topology or {})[:-1]  # the budget is the whole run's: max_evaluations
        opt = TAOptimizer(space, population_size=POPULATION, seed=seed, stop_rules=rules, max_evaluations=b,
                          **_monitor_kwargs())
    ga_end: dict = {}  # the best point after the GA's batches; the evaluations when the GA ended

    def after_batch() -> None:
        if opt.phase == Phase.GA:
            if opt.best is not None:
                ga_end["x"] = np.asarray(opt.best.x, dtype=float)
        elif "evaluations" not in ga_end:
            ga_end["evaluations"] = opt.n_evaluations

    _loop(opt, f, after_batch if monitor else None)
    X, _ = opt.archive.evaluated_arrays()
    best_x = np.asarray(opt.best.x, dtype=float)
    out = {
        "evaluations": opt.n_evaluations,
        "value": tf.f0(best_x),
        "best_in_basin": bool(tf.in_global_basin(best_x[None])[0]) if tf.in_global_basin else None,
        "basin_visited": bool(tf.in_global_basin(X).any()) if tf.in_global_basin else None,
        "rules": opt.stop().rules,
        "recommendation": None,
    }
    if not monitor:
        return out
    rec = opt.recommendation
    out["recommendation"] = None if rec is None else rec.recommendation.value
    gx = ga_end.get("x", best_x)
    out["ga_evaluations"] = ga_end.get("evaluations", opt.n_evaluations)
    out["ga_value"] = tf.f0(gx)
    out["ga_best_in_basin"] = bool(tf.in_global_basin(gx[None])[0]) if tf.in_global_basin else None
    return out


def run_cma(tf: TestFunction, seed: int) -> dict:
    import cma

    f = _noisy(tf, seed, 2)
    opts = {"bounds": [-1.0, 1.0], "seed": seed, "verbose": -9}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        es = cma.CMAEvolutionStrategy(np.zeros(tf.dim), 0.5, opts)
        es.optimize(lambda x: -f(x))
    x = es.result.xbest
    return {"evaluations": int(es.result.evaluations), "value": tf.f0(x),
            "best_in_basin": bool(tf.in_global_basin(np.asarray(x)[None])[0]) if tf.in_global_basin else None}


def run_pymoo(tf: TestFunction, seed: int) -> dict:
    from pymoo.algorithms.soo.nonconvex.ga import GA
    from pymoo.core.problem import ElementwiseProblem
    from pymoo.optimize import minimize

    f = _noisy(tf, seed, 3)

    class Problem(ElementwiseProblem):
        def __init__(self) -> None:
            super().__init__(n_var=tf.dim, n_obj=1, xl=-1.0, xu=1.0)

        def _evaluate(self, x, out, *args, **kwargs):
            out["F"] = -f(x)

    res = minimize(Problem(), GA(pop_size=POPULATION), seed=seed, verbose=False)
    x = np.asarray(res.X, dtype=float)
    return {"evaluations": int(res.algorithm.evaluator.n_eval), "value": tf.f0(x),
            "best_in_basin": bool(tf.in_global_basin(x[None])[0]) if tf.in_global_basin else None}


def run_one(task: tuple) -> tuple[tuple[str, str, int, int], dict]:
    method, name, dim, seed = task[:4]
    topology = task[4] if len(task) > 4 else {}
    tf = FUNCTIONS[name](dim)
    t0 = time.perf_counter()
    if method == "tao-opt":
        out = run_tao(tf, seed, monitor=True, topology=topology)
    elif method == "fixed":
        out = run_tao(tf, seed, monitor=False)
    elif method == "cma":
        out = run_cma(tf, seed)
    else:
        out = run_pymoo(tf, seed)
    out["seconds"] = time.perf_counter() - t0
    return (method, name, dim, seed), out


# ---------------------------------------------------------------------- tables


def _median(xs: list[float]) -> float:
    return statistics.median(xs) if xs else math.nan


def _view(results: dict, method: str, name: str, dim: int, seed: int) -> dict | None:
    """One run's figures as ``method`` reports them (``tao-opt GA only`` reads the tao-opt run at the GA's stop)."""
    if method == "tao-opt GA only":
        r = results.get(("tao-opt", name, dim, seed))
        if r is None:
            return None
        return {**r, "evaluations": r["ga_evaluations"], "value": r["ga_value"], "best_in_basin": r["ga_best_in_basin"]}
    return results.get((method, name, dim, seed))


def summarise(results: dict, functions: list[str], dims: list[int], seeds: list[int]) -> None:
    noise_level = 2 * SIGMA / math.sqrt(math.pi)
    print(f"\nsigma = {SIGMA}, N_L = 2 sigma / sqrt(pi) = {noise_level:.4f}; fixed budget B = {BUDGET_PER_DIM} (N + 1); "
          f"{len(seeds)} seeds; medians over seeds (value: noise-free f0 of the returned point, optimum in brackets)\n")
    print("| function | N | B | method | evaluations | f0 | f0 gap to optimum | returned point in global basin |")
    print("| --- | ---: | ---: | --- | ---: | ---: | ---: | ---: |")
    for name in functions:
        for dim in dims:
            tf = FUNCTIONS[name](dim)
            for method in METHODS:
                rows = [r for s in seeds if (r := _view(results, method, name, dim, s)) is not None]
                if not rows:
                    continue
                ev = _median([r["evaluations"] for r in rows])
                val = _median([r["value"] for r in rows])
                basin = "" if not tf.multimodal else f"{sum(bool(r['best_in_basin']) for r in rows)}/{len(rows)}"
                print(f"| {name} | {dim} | {budget(dim)} | {method} | {ev:.0f} | {val:.4f} | {tf.optimum - val:.4f} | {basin} |")
    print("\nTargets (tao-opt against the fixed-budget GA, same seeds; loss in units of N_L, positive = worse than "
          "fixed; evaluations of the pipeline = GA + stage):\n")
    print("| function | N | variant | stopped by topology | median evaluations / B | median f0 loss vs fixed (N_L) | "
          "runs within 0.5 B and 1 N_L | single-maximum stop with global basin unvisited | recommendation counts |")
    print("| --- | ---: | --- | ---: | ---: | ---: | ---: | ---: | --- |")
    for name in functions:
        for dim in dims:
            tf = FUNCTIONS[name](dim)
            for variant in ("tao-opt", "tao-opt GA only"):
                pairs = [(t, fx) for s in seeds if (t := _view(results, variant, name, dim, s)) is not None
                         and (fx := results.get(("fixed", name, dim, s))) is not None]
                if not pairs:
                    continue
                topo = [t for t, _ in pairs if "topology-convergence" in t["rules"]]
                frac = _median([t["evaluations"] / budget(dim) for t, _ in pairs])
                losses = [(fx["value"] - t["value"]) / noise_level for t, fx in pairs]
                both = sum(1 for (t, _), loss in zip(pairs, losses) if t["evaluations"] <= 0.5 * budget(dim) and loss <= 1)
                missed = sum(1 for t in topo if tf.multimodal and not t["basin_visited"])
                recs: dict[str, int] = {}
                for t, _ in pairs:
                    recs[str(t["recommendation"])] = recs.get(str(t["recommendation"]), 0) + 1
                rec_text = ", ".join(f"{k} {v}" for k, v in sorted(recs.items()))
                miss_text = f"{missed}/{len(pairs)}" if tf.multimodal else ""
                print(f"| {name} | {dim} | {variant} | {len(topo)}/{len(pairs)} | {frac:.2f} | {_median(losses):.2f} | "
                      f"{both}/{len(pairs)} | {miss_text} | {rec_text} |")


# ---------------------------------------------------------------------- the budget study


def budget_trajectory(task: tuple[str, int, int]) -> tuple[tuple[str, int, int], list[float]]:
    """Noise-free value of the fixed GA's best point after every multiple of 50 (N + 1) evaluations, up to 4 B."""
    from tao_opt import TAOptimizer
    from tao_opt.stopping import MaxEvaluations

    name, dim, seed = task
    tf = FUNCTIONS[name](dim)
    f = _noisy(tf, seed, 1)
    step = 50 * (dim + 1)
    cap = 4 * budget(dim)
    opt = TAOptimizer([(-1.0, 1.0)] * tf.dim, population_size=POPULATION, seed=seed, monitor=None,
                      stop_rules=[MaxEvaluations(cap)])
    values: list[float] = []

    def record() -> None:
        while opt.n_evaluations >= step * (len(values) + 1) and not opt.pending:
            values.append(tf.f0(opt.best.x))

    _loop(opt, f, record)
    return task, values


def budget_study(functions: list[str], dims: list[int], seeds: list[int], workers: int) -> None:
    noise_level = 2 * SIGMA / math.sqrt(math.pi)
    tasks = [(f, d, s) for d in dims for f in functions if not FUNCTIONS[f](d).multimodal for s in seeds]
    with ProcessPoolExecutor(max_workers=workers) as pool:
        traj = dict(pool.map(budget_trajectory, tasks, chunksize=1))
    print(f"\nFixed GA (population {POPULATION}, no monitor) to 4 x {BUDGET_PER_DIM} (N + 1) evaluations, seeds "
          f"{seeds[0]}..{seeds[-1]}; median noise-free value of the best point after k x 50 (N + 1) evaluations; "
          f"N_L = {noise_level:.4f}\n")
    ks = list(range(1, 21))
    print("| function | N | " + " | ".join(f"{50 * k}(N+1)" for k in ks) + " | smallest budget within N_L of 4 B |")
    print("| --- | ---: | " + " | ".join("---:" for _ in ks) + " | ---: |")
    for name in functions:
        for dim in dims:
            if FUNCTIONS[name](dim).multimodal:
                continue
            rows = [traj[(name, dim, s)] for s in seeds]
            n = min(len(r) for r in rows)
            med = [statistics.median(r[i] for r in rows) for i in range(n)]
            final = med[-1]
            enough = next(i for i, m in enumerate(med) if final - m < noise_level)
            print(f"| {name} | {dim} | " + " | ".join(f"{m:.4f}" for m in med) + f" | {50 * (enough + 1)} (N + 1) |")


def trace_run(task: tuple[str, int, int, float]) -> tuple[tuple[str, int, int], dict]:
    """One monitored GA run without a topology stop, to ``cap`` x B: every generation's row and figures.

    The GA's trajectory does not depend on its stop rules, so a stop rule replayed on these rows
    (``--replay``) stops where it would have stopped in the pipeline. Per generation: the monitor's row,
    the noise-free value of the best point, whether the global basin has been visited, and the
    ``5 (N + 1)`` best cleaned values (for elite variants). Also the fixed GA's noise-free value at B.
    """
    from tao_opt import TAOptimizer
    from tao_opt.stopping import MaxEvaluations

    name, dim, seed, cap = task
    tf = FUNCTIONS[name](dim)
    f = _noisy(tf, seed, 1)
    opt = TAOptimizer([(-1.0, 1.0)] * dim, population_size=POPULATION, seed=seed,
                      stop_rules=[MaxEvaluations(int(cap * budget(dim)))], **_monitor_kwargs())
    gens: list[dict] = []

    def record() -> None:
        if len(opt.history) > len(gens):
            X, _ = opt.archive.evaluated_arrays()
            top = np.sort(opt.archive.cleaned().y)[-5 * (dim + 1):][::-1]
            gens.append({"row": opt.history[-1], "value": tf.f0(opt.best.x),
                         "basin_visited": bool(tf.in_global_basin(X).any()) if tf.in_global_basin else None,
                         "top": [float(v) for v in top]})

    _loop(opt, f, record)
    fixed = run_tao(tf, seed, monitor=False)
    return (name, dim, seed), {"generations": gens, "fixed_value": fixed["value"]}


#: Candidate stop rules replayed by ``--replay``: name -> (k, elite size factor (0: no elite condition), elite
#: threshold in N_L, gate). With a gate g(N) the elite condition (with that k) is required only while the
#: data is sparse, M < g(N); on denser data the rule is the plain one (k = 2, no elite condition).
CANDIDATES: dict[str, tuple | dict] = {
    "no elite condition (elite=False)": (2, 0, 1.0, None),
    "library default": {},
    "elite, 1 N_L over 2 generations (the earlier default)": {"elite": True, "elite_tolerance": 1.0,
                                                               "elite_generations": None},
    "elite, 1.5 N_L over 2 generations": (2, 5, 1.5, None),
    "elite, 2 N_L over 2 generations": (2, 5, 2.0, None),
    "elite of 2 (N+1), 2 N_L over 2 generations": (2, 2, 2.0, None),
    "elite, 1 N_L over 1 generation": (1, 5, 1.0, None),
    "elite, 1.5 N_L over 1 generation": (1, 5, 1.5, None),
    "elite, 2 N_L over 1 generation": {"elite": True, "elite_generations": 1, "elite_tolerance": 2.0},
    "elite, 3 N_L over 1 generation": {"elite": True, "elite_generations": 1, "elite_tolerance": 3.0},
    "elite, 4 N_L over 1 generation": {"elite": True, "elite_generations": 1, "elite_tolerance": 4.0},
    "elite of 2 (N+1), 1 N_L over 1 generation": (1, 2, 1.0, None),
    "agreement over 2, elite 2 N_L in the last generation": (2, 5, 2.0, None, 1),
    "elite only if M < 2^N (1 N_L, 2 generations)": (2, 5, 1.0, lambda n: 2.0**n),
    "elite only if M < 10 (N+1)^2 (1 N_L, 2 generations)": (2, 5, 1.0, lambda n: 10 * (n + 1.0) ** 2),
    "elite='sparse': only if M < (N+1) 2^N (1 N_L, 2 generations)": {"elite": "sparse", "elite_tolerance": 1.0,
                                                                      "elite_generations": None},
    "elite='sparse', 2 N_L over 1 generation": {"elite": "sparse", "elite_generations": 1, "elite_tolerance": 2.0},
    "elite='sparse', 2.5 N_L over 1 generation": {"elite": "sparse", "elite_generations": 1, "elite_tolerance": 2.5},
    "elite='sparse', 3 N_L over 1 generation": {"elite": "sparse", "elite_generations": 1, "elite_tolerance": 3.0},
}


def _replay_library(gens: list[dict], dim: int, **kwargs) -> int | None:
    """Index of the generation at which ``TopologyConvergence(**kwargs)`` stops the traced run (None: not within it)."""
    from types import SimpleNamespace

    from tao_opt.stopping.topology import TopologyConvergence

    rule = TopologyConvergence(**kwargs)
    space = SimpleNamespace(dim=dim)
    for i in range(len(gens)):
        rows = [g["row"] for g in gens[:i + 1]]
        run = SimpleNamespace(space=space, maximize=True, history=rows, best_values=[r["best_value"] for r in rows])
        if rule.check(run) is not None:
            return i
    return None


def _replay_stop(gens: list[dict], dim: int, k: int, factor: int, c_e: float, gate, window: int = 0) -> int | None:
    """Index of the generation at which a candidate rule stops the traced run (None: not within the trace)."""
    from types import SimpleNamespace

    from tao_opt.stopping.topology import TopologyConvergence

    rule = TopologyConvergence(generations=k, elite=False)
    run = SimpleNamespace(space=SimpleNamespace(dim=dim), maximize=True)
    agree = [rule.agrees(run, g["row"])[0] for g in gens]
    for i in range(1, len(gens)):
        last = gens[i]
        sparse = bool(factor) and (gate is None or last["row"]["n_points"] < gate(dim))
        kk = k if sparse else 2
        if i < kk or not all(agree[i - kk + 1:i + 1]):
            continue
        first = gens[i - kk]
        noise = float(last["row"]["noise_level"])
        if not last["row"]["best_value"] - first["row"]["best_value"] < noise:
            continue
        if sparse:
            m = factor * (dim + 1)
            e0_gen = gens[i - window] if window else first
            e1, e0 = float(np.mean(last["top"][:m])), float(np.mean(e0_gen["top"][:m]))
            if not e1 - e0 < c_e * noise:
                continue
        return i
    return None


def replay(paths: list[str]) -> None:
    """Replay every rule of CANDIDATES on the traces (``--trace``) and print the targets' figures (GA only)."""
    noise_level = 2 * SIGMA / math.sqrt(math.pi)
    traces: dict = {}
    for path in paths:
        with open(path) as fh:
            for k, v in json.load(fh):
                traces[(k[0], int(k[1]), int(k[2]))] = v
    keys = sorted({(k[0], k[1]) for k in traces}, key=lambda t: (t[1], list(FUNCTIONS).index(t[0])))
    print(f"traces: {len(traces)} runs, seeds {sorted({k[2] for k in traces})}; GA-only figures; "
          "evaluations / B (runs not stopped within the trace count as 1.0); loss vs fixed in N_L\n")
    print("| rule | " + " | ".join(f"{n} {d}" for n, d in keys) + " |")
    print("| --- | " + " | ".join("---" for _ in keys) + " |")
    for cname, spec in CANDIDATES.items():
        cells = []
        for name, dim in keys:
            tf = FUNCTIONS[name](dim)
            runs = [v for key, v in traces.items() if key[:2] == (name, dim)]
            fr, losses, wrong, stopped = [], [], 0, 0
            for v in runs:
                i = (_replay_library(v["generations"], dim, **spec) if isinstance(spec, dict)
                     else _replay_stop(v["generations"], dim, *spec))
                if i is None:
                    fr.append(1.0)
                    losses.append(0.0)
                    continue
                g = v["generations"][i]
                stopped += 1
                fr.append(g["row"]["n_evaluations"] / budget(dim))
                losses.append((v["fixed_value"] - g["value"]) / noise_level)
                wrong += bool(tf.multimodal and not g["basin_visited"])
            if tf.multimodal:
                cells.append(f"{stopped}/{len(runs)} stop, {wrong} wrong")
            else:
                cells.append(f"{_median(fr):.2f} B, {_median(losses):+.1f}, {sum(f <= 0.46 for f in fr)}/{len(runs)}")
        print(f"| {cname} | " + " | ".join(cells) + " |")


#: Library settings checked by ``--validation-check`` (the default and the faster alternatives).
VALIDATION_SETTINGS = {
    "default": {},
    "elite=True (1 N_L over 2 generations, the earlier default)": {"elite": True, "elite_tolerance": 1.0,
                                                                    "elite_generations": None},
    "elite=True, elite_generations=1, elite_tolerance=2": {"elite": True, "elite_generations": 1,
                                                           "elite_tolerance": 2.0},
    "elite='sparse', elite_generations=1, elite_tolerance=2": {"elite": "sparse", "elite_generations": 1,
                                                               "elite_tolerance": 2.0},
    "elite=False": {"elite": False},
}


def validation_check(seeds: int, labels: list[str] | None = None) -> None:
    """The multimodal scenarios of tests/test_validation_topology.py (2-D Rastrigin in [-5.12, 5.12]^2 with
    sigma 0.1, five peaks with sigma 0.005; population 30, budget 600) for more seeds and each setting of
    VALIDATION_SETTINGS: which runs stop by topology, after how many evaluations, and whether the global
    basin held a point then (``!`` when not)."""
    from tao_opt import TAOptimizer
    from tao_opt.monitor import TopologyMonitor
    from tao_opt.stopping import MaxEvaluations
    from tao_opt.stopping.topology import TopologyConvergence

    def rastrigin(x):
        x = np.asarray(x)
        return -float(20 + np.sum(x**2 - 10 * np.cos(2 * np.pi * x)))

    centres = np.array([[0.2, 0.2], [0.8, 0.2], [0.5, 0.5], [0.2, 0.8], [0.8, 0.8]])
    heights = np.array([1.0, 0.98, 0.99, 0.97, 0.985])

    def five_peaks(x):
        return float(np.max(heights * np.exp(-np.sum((np.asarray(x) - centres) ** 2, axis=1) / 0.01)))

    cases = [("rastrigin", rastrigin, [(-5.12, 5.12)] * 2, 0.1, lambda X: (np.abs(X) < 0.5).all(axis=1)),
             ("five-peaks", five_peaks, [(0, 1)] * 2, 0.005, lambda X: ((X - centres[0]) ** 2).sum(axis=1) < 0.01)]
    print(f"seeds 0..{seeds - 1}: T<evaluations> = stopped by topology ('!': global basin without a point), "
          "'.' = ran to the budget\n")
    print("| setting | " + " | ".join(c[0] for c in cases) + " |")
    print("| --- | " + " | ".join("---" for _ in cases) + " |")
    for label, kwargs in VALIDATION_SETTINGS.items():
        if labels and label not in labels:
            continue
        cells = []
        for name, f0, bounds, sigma, in_basin in cases:
            marks = []
            for seed in range(seeds):
                rng = np.random.default_rng(300 + seed)
                monitor = _monitor_kwargs().get("monitor", TopologyMonitor())
                opt = TAOptimizer(bounds, population_size=30, seed=seed, monitor=monitor,
                                  stop_rules=[TopologyConvergence(**kwargs), MaxEvaluations(600)])
                _loop(opt, lambda x: f0(x) + sigma * rng.standard_normal())
                X, _ = opt.archive.evaluated_arrays()
                if opt.stop().rules == ["topology-convergence"]:
                    marks.append(f"T{opt.n_evaluations}" + ("" if in_basin(X).any() else "!"))
                else:
                    marks.append(".")
            cells.append(" ".join(marks))
        print(f"| {label} | " + " | ".join(cells) + " |")


def _save(results: dict, path: str) -> None:
    with open(path, "w") as fh:
        json.dump([[list(k), v] for k, v in results.items()], fh)


def _load(paths: list[str]) -> dict:
    results: dict = {}
    for path in paths:
        with open(path) as fh:
            for k, v in json.load(fh):
                results[(k[0], k[1], int(k[2]), int(k[3]))] = v
    return results


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--dims", default="2,5,10")
    ap.add_argument("--functions", default=",".join(FUNCTIONS))
    ap.add_argument("--methods", default="tao-opt,fixed,cma,pymoo-ga")
    ap.add_argument("--workers", type=int, default=2, help="process pool size")
    ap.add_argument("--quick", action="store_true", help="3 seeds, N = 2 and 5")
    ap.add_argument("--out", help="save the runs' figures to this JSON file")
    ap.add_argument("--collect", nargs="+", help="print the tables from saved JSON files instead of running")
    ap.add_argument("--budget-study", action="store_true", help="the fixed GA's value against its budget")
    ap.add_argument("--seed-offset", type=int, default=1000,
                    help="first seed (default 1000, the comparison's; tuning uses other seeds, e.g. 100)")
    ap.add_argument("--trace", action="store_true",
                    help="record monitored GA runs without a topology stop (to --cap x B) for --replay")
    ap.add_argument("--cap", type=float, default=0.6, help="--trace: run to this multiple of B")
    ap.add_argument("--topology", default="",
                    help="TopologyConvergence keywords for the pipeline, e.g. 'generations=1,elite_tolerance=1.5'")
    ap.add_argument("--validation-check", action="store_true",
                    help="the test suite's multimodal scenarios for --seeds seeds under each VALIDATION_SETTINGS")
    ap.add_argument("--replay", nargs="+", help="replay candidate stop rules on saved --trace files")
    ap.add_argument("--noise-estimator", choices=("close-pairs", "corrected"),
                    help="TopologyMonitor(noise_estimator=...) of the monitored runs (default: the library's)")
    ap.add_argument("--validation-settings", default="",
                    help="--validation-check: only these VALIDATION_SETTINGS labels (';'-separated; default all)")
    ap.add_argument("--markdown", metavar="PATH", help="also write the results as a Markdown report (docs/benchmarks/)")
    args = ap.parse_args()
    with markdown_report(args.markdown, 'Topology-aware stopping against a fixed budget', sys.argv):
        global NOISE_ESTIMATOR
        NOISE_ESTIMATOR = args.noise_estimator
        if args.quick:
            args.seeds, args.dims = 3, "2,5"
        dims = [int(d) for d in args.dims.split(",")]
        functions = args.functions.split(",")
        if args.budget_study:
            t0 = time.perf_counter()
            budget_study(functions, dims, [2000 + i for i in range(args.seeds)], args.workers)
            print(f"\nbudget study in {time.perf_counter() - t0:.0f} s")
            return
        if args.trace:
            tasks = [(f, d, args.seed_offset + i, args.cap) for d in sorted(dims, reverse=True) for f in functions
                     for i in range(args.seeds)]
            t0 = time.perf_counter()
            with ProcessPoolExecutor(max_workers=args.workers, initializer=_set_noise_estimator,
                                     initargs=(NOISE_ESTIMATOR,)) as pool:
                traces = dict(pool.map(trace_run, tasks, chunksize=1))
            print(f"{len(tasks)} traces in {time.perf_counter() - t0:.0f} s")
            if args.out:
                _save(traces, args.out)
            return
        if args.replay:
            replay(args.replay)
            return
        if args.validation_check:
            validation_check(args.seeds, [x for x in args.validation_settings.split(";") if x])
            return
        if args.collect:
            results = _load(args.collect)
            dims = sorted({k[2] for k in results})
            functions = [f for f in FUNCTIONS if any(k[1] == f for k in results)]
            seeds = sorted({k[3] for k in results})
            summarise(results, functions, dims, seeds)
            return
        seeds = [args.seed_offset + i for i in range(args.seeds)]
        topology = {k: json.loads(v) for k, v in (kv.split("=") for kv in args.topology.split(",") if kv)}
        tasks = [(m, f, d, s, topology) for d in sorted(dims, reverse=True) for f in functions
                 for m in args.methods.split(",") for s in seeds]
        t0 = time.perf_counter()
        results: dict = {}
        with ProcessPoolExecutor(max_workers=args.workers, initializer=_set_noise_estimator,
                                 initargs=(NOISE_ESTIMATOR,)) as pool:
            for task, out in pool.map(run_one, tasks, chunksize=1):
                results[task] = out
        print(f"{len(tasks)} runs in {time.perf_counter() - t0:.0f} s with {args.workers} worker processes")
        if args.out:
            _save(results, args.out)
        summarise(results, functions, dims, seeds)


if __name__ == "__main__":
    main()
