"""A small end-to-end tao-opt run: ask/tell on a noisy 3-D function, GA to final answer.

    python examples/quickstart.py

The objective has one smooth peak plus noise, as an expensive, noisy
simulation would. The plain ask/tell loop below goes through every phase of
the run without knowing them: the GA explores until the topological analysis
of its archive shows one persistent interior maximum, the gradient ascent
that the analysis recommends finishes the job from the GA's best point, a
confirmation compares both when they are within the noise, and ``opt.best`` is
the final answer. The budget (``max_evaluations``) covers all of it.
"""

from __future__ import annotations

import logging

import numpy as np

from tao_opt import TAOptimizer

OPTIMUM = np.array([0.3, -0.2, 0.5])


def peak(x: np.ndarray) -> float:
    """A bowl-shaped peak of height 1 at ``OPTIMUM``."""
    return 1.0 - float(np.sum((x - OPTIMUM) ** 2))


def main() -> None:
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    rng = np.random.default_rng(1)
    opt = TAOptimizer([(-1.0, 1.0)] * 3, population_size=30, seed=1, max_evaluations=1500)
    shown = 0
    while not opt.stop():
        for candidate in opt.ask():
            opt.tell(candidate, peak(candidate.x) + 0.01 * rng.standard_normal())  # 1% noise
        for row in opt.history[shown:]:  # generations are numbered from 0
            print(f"generation {row['generation']:3d}: {row['n_points']:5d} points, best {row['best_value']:.4f}, "
                  f"{row.get('recommendation')}")
        shown = len(opt.history)
    for reason in opt.stop().reasons:
        print(f"[{reason.figures.get('phase')}] {reason.rule}: {reason.message}")
    best = opt.best
    print(f"final answer: {np.round(best.x, 3)} value {best.value:.4f} (noise-free {peak(best.x):.4f}, optimum 1); "
          f"distance to the optimum {np.linalg.norm(best.x - OPTIMUM):.3f}; {opt.n_evaluations} evaluations")


if __name__ == "__main__":
    main()
