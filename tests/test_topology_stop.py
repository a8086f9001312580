"""TopologyConvergence on synthetic history rows (the rule never analyses; it reads rows)."""

from __future__ import annotations

import logging
from types import SimpleNamespace

import pytest

from tao_opt.space import SearchSpace
from tao_opt.stopping.base import StopRule
from tao_opt.stopping.topology import TopologyConvergence


def row(gen, *, n_points=100, noise=0.01, c=2.0, exact=1, erm=1, interior=True, best_is_max=True, best=1.0,
        prominences=(0.5,), basin=True, deterministic=False):
    return {
        "basin_fits": basin, "basin_smooth": basin, "basin_ratio": 1.0, "basin_points": 30,
        "basin_model": "full quadratic", "deterministic": deterministic, "noise_source": "local",
        "generation": gen, "n_points": n_points, "noise_level": noise, "noise_multiple": c,
        "eps": None if noise is None else c * noise, "persistent_exact": exact, "persistent_erm": erm,
        "best_is_interior": interior, "best_is_persistent_maximum": best_is_max, "best_value": best, "depth": 4,
        "L": n_points - 1, "interior_prominences": list(prominences), "recommendation": "gradient-ascent",
    }


def run(rows, *, maximize=True, dim=2, best_values=None):
    return SimpleNamespace(
        maximize=maximize, n_evaluations=sum(r["n_points"] for r in rows), generation=len(rows),
        history=rows, best_values=[r["best_value"] for r in rows] if best_values is None else best_values,
        space=SearchSpace.from_bounds([(0, 1)] * dim),
    )


def test_is_a_stop_rule_with_its_name():
    rule = TopologyConvergence()
    assert isinstance(rule, StopRule) and rule.name == "topology-convergence"
    assert rule.generations == 2 and rule.noise_multiple == 2.0 and rule.curve == "exact"


def test_stops_after_k_agreeing_generations_with_the_figures():
    rule = TopologyConvergence()
    rows = [row(0, exact=3, best=0.995), row(1, best=0.998), row(2, best=1.0)]
    reason = rule.check(run(rows))
    assert reason is not None and reason.rule == "topology-convergence"
    assert reason.figures["noise_level"] == 0.01 and reason.figures["eps"] == pytest.approx(0.02)
    assert reason.figures["improvement"] == pytest.approx(0.005)
    assert "0.02" in reason.message and "N_L = 0.01" in reason.message


def test_needs_k_plus_one_generations_and_k_agreeing():
    rule = TopologyConvergence(generations=2)
    assert rule.check(run([row(0), row(1)])) is None  # no generation before the window
    assert rule.check(run([row(0), row(1, exact=2), row(2)])) is None  # only 1 of the last 2 agree
    assert TopologyConvergence(generations=1).check(run([row(0), row(1, exact=2), row(2)])) is not None


def test_improvement_of_at_least_noise_level_continues():
    rule = TopologyConvergence(stall=True)
    assert rule.check(run([row(0, best=0.98), row(1, best=0.985), row(2, best=0.99)])) is None  # +0.01 = N_L
    assert rule.check(run([row(0, best=0.98), row(1, best=0.985), row(2, best=0.9899)])) is not None


def test_minimisation_improvement_sign():
    rule = TopologyConvergence(stall=True)
    rows = [row(0, best=1.02), row(1, best=1.01), row(2, best=1.0)]
    assert rule.check(run(rows, maximize=False)) is None  # improved by 0.02 > N_L
    rows = [row(0, best=1.005), row(1, best=1.002), row(2, best=1.0)]
    assert rule.check(run(rows, maximize=False)) is not None


@pytest.mark.parametrize("bad", [
    dict(exact=2), dict(exact=0), dict(interior=False, best_is_max=False), dict(best_is_max=False),
    dict(n_points=14), dict(noise=None),
])
def test_no_stop_when_a_condition_fails(bad):
    rule = TopologyConvergence()
    rows = [row(0), row(1, **bad), row(2, **bad)]
    assert rule.check(run(rows)) is None


