"""welding: the same labels as np.unique(axis=0), by one-dimensional sorts."""

import numpy as np
import pytest

from usd_autorig import welding


@pytest.mark.parametrize("columns", [1, 2, 3, 4])
def test_unique_rows_inverse_is_numpys(columns):
    rng = np.random.default_rng(columns)
    keys = rng.integers(-40, 40, size=(4000, columns))
    keys = np.concatenate([keys, keys[:500]])[rng.permutation(4500)]
    expected = np.unique(keys, axis=0, return_inverse=True)[1].ravel()
    assert np.array_equal(welding.unique_rows_inverse(keys), expected)


@pytest.mark.parametrize("half_span", [40, 1 << 29])  # packed into one int64; too wide for that, folded
def test_unique_rows_inverse_packed_and_folded_are_numpys(half_span):
    rng = np.random.default_rng(half_span % 97)
    keys = rng.integers(-half_span, half_span, size=(3000, 3))
    keys = np.concatenate([keys, keys[:400]])[rng.permutation(3400)]
    expected = np.unique(keys, axis=0, return_inverse=True)[1].ravel()
    assert np.array_equal(welding.unique_rows_inverse(keys), expected)


def test_unique_rows_inverse_wide_columns_fall_back():
    keys = np.array([[0, 1 << 40], [5, -(1 << 40)], [0, 1 << 40]], dtype=np.int64)
    assert welding.unique_rows_inverse(keys).tolist() == [0, 1, 0]


def test_weld_rounded_is_numpys_round_then_unique():
    rng = np.random.default_rng(7)
    points = rng.normal(size=(3000, 3)) * 3
    # Copies within the rounding, a signed zero, and points that differ by one step of it.
    points = np.concatenate([points, points[:300] + 1e-9, [[0.0, 0.0, 0.0], [-0.0, 0.0, -0.0]],
                             points[:100] + 1e-6])
    expected = np.unique(np.round(points, 6), axis=0, return_inverse=True)[1].ravel()
    got = welding.weld_rounded(points, 6)
    assert np.array_equal(got, expected)
    assert got[-102] == got[-101]  # the two zeros are one point
