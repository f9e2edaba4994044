"""Pareto metrics of paper Sec. IV-C (Table II, Fig. 3): front, hypervolume, sparsity.

All functions work on 2-D objective vectors (normalized cost, tracking error), both
minimized, given as an array of shape (n, 2). Non-dominated filtering and the
hypervolume come from `moocore`; the reference point and any normalization are always
explicit arguments, never defaults hidden in here.
"""

from __future__ import annotations

import moocore
import numpy as np
from numpy.typing import ArrayLike


def _as_points(points: ArrayLike, name: str = "points") -> np.ndarray:
    """`points` as a finite float array of shape (n, 2), n >= 1, else ValueError."""
    arr = np.asarray(points, dtype=float)
    if arr.ndim != 2 or arr.shape[1] != 2:
        raise ValueError(f"{name}: expected an array of shape (n, 2), got shape {arr.shape}")
    if arr.shape[0] == 0:
        raise ValueError(f"{name}: empty front (no points)")
    bad = np.flatnonzero(~np.isfinite(arr).all(axis=1))
    if bad.size:
        raise ValueError(f"{name}: expected finite values, got NaN/inf in row(s) {bad.tolist()}")
    return arr


def _as_pair(value: ArrayLike, name: str) -> np.ndarray:
    """`value` as a finite float vector of length 2, else ValueError."""
    arr = np.asarray(value, dtype=float)
    if arr.shape != (2,) or not np.all(np.isfinite(arr)):
        raise ValueError(f"{name}: expected 2 finite numbers, got {value!r}")
    return arr


def pareto_front(points: ArrayLike) -> np.ndarray:
    """The non-dominated points of `points` (minimization), sorted by first objective.

    A point is dropped when another point is no worse in both objectives and better in
    at least one; so a point equal to another in one objective but worse in the other
    is dominated. Exact duplicates of a front point are kept once.
    """
    arr = _as_points(points)
    front = moocore.filter_dominated(arr, keep_weakly=False)
    return front[np.lexsort((front[:, 1], front[:, 0]))]


def hypervolume(points: ArrayLike, ref: ArrayLike) -> float:
    """Area dominated by `points` and bounded by the reference point `ref` (minimization).

    Points not strictly better than `ref` in both objectives contribute nothing and are
    ignored; if none is, the hypervolume is 0.
    """
    arr = _as_points(points)
    ref_arr = _as_pair(ref, "ref")
    inside = arr[np.all(arr < ref_arr, axis=1)]
    if inside.shape[0] == 0:
        return 0.0
    return float(moocore.hypervolume(inside, ref=ref_arr))


def sparsity_std(front: ArrayLike) -> float:
    """Paper's sparsity: std of Euclidean distances between neighbouring front points.

    Neighbours are consecutive points after sorting by the first objective; the
    standard deviation is the population one (ddof 0), so fewer than 3 points (at most
    one distance) give 0.
    """
    arr = _as_points(front, "front")
    ordered = arr[np.argsort(arr[:, 0], kind="stable")]
    gaps = np.linalg.norm(np.diff(ordered, axis=0), axis=1)
    return float(np.std(gaps)) if gaps.size else 0.0


def sparsity_pgmorl(front: ArrayLike) -> float:
    """PGMORL's sparsity: sum_j sum_i (P_j(i) - P_j(i+1))^2 / (|P| - 1).

    For each objective j the values P_j are sorted on their own; 0 for fewer than 2
    points.
    """
    arr = _as_points(front, "front")
    if arr.shape[0] < 2:
        return 0.0
    gaps = np.diff(np.sort(arr, axis=0), axis=0)
    return float(np.sum(gaps**2) / (arr.shape[0] - 1))


def normalize(points: ArrayLike, lo: ArrayLike, hi: ArrayLike) -> np.ndarray:
    """Map each objective affinely so that `lo` goes to 0 and `hi` to 1."""
    arr = _as_points(points)
    lo_arr, hi_arr = _as_pair(lo, "lo"), _as_pair(hi, "hi")
    if not np.all(hi_arr > lo_arr):
        raise ValueError(f"normalize: expected hi > lo in each objective, got lo={lo!r}, hi={hi!r}")
    return (arr - lo_arr) / (hi_arr - lo_arr)
