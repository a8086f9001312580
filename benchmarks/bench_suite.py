"""The stop-rule suite: tao-opt's pipeline against the same GA to the budget, pycma and pymoo.

Problems come from ``benchmarks/suite_families.py`` (landscape x noise model,
N = 2, 5, 10, box [-5, 5]^N, optimum drawn in [-4, 4]^N, B = 250 (N + 1)).
Each (family, N, seed) is run by every method on the same problem and budget;
the score is the noise-free loss ``f_true(answer) - f*`` of each method's answer.

Methods:

* ``pipeline``: ``tao_opt.minimize(f, bounds, max_evaluations=B, seed=seed,
  progress=False)`` with the default monitor and stop rules; answer ``result.x``.
  Only the public result is read (x, nfev or n_evaluations, stop_reasons,
  optimizer.history, phases when present); the objective's own call count is
  recorded beside the reported one.
* ``ga-full``: the same GA (``TAOptimizer``, same seed, ``monitor=None``) to
  ``MaxEvaluations(B)`` by ask/tell; answer ``opt.best.x``. It shares the
  pipeline's noise stream, so it follows the pipeline's GA trajectory until the
  pipeline's first evaluation the GA did not ask for.
* ``cma``: pycma, x0 uniform in the box (seeded), sigma0 = 3 (0.3 x the box
  width), box bounds, default termination plus ``maxfevals = B`` (the last
  generation completes: up to lambda - 1 more); answer ``es.result.xfavorite``
  (the mean), ``xbest``'s loss recorded too.
* ``pymoo``: pymoo's ``GA(pop_size=50)`` (tao-opt's population size) with
  ``DefaultSingleObjectiveTermination(n_max_evals=B)`` (its default tolerances
  plus the budget), seeded; answer ``res.X``.
* ``pipeline-noise`` (only on request): ``pipeline`` with
  ``monitor=TopologyMonitor(noise_level=N_L)``, N_L the true level at the optimum, as a user who
  knows the solver's noise (design record 0027); the report gives it a table of its own.

Noise streams (common random numbers: the noise of an evaluation depends on the point and its repeat count):
pipeline, pipeline-noise and ga-full use stream 1, cma 2, pymoo 3 (see
``suite_families.Objective``). Seeds: ``--split tune`` is 100..119, ``report``
1000..1019. Tune only on the tuning seeds of ``TUNING_FAMILIES``; report on all.

    python benchmarks/bench_suite.py --split tune --seeds 10 --dims 2,5 --workers 2 --out t.json --markdown t.md
    python benchmarks/bench_suite.py --families sphere-none,peaks-additive --dims 2 --seeds 3 --out dev.json
    python benchmarks/bench_suite.py --collect a.json b.json --out merged.json --markdown report.md

Runs already in ``--out`` are skipped (an interrupted run resumes); the file is
rewritten atomically after every run. Progress and per-run seconds go to stderr.
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):  # one core per worker
    os.environ.setdefault(_var, "1")

import argparse
import dataclasses
import datetime as _dt
import json
import math
import multiprocessing
import platform
import shlex
import statistics
import subprocess
import sys
import time
import traceback
import warnings
from pathlib import Path
from typing import Any, Callable, Iterable

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from report import cpu_model  # noqa: E402
from suite_families import (  # noqa: E402
    DIMS,
    FAMILIES,
    FROZEN_FAMILIES,
    KNOWN_FAMILIES,
    OFF_SUITE_FAMILIES,
    SECOND_UNSEEN_FAMILIES,
    TUNING_FAMILIES,
    UNSEEN_FAMILIES,
    Objective,
    Problem,
    budget,
    make_problem,
)

METHODS = ("pipeline", "ga-full", "cma", "pymoo", "pipeline-noise")
DEFAULT_METHODS = METHODS[:4]  # pipeline-noise (the pipeline told N_L) only on request
STREAMS = {"pipeline": 1, "ga-full": 1, "cma": 2, "pymoo": 3, "pipeline-noise": 1}
SPLITS = {"tune": tuple(range(100, 120)), "report": tuple(range(1000, 1020))}
FORMAT = "tao-opt-suite/1"
FLOOR = 1e-12  # losses are floored here for ratios
WRONG_FACTOR = 10.0  # a topology stop with loss > 10x the ga-full median is "wrong"
#: The rules that decide on topology: the GA's verdicts (the pipeline then runs a stage) and the noise-free test
#: for one basin's verdict (0041); the rest are budgets.
TOPOLOGY_RULES = ("topology-convergence", "few-maxima-convergence", "boundary-convergence", "local-searches-agree")
POP = 50


# ---------------------------------------------------------------------------------------------- runs


def _jsonable(value: Any) -> Any:
    if isinstance(value, (str, bool)) or value is None:
        return value
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        v = float(value)
        return v if math.isfinite(v) else repr(v)
    if isinstance(value, np.ndarray):
        return [_jsonable(v) for v in value.tolist()]
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if hasattr(value, "to_dict"):
        try:
            return _jsonable(value.to_dict())
        except Exception:  # noqa: BLE001 - a foreign object: fall back to its repr
            pass
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return _jsonable({f.name: getattr(value, f.name) for f in dataclasses.fields(value)})
    return repr(value)


def _score(problem: Problem, x: Any) -> dict[str, Any]:
    x = np.asarray(x, dtype=float).ravel()
    return {"x": x.tolist(), "loss": problem.loss(x), "true_noise": problem.true_noise_level(x)}


def run_pipeline(problem: Problem, seed: int, noise_level: float | None = None) -> dict[str, Any]:
    import tao_opt
    from tao_opt.monitor import TopologyMonitor

    b = budget(problem.dim)
    obj = Objective(problem, STREAMS["pipeline"])
    extra = {} if noise_level is None else {"monitor": TopologyMonitor(noise_level=noise_level)}
    result = tao_opt.minimize(obj, problem.bounds, max_evaluations=b, seed=seed, progress=False, **extra)
    out = _score(problem, result.x)
    rules = [getattr(r, "rule", str(r)) for r in result.stop_reasons]
    history = result.optimizer.history
    last = history[-1] if history else {}
    out.update(
        nfev_reported=int(getattr(result, "nfev", result.n_evaluations)),
        nfev=obj.n_evaluations,
        stop_rules=rules,
        stop_messages=[getattr(r, "message", "") for r in result.stop_reasons],
        topology_stop=any(r in TOPOLOGY_RULES for r in rules),
        generations=len(history),
        noise_level=_jsonable(last.get("noise_level")),
        noise_method=_jsonable(last.get("noise_method")),
        noise_local=_jsonable(last.get("noise_local")),
        noise_local_method=_jsonable(last.get("noise_local_method")),
        # the truth where the monitor measured: the GA's best point of the last analysed generation
        true_noise_at_best=(problem.true_noise_level(np.asarray(last.get("best_x"), dtype=float))
                            if last.get("best_x") is not None else None),
    )
    if hasattr(result, "phases"):
        phases = _jsonable(result.phases)
        text = json.dumps(phases)
        out["phases"] = phases if len(text) <= 20_000 else text[:20_000] + " ...(truncated)"
    return out


def run_pipeline_known_noise(problem: Problem, seed: int) -> dict[str, Any]:
    """The pipeline told the noise level at the optimum (``monitor=TopologyMonitor(noise_level=N_L)``, the
    true N_L there), as a user who knows the noise of the solver near a converged design would (0027)."""
    return run_pipeline(problem, seed, noise_level=problem.true_noise_level(problem.x_opt))


def run_ga_full(problem: Problem, seed: int, on_generation: Callable[[Any], None] | None = None) -> dict[str, Any]:
    """The same GA to B (no monitor); ``on_generation(opt)`` is called after each generation's tells."""
    import tao_opt
    from tao_opt.stopping import MaxEvaluations

    b = budget(problem.dim)
    obj = Objective(problem, STREAMS["ga-full"])
    opt = tao_opt.TAOptimizer(problem.bounds, seed=seed, maximize=False, monitor=None, stop_rules=[MaxEvaluations(b)])
    while not opt.stop():
        candidates = opt.ask()
        if not candidates:
            break
        for c in candidates:
            opt.tell(c, obj(c.x))
        if on_generation is not None:
            on_generation(opt)
    out = _score(problem, opt.best.x)
    out.update(nfev=obj.n_evaluations, generations=opt.generation)
    return out


