"""What a valley-following local stage could give, and why no verdict hands over to one yet.

Design record 0020. On the curved and ill-conditioned valleys (``rosenbrock-lognormal``,
``ellipsoid-linear``) the pipeline runs to the budget: its local stage, the gradient ascent,
sees the valley's walls, and its verdicts need the data to fit one quadratic basin. This script
measures, on the tuning families and tuning seeds (100..), a covariance-adapting local search
started from the GA's elite (a small (mu/mu_w, lambda)-CMA-ES written here from the standard
update equations; Hansen, "The CMA Evolution Strategy: A Tutorial", 2016, section 3) in two
settings:

* **oracle-timed**: the suite's GA (its ``ga-full`` run) to ``f0 B``, then the local search
  for ``f1 B`` from the best point, its covariance and step size from the ``2 (N + 1)`` best
  points (normalised units). Its answer is the search's mean. No rule decides when: this is the
  best such a stage could do at ``(f0 + f1) B``, the figure the issue's "at most 0.5 B" needs.
* **relaxed verdict**: the monitored GA stops at the first generation where 1 to 5 interior
  maxima persist with the same count for 2 generations, with a locally measured N_L, an interior
  best point and a best value that improved by at most N_L over the window: the few-maxima rule
  without its one-basin fit (``basin_fits``), the condition a valley cannot meet. Then one local
  search from each persistent maximum (the monitor's advice starts), ``0.25 B`` in all, and the
  answer is the search mean with the best mean of 4 repeats. A second variant drops the stall
  test too (the count alone, stable for 2 generations).
* **agreement**: the second variant, with at least 3 starts (the persistent maxima, then the
  elite points farthest from the starts so far), and an ending only when the searches agree:
  the 4-repeat means of their final means lie within 2 N_L of each other (one basin, or equal
  maxima). Otherwise the run goes back to the GA, which goes on to B (the searches' evaluations
  counted in B).

Each cell gives the median over seeds of the per-seed noise-free loss ratio against the same GA
at B, the median share of B spent, and the runs more than 10 times worse than the GA at B.

    python benchmarks/bench_valley_stage.py --dims 2,5 --seeds 12 --workers 2 --markdown docs/benchmarks/valley-stage.md
"""

from __future__ import annotations

import argparse
import statistics
import sys
from multiprocessing import Pool
from pathlib import Path
from typing import Any, Callable

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_suite import STREAMS, run_ga_full  # noqa: E402
from report import Table, git_info, write_markdown  # noqa: E402
from suite_families import TUNING_FAMILIES, Objective, budget, make_problem  # noqa: E402

F0, F1 = 0.2, 0.3  # oracle-timed: the GA to F0 B, then the local search for F1 B
LOCAL_SHARE = 0.25  # relaxed verdict: the local searches' budget, in B
REPEATS = 4  # evaluations of each search mean to choose among the starts
FLOOR = 1e-12  # losses below this count as this in the ratios


def local_cma(
    fun: Callable[[np.ndarray], float],
    mean: np.ndarray,
    cov: np.ndarray,
    sigma: float,
    max_evaluations: int,
    rng: np.random.Generator,
) -> np.ndarray:
    """Minimise ``fun`` on [0, 1]^N from ``mean`` with covariance ``sigma^2 cov``; returns the final mean.

    Default population ``4 + floor(3 ln N)``, log-linear weights on the best half, cumulative
    step-size adaptation, rank-one and rank-mu covariance updates (the tutorial's defaults).
    Samples are clipped to the box and the clipped step is used in the updates.
    """
    n = mean.size
    lam = 4 + int(3 * np.log(n))
    mu = lam // 2
    w = np.log(mu + 0.5) - np.log(np.arange(1, mu + 1))
    w /= w.sum()
    mueff = 1.0 / float(np.sum(w**2))
    cs = (mueff + 2) / (n + mueff + 5)
    ds = 1 + 2 * max(0.0, np.sqrt((mueff - 1) / (n + 1)) - 1) + cs
    cc = (4 + mueff / n) / (n + 4 + 2 * mueff / n)
    c1 = 2 / ((n + 1.3) ** 2 + mueff)
    cmu = min(1 - c1, 2 * (mueff - 2 + 1 / mueff) / ((n + 2) ** 2 + mueff))
    chi_n = np.sqrt(n) * (1 - 1 / (4 * n) + 1 / (21 * n * n))
    m, C = mean.astype(float).copy(), cov.astype(float).copy()
    ps, pc = np.zeros(n), np.zeros(n)
    used = g = 0
    while used + lam <= max_evaluations:
        vals, B = np.linalg.eigh(C)
        D = np.sqrt(np.maximum(vals, 1e-20))
        X = np.clip(m + sigma * (rng.standard_normal((lam, n)) * D) @ B.T, 0.0, 1.0)
        Y = (X - m) / sigma
        f = np.array([fun(x) for x in X])
        used, g = used + lam, g + 1
        sel = np.argsort(f)[:mu]
        yw = w @ Y[sel]
        m = m + sigma * yw
        ps = (1 - cs) * ps + np.sqrt(cs * (2 - cs) * mueff) * (B @ ((B.T @ yw) / D))
        hs = float(np.linalg.norm(ps) / np.sqrt(1 - (1 - cs) ** (2 * g)) / chi_n < 1.4 + 2 / (n + 1))
        pc = (1 - cc) * pc + hs * np.sqrt(cc * (2 - cc) * mueff) * yw
        C = (1 - c1 - cmu) * C + c1 * (np.outer(pc, pc) + (1 - hs) * cc * (2 - cc) * C) + cmu * (Y[sel].T * w) @ Y[sel]
        sigma *= float(np.exp(cs / ds * (np.linalg.norm(ps) / chi_n - 1)))
    return m


