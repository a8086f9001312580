"""The default GA operators in a box whose bounds come near the end of the float range."""

from __future__ import annotations

import math
import random

import numpy as np

from tao_opt import TAOptimizer
from tao_opt.ga import operators as ops

# a population the fuzz campaign found in the box [0, 1.7e308] (seed 2574036407): SBX summed two coordinates
# and overflowed, and the optimizer refused its own operators' child as "NaN or infinite"
PARENTS = [1.0585386588290806e308, 3.9660733312104734e307, 1.1616971589329228e308, 1.8756469317564564e307,
           1.3932895421671187e308, 1.69299623247759e308]  # fmt: skip


def test_the_default_operators_give_finite_children_in_the_box_near_the_float_maximum():
    opt = TAOptimizer([(0.0, 1.7e308)], seed=1, population_size=6)
    parents = ops.make_individuals(np.array(PARENTS)[:, None], [0.0] * len(PARENTS), True, list(range(len(PARENTS))))
    bad = 0
    for s in range(3000):
        random.seed(s)
        a, b = (p.clone() for p in random.sample(parents, 2))
        opt._mate(a, b)
        opt._mutate(a)
        bad += not all(math.isfinite(v) and 0.0 <= v <= 1.7e308 for v in (*a, *b))
    assert bad == 0


def test_a_whole_run_in_that_box_ends_with_an_answer():
    for seed in range(5):
        opt = TAOptimizer([(0.0, 1.7e308)], seed=seed, population_size=6, max_evaluations=150)
        rng = np.random.default_rng(seed)
        while not opt.stop():
            cs = opt.ask()
            if not cs:
                break
            for c in cs:
                opt.tell(c, -abs(float(c.x[0]) / 1.7e308 - 0.9) + 1e-3 * float(rng.standard_normal()))
        assert opt.best is not None and 0.0 <= opt.best.x[0] <= 1.7e308


def test_a_coordinate_the_operator_leaves_keeps_its_value_exactly():
    # the round trip through the unit box turned an untouched 0.1 into 0.09999999999999964
    opt = TAOptimizer([(0.0, 1e308), (-5.0, 5.0), (0.1, 0.3)], seed=1)
    start = [5e307, 1.25, 0.1]
    kept = 0
    for s in range(200):
        random.seed(s)
        (ind,) = ops.make_individuals(np.array([start]), [0.0], True, [0])
        opt._mutate(ind)
        for old, new in zip(start, ind):
            assert new == old or abs(new - old) > 1e-12 * max(abs(old), 1.0)
            kept += new == old
    assert kept > 0
