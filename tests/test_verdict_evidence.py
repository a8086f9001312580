"""The evidence a verdict needs: the noise measured near the best point without selection
bias, a located optimum (in value), a significant slope for a one-sided verdict, and stop
rules that do not decide on a whole-data noise fallback."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pytest

from tao_opt import TAOptimizer
from tao_opt.archive import Archive
from tao_opt.monitor import default_replicate_budget, default_replicate_dof
from tao_opt.space import as_space
from tao_opt.stages import RidgelineExtrapolation
from tao_opt.stopping import BoundaryConvergence, FewMaximaConvergence, MaxGenerations, TopologyConvergence
from tao_opt.topology.basin import elite_indices, local_noise_level, quadratic_basin
from tao_opt.topology.duplicates import merge_duplicates


def level_of(sd: float) -> float:
    return 2.0 * sd / math.sqrt(math.pi)


def test_repeats_chosen_by_place_measure_the_noise_without_the_elite_exit_bias():
    """Repeats of the noisy best points, then the elite by mean: a point whose repeats disagree
    gets a worse mean and leaves a value-chosen elite, so pooling only the elite's repeats
    underestimates the noise. Pooled by place, the median over seeds is within 15 % of the truth."""
    ratios = []
    sd = 0.01
    for seed in range(30):
        rng = np.random.default_rng(seed)
        U = np.clip(0.5 + 0.1 * rng.standard_normal((300, 2)), 0, 1)
        f = 1.0 - np.sum((U - 0.5) ** 2, axis=1)
        y = f + sd * rng.standard_normal(len(U))
        best = np.argsort(-y)[:12]
        U = np.vstack([U, np.repeat(U[best], 1, axis=0)])
        y = np.append(y, 1.0 - np.sum((U[-12:] - 0.5) ** 2, axis=1) + sd * rng.standard_normal(12))
        m = merge_duplicates(U, y)
        local = local_noise_level(m.X, m.y, m.counts, m.spread, elite_indices(m.y, 15))
        assert local.method == "repeats near the best"
        ratios.append(local.level / level_of(sd))
    assert 0.85 <= float(np.median(ratios)) <= 1.15


def _ellipsoid_elite(seed: int, sd: float, condition: float = 1e3, n: int = 2, m: int = 60):
    rng = np.random.default_rng(seed)
    weights = condition ** (np.arange(n) / (n - 1))
    U = 0.5 + 0.1 * rng.standard_normal((m, n)) / np.sqrt(weights) * 3
    f = 1.0 - np.sum(weights * (U - 0.5) ** 2, axis=1) * 30
    y = f + sd * rng.standard_normal(m)
    return U, y


def test_an_ill_conditioned_basin_is_located_in_value():
    """Condition number 1,000: along the flat axis the data cannot pin the optimum's place, but
    the value lost by that uncertainty is below the noise, which is what the verdict needs."""
    fits = 0
    for seed in range(20):
        U, y = _ellipsoid_elite(seed, 0.002)
        b = quadratic_basin(U, y, elite_indices(y, len(y)), level_of(0.002))
        fits += b.fits
    assert fits >= 16


def test_noise_that_drowns_the_basin_shape_is_not_a_basin():
    fits = 0
    for seed in range(20):
        U, y = _ellipsoid_elite(seed, 0.002)
        y = y + 20.0 * np.random.default_rng(100 + seed).standard_normal(len(y))
        b = quadratic_basin(U, y, elite_indices(y, len(y)), level_of(20.0))
        fits += b.fits
    assert fits <= 2


def test_slope_is_significant_on_a_rising_plane_and_not_on_noise():
    sloped_plane = sloped_noise = 0
    for seed in range(40):
        rng = np.random.default_rng(seed)
        U = rng.random((60, 3))
        plane = U @ np.array([1.0, 0.5, 0.0]) + 0.02 * rng.standard_normal(60)
        noise = 0.02 * rng.standard_normal(60)
        sloped_plane += quadratic_basin(U, plane, elite_indices(plane, 60), level_of(0.02)).sloped
        sloped_noise += quadratic_basin(U, noise, elite_indices(noise, 60), level_of(0.02)).sloped
    assert sloped_plane == 40
    assert sloped_noise <= 3  # about 1 % of 40 expected at BASIN_ALPHA = 0.01


@dataclass
class Run:
    history: list[dict[str, Any]]
    maximize: bool = True
    n_evaluations: int = 300
    generation: int = 3
    space: Any = field(default_factory=lambda: as_space([(0.0, 1.0)] * 2))

    @property
    def best_values(self) -> list[float]:
        return [r["best_value"] for r in self.history]


def _rows(source: str, **extra: Any) -> list[dict[str, Any]]:
    base = dict(
        n_points=200, noise_level=0.01, noise_multiple=2.0, noise_source=source, persistent_exact=1,
        best_is_persistent_maximum=True, best_is_interior=True, basin_fits=True, basin_smooth=True,
        basin_sloped=True, recommendation="gradient-ascent", best_value=1.0, deterministic=False,
    )
    base.update(extra)
    return [dict(base, generation=g) for g in range(4)]


@pytest.mark.parametrize("source, stops", [("local", True), ("user", True), ("data", False), ("repeats", False)])
def test_single_maximum_rule_decides_only_on_noise_measured_near_the_best(source, stops):
    rule = TopologyConvergence()
    assert (rule.check(Run(_rows(source))) is not None) is stops
    # without the basin test (the stoppers' configuration) the whole-data level serves
    assert TopologyConvergence(basin=False).check(Run(_rows(source))) is not None


@pytest.mark.parametrize("source, stops", [("local", True), ("data", False)])
def test_few_maxima_and_boundary_rules_need_the_local_noise_too(source, stops):
    few = _rows(source, persistent_exact=3, recommendation="multistart-gradient-ascent")
    assert (FewMaximaConvergence().check(Run(few)) is not None) is stops
    side = _rows(source, recommendation="ridgeline-extrapolation", best_is_interior=False)
    assert (BoundaryConvergence().check(Run(side)) is not None) is stops


def test_the_few_maxima_message_says_which_count_decided_with_its_figures():
    """Issue 13 item 3: the stop message names the count that decided (the exact curve) with its eps,
    the noise level and where it was measured, and the basin fit it relied on."""
    few = _rows(
        "local", persistent_exact=3, recommendation="multistart-gradient-ascent", eps=0.02,
        noise_method="repeats at the best point", basin_model="full quadratic", basin_points=60, basin_ratio=1.13,
    )
    reason = FewMaximaConvergence().check(Run(few))
    assert reason is not None
    assert "3 interior maxima persisted at eps = 0.02 (count: exact curve; N_L = 0.01, local, repeats at" in reason.message
    assert "a full quadratic model of the 60 best points fits them within the noise (residual 1.1 x noise sd)" in (
        reason.message
    )
    assert reason.figures["count"] == "exact" and reason.figures["eps"] == 0.02
    assert reason.figures["basin_ratio"] == 1.13 and reason.figures["persistent_exact"] == 3


def test_a_one_sided_verdict_needs_a_significant_slope():
    side = _rows("local", recommendation="ridgeline-extrapolation", best_is_interior=False)
    assert BoundaryConvergence().check(Run(side)) is not None
    flat = _rows("local", recommendation="ridgeline-extrapolation", best_is_interior=False, basin_sloped=False)
    assert BoundaryConvergence().check(Run(flat)) is None


def test_sparse_data_does_not_shorten_the_window_without_the_stall_test():
    """Below (N + 1) 2^N points the elite condition used a one-generation window; it belongs to the
    stall test, so with the default (no stall test) two agreeing generations are needed."""
    rows = _rows("local", n_points=40)
    rule = TopologyConvergence()
    assert rule.check(Run(rows[:2])) is None  # one agreeing generation after the first row
    assert rule.check(Run(rows[:3])) is not None


def test_monitor_asks_for_replicates_until_the_local_noise_has_its_degrees_of_freedom():
    def f(x):
        return -float(np.sum((np.asarray(x) - 0.3) ** 2)) + 0.01 * rng.standard_normal()

    rng = np.random.default_rng(3)
    opt = TAOptimizer([(-1.0, 1.0)] * 2, seed=3, stop_rules=[MaxGenerations(12)])
    while not opt.stop():
        for c in opt.ask():
            opt.tell(c, f(c.x))
    replicates = [r for r in opt.archive.records() if r.source == "replicate"]
    assert 2 * 3 <= len(replicates) <= default_replicate_budget(2)
    dofs = [r.get("noise_local_dof") or 0 for r in opt.history if r.get("noise_local_method") == "repeats near the best"]
    assert max(dofs) >= default_replicate_dof(2)


def test_a_ridgeline_that_finds_nothing_above_its_start_hands_the_run_back():
    """The data's best point sits at the top of a bowl inside the data: extrapolating along a
    direction finds nothing above the start, so the stage hands back to the GA instead of ending."""
    rng = np.random.default_rng(11)
    space = as_space([(0.0, 1.0)] * 2)

    def f(x):
        return -float(np.sum((np.asarray(x) - 0.3) ** 2)) + 0.002 * rng.standard_normal()

    arch = Archive(space=space)
    X0 = rng.uniform(0.0, 0.6, (120, 2))
    arch.add_evaluated(X0, [f(x) for x in X0])
    X, y = arch.points()
    st = RidgelineExtrapolation(X[int(np.argmax(y))], [1.0, 1.0], archive=arch, space=space, noise_level=0.00226,
                                seed=0, max_evaluations=200)
    while not st.stop():
        cs = st.ask()
        if not cs:
            break
        st.tell(cs, [f(c.x) for c in cs])
    assert st.stop().rules == ["hand-back"]
    assert "hands the run back" in st.stop().reasons[0].message


def test_noise_growing_away_from_the_optimum_is_measured_at_the_best_point():
    """Noise ``0.05 |x - x*| Z`` (zero at the optimum, as sphere-distance): the local level the
    decisions use is, in the median over the rows, within a factor 2 of the truth at the row's best
    point (the issue's target), and so it is where it is the best point's own repeats."""
    x_opt = np.array([0.3, -0.2])
    ratios, own = [], []
    for seed in range(6):
        rng = np.random.default_rng(50 + seed)

        def f(x):
            d = float(np.linalg.norm(np.asarray(x) - x_opt))
            return -(d**2) + 0.05 * d * rng.standard_normal()

        opt = TAOptimizer([(-1.0, 1.0)] * 2, seed=seed, stop_rules=[MaxGenerations(10)])
        while not opt.stop():
            for c in opt.ask():
                opt.tell(c, f(c.x))
        for row in opt.history:
            if row.get("noise_source") == "local":
                assert row["noise_level"] == row["noise_local"]
                d = float(np.linalg.norm(np.asarray(row["best_x"]) - x_opt))
                ratios.append(row["noise_local"] / level_of(0.05 * d))
                if row["noise_local_method"] == "repeats at the best point":
                    own.append(ratios[-1])
    assert len(ratios) >= 30 and own
    assert 0.5 <= float(np.median(ratios)) <= 2.0, sorted(ratios)
    assert 0.5 <= float(np.median(own)) <= 2.0, own  # a few degrees of freedom each: the median, not each


def test_a_replicate_is_the_evaluated_point_bit_for_bit_so_a_noise_free_objective_shows_itself():
    # the replicate was asked at the cleaned point's coordinates, which differed from the evaluated point
    # in the last bit (4e-16 here): the noise-free value differed too (by 1e-15), no repeat was exact,
    # and the run spent its replicate budget (11 evaluations by generation 5) treating it as noisy
    def valley(x):
        z = np.asarray(x) - 0.37
        return float(np.sum(100 * (z[1:] - z[:-1] ** 2) ** 2 + (1 - z[:-1]) ** 2))

    opt = TAOptimizer([(-5, 5)] * 10, seed=0, maximize=False, max_evaluations=400)
    while opt.generation < 5 and not opt.stop():
        for c in opt.ask():
            opt.tell(c, valley(c.x))
    assert opt.history[-1]["deterministic"] is True
    (rep,) = opt.archive.records(source="replicate")  # one repeat shows it, and no more are asked
    originals = [r for r in opt.archive.records(status="evaluated") if r.source != "replicate"]
    assert any(np.array_equal(r.x, rep.x) and r.value == rep.value for r in originals)


def _floor_data(seed: int) -> tuple[np.ndarray, np.ndarray]:
    """GA-like data along the floor of a rotated ellipsoid of condition 1,000 (2-D), noise sd 0.003,
    with 6 repeats of the best point (the monitor's replicates)."""
    th = 0.6
    R = np.array([[math.cos(th), -math.sin(th)], [math.sin(th), math.cos(th)]])
    rng = np.random.default_rng(seed)
    U = 0.5 + np.c_[rng.uniform(-0.3, 0.3, 400), 0.02 * rng.standard_normal(400)] @ R

    def f(P: np.ndarray) -> np.ndarray:
        Z = (P - 0.5) @ R.T
        return 1.0 - (Z**2 * np.array([1.0, 1000.0])).sum(axis=1)

    U = np.vstack([U, np.repeat(U[np.argmax(f(U))][None], 6, axis=0)])
    return U, f(U) + 0.003 * rng.standard_normal(len(U))


def _two_peak_data(seed: int, h2: float) -> tuple[np.ndarray, np.ndarray]:
    """Data concentrated on two narrow peaks (heights 1 and ``h2``), noise sd 0.003, 6 repeats of the best."""
    rng = np.random.default_rng(seed)

    def f(P: np.ndarray) -> np.ndarray:
        a = np.exp(-np.sum((P - 0.3) ** 2, axis=1) / 0.01)
        return np.maximum(a, h2 * np.exp(-np.sum((P - 0.7) ** 2, axis=1) / 0.01))

    U = np.vstack([
        rng.random((100, 2)),
        np.clip(0.3 + 0.06 * rng.standard_normal((150, 2)), 0, 1),
        np.clip(0.7 + 0.06 * rng.standard_normal((150, 2)), 0, 1),
    ])
    U = np.vstack([U, np.repeat(U[np.argmax(f(U))][None], 6, axis=0)])
    return U, f(U) + 0.003 * rng.standard_normal(len(U))


def _dip_data(seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Two maxima along one narrow floor (cross-floor curvature 3,000), 0.05 apart in height, a dip of 0.3
    between them (100 times the noise sd 0.003), 6 repeats of the best: a metric fitted to the best points
    squeezes the floor's direction, and its graph steps over the dip."""
    rng = np.random.default_rng(seed)
    U = np.c_[rng.uniform(0.1, 0.9, 600), 0.5 + 0.01 * rng.standard_normal(600)]

    def f(P: np.ndarray) -> np.ndarray:
        x, y = P.T
        return np.where(x < 0.55, 1.0, 0.95) - 0.3 * np.exp(-(((x - 0.55) / 0.04) ** 2)) - 3000 * (y - 0.5) ** 2 \
            - 0.05 * (x - 0.3) ** 2

    U = np.vstack([U, np.repeat(U[np.argmax(f(U))][None], 6, axis=0)])
    return U, f(U) + 0.003 * rng.standard_normal(len(U))


def _trench_data(seed: int, width: float) -> tuple[np.ndarray, np.ndarray]:
    """One narrow floor (cross-floor curvature 3,000) crossed by a trench 0.3 deep and ``width`` wide, so
    two maxima within 2 to 3 eps of each other in height (a second review's counterexample)."""
    rng = np.random.default_rng(seed)
    U = np.c_[rng.uniform(0.1, 0.9, 600), 0.5 + 0.01 * rng.standard_normal(600)]

    def f(P: np.ndarray) -> np.ndarray:
        x, y = P.T
        return 1.0 - 0.3 * np.exp(-(((x - 0.55) / width) ** 2)) - 3000 * (y - 0.5) ** 2 - 0.2 * (x - 0.3) ** 2

    U = np.vstack([U, np.repeat(U[np.argmax(f(U))][None], 6, axis=0)])
    return U, f(U) + 0.003 * rng.standard_normal(len(U))


def test_the_basin_models_metric_links_an_ill_conditioned_floor_and_keeps_separate_maxima_apart():
    """On the floor of an ill-conditioned bowl the graph in normalised coordinates links floor points to
    the walls: 2 to 5 persistent maxima at 2 N_L for one basin. In the fitted model's metric one persists,
    in each of 6 seeds. Two round peaks, two maxima behind a dip along one floor, and a floor crossed by
    a narrow trench never count one there."""
    from tao_opt.monitor import TopologyMonitor

    space = [(0.0, 1.0), (0.0, 1.0)]
    whole, metric = [], []
    for seed in range(6):
        row = TopologyMonitor().diagnose(*_floor_data(seed), space=space, maximize=True, generation=0)
        assert row["basin_fits"] and row["best_is_interior"]
        whole.append(row["persistent_exact"])
        metric.append(row["persistent_metric"])
    assert metric == [1] * 6
    assert min(whole) >= 2  # the count the rule used alone before
    separate = [_two_peak_data(seed, h2) for h2 in (0.95, 0.999) for seed in range(3)]
    separate += [_dip_data(seed) for seed in range(6)]
    separate += [_trench_data(seed, width) for seed, width in ((2, 0.04), (7, 0.03), (3, 0.01))]
    for U, J in separate:
        row = TopologyMonitor().diagnose(U, J, space=space, maximize=True, generation=0)
        assert row["persistent_exact"] >= 2 and row["persistent_metric"] != 1
        assert row["recommendation"] != "gradient-ascent"


def test_a_single_maximum_in_the_basin_metric_stops_and_says_which_count_decided():
    rows = [
        {
            "generation": g, "n_points": 406, "noise_level": 0.003, "noise_multiple": 2.0, "eps": 0.006,
            "noise_source": "local", "persistent_exact": 4, "persistent_erm": 4, "best_is_interior": True,
            "best_is_persistent_maximum": True, "basin_fits": True, "basin_points": 30,
            "basin_model": "full quadratic", "basin_ratio": 1.0, "best_value": 1.0, "interior_prominences": [0.5] * 4,
            "curve": "exact", "metric_points": 60,
            "metric_prominences": [0.5, 0.01], "persistent_metric": 1, "depth": None,
        }
        for g in range(3)
    ]
    view = Run(rows)
    reason = TopologyConvergence().check(view)
    assert reason is not None and reason.figures["count"] == "basin metric"
    assert reason.figures["persistent_metric"] == 1
    assert "metric of the basin model of the 60 best points, 1 persistent" in reason.message
    assert "exact curve counts 4" in reason.message and reason.figures["metric_points"] == 60
    assert TopologyConvergence(noise_multiple=3.0).check(view) is None  # the row's count is at c = 2
    # a second maximum there, no basin, an interior best point missing, or a row at another N_L: no stop
    for change in ({"persistent_metric": 2}, {"basin_fits": False}, {"best_is_interior": False},
                   {"persistent_metric": None}):
        assert TopologyConvergence().check(Run([{**r, **change} for r in rows])) is None
