"""A small end-to-end tao-opt run: ask/tell on a noisy 3-D function.

    python examples/quickstart.py

The objective has one smooth peak plus noise, as an expensive, noisy
simulation would: the GA explores, the topological analysis of its archive
tells when one persistent interior maximum remains, and the run stops there.
"""

from __future__ import annotations

import logging

import numpy as np

from tao_opt import TAOptimizer
from tao_opt.stopping import MaxEvaluations


def noisy_peak(x: np.ndarray, rng: np.random.Generator) -> float:
    """A bowl-shaped peak at (0.3, -0.2, 0.5) with 1% noise."""
    clean = 1.0 - float(np.sum((x - np.array([0.3, -0.2, 0.5])) ** 2))
    return clean + 0.01 * rng.standard_normal()


def main() -> None:
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    rng = np.random.default_rng(1)
    opt = TAOptimizer([(-1.0, 1.0)] * 3, population_size=30, seed=1)
    opt.stop_rules.append(MaxEvaluations(1500))
    while not opt.stop():
        for candidate in opt.ask():
            opt.tell(candidate, noisy_peak(candidate.x, rng))
        row = opt.history[-1]
        print(f"generation {row['generation']:3d}: {row['n_points']:5d} points, best {row['best_value']:.4f}")
    print("stopped:", opt.stop())
    print("best point:", np.round(opt.best.x, 3), "value", round(opt.best.value, 4))
    print("recommendation:", opt.recommendation)


if __name__ == "__main__":
    main()