def run_cma(problem: Problem, seed: int, maxfevals: int | None = None) -> dict[str, Any]:
    """pycma with its default termination and ``maxfevals`` (default B)."""
    import cma

    b = budget(problem.dim) if maxfevals is None else int(maxfevals)
    obj = Objective(problem, STREAMS["cma"])
    x0 = np.random.default_rng([int(seed), 7]).uniform(problem.lower, problem.upper)
    width = float(np.max(problem.upper - problem.lower))
    opts = {"bounds": [problem.lower.tolist(), problem.upper.tolist()], "maxfevals": b, "seed": int(seed), "verbose": -9}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        es = cma.CMAEvolutionStrategy(x0, 0.3 * width, opts)
        while not es.stop():
            X = es.ask()
            es.tell(X, [obj(x) for x in X])
    out = _score(problem, np.clip(es.result.xfavorite, problem.lower, problem.upper))
    out.update(nfev=obj.n_evaluations, loss_xbest=problem.loss(es.result.xbest),
               stop_rules=sorted(str(k) for k in es.stop()))
    return out


def run_pymoo(problem: Problem, seed: int) -> dict[str, Any]:
    from pymoo.algorithms.soo.nonconvex.ga import GA
    from pymoo.core.problem import Problem as PymooProblem
    from pymoo.optimize import minimize
    from pymoo.termination.default import DefaultSingleObjectiveTermination

    b = budget(problem.dim)
    obj = Objective(problem, STREAMS["pymoo"])

    class _P(PymooProblem):
        def __init__(self) -> None:
            super().__init__(n_var=problem.dim, n_obj=1, xl=problem.lower, xu=problem.upper)

        def _evaluate(self, X: np.ndarray, out: dict, *args: Any, **kwargs: Any) -> None:
            out["F"] = np.array([obj(x) for x in X])

    res = minimize(_P(), GA(pop_size=POP), termination=DefaultSingleObjectiveTermination(n_max_evals=b), seed=int(seed),
                   verbose=False)
    out = _score(problem, res.X)
    out.update(nfev=obj.n_evaluations)
    return out


