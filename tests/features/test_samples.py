"""Samples as columns (features.samples): blank obstacle fields, taking rows, joining parts."""

from __future__ import annotations

import numpy as np
import pytest

from hsitool.features.samples import BASE_FIELDS, OBSTACLE_FIELDS, Samples


def _some(n: int, seed: int = 0) -> Samples:
    rng = np.random.default_rng(seed)
    return Samples.of(
        code=rng.integers(0, 50, n),
        k=rng.integers(0, 10**9, n),
        seg=rng.integers(0, 5, n),
        x=rng.normal(size=n),
        y=rng.normal(size=n),
        vx=rng.normal(size=n),
        vy=rng.normal(size=n),
    )


def test_fields_have_their_dtypes_and_obstacle_fields_start_blank() -> None:
    s = _some(7)
    assert list(s) == [*BASE_FIELDS, *OBSTACLE_FIELDS]
    for name, dtype in BASE_FIELDS.items():
        assert s[name].dtype == dtype
    for name, (dtype, blank) in OBSTACLE_FIELDS.items():
        assert s[name].dtype == dtype
        np.testing.assert_array_equal(s[name], np.full(7, blank, dtype))
    base = Samples.empty(3)
    assert not base.has_obstacles and len(base) == 3
    more = base.with_obstacles()
    assert more.has_obstacles and more["x"] is base["x"]  # the base columns are not copied
    assert more.with_obstacles() is more


def test_take_and_concat_are_the_rows_of_every_column() -> None:
    a, b = _some(20, 1), _some(13, 2)
    rows = np.array([3, 0, 19, 3])
    mask = a["x"] > 0
    both = Samples.concat([a, b])
    assert len(both) == 33 and Samples.concat([a]) is a
    for name in a:
        np.testing.assert_array_equal(a.take(rows)[name], a[name][rows])
        np.testing.assert_array_equal(a.take(mask)[name], a[name][mask])
        np.testing.assert_array_equal(both[name], np.r_[a[name], b[name]])
        assert both[name].dtype == a[name].dtype


def test_columns_must_have_one_length() -> None:
    with pytest.raises(ValueError, match="lengths"):
        Samples({"x": np.zeros(2), "y": np.zeros(3)})
    s = _some(4)
    with pytest.raises(ValueError, match="3 values for 4"):
        s["x"] = np.zeros(3)
    s["risk_sum"] = np.arange(4)  # replaced, in the field's dtype
    assert s["risk_sum"].dtype == np.float64
