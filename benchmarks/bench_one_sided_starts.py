"""Ascents from persistent one-sided maxima too, measured before building: what would they change?

The few-maxima recommendation (``multistart-gradient-ascent``) starts one gradient ascent from each
persistent *interior* maximum. A persistent *one-sided* maximum (its lower neighbours lie to one side:
the values rise toward a region without data) is left out. In the suite's ``peaks-lognormal`` N = 5,
seed 1003, such a minimum lay on the slope of the global peak, which the GA had never climbed, and the
multistart climbed a decoy instead (design record 0034).

This script runs the pipeline twice per seed: as shipped, and with the multistart's starts extended by
the persistent one-sided maxima of the same report (after the interior ones, up to ``max_multistart``;
the stop rules, the counts and everything else unchanged). The variant is a wrapper around the monitor's
``decide`` for this process only; no default of the library changes. Reported per cell: the median
per-seed loss ratio of the variant to the shipped pipeline, the runs where it is better or worse by more
than 2 times, the runs whose answer moved to the global optimum's basin (loss below 10 % of the shipped
one), and the median share of B. Tuning seeds only (100..).

    python benchmarks/bench_one_sided_starts.py --dims 2,5 --seeds 12 --workers 2 --markdown docs/benchmarks/one-sided-starts.md

Since 9bd2719 the library's multistart does this itself (design record 0035), so both variants now run
the same rule; the report was written at beaa089, before it (``git checkout beaa089`` to reproduce it).
"""

from __future__ import annotations

import statistics
import sys
from concurrent.futures import ProcessPoolExecutor
from dataclasses import replace
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_suite import STREAMS  # noqa: E402
from report import Table, git_info, write_markdown  # noqa: E402
from suite_families import Objective, budget, make_problem  # noqa: E402
from tuning_cli import parse_tuning_args  # noqa: E402

FLOOR = 1e-12  # losses below this count as this in the ratios
DEFAULT_FAMILIES = "peaks-additive,peaks-linear,rosenbrock-lognormal,ellipsoid-additive"


def _with_one_sided_starts() -> None:
    """Wrap the monitor's ``landscape_facts`` and ``decide`` so that a multistart also starts from every
    persistent one-sided maximum of the report the facts came from (this process only)."""
    from tao_opt import monitor
    from tao_opt.decisions import Recommendation

    current: dict[str, Any] = {}
    facts_of, decide = monitor.landscape_facts, monitor.decide

    def landscape_facts(report: Any, **kw: Any) -> Any:
        facts = facts_of(report, **kw)
        current["report"], current["facts"] = report, facts
        return facts

    def decide_more(facts: Any, *, max_multistart: int) -> Any:
        advice = decide(facts, max_multistart=max_multistart)
        report = current.get("report")
        same = current.get("facts") is not None and current["facts"].best_index == facts.best_index
        if advice.recommendation != Recommendation.MULTISTART or report is None or not same or facts.eps is None:
            return advice
        pers = report.persistence
        alive = {int(p) for p, q in zip(pers.peaks, pers.prominence) if q > 2.0 * facts.eps}
        extra = [int(m.index) for m in report.maxima if m.kind == "one-sided" and int(m.index) in alive]
        starts = list(advice.starts) + [i for i in extra if i not in advice.starts]
        return replace(advice, starts=starts[:max_multistart])

    monitor.landscape_facts = landscape_facts
    monitor.decide = decide_more


def run(task: tuple[str, int, int, str]) -> dict[str, Any]:
    """One seed's pipeline, shipped (``"shipped"``) or with one-sided starts (``"one-sided"``)."""
    import tao_opt

    family, dim, seed, variant = task
    if variant == "one-sided":
        _with_one_sided_starts()
    problem = make_problem(family, dim, seed)
    obj = Objective(problem, STREAMS["pipeline"])
    res = tao_opt.minimize(obj, problem.bounds, max_evaluations=budget(dim), seed=seed, progress=False)
    rules = [getattr(r, "rule", "") for r in res.stop_reasons]
    return {"family": family, "dim": dim, "seed": seed, "variant": variant, "loss": problem.loss(res.x),
            "nfev": obj.n_evaluations, "few": "few-maxima-convergence" in rules}


def main(argv: list[str] | None = None) -> None:
    args = parse_tuning_args(__doc__, DEFAULT_FAMILIES, "2,5", argv)
    families, dims = args.families, args.dims
    commit = git_info()
    tasks = [(f, n, s, v) for f in families for n in dims for s in args.seeds
             for v in ("shipped", "one-sided")]
    # a fresh process per task: the variant's wrapper must not leak into a shipped run
    with ProcessPoolExecutor(max_workers=args.workers, max_tasks_per_child=1) as pool:
        runs = list(pool.map(run, tasks))
    table = Table(["family", "N", "few-maxima stops", "one-sided / shipped", "better > 2x", "worse > 2x",
                   "to a 10x lower loss", "share of B, shipped", "share of B, one-sided"])
    for family in families:
        for n in dims:
            cell = {(r["seed"], r["variant"]): r for r in runs if r["family"] == family and r["dim"] == n}
            seeds = sorted({s for s, _ in cell})
            ratios = [max(cell[s, "one-sided"]["loss"], FLOOR) / max(cell[s, "shipped"]["loss"], FLOOR) for s in seeds]
            table.rows.append([
                family, n, sum(cell[s, "shipped"]["few"] for s in seeds), f"{statistics.median(ratios):.3g}",
                sum(r < 0.5 for r in ratios), sum(r > 2 for r in ratios), sum(r < 0.1 for r in ratios),
                f"{statistics.median(cell[s, 'shipped']['nfev'] / budget(n) for s in seeds):.3g}",
                f"{statistics.median(cell[s, 'one-sided']['nfev'] / budget(n) for s in seeds):.3g}",
            ])
    print(table.to_markdown())
    if args.markdown:
        intro = (
            f"Tuning seeds 100..{args.seeds[-1]}, B = 250 (N + 1), {len(tasks)} pipeline runs. 'one-sided / shipped': "
            f"median over seeds of the per-seed noise-free loss ratio (losses below {FLOOR:g} count as {FLOOR:g}); "
            "'better > 2x', 'worse > 2x': seeds whose ratio is below 0.5 or above 2; 'to a 10x lower loss': below 0.1; "
            "'few-maxima stops': shipped runs whose GA a few-maxima verdict stopped (only those can differ)."
        )
        write_markdown(
            args.markdown,
            "Ascents from persistent one-sided maxima too: what they would change",
            [("Setting", intro), ("Results", [table])],
            sys.argv,
            commit=commit,
        )


if __name__ == "__main__":
    main()
