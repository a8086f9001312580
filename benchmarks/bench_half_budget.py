"""What a stop at a fraction of the budget would leave: the GA's own answer and pycma's at that budget.

For one suite family (``suite_families``; tuning families only when tuning), each seed runs the
suite's GA (``TAOptimizer`` without the monitor, the suite's ``ga-full`` run) to B = 250 (N + 1)
and records the noise-free loss of its best point when it has spent each fraction of B; pycma
(``xfavorite``, the suite's settings) runs with ``maxfevals`` = each fraction of B. The figure is
the median over seeds of the per-seed loss ratio against the same GA at B: what a stop at that
fraction must beat for the issue's "ratio at most 1".

    python benchmarks/bench_half_budget.py --family rosenbrock-lognormal --dims 2,5 --markdown docs/benchmarks/half-budget.md
"""

from __future__ import annotations

import argparse
import statistics
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_suite import run_cma, run_ga_full  # noqa: E402
from report import Table, git_info, write_markdown  # noqa: E402
from suite_families import TUNING_FAMILIES, budget, make_problem  # noqa: E402

FRACTIONS = (0.25, 0.5, 0.75, 1.0)
FLOOR = 1e-12  # losses below this count as this in the ratios


def ga_losses(problem, seed: int) -> dict[float, float]:
    """The suite's GA to B (its ``ga-full`` run): the loss of its best point at each fraction of B."""
    b = budget(problem.dim)
    marks: dict[float, float] = {}

    def mark(opt) -> None:
        for f in FRACTIONS:
            if f not in marks and opt.n_evaluations >= f * b:
                marks[f] = problem.loss(opt.best.x)

    final = run_ga_full(problem, seed, on_generation=mark)["loss"]
    return {f: marks.get(f, final) for f in FRACTIONS}


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--family", default="rosenbrock-lognormal", help="a suite family (default rosenbrock-lognormal)")
    ap.add_argument("--dims", default="2,5", help="comma-separated N (default 2,5)")
    ap.add_argument("--seeds", type=int, default=12, help="tuning seeds 100..100+S-1 (default 12)")
    ap.add_argument("--markdown", help="write the report here")
    args = ap.parse_args(argv)
    if args.family not in TUNING_FAMILIES:
        print(f"note: {args.family} is not a tuning family ({', '.join(TUNING_FAMILIES)})", file=sys.stderr)
    commit = git_info()
    table = Table(["N", "method", *[f"{f:g} B" for f in FRACTIONS]])
    for n in (int(v) for v in args.dims.split(",")):
        ga, cm = [], []
        for seed in range(100, 100 + args.seeds):
            p = make_problem(args.family, n, seed)
            ga.append(ga_losses(p, seed))
            cm.append({f: run_cma(p, seed, maxfevals=int(f * budget(n)))["loss"] for f in FRACTIONS})
            print(f"  N={n} seed {seed}: GA at B {ga[-1][1.0]:.3g}, GA at 0.5 B {ga[-1][0.5]:.3g}, "
                  f"pycma at 0.5 B {cm[-1][0.5]:.3g}", file=sys.stderr, flush=True)

        def ratio(rows: list[dict[float, float]], f: float) -> str:
            return f"{statistics.median(max(r[f], FLOOR) / max(g[1.0], FLOOR) for r, g in zip(rows, ga)):.3g}"

        table.rows.append([n, "the GA's best point", *[ratio(ga, f) for f in FRACTIONS]])
        table.rows.append([n, "pycma (maxfevals = fraction x B)", *[ratio(cm, f) for f in FRACTIONS]])
    print(table.to_markdown())
    if args.markdown:
        write_markdown(args.markdown, f"What a stop at a fraction of B would leave: {args.family}",
                       [("Results", [f"Tuning seeds 100..{99 + args.seeds}, B = 250 (N + 1). Cells: median over "
                                     "seeds of the per-seed noise-free loss ratio against the same GA at B "
                                     f"(losses below {FLOOR:g} count as {FLOOR:g}).", table])],
                       sys.argv, commit=commit)


if __name__ == "__main__":
    main()