RUNNERS = {"pipeline": run_pipeline, "ga-full": run_ga_full, "cma": run_cma, "pymoo": run_pymoo,
           "pipeline-noise": run_pipeline_known_noise}


def topology_stopped(rec: dict[str, Any]) -> bool:
    """A pipeline run ended by a rule of :data:`TOPOLOGY_RULES`, read from its stop rules (so that a run recorded
    before a rule joined the list is counted by the list of the report)."""
    rules = rec.get("stop_rules")
    return any(r in TOPOLOGY_RULES for r in rules) if isinstance(rules, list) else bool(rec.get("topology_stop"))


def run_key(rec: dict[str, Any]) -> tuple[str, int, int, str]:
    return (rec["family"], int(rec["dim"]), int(rec["seed"]), rec["method"])


def run_task(task: tuple[str, int, int, str, str]) -> dict[str, Any]:
    """One (family, dim, seed, method, split) run, as a JSON-ready record (errors recorded, not raised)."""
    family, dim, seed, method, split = task
    problem = make_problem(family, dim, seed)
    rec: dict[str, Any] = {
        "family": family, "landscape": problem.landscape, "noise": problem.noise, "kind": problem.kind,
        "noise_tag": problem.noise_tag, "dim": dim, "seed": seed, "split": split, "method": method,
        "budget": budget(dim),
    }
    t0, c0 = time.perf_counter(), time.process_time()
    try:
        rec.update(RUNNERS[method](problem, seed))
    except Exception as exc:  # noqa: BLE001 - one failing run must not stop the suite
        rec["error"] = f"{type(exc).__name__}: {exc}"
        rec["traceback"] = traceback.format_exc(limit=8)
    rec["seconds"] = time.perf_counter() - t0
    rec["cpu_seconds"] = time.process_time() - c0  # this process's CPU time: independent of the machine's load
    return rec


# ---------------------------------------------------------------------------------------------- files


def _git(*args: str) -> str:
    try:
        return subprocess.run(["git", *args], cwd=Path(__file__).resolve().parent, capture_output=True, text=True,
                              timeout=20).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return ""


