"""The final answer says how far it can be trusted: a value evaluated once on a noisy objective is
flagged (the best of many single draws is biased toward luck), a repeated or noise-free one is not."""

import hashlib

import numpy as np
import pytest

import tao_opt
from helpers.landscapes import noisy_ellipsoid
from tao_opt.stopping import MaxEvaluations
from tao_opt.validation import check_int, check_number


def _half_noisy(seed):
    rng = np.random.default_rng(seed)

    def f(x):
        x = np.asarray(x)
        # noise of sd 1e3 on the half x0 > 0, 0.01 on the other: the best single draw lies in the noisy half
        return float(np.sum(x**2) + (1e3 if x[0] > 0 else 0.01) * rng.standard_normal())

    return f


def test_an_answer_evaluated_once_on_a_noisy_objective_says_so():
    # without follow-up the run ends with the GA, at the budget: no confirmation, so the answer is one draw
    r = tao_opt.minimize(_half_noisy(0), [(-5, 5)] * 2, max_evaluations=400, seed=1, progress=False,
                         follow_up=False)
    final = r.stop_reasons[-1]
    assert final.rule == "final-answer"
    assert final.figures["n_evaluations"] == 1 and final.figures["unconfirmed"] is True
    # the noise the last decision used is the noisy half's, not the quiet half's (sd 1e3: N_L about 1.1e3)
    assert final.figures["noise_level"] > 100
    assert "evaluated once" in final.message and "re-evaluate x" in r.message
    # and the flag tells the truth: x's value is far below what x gives on average
    assert r.fun < -500 and r.x[0] > 0


