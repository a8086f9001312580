"""The full-quadratic model point of the final confirmation (design record 0022): it finds the maximum of a
rotated, ill-conditioned quadratic from scattered data, refuses what has no maximum, and never extrapolates
past its data or the box."""

import numpy as np
import pytest

import tao_opt
from helpers.rules import without_one_basin_test
from helpers.landscapes import noisy_ellipsoid
from tao_opt.pipeline import Pipeline
from tao_opt.topology.regression import QUADRATIC_POINTS_PER_COEFFICIENT, quadratic_optimum


def _rotated(n, cond, seed):
    rng = np.random.default_rng(seed)
    Q, _ = np.linalg.qr(rng.standard_normal((n, n)))
    return Q @ np.diag(np.logspace(0, np.log10(cond), n)) @ Q.T


@pytest.mark.parametrize("n", [2, 5])
def test_it_finds_the_maximum_of_a_rotated_ill_conditioned_quadratic(n):
    rng = np.random.default_rng(n)
    H = _rotated(n, 100.0, n)
    top = np.full(n, 0.45)
    U = top + rng.uniform(-0.2, 0.2, (600, n))
    y = -np.einsum("ij,jk,ik->i", U - top, H, U - top)
    center = U[np.argmax(y)]  # the best sample is away from the maximum
    assert np.linalg.norm(center - top) > 1e-3
    u = quadratic_optimum(U, y, center)
    assert u is not None and np.linalg.norm(u - top) < 1e-9  # exact on a quadratic
    # with noise of sd 1 % of the values' range, it still lands far closer than the best sample
    noisy = y + 0.01 * np.ptp(y) * rng.standard_normal(len(y))
    center = U[np.argmax(noisy)]
    u = quadratic_optimum(U, noisy, center)
    assert u is not None and np.linalg.norm(u - top) < 0.5 * np.linalg.norm(center - top)


def test_no_maximum_no_point():
    rng = np.random.default_rng(0)
    U = rng.uniform(0, 1, (300, 2))
    d = U - 0.5
    saddle = d[:, 0] ** 2 - d[:, 1] ** 2
    bowl = (d**2).sum(axis=1)  # a minimum, when larger is better
    assert quadratic_optimum(U, saddle, U[0]) is None
    assert quadratic_optimum(U, bowl, U[0]) is None
    line = np.column_stack([np.linspace(0, 1, 300), np.full(300, 0.3)])  # a flat direction: rank-deficient
    assert quadratic_optimum(line, -((line - 0.5) ** 2).sum(axis=1), line[0]) is None
    # fewer than 2 points per coefficient (6 of them in 2-D): no fit
    assert quadratic_optimum(U[:11], -bowl[:11], U[0]) is None
    assert quadratic_optimum(U[:12], -bowl[:12], U[0]) is not None
    # N = 24: 325 coefficients, more than the 300 allowed (the fit costs N^6); no model, in bounded time
    big = rng.uniform(0, 1, (700, 24))
    assert quadratic_optimum(big, -((big - 0.5) ** 2).sum(axis=1), big[0]) is None


def test_the_step_stays_within_the_data_and_the_box():
    rng = np.random.default_rng(1)
    U = rng.uniform(0.0, 0.3, (400, 2))
    far = np.array([2.0, 0.1])  # the model's maximum lies outside the box
    y = -((U - far) ** 2).sum(axis=1)
    center = U[np.argmax(y)]
    u = quadratic_optimum(U, y, center)
    n_fit = min(len(U), QUADRATIC_POINTS_PER_COEFFICIENT * 6)
    reach = np.sort(np.linalg.norm(U - center, axis=1))[n_fit - 1]
    assert u is not None and np.all((u >= 0) & (u <= 1))
    assert np.linalg.norm(u - center) <= reach + 1e-12
    # toward the maximum, not away from it
    assert np.linalg.norm(u - far) < np.linalg.norm(center - far)


def test_a_stage_that_ends_far_from_the_optimum_is_finished_by_the_model():
    # a rotated ellipsoid (condition 100) with additive noise: the topology stops the GA, and the gradient
    # ascent, zigzagging across the narrow valley, ends 2.86 in loss from the optimum; the model's maximum,
    # evaluated beside it in the stage's confirmation, is the answer (0022)
    f, loss = noisy_ellipsoid(9)
    r = tao_opt.minimize(f, [(-5, 5)] * 3, max_evaluations=600, seed=9, progress=False)
    rules = [s.rule for s in r.stop_reasons]
    assert rules[0] == "topology-convergence" and rules[-2:] == ["confirmed", "final-answer"]
    confirmed = r.stop_reasons[-2]
    assert confirmed.figures["winner"] == "model" and confirmed.figures["model"] == r.fun
    assert "the quadratic model's maximum" in confirmed.message
    stage = [rec for rec in r.archive.records() if rec.source == "gradient-ascent" and rec.status == "evaluated"]
    assert stage and min(loss(rec.x) for rec in stage) > 0.1  # no point of the stage came near the optimum
    assert loss(r.x) < 1e-3 and r.nfev < 0.5 * 600