def session_info() -> dict[str, Any]:
    """Command line, commit (+ dirty flag), UTC date and machine, for the report header."""
    import scipy

    try:
        import tao_opt

        tao = f"{tao_opt.__version__} ({Path(tao_opt.__file__).resolve().parent})"
    except Exception as exc:  # noqa: BLE001
        tao = f"unavailable ({exc})"
    versions = {"python": platform.python_version(), "numpy": np.__version__, "scipy": scipy.__version__, "tao_opt": tao}
    for name in ("cma", "pymoo"):
        try:
            versions[name] = __import__(name).__version__
        except Exception:  # noqa: BLE001
            versions[name] = "unavailable"
    return {
        "command": "python " + shlex.join(sys.argv),
        "commit": _git("rev-parse", "HEAD") or "unknown",
        "dirty": bool(_git("status", "--porcelain", "--untracked-files=no")),
        "date": _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%d %H:%M:%S UTC"),
        "machine": {"platform": platform.platform(), "cpu": cpu_model(), "cpus": os.cpu_count(), **versions},
    }


def load(path: str | Path) -> dict[str, Any]:
    p = Path(path)
    if not p.exists():
        return {"format": FORMAT, "sessions": [], "runs": []}
    data = json.loads(p.read_text())
    if data.get("format") != FORMAT:
        raise ValueError(f"{path}: not a suite result file (format {data.get('format')!r}, expected {FORMAT!r})")
    return data


def save(path: str | Path, data: dict[str, Any]) -> None:
    p = Path(path)
    tmp = p.with_name(p.name + ".tmp")
    tmp.write_text(json.dumps(data, indent=0, sort_keys=True))
    os.replace(tmp, p)


# ---------------------------------------------------------------------------------------------- report


def _median(values: Iterable[float]) -> float | None:
    vals = [v for v in values if v is not None and isinstance(v, (int, float)) and math.isfinite(v)]
    return statistics.median(vals) if vals else None


def _fmt(v: float | None, digits: int = 2) -> str:
    if v is None:
        return "–"
    if v == 0:
        return "0"
    if abs(v) >= 1e4 or abs(v) < 1e-2:
        return f"{v:.{digits - 1}e}"
    return f"{v:.{digits + 1}g}" if abs(v) < 100 else f"{v:.0f}"


def _ratio(a: float, b: float) -> float:
    return max(a, FLOOR) / max(b, FLOOR)


@dataclasses.dataclass
class Cell:
    split: str
    family: str
    dim: int
    kind: str
    noise_tag: str
    tuned: bool
    seeds: int
    loss: dict[str, float | None]
    ratio_ga: float | None
    ratio_cma: float | None
    ratio_pymoo: float | None
    share: float | None
    topo: int
    wrong: int
    n_pipeline: int
    noise_ratio: float | None
    local_ratio: float | None
    errors: int


def cells(runs: list[dict[str, Any]], tuning: Iterable[str]) -> list[Cell]:
    tuning = set(tuning)
    by_cell: dict[tuple[str, str, int], dict[int, dict[str, dict]]] = {}
    for r in runs:
        by_cell.setdefault((r["split"], r["family"], int(r["dim"])), {}).setdefault(int(r["seed"]), {})[r["method"]] = r
    out = []
    for (split, family, dim), seeds in sorted(by_cell.items(), key=lambda kv: (kv[0][0], list(FAMILIES).index(kv[0][1])
                                                                               if kv[0][1] in FAMILIES else 99, kv[0][1], kv[0][2])):
        ok = {s: {m: r for m, r in ms.items() if "error" not in r} for s, ms in seeds.items()}
        errors = sum(1 for ms in seeds.values() for r in ms.values() if "error" in r)
        any_rec = next(iter(next(iter(seeds.values())).values()))
        loss = {m: _median(ms[m]["loss"] for ms in ok.values() if m in ms) for m in METHODS}

        def paired(other: str) -> float | None:
            return _median(_ratio(ms["pipeline"]["loss"], ms[other]["loss"]) for ms in ok.values()
                           if "pipeline" in ms and other in ms)

        pipes = [ms["pipeline"] for ms in ok.values() if "pipeline" in ms]
        ga_median = loss["ga-full"]
        topo = [p for p in pipes if topology_stopped(p)]
        wrong = sum(1 for p in topo if ga_median is not None and p["loss"] > WRONG_FACTOR * max(ga_median, FLOOR))

        def noise_ratio(field: str) -> float | None:
            def truth(p: dict[str, Any]) -> float:
                t = p.get("true_noise_at_best")
                return float(t) if isinstance(t, (int, float)) else float(p.get("true_noise", 0) or 0)
            return _median(p[field] / truth(p) for p in pipes
                           if isinstance(p.get(field), (int, float)) and truth(p) > 0)

        out.append(Cell(
            split=split, family=family, dim=dim, kind=any_rec["kind"], noise_tag=any_rec["noise_tag"],
            tuned=family in tuning, seeds=len(seeds), loss=loss, ratio_ga=paired("ga-full"), ratio_cma=paired("cma"),
            ratio_pymoo=paired("pymoo"), share=_median(p["nfev"] / p["budget"] for p in pipes), topo=len(topo),
            wrong=wrong, n_pipeline=len(pipes), noise_ratio=noise_ratio("noise_level"),
            local_ratio=noise_ratio("noise_local"), errors=errors,
        ))
    return out