def test_a_noisy_run_the_budget_ends_confirms_its_best_points():
    b = 400
    r = tao_opt.minimize(_half_noisy(0), [(-5, 5)] * 2, max_evaluations=b, seed=1, progress=False)
    rules = [s.rule for s in r.stop_reasons]
    assert rules[-3:] == ["max-evaluations", "confirmed", "final-answer"] and r.status == 1
    assert "kept to confirm the answer" in r.stop_reasons[-3].message
    assert r.nfev == b == r.archive.n_evaluated + r.archive.n_failed  # the reserve is part of the budget
    reserve = min(4 * 3, b // 20)  # FINAL_RESERVE_PER_DIM (N + 1), at most B / 20
    records = r.archive.records()
    confirm = records[-reserve:]  # the last evaluations of the run: the 3 points and the model's, in turn
    assert all(rec.source == "confirm" for rec in confirm) and records[-reserve - 1].source != "confirm"
    confirmed = r.stop_reasons[-2]
    k = 3 + (confirmed.figures["model"] is not None)
    assert len({tuple(rec.x) for rec in confirm}) == k
    # the answer is one of them, by the mean of its new evaluations, and no longer a single draw
    final = r.stop_reasons[-1]
    assert final.figures["n_evaluations"] >= reserve // k and not final.figures["unconfirmed"]
    assert tuple(r.x) in {tuple(rec.x) for rec in confirm}
    fresh = confirmed.figures["fresh_values"]
    assert confirmed.figures["pick"] == "fresh" and r.fun == confirmed.figures["values"][int(np.argmin(fresh))]
    new = [rec.value for rec in confirm if np.array_equal(rec.x, r.x)]
    assert min(fresh) == pytest.approx(np.mean(new), rel=1e-12)  # the winner's new evaluations, and only those


B_CURSE, RESERVE_CURSE = 400, 12  # N = 2: FINAL_RESERVE_PER_DIM (N + 1) = 12 <= B / 20


def _cursed(seed):
    """A bowl at 0.5 whose GA-phase draws are lucky by up to 2, by an amount that differs by point, and whose
    last RESERVE_CURSE calls (the final confirmation's) are not: the winner's curse, made extreme."""
    rng = np.random.default_rng(seed)
    calls = [0]

    def f(x):
        x = np.asarray(x, dtype=float)
        calls[0] += 1
        value = float(np.sum((x - 0.5) ** 2)) + 0.01 * rng.standard_normal()
        if calls[0] <= B_CURSE - RESERVE_CURSE:
            value -= 2.0 * int.from_bytes(hashlib.sha256(x.tobytes()).digest()[:8], "little") / 2**64
        return value

    return f


@pytest.mark.parametrize("seed", [0, 1, 3, 4])
def test_the_final_pick_goes_by_the_new_evaluations_not_the_lucky_earlier_ones(seed):
    # 0036: the pooled mean keeps the luck the points were chosen by; the confirmation's own evaluations do not
    r = tao_opt.minimize(_cursed(seed), [(-5, 5)] * 2, max_evaluations=B_CURSE, seed=seed, progress=False,
                         stop_rules=[MaxEvaluations(B_CURSE)])
    confirmed = r.stop_reasons[-2]
    assert confirmed.rule == "confirmed" and confirmed.figures["pick"] == "fresh"
    candidates = list(dict.fromkeys(tuple(rec.x) for rec in r.archive.records()[-RESERVE_CURSE:]))
    loss = {c: float(np.sum((np.array(c) - 0.5) ** 2)) for c in candidates}
    # the answer is the truly best candidate (the new evaluations' noise, 0.01 / sqrt(3), is far below the gaps)
    assert loss[tuple(r.x)] == min(loss.values())
    # the pooled mean would have picked a point at least 5 times worse (the best by mean among the lucky draws)
    pooled = candidates[int(np.argmin(confirmed.figures["values"]))]
    assert loss[pooled] > 5 * loss[tuple(r.x)]
    assert "the best mean of the new evaluations is the answer" in confirmed.message


def test_the_quadratic_model_locates_the_optimum_between_the_gas_samples():
    # a run the budget ends in the GA: the full-quadratic fit's maximum joins the 3 best points (0022)
    f, loss = noisy_ellipsoid(5)
    r = tao_opt.minimize(f, [(-5, 5)] * 3, max_evaluations=600, seed=5, progress=False)
    confirmed = r.stop_reasons[-2]
    assert confirmed.rule == "confirmed" and confirmed.figures["winner"] == "model"
    assert "the quadratic model's maximum" in confirmed.message and confirmed.figures["model"] == r.fun
    X, y = r.archive.points()
    data_best = X[np.argsort(y)[:4]]  # the data's best points by mean (the model's point among them now)
    others = [loss(x) for x in data_best if not np.array_equal(x, r.x)]
    # the model's point is over 100 times closer in loss than the best of the GA's own points (1.5e-4 against 3.96)
    assert loss(r.x) < 0.01 * min(others)


def test_a_noise_free_answer_carries_no_caveat():
    r = tao_opt.minimize(lambda x: float(np.sum((np.asarray(x) - 0.3) ** 2)), [(-5, 5)] * 2, max_evaluations=400,
                         seed=1, progress=False)
    final = r.stop_reasons[-1]
    assert final.figures["unconfirmed"] is False
    assert "re-evaluate" not in r.message and "evaluated once" not in final.message


@pytest.mark.parametrize("value", [0, -3, 2.0, True, np.bool_(True), "3", None])
def test_check_int_refuses_and_names_the_argument(value):
    with pytest.raises(ValueError, match=rf"patience must be an integer >= 1, got {value!r}"):
        check_int("patience", value, minimum=1)


def test_check_int_and_check_number_accept_what_they_should():
    assert check_int("n", np.int64(4), minimum=1, maximum=4) == 4 and type(check_int("n", np.int64(4))) is int
    assert check_int("n", None, minimum=1, allow_none=True) is None
    with pytest.raises(ValueError, match=r"n must be an integer in \[1, 4\] or None, got 5"):
        check_int("n", 5, minimum=1, maximum=4, allow_none=True)
    assert check_number("tol", np.float32(0.5), minimum=0, strict=True) == 0.5
    assert check_number("tol", 0, minimum=0) == 0.0
    for bad in (0, float("nan"), float("inf"), True, "1"):
        with pytest.raises(ValueError, match="tol must be a finite number > 0"):
            check_number("tol", bad, minimum=0, strict=True)


@pytest.mark.parametrize("value", [10**400, -(10**400)])
def test_check_number_refuses_ints_too_large_for_a_float_naming_the_argument(value):
    with pytest.raises(ValueError, match=r"noise_level must be a finite number >= 0 or None, got -?10000"):
        check_number("noise_level", value, minimum=0, allow_none=True)
