"""The final confirmation's pick, measured: the pooled mean against the confirmation's own evaluations.

When a noisy run's budget ends in the GA, the pipeline evaluates its 3 best points by mean (and the
quadratic model's maximum) again and answers with the best *pooled* mean (design records 0021, 0022).
A point is among the 3 best by mean partly because its earlier draws were lucky, so its pooled mean
keeps part of that luck (the winner's curse), while the confirmation's own evaluations are independent
of the choice. This script measured what choosing by those evaluations alone would change, before
building it (design record 0034); the pipeline chooses so since design record 0036, and the script still
compares the two rules (its check now reads back the fresh pick as the pipeline's answer).

The pick is the run's last act, so the counterfactual is exact: each seed runs the pipeline as the suite
does (``minimize()`` to B) and, when the run ended with a final confirmation, reads its candidates from
the archive (the trailing records of source ``"confirm"``) and scores the point each rule picks by its
noise-free loss; it also runs the same GA to B. Reported per cell: the runs with a final confirmation,
the median per-seed loss ratio to the same GA at B under each rule (a run without a final confirmation
keeps its answer under both), and the runs where the fresh pick is better or worse. Tuning seeds only
(100..); the default families are the suite's tuning families, the off-suite tuning pairs and two
off-suite pairs at the second unseen check's high noise level.

    python benchmarks/bench_final_pick.py --dims 2,5 --seeds 12 --workers 2 --markdown docs/benchmarks/final-pick.md
"""

from __future__ import annotations

import statistics
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_suite import STREAMS, run_ga_full  # noqa: E402
from report import Table, git_info, write_markdown  # noqa: E402
from suite_families import Objective, budget, make_problem  # noqa: E402
from tuning_cli import parse_tuning_args  # noqa: E402

FLOOR = 1e-12  # losses below this count as this in the ratios
DEFAULT_FAMILIES = (
    "rosenbrock-lognormal,sphere-distance,peaks-additive,ellipsoid-additive,peaks-linear,"
    "ellipsoid-additive-high,rugged-additive-high"
)


def run(task: tuple[str, int, int]) -> dict[str, Any]:
    """One seed: the pipeline's answer, the two picks' losses when it ended with a final confirmation, the GA at B."""
    import tao_opt

    family, dim, seed = task
    problem = make_problem(family, dim, seed)
    obj = Objective(problem, STREAMS["pipeline"])
    res = tao_opt.minimize(obj, problem.bounds, max_evaluations=budget(dim), seed=seed, progress=False)
    out: dict[str, Any] = {"family": family, "dim": dim, "seed": seed, "loss": problem.loss(res.x)}
    final = any(getattr(r, "message", "").startswith("final confirmation") for r in res.stop_reasons)
    if final:
        records = [r for r in res.optimizer.archive.records() if r.value is not None]
        k = len(records)
        while k > 0 and records[k - 1].source == "confirm":
            k -= 1
        fresh: dict[tuple[float, ...], list[float]] = {}
        for r in records[k:]:
            fresh.setdefault(tuple(r.x), []).append(float(r.value))
        pooled: dict[tuple[float, ...], list[float]] = {}
        for r in records:
            if tuple(r.x) in fresh:
                pooled.setdefault(tuple(r.x), []).append(float(r.value))
        # minimisation: the lower mean wins
        by_pooled = min(fresh, key=lambda t: float(np.mean(pooled[t])))
        by_fresh = min(fresh, key=lambda t: float(np.mean(fresh[t])))
        out.update(pooled=problem.loss(np.array(by_pooled)), fresh=problem.loss(np.array(by_fresh)))
    out["ga"] = run_ga_full(problem, seed)["loss"]
    return out


def ratio(loss: float, ga: float) -> float:
    return max(loss, FLOOR) / max(ga, FLOOR)


def main(argv: list[str] | None = None) -> None:
    args = parse_tuning_args(__doc__, DEFAULT_FAMILIES, "2,5", argv)
    families, dims = args.families, args.dims
    commit = git_info()
    tasks = [(f, n, s) for f in families for n in dims for s in args.seeds]
    with ProcessPoolExecutor(max_workers=args.workers) as pool:
        runs = list(pool.map(run, tasks))
    table = Table(
        ["family", "N", "final confirmations", "pooled pick / GA at B", "fresh pick / GA at B", "fresh better", "fresh worse"]
    )
    totals = [0, 0, 0]
    for family in families:
        for n in dims:
            cell = [r for r in runs if r["family"] == family and r["dim"] == n]
            confirmed = [r for r in cell if "fresh" in r]
            better = sum(r["fresh"] < r["pooled"] for r in confirmed)
            worse = sum(r["fresh"] > r["pooled"] for r in confirmed)
            totals = [totals[0] + len(confirmed), totals[1] + better, totals[2] + worse]
            now = [ratio(r["pooled"] if "pooled" in r else r["loss"], r["ga"]) for r in cell]
            new = [ratio(r["fresh"] if "fresh" in r else r["loss"], r["ga"]) for r in cell]
            table.rows.append(
                [family, n, f"{len(confirmed)} of {len(cell)}", f"{statistics.median(now):.3g}",
                 f"{statistics.median(new):.3g}", better, worse]
            )
    check = sum(1 for r in runs if "fresh" in r and r["fresh"] != r["loss"])
    summary = (
        f"Over all cells: {totals[0]} final confirmations; the fresh pick is better in {totals[1]}, worse in "
        f"{totals[2]}, the same point in {totals[0] - totals[1] - totals[2]}. Runs where the fresh pick read "
        f"back here is not the pipeline's answer (a check of the reading; 0 expected): {check}."
    )
    print(table.to_markdown() + "\n\n" + summary)
    if args.markdown:
        intro = (
            f"Tuning seeds 100..{args.seeds[-1]}, B = 250 (N + 1), {len(tasks)} pipeline runs and as many runs of "
            f"the same GA to B. Ratios: median over seeds of the per-seed noise-free loss ratio against the same GA "
            f"at B (losses below {FLOOR:g} count as {FLOOR:g}); a run without a final confirmation keeps its answer "
            "under both picks. 'pooled pick': the best mean over all of a candidate's evaluations (the pipeline's "
            "rule before design record 0036); 'fresh pick': the best mean over the final confirmation's evaluations "
            "only (the pipeline's rule since 0036)."
        )
        write_markdown(
            args.markdown,
            "The final confirmation's pick: pooled mean against the confirmation's own evaluations",
            [("Setting", intro), ("Results", [table, summary])],
            sys.argv,
            commit=commit,
        )


if __name__ == "__main__":
    main()