def test_min_points_default_and_explicit():
    rows = [row(0, n_points=15), row(1, n_points=15), row(2, n_points=15)]
    assert TopologyConvergence().check(run(rows, dim=2)) is not None  # 5 (N + 1) = 15
    assert TopologyConvergence().check(run(rows, dim=3)) is None  # 20
    assert TopologyConvergence(min_points=16).check(run(rows, dim=2)) is None


def test_unknown_noise_waits_logs_info_and_user_level_decides(caplog):
    rows = [row(0, noise=None, exact=None, erm=None), row(1, noise=None, exact=None, erm=None),
            row(2, noise=None, exact=None, erm=None)]
    with caplog.at_level(logging.INFO, logger="tao_opt.stopping.topology"):
        assert TopologyConvergence().check(run(rows)) is None
    assert "cannot be estimated" in caplog.text
    # a user noise level: the exact count is recomputed from the stored prominences (0.5 > 2 * 2 * 0.01)
    reason = TopologyConvergence(noise_level=0.01).check(run(rows))
    assert reason is not None and reason.figures["noise_level"] == 0.01
    # named as the user's (it was labelled with the row's "local, repeats near the best")
    assert reason.figures["noise_source"].startswith("user") and "N_L = 0.01, user" in reason.message
    # a noise level so large that the one peak (prominence 0.5) no longer persists
    assert TopologyConvergence(noise_level=0.2).check(run(rows)) is None


def test_recount_at_another_noise_multiple_from_prominences():
    rows = [row(0, prominences=(0.5, 0.05)), row(1, exact=2, prominences=(0.5, 0.05)),
            row(2, exact=2, prominences=(0.5, 0.05))]
    assert TopologyConvergence(noise_multiple=2.0).check(run(rows)) is None  # rows at c = 2: 2 maxima
    # at c = 3 the second peak (0.05 <= 2 * 3 * 0.01) no longer persists
    assert TopologyConvergence(noise_multiple=3.0).check(run(rows)) is not None


def test_erm_curve_reads_the_erm_count():
    rows = [row(0), row(1, erm=3), row(2, erm=3)]
    assert TopologyConvergence().check(run(rows)) is not None
    assert TopologyConvergence(curve="erm").check(run(rows)) is None


def test_erm_rows_at_another_multiple_do_not_agree_and_warn(caplog):
    rows = [row(0), row(1), row(2)]
    with caplog.at_level(logging.WARNING, logger="tao_opt.stopping.topology"):
        assert TopologyConvergence(curve="erm", noise_multiple=3.0).check(run(rows)) is None
    assert "cannot be" in caplog.text


def test_decides_from_history_alone_like_a_resumed_run():
    rows = [row(0, exact=2), row(1), row(2)]
    first = TopologyConvergence().check(run(rows))
    again = TopologyConvergence().check(run(list(rows)))
    assert first is not None and again is not None and first.figures == again.figures


@pytest.mark.parametrize("kw,word", [
    (dict(generations=0), "generations"), (dict(generations=1.5), "generations"),
    (dict(noise_multiple=0.0), "noise_multiple"), (dict(noise_multiple=float("inf")), "noise_multiple"),
    (dict(curve="tight"), "curve"), (dict(min_points=0), "min_points"), (dict(noise_level=-0.1), "noise_level"), (dict(noise_level=float("inf")), "noise_level"),
    (dict(elite="always"), "elite"), (dict(elite_tolerance=0.0), "elite_tolerance"),
    (dict(elite_tolerance=float("nan")), "elite_tolerance"), (dict(elite_generations=0), "elite_generations"),
    (dict(sparse_points=0), "sparse_points"),
])
def test_rejects_bad_arguments(kw, word):
    with pytest.raises(ValueError, match=word):
        TopologyConvergence(**kw)


def elite_rows(elites, *, n_points=100, best=1.0):
    rows = [row(i, n_points=n_points, best=best) for i in range(len(elites))]
    for r, e in zip(rows, elites):
        r["elite_mean"], r["elite_size"] = e, 15
    return rows


#: The elite condition always, 1 N_L over the two generations of the window (the default before the
#: landscape-corrected noise level; README.md, "The stop-rule study").
ALWAYS = dict(elite=True, elite_tolerance=1.0, elite_generations=None, stall=True)