def _rastrigin(x):
    x = np.asarray(x) - 0.3
    return float(np.sum(x**2) + 2.0 * np.sum(1 - np.cos(2 * np.pi * x)))


@pytest.fixture
def no_polish(monkeypatch):
    """The model steps of 0023, which a noise-free run takes where its reserve cannot hold the quasi-Newton
    polish of 0032 (one gradient and one line search): the polish is switched off."""
    monkeypatch.setattr(Pipeline, "_start_polish", lambda self, reason: False)


def test_a_noise_free_run_the_budget_ends_takes_model_steps(no_polish):
    # noise-free, and no topology stop within B = 600: the GA leaves B / 10 = 60 evaluations for the end;
    # without the polish, quadratic-model points, one at a time; exact values, so the best one is the
    # answer. A step that does not improve narrows the next fit; when even the narrowest fit has no new
    # maximum, the evaluations left go back to the GA, which spends them as it would have without the reserve
    r = tao_opt.minimize(_rastrigin, [(-5, 5)] * 2, max_evaluations=600, seed=2, progress=False,
                         stop_rules=without_one_basin_test())
    rules = [s.rule for s in r.stop_reasons]
    assert rules == ["max-evaluations", "model-steps", "max-evaluations", "final-answer"] and r.nfev == 600
    assert r.phases == ["ga", "confirm", "ga", "done"]
    assert "540 evaluations" in r.stop_reasons[0].message and "60 kept for the quadratic model's points" in (
        r.stop_reasons[0].message
    )
    steps = r.stop_reasons[1]
    k = steps.figures["n_points"]
    assert 2 <= k < 60 and steps.figures["returned"] == 60 - k and f"the {60 - k} evaluations left go back" in (
        steps.message
    )
    records = r.archive.records()
    confirm = [i for i, rec in enumerate(records) if rec.source == "confirm"]
    assert len(confirm) == k and confirm == list(range(confirm[0], confirm[0] + k))  # in a row, after the GA's
    assert all(rec.source == "ga" for rec in records[confirm[-1] + 1 :])  # then the GA's again
    # the GA's best point was at 0.187; the model points reach 3e-5 (the minimum is 0; 3 steps of the
    # fixed-width fit of 0022 reached 9e-5), and the answer is the best point of all the data
    assert steps.figures["winner"] == "model" and steps.figures["start"] > 0.1 and steps.figures["value"] < 1e-4
    assert r.fun == min(rec.value for rec in records if rec.status == "evaluated") <= steps.figures["value"]


def test_a_failed_model_step_narrows_the_next_fit_and_the_steps_go_on(no_polish):
    # the first model point's evaluation fails (the solver raises): its fit would propose it again, so the
    # next step fits fewer points (MODEL_STEP_WIDTHS) and the steps go on; before, they ended there
    calls = [0]

    def flaky(x):
        calls[0] += 1
        if calls[0] == 541:  # B = 600, 60 kept for model steps after 540: the first of them
            raise RuntimeError("solver diverged")
        return _rastrigin(x)

    r = tao_opt.minimize(flaky, [(-5, 5)] * 2, max_evaluations=600, seed=2, progress=False,
                         stop_rules=without_one_basin_test())
    steps = r.stop_reasons[1]
    assert [s.rule for s in r.stop_reasons][:2] == ["max-evaluations", "model-steps"] and r.nfev == 600
    confirm = r.archive.records(source="confirm")
    assert len(confirm) >= 3 and len(confirm) == steps.figures["n_points"] == 60 - steps.figures["returned"]
    assert confirm[0].status == "failed" and all(rec.status == "evaluated" for rec in confirm[1:])
    assert len({tuple(rec.x) for rec in confirm}) == len(confirm)  # each a different point
    assert steps.figures["winner"] == "model" and steps.figures["start"] > 0.1 and r.fun < 1e-4


def test_a_reserve_given_back_to_the_ga_is_said_in_the_stop_reason(no_polish):
    # an exact plane has no quadratic-model maximum: the N + 1 evaluations kept for model steps go back to
    # the GA, which spends the whole budget, and the budget's stop reason says so
    r = tao_opt.minimize(lambda x: float(np.sum(x)), [(-5, 5)] * 2, max_evaluations=300, seed=0, progress=False,
                         stop_rules=without_one_basin_test())
    first = r.stop_reasons[0]
    assert [s.rule for s in r.stop_reasons] == ["max-evaluations", "final-answer"] and r.nfev == 300
    assert first.figures["reserve_released"] is True and "went back to the GA" in first.message
    assert not r.archive.records(source="confirm")
    # with model steps the reserve was spent, not given back
    steps = tao_opt.minimize(_rastrigin, [(-5, 5)] * 2, max_evaluations=600, seed=2, progress=False,
                             stop_rules=without_one_basin_test())
    assert steps.stop_reasons[0].figures.get("reserve_released") is not True


