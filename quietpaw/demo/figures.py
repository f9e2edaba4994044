"""The demo's figures (paper Fig. 3 and the epsilon sweep, Sec. IV-C) drawn with `quietpaw.evaluation.plots`.

`pareto_figure`: per target speed, the (normalized cost, tracking error) points of the demo's
epsilons with their Pareto front and dominated area (the report's Fig. 3 layout).
`epsilon_figure`: normalized cost and tracking error against epsilon, one curve per speed,
± one standard deviation over episodes, with the constraint line cost = epsilon.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from quietpaw.demo.results import DemoCell
from quietpaw.evaluation import plots


def pareto_figure(cells: Sequence[DemoCell], label: str, ref: tuple[float, float], path: Path) -> bool:
    """Write the Pareto figure of `cells` (series `label`) to `path`; False if no cell has both
    objectives finite (nothing drawn)."""
    panels = {}
    for vx in sorted({c.vx for c in cells}):
        points = np.array([(c.cost, c.tracking_error) for c in cells if c.vx == vx], dtype=float)
        points = points[np.isfinite(points).all(axis=1)]
        if points.shape[0]:
            panels[vx] = {label: points}
    if panels:
        plots.plot_pareto_grid(panels, ref, {label: "C0"}, f"{label}: Pareto front per target speed", path)
    return bool(panels)


def epsilon_figure(cells: Sequence[DemoCell], label: str, path: Path) -> None:
    """Write cost and tracking error against epsilon, one curve per vx, to `path`."""
    cost, tracking, colors = {}, {}, {}
    for i, vx in enumerate(sorted({c.vx for c in cells})):
        at = sorted((c for c in cells if c.vx == vx), key=lambda c: c.epsilon)
        name = f"vx = {vx:g} m/s"
        eps = np.array([c.epsilon for c in at])
        cost[name] = plots.Curve(eps, np.array([c.cost for c in at]), np.array([c.cost_std for c in at]))
        tracking[name] = plots.Curve(eps, np.array([c.tracking_error for c in at]),
                                     np.array([c.tracking_error_std for c in at]))
        colors[name] = f"C{i}"
    plots.plot_epsilon_curves(cost, tracking, colors, f"{label}: cost and tracking error against ε "
                              "(± std over episodes)", path)