def test_default_elite_condition_is_sparse_over_one_generation_at_2_5_noise_levels():
    default = TopologyConvergence()
    assert default.elite == "sparse" and default.elite_tolerance == 2.5 and default.elite_generations == 1
    # the elite condition is part of the stall test, which is off by default (the basin test is the evidence):
    # the default rule stops on climbing rows that agree, without reading the elite mean
    assert default.stall is False and default.basin is True
    climbing = (0.90, 0.93, 0.96)  # +0.03 = 3 N_L per generation
    reason = default.check(run(elite_rows(climbing, n_points=150), dim=5))
    assert reason is not None and reason.figures["stall_required"] is False
    assert reason.figures["elite_improvement"] is None
    # with the stall test the default elite settings apply
    rule = TopologyConvergence(stall=True)
    # 5-D: (N + 1) 2^N = 192 points. Below it one agreeing generation whose elite mean rose by < 2.5 N_L stops
    climbing = (0.90, 0.93, 0.96)  # +0.03 = 3 N_L per generation
    assert rule.check(run(elite_rows(climbing, n_points=150), dim=5)) is None
    slower = (0.90, 0.92, 0.944)  # +0.024 = 2.4 N_L in the last generation
    reason = rule.check(run(elite_rows(slower, n_points=150), dim=5))
    assert reason is not None and reason.figures["generations"] == 1 and reason.figures["elite_condition"] is True
    assert reason.figures["elite_improvement"] == pytest.approx(0.024)
    # at 192 points and above the plain rule decides: two agreeing generations, best value stalled
    reason = rule.check(run(elite_rows(climbing, n_points=192), dim=5))
    assert reason is not None and reason.figures["generations"] == 2 and reason.figures["elite_condition"] is False


def test_elite_mean_stall_is_required_when_always_on_and_not_with_elite_false():
    rows = elite_rows((0.90, 0.93, 0.955))  # the elite mean still climbs: +0.055 over the window, 5.5 N_L
    rule = TopologyConvergence(**ALWAYS)
    assert TopologyConvergence(elite=False, stall=True).check(run(rows)) is not None
    assert rule.check(run(rows)) is None
    rows[0]["elite_mean"] = 0.95  # +0.005 < N_L over the window
    reason = rule.check(run(rows))
    assert reason is not None and reason.figures["elite_improvement"] == pytest.approx(0.005)
    assert reason.figures["generations"] == 2 and reason.figures["elite_condition"] is True
    assert "15 best values" in reason.message and "< 1 N_L" in reason.message
    for r in rows:  # minimisation: the elite mean must fall by less than N_L
        r["best_value"] = 1.0
    rows[0]["elite_mean"], rows[2]["elite_mean"] = 1.02, 1.0
    assert rule.check(run(rows, maximize=False, best_values=[1.0] * 3)) is None
    rows[0]["elite_mean"] = 1.005
    assert rule.check(run(rows, maximize=False, best_values=[1.0] * 3)) is not None


def test_elite_tolerance_and_elite_generations():
    rows = elite_rows((0.90, 0.93, 0.955))  # +0.055 over two generations, +0.025 in the last one
    assert TopologyConvergence(stall=True, elite=True, elite_generations=None, elite_tolerance=5.0).check(run(rows)) is None
    assert TopologyConvergence(stall=True, elite=True, elite_generations=None, elite_tolerance=6.0).check(run(rows)) is not None
    one = TopologyConvergence(stall=True, elite=True, elite_generations=1, elite_tolerance=2.0)
    assert one.check(run(rows)) is None  # +0.025 >= 2 N_L
    reason = TopologyConvergence(stall=True, elite=True, elite_generations=1, elite_tolerance=3.0).check(run(rows))
    assert reason is not None and reason.figures["generations"] == 1
    assert reason.figures["elite_improvement"] == pytest.approx(0.025)
    assert "consecutive generation exactly" in reason.message
    # one agreeing generation is enough with elite_generations=1: the row before may disagree
    rows[1]["persistent_exact"], rows[1]["interior_prominences"] = 2, [0.5, 0.4]
    assert TopologyConvergence(stall=True, elite=True, elite_generations=None, elite_tolerance=6.0).check(run(rows)) is None
    assert TopologyConvergence(stall=True, elite=True, elite_generations=1, elite_tolerance=3.0).check(run(rows)) is not None
    # without the elite condition, elite_generations plays no part: generations decides
    assert TopologyConvergence(stall=True, elite=False, elite_generations=1).check(run(rows)) is None


