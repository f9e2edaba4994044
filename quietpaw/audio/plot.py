"""Timeline plot of paper Fig. 5 (left axis): dB SPL over time with the background level marked."""

from __future__ import annotations

import os

import numpy as np
from matplotlib.figure import Figure

from quietpaw.audio.spl import SplReport
from quietpaw.plotting import save_figure


def plot_timeline(report: SplReport, path: str | os.PathLike) -> None:
    """Draw the per-window levels of `report`, as recorded and background-subtracted, to `path`.

    The scale starts 10 dB below the quietest recorded window. The image format follows
    the suffix (.png, .pdf, .svg, ...); the file is written atomically.
    """
    fig = Figure(figsize=(7.0, 3.2), layout="constrained")
    ax = fig.subplots()
    t, raw = _series(report.timeline_raw)
    ax.plot(t, raw, color="0.55" if report.background else "C0", lw=1.0, label="as recorded")
    if report.background is not None:
        ax.plot(t, _series(report.timeline)[1], color="C0", lw=1.6, label="background subtracted")
    if report.background_db is not None:
        label = f"background {report.background_db:.1f} dB"
        ax.axhline(report.background_db, color="C3", ls="--", lw=1.2, label=label)
    if np.isfinite(raw).any():  # subtracted windows at the ambient level are noise: keep them off the scale
        ax.set_ylim(bottom=np.nanmin(raw) - 10.0)
    level = "n/a" if report.spl_db is None else f"{report.spl_db:.1f} dB"
    ax.set_title(f"{report.source}: {level} ({report.weighting}-weighted, {report.window_s:g} s windows)", fontsize=9)
    ax.set_xlabel("time (s)")
    ax.set_ylabel(f"level (dB{'A' if report.weighting == 'A' else ''} SPL)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="best")
    save_figure(fig, path)


def _series(timeline: list[tuple[float, float | None]]) -> tuple[np.ndarray, np.ndarray]:
    """Times and levels of a timeline, None as NaN (a gap in the line)."""
    t = np.array([row[0] for row in timeline])
    db = np.array([np.nan if row[1] is None else row[1] for row in timeline])
    return t, db
