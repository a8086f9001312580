"""The noisy-hill final-value check over ten seeds (moved here from tests/test_pipeline.py, which keeps five).

``tao_opt.maximize`` on ``f(x) = exp(-|x - 0.2|^2 / 0.5) + N(0, 0.02^2)`` in ``[-1, 1]^3``
(population 30, ``max_evaluations`` 600 by default), seeds 0 to 9 (noise generator
seeded ``1000 + seed``). A seed *hits* when the noise-free value of the answer is within
``2 N_L`` of the maximum 1, with ``N_L = 2 sd / sqrt(pi)`` (0.0451). Target: at least 9 hits
of 10; the script prints one line per seed and exits 1 when the target is missed.

    python benchmarks/bench_noisy_hill.py [--budget 600] [--seeds 10]
"""

from __future__ import annotations

import argparse
import math
import sys
import time

import numpy as np

import tao_opt

SD = 0.02
NL = 2 * SD / math.sqrt(math.pi)


def one(seed: int, budget: int) -> tuple[bool, float, int, list[str]]:
    """(hit, loss of the answer's noise-free value, evaluations, phases) of one seed."""
    rng = np.random.default_rng(1000 + seed)

    def f(x):
        return float(np.exp(-np.sum((np.asarray(x) - 0.2) ** 2) / 0.5) + rng.normal(0, SD))

    result = tao_opt.maximize(f, [(-1, 1)] * 3, seed=seed, progress=False, max_evaluations=budget, population_size=30)
    loss = 1.0 - float(np.exp(-np.sum((result.x - 0.2) ** 2) / 0.5))
    return loss < 2 * NL, loss, int(result.nfev), list(result.phases)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--budget", type=int, default=600)
    parser.add_argument("--seeds", type=int, default=10)
    args = parser.parse_args(argv)
    hits = 0
    for seed in range(args.seeds):
        t0 = time.process_time()
        hit, loss, nfev, phases = one(seed, args.budget)
        hits += hit
        print(f"seed {seed}: loss {loss:.4f} (2 N_L = {2 * NL:.4f}) {'hit' if hit else 'MISS'}, {nfev} evaluations, "
              f"phases {'/'.join(phases)}, {time.process_time() - t0:.1f} s CPU")
    need = math.ceil(0.9 * args.seeds)
    print(f"{hits} of {args.seeds} within 2 N_L (target >= {need})")
    return 0 if hits >= need else 1


if __name__ == "__main__":
    sys.exit(main())
