"""Learning curves of training runs (paper Alg. 1 iterations): reward, tracking, cost, multipliers.

Reads each run's `metrics.csv` (one row per iteration, written by the runner) and draws a
2 x 3 grid against environment steps: reward per step, velocity tracking error, mean noise
cost per epsilon bin, mean and max Lagrange multiplier, the curriculum's gait-reward scale
and the policy's action std.
"""

from __future__ import annotations

import csv
import os
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from quietpaw.plotting import save_figure

PANELS = (("reward_per_step", "reward per step"), ("tracking_error", "tracking error (m/s)"),
          ("cost", "noise cost per step"), ("lagrange", "Lagrange multiplier"),
          ("gait_reward_scale", "gait reward scale"), ("action_std", "action std"))


def read_metrics(run_dir: str | os.PathLike) -> dict[str, np.ndarray]:
    """Columns of RUN/metrics.csv as float arrays (empty cells as NaN)."""
    path = Path(run_dir) / "metrics.csv"
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no metrics.csv (is {run_dir} a training run directory?)")
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    if not rows:
        raise ValueError(f"{path}: no iterations recorded yet")
    return {k: np.array([float(r[k]) if r[k] not in ("", None) else np.nan for r in rows]) for k in rows[0]}


def _smooth(y: np.ndarray, window: int) -> np.ndarray:
    if y.size < window or window < 2:
        return y
    kernel = np.ones(window) / window
    return np.convolve(np.pad(y, (window // 2, window - 1 - window // 2), mode="edge"), kernel, mode="valid")


def plot_curves(run_dirs: list[str | os.PathLike], out: str | os.PathLike, smooth: int = 10) -> Path:
    """Draw the learning curves of `run_dirs` into the image `out`; returns its path."""
    runs = {Path(d).name: read_metrics(d) for d in run_dirs}
    fig = Figure(figsize=(13.0, 6.5), layout="constrained")
    axes = fig.subplots(2, 3).ravel()
    for ax, (key, title) in zip(axes, PANELS):
        for i, (name, m) in enumerate(runs.items()):
            x = m["env_steps"] / 1e6
            color = f"C{i}"
            if key == "cost":
                bins = [k for k in m if k.startswith("cost_eps")]
                for j, b in enumerate(bins):
                    ax.plot(x, _smooth(m[b], smooth), color=color, alpha=0.35 + 0.65 * j / max(1, len(bins) - 1),
                            lw=1.2, label=f"{name} eps {b.removeprefix('cost_eps')}")
            elif key == "lagrange":
                ax.plot(x, _smooth(m["lagrange_mean"], smooth), color=color, label=f"{name} mean")
                ax.plot(x, _smooth(m["lagrange_max"], smooth), color=color, ls="--", label=f"{name} max")
            else:
                ax.plot(x, _smooth(m[key], smooth), color=color, label=name)
        ax.set_title(title, fontsize=10)
        ax.set_xlabel("environment steps (millions)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    hours = {n: m["wall_s"][-1] / 3600 for n, m in runs.items()}
    fig.suptitle("training: " + ", ".join(f"{n} ({int(m['iteration'][-1])} it, {hours[n]:.2f} h)"
                                          for n, m in runs.items()), fontsize=11)
    out = Path(out)
    save_figure(fig, out)
    return out
