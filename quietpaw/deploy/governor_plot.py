"""The governed run over time, in the manner of the paper's Fig. 5 (decibel level and velocity tracking over
time), with the dB target line and epsilon between them."""

from __future__ import annotations

import os
from collections.abc import Mapping

import numpy as np
from matplotlib.figure import Figure

from quietpaw.plotting import save_figure


def plot_governed(log: Mapping[str, np.ndarray], path: str | os.PathLike, title: str) -> None:
    """Three panels over `log["t"]` (s): `level_db` with `target_db`, `epsilon`, and the speeds `vx_request`
    (the operator's), `vx_cmd` (commanded) and, where present, `vx` (measured). NaN leaves a gap."""
    fig = Figure(figsize=(7.0, 6.0), layout="constrained")
    ax_db, ax_eps, ax_v = fig.subplots(3, 1, sharex=True, height_ratios=(2.0, 1.0, 1.6))
    t = np.asarray(log["t"], dtype=float)
    level = np.asarray(log["level_db"], dtype=float)
    ax_db.plot(t, np.where(np.isfinite(level), level, np.nan), color="C0", lw=1.4, label="measured (sliding window)")
    ax_db.plot(t, log["target_db"], color="C3", ls="--", lw=1.2, label="target")
    ax_db.set_ylabel("level (dB(A))")
    ax_db.set_title(title, fontsize=9)
    ax_eps.plot(t, log["epsilon"], color="C2", lw=1.2)
    ax_eps.set_ylim(-0.05, 1.05)
    ax_eps.set_ylabel("epsilon")
    ax_v.plot(t, log["vx_request"], color="0.5", ls=":", lw=1.2, label="requested")
    ax_v.plot(t, log["vx_cmd"], color="C1", lw=1.2, label="commanded")
    if "vx" in log:
        ax_v.plot(t, log["vx"], color="C0", lw=0.9, alpha=0.8, label="measured")
    ax_v.set_ylabel("vx (m/s)")
    ax_v.set_xlabel("time (s)")
    for ax in (ax_db, ax_eps, ax_v):
        ax.grid(alpha=0.3)
    for ax in (ax_db, ax_v):
        ax.legend(fontsize=8, loc="best")
    save_figure(fig, path)