def targets(cs: list[Cell]) -> list[tuple[str, list[str], int]]:
    """(target, failing cells, cells checked) for the issue's three targets."""
    t1 = [c for c in cs if c.ratio_ga is not None]
    t2 = [c for c in cs if c.kind == "unimodal" and c.noise_tag == "moderate" and c.share is not None]
    t3 = [c for c in cs if c.kind == "multimodal" and c.n_pipeline]
    name = lambda c: (f"{c.family} N={c.dim}" + ("" if c.split == cs[0].split else f" ({c.split})")  # noqa: E731
                      + (" [tuned]" if c.tuned else ""))
    return [
        ("median per-seed loss ratio pipeline / ga-full <= 1 in every cell",
         [f"{name(c)} ({_fmt(c.ratio_ga)})" for c in t1 if c.ratio_ga > 1], len(t1)),
        ("unimodal moderate-noise cells: pipeline median evaluations <= 0.5 B (and ratio <= 1)",
         [f"{name(c)} (share {_fmt(c.share)}, ratio {_fmt(c.ratio_ga)})" for c in t2
          if c.share > 0.5 or (c.ratio_ga is not None and c.ratio_ga > 1)], len(t2)),
        (f"multimodal cells: topology stops with loss > {WRONG_FACTOR:g}x the ga-full median in at most 1 of 20 runs "
         "(at most n/20 of n)",
         [f"{name(c)} ({c.wrong} of {c.n_pipeline})" for c in t3 if c.wrong > c.n_pipeline / 20], len(t3)),
    ]


def cost_table(runs: list[dict[str, Any]]) -> list[str]:
    lines = ["| method | N | runs | median wall s | max wall s | total wall s | median CPU s | max CPU s | total CPU s |",
             "|---|---|---|---|---|---|---|---|---|"]
    groups: dict[tuple[str, int], list[tuple[float, float]]] = {}
    for r in runs:
        groups.setdefault((r["method"], int(r["dim"])), []).append(
            (float(r.get("seconds", 0.0)), float(r.get("cpu_seconds", float("nan")))))
    order = {m: i for i, m in enumerate(METHODS)}
    for (m, d), pairs in sorted(groups.items(), key=lambda kv: (order.get(kv[0][0], 9), kv[0][1])):
        wall, cpu = [p[0] for p in pairs], [p[1] for p in pairs if math.isfinite(p[1])]
        cpu_text = f"{statistics.median(cpu):.2f} | {max(cpu):.2f} | {sum(cpu):.0f}" if cpu else "– | – | –"
        lines.append(f"| {m} | {d} | {len(pairs)} | {statistics.median(wall):.2f} | {max(wall):.2f} | {sum(wall):.0f} | "
                     f"{cpu_text} |")
    return lines


