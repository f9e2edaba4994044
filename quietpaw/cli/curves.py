"""`quietpaw curves`: learning-curve figure of one or more training runs."""

from __future__ import annotations

import argparse
from pathlib import Path

IMAGE_SUFFIXES = (".png", ".pdf", ".svg")


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("curves", help="plot training curves from run directories")
    p.add_argument("runs", nargs="+", metavar="RUN", help="training run directories (with metrics.csv)")
    p.add_argument("--out", required=True, help="image file to write (.png, .pdf, .svg)")
    p.add_argument("--smooth", type=int, default=10, help="moving-average window in iterations")
    p.set_defaults(func=_curves)


def _curves(args: argparse.Namespace) -> int:
    from quietpaw.learn.curves import plot_curves
    from quietpaw.outputs import Output, check_outputs

    if args.smooth < 1:
        raise ValueError(f"--smooth {args.smooth}: expected a window of at least 1 iteration")
    if Path(args.out).suffix.lower() not in IMAGE_SUFFIXES:
        raise ValueError(f"--out {args.out}: expected an image file name ending in {', '.join(IMAGE_SUFFIXES)}")
    check_outputs([Output("--out", args.out)], read_dirs=[("run", run) for run in args.runs])
    print(plot_curves(args.runs, args.out, args.smooth))
    return 0