def test_without_follow_up_no_model_steps():
    r = tao_opt.minimize(_rastrigin, [(-5, 5)] * 2, max_evaluations=600, seed=2, progress=False, follow_up=False)
    assert [s.rule for s in r.stop_reasons] == ["max-evaluations", "final-answer"] and r.nfev == 600
    assert not r.archive.records(source="confirm")


def test_no_point_on_a_plane_and_none_the_model_puts_below_the_center():
    # an exact plane: round-off gives its fit a tiny curvature of either sign (a "maximum" in 8 of these 40
    # samples before the curvature had to exceed 1e-9 of the values' spread), never a maximum
    for seed in range(40):
        U = np.random.default_rng(seed).uniform(0, 1, (300, 2))
        assert quadratic_optimum(U, U @ np.array([1.0, 0.5]) + 2.0, U[0]) is None
    # a plateau (all values equal): round-off gave its fit a "maximum" in 77 of these 200 clusters before
    for seed in range(200):
        rng = np.random.default_rng(seed)
        n = int(rng.integers(1, 5))
        U = np.clip(rng.uniform(0, 1, n) + 0.05 * rng.standard_normal((400, n)), 0, 1)
        assert quadratic_optimum(U, np.full(400, 1.0), U[0]) is None
    # a concave quadratic whose maximum lies beyond the corner (1, 0): a clipped point may gain less than the
    # step did, but never loses against the center under the function fitted (here the function itself)
    worse = 0
    for seed in range(60):
        H = _rotated(2, 100.0, seed)
        top = np.array([1.3, -0.4])
        V = np.random.default_rng(seed).uniform(0.6, 1.0, (200, 2)) * [1.0, 0.5]
        y = -np.einsum("ij,jk,ik->i", V - top, H, V - top)
        c = V[np.argmax(y)]
        u = quadratic_optimum(V, y, c)
        if u is not None:
            assert np.all((u >= 0) & (u <= 1))
            worse += -(u - top) @ H @ (u - top) < y.max()
    assert worse == 0


def test_a_model_point_within_the_duplicate_distance_is_no_new_candidate():
    # an exact quadratic sampled at its maximum: the model's point is that sample, not a new point
    U = np.vstack([[0.4, 0.6], np.random.default_rng(0).uniform(0.2, 0.8, (100, 2))])
    y = -((U - [0.4, 0.6]) ** 2).sum(axis=1)
    u = quadratic_optimum(U, y, U[0])
    assert u is not None and np.linalg.norm(u - U[0]) < 1e-9
    r = tao_opt.minimize(lambda x: float(np.sum((np.asarray(x) - 0.3) ** 2)), [(-1, 1)] * 2, max_evaluations=300,
                         seed=0, progress=False)  # fmt: skip
    # noise-free and exact: after the stage, no model point repeats one the archive already holds
    X, _ = r.archive.evaluated_arrays()
    confirm = [rec.x for rec in r.archive.records(source="confirm")]
    assert all(np.sum(np.all(X == x, axis=1)) == 1 for x in confirm)


def test_candidates_asked_before_a_resume_are_not_stranded_by_a_larger_reserve(tmp_path):
    # a first session without follow-up (no reserve) asks up to the whole budget and stops with 3 candidates
    # out; resumed with follow-up, the noise-free reserve of N + 1 would leave them no room: the run hung
    from tao_opt import TAOptimizer
    from tao_opt.stopping import MaxGenerations

    path = tmp_path / "run.sqlite"

    def f(x):
        return float(np.sum(np.cos(6 * np.asarray(x))) - np.sum(np.asarray(x) ** 2))

    kw = dict(population_size=12, seed=42, archive=path, max_evaluations=150, stop_rules=[MaxGenerations(1000)])
    opt = TAOptimizer([(-1, 1)] * 2, follow_up=False, **kw)
    told = 0
    while told < 147:
        for c in opt.ask():
            if told < 147:
                opt.tell(c, f(c.x))
                told += 1
    assert len(opt.pending) == 3
    opt.archive.close()
    opt = TAOptimizer([(-1, 1)] * 2, **kw)
    for _ in range(20):
        if opt.stop():
            break
        for c in opt.ask():
            opt.tell(c, f(c.x))
    assert opt.stop() and opt.n_evaluations == 150 and not opt.pending