def report(data: dict[str, Any], session: dict[str, Any], tuning: Iterable[str],
           title: str = "tao-opt stop-rule suite") -> str:
    runs = data["runs"]
    cs = cells(runs, tuning)
    m = session["machine"]
    lines = [
        f"# {title}",
        "",
        f"- command: `{session['command']}`",
        f"- commit: `{session['commit']}`{' (dirty)' if session['dirty'] else ''}",
        f"- date: {session['date']}",
        f"- machine: {m['platform']}{', ' + m['cpu'] if m.get('cpu') else ''}, {m['cpus']} CPUs; python {m['python']}, numpy {m['numpy']}, scipy {m['scipy']}, "
        f"tao_opt {m['tao_opt']}, cma {m['cma']}, pymoo {m['pymoo']}",
        f"- runs: {len(runs)} ({sum(1 for r in runs if 'error' in r)} failed); splits: "
        f"{', '.join(sorted({r['split'] for r in runs}))}; tuning families: {', '.join(sorted(set(tuning)))}",
    ]
    produced = data.get("sessions", [])
    if produced:
        lines += ["- runs produced by:"] + [
            f"  - `{s['command']}` at `{s['commit'][:12]}`{' (dirty)' if s.get('dirty') else ''}, {s['date']}"
            + (f", {s['runs_done']} runs in {s['wall_seconds']:.0f} s wall with {s['workers']} worker(s)"
               if "wall_seconds" in s else "")
            + (f", on {s['machine'].get('cpu', s['machine']['platform'])}"
               if isinstance(s.get("machine"), dict) and "platform" in s["machine"] else "")
            for s in produced]
    lines += ["", "## Targets", ""]
    for target, failing, checked in targets(cs):
        verdict = "met" if not failing else f"**not met in {len(failing)} of {checked} cells**"
        lines.append(f"- {target}: {verdict}" + (": " + "; ".join(failing) if failing else f" ({checked} cells)"))
    lines += [
        "",
        "## Cells",
        "",
        "Loss = f_true(answer) - f* (noise-free), median over seeds. Ratios are medians of per-seed ratios "
        f"(losses floored at {FLOOR:g}). share = pipeline evaluations / B (median). topo = pipeline runs ended by a "
        f"topology verdict ({', '.join(TOPOLOGY_RULES)}); wrong = of those, loss > {WRONG_FACTOR:g}x the ga-full median. "
        "N_L est/true = the last history row's decision noise_level and its noise_local, over the true noise level at "
        "the GA's best point of that row, where the monitor measured (median; noise-free cells have none).",
        "",
        "| family | N | set | kind | noise | seeds | pipeline | ga-full | cma | pymoo | pipe/ga | share | topo | wrong "
        "| pipe/cma | pipe/pymoo | N_L est/true | local/true |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    split_shown = len({c.split for c in cs}) > 1
    for c in cs:
        fam = c.family + (f" ({c.split})" if split_shown else "") + (f" [{c.errors} errors]" if c.errors else "")
        flag = lambda v, lim: f"**{_fmt(v)}**" if v is not None and v > lim else _fmt(v)  # noqa: E731
        lines.append(
            f"| {fam} | {c.dim} | {'tuned' if c.tuned else 'held-out'} | {c.kind} | {c.noise_tag} | {c.seeds} | "
            f"{_fmt(c.loss['pipeline'])} | {_fmt(c.loss['ga-full'])} | {_fmt(c.loss['cma'])} | {_fmt(c.loss['pymoo'])} | "
            f"{flag(c.ratio_ga, 1.0)} | {_fmt(c.share)} | {c.topo}/{c.n_pipeline} | {c.wrong} | "
            f"{_fmt(c.ratio_cma)} | {_fmt(c.ratio_pymoo)} | {_fmt(c.noise_ratio)} | {_fmt(c.local_ratio)} |"
        )
    cma_x = [r for r in runs if r["method"] == "cma" and "loss_xbest" in r]
    if cma_x:
        lines += ["", "pycma's xbest (best evaluated point) instead of xfavorite, median loss per cell: " + ", ".join(
            f"{fam} N={d}: {_fmt(_median(r['loss_xbest'] for r in cma_x if (r['family'], int(r['dim'])) == (fam, d)))}"
            for fam, d in sorted({(r["family"], int(r["dim"])) for r in cma_x}, key=lambda t: (
                list(FAMILIES).index(t[0]) if t[0] in FAMILIES else 99, t[1], t[0])))]
    known = [c for c in cs if c.loss.get("pipeline-noise") is not None]
    if known:
        lines += ["", "## The pipeline told the noise level", "",
                  "`pipeline-noise`: `minimize(..., monitor=TopologyMonitor(noise_level=N_L))` with the true N_L at the optimum, as a user who "
                  "knows the solver's noise near a converged design. Ratios: medians of per-seed ratios; share = its "
                  "evaluations / B (median); topo = its runs stopped by a topology rule.", "",
                  "| family | N | pipeline-noise | ga-full | pipe-noise/ga | share | topo |", "|---|---|---|---|---|---|---|"]
        by_cell: dict[tuple[str, str, int, str], dict[int, dict[str, Any]]] = {}  # the runs indexed once
        for r in runs:
            if r["method"] in ("pipeline-noise", "ga-full") and "error" not in r:
                by_cell.setdefault((r["method"], r["family"], int(r["dim"]), r["split"]), {})[int(r["seed"])] = r
        for c in known:
            seeds = by_cell.get(("pipeline-noise", c.family, c.dim, c.split), {})
            ga = by_cell.get(("ga-full", c.family, c.dim, c.split), {})
            ratio = _median(_ratio(seeds[s]["loss"], ga[s]["loss"]) for s in seeds if s in ga)
            share = _median(seeds[s]["nfev"] / seeds[s]["budget"] for s in seeds)
            topo = sum(1 for r in seeds.values() if topology_stopped(r))
            lines.append(f"| {c.family} | {c.dim} | {_fmt(c.loss['pipeline-noise'])} | {_fmt(c.loss['ga-full'])} | "
                         f"{_fmt(ratio)} | {_fmt(share)} | {topo}/{len(seeds)} |")
    rules: dict[str, int] = {}
    for r in runs:
        if r["method"] == "pipeline" and "error" not in r:
            key = " + ".join(r.get("stop_rules") or ["(none)"])
            rules[key] = rules.get(key, 0) + 1
    if rules:
        lines += ["", "Pipeline stop rules (runs): " + "; ".join(f"{k}: {v}" for k, v in sorted(rules.items()))]
    phases: dict[str, int] = {}
    for r in runs:
        if r["method"] == "pipeline" and isinstance(r.get("phases"), list):
            names = [str(p.get("name", p.get("stage", "?"))) if isinstance(p, dict) else str(p)[:30] for p in r["phases"]]
            phases[" -> ".join(names) or "(none)"] = phases.get(" -> ".join(names) or "(none)", 0) + 1
    if phases:
        lines += ["", "Pipeline phases (runs): " + "; ".join(f"{k}: {v}" for k, v in sorted(phases.items()))]
    mismatch = sum(1 for r in runs if r["method"] == "pipeline" and "nfev_reported" in r and r["nfev_reported"] != r["nfev"])
    if mismatch:
        lines += ["", f"In {mismatch} pipeline runs the reported evaluation count differs from the objective's own call "
                      "count (the share above uses the call count)."]
    errors = [r for r in runs if "error" in r]
    if errors:
        lines += ["", "## Failed runs", ""] + [
            f"- {r['method']} {r['family']} N={r['dim']} seed {r['seed']}: {r['error']}" for r in errors[:30]]
    lines += ["", "## Cost per run (seconds; wall depends on the machine's load, CPU is the run's own process time)", ""]
    lines += cost_table(runs) + [""]
    return "\n".join(lines)


# ---------------------------------------------------------------------------------------------- CLI


def _families(text: str) -> list[str]:
    if text == "all":
        return list(FAMILIES)
    if text == "tuning":
        return list(TUNING_FAMILIES)
    if text == "held-out":
        return [f for f in FAMILIES if f not in TUNING_FAMILIES]
    if text == "unseen":
        return list(UNSEEN_FAMILIES)
    if text == "unseen2":
        return list(SECOND_UNSEEN_FAMILIES)
    if text == "frozen":
        return list(FROZEN_FAMILIES)
    names = [t.strip() for t in text.split(",") if t.strip()]
    unknown = [n for n in names if n not in KNOWN_FAMILIES]
    if unknown:
        raise SystemExit(f"--families: unknown {unknown}; choose from {list(FAMILIES)}, 'all', 'tuning', 'held-out', "
                         f"'unseen' ({list(UNSEEN_FAMILIES)}), 'unseen2' ({list(SECOND_UNSEEN_FAMILIES)}), 'frozen' ({list(FROZEN_FAMILIES)}), or, for tuning only, {list(OFF_SUITE_FAMILIES)}")
    return names


def _expected_cost(task: tuple[str, int, int, str, str]) -> float:
    _, dim, _, method, _ = task
    return (20.0 if method == "pipeline" else 1.0) * dim


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--families", default="all", help="comma list, 'all', 'tuning', 'held-out', 'unseen', 'unseen2' or 'frozen'")
    ap.add_argument("--dims", default=",".join(map(str, DIMS)))
    ap.add_argument("--split", choices=sorted(SPLITS), default="tune")
    ap.add_argument("--seeds", type=int, default=20, help="the first K seeds of the split")
    ap.add_argument("--methods", default=",".join(DEFAULT_METHODS),
                    help=f"comma list of {', '.join(METHODS)} (default: {', '.join(DEFAULT_METHODS)})")
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--out", default=None,
                    help="results file (default suite-results.json); with --collect, the merged results are written here")
    ap.add_argument("--markdown", default=None, help="write the report here")
    ap.add_argument("--collect", nargs="+", default=None, help="merge these result files and report without running")
    ap.add_argument("--tuning-families", default=",".join(TUNING_FAMILIES),
                    help="families marked 'tuned' in the report (default: the module's TUNING_FAMILIES)")
    ap.add_argument("--tasks", help="a JSON list of [family, dim, seed]: run only those of the selected runs "
                    "(a rerun of the runs a change can reach)")
    ap.add_argument("--title", default="tao-opt stop-rule suite", help="the report's title")
    args = ap.parse_args(argv)
    tuning = _families(args.tuning_families)
    session = session_info()

    if args.collect:
        merged: dict[tuple, dict] = {}
        sessions: list[dict] = []
        for path in args.collect:
            d = load(path)
            # a file collected again, or a run file already merged in, brings its sessions once
            for s in d.get("sessions", []):
                if s not in sessions:
                    sessions.append(s)
            for r in d["runs"]:
                merged[run_key(r) + (r["split"],)] = r
        data = {"format": FORMAT, "sessions": sessions, "runs": list(merged.values())}
        if args.out:
            save(args.out, data)
            print(f"merged results written to {args.out}", file=sys.stderr)
    else:
        args.out = args.out or "suite-results.json"
        methods = [m.strip() for m in args.methods.split(",") if m.strip()]
        bad = [m for m in methods if m not in METHODS]
        if bad:
            raise SystemExit(f"--methods: unknown {bad}; choose from {list(METHODS)}")
        if not 1 <= args.seeds <= len(SPLITS[args.split]):
            raise SystemExit(f"--seeds must be 1..{len(SPLITS[args.split])}, got {args.seeds}")
        dims = [int(d) for d in args.dims.split(",") if d.strip()]
        seeds = SPLITS[args.split][: args.seeds]
        data = load(args.out)
        data["sessions"].append(session)
        done = {run_key(r) for r in data["runs"]}
        tasks = [(f, d, s, m, args.split) for f in _families(args.families) for d in dims for s in seeds for m in methods
                 if (f, d, s, m) not in done]
        if args.tasks:  # only the listed (family, dim, seed) runs among those
            listed = {(str(f), int(d), int(s)) for f, d, s in json.loads(Path(args.tasks).read_text())}
            tasks = [t for t in tasks if t[:3] in listed]
        # seed by seed (an interrupted run leaves whole seeds), the longest runs first within a seed (a balanced pool)
        tasks.sort(key=lambda t: (seeds.index(t[2]), -_expected_cost(t)))
        print(f"{len(tasks)} runs to do ({len(done)} already in {args.out}), {args.workers} worker(s)", file=sys.stderr)
        save(args.out, data)
        t0 = time.perf_counter()
        pool = multiprocessing.get_context("fork").Pool(args.workers) if args.workers > 1 else None
        try:
            results = pool.imap_unordered(run_task, tasks) if pool else map(run_task, tasks)
            for i, rec in enumerate(results, 1):
                rec["commit"] = session["commit"][:12]
                data["runs"].append(rec)
                save(args.out, data)
                status = rec.get("error", f"loss {rec['loss']:.3g}, {rec['nfev']} evals")
                print(f"[{i}/{len(tasks)} {time.perf_counter() - t0:7.0f}s] {rec['method']:8s} {rec['family']} "
                      f"N={rec['dim']} seed {rec['seed']}: {rec['seconds']:.2f}s, {status}", file=sys.stderr)
                session.update(runs_done=i, wall_seconds=time.perf_counter() - t0, workers=args.workers)
            save(args.out, data)
        finally:
            if pool:
                pool.terminate()
                pool.join()
    text = report(data, session, tuning, args.title)
    if args.markdown:
        Path(args.markdown).write_text(text)
        print(f"report written to {args.markdown}", file=sys.stderr)
    else:
        print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
