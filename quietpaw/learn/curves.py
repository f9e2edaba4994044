"""Learning curves of training runs (paper Alg. 1 iterations): reward, tracking, cost, multipliers.

Reads each run's `metrics.csv` (one row per iteration, written by the runner) and draws a
2 x 4 grid against environment steps: reward per step, velocity tracking error, mean noise
cost per epsilon bin, mean and max Lagrange multiplier, the curriculum's gait-reward scale
and the policy's action std; and, from `probe.csv` (one row per checkpoint), the knob the
probe measured (dB(A) from epsilon 0 to 1 at its speed, on the training model and on the
elliptic cone, the selected checkpoint marked) and the quiet end's loudness and tracking.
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
PROBE_PANELS = (("knob", "probe: knob, dB(A) eps 0 to 1"), ("quiet", "probe: eps 0 dB(A) (tracking m/s, dotted)"))


def read_metrics(run_dir: str | os.PathLike) -> dict[str, np.ndarray]:
    """Columns of RUN/metrics.csv as float arrays (empty cells as NaN)."""
    path = Path(run_dir) / "metrics.csv"
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no metrics.csv (is {run_dir} a training run directory?)")
    columns = _read_columns(path)
    if columns is None:
        raise ValueError(f"{path}: no iterations recorded yet")
    return columns


def _read_columns(path: Path) -> dict[str, np.ndarray] | None:
    """The columns of a CSV file as float arrays (empty cells as NaN); None if it has no rows."""
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    if not rows:
        return None
    return {k: np.array([float(r[k]) if r[k] not in ("", None) else np.nan for r in rows]) for k in rows[0]}


def read_probe(run_dir: str | os.PathLike) -> dict[str, np.ndarray] | None:
    """Columns of RUN/probe.csv as float arrays, or None for a run without one (or without checkpoints)."""
    path = Path(run_dir) / "probe.csv"
    return _read_columns(path) if path.is_file() else None


def _plot_probe(ax, key: str, name: str, color: str, p: dict[str, np.ndarray]) -> None:
    """One run's probe history on a probe panel; the checkpoint best.pt holds (lowest score) marked."""
    x = p["env_steps"] / 1e6
    if key == "knob" and "probe_knob_mjx_db" in p:
        ax.plot(x, p["probe_knob_mjx_db"], color=color, marker=".", label=f"{name} training model")
        ax.plot(x, p["probe_knob_cone_db"], color=color, ls="--", marker=".", label=f"{name} elliptic cone")
        best = int(np.nanargmin(p["probe_score"]))
        ax.plot(x[best], p["probe_knob_db"][best], color=color, marker="*", ms=12, ls="none",
                label=f"{name} best.pt")
    elif key == "quiet" and "probe_quiet_db_a" in p:
        ax.plot(x, p["probe_quiet_db_a"], color=color, marker=".", label=name)
        twin = ax.twinx()
        twin.plot(x, p["probe_quiet_tracking_error"], color=color, ls=":")
        twin.tick_params(labelsize=7)


def _smooth(y: np.ndarray, window: int) -> np.ndarray:
    if y.size < window or window < 2:
        return y
    kernel = np.ones(window) / window
    return np.convolve(np.pad(y, (window // 2, window - 1 - window // 2), mode="edge"), kernel, mode="valid")


def plot_curves(run_dirs: list[str | os.PathLike], out: str | os.PathLike, smooth: int = 10) -> Path:
    """Draw the learning curves of `run_dirs` into the image `out`; returns its path."""
    out = Path(out)
    save_figure(curves_figure(run_dirs, smooth), out)
    return out


def curves_figure(run_dirs: list[str | os.PathLike], smooth: int = 10) -> Figure:
    """The learning curves of `run_dirs` (see the module docstring) as a figure."""
    runs = {Path(d).name: read_metrics(d) for d in run_dirs}
    probes = {Path(d).name: read_probe(d) for d in run_dirs}
    fig = Figure(figsize=(17.0, 6.5), layout="constrained")
    axes = fig.subplots(2, 4).ravel()
    for ax, (key, title) in zip(axes[len(PANELS):], PROBE_PANELS):
        for i, (name, p) in enumerate(probes.items()):
            if p is not None:
                _plot_probe(ax, key, name, f"C{i}", p)
        ax.set_title(title, fontsize=10)
        ax.set_xlabel("environment steps (millions)")
        ax.grid(alpha=0.3)
        if ax.get_legend_handles_labels()[0]:  # runs without probe.csv draw nothing here
            ax.legend(fontsize=7)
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
    return fig
