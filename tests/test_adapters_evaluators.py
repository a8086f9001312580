"""FunctionEvaluator, VectorizedEvaluator and as_evaluator: every outcome is an EvalResult."""

import math

import numpy as np
import pytest

from tao_opt.adapters.evaluators import Evaluator, FunctionEvaluator, VectorizedEvaluator, as_evaluator
from tao_opt.evaluation import EvalResult


def sphere(x):
    return -float(np.sum(np.asarray(x) ** 2))


def test_function_evaluator_value_and_wall_time():
    result = FunctionEvaluator(sphere).evaluate(np.array([1.0, 2.0]))
    assert result.ok and result.value == -5.0 and result.wall_time >= 0.0


def test_function_evaluator_gets_a_copy():
    def mutating(x):
        x[:] = 99.0
        return 1.0

    x = np.array([1.0, 2.0])
    FunctionEvaluator(mutating).evaluate(x)
    assert x.tolist() == [1.0, 2.0]


@pytest.mark.parametrize(
    "func, fragment",
    [
        (lambda x: 1 / 0, "ZeroDivisionError"),
        (lambda x: float("nan"), "non-finite"),
        (lambda x: "3.0", "str"),
    ],
)
def test_function_evaluator_failures(func, fragment):
    result = FunctionEvaluator(func).evaluate(np.zeros(2))
    assert not result.ok and result.value is None and fragment in result.failure


def test_function_evaluator_batch_is_row_by_row():
    results = FunctionEvaluator(sphere).evaluate_batch(np.array([[1.0, 0.0], [0.0, 3.0]]))
    assert [r.value for r in results] == [-1.0, -9.0]


def test_function_evaluator_rejects_non_callable():
    with pytest.raises(TypeError, match="func must be callable.*int 3"):
        FunctionEvaluator(3)


def test_vectorized_one_call_per_batch():
    calls = []

    def batch(X):
        calls.append(X.shape)
        return -np.sum(X**2, axis=1)

    X = np.array([[1.0, 0.0], [0.0, 2.0], [1.0, 1.0]])
    results = VectorizedEvaluator(batch).evaluate_batch(X)
    assert calls == [(3, 2)]
    assert [r.value for r in results] == [-1.0, -4.0, -2.0]


def test_vectorized_wall_time_is_shared():
    results = VectorizedEvaluator(lambda X: X[:, 0]).evaluate_batch(np.ones((4, 1)))
    assert len({r.wall_time for r in results}) == 1


def test_vectorized_wrong_length_fails_the_batch():
    results = VectorizedEvaluator(lambda X: [1.0, 2.0]).evaluate_batch(np.zeros((3, 2)))
    assert all(not r.ok for r in results)
    assert "returned 2 values for a batch of 3 points" in results[0].failure


def test_vectorized_column_shape_is_accepted():
    results = VectorizedEvaluator(lambda X: X[:, :1] * 2).evaluate_batch(np.array([[1.0, 5.0], [2.0, 5.0]]))
    assert [r.value for r in results] == [2.0, 4.0]


def test_vectorized_bad_row_fails_alone():
    results = VectorizedEvaluator(lambda X: [1.0, None, math.inf, "x", 1e300]).evaluate_batch(np.zeros((5, 1)))
    assert [r.ok for r in results] == [True, False, False, False, False]
    assert results[0].value == 1.0
    assert results[1].failure == "objective returned None" and "non-finite value inf" in results[2].failure
    assert "str" in results[3].failure
    assert "1e+300, beyond the largest magnitude accepted" in results[4].failure  # finite: not "non-finite"


def test_vectorized_exception_fails_the_batch():
    def broken(X):
        raise RuntimeError("surrogate not trained")

    results = VectorizedEvaluator(broken).evaluate_batch(np.zeros((2, 2)))
    assert [r.failure for r in results] == ["vectorised objective raised RuntimeError: surrogate not trained"] * 2


def test_vectorized_scalar_return_fails():
    results = VectorizedEvaluator(lambda X: 1.0).evaluate_batch(np.zeros((2, 2)))
    assert all(not r.ok for r in results) and "shape ()" in results[0].failure


def test_vectorized_single_point():
    result = VectorizedEvaluator(lambda X: X.sum(axis=1)).evaluate(np.array([1.0, 2.5]))
    assert result == EvalResult(3.5, None, result.wall_time)


def test_vectorized_validation():
    with pytest.raises(ValueError, match="batch_size must be an integer >= 1 or None, got 0"):
        VectorizedEvaluator(sum, batch_size=0)
    with pytest.raises(ValueError, match=r"X must be a 2-D array.*shape \(3,\)"):
        VectorizedEvaluator(sum).evaluate_batch(np.zeros(3))
    with pytest.raises(ValueError, match="candidate_ids must hold one id per row \\(2\\), got 1"):
        VectorizedEvaluator(sum).evaluate_batch(np.zeros((2, 1)), candidate_ids=[1])


def test_as_evaluator():
    evaluator = VectorizedEvaluator(sum)
    assert as_evaluator(evaluator) is evaluator
    wrapped = as_evaluator(sphere)
    assert isinstance(wrapped, FunctionEvaluator) and isinstance(wrapped, Evaluator)
    assert wrapped.evaluate(np.array([2.0])).value == -4.0
    with pytest.raises(TypeError, match="evaluator must be an Evaluator.*got str 'f'"):
        as_evaluator("f")
