import numpy as np
import pytest

from multipred._validation import (
    check_array,
    check_data,
    check_positive_float,
    check_positive_int,
    n_samples,
)


def test_check_data_accepts_and_orders_by_known():
    data = {"b": np.ones((3, 2)), "a": np.zeros((3, 4))}
    out = check_data(data, known={"a": 4, "b": 2}, dtype=np.float32)
    assert list(out) == ["a", "b"]
    assert out["a"].dtype == np.float32
    assert n_samples(out) == 3


@pytest.mark.parametrize("data, match", [
    ([1, 2], "must be a dict"),
    ({}, "is empty"),
    ({"a": np.ones(3)}, "must be 2-D"),
    ({"a": np.ones((0, 3))}, "at least 1 row"),
    ({"a": np.ones((3, 5))}, "must have 4 features"),
    ({"c": np.ones((3, 4))}, "unknown modality"),
    ({"a": np.full((3, 4), np.nan)}, "NaN or infinite"),
    ({"a": np.full((3, 4), np.inf)}, "NaN or infinite"),
    ({"a": np.ones((3, 4)), "b": np.ones((2, 2))}, "different numbers of samples"),
    ({"a": np.array([["x"] * 4] * 3)}, "must hold numbers"),
])
def test_check_data_refuses(data, match):
    with pytest.raises((ValueError, TypeError), match=match):
        check_data(data, known={"a": 4, "b": 2})


def test_check_data_required():
    with pytest.raises(ValueError, match=r"missing modality\(ies\) \['b'\]"):
        check_data({"a": np.ones((3, 4))}, known={"a": 4, "b": 2}, required=True)


def test_scalar_checks():
    assert check_positive_int(3, "k") == 3
    assert check_positive_float(0.5, "lr") == 0.5
    assert check_positive_float(0, "tol", allow_zero=True) == 0.0
    for bad in (0, -1, 2.5, True, "3"):
        with pytest.raises(ValueError, match="k must be an integer"):
            check_positive_int(bad, "k")
    for bad in (0, -1e-3, float("nan"), float("inf"), "x"):
        with pytest.raises(ValueError, match="lr must be"):
            check_positive_float(bad, "lr")


def test_check_array_names_argument():
    with pytest.raises(ValueError, match="poses must be 2-D"):
        check_array(np.ones(3), "poses", ndim=2)
