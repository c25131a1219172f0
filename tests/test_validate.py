"""The shared input checks: one-line messages that name the argument, and what they accept."""

from __future__ import annotations

import pytest

from cortex_ik._validate import check_int, check_interval


@pytest.mark.parametrize(
    ("value", "open_low", "open_high", "message"),
    [
        (0.0, True, False, "forgetting: expected a value in (0, 1], got 0.0"),
        (1.5, True, False, "forgetting: expected a value in (0, 1], got 1.5"),
        (1.0, False, True, "forgetting: expected a value in [0, 1), got 1.0"),
        (float("nan"), False, False, "forgetting: expected a value in [0, 1], got nan"),
        (True, False, False, "forgetting: expected a value in [0, 1], got True"),
        ("0.5", False, False, "forgetting: expected a value in [0, 1], got '0.5'"),
    ],
)
def test_check_interval_refuses_values_outside_in_one_line(value, open_low, open_high, message):
    with pytest.raises(ValueError) as info:
        check_interval("forgetting", value, 0.0, 1.0, open_low=open_low, open_high=open_high)
    assert str(info.value) == message


@pytest.mark.parametrize("value", [0.0, 0.5, 1, 1.0])
def test_check_interval_accepts_the_closed_ends(value):
    check_interval("forgetting", value, 0.0, 1.0)


def test_check_int_returns_the_count_it_accepts():
    assert check_int("steps", 0, minimum=0) == 0
    assert check_int("steps", 3) == 3
    with pytest.raises(ValueError, match=r"^steps: expected an integer >= 0, got -1$"):
        check_int("steps", -1, minimum=0)
    with pytest.raises(ValueError, match=r"^steps: expected a positive integer, got True$"):
        check_int("steps", True)


def test_check_int_takes_numpy_integers_as_ints_and_refuses_other_numbers():
    import numpy as np

    got = check_int("batch", np.int64(4))
    assert got == 4 and type(got) is int
    for bad in (np.bool_(True), 2.0, np.float64(2.0), "2"):
        with pytest.raises(ValueError, match=r"^batch: expected a positive integer, got "):
            check_int("batch", bad)
