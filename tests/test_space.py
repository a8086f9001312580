import numpy as np
import pytest

from tao_opt.space import SearchSpace, as_space


def test_bounds_with_names_normalise_to_unit_box():
    space = SearchSpace.from_bounds({"twist_root": (10.0, 30.0), "twist_tip": (-5.0, 5.0)})
    assert space.names == ("twist_root", "twist_tip")
    u = space.normalize([[10.0, -5.0], [30.0, 5.0], [20.0, 0.0]])
    np.testing.assert_allclose(u, [[0, 0], [1, 1], [0.5, 0.5]])
    np.testing.assert_allclose(space.denormalize(u), [[10.0, -5.0], [30.0, 5.0], [20.0, 0.0]])


@pytest.mark.parametrize(
    "bounds, match",
    [
        ([(0, 1), (2, 2)], "'x1'.*lo < hi"),
        ([(0, 1), (3, 2)], "'x1'.*lo < hi"),
        ([(0, float("inf"))], "'x0'.*finite"),
        ([(float("nan"), 1)], "'x0'.*finite"),
        ([(0, 1, 2)], "'x0'.*pair"),
        ([("a", 1)], "'x0'.*pair"),
        ([], "at least one"),
        ([(0, 1), (-1e308, 1e308)], "'x1'.*span more than float64"),  # the first ask failed on inf before
        (None, "bounds must be a sequence of \\(lo, hi\\) pairs.*got None"),
        (np.array(1.0), "bounds must be a sequence"),
    ],
)
def test_bad_bounds_name_the_parameter(bounds, match):
    with pytest.raises(ValueError, match=match):
        SearchSpace.from_bounds(bounds)


def test_bad_names_are_rejected():
    with pytest.raises(ValueError, match="2 parameter names for 3 bounds"):
        SearchSpace.from_bounds([(0, 1)] * 3, names=["a", "b"])
    with pytest.raises(ValueError, match="unique"):
        SearchSpace.from_bounds([(0, 1)] * 2, names=["a", "a"])


def test_check_points_names_the_coordinate():
    space = as_space([(0, 1), (0, 1)], names=["chord", "twist"])
    with pytest.raises(ValueError, match=r"2 coordinates \(chord, twist\)"):
        space.check_points([0.1, 0.2, 0.3])
    with pytest.raises(ValueError, match="'twist' is nan"):
        space.check_points([0.1, float("nan")])
    with pytest.raises(ValueError, match="'chord' = 1.5 .* outside"):
        space.check_points([1.5, 0.2], inside=True)
    assert space.check_points([0.1, 0.2]).shape == (1, 2)


def test_dict_round_trip_and_equality():
    space = as_space([(0.1, 0.3), (-2, 7)], names=["a", "b"])
    assert SearchSpace.from_dict(space.to_dict()) == space
    assert as_space(space) is space


def test_names_given_as_one_string_are_refused():
    with pytest.raises(ValueError, match="names must be a sequence of strings.*'ab'"):
        SearchSpace.from_bounds([(0, 1), (0, 1)], names="ab")


def test_huge_int_bounds_and_points_are_value_errors_naming_them():
    with pytest.raises(ValueError, match="bounds of parameter 'x0' must be finite"):
        SearchSpace.from_bounds([(0, 10**400)])
    sp = SearchSpace.from_bounds([(0, 1), (0, 1)], names=["a", "b"])
    with pytest.raises(ValueError, match="pt must be finite numbers, got one too large"):
        sp.check_points([10**400, 0.1], argument="pt")
