"""Make the documentation's figures (PNG files under docs/img/).

    python docs/make_figures.py                 # all: the idea figure, the 1-D example, the rotor study
    python docs/make_figures.py --only idea     # one group: idea, paper-1d, rotor

* ``docs/img/idea.png``: the README's figure. The paper's 1-D test function sampled at
  30 points: the maxima the data shows (left), how many of them survive a perturbation of
  the values by at most eps (right; the one that persists past the noise is the optimum).
* ``docs/img/paper_1d/``: the library's plots of ``examples/paper_1d.py``'s report.
* ``docs/img/rotor/``: the rotor study (``examples/rotor_bemt.py`` with its defaults):
  the library's plots across the bounds expansion and the follow-up stage, the
  smoothed proximity map and cliff plot at eps = 2 N_L, and the run's printed summary
  (``rotor_run.txt``), from which docs/rotor-study.md quotes its figures.

Needs matplotlib (the ``plot`` extra). The rotor study takes about a minute.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
IMG = ROOT / "docs" / "img"
sys.path.insert(0, str(ROOT / "examples"))


def idea_figure(path: Path) -> None:
    """The idea in one figure: maxima from data alone, and which of them persist beyond the noise."""
    import matplotlib

    matplotlib.use("Agg")
    import paper_1d
    from matplotlib.figure import Figure

    from tao_opt import analyze

    b, J = paper_1d.paper_data()
    report = analyze(b, J, bounds=[paper_1d.BOUNDS], levels=200, graph_k=2)  # 1-D: the two nearest neighbours
    fig = Figure(figsize=(11.0, 4.0), layout="constrained")
    left, right = fig.subplots(1, 2, gridspec_kw={"width_ratios": [1.25, 1.0]})
    grid = np.linspace(*paper_1d.BOUNDS, 600)
    left.plot(grid, paper_1d.objective(grid), color="0.75", lw=1.2, label="objective J(b) (unknown to the method)")
    left.scatter(b, J, s=18, color="#1f77b4", zorder=3, label="30 evaluated points")
    styles = {
        "global": ("*", 220, "#d62728", "global maximum"),
        "local": ("^", 80, "#ff7f0e", "local maxima"),
        "one-sided": ("s", 60, "none", "one-sided maxima (data boundary)"),
    }
    for kind, (marker, size, face, label) in styles.items():
        rows = [m.index for m in report.maxima if m.kind == kind]
        if rows:
            left.scatter(
                report.X[rows, 0],
                report.y[rows],
                marker=marker,
                s=size,
                facecolors=face,
                edgecolors="k",
                zorder=4,
                label=f"{label} ({len(rows)})",
            )
    left.set_xlabel("design parameter (b)")
    left.set_ylabel("objective (J)")
    left.set_title("1. Maxima from the data alone: lower neighbours all around")
    left.legend(fontsize=7.5, loc="lower left")
    left.grid(alpha=0.3)
    p = report.persistence
    right.plot(
        p.eps,
        p.exact_interior,
        drawstyle="steps-post",
        color="#ff7f0e",
        lw=2,
        label="interior maxima left (exact bound)",
    )
    right.plot(
        p.eps,
        p.erm_interior,
        drawstyle="steps-post",
        color="#1f77b4",
        ls="--",
        lw=1.5,
        label="interior maxima left (ERM smoothing)",
    )
    one = np.flatnonzero((np.asarray(p.exact_interior) == 1) & (np.asarray(p.erm_interior) == 1))
    if one.size:
        right.axvspan(
            float(p.eps[one[0]]),
            float(p.eps[one[-1]]),
            color="#fdd0a2",
            lw=0,
            zorder=0,
            label="one maximum stands out (both curves): the optimum",
        )
    right.set_xlabel(r"perturbation size of the values ($\varepsilon$)")
    right.set_ylabel("number of interior maxima")
    right.set_title("2. Which survive a perturbation of the values")
    right.legend(fontsize=7.5, loc="upper right")
    right.grid(alpha=0.3)
    right.set_ylim(bottom=0)
    fig.suptitle("tao-opt: the topology of the evaluated data tells when to stop and what to do next", fontsize=11)
    fig.savefig(path, dpi=110)


def paper_1d_figures(folder: Path) -> None:
    """The library's plots of the paper's 1-D example."""
    import paper_1d

    from tao_opt import plots

    folder.mkdir(parents=True, exist_ok=True)
    report = paper_1d.paper_report()
    plots.plot_persistence(report, path=folder / "persistence.png", full_range=True)
    plots.plot_proximity_map(report, path=folder / "proximity_map.png")
    if report.projection is not None:
        plots.plot_cliff(report, path=folder / "cliff.png")


def rotor_figures(folder: Path) -> None:
    """The rotor study: the example's pipeline, keeping the history across the bounds expansion."""
    import rotor_bemt
    import rotor_model

    from tao_opt import plots

    folder.mkdir(parents=True, exist_ok=True)
    args = rotor_bemt.parse_args([])
    text = io.StringIO()
    with contextlib.redirect_stdout(text):
        problem = rotor_model.RotorProblem(noise=args.noise, seed=args.seed, bounds_width_deg=args.bounds_width)
        bounds = problem.bounds
        opt = rotor_bemt.run_ga(args, problem, bounds, args.budget, args.seed)
        rows = list(opt.history)
        advice, report = rotor_bemt.report_and_recommendation(opt, args.report_levels)
        expansions = 0
        while rotor_bemt.recommendation_value(advice) == "expand-bounds" and expansions < args.max_expansions:
            expansions += 1
            bounds = rotor_bemt.expanded_bounds(bounds, advice, args.bounds_width / 2)
            print(f"\n=== expand-bounds carried out: new box {np.round(bounds, 2).tolist()} deg ===")
            X, y = opt.archive.evaluated_arrays()
            remaining = max(args.budget - problem.n_calls, 2 * args.population)
            opt = rotor_bemt.run_ga(args, problem, bounds, remaining, args.seed + expansions, prior=(X, y))
            rows += list(opt.history)
            advice, report = rotor_bemt.report_and_recommendation(opt, args.report_levels)
        stage = rotor_bemt.run_follow_up(opt, problem, args.stage_budget)
        summary = rotor_bemt.summarise(problem, opt.best, stage)
        print(f"\n{problem.n_calls} rotor evaluations; summary: {summary}")
    (folder / "rotor_run.txt").write_text(text.getvalue())
    full = opt.archive.analyze(maximize=True, levels=args.report_levels, noise_multiples=(2.0,))
    plots.save_all(full, rows, opt.archive, folder=folder, objective="figure of merit", maximize=True)
    eps = 2.0 * float(full.noise.level)
    plots.plot_proximity_map(
        full, objective="figure of merit", smoothed_eps=eps, path=folder / "proximity_map_smoothed.png"
    )
    if full.projection is not None:
        plots.plot_cliff(full, objective="figure of merit", smoothed_eps=eps, path=folder / "cliff_smoothed.png")
    plots.plot_persistence(full, objective="figure of merit", full_range=True, path=folder / "persistence_full.png")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--only", choices=("idea", "paper-1d", "rotor"), help="make one group only")
    args = parser.parse_args()
    IMG.mkdir(parents=True, exist_ok=True)
    if args.only in (None, "idea"):
        idea_figure(IMG / "idea.png")
    if args.only in (None, "paper-1d"):
        paper_1d_figures(IMG / "paper_1d")
    if args.only in (None, "rotor"):
        rotor_figures(IMG / "rotor")
    print(f"figures written under {IMG}")


if __name__ == "__main__":
    main()
