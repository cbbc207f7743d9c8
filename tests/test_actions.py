import numpy as np
import pytest

from kpbench.actions import check_action
from kpbench.errors import InvalidActionError


@pytest.mark.parametrize(
    "action, message",
    [
        (np.zeros(5), r"walker-joints-v0: action has shape \(5,\), expected \(6,\)"),
        (np.zeros((2, 6)), "shape"),
        (np.full(6, np.nan), "NaN"),
        (np.array([0, 0, -np.inf, 0, 0, 0]), "NaN or infinite"),
        ("forward", "not an array of numbers"),
        (None, "not an array of numbers"),
        (np.array([object()] * 6), "not an array of numbers"),
    ],
)
def test_bad_actions_raise_one_error_naming_the_task(action, message):
    with pytest.raises(InvalidActionError, match=message):
        check_action(action, (6,), "walker-joints-v0")


def test_good_actions_come_back_as_arrays_of_their_own_dtype():
    for dtype in (np.float32, np.float64, np.int64):
        checked = check_action(np.ones((2, 6), dtype), (2, 6), "walker-joints-v0")
        assert checked.dtype == dtype and checked.shape == (2, 6)
    as_list = check_action([0.5] * 6, (6,), "walker-joints-v0")
    assert isinstance(as_list, np.ndarray) and as_list.tolist() == [0.5] * 6
    array = np.zeros(6)
    assert check_action(array, (6,), "walker-joints-v0") is array  # no copy on the hot path
