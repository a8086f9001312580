"""The paper's rotor twist optimisation with tao-opt, on a validated hover BEMT model.

Pipeline:

1. the problem: maximise the hover figure of merit of the two-blade rotor of
   ``rotor_model.py`` over its four twist angles (degrees, at r/R = 0, 0.4, 0.7, 0.95), in a
   box of ``--bounds-width`` degrees around the baseline twist, with optional noise that
   imitates pre-converged CFD (``--noise``, relative, default 1 % of FM);
2. one ask/tell loop over ``tao_opt.TAOptimizer`` with a total budget (``--budget``
   evaluations, every phase included), one line per generation with the diagnostics of
   ``opt.history`` (points, best FM, noise level, persistent maxima, interior or
   boundary, recommendation). The loop knows nothing of the phases: the GA runs until
   its topology-aware stop rules say it is done; an ``expand-bounds`` recommendation
   (the data rise into a face of the box) is carried out by the library
   (``expand_bounds=ExpandBounds(factor=0.5, max_expansions=...)``: the faces e* points
   to move outward by half the box width, at most ``--max-expansions`` times) and the GA
   goes on with all its data; the recommended follow-up stage (gradient ascent,
   multistart, ridgeline) runs; the final answer is ``opt.best``;
3. the final topological report (``opt.archive.analyze(maximize=True).summary()``) and
   every phase's stop reasons;
5. the FM improvement over the baseline (noise-free re-evaluation of the GA's best and of
   the final answer; the paper reports about 9.5 % with CFD) and the best twist
   distribution;
6. with matplotlib: the plots of ``tao_opt.plots.save_all`` (persistence curve, proximity
   map, cliff plot = projection on e^H, evaluation history, per-generation diagnostics) and
   this script's twist distributions of baseline and optimum (a best-FM history replaces
   the library's plots when ``tao_opt.plots`` is missing).

Usage::

    python examples/rotor_bemt.py [--budget 1200] [--seed 1] [--noise 0.01] [--out DIR]
    python examples/rotor_bemt.py --validate      # the DA4002 validation table only

Only numpy, scipy and tao-opt are needed (matplotlib for the plots).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path
from typing import Any, Sequence

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

import bemt  # noqa: E402
import rotor_model  # noqa: E402

DEFAULT_OUT = Path(__file__).resolve().parent / "out" / "rotor_bemt"
DEFAULT_BUDGET = 1200
DEFAULT_POPULATION = 40
#: The FM gain over the baseline the default run must reach (the paper reports about 9.5 % with CFD).
TARGET_GAIN_PERCENT = 8.0


# --------------------------------------------------------------------------- command line
def parse_args(argv: Sequence[str] | None) -> argparse.Namespace:
    """The command-line options (see ``--help``)."""
    p = argparse.ArgumentParser(description="Rotor twist optimisation for hover figure of merit "
                                "with tao-opt on a hover BEMT model.")
    p.add_argument("--budget", type=int, default=DEFAULT_BUDGET,
                   help=f"total evaluation budget, GA and follow-up stage (default {DEFAULT_BUDGET})")
    p.add_argument("--population", type=int, default=DEFAULT_POPULATION,
                   help=f"GA population size (default {DEFAULT_POPULATION})")
    p.add_argument("--seed", type=int, default=1, help="seed of the GA and of the noise (default 1)")
    p.add_argument("--noise", type=float, default=0.01,
                   help="relative noise level of FM, standard deviation (default 0.01; 0 = off)")
    p.add_argument("--bounds-width", type=float, default=rotor_model.DEFAULT_BOUNDS_WIDTH_DEG,
                   help="full width of the box around the baseline twist, degrees "
                        f"(default {rotor_model.DEFAULT_BOUNDS_WIDTH_DEG:g})")
    p.add_argument("--out", type=Path, default=DEFAULT_OUT,
                   help=f"output folder for the archive CSV, summary JSON and plots (default {DEFAULT_OUT})")
    p.add_argument("--report-levels", type=int, default=50,
                   help="eps levels of the final report's persistence curve (default 50, the "
                        "library's; fewer is faster)")
    p.add_argument("--max-expansions", type=int, default=1,
                   help="how many times the library carries out an 'expand-bounds' recommendation "
                        "by widening the box and going on with the GA (default 1; 0 = never)")
    p.add_argument("--no-plots", action="store_true", help="do not write plots")
    p.add_argument("--validate", action="store_true",
                   help="print the DA4002 validation table of the BEMT solver and exit")
    args = p.parse_args(argv)
    for name in ("budget", "population", "report_levels"):
        if getattr(args, name) < 1 or (name == "population" and args.population < 4):
            p.error(f"--{name.replace('_', '-')} is too small: {getattr(args, name)}")
    if args.max_expansions < 0:
        p.error(f"--max-expansions must be >= 0, got {args.max_expansions}")
    if not (args.noise >= 0 and math.isfinite(args.noise)):
        p.error(f"--noise must be >= 0, got {args.noise}")
    if not (args.bounds_width > 0):
        p.error(f"--bounds-width must be > 0 degrees, got {args.bounds_width}")
    return args


# --------------------------------------------------------------------------- printing
def fmt(value: Any, spec: str = ".4f") -> str:
    """A number formatted with ``spec``, or '-' for None/NaN."""
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "-"
    return format(value, spec)


def print_validation() -> None:
    """The DA4002 table: measured and computed CT, CP and errors at every speed."""
    rows = bemt.da4002_validation()
    print("DA4002 9x6.75 static test (UIUC) vs hover BEMT with the source's XFOIL polars, no tuning")
    print(f"{'rpm':>8} {'Re(0.75R)':>10} {'CT meas':>8} {'CT BEMT':>8} {'err %':>7} "
          f"{'CP meas':>8} {'CP BEMT':>8} {'err %':>7} {'stalled':>7} {'multi':>5}")
    for r in rows:
        print(f"{r.rpm:8.1f} {r.re_75:10.0f} {r.ct_measured:8.4f} {r.ct:8.4f} {r.ct_error_percent:+7.1f} "
              f"{r.cp_measured:8.4f} {r.cp:8.4f} {r.cp_error_percent:+7.1f} {r.n_stalled:7d} {r.n_multiple:5d}")
    high = [r for r in rows if r.rpm >= 4000]
    print(f"max |error| at >= 4000 rpm: CT {max(abs(r.ct_error_percent) for r in high):.1f} %, "
          f"CP {max(abs(r.cp_error_percent) for r in high):.1f} %")


def generation_line(row: dict[str, Any], generation: int, n_evals: int) -> str:
    """One line of diagnostics from a history row of the optimizer."""
    persistent = row.get("persistent_exact")
    erm = row.get("persistent_erm")
    where = row.get("best_location") or ("-" if row.get("best_is_interior") is None else
                                         ("interior" if row.get("best_is_interior") else "boundary"))
    return (f"gen {generation:3d}  evals {n_evals:5d}  points {row.get('n_points', 0):5d}  "
            f"best FM {fmt(row.get('best_value'))}  N_L {fmt(row.get('noise_level'), '.5f')}  "
            f"persistent maxima {fmt(persistent, 'd') if persistent is not None else '-'}"
            f"/{fmt(erm, 'd') if erm is not None else '-'} (exact/ERM)  best {where:9s}  "
            f"-> {row.get('recommendation', '-')}")


# --------------------------------------------------------------------------- evaluation
def evaluate_batch(problem: rotor_model.RotorProblem, candidates: list[Any]
                   ) -> tuple[list[Any], list[float], list[tuple[Any, str]]]:
    """Evaluate candidates: (ok candidates, their values, (failed candidate, reason))."""
    ok, values, failed = [], [], []
    for cand in candidates:
        try:
            values.append(problem(cand.x))
            ok.append(cand)
        except rotor_model.RotorEvaluationError as exc:   # an unusable BEMT solution
            failed.append((cand, str(exc)))
    return ok, values, failed


def run_pipeline(args: argparse.Namespace, problem: rotor_model.RotorProblem) -> tuple[Any, Any]:
    """The whole run: one ask/tell loop to the final answer. Returns (optimizer, the GA's best point
    when the GA phase ended, i.e. before any stage wrote into the archive)."""
    from tao_opt import ExpandBounds, Phase, TAOptimizer
    from tao_opt.runcore import best_point

    expand = ExpandBounds(factor=0.5, max_expansions=args.max_expansions) if args.max_expansions else False
    opt = TAOptimizer(problem.bounds, names=list(problem.names), population_size=args.population,
                      seed=args.seed, maximize=True, max_evaluations=args.budget, expand_bounds=expand)
    shown, ga_best, phase = 0, None, opt.phase
    while not opt.stop():
        candidates = opt.ask()
        ok, values, failed = evaluate_batch(problem, candidates)
        if ok:
            opt.tell(ok, values)
        for cand, reason in failed:
            opt.tell_failure(cand, reason)
        for row in opt.history[shown:]:  # generations are numbered from 0, as in the library
            print(generation_line(row, row["generation"], row["n_evaluations"]), flush=True)
        shown = len(opt.history)
        if opt.phase != phase:
            if phase == Phase.GA and ga_best is None:
                ga_best = best_point(opt.archive, True)
            phase = opt.phase
            print(f"--- phase {phase.value} ({opt.n_evaluations} evaluations)", flush=True)
    if ga_best is None:
        ga_best = opt.best
    print("\n=== stop reasons, every phase ===")
    for r in opt.stop().reasons:
        print(f"[{r.figures.get('phase')}] {r.rule}: {r.message}")
    return opt, ga_best


def report(opt: Any, levels: int = 50) -> Any:
    """Print the final topological report of the archive (in the final box); return it (None on failure)."""
    print("\n=== topological report of the archive ===")
    try:
        rep = opt.analyze(levels=levels)
        print(rep.summary())
    except Exception as exc:  # the analysis layer may not be complete yet
        print(f"(topological report not available: {type(exc).__name__}: {exc})")
        rep = None
    return rep


def expanded_bounds(bounds: np.ndarray, advice: Any, grow_deg: float) -> np.ndarray:
    """What ``ExpandBounds`` does to a box, in degrees (kept for the tests and for manual use): the
    faces the outward direction e* points to (components of size > 0.3, else the largest) move out
    by ``grow_deg``; without a direction every face moves by ``grow_deg / 2``."""
    from tao_opt.pipeline import expanded_box

    b = np.asarray(bounds, dtype=float)
    width = b[:, 1] - b[:, 0]
    low, up = expanded_box(b[:, 0], b[:, 1], width, getattr(advice, "direction", None), 1.0)
    scale = grow_deg / width
    return np.column_stack([b[:, 0] - (b[:, 0] - low) * scale, b[:, 1] + (up - b[:, 1]) * scale])


# --------------------------------------------------------------------------- results
def summarise(problem: rotor_model.RotorProblem, ga_best: Any, final: Any) -> dict[str, Any]:
    """Noise-free re-evaluation of the GA's best point and of the final answer, and the FM improvement.

    The final answer is the run's (``opt.best``: chosen from the noisy data, as with CFD;
    the noise-free model only reports on it).
    """
    base = problem.model.performance(problem.baseline)
    picks = [("GA", ga_best), ("final", final)]
    print("\n=== result (noise-free re-evaluation of the best points) ===")
    print(f"baseline twist {np.round(problem.baseline, 2).tolist()} deg: T = {base.thrust:.3f} N, "
          f"P = {base.power:.2f} W, FM = {base.figure_of_merit:.4f}")
    results: dict[str, Any] = {}
    for label, best in picks:
        try:
            perf = problem.model.performance(best.x)
        except rotor_model.RotorEvaluationError as exc:
            print(f"{label} best twist {np.round(best.x, 2).tolist()} deg: not evaluable ({exc})")
            continue
        gain = 100.0 * (perf.figure_of_merit / base.figure_of_merit - 1.0)
        results[label] = {**vars(perf), "noisy_value": float(best.value),
                          "fm_improvement_percent": gain}
        print(f"{label:>17s} best twist {np.round(perf.twist_deg, 2).tolist()} deg: T = {perf.thrust:.3f} N, "
              f"P = {perf.power:.2f} W, FM = {perf.figure_of_merit:.4f} (noisy mean {best.value:.4f}), "
              f"{gain:+.2f} %")
    final = "final" if "final" in results else "GA"
    gain = results[final]["fm_improvement_percent"]
    print(f"FM improvement over the baseline ({final}): {gain:+.2f} % (paper, CFD: about +9.5 %)")
    print(f"check: FM improvement {gain:+.2f} % >= {TARGET_GAIN_PERCENT:g} %: {'yes' if gain >= TARGET_GAIN_PERCENT else 'NO'}")
    return {"baseline": vars(base), "results": results, "final": final,
            "fm_improvement_percent": gain, "best_twist_deg": results[final]["twist_deg"],
            "n_evaluations": problem.n_calls, "noise": problem.noise}


def write_outputs(out: Path, opt: Any, report: Any, summary: dict[str, Any],
                  problem: rotor_model.RotorProblem, plots: bool) -> tuple[list[Path], list[str]]:
    """Archive CSV, summary JSON and (matplotlib) plots; returns (files written, skipped)."""
    out.mkdir(parents=True, exist_ok=True)
    written = [out / "archive.csv", out / "summary.json"]
    opt.archive.to_csv(written[0])
    written[1].write_text(json.dumps(summary, indent=2, default=list), encoding="utf-8")
    if not plots:
        return written, []
    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return written, ["all plots (matplotlib is not installed)"]
    plot_twist(plt, out / "twist.png", problem, np.array(summary["best_twist_deg"]))
    written.append(out / "twist.png")
    library, skipped = tao_opt_plots(out, opt, report)
    if not library:              # the library's history plot is missing: draw a simple one
        plot_history(plt, out / "best_fm_history.png", opt)
        written.append(out / "best_fm_history.png")
    return written + library, skipped


def plot_twist(plt: Any, path: Path, problem: rotor_model.RotorProblem, best: np.ndarray) -> None:
    """Twist distributions (degrees) of baseline and optimum along the blade."""
    x = np.linspace(rotor_model.ROOT_CUTOUT, 1.0, 200)
    basis = rotor_model.cubic_through(rotor_model.TWIST_STATIONS, x)
    fig, ax = plt.subplots(figsize=(6, 4))
    ax.plot(x, basis @ problem.baseline, label="baseline")
    ax.plot(x, basis @ best, label="optimum")
    ax.plot(rotor_model.TWIST_STATIONS[1:], best[1:], "o", color="C1")
    ax.plot(rotor_model.TWIST_STATIONS[1:], problem.baseline[1:], "o", color="C0")
    ax.set_xlabel("r/R")
    ax.set_ylabel("twist (degrees)")
    ax.set_title("Twist: cubic through r/R = 0, 0.4, 0.7, 0.95")
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def plot_history(plt: Any, path: Path, opt: Any) -> None:
    """Best FM and noise level per generation."""
    rows = opt.history
    gens = np.arange(len(rows))  # numbered from 0, as everywhere in tao-opt
    best = [np.nan if r.get("best_value") is None else r["best_value"] for r in rows]
    fig, ax = plt.subplots(figsize=(6, 4))
    ax.plot(gens, best, "o-", label="best FM (cleaned archive)")
    ax.set_xlabel("generation")
    ax.set_ylabel("figure of merit")
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def tao_opt_plots(out: Path, opt: Any, report: Any) -> tuple[list[Path], list[str]]:
    """The library's plots (``tao_opt.plots.save_all``: persistence curve, proximity map,
    cliff plot = projection on e^H, evaluation history, per-generation diagnostics)."""
    try:
        from tao_opt import plots
    except ImportError:
        return [], ["persistence curve, proximity map, projection on e^H, history "
                    "(tao_opt.plots is not available)"]
    save_all = getattr(plots, "save_all", None)
    if save_all is None:
        return [], ["library plots (tao_opt.plots has no save_all)"]
    try:
        paths = save_all(report=report, history=opt.history, archive=opt.archive, folder=out,
                         objective="figure of merit", maximize=True)
    except Exception as exc:  # a plot must not break the run: report and go on
        return [], [f"library plots ({type(exc).__name__}: {exc})"]
    paths = [Path(p) for p in paths]
    names = {p.name for p in paths}
    missing = [f"{key} ({name} not written: not applicable to this report, e.g. no projection "
               "on e^H without a computed depth)"
               for key, name in getattr(plots, "PLOT_FILES", {}).items() if name not in names]
    return paths, missing


# --------------------------------------------------------------------------- main
def main(argv: Sequence[str] | None = None) -> int:
    """Run the pipeline; returns the exit status."""
    args = parse_args(argv)
    if args.validate:
        print_validation()
        return 0
    t0 = time.perf_counter()
    problem = rotor_model.RotorProblem(noise=args.noise, seed=args.seed,
                                       bounds_width_deg=args.bounds_width)
    base = problem.model.performance(problem.baseline)
    print(f"rotor: {rotor_model.N_BLADES} blades, R = {rotor_model.RADIUS} m, {rotor_model.RPM:.0f} rpm, "
          f"hover, sea level; baseline T = {base.thrust:.3f} N, FM = {base.figure_of_merit:.4f}")
    print(f"search box: baseline +- {args.bounds_width / 2:g} deg; noise {100 * args.noise:g} % of FM; "
          f"budget {args.budget} evaluations, population {args.population}, seed {args.seed}, "
          f"at most {args.max_expansions} expansion(s) of the box\n")
    opt, ga_best = run_pipeline(args, problem)
    topology = report(opt, args.report_levels)
    summary = summarise(problem, ga_best, opt.best)
    expansions = [r for r in opt.stop().reasons if r.rule == "expand-bounds" and "expansion" in r.figures]
    summary.update(bounds_deg=np.column_stack([opt.space.lower, opt.space.upper]).tolist(),
                   expansions=len(expansions), reasons=[r.to_dict() for r in opt.stop().reasons],
                   wall_seconds=time.perf_counter() - t0)
    written, skipped = write_outputs(args.out, opt, topology, summary, problem, plots=not args.no_plots)
    for item in skipped:
        print(f"plot skipped: {item}")
    print("wrote " + ", ".join(p.name for p in written))
    print(f"\noutputs in {args.out}; {problem.n_calls} rotor evaluations, "
          f"{summary['wall_seconds']:.1f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