def _from_elite(U: np.ndarray, y: np.ndarray, start: np.ndarray, n: int) -> tuple[np.ndarray, float]:
    """Covariance shape and step size from the 2 (N + 1) best points nearest ``start``."""
    top = U[np.argsort(y)[: max(len(y) // 4, 2 * (n + 1))]]
    near = top[np.argsort(np.linalg.norm(top - start, axis=1))[: 2 * (n + 1)]]
    C = np.cov(near.T) + 1e-12 * np.eye(n)
    sigma = float(np.sqrt(np.trace(C) / n))
    return C / sigma**2, sigma


def _relaxed_fires(rows: list[dict[str, Any]], n: int, stall: bool, k: int = 2) -> bool:
    from tao_opt.stopping.rows import local_noise_known

    if len(rows) < k + 1:
        return False
    counts = []
    for r in rows[-k:]:
        if (r.get("n_points") or 0) < 5 * (n + 1) or r.get("noise_level") is None or not local_noise_known(r):
            return False
        c = r.get("persistent_exact")
        if c is None or not 1 <= c <= 5 or not r.get("best_is_interior"):
            return False
        counts.append(c)
    b0, b1 = rows[-1 - k].get("best_value"), rows[-1].get("best_value")
    if not stall:
        return len(set(counts)) == 1
    return len(set(counts)) == 1 and b0 is not None and b1 is not None and b0 - b1 <= rows[-1]["noise_level"]


def run_task(task: tuple[str, int, int]) -> dict[str, Any]:
    family, n, seed = task
    p = make_problem(family, n, seed)
    b = budget(n)
    lo, hi = p.lower, p.upper
    snap: dict[str, Any] = {}

    def mark(opt: Any) -> None:
        if "U" not in snap and opt.n_evaluations >= F0 * b:
            X, y = (np.array(a) for a in opt.archive.points())
            snap.update(U=(X - lo) / (hi - lo), y=y, best=(np.asarray(opt.best.x) - lo) / (hi - lo))
        if "half" not in snap and opt.n_evaluations >= 0.5 * b:
            snap["half"] = p.loss(opt.best.x)

    ga_b = run_ga_full(p, seed, on_generation=mark)["loss"]
    obj = Objective(p, STREAMS["pipeline"])
    f = lambda u: obj(lo + u * (hi - lo))  # noqa: E731
    C, s = _from_elite(snap["U"], snap["y"], snap["best"], n)
    m = local_cma(f, snap["best"], C, s, int(F1 * b), np.random.default_rng([seed, 11]))
    oracle = p.loss(lo + m * (hi - lo))

    out = {"family": family, "n": n, "seed": seed, "ga_b": ga_b, "ga_half": snap.get("half", ga_b), "oracle": oracle}
    for tag, stall, agree in (("stall", True, False), ("nostall", False, False), ("agree", False, True)):
        loss, share, fired = _relaxed(p, seed, stall, agree)
        out.update({f"{tag}_loss": loss, f"{tag}_share": share, f"{tag}_fired": fired})
    return out


def _farthest(U: np.ndarray, y: np.ndarray, starts: list[np.ndarray], n: int, m: int) -> list[np.ndarray]:
    """``starts`` filled up to ``m`` with the elite points farthest from the starts so far."""
    top = U[np.argsort(y)[: max(len(y) // 4, 2 * (n + 1))]]
    out = list(starts)
    while len(out) < m:
        d = np.min(np.linalg.norm(top[:, None, :] - np.array(out)[None], axis=2), axis=1)
        out.append(top[int(np.argmax(d))])
    return out


def _relaxed(p: Any, seed: int, stall: bool, agree: bool = False) -> tuple[float, float, bool]:
    """The monitored GA to the relaxed verdict, then one local search from each start: (loss, share, fired)."""
    import tao_opt
    from tao_opt.stopping import MaxEvaluations

    n, b = p.dim, budget(p.dim)
    lo, hi = p.lower, p.upper
    obj = Objective(p, STREAMS["pipeline"])  # the pipeline's noise stream
    opt = tao_opt.TAOptimizer(p.bounds, seed=seed, maximize=False, stop_rules=[MaxEvaluations(b)])
    fired, nh = False, 0
    while not opt.stop():
        cands = opt.ask()
        if not cands:
            break
        for c in cands:
            opt.tell(c, obj(c.x))
        if len(opt.history) > nh:
            nh = len(opt.history)
            if _relaxed_fires(opt.history, n, stall):
                fired = True
                break
    if not fired:
        return p.loss(opt.best.x), opt.n_evaluations / b, False
    X, y = (np.array(a) for a in opt.archive.points())
    U = (X - lo) / (hi - lo)
    adv = opt.monitor.last_advice
    pts = adv.start_points if adv is not None and adv.start_points is not None and len(adv.start_points) else None
    starts = [(np.asarray(x) - lo) / (hi - lo) for x in (pts if pts is not None else [opt.best.x])][:5]
    if agree:
        starts = _farthest(U, y, starts, n, max(3, len(starts)))
    per = int(LOCAL_SHARE * b / len(starts))
    rng = np.random.default_rng([seed, 5])
    g = lambda u: obj(lo + u * (hi - lo))  # noqa: E731
    means = []
    for st in starts:
        C, s = _from_elite(U, y, st, n)
        means.append(local_cma(g, st, C, s, per, rng))
    scores = [float(np.mean([g(mm) for _ in range(REPEATS)])) for mm in means]
    best = means[int(np.argmin(scores))]
    if agree and max(scores) - min(scores) > 2.0 * float(opt.history[-1]["noise_level"]):
        # the searches disagree: back to the GA, to B in all (the searches' evaluations counted)
        while obj.n_evaluations < b and not opt.stop():
            for c in opt.ask():
                if obj.n_evaluations >= b:
                    break
                opt.tell(c, obj(c.x))
        return p.loss(opt.best.x), obj.n_evaluations / b, False
    return p.loss(lo + best * (hi - lo)), obj.n_evaluations / b, True


def _ratio(a: float, b: float) -> float:
    return max(a, FLOOR) / max(b, FLOOR)


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--families", default=",".join(TUNING_FAMILIES), help="comma-separated suite families")
    ap.add_argument("--dims", default="2,5", help="comma-separated N (default 2,5)")
    ap.add_argument("--seeds", type=int, default=12, help="tuning seeds 100..100+S-1 (default 12)")
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--markdown", help="write the report here")
    args = ap.parse_args(argv)
    commit = git_info()
    families = args.families.split(",")
    dims = [int(v) for v in args.dims.split(",")]
    tasks = [(fam, n, s) for fam in families for n in dims for s in range(100, 100 + args.seeds)]
    with Pool(args.workers) as pool:
        runs = pool.map(run_task, tasks, chunksize=1)
    table = Table(
        [
            "family",
            "N",
            "GA at 0.5 B",
            f"oracle: GA {F0:g} B + local {F1:g} B",
            "> 10x",
            "relaxed verdict + local",
            "share",
            "fired",
            "> 10x",
            "without the stall test",
            "share",
            "fired",
            "> 10x",
            "agreement",
            "share",
            "ended",
            "> 10x",
        ]
    )
    for fam in families:
        for n in dims:
            rs = [r for r in runs if r["family"] == fam and r["n"] == n]
            med = statistics.median(r["ga_b"] for r in rs)
            table.rows.append(
                [
                    fam,
                    n,
                    f"{statistics.median(_ratio(r['ga_half'], r['ga_b']) for r in rs):.3g}",
                    f"{statistics.median(_ratio(r['oracle'], r['ga_b']) for r in rs):.3g}",
                    f"{sum(r['oracle'] > 10 * med for r in rs)}/{len(rs)}",
                    *(
                        cell
                        for t in ("stall", "nostall", "agree")
                        for cell in (
                            f"{statistics.median(_ratio(r[t + '_loss'], r['ga_b']) for r in rs):.3g}",
                            f"{statistics.median(r[t + '_share'] for r in rs):.3g}",
                            f"{sum(r[t + '_fired'] for r in rs)}/{len(rs)}",
                            f"{sum(r[t + '_fired'] and r[t + '_loss'] > 10 * med for r in rs)}/{len(rs)}",
                        )
                    ),
                ]
            )
    print(table.to_markdown())
    if args.markdown:
        note = (
            f"Tuning seeds 100..{99 + args.seeds}, B = 250 (N + 1). Ratios: median over seeds of the per-seed "
            f"noise-free loss ratio against the same GA at B (losses below {FLOOR:g} count as {FLOOR:g}). "
            "'> 10x': runs whose loss exceeds 10 times the cell's GA-at-B median (for the relaxed verdict, "
            "of the runs it stopped). 'share': evaluations / B, median (1 when the rule never fired)."
        )
        write_markdown(
            args.markdown,
            "A valley-following local stage: oracle-timed, and after a relaxed verdict",
            [("Results", [note, table])],
            sys.argv,
            commit=commit,
        )


if __name__ == "__main__":
    main()