def test_sparse_elite_is_required_only_below_n_plus_1_times_2_to_the_n_points():
    rule = TopologyConvergence(stall=True, elite="sparse", elite_tolerance=1.0, elite_generations=None)
    climbing = (0.90, 0.93, 0.96)  # +0.03 = 3 N_L per generation
    # 4-D: (N + 1) 2^N = 80 points. Below it the elite must stall; at 80 and above the plain rule decides.
    assert rule.check(run(elite_rows(climbing, n_points=79), dim=4)) is None
    reason = rule.check(run(elite_rows(climbing, n_points=80), dim=4))
    assert reason is not None and reason.figures["elite_condition"] is False
    assert reason.figures["elite_improvement"] is None
    # 10-D: 11 * 1024 = 11264 points, so 2,000 points are sparse
    assert rule.check(run(elite_rows(climbing, n_points=2000), dim=10)) is None
    reason = rule.check(run(elite_rows((0.950, 0.952, 0.954), n_points=2000), dim=10))
    assert reason is not None and "11264" in reason.message
    # an explicit limit
    assert TopologyConvergence(stall=True, elite="sparse", sparse_points=50).check(
        run(elite_rows(climbing, n_points=60), dim=10)) is not None


def test_history_survives_a_resume_and_the_resumed_run_decides_alike(tmp_path):
    import numpy as np

    from tao_opt.ga.optimizer import TAOptimizer

    rng = np.random.default_rng(7)
    path = tmp_path / "run.sqlite"

    def f(x):
        return 1.0 - float(np.sum((np.asarray(x) - 0.6) ** 2)) + 0.01 * rng.standard_normal()

    opt = TAOptimizer([(0, 1)] * 2, population_size=20, seed=3, archive=path)
    while not opt.stop():
        cs = opt.ask()
        opt.tell(cs, [f(c.x) for c in cs])
    decision = opt.stop()
    assert decision.rules[0] == "topology-convergence" and opt.n_evaluations < 1000
    history = opt.history
    opt.archive.close()
    again = TAOptimizer([(0, 1)] * 2, population_size=20, seed=3, archive=path)
    strip = lambda rows: [{k: v for k, v in r.items() if not k.endswith("_seconds")} for r in rows]
    assert strip(again.history) == strip(history) and len(history) == opt.generation
    assert again.stop().rules == decision.rules
    assert again.stop().reasons[0].figures == decision.reasons[0].figures


def test_no_stop_without_one_smooth_basin_and_the_message_says_which_count_decided():
    rule = TopologyConvergence()
    rows = [row(g, basin=(g != 2)) for g in range(5)]
    assert rule.check(run(rows[:4])) is None  # generation 2 in the window: its best points are not one smooth basin
    reason = rule.check(run(rows))
    assert reason is not None
    assert "exact curve, 1 persistent" in reason.message and "full quadratic model of the 30 best points" in reason.message
    assert reason.figures["basin_fits"] is True
    assert TopologyConvergence(basin=False).check(run(rows[:4])) is not None


def test_noise_free_rows_stop_without_the_stall_test():
    rule = TopologyConvergence(stall=True)
    climbing = [row(g, best=float(g), noise=1e-9, deterministic=True) for g in range(3)]
    reason = rule.check(run(climbing))
    assert reason is not None and reason.figures["stall_required"] is False
    noisy = [row(g, best=float(g), noise=1e-9) for g in range(3)]
    assert rule.check(run(noisy)) is None  # noisy data: the best value still climbs by more than N_L


def test_user_declared_noise_free_objective_stops_on_topology_while_climbing():
    rows = [row(g, best=float(g), noise=0.05) for g in range(3)]  # the rows' own estimate says noisy
    assert TopologyConvergence(stall=True).check(run(rows)) is None  # climbs by 1 > N_L per generation
    reason = TopologyConvergence(stall=True, noise_level=0).check(run(rows))
    assert reason is not None and reason.figures["stall_required"] is False
    assert reason.figures["noise_level"] == pytest.approx(1e-9 * 2.0)
