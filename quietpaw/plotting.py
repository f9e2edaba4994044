"""Figure output shared by every plot of the project: render in memory, write atomically."""

from __future__ import annotations

import io
import os
from pathlib import Path

from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from quietpaw.config import atomic_write_bytes

DPI = 120  # dots per inch of every raster image


def save_figure(fig: Figure, path: str | os.PathLike) -> None:
    """Write `fig` to `path` in the format its suffix names (.png, .pdf, .svg, ...), atomically."""
    path = Path(path)
    fmt = path.suffix.lstrip(".").lower()
    supported = FigureCanvasAgg(fig).get_supported_filetypes()
    if fmt not in supported:
        raise ValueError(f"plot file {path}: suffix {path.suffix!r} is not one of {sorted(supported)}")
    buf = io.BytesIO()
    fig.savefig(buf, format=fmt, dpi=DPI)
    atomic_write_bytes(path, buf.getvalue())
