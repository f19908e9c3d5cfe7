"""gaip_blender.bounded: a setting is a float within its bounds, or a ValueError that names it."""
import pytest

from gaip_mocap.gaip_blender.bounded import number_in, positive_up_to


def test_numbers_within_bounds_come_back_as_floats():
    assert number_in("0.5", "x", 0, 1) == 0.5 and isinstance(number_in(1, "x", 0, 1), float)
    assert positive_up_to(3, "horizon", 30) == 3.0


@pytest.mark.parametrize("value", [True, None, "wide", [1], -0.1, 1.5])
def test_anything_else_is_refused_by_name(value):
    with pytest.raises(ValueError, match="the setting"):
        number_in(value, "the setting", 0.0, 1.0)


def test_zero_is_not_positive():
    with pytest.raises(ValueError, match="horizon must be above 0"):
        positive_up_to(0, "horizon", 30)
