"""Ascents from persistent one-sided maxima too (design record 0035): what do they change?

The few-maxima recommendation (``multistart-gradient-ascent``) starts one gradient ascent from each
persistent *interior* maximum and, since 0035, from each persistent *one-sided* maximum after them
(its lower neighbours lie to one side: the values rise toward a region without data), up to
``max_multistart``. In the suite's ``peaks-lognormal`` N = 5, seed 1003, such a minimum lay on the slope
of the global peak, which the GA had never climbed (design record 0034).

This script runs the pipeline twice per seed: as shipped (``"shipped"``), and with the one-sided starts
taken away (``"interior-only"``: the monitor's landscape facts with no persistent one-sided maxima, the
rule before 0035; the stop rules, the counts and everything else unchanged). The variant is a wrapper
around the monitor's ``landscape_facts`` for this process only; no default of the library changes.
Reported per cell: the median per-seed loss ratio of the shipped pipeline to the interior-only one, the
runs where it is better or worse by more than 2 times, the runs whose answer moved to a 10x lower loss,
and the median share of B. Tuning seeds only (100..).

    python benchmarks/bench_one_sided_starts.py --dims 2,5 --seeds 12 --workers 2 --markdown docs/benchmarks/one-sided-starts.md

Before 9bd2719 the script measured the other way round (the shipped rule was interior-only and the
variant added the one-sided starts); its first report, at beaa089, was written so.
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


def _interior_only() -> None:
    """Wrap the monitor's ``landscape_facts`` so that no persistent one-sided maximum reaches ``decide``:
    a multistart then starts from the persistent interior maxima only (this process only)."""
    from tao_opt import monitor

    facts_of = monitor.landscape_facts

    def landscape_facts(report: Any, **kw: Any) -> Any:
        return replace(facts_of(report, **kw), persistent_one_sided=())

    monitor.landscape_facts = landscape_facts


def run(task: tuple[str, int, int, str]) -> dict[str, Any]:
    """One seed's pipeline, shipped (``"shipped"``) or without one-sided starts (``"interior-only"``)."""
    import tao_opt

    family, dim, seed, variant = task
    if variant == "interior-only":
        _interior_only()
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
             for v in ("shipped", "interior-only")]
    # a fresh process per task: the variant's wrapper must not leak into a shipped run
    with ProcessPoolExecutor(max_workers=args.workers, max_tasks_per_child=1) as pool:
        runs = list(pool.map(run, tasks))
    table = Table(["family", "N", "few-maxima stops", "shipped / interior-only", "better > 2x", "worse > 2x",
                   "to a 10x lower loss", "share of B, shipped", "share of B, interior-only"])
    for family in families:
        for n in dims:
            cell = {(r["seed"], r["variant"]): r for r in runs if r["family"] == family and r["dim"] == n}
            seeds = sorted({s for s, _ in cell})
            ratios = [max(cell[s, "shipped"]["loss"], FLOOR) / max(cell[s, "interior-only"]["loss"], FLOOR)
                      for s in seeds]
            table.rows.append([
                family, n, sum(cell[s, "interior-only"]["few"] for s in seeds), f"{statistics.median(ratios):.3g}",
                sum(r < 0.5 for r in ratios), sum(r > 2 for r in ratios), sum(r < 0.1 for r in ratios),
                f"{statistics.median(cell[s, 'shipped']['nfev'] / budget(n) for s in seeds):.3g}",
                f"{statistics.median(cell[s, 'interior-only']['nfev'] / budget(n) for s in seeds):.3g}",
            ])
    print(table.to_markdown())
    if args.markdown:
        intro = (
            f"Tuning seeds 100..{args.seeds[-1]}, B = 250 (N + 1), {len(tasks)} pipeline runs. 'shipped / interior-only': "
            f"median over seeds of the per-seed noise-free loss ratio (losses below {FLOOR:g} count as {FLOOR:g}); "
            "'better > 2x', 'worse > 2x': seeds whose ratio is below 0.5 or above 2; 'to a 10x lower loss': below 0.1; "
            "'few-maxima stops': interior-only runs whose GA a few-maxima verdict stopped (only those can differ)."
        )
        write_markdown(
            args.markdown,
            "Ascents from persistent one-sided maxima too: what they change (shipped against interior-only)",
            [("Setting", intro), ("Results", [table])],
            sys.argv,
            commit=commit,
        )


if __name__ == "__main__":
    main()
