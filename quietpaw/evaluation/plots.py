"""Figures of paper Sec. IV (Fig. 3 Pareto fronts, Fig. 6 cost vs impacts, epsilon curves).

Each function takes already aggregated arrays keyed by display label, draws one PNG
with matplotlib's object API (no global pyplot state) and writes it atomically.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from quietpaw.evaluation.pareto import pareto_front
from quietpaw.plotting import save_figure


@dataclass(frozen=True)
class Curve:
    """A metric against epsilon: mean and std over seeds at each epsilon (equal lengths)."""

    epsilon: np.ndarray
    mean: np.ndarray
    std: np.ndarray


def plot_pareto_grid(
    panels: Mapping[float, Mapping[str, np.ndarray]],
    ref: tuple[float, float],
    colors: Mapping[str, str],
    title: str,
    path: Path,
) -> None:
    """Fig. 3: one subplot per vx; per label its points, front (step line), shaded hypervolume.

    `panels[vx][label]` is an (n, 2) array of (normalized cost, tracking error m/s);
    `ref` is the hypervolume reference point in the same units. The shaded area is the
    region the front dominates inside the reference box.
    """
    if not panels:
        raise ValueError(f"{title}: no Pareto panels to plot")
    ncols = min(4, len(panels))
    nrows = math.ceil(len(panels) / ncols)
    fig = Figure(figsize=(4.0 * ncols, 3.4 * nrows), layout="constrained")
    axes = fig.subplots(nrows, ncols, squeeze=False).ravel()
    for ax, (vx, series) in zip(axes, sorted(panels.items())):
        for label, points in series.items():
            _draw_front(ax, points, ref, colors[label], label)
        _zoom_to_points(ax, np.concatenate(list(series.values())), ref)
        ax.set_title(f"vx = {vx:g} m/s")
        ax.set_xlabel("normalized cost")
        ax.set_ylabel("tracking error (m/s)")
    for ax in axes[len(panels):]:
        ax.set_visible(False)
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", ncols=max(1, len(labels)))
    fig.suptitle(title)
    save_figure(fig, path)


def _draw_front(ax, points: np.ndarray, ref: tuple[float, float], color: str, label: str) -> None:
    """Scatter `points`, draw their Pareto front as a step line and shade its hypervolume."""
    ax.scatter(points[:, 0], points[:, 1], s=14, color=color, alpha=0.45, label=label)
    front = pareto_front(points)
    ax.step(front[:, 0], front[:, 1], where="post", color=color, linewidth=1.5)
    inside = front[np.all(front < np.asarray(ref), axis=1)]
    if inside.shape[0]:
        xs = np.append(inside[:, 0], ref[0])
        ys = np.append(inside[:, 1], inside[-1, 1])
        ax.fill_between(xs, ys, ref[1], step="post", color=color, alpha=0.15, linewidth=0)


def _zoom_to_points(ax, points: np.ndarray, ref: tuple[float, float], pad: float = 0.15) -> None:
    """Limit the view to the points (fronts usually fill a corner of the reference box) and
    show the reference point, or where it lies when it is outside the view."""
    lo, hi = points.min(axis=0), points.max(axis=0)
    span = np.maximum(hi - lo, 0.05 * np.maximum(np.abs(hi), 1e-3))
    lo, hi = lo - pad * span, np.minimum(hi + pad * span, np.asarray(ref) + pad * span)
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    if np.all(np.asarray(ref) <= hi):
        ax.plot(*ref, marker="x", color="black", linestyle="none")
    else:
        ax.annotate(f"reference ({ref[0]:g}, {ref[1]:g}) ↗", xy=(0.98, 0.97), xycoords="axes fraction",
                    ha="right", va="top", fontsize=8, color="0.3")


def plot_cost_vs_impacts(
    groups: Mapping[str, tuple[np.ndarray, np.ndarray, np.ndarray]],
    colors: Mapping[str, str],
    path: Path,
) -> None:
    """Fig. 6(a): normalized cost against mean squared impact speed and top-10% impact force.

    `groups[label] = (cost, impact_speed_sq m^2/s^2, impact_force_top10 N)`, equal-length
    arrays; a least-squares trend line (with Pearson r) is fitted to all groups pooled.
    """
    if not groups:
        raise ValueError("cost vs impacts: no data to plot")
    fig = Figure(figsize=(10.0, 4.0), layout="constrained")
    axes = fig.subplots(1, 2)
    xlabels = ("mean squared impact speed (m²/s²)", "mean of top-10% impact forces (N)")
    for k, (ax, xlabel) in enumerate(zip(axes, xlabels)):
        for label, data in groups.items():
            ax.scatter(data[k + 1], data[0], s=12, color=colors[label], alpha=0.5, label=label)
        x = np.concatenate([g[k + 1] for g in groups.values()])
        y = np.concatenate([g[0] for g in groups.values()])
        _draw_trend(ax, x, y)
        ax.set_xlabel(xlabel)
        ax.set_ylabel("normalized cost")
        ax.legend(fontsize="small")
    fig.suptitle("Normalized cost against impact speed and impact force")
    save_figure(fig, path)


def _draw_trend(ax, x: np.ndarray, y: np.ndarray) -> None:
    """Least-squares line through (x, y), labelled with Pearson r; skipped if x is constant."""
    if x.size < 2 or np.ptp(x) == 0:
        return
    slope, intercept = np.polyfit(x, y, 1)
    r = np.corrcoef(x, y)[0, 1] if np.ptp(y) > 0 else float("nan")
    xs = np.array([x.min(), x.max()])
    ax.plot(xs, slope * xs + intercept, color="black", linestyle="--", label=f"trend (r = {r:.2f})")


def plot_epsilon_curves(
    cost: Mapping[str, Curve],
    tracking: Mapping[str, Curve],
    colors: Mapping[str, str],
    title: str,
    path: Path,
) -> None:
    """Normalized cost and tracking error against epsilon per label, ± std bands over seeds.

    The cost panel also draws the constraint line cost = epsilon, and its y-axis spans the costs.
    """
    if not cost and not tracking:
        raise ValueError(f"{title}: no epsilon curves to plot")
    fig = Figure(figsize=(10.0, 4.0), layout="constrained")
    ax_cost, ax_track = fig.subplots(1, 2)
    ax_cost.plot([0.0, 1.0], [0.0, 1.0], color="black", linestyle=":", label="constraint cost = ε")
    for ax, curves, ylabel in (
        (ax_cost, cost, "normalized cost"),
        (ax_track, tracking, "tracking error (m/s)"),
    ):
        for label, curve in curves.items():
            color = colors[label]
            ax.plot(curve.epsilon, curve.mean, marker="o", markersize=3, color=color, label=label)
            ax.fill_between(curve.epsilon, curve.mean - curve.std, curve.mean + curve.std,
                            color=color, alpha=0.15, linewidth=0)
        ax.set_xlabel("ε (noise constraint)")
        ax.set_ylabel(ylabel)
        ax.legend(fontsize="small")
    if cost:  # zoom on the costs: they may span a small part of [0, 1] that the ε line would squash
        lo = min(float(np.min(c.mean - c.std)) for c in cost.values())
        hi = max(float(np.max(c.mean + c.std)) for c in cost.values())
        pad = 0.25 * max(hi - lo, 0.01)
        ax_cost.set_ylim(max(0.0, lo - pad), min(1.05, hi + pad))
    fig.suptitle(title)
    save_figure(fig, path)
