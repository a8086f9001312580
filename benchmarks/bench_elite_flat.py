"""A noisy tolfun, measured: does an elite flat within the noise mean the GA at B gains nothing?

pycma's ``tolfun`` stops when the recent values agree to a tolerance; tao-opt's noise-free
``ResolutionConvergence`` (0017) is that idea for a GA's elite. Under noise the analogue would be:
stop when the elite's values (the ``5 (N + 1)`` best cleaned means) spread by no more than the noise,
``sd(elite) < c sigma`` for two analysed generations in a row, since the GA then selects on noise.
This script measures what such a stop would have left, before building it (design record 0033).

Each seed runs the suite's GA to B (``ga-full``: ``TAOptimizer`` without the monitor) and, after every
generation with at least ``2 x 5 (N + 1)`` cleaned points, records the elite's spread over the *true*
noise standard deviation at the best point (the most favourable case for the rule: no estimation
error) and two answers at that moment: the GA's best mean, and the best of its 5 best means by the
noise-free loss (an oracle bound on any confirmation among them). Reported per threshold ``c`` and
cell: the median share of B at the first such stop (1 when it never fires) and the median per-seed
loss ratio of each answer to the same GA at B. Tuning seeds only (100..); the families are the
suite's tuning families and the off-suite tuning pairs by default.

    python benchmarks/bench_elite_flat.py --dims 2,5,10 --seeds 12 --workers 2 --markdown docs/benchmarks/elite-flat.md
"""

from __future__ import annotations

import math
import statistics
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_suite import run_ga_full  # noqa: E402
from report import Table, git_info, write_markdown  # noqa: E402
from suite_families import budget, make_problem  # noqa: E402
from tuning_cli import parse_tuning_args  # noqa: E402

THRESHOLDS = (0.5, 0.7, 1.0, 1.3)  # c: the stop fires when sd(elite) < c sigma in two rows in a row
ORACLE_TOP = 5  # the answers an oracle confirmation chooses among
FLOOR = 1e-12  # losses below this count as this in the ratios
DEFAULT_FAMILIES = "rosenbrock-lognormal,sphere-distance,peaks-additive,ellipsoid-additive,peaks-linear"


def trace(task: tuple[str, int, int]) -> dict[str, Any]:
    """One seed's GA to B: per generation, the elite's spread over the true sigma and two answers' losses."""
    family, dim, seed = task
    problem = make_problem(family, dim, seed)
    k = 5 * (dim + 1)
    rows: list[dict[str, float]] = []

    def look(opt: Any) -> None:
        X, y = (np.asarray(a, dtype=float) for a in opt.archive.points())
        if len(y) < 2 * k:
            return
        order = np.argsort(y)
        sigma = problem.true_noise_level(X[order[0]]) * math.sqrt(math.pi) / 2  # N_L = 2 sigma / sqrt(pi)
        rows.append(
            {
                "n": float(opt.archive.n_evaluated),
                "spread": float(np.std(y[order[:k]], ddof=1) / sigma) if sigma > 0 else math.inf,
                "best": float(problem.loss(X[order[0]])),
                "oracle": float(min(problem.loss(X[i]) for i in order[:ORACLE_TOP])),
            }
        )

    final = run_ga_full(problem, seed, on_generation=look)["loss"]
    return {"family": family, "dim": dim, "seed": seed, "final": final, "rows": rows}


def first_stop(rows: list[dict[str, float]], c: float) -> dict[str, float] | None:
    """The row at which ``spread < c`` has held in two rows in a row, or None."""
    for before, row in zip(rows, rows[1:]):
        if before["spread"] < c and row["spread"] < c:
            return row
    return None


def main(argv: list[str] | None = None) -> None:
    args = parse_tuning_args(__doc__, DEFAULT_FAMILIES, "2,5,10", argv)
    families, dims = args.families, args.dims
    commit = git_info()
    tasks = [(f, n, s) for f in families for n in dims for s in args.seeds]
    with ProcessPoolExecutor(max_workers=args.workers) as pool:
        traces = list(pool.map(trace, tasks))
    sections = []
    for c in THRESHOLDS:
        table = Table(
            [
                "family",
                "N",
                "share of B at the stop",
                "best mean / GA at B",
                "> 1",
                "> 2",
                f"best of {ORACLE_TOP} (oracle) / GA at B",
                "> 1 ",
                "> 2 ",
            ]
        )
        for family in families:
            for n in dims:
                runs = [t for t in traces if t["family"] == family and t["dim"] == n]
                shares, best, oracle = [], [], []
                for t in runs:
                    hit = first_stop(t["rows"], c)
                    g = max(t["final"], FLOOR)
                    shares.append(1.0 if hit is None else hit["n"] / budget(n))
                    best.append(1.0 if hit is None else max(hit["best"], FLOOR) / g)
                    oracle.append(1.0 if hit is None else max(hit["oracle"], FLOOR) / g)
                table.rows.append(
                    [
                        family,
                        n,
                        f"{statistics.median(shares):.2f}",
                        f"{statistics.median(best):.3g}",
                        sum(r > 1 for r in best),
                        sum(r > 2 for r in best),
                        f"{statistics.median(oracle):.3g}",
                        sum(r > 1 for r in oracle),
                        sum(r > 2 for r in oracle),
                    ]
                )
        print(f"threshold c = {c:g}\n{table.to_markdown()}\n")
        sections.append((f"Stop at sd(elite) < {c:g} sigma", [table]))
    if args.markdown:
        intro = (
            f"Tuning seeds 100..{args.seeds[-1]}, B = 250 (N + 1), {len(tasks)} GA runs. Ratios: median over "
            f"seeds of the per-seed noise-free loss ratio against the same GA at B (losses below {FLOOR:g} count "
            f"as {FLOOR:g}; a run where the stop never fires counts 1, at share 1). '> 1', '> 2': seeds whose "
            "ratio exceeds 1 or 2."
        )
        write_markdown(
            args.markdown,
            "A noisy tolfun: what a stop on an elite flat within the noise would leave",
            [("Setting", intro), *sections],
            sys.argv,
            commit=commit,
        )


if __name__ == "__main__":
    main()
