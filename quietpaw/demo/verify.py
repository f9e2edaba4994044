"""Checking a demo output folder as a new user would see it (SPEC Sec. 1, job 3; the acceptance of `make demo`).

`verify_demo_output(DIR)` lists what is wrong with DIR: a missing file, a PNG that does not
decode, a video without frames, a summary without one cell per (epsilon, vx), a table without
its columns, and (unless told otherwise) a speed where the smallest epsilon was not quieter
than the largest. `python -m quietpaw.demo.verify DIR` prints the problems and exits 1 if any.
"""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path
from typing import Any, cast

from quietpaw.demo.results import TABLE_COLUMNS

PNG_NAMES = ("pareto.png", "epsilon_curves.png")


def video_frames(path: Path) -> int:
    """Number of frames of an MP4 (imageio-ffmpeg) or GIF (Pillow) file."""
    if path.suffix == ".gif":
        from PIL import Image

        with Image.open(path) as gif:
            return gif.n_frames
    import imageio.v2 as imageio

    with imageio.get_reader(path) as reader:
        return cast(Any, reader).count_frames()  # older imageio releases type only the base class


def verify_demo_output(out_dir: str | os.PathLike, require_quieter: bool = True) -> list[str]:
    """Problems found in a `quietpaw demo` output folder (empty when it is all there and valid)."""
    import matplotlib.image

    out = Path(out_dir)
    summary_path = out / "summary.json"
    if not summary_path.is_file():
        return [f"{summary_path} is missing"]
    summary = json.loads(summary_path.read_text())
    problems = []
    for name in PNG_NAMES:
        try:
            image = matplotlib.image.imread(out / name)
            if image.ndim != 3 or min(image.shape[:2]) < 50:
                problems.append(f"{out / name}: an image of shape {image.shape}, expected a figure")
        except (OSError, ValueError, SyntaxError) as exc:  # missing, or not a decodable PNG
            problems.append(f"{out / name} does not decode as PNG: {exc}")
    settings = summary["settings"]
    if summary.get("video_note") is None:
        videos = [p for p in (out / "demo.mp4", out / "demo.gif") if p.is_file()]
        if not videos:
            problems.append(f"no demo.mp4 or demo.gif in {out}, and the summary gives no reason")
        elif video_frames(videos[0]) < 1:
            problems.append(f"{videos[0]} has no frames")
    expected = sorted((e, v) for e in settings["epsilons"] for v in settings["speeds"])
    got = sorted((c["epsilon"], c["vx"]) for c in summary["cells"])
    if got != expected:
        problems.append(f"{summary_path}: cells {got}, expected one per (epsilon, vx) {expected}")
    table_path = out / "table.md"
    header = table_path.read_text().splitlines()[0] if table_path.is_file() else ""
    if [h.strip() for h in header.strip("|").split("|")] != list(TABLE_COLUMNS):
        problems.append(f"{table_path}: header {header!r}, expected the columns {list(TABLE_COLUMNS)}")
    if require_quieter:
        louder = [vx for vx, quieter in summary["quieter_at_lowest_epsilon"].items() if not quieter]
        if louder or not summary["quieter_at_lowest_epsilon"]:
            at = ", ".join(louder) or "any speed (none compared)"
            problems.append(f"the smallest epsilon was not quieter than the largest at vx = {at} m/s")
    return problems


if __name__ == "__main__":
    if len(sys.argv) != 2:
        sys.exit("usage: python -m quietpaw.demo.verify DEMO_OUTPUT_DIR")
    found = verify_demo_output(sys.argv[1])
    for problem in found:
        print(f"demo output: {problem}", file=sys.stderr)
    print(f"{sys.argv[1]}: {'OK' if not found else f'{len(found)} problem(s)'}")
    sys.exit(1 if found else 0)
