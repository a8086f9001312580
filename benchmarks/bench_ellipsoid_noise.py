"""A rotated, ill-conditioned ellipsoid with additive noise, outside the suite: the pipeline against the same GA at B.

``f(x) = (x - x*)^T H (x - x*) + sigma Z`` (minimised) on [-5, 5]^N, with ``H = Q diag(1 .. cond) Q^T``
(eigenvalues spaced logarithmically, Q a random rotation) and x* drawn in [-4, 4]^N, both from the seed.
No family of the suite (``benchmarks/suite_families.py``) has this pair: its ellipsoid's noise grows
with the distance from the optimum and vanishes there, while here the noise is the same everywhere,
so the gradient stage's steps across the narrow valley gain less than the noise. Each seed runs
``tao_opt.minimize`` (the pipeline) and the same GA to the budget (``stop_rules=[MaxEvaluations(B)],
follow_up=False``); the score is the noise-free loss ``(x - x*)^T H (x - x*)`` of each answer.
Design record 0022 gives the figures before and after the quadratic model's point.

    python benchmarks/bench_ellipsoid_noise.py --seeds 20 --markdown docs/benchmarks/ellipsoid-noise.md
"""

from __future__ import annotations

import argparse
import statistics
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

import tao_opt  # noqa: E402
from report import Table, git_info, write_markdown  # noqa: E402
from tao_opt.stopping import MaxEvaluations  # noqa: E402

FLOOR = 1e-12  # losses below this count as this (ratios of exact answers)


def problem(n: int, cond: float, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """The Hessian H and the optimum x* of seed ``seed``."""
    rng = np.random.default_rng(1000 + seed)
    q, _ = np.linalg.qr(rng.standard_normal((n, n)))
    return q @ np.diag(np.logspace(0, np.log10(cond), n)) @ q.T, rng.uniform(-4, 4, n)


def run_case(n: int, cond: float, sigma: float, seeds: range, per_dim: int) -> dict:
    budget = per_dim * (n + 1)
    rows = []
    for seed in seeds:
        h, xs = problem(n, cond, seed)

        def loss(x: np.ndarray) -> float:
            d = np.asarray(x, dtype=float) - xs
            return float(d @ h @ d)

        def objective():
            rng = np.random.default_rng(seed)
            return lambda x: loss(x) + sigma * float(rng.standard_normal())

        box = [(-5.0, 5.0)] * n
        p = tao_opt.minimize(objective(), box, max_evaluations=budget, seed=seed, progress=False)
        g = tao_opt.minimize(objective(), box, max_evaluations=budget, seed=seed, progress=False,
                             stop_rules=[MaxEvaluations(budget)], follow_up=False)
        rows.append((p.nfev, loss(p.x), loss(g.x), p.stop_reasons[0].rule))
        print(f"  N {n} seed {seed}: {p.nfev} evaluations, loss {rows[-1][1]:.3g} (GA at B {rows[-1][2]:.3g}); "
              f"{[r.rule for r in p.stop_reasons]}", file=sys.stderr, flush=True)
    ratios = [max(r[1], FLOOR) / max(r[2], FLOOR) for r in rows]
    return {
        "budget": budget,
        "share": statistics.median(r[0] / budget for r in rows),
        "loss": statistics.median(r[1] for r in rows),
        "ga_loss": statistics.median(r[2] for r in rows),
        "ratio": statistics.median(ratios),
        "worse2": sum(x > 2 for x in ratios),
        "worse10": sum(x > 10 for x in ratios),
        "topo": sum(r[3] != "max-evaluations" for r in rows),
    }


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seeds", type=int, default=20, help="seeds 0..S-1 (default 20)")
    ap.add_argument("--dims", default="3,5", help="comma-separated N (default 3,5)")
    ap.add_argument("--cond", type=float, default=100.0, help="condition number of H (default 100)")
    ap.add_argument("--sigma", type=float, default=0.5, help="sd of the additive noise (default 0.5)")
    ap.add_argument("--per-dim", type=int, default=150, help="B = per_dim (N + 1) (default 150)")
    ap.add_argument("--markdown", help="write the report here")
    args = ap.parse_args(argv)
    commit = git_info()
    table = Table(["N", "B", "median share of B", "stopped by a rule before B", "median loss", "GA at B: median loss",
                   "median loss ratio", "runs > 2x worse", "runs > 10x worse"])
    for n in (int(v) for v in args.dims.split(",")):
        c = run_case(n, args.cond, args.sigma, range(args.seeds), args.per_dim)
        table.rows.append([n, c["budget"], f"{c['share']:.3g}", f"{c['topo']} of {args.seeds}", f"{c['loss']:.3g}",
                           f"{c['ga_loss']:.3g}", f"{c['ratio']:.3g}", f"{c['worse2']} of {args.seeds}",
                           f"{c['worse10']} of {args.seeds}"])
    print(table.to_markdown())
    if args.markdown:
        write_markdown(args.markdown, "Rotated ellipsoid with additive noise: pipeline against the same GA at B",
                       [("Results", [f"Seeds 0..{args.seeds - 1}; condition {args.cond:g}, noise sd {args.sigma:g}, "
                                     f"B = {args.per_dim} (N + 1). Loss = (x - x*)^T H (x - x*) of the answer, "
                                     "noise-free. Ratio: median over seeds of pipeline loss / GA-at-B loss (losses "
                                     f"below {FLOOR:g} count as {FLOOR:g}).", table])],
                       sys.argv, commit=commit)


if __name__ == "__main__":
    main()
