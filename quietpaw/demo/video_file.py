"""Writing the demo video (SPEC Sec. 1, job 3): frames to MP4 (H.264, imageio-ffmpeg) or, without ffmpeg, GIF.

Frames are streamed to a temporary file in the destination folder, which is renamed onto the
final name only when complete, so a reader never sees a half-written video.
"""

from __future__ import annotations

import io
import os
from collections.abc import Iterable
from pathlib import Path
from typing import Any, BinaryIO, cast

import numpy as np
from PIL import Image


def video_format() -> str:
    """'mp4' when imageio and its bundled ffmpeg binary are usable, else 'gif' (Pillow)."""
    try:
        import imageio.v2  # noqa: F401
        import imageio_ffmpeg

        imageio_ffmpeg.get_ffmpeg_exe()
    except (ImportError, RuntimeError):  # package missing, or no ffmpeg binary for this platform
        return "gif"
    return "mp4"


def write_video(frames: Iterable[np.ndarray], path_without_suffix: str | os.PathLike, fps: float,
                fmt: str | None = None) -> Path:
    """Write (H, W, 3) uint8 frames at `fps` as PATH.mp4 or PATH.gif (`fmt`, default `video_format()`);
    returns the path written. At least one frame is required."""
    fmt = fmt or video_format()
    if fmt not in ("mp4", "gif"):
        raise ValueError(f"video format {fmt!r}: expected 'mp4' or 'gif'")
    if not fps > 0:
        raise ValueError(f"fps = {fps!r}: expected a positive frame rate")
    base = Path(path_without_suffix)
    final = base.with_name(f"{base.name}.{fmt}")
    final.parent.mkdir(parents=True, exist_ok=True)
    tmp = final.with_name(f".{base.name}.partial.{fmt}")  # the suffix tells imageio the format
    try:
        count = _write_mp4(frames, tmp, fps) if fmt == "mp4" else _write_gif(frames, tmp, fps)
        if count == 0:
            raise ValueError(f"{final}: no frames to write")
        os.replace(tmp, final)
    finally:
        if tmp.exists():
            tmp.unlink()
    return final


def _write_mp4(frames: Iterable[np.ndarray], path: Path, fps: float) -> int:
    import imageio.v2 as imageio

    count = 0
    # quality 7 of 10 keeps a 10 s 640x360 clip near 1 MB; macro_block_size 2 keeps even sizes as they are.
    with imageio.get_writer(path, format="FFMPEG", fps=fps, codec="libx264", quality=7, macro_block_size=2,
                            pixelformat="yuv420p", ffmpeg_log_level="error") as writer:
        for frame in frames:
            cast(Any, writer).append_data(frame)  # older imageio releases type only the base class
            count += 1
    return count


def gif_bytes(frames: Iterable[np.ndarray], fps: float) -> bytes:
    """The frames as an animated GIF at half size, in memory."""
    buffer = io.BytesIO()
    _write_gif(frames, buffer, fps)
    return buffer.getvalue()


def _write_gif(frames: Iterable[np.ndarray], target: Path | BinaryIO, fps: float) -> int:
    # A GIF holds every frame in memory; half-size frames keep a 10 s clip near 30 MB of RAM.
    images = [Image.fromarray(f).reduce(2) for f in frames]
    if images:
        images[0].save(target, format="GIF", save_all=True, append_images=images[1:], duration=round(1000 / fps),
                       loop=0)
    return len(images)
