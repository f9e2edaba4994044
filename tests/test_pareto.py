"""Pareto front, hypervolume, sparsities and normalization (quietpaw.evaluation.pareto)."""

import math

import numpy as np
import pytest

from quietpaw.evaluation.pareto import (
    hypervolume,
    normalize,
    pareto_front,
    sparsity_pgmorl,
    sparsity_std,
)


def union_area(points: np.ndarray, ref: np.ndarray) -> float:
    """Exact area of the union of boxes [p, ref], by coordinate compression (independent of moocore)."""
    points = points[np.all(points < ref, axis=1)]
    xs = np.unique(np.append(points[:, 0], ref[0]))
    ys = np.unique(np.append(points[:, 1], ref[1]))
    area = 0.0
    for x0, x1 in zip(xs[:-1], xs[1:]):
        for y0, y1 in zip(ys[:-1], ys[1:]):
            if np.any((points[:, 0] <= x0) & (points[:, 1] <= y0)):
                area += (x1 - x0) * (y1 - y0)
    return area


def test_front_drops_dominated_points_and_sorts_by_first_objective():
    points = [[3, 1], [2, 3], [1, 3], [3, 3], [2, 2]]
    np.testing.assert_array_equal(pareto_front(points), [[1, 3], [2, 2], [3, 1]])


def test_front_keeps_duplicates_once_and_drops_weakly_dominated_ties():
    points = [[1, 2], [1, 3], [1, 2], [0.5, 4], [2, 2]]
    # (1, 3) ties (1, 2) on cost but is worse on tracking; (2, 2) ties it on tracking.
    np.testing.assert_array_equal(pareto_front(points), [[0.5, 4], [1, 2]])


def test_hypervolume_matches_hand_computed_value():
    front = [[0.2, 0.6], [0.5, 0.3]]
    # (1 - 0.2) * (1 - 0.6) + (1 - 0.5) * (0.6 - 0.3)
    assert hypervolume(front, ref=(1.0, 1.0)) == pytest.approx(0.47)


def test_hypervolume_ignores_points_beyond_the_reference():
    front = [[0.2, 0.6], [0.5, 0.3], [1.2, 0.1], [0.1, 1.0]]
    assert hypervolume(front, ref=(1.0, 1.0)) == pytest.approx(0.47)
    assert hypervolume([[1.5, 0.2], [0.2, 2.0]], ref=(1.0, 1.0)) == 0.0


def test_hypervolume_agrees_with_independent_union_area_on_random_sets():
    rng = np.random.default_rng(0)
    ref = np.array([1.0, 1.5])
    for _ in range(20):
        points = rng.uniform(0.0, 1.7, size=(int(rng.integers(1, 15)), 2))
        assert hypervolume(points, ref) == pytest.approx(union_area(points, ref), abs=1e-12)
        assert hypervolume(pareto_front(points), ref) == pytest.approx(hypervolume(points, ref))


def test_sparsity_std_is_std_of_neighbour_distances():
    front = [[1.0, 0.0], [0.0, 1.0], [0.3, 0.6]]  # unsorted on purpose
    d1, d2 = 0.5, math.sqrt(0.7**2 + 0.6**2)
    assert sparsity_std(front) == pytest.approx(abs(d1 - d2) / 2)


def test_sparsity_pgmorl_matches_hand_computed_value():
    front = [[1.0, 0.0], [0.0, 1.0], [0.3, 0.6]]
    # cost gaps 0.3, 0.7; tracking gaps 0.6, 0.4; divided by |P| - 1 = 2
    assert sparsity_pgmorl(front) == pytest.approx((0.09 + 0.49 + 0.36 + 0.16) / 2)


def test_sparsity_pgmorl_sorts_each_objective_on_its_own():
    points = [[0.0, 0.0], [1.0, 1.0], [2.0, 0.5]]
    # second objective sorted alone: 0, 0.5, 1 (not 0, 1, 0.5 in first-objective order)
    assert sparsity_pgmorl(points) == pytest.approx((1 + 1 + 0.25 + 0.25) / 2)


def test_sparsities_of_tiny_fronts_are_zero():
    assert sparsity_pgmorl([[0.2, 0.3]]) == 0.0
    assert sparsity_std([[0.2, 0.3]]) == 0.0
    assert sparsity_std([[0.0, 1.0], [1.0, 0.0]]) == 0.0
    assert sparsity_pgmorl([[0.0, 1.0], [1.0, 0.0]]) == pytest.approx(2.0)


def test_normalize_maps_lo_to_zero_and_hi_to_one():
    out = normalize([[0.0, 0.0], [1.0, 1.5], [0.5, 0.3]], lo=(0.0, 0.0), hi=(1.0, 1.5))
    np.testing.assert_allclose(out, [[0, 0], [1, 1], [0.5, 0.2]])
    with pytest.raises(ValueError, match="hi > lo"):
        normalize([[0.5, 0.5]], lo=(0.0, 1.0), hi=(1.0, 1.0))


@pytest.mark.parametrize("func", [pareto_front, sparsity_std, sparsity_pgmorl, lambda p: hypervolume(p, (1, 1))])
def test_bad_input_is_rejected_clearly(func):
    with pytest.raises(ValueError, match="empty front"):
        func(np.zeros((0, 2)))
    with pytest.raises(ValueError, match=r"shape \(n, 2\).*\(2, 3\)"):
        func(np.zeros((2, 3)))
    with pytest.raises(ValueError, match=r"row\(s\) \[1\]"):
        func([[0.1, 0.2], [np.nan, 0.3]])


def test_reference_point_must_be_two_finite_numbers():
    with pytest.raises(ValueError, match="ref"):
        hypervolume([[0.1, 0.2]], ref=(1.0, 1.0, 1.0))
