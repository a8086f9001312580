"""What a stop at a fraction of the budget would leave: the GA's own answer and pycma's at that budget.

For each suite family asked for (``suite_families``), each seed runs the
suite's GA (``TAOptimizer`` without the monitor, the suite's ``ga-full`` run) to B = 250 (N + 1)
and records the noise-free loss of its best point when it has spent each fraction of B; pycma
(``xfavorite``, the suite's settings) runs with ``maxfevals`` = each fraction of B. The figure is
the median over seeds of the per-seed loss ratio against the same GA at B: what a stop at that
fraction must beat for the issue's "ratio at most 1". A ratio above 1 at 0.5 B means that no stop
rule that keeps the GA's answer can meet "at most 0.5 B" in that cell: only a stage that beats the
GA can. Tuning seeds (``--split tune``) are 100..; reporting seeds (``--split report``) 1000..,
as in ``bench_suite.py``.

    python benchmarks/bench_half_budget.py --families rosenbrock-lognormal,ellipsoid-linear,sphere-distance --dims 2,5,10 --split report --seeds 20 --markdown docs/benchmarks/half-budget.md
"""

from __future__ import annotations

import argparse
import statistics
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_suite import SPLITS, run_cma, run_ga_full  # noqa: E402
from report import Table, git_info, write_markdown  # noqa: E402
from suite_families import FAMILIES, TUNING_FAMILIES, budget, make_problem  # noqa: E402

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


def ratio(rows: list[dict[float, float]], ga: list[dict[float, float]], f: float) -> str:
    """Median over seeds of the loss at fraction ``f`` over the same seed's GA at B (floored)."""
    return f"{statistics.median(max(r[f], FLOOR) / max(g[1.0], FLOOR) for r, g in zip(rows, ga)):.3g}"


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--families", default="rosenbrock-lognormal",
                    help="comma-separated suite families (default rosenbrock-lognormal)")
    ap.add_argument("--dims", default="2,5", help="comma-separated N (default 2,5)")
    ap.add_argument("--split", choices=sorted(SPLITS), default="tune",
                    help="seed set, as in bench_suite.py (default tune)")
    ap.add_argument("--seeds", type=int, default=12, help="the first S seeds of the split (default 12)")
    ap.add_argument("--markdown", help="write the report here")
    args = ap.parse_args(argv)
    families = [f.strip() for f in args.families.split(",") if f.strip()]
    for fam in families:
        if fam not in FAMILIES:
            raise SystemExit(f"--families: unknown family {fam!r}")
    if not 1 <= args.seeds <= len(SPLITS[args.split]):
        raise SystemExit(f"--seeds must be 1..{len(SPLITS[args.split])}, got {args.seeds}")
    seeds = SPLITS[args.split][: args.seeds]
    commit = git_info()
    table = Table(["family", "N", "set", "method", *[f"{f:g} B" for f in FRACTIONS]])
    for fam in families:
        tag = "tuned" if fam in TUNING_FAMILIES else "held-out"
        for n in (int(v) for v in args.dims.split(",")):
            ga, cm = [], []
            for seed in seeds:
                p = make_problem(fam, n, seed)
                ga.append(ga_losses(p, seed))
                cm.append({f: run_cma(p, seed, maxfevals=int(f * budget(n)))["loss"] for f in FRACTIONS})
                print(f"  {fam} N={n} seed {seed}: GA at B {ga[-1][1.0]:.3g}, GA at 0.5 B {ga[-1][0.5]:.3g}, "
                      f"pycma at 0.5 B {cm[-1][0.5]:.3g}", file=sys.stderr, flush=True)

            table.rows.append([fam, n, tag, "the GA's best point", *[ratio(ga, ga, f) for f in FRACTIONS]])
            table.rows.append([fam, n, tag, "pycma (maxfevals = fraction x B)", *[ratio(cm, ga, f) for f in FRACTIONS]])
    print(table.to_markdown())
    if args.markdown:
        write_markdown(args.markdown, "What a stop at a fraction of B would leave",
                       [("Results", [f"{'Tuning' if args.split == 'tune' else 'Reporting'} seeds {seeds[0]}..{seeds[-1]}, "
                                     "B = 250 (N + 1). Cells: median over "
                                     "seeds of the per-seed noise-free loss ratio against the same GA at B "
                                     f"(losses below {FLOOR:g} count as {FLOOR:g}).", table])],
                       sys.argv, commit=commit)


if __name__ == "__main__":
    main()
