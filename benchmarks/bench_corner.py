"""A maximum at a corner of the box: the pipeline against the same GA run to the budget.

``f(x) = x0 + 0.5 x1 - 0.2 x1^2`` on [-1, 1]^2 has its maximum 1.3 at the corner (1, 1) (the
unconstrained maximum in x1 lies at 1.25, outside the box). Each seed runs
``tao_opt.maximize`` (the pipeline, ``expand_bounds`` off) and the same GA with
``stop_rules=[MaxEvaluations(B)], follow_up=False``; the score is the noise-free loss
``1.3 - f(x)`` of each answer. Noise models: none, additive ``sigma Z``; modes:
generational, steady-state. Design record 0017 gives the figures before its change.

    python benchmarks/bench_corner.py --seeds 10 --markdown docs/benchmarks/corner.md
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

BOX = [(-1.0, 1.0), (-1.0, 1.0)]
FLOOR = 1e-12  # losses below this count as this (ratios of exact answers)


def truth(x: np.ndarray) -> float:
    return float(x[0] + 0.5 * x[1] - 0.2 * x[1] ** 2)


def objective(noise: float, seed: int):
    rng = np.random.default_rng(seed + 99)
    return lambda x: truth(x) + noise * float(rng.standard_normal())


def run_case(noise: float, mode: str, seeds: range, budget: int) -> dict:
    rows = []
    for seed in seeds:
        p = tao_opt.maximize(objective(noise, seed), BOX, max_evaluations=budget, seed=seed, mode=mode, progress=False)
        g = tao_opt.maximize(objective(noise, seed), BOX, max_evaluations=budget, seed=seed, mode=mode, progress=False,
                             stop_rules=[MaxEvaluations(budget)], follow_up=False)
        rows.append((p.nfev, 1.3 - truth(p.x), 1.3 - truth(g.x), p.stop_reasons[0].rule))
        print(f"  noise {noise:g} {mode} seed {seed}: {p.nfev} evaluations, loss {rows[-1][1]:.2g} "
              f"(GA at B {rows[-1][2]:.2g}); {[r.rule for r in p.stop_reasons]}", file=sys.stderr, flush=True)
    ratios = [max(r[1], FLOOR) / max(r[2], FLOOR) for r in rows]
    return {
        "nfev": statistics.median(r[0] for r in rows),
        "loss": statistics.median(r[1] for r in rows),
        "max_loss": max(r[1] for r in rows),
        "ga_loss": statistics.median(r[2] for r in rows),
        "ratio": statistics.median(ratios),
        "worse": sum(r[1] > 10 * max(r[2], FLOOR) for r in rows),
        "first_rules": sorted({r[3] for r in rows}),
    }


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seeds", type=int, default=10, help="seeds 1..S (default 10)")
    ap.add_argument("--budget", type=int, default=2000, help="B, evaluations per run (default 2000)")
    ap.add_argument("--noise", default="0,0.01", help="comma-separated additive noise levels sigma (default 0,0.01)")
    ap.add_argument("--modes", default="generational,steady-state", help="comma-separated GA modes")
    ap.add_argument("--markdown", help="write the report here")
    args = ap.parse_args(argv)
    commit = git_info()
    table = Table(["noise sigma", "mode", "median evaluations", "median loss", "max loss", "GA at B: median loss",
                   "median loss ratio", "runs > 10x worse", "first reasons"])
    for noise in (float(v) for v in args.noise.split(",")):
        for mode in args.modes.split(","):
            c = run_case(noise, mode, range(1, args.seeds + 1), args.budget)
            table.rows.append([f"{noise:g}", mode, f"{c['nfev']:g}", f"{c['loss']:.2g}", f"{c['max_loss']:.2g}",
                               f"{c['ga_loss']:.2g}", f"{c['ratio']:.3g}", f"{c['worse']} of {args.seeds}",
                               ", ".join(c["first_rules"])])
    print(table.to_markdown())
    if args.markdown:
        write_markdown(args.markdown, "Corner optimum: pipeline against the same GA at B",
                       [("Results", [f"Seeds 1..{args.seeds}, B = {args.budget}; loss = 1.3 - f(answer), noise-free. "
                                     "Ratio: median over seeds of pipeline loss / GA-at-B loss (losses below "
                                     f"{FLOOR:g} count as {FLOOR:g}).", table])],
                       sys.argv, commit=commit)


if __name__ == "__main__":
    main()
